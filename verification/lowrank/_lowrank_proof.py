"""Box proof in the frequency domain for beam-like loops (the truth model).

The eigenvalue box proof (:mod:`verification.box._robust_box`) bounds eigenvalue sets in a
fixed nominal basis.  On a fine mesh (the 40-element ABE truth model) that fails: a
uniform change of ``EI`` or ``rhoA`` moves every mode's frequency by more than its
damping room, and the rank-one springs and tip terms look like dense rows of couplings
(``docs/design-notes.md``, "The truth model").  Here both are treated exactly
(:mod:`verification.lowrank._lowrank_model`): scaled time removes ``EI`` and ``rhoA`` from the
modes, and the rank-one terms stay a small determinant.

**Theorem used.** For every parameter point ``q`` of the box let ``f_q(s) = det(I +
Theta_q Y_q(s)' D_q(s)^-1 X)`` (scaled time).  Its poles are the open-loop poles (modes
damped ``zeta' z_k >`` the floor; realised filter poles on the negative real axis), none
in ``Omega_delta = {|arg s| < pi/2 + delta}``, ``sin delta`` = the floor, so the zeros of
``f_q`` in ``Omega_delta`` are exactly the closed-loop poles damped less than the floor
(Sylvester's determinant identity; ``s = a s'`` keeps damping ratios).  If

1. ``f_q(s) != 0`` for every ``q`` and every ``s = r e^{i(pi/2 + delta)}``, ``0 <= r <=
   R`` (cells, :mod:`verification.lowrank._lowrank_cells`; the lower ray by ``f(conj s) = conj
   f(s)``),
2. ``f_q(s) != 0`` for every ``q`` and ``|s| >= R`` (:func:`tail_bound`: the spectral
   radius of an entrywise bound of ``Theta Y' D^-1 X`` is below 1), and
3. the count is 0 at one point of the box (the nominal point, by the modal Nyquist count
   :func:`verification.nyquist._nyquist.winding`),

then the count is 0 at every point: it is an integer that depends continuously on ``q``
(the contour integral of ``f'/f``) over a connected box.  So every closed-loop pole of
every point of the box is damped at least ``sin delta``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..nyquist import initial_grid, winding
from ._lowrank_cells import check_cells
from ._lowrank_model import LowRankLoop

#: Cells tested per round.
BATCH = 4096
#: Required bound on the spectral radius in the tail.
TAIL_TARGET = 0.5
#: Largest tail radius tried, relative to the largest mode.
MAX_TAIL_FACTOR = 1e30
#: Shortest segment, relative to its radius.
MIN_SEGMENT = 1e-12


@dataclass(frozen=True)
class BoxProof:
    """Outcome of :func:`prove_lowrank`: ``proved`` over the whole box at damping
    ``sin(delta)``, the number of proved cells and of tested ones, the tail radius ``R``
    and its bound, the nominal count, CPU seconds and (if not proved) why, with a few
    unproved cells ``(r_a, r_b, lo, hi)``."""

    proved: bool
    delta: float
    cells: int
    tested: int
    R: float
    tail: float
    nominal_count: int | None
    cpu_s: float
    reason: str = ""
    remaining: tuple = ()

    def to_dict(self) -> dict:
        """JSON-safe summary."""
        return {"proved": self.proved, "damping": math.sin(self.delta), "cells": self.cells,
                "tested": self.tested, "R": self.R, "tail_bound": self.tail,
                "nominal_count": self.nominal_count, "cpu_s": self.cpu_s,
                "reason": self.reason,
                "remaining": [{"r": [a, b], "low": list(lo), "high": list(hi)}
                              for a, b, lo, hi in self.remaining]}


def _channel_bound(loop: LowRankLoop, R: float, a_lo: float, a_hi: float) -> np.ndarray:
    """``|h_c(a s)|`` bounds valid for all ``|s| >= R`` (each factor decreases in ``|s|``
    once multiplied by ``1/|d_k|``, orders below 2)."""
    ch = loop.channels
    if ch.kind == "ideal":
        return (a_hi * R) ** ch.alpha
    out = []
    for e, g, kappa, rho, pi in ch.factors:
        if pi.size and a_lo * R <= float(np.max(np.abs(pi))) * (1 + 1e-9):
            return np.full(ch.p, np.inf)
        out.append(g * (a_hi * R) ** e * np.prod(np.abs(kappa) + np.abs(rho)
                                                 / (a_lo * R - np.abs(pi))))
    return np.array(out)


def tail_bound(loop: LowRankLoop, R: float) -> float:
    """An upper bound on the spectral radius of ``|Theta Y(s)' D(s)^-1 X|`` valid for
    every ``|s| >= R`` and every point of the box (``inf`` when ``R`` is too small):
    below 1 proves ``f != 0`` there."""
    d = loop.derived(loop.lo[None], loop.hi[None])
    zhi = float(d.zeta[1][0])
    ck = 2 * loop.zk * loop.w
    den = R * R - zhi * ck * R - loop.w ** 2
    if not np.all(den > 0) or R <= float(np.max(loop.w)) * 2:
        return float("inf")
    g = (1 + 1e-12) / den
    ar, ac = np.abs(loop.rows), np.abs(loop.cols)
    S = np.einsum("bk,k,kc->bc", ar, g, ac) * (1 + 1e-9)
    nK, nM = loop.nK, loop.nM
    hb = _channel_bound(loop, R, float(d.alpha[0][0]), float(d.alpha[1][0]))
    if not np.all(np.isfinite(hb)):
        return float("inf")
    gK = np.maximum(np.abs(d.gK[0][0]), np.abs(d.gK[1][0]))
    gM = np.maximum(np.abs(d.gM[0][0]), np.abs(d.gM[1][0]))
    B = np.vstack([gK[:, None] * S[:nK], gM[:, None] * R * R * S[nK:nK + nM],
                   float(d.eta[1][0]) * (np.abs(loop.gain) * hb[None]) @ S[nK + nM:]])
    return _perron_bound(B)


def _perron_bound(B: np.ndarray) -> float:
    """Collatz-Wielandt: ``rho(B) <= max_i (B x)_i / x_i`` for any ``x > 0``."""
    if not np.all(np.isfinite(B)):
        return float("inf")
    vals, vecs = np.linalg.eig(B)
    x = np.abs(vecs[:, int(np.argmax(np.abs(vals)))])
    x = x + 1e-6 * max(float(x.max()), 1e-300)
    return float(np.max((B @ x) / x)) * (1 + 1e-9)


def tail_radius(loop: LowRankLoop) -> tuple[float, float]:
    """``(R, bound)``: the first doubling from ``2 max omega_k`` at which
    :func:`tail_bound` is at most :data:`TAIL_TARGET`."""
    top = float(np.max(loop.w))
    R = 2.0 * top * (1 + 1e-9)
    while R <= MAX_TAIL_FACTOR * top:
        t = tail_bound(loop, R)
        if t <= TAIL_TARGET:
            return R, t
        R *= 2.0
    return R, float("inf")


def prove_lowrank(loop: LowRankLoop, floor: float, *, max_cpu: float = 60.0,
                  max_cells: int = 2_000_000, progress=None) -> BoxProof:
    """Prove that every closed-loop pole is damped at least ``floor`` over the whole box
    (module docstring); ``max_cpu`` CPU seconds and ``max_cells`` tested cells cap it."""
    t0 = time.process_time()
    delta = math.asin(floor)
    theta = math.pi / 2 + delta
    say = progress or (lambda msg: None)

    def done(proved, reason="", **kw):
        return BoxProof(proved=proved, delta=delta, cpu_s=time.process_time() - t0,
                        reason=reason, **{"cells": 0, "tested": 0, "R": float("nan"),
                                          "tail": float("nan"), "nominal_count": None,
                                          **kw})

    w0 = winding(loop.channels, delta, budget_s=max(1.0, max_cpu / 4))
    if w0.count != 0:
        why = ("the nominal count was not proved: " + w0.reason if w0.count is None else
               f"{w0.count} pole(s) damped less than {floor:g} at the nominal point")
        return done(False, why, nominal_count=w0.count)
    R, tail = tail_radius(loop)
    base = dict(R=R, tail=tail, nominal_count=0)
    if not tail <= TAIL_TARGET:
        return done(False, "no tail radius proves f != 0 beyond it", **base)
    r = initial_grid(loop.channels, theta, R)
    ra, rb = r[:-1].copy(), r[1:].copy()
    lo = np.repeat(loop.lo[None], ra.size, 0)
    hi = np.repeat(loop.hi[None], ra.size, 0)
    proved = tested = 0
    while ra.size:
        if time.process_time() - t0 > max_cpu or tested >= max_cells:
            cap = ("CPU budget" if time.process_time() - t0 > max_cpu else "cell cap")
            return done(False, f"{cap} reached with {ra.size} cells left "
                        f"({proved} proved)", cells=proved, tested=tested,
                        remaining=_sample(ra, rb, lo, hi), **base)
        k = min(BATCH, ra.size)
        ok, split, _ = check_cells(loop, ra[-k:], rb[-k:], lo[-k:], hi[-k:], theta)
        cra, crb, clo, chi = ra[-k:], rb[-k:], lo[-k:], hi[-k:]
        ra, rb, lo, hi = ra[:-k], rb[:-k], lo[:-k], hi[:-k]
        tested += k
        proved += int(ok.sum())
        bad = ~ok
        if not bad.any():
            continue
        fra, frb, flo, fhi, fs = cra[bad], crb[bad], clo[bad], chi[bad], split[bad]
        tiny = (fs < 0) & (frb - fra <= MIN_SEGMENT * frb)
        if tiny.any():
            return done(False, "a segment cannot be split further (f vanishes on the ray "
                        "for some parameter point?)", cells=proved, tested=tested,
                        remaining=_sample(fra[tiny], frb[tiny], flo[tiny], fhi[tiny]),
                        **base)
        kids = _children(fra, frb, flo, fhi, fs)
        ra, rb = np.concatenate([ra, kids[0]]), np.concatenate([rb, kids[1]])
        lo, hi = np.concatenate([lo, kids[2]]), np.concatenate([hi, kids[3]])
        if tested % (20 * BATCH) < k:
            say(f"  low-rank box proof: {proved} cells proved, {ra.size} left, "
                f"{time.process_time() - t0:.0f} CPU s")
    return done(True, cells=proved, tested=tested, **base)


def _children(ra, rb, lo, hi, split):
    """Two children of each failing cell: halves of the segment (``split < 0``) or of
    physical parameter ``split``."""
    seg = split < 0
    mid = (ra + rb) / 2
    cra = np.concatenate([ra, np.where(seg, mid, ra)])
    crb = np.concatenate([np.where(seg, mid, rb), rb])
    clo, chi = np.concatenate([lo, lo]), np.concatenate([hi, hi])
    n = ra.size
    rows = np.flatnonzero(~seg)
    cols = split[rows]
    pm = (lo[rows, cols] + hi[rows, cols]) / 2
    chi[rows, cols] = pm
    clo[n + rows, cols] = pm
    return cra, crb, clo, chi


def _sample(ra, rb, lo, hi, k: int = 5) -> tuple:
    idx = np.linspace(0, ra.size - 1, min(k, ra.size)).astype(int) if ra.size else []
    return tuple((float(ra[i]), float(rb[i]), tuple(map(float, lo[i])),
                  tuple(map(float, hi[i]))) for i in idx)
