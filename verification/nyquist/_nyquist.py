"""Proved winding number of a modal return difference: the zeros of ``f`` in a sector.

With ``Omega_delta = {s : |arg s| < pi/2 + delta}`` (the closed-loop poles with damping
ratio below ``sin delta``, the right half plane for ``delta = 0``) and every open-loop
pole outside it, the argument principle counts the zeros of ``f(s) = det(I + G* P(s))``
(:mod:`verification.nyquist._nyquist_bounds`) in ``Omega_delta`` as the winding number of ``f``
along its boundary: the lower ray out from 0, an arc of radius ``R`` and the upper ray
``s = r e^{i theta}``, ``theta = pi/2 + delta``, back to 0.  ``f(conj s) = conj f(s)``, so
with ``D_ray`` the argument change along the upper ray from ``r = 0`` to ``R`` and
``D_arc`` the one along the arc from ``s = R`` to ``R e^{i theta}``, the count is
``(D_arc - D_ray) / pi``.

* **Ray.** The ray is cut into segments, refined adaptively until on each segment
  ``|f(s) - f(s_0)| < |f(s_0)|`` is *proved* at one of its ends ``s_0``
  (:func:`~verification.nyquist._nyquist_bounds.segment_ok`): ``f`` then stays in a disc that
  excludes 0, has no zero on the segment, and its argument increment is the principal
  value ``Arg(f(s_b) / f(s_a))``, in ``(-pi/2, pi/2)``.  The increments of the computed
  values differ from the true ones by at most ``asin(rad/|f|)`` at each point; their sum
  must stay below 0.4 rad so that rounding the count to an integer is exact.  ``s = 0``
  is a vertex of the contour: ``f`` is continuous there (``s^alpha -> 0`` or ``1``) and
  ``f(0) != 0`` is part of the first segment's proof, so an indentation around 0 adds
  nothing.
* **Arc.** ``R`` is grown until ``||G* P(s)|| <= 1/2`` is proved for every ``|s| >= R``
  (:func:`~verification.nyquist._nyquist_bounds.tail_norm`): no zero there, and ``log det(I + X) =
  sum_i Log(1 + mu_i)`` (eigenvalues ``mu_i`` of ``X``, all with ``|mu_i| < 1``) is the
  continuous logarithm, so ``D_arc`` is its imaginary part at ``R e^{i theta}`` minus that
  at ``R`` (0 there: ``X`` is real).

If a cap (segments, refinement rounds, wall time) is hit the count is ``None``
(inconclusive), never a guess.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ._nyquist_bounds import ModalLoop, PointValues, point_values, segment_ok, tail_norm

#: Largest number of ray segments per count.
MAX_SEGMENTS = 600_000
#: Largest number of refinement rounds per count.
MAX_ROUNDS = 60
#: Proved ``||G* P||`` bound required on the tail ``|s| >= R``.
TAIL_TARGET = 0.5
#: Largest ``R`` tried, relative to the largest pole modulus.
MAX_TAIL_FACTOR = 1e30
#: Largest sum of the per-point argument rounding bounds (rad).
MAX_ARG_ERROR = 0.4


@dataclass(frozen=True)
class Winding:
    """The outcome of one count.

    ``count`` is the number of zeros of ``f`` in ``Omega_delta`` (``None``: not proved,
    ``reason`` says why); ``segments`` the number of proved ray segments, ``worst_ratio``
    the largest (variation + rounding) / ``|f|`` over them (< 1), ``min_abs_f`` the least
    ``|f|`` on the ray, ``R`` the arc radius and ``tail`` its proved ``||G* P||`` bound.
    """

    delta: float
    count: int | None
    segments: int
    worst_ratio: float
    min_abs_f: float
    R: float
    tail: float
    arg_error: float
    wall_s: float
    reason: str = ""
    curve: tuple = ()

    def to_dict(self) -> dict:
        """JSON-safe summary (no curve)."""
        return {"delta": self.delta, "damping": math.sin(self.delta), "count": self.count,
                "segments": self.segments, "worst_ratio": self.worst_ratio,
                "min_abs_f": self.min_abs_f, "R": self.R, "tail_norm": self.tail,
                "arg_error": self.arg_error, "wall_s": self.wall_s, "reason": self.reason}


def tail_radius(loop: ModalLoop) -> tuple[float, float]:
    """``(R, bound)``: the smallest doubling of twice the largest pole modulus at which
    :func:`tail_norm` is at most :data:`TAIL_TARGET` (``bound`` inf if none)."""
    top = max(float(np.max(loop.w)), float(np.max(loop.filter_poles(), initial=0.0)))
    R = 2.0 * top
    while R <= MAX_TAIL_FACTOR * top:
        t = tail_norm(loop, R)
        if t <= TAIL_TARGET:
            return R, t
        R *= 2.0 if not math.isfinite(t) else max(2.0, min(1e3, t * t))
    return R, float("inf")


def initial_grid(loop: ModalLoop, theta: float, R: float) -> np.ndarray:
    """Radii ``0 = r_0 < ... < r_n = R``: geometric, plus a few points across each
    resonance (at the pole's radial coordinate, scaled by its distance to the ray)."""
    lo = float(np.min(loop.w)) * 1e-3
    geo = np.geomspace(lo, R, max(8, int(math.log(R / lo) / math.log(1.15)) + 1))
    pr = loop.poles * np.exp(-1j * theta)
    t, h = pr.real, np.abs(pr.imag)
    local = (t[:, None] + h[:, None] * np.array([-4, -1.5, -0.5, 0, 0.5, 1.5, 4])).ravel()
    r = np.concatenate([[0.0], geo, local[(local > 0) & (local < R)], [R]])
    return np.unique(r)


def _merge(r, vals, new_r, new_vals, ok):
    """Insert new points into the sorted ray, with their values; new segments unproved."""
    r2 = np.concatenate([r, new_r])
    order = np.argsort(r2, kind="stable")
    merged = PointValues(*(np.concatenate([getattr(vals, k), getattr(new_vals, k)])[order]
                           for k in PointValues.__dataclass_fields__))
    ok2 = np.concatenate([ok, np.zeros(new_r.size, bool)])[order]
    return r2[order], merged, ok2


def _refine(r, ratio, bad):
    """New radii splitting each unproved segment into ``2 .. 32`` equal pieces."""
    k = np.clip(np.ceil(1.5 * np.where(np.isfinite(ratio), ratio, 16.0)), 2, 32).astype(int)
    pieces = [r[i] + (r[i + 1] - r[i]) * np.arange(1, n) / n for i, n in zip(bad, k,
                                                                             strict=True)]
    new = np.concatenate(pieces) if pieces else np.zeros(0)
    return new[(new > r[0]) & (new < r[-1])]


def _prove_ray(loop, theta, R, deadline):
    """Refine until every segment of the ray is proved; ``(r, vals, worst, reason)`` with
    ``worst`` the largest ratio of a proved segment."""
    r = initial_grid(loop, theta, R)
    vals = point_values(loop, r, theta)
    ok = np.zeros(r.size, bool)            # ok[i]: segment [r_i, r_(i+1)] proved
    ok[-1] = True
    worst = 0.0
    for _ in range(MAX_ROUNDS):
        idx = np.flatnonzero(~ok)
        if idx.size == 0:
            return r, vals, worst, ""
        if r.size > MAX_SEGMENTS:
            return r, vals, worst, f"more than {MAX_SEGMENTS} segments needed"
        if time.perf_counter() > deadline:
            return r, vals, worst, "time budget exhausted"
        good, rat = segment_ok(loop, r, vals, idx, theta)
        ok[idx[good]] = True
        worst = max(worst, float(np.max(rat[good], initial=0.0)))
        bad = idx[~good]
        new = _refine(r, rat[~good], bad)
        if new.size == 0 and bad.size:
            return r, vals, worst, "a segment cannot be split further (f vanishes?)"
        if new.size:
            r, vals, ok = _merge(r, vals, new, point_values(loop, new, theta), ok)
    return r, vals, worst, f"not proved within {MAX_ROUNDS} refinement rounds"


def winding(loop: ModalLoop, delta: float, *, budget_s: float = 120.0) -> Winding:
    """Count the zeros of ``f`` in ``Omega_delta`` (module docstring).

    Parameters
    ----------
    loop
        The modal loop.
    delta
        Half-angle beyond the imaginary axis, ``0 <= delta < pi/2``; every plant pole
        must have damping above ``sin delta`` (checked: else the count is ``None``).
    budget_s
        Wall-time budget of this count.
    """
    t0 = time.perf_counter()
    theta = math.pi / 2 + delta
    z = -loop.poles.real / np.abs(loop.poles)
    R, tail = tail_radius(loop)

    def fail(reason, **kw):
        return Winding(delta=delta, count=None, segments=kw.get("segments", 0),
                       worst_ratio=float("nan"), min_abs_f=float("nan"), R=R, tail=tail,
                       arg_error=float("nan"), wall_s=time.perf_counter() - t0, reason=reason)

    if not float(np.min(z)) > math.sin(delta) * (1 + 1e-9):
        return fail(f"an open-loop pole has damping {float(np.min(z)):.3g}, not above "
                    f"sin(delta) = {math.sin(delta):.3g}")
    if not tail <= TAIL_TARGET:
        return fail(f"no radius R up to {MAX_TAIL_FACTOR:g} x the largest pole proves "
                    f"||G* P|| <= {TAIL_TARGET} beyond it")
    r, vals, worst, reason = _prove_ray(loop, theta, R, t0 + budget_s)
    if reason:
        return fail(reason, segments=r.size - 1)
    f = vals.f
    inc = np.angle(f[1:] / f[:-1])
    arg_err = 2.0 * float(np.sum(np.arcsin(np.minimum(1.0, vals.rad / np.abs(f)))))
    mu_end = np.linalg.eigvals(_x_at(loop, R, theta))
    mu_0 = np.linalg.eigvals(_x_at(loop, R, 0.0))
    d_arc = float(np.sum(np.angle(1 + mu_end)) - np.sum(np.angle(1 + mu_0)))
    raw = (d_arc - float(np.sum(inc))) / math.pi
    count = int(round(raw))
    if arg_err > MAX_ARG_ERROR or abs(raw - count) > 0.25:
        return fail(f"argument rounding {arg_err:.2g} rad, count {raw:.3f} not near an "
                    "integer", segments=r.size - 1)
    keep = np.unique(np.linspace(0, r.size - 1, min(r.size, 800)).astype(int))
    return Winding(delta=delta, count=count, segments=r.size - 1,
                   worst_ratio=worst,
                   min_abs_f=float(np.min(np.abs(f))), R=R, tail=tail, arg_error=arg_err,
                   wall_s=time.perf_counter() - t0,
                   curve=(r[keep], f[keep]))


def _x_at(loop: ModalLoop, R: float, theta: float) -> np.ndarray:
    """``G* P(R e^{i theta})`` (an ``m x m`` matrix)."""
    from ._nyquist_bounds import channel_values, modal_values

    h, _ = channel_values(loop, np.array([R]), theta)
    T, _ = modal_values(loop, np.array([R]), theta)
    P = (np.repeat(h, loop.m, axis=1) * T).reshape(loop.p, loop.m)
    return loop.gain @ P
