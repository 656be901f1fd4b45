"""The worst parameter point of a box: local minimisation of the angular margin.

The refutation half of the robust certificate.  The objective is the least
``|arg lambda|`` of ``A(q)`` (:class:`~verification.box._affine_loop.AffineLoop`) minus the
stability angle ``g pi/2`` (ideal) or ``pi/2`` (realised); it is evaluated at every
vertex (up to 64), the centre and seeded random points, and the best few starts are
polished with L-BFGS-B on the box (Byrd, Lu, Nocedal and Zhu 1995; finite-difference
gradients, the margin being piecewise smooth).  A point is reported as unstable only
after the exact eigen test of :func:`verification.eigen_test` (Matignon 1996, with
rounding radii) says so at that point.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ._affine_loop import AffineLoop


def angle_margin(A: np.ndarray, kind: str, order: float) -> tuple[float, complex]:
    """``(min |arg lambda| - theta_0, worst lambda)`` with ``theta_0`` the stability angle."""
    lam = np.linalg.eigvals(A)
    ang = np.abs(np.angle(lam))
    i = int(np.argmin(ang))
    theta0 = order * np.pi / 2 if kind == "ideal" else np.pi / 2
    return float(ang[i] - theta0), complex(lam[i])


@dataclass(frozen=True)
class WorstCase:
    """The worst point found: ``q``, its margin (rad) and eigenvalue, and how many
    evaluations the search took."""

    q: np.ndarray
    margin_rad: float
    eigenvalue: complex
    evaluations: int


def worst_case(loop: AffineLoop, lo: np.ndarray, hi: np.ndarray, *, samples: int = 16,
               starts: int = 3, seed: int = 0, maxiter: int = 25) -> WorstCase:
    """Minimise the angular margin of ``loop`` over the box ``[lo, hi]`` (module docstring)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    span = np.where(hi > lo, hi - lo, 1.0)
    count = [0]

    def f(x: np.ndarray) -> float:
        count[0] += 1
        q = np.clip(lo + x * span, lo, hi)
        try:
            return angle_margin(loop.matrix(q), loop.kind, loop.order)[0]
        except (np.linalg.LinAlgError, ValueError):
            return np.inf

    K = lo.size
    pts = [np.full(K, 0.5)]
    if K <= 6:
        pts += [np.array(v, float) for v in itertools.product((0.0, 1.0), repeat=K)]
    else:
        pts += [np.where(np.arange(K) == k, s, 0.5) for k in range(K) for s in (0.0, 1.0)]
    pts += list(np.random.default_rng(seed).uniform(0, 1, size=(samples, K)))
    vals = np.array([f(x) for x in pts])
    best_x, best_v = pts[int(np.argmin(vals))], float(vals.min())
    for j in np.argsort(vals)[:starts]:
        res = minimize(f, pts[j], method="L-BFGS-B", bounds=[(0.0, 1.0)] * K,
                       options={"maxiter": maxiter, "eps": 1e-7})
        if res.fun < best_v:
            best_x, best_v = np.clip(res.x, 0, 1), float(res.fun)
    q = np.clip(lo + best_x * span, lo, hi)
    margin, lam = angle_margin(loop.matrix(q), loop.kind, loop.order)
    return WorstCase(q=q, margin_rad=margin, eigenvalue=lam, evaluations=count[0])
