"""Mass-normalised normal modes of a structure (``K phi = omega^2 M phi``).

Shared by the realised plant (:mod:`fsf_opt.realised.plant`) and the thesis LQR
(:mod:`fsf_opt.thesis.baseline`), which both work in energy-normalised modal coordinates.
"""

from __future__ import annotations

import numpy as np

from fsf_opt._linalg import generalized_modes
from fsf_opt.model.problem import Problem

#: Modes with ``omega`` below this fraction of the largest are not rescaled (rigid body).
RIGID_BODY_RTOL = 1e-8


def modal_basis(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Mass-normalised modes ``Phi`` and the velocity scales ``sigma`` (``omega``,
    or 1 for rigid-body modes); the decomposition is shared (:func:`generalized_modes`)."""
    s = problem.structure
    lam, phi = generalized_modes(s.K, s.M)
    om = np.sqrt(np.clip(lam, 0.0, None))
    sigma = np.where(om > RIGID_BODY_RTOL * max(float(om.max()), 1e-300), om, 1.0)
    return phi, sigma


def modal_state_space(problem: Problem, *, C: np.ndarray | None = None,
                      K: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, T, T_inv)`` of ``M w'' + C w' + K w = D u`` in energy-normalised modal
    coordinates ``[w; w'] = T xi``, ``T = blkdiag(Phi Omega^-1, Phi)``.

    ``xi = [a; b]`` with ``a = sigma q`` and ``b = q'`` (mode ``j`` at ``j`` and
    ``N + j``), so ``a' = sigma b`` and ``b' = -Phi'K Phi sigma^-1 a - Phi'C Phi b +
    Phi'D u``.  For the structure's own ``K`` (the default) ``Phi'K Phi`` is taken as
    its exact diagonal ``Omega^2``, so the modal plant is block-diagonal (2x2 per mode)
    whenever ``Phi'C Phi`` is diagonal; ``C`` defaults to the structure's, and a given
    ``K`` (the thesis's equivalent ``K*``) is projected in full.  The realised plant
    (:mod:`fsf_opt.realised.plant`) and the thesis LQR (:mod:`fsf_opt.thesis.baseline`)
    both use it, so that the two pose bitwise the same CARE for an elastic structure
    (solved once, :func:`fsf_opt.thesis.lqr.solve_care`).
    """
    s = problem.structure
    N = s.n_dof
    phi, sigma = modal_basis(problem)
    PhiT_M = phi.T @ s.M                     # = Phi^-1
    T = np.zeros((2 * N, 2 * N))
    T[:N, :N] = phi / sigma
    T[N:, N:] = phi
    T_inv = np.zeros((2 * N, 2 * N))
    T_inv[:N, :N] = sigma[:, None] * PhiT_M
    T_inv[N:, N:] = PhiT_M
    A = np.zeros((2 * N, 2 * N))
    A[:N, N:] = np.diag(sigma)
    if K is None:
        A[N:, :N] = -np.diag(np.diag(phi.T @ s.K @ phi) / sigma)
    else:
        A[N:, :N] = -(phi.T @ K @ phi) / sigma[None, :]
    A[N:, N:] = -(phi.T @ (s.C if C is None else C) @ phi)
    B = np.vstack([np.zeros((N, s.n_inputs)), phi.T @ s.D])
    return A, B, T, T_inv


def block_congruence(L: np.ndarray, X: np.ndarray, N: int) -> np.ndarray:
    """``L X L'`` for a block-diagonal ``L = blkdiag(L1, L2)`` (``N x N`` blocks), block by
    block and skipping zero blocks of ``X`` (``blkdiag(K, M)``: a quarter of the flops of
    the dense product at thousands of DOFs).  The realised plant's weights and the thesis
    LQR's ``Q_xi`` both use it, so that the two CAREs stay bitwise the same."""
    blocks = (slice(0, N), slice(N, 2 * N))
    out = np.zeros_like(X, dtype=float)
    for i in blocks:
        for j in blocks:
            if np.any(X[i, j]):
                out[i, j] = L[i, i] @ X[i, j] @ L[j, j].T
    return out
