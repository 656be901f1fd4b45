"""Angular stability margin of the ideal fractional loop and its exact derivative.

The ideal loop of a design is ``D^(1/m) z = A_G z`` with ``A_G = A - B G C_y`` on the
full expanded model (:meth:`fsf_opt.fractional.expanded.FractionalSystem.closed`); it is stable
iff every eigenvalue satisfies ``|arg lambda| > pi / (2m)`` (Matignon 1996 [1]_).
The margin used here is ``min_i |arg lambda_i| - pi / (2m)`` (rad; a lightly damped
physical pole ``s = lambda^m`` with damping ratio ``zeta`` has margin about
``zeta / m`` when it sits on the principal sheet).

Derivatives (simple eigenvalues, Wilkinson): with right and left eigenvectors
``A_G v = lambda v``, ``w^H A_G = lambda w^H``::

    d lambda = w^H dA_G v / (w^H v),   dA_G = -B dG C_y,
    d|arg lambda| = Im(d lambda / lambda)          (Im lambda >= 0),

so ``d margin_i / dG = -Im(conj(B^H w) (C_y v)^T / ((w^H v) lambda))``.  The
matrices are balanced once (exact power-of-two diagonal similarity of the open
loop, LAPACK ``dgebal``), which leaves the eigenvalues unchanged and keeps the
eigen-solver accurate on FE models whose ``M^-1 K`` spans ten decades.

References
----------
.. [1] D. Matignon, "Stability results for fractional differential equations with
   applications to control processing", Proc. IMACS-SMC, Lille, 1996, 963-968.
.. [2] J. H. Wilkinson, *The Algebraic Eigenvalue Problem*, Oxford, 1965, Sec. 2.5-2.8.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from fsf_opt.fractional.expanded import Channel, expand

#: Ideal-loop margins at or below this (rad) count as unstable: the floating-point
#: floor of the eigenvalue angles of the balanced expanded matrices.
STABILITY_FLOOR = 1e-9


class IdealLoop:
    """The ideal closed loop of a problem's structure for a fixed channel set."""

    def __init__(self, problem, channels: Sequence[Channel]):
        self.channels = tuple(channels)
        fs = expand(problem.structure, problem.n,
                    extra_orders=tuple(c.order for c in self.channels))
        self.m = fs.m
        self.sector = np.pi / (2 * fs.m)
        A = np.array(fs.A)
        _, (sc, _) = sla.matrix_balance(A, permute=False, separate=True)
        self.A = A * sc[None, :] / sc[:, None]
        self.B = np.array(fs.B) / sc[:, None]
        self.C = fs.output_matrix(self.channels) * sc[None, :]
        for arr in (self.A, self.B, self.C):
            arr.setflags(write=False)

    def closed(self, G: np.ndarray) -> np.ndarray:
        """Balanced ``A - B G C_y``."""
        return self.A - self.B @ np.asarray(G, dtype=np.float64) @ self.C

    def eigenvalues(self, G: np.ndarray) -> np.ndarray:
        """Eigenvalues of the ideal loop."""
        return np.linalg.eigvals(self.closed(G))

    def margin(self, G: np.ndarray) -> float:
        """``min |arg lambda| - pi/(2m)`` (rad)."""
        lam = self.eigenvalues(G)
        return float(np.min(np.abs(np.angle(lam))) - self.sector)

    def worst_modes(self, G: np.ndarray, k: int = 3) -> list[dict]:
        """The ``k`` eigenvalues nearest the sector boundary, with their physical poles
        ``s = lambda^m``."""
        lam = self.eigenvalues(G)
        lam = lam[lam.imag >= 0]
        a = np.abs(np.angle(lam)) - self.sector
        idx = np.argsort(a)[:k]
        return [{"margin_rad": float(a[i]), "s_real": float((lam[i] ** self.m).real),
                 "s_imag": float((lam[i] ** self.m).imag)} for i in idx]

    def margins_and_jacobian(self, G: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` smallest margins (ascending; eigenvalues with ``Im >= 0``) and their
        derivatives with respect to ``G``, shape ``(k, n_inputs, n_channels)``."""
        lam, VL, VR = sla.eig(self.closed(G), left=True, right=True)
        up = np.flatnonzero(lam.imag >= 0)
        a = np.abs(np.angle(lam[up])) - self.sector
        order = np.argsort(a)[:k]
        sel = up[order]
        wB = VL[:, sel].conj().T @ self.B              # (k, n_inputs): w^H B
        Cv = self.C @ VR[:, sel]                      # (n_channels, k): C_y v
        denom = np.einsum("ij,ij->j", VL[:, sel].conj(), VR[:, sel]) * lam[sel]
        jac = -np.imag(wB[:, :, None] * Cv.T[:, None, :] / denom[:, None, None])
        return a[order], jac


def ideal_loop(problem, channels: Sequence[Channel]) -> IdealLoop:
    """The :class:`IdealLoop` of ``problem`` and ``channels``, built once per problem
    object and channel set (kept by the problem's design context,
    :func:`fsf_opt.realised.context.context`)."""
    from fsf_opt.realised.context import context

    key = tuple(channels)
    return context(problem).remember(("ideal loop", key), lambda: IdealLoop(problem, key))


class MarginConstraint:
    """Constraint hook of :func:`fsf_opt.optimise.nlp.design_output_feedback`:
    the ``k`` smallest ideal-loop margins ``>= target`` (scaled by ``scale`` so that
    IPOPT's tolerances are relative)."""

    def __init__(self, loop: IdealLoop, target: float, *, k: int = 6):
        self.loop = loop
        self.target = float(target)
        self.size = max(1, min(int(k), loop.A.shape[0] // 2))  # <= #eigs with Im >= 0
        self.scale = max(self.target, 1e-6)
        self.lower = np.full(self.size, self.target / self.scale)
        self.tol = 1e-3 * self.target / self.scale + 1e-12

    def __call__(self, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, jac = self.loop.margins_and_jacobian(G, self.size)
        return a / self.scale, jac / self.scale
