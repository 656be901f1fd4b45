"""Initial gains of the output-feedback NLP (:mod:`fsf_opt.optimise.nlp`, "Initialisation").

The best stabilising of ``F0``, zero and the Gramian-weighted projections of the LQR
gains; failing those, a shift homotopy with a prescribed degree of stability
(Anderson and Moore 1971, Sec. 5.4).
"""

from __future__ import annotations

import numpy as np

from fsf_opt._errors import SolverError
from fsf_opt._linalg import lyap_from_schur as _lyap
from fsf_opt._linalg import real_schur as _schur
from fsf_opt.optimise._nlp_problem import NlpProblem
from fsf_opt.realised.lqr_cost import lqr_cost
from fsf_opt.realised.performance import evaluate_loop, spectral_radius_from_schur

_HOMOTOPY_IPOPT = {"tol": 1e-6, "acceptable_tol": 1e-4, "max_iter": 200}


def _weighted_projection(K, C, Sigma, mask) -> np.ndarray:
    """``argmin ||(F C - K) Sigma^(1/2)||_F`` over ``F`` with ``F[~mask] = 0``."""
    m, p = mask.shape
    F = np.zeros((m, p))
    CS = C @ Sigma
    for i in range(m):
        J = np.flatnonzero(mask[i])
        if J.size == 0:
            continue
        M = CS[J] @ C[J].T
        rhs = CS[J] @ K[i]
        F[i, J] = np.linalg.lstsq(M, rhs, rcond=1e-12)[0]
    return F


def closed_loop_alpha(A, B, C, F) -> tuple[float, float]:
    """``(max Re eig, spectral radius)`` of ``A - B F C`` from one real Schur form."""
    T = _schur(A - B @ F @ C)[0]
    return float(np.max(np.diag(T))), spectral_radius_from_schur(T)


def initial_gain(A, B, C, Q, R, X0, lqr, mask, F0, decay, rtol, stabilising, runner,
                  max_steps, notes):
    """Initial gain and its origin (module docstring, "Initialisation").

    Returns ``(F_init or None, name, F_ls)`` with ``F_ls`` the LQR projection.
    """
    n = A.shape[0]
    m, p = mask.shape
    if F0 is not None:
        if stabilising(F0):
            return F0, "F0", F0
        notes.append(f"F0 not stabilising (max Re eig {closed_loop_alpha(A, B, C, F0)[0]:.3e})")
    # LQR closed-loop Gramian, slightly regularised so that every state counts.
    X0_reg = X0 + 1e-9 * np.trace(X0) / n * np.eye(n)
    Sigma = _lyap(*_schur(A - B @ lqr.K), X0_reg, adjoint=False)
    F_ls = _weighted_projection(lqr.K, C, Sigma, mask)
    cands = [(F_ls, "lqr-projection"), (np.zeros((m, p)), "zero")]
    if decay > 0:  # LQR with a prescribed degree of stability (Anderson and Moore)
        A_d = A + decay * np.eye(n)
        try:
            lqr_d = lqr_cost(A_d, B, Q, R, X0, stability_rtol=rtol)
        except SolverError:
            pass
        else:
            Sigma_d = _lyap(*_schur(A_d - B @ lqr_d.K), X0_reg, adjoint=False)
            cands.append((_weighted_projection(lqr_d.K, C, Sigma_d, mask), "lqr-projection"))
    costs = []
    for F, name in cands:
        if stabilising(F):
            ev = evaluate_loop(A, B, C, F, Q, R, X0, gradient=False, rtol=rtol, decay=decay)
            if np.isfinite(ev.J):
                costs.append((ev.J, name, F))
    if costs:
        _, name, F = min(costs, key=lambda c: c[0])
        return F, name, F_ls
    rows, cols = np.nonzero(mask)
    F = _homotopy(A, B, C, Q, R, X0, rows, cols, F_ls, decay, rtol, runner, max_steps, notes,
                  stabilising)
    return F, "homotopy", F_ls


def _homotopy(A, B, C, Q, R, X0, rows, cols, F, decay, rtol, runner, max_steps, notes,
              stabilising):
    """Shift homotopy towards a gain with ``max Re eig(A - B F C) < -decay``.

    With ``A_d = A + decay I``, step ``k`` minimises ``J`` for the artificially damped
    plant ``A_d - theta_k I`` (``theta_k`` just large enough for the current gain),
    i.e. the cost with prescribed degree of stability ``decay - theta_k``
    (Anderson and Moore 1971), and then lowers ``theta`` to halfway between its
    value and the smallest value the new gain allows.  Stops when the gain
    stabilises ``A_d``.  Returns the gain or ``None`` (with a note why).
    """
    n = A.shape[0]
    eye = np.eye(n)
    A_d = A + decay * eye

    def need_of(F_, theta=0.0):
        a, nrm = closed_loop_alpha(A_d - theta * eye, B, C, F_)
        return a + rtol * nrm  # F_ stabilises A_d - theta I (by the margin) iff < 0

    need = need_of(F)
    theta = need + max(0.5 * abs(need), 1e-3 * np.linalg.norm(A_d), 1e-8)
    while need_of(F, theta) >= 0:  # rtol * ||A_cl|| grows with theta
        theta += max(0.5 * theta, 1e-8)
    for _ in range(max_steps):
        A_t = A_d - theta * eye
        problem = NlpProblem(A_t, B, C, Q, R, X0, rows, cols, decay=0.0, rtol=rtol, F_ref=F)
        z, _ = runner.solve(problem, problem.z_of(F), options=_HOMOTOPY_IPOPT)
        F = problem.gain(z)
        need = need_of(F)
        if need < 0 and stabilising(F):
            return F
        gap = theta - need  # > 0: F stabilises A_d - theta I
        theta = need + 0.5 * gap
        if gap < 1e-9 * max(1.0, float(np.linalg.norm(A_d))):
            notes.append(f"homotopy stalled at theta = {theta:.3e}")
            return None
        while need_of(F, theta) >= 0:
            theta = 0.5 * (theta + need + gap)
    notes.append(f"homotopy did not stabilise in {max_steps} steps (shift left {theta:.3e})")
    return None
