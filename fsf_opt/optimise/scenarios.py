"""Scenario constraints of the robust design: damping floors at chosen parameter points.

A *scenario* is the problem at one point ``q`` of its ``[uncertainty]`` box
(:meth:`fsf_opt.model.uncertainty.Uncertainty.problem_at`), or its truth model.  For
every scenario the robust NLP (:mod:`fsf_opt.optimise.robust_design`) asks that the
ideal and/or the realised loop of the gain ``G`` meet the damping floor ``zeta``:

    g_s(G) = min_i |arg lambda_i(A_s - B_s G C_s)| - theta_s  >= 0,

with ``theta = (pi/2 + asin zeta) / m`` for the ideal loop of base order ``1/m``
(Matignon's sector widened to the floor, the region of
:func:`verification.box.required_angle`) and ``theta = pi/2 + asin zeta`` for
the realised (LTI) loop.  The ``k`` smallest angles of each loop are constrained (the
set is re-chosen at every evaluation, as in :mod:`fsf_opt.optimise.ideal_margin`), with
exact derivatives of simple eigenvalues (Wilkinson)::

    d lambda = w^H dA v / (w^H v),   dA = -B dG C,   d|arg lambda| = Im(d lambda / lambda),

for ``Im lambda >= 0`` (``w``, ``v`` left and right eigenvectors).  Every loop is
balanced once (exact power-of-two similarity), which leaves its eigenvalues unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from fsf_opt.fractional.expanded import Channel

__all__ = ["LoopAngles", "ScenarioConstraint", "ScenarioMean", "floor_angle", "scenario_loops"]


def floor_angle(kind: str, m: int, zeta: float) -> float:
    """``theta`` of the region ``|arg lambda| >= theta`` of damping ratio ``zeta``
    (ideal loop of base order ``1/m``, or ``kind = "realised"``)."""
    base = math.pi / 2 + math.asin(zeta)
    return base / m if kind == "ideal" else base


class LoopAngles:
    """Angles ``|arg lambda| - theta`` of the loop ``A - B G C`` and their derivatives.

    Parameters
    ----------
    A, B, C
        The open loop (balanced here) and the channels' output matrix.
    theta
        The required angle (rad), :func:`floor_angle`.
    name
        A label for reports (``"ideal at EI = 0.9, ..."``).
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, theta: float,
                 name: str = ""):
        A = np.asarray(A, dtype=float)
        _, (sc, _) = sla.matrix_balance(A, permute=False, separate=True)
        self.A = A * sc[None, :] / sc[:, None]
        self.B = np.asarray(B, dtype=float) / sc[:, None]
        self.C = np.asarray(C, dtype=float) * sc[None, :]
        self.theta = float(theta)
        self.name = name

    def closed(self, G: np.ndarray) -> np.ndarray:
        """Balanced ``A - B G C``."""
        return self.A - self.B @ np.asarray(G, dtype=float) @ self.C

    def margin(self, G: np.ndarray) -> float:
        """``min |arg lambda| - theta`` (rad; negative: the floor is missed)."""
        lam = np.linalg.eigvals(self.closed(G))
        return float(np.min(np.abs(np.angle(lam))) - self.theta)

    def margins_and_jacobian(self, G: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` smallest ``|arg lambda| - theta`` (``Im lambda >= 0``, ascending) and
        their derivatives with respect to ``G``, shape ``(k, n_inputs, n_channels)``."""
        lam, VL, VR = sla.eig(self.closed(G), left=True, right=True)
        up = np.flatnonzero(lam.imag >= 0)
        a = np.abs(np.angle(lam[up])) - self.theta
        sel = up[np.argsort(a)[:k]]
        wB = VL[:, sel].conj().T @ self.B
        Cv = self.C @ VR[:, sel]
        denom = np.einsum("ij,ij->j", VL[:, sel].conj(), VR[:, sel]) * lam[sel]
        jac = -np.imag(wB[:, :, None] * Cv.T[:, None, :] / denom[:, None, None])
        vals = np.abs(np.angle(lam[sel])) - self.theta
        if vals.size < k:  # fewer eigenvalues with Im >= 0 than asked: repeat the worst
            pad = k - vals.size
            vals = np.concatenate([vals, np.repeat(vals[-1:], pad)])
            jac = np.concatenate([jac, np.repeat(jac[-1:], pad, axis=0)])
        return vals, jac


def scenario_loops(problem, channels: Sequence[Channel], zeta: float, *, loop: str = "both",
                   name: str = "") -> list[LoopAngles]:
    """The ideal and/or realised :class:`LoopAngles` of ``problem`` on ``channels`` with
    the damping floor ``zeta`` (``loop``: ``"ideal"``, ``"realised"`` or ``"both"``)."""
    from fsf_opt.optimise.ideal_margin import ideal_loop
    from fsf_opt.realised.evaluate import realised_loop

    out = []
    if loop in ("ideal", "both"):
        il = ideal_loop(problem, channels)
        out.append(LoopAngles(il.A, il.B, il.C, floor_angle("ideal", il.m, zeta),
                              f"ideal{' at ' + name if name else ''}"))
    if loop in ("realised", "both"):
        rl = realised_loop(problem, tuple(channels))
        out.append(LoopAngles(rl.A, rl.B, rl.C, floor_angle("realised", 1, zeta),
                              f"realised{' at ' + name if name else ''}"))
    return out


class ScenarioConstraint:
    """Constraint hook of :func:`fsf_opt.optimise.nlp.design_output_feedback`: the ``k``
    smallest floor margins of every scenario loop ``>= 0``.

    Values and derivatives are divided by ``scale`` (rad) so that IPOPT's tolerances
    are relative to the size of the floor region; ``tol`` is the violation accepted
    at the returned gain (``1e-9`` rad).
    """

    def __init__(self, loops: Sequence[LoopAngles], *, k: int = 4, scale: float = 1e-3):
        if not loops:
            raise ValueError("ScenarioConstraint needs at least one loop")
        self.loops = list(loops)
        self.k = [max(1, min(int(k), lp.A.shape[0] // 2)) for lp in self.loops]
        self.size = int(sum(self.k))
        self.scale = float(scale)
        self.lower = np.zeros(self.size)
        self.tol = 1e-9 / self.scale

    def __call__(self, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vals, jacs = [], []
        for lp, k in zip(self.loops, self.k, strict=True):
            a, j = lp.margins_and_jacobian(G, k)
            vals.append(a)
            jacs.append(j)
        return np.concatenate(vals) / self.scale, np.concatenate(jacs) / self.scale

    def margins(self, G: np.ndarray) -> list[tuple[str, float]]:
        """``[(loop name, min |arg lambda| - theta)]`` at ``G`` (rad)."""
        return [(lp.name, lp.margin(G)) for lp in self.loops]


class ScenarioMean:
    """Penalty hook of :func:`fsf_opt.optimise.nlp.design_output_feedback` for the mean
    objective of ``--robust --objective mean``: ``sum_s J_s(F)`` and its gradient over the
    realised loops of the box scenarios other than the nominal one (the NLP's own ``J``
    is the nominal one), so that the NLP minimises ``J_0 + sum_s J_s``, i.e. ``S + 1``
    times the mean over the scenarios.  Each ``J_s`` is the realised-loop index of
    :mod:`fsf_opt.realised.performance` (the same Lyapunov solves and exact gradient);
    a scenario loop that is not stable gives ``inf`` (outside the NLP's domain).
    """

    def __init__(self, scenarios: Sequence, *, rtol: float | None = None):
        from fsf_opt.realised.evaluate import realised_loop

        self.names = []
        self.loops = []
        for s in scenarios:
            if s.q is None or s.kind == "nominal":
                continue
            rl = realised_loop(s.problem, tuple(s.channels))
            self.names.append(s.name)
            self.loops.append((rl.A, rl.B, rl.C, rl.Q, rl.R, rl.X0))
        self.rtol = rtol
        self._cache: dict[bytes, tuple[float, np.ndarray]] = {}

    @property
    def count(self) -> int:
        """Scenarios in the sum."""
        return len(self.loops)

    def values(self, F: np.ndarray) -> list[float]:
        """``J_s(F)`` of every scenario in the sum (``inf`` where its loop is unstable)."""
        from fsf_opt.realised.performance import evaluate_loop

        F = np.asarray(F, dtype=np.float64)
        kw = {} if self.rtol is None else {"rtol": self.rtol}
        return [float(evaluate_loop(*lp[:3], F, *lp[3:], gradient=False, **kw).J)
                for lp in self.loops]

    def __call__(self, F: np.ndarray) -> tuple[float, np.ndarray]:
        from fsf_opt.realised.performance import evaluate_loop

        F = np.asarray(F, dtype=np.float64)
        key = F.tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        total, grad = 0.0, np.zeros_like(F)
        kw = {} if self.rtol is None else {"rtol": self.rtol}
        for lp in self.loops:
            ev = evaluate_loop(*lp[:3], F, *lp[3:], gradient=True, **kw)
            if not ev.stable or not np.isfinite(ev.J):
                total, grad = np.inf, np.zeros_like(F)
                break
            total += float(ev.J)
            grad += ev.gradient
        if len(self._cache) > 32:
            self._cache.clear()
        self._cache[key] = (total, grad)
        return total, grad
