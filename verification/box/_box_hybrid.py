r"""Eigenvalue box proof completed by a frequency-domain test near the origin.

On the realised loop the closed-loop eigenvalues near the parameter-free filter poles
(``-0.18 .. -8`` rad/s) couple to the first bending mode, which moves by several rad/s
over the box: their Gershgorin sets (:mod:`verification.box._robust_box`) are far wider than
their room to the sector boundary, although the sets do stay in a small disk about the
origin.  There the frequency-domain test of :mod:`verification.box._freq_pencil` is cheap and
blind to that coupling.  The two are combined **per sub-box** ``Q`` (a box is connected):

1. every set of the box analysis lies in ``Omega = {|arg z| >= theta}`` or in the open
   disk ``D_R = {|z| < R}`` (:meth:`~verification.box._robust_box.BoxAnalysis.passes` with
   ``radius = R``), so for every ``q`` in ``Q`` every eigenvalue of ``A(q)`` lies in
   ``Omega u D_R``;
2. for no ``q`` in ``Q`` has ``A(q)`` an eigenvalue on the closed segments
   ``Gamma_R = {r e^{+-i theta} : 0 <= r <= R}`` (:func:`~verification.box._freq_pencil.
   exclude_segment`, proved on ``Q`` or on a box containing ``Q`` with a radius
   ``>= R``);
3. at one point ``q_a`` of ``Q`` every eigenvalue of ``A(q_a)`` lies in ``Omega``.

Then ``U = D_R \ Omega`` (open) holds no eigenvalue for any ``q`` in ``Q``: its boundary
lies in ``Gamma_R`` (no eigenvalue by 2) and the arc ``{|z| = R, |arg z| < theta}``
(outside ``Omega u D_R``: none by 1); the eigenvalues depend continuously on ``q``, so
the number of them in ``U`` is locally constant on ``Q``, hence constant on the
connected ``Q``, and it is 0 at ``q_a`` by 3.  With 1 every eigenvalue lies in
``Omega`` for every ``q`` in ``Q``.  ``R`` is the least of the set extents that makes 1
hold.  Segment proofs are kept (:class:`HybridCover`) and reused by later sub-boxes.

Item 3 is settled once the branch and bound is over (:meth:`HybridCover.settle`): the
sub-boxes are closed, so a sub-box that shares a point ``q_a`` with a sub-box already
known to have every eigenvalue in ``Omega`` at every point (one proved by the eigenvalue
box proof alone, or a settled hybrid one) satisfies 3 at ``q_a``; hybrid sub-boxes that
no chain of shared points links to such a box get a direct proof at their centre (the
box proof on the one-point box, without the disk).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._affine_loop import AffineLoop
from ._freq_pencil import exclude_segment


def set_extent(b, rho) -> np.ndarray:
    """Upper bound of ``|z|`` over the set ``Z_i + disk(rho)`` of every eigenvalue ``i``
    of the :class:`~verification.box._box_bound.BoxBound` ``b`` (zonotope of the first-order
    motion, the second-order motion and the disk; rounded up)."""
    ext = np.abs(b.lam) + np.abs(b.phi) @ b.w + rho + b.quad_size()
    return ext * (1 + 1e-12)


def default_max_radius(loop: AffineLoop, lo: np.ndarray, hi: np.ndarray) -> float:
    """Largest disk worth a segment proof: 4 times the least modulus of the non-real
    eigenvalues of ``A`` at the box centre (a heuristic: it affects speed only)."""
    ev = np.linalg.eigvals(loop.matrix(0.5 * (np.asarray(lo) + np.asarray(hi))))
    cplx = np.abs(ev[np.abs(ev.imag) > 1e-9 * np.abs(ev)])
    return 4.0 * float(cplx.min()) if cplx.size else float(np.abs(ev).max(initial=1.0))


def least_radius(extents: np.ndarray, passes) -> float | None:
    """The least ``R`` among the set ``extents`` (each just above one) for which
    ``passes(R)`` holds (``passes`` is monotone in ``R``), or ``None``."""
    cand = np.unique(extents[np.isfinite(extents) & (extents > 0)])
    if cand.size == 0 or not passes(float(cand[-1]) * (1 + 1e-9)):
        return None
    lo, hi = -1, cand.size - 1          # passes(cand[hi]) holds
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if passes(float(cand[mid]) * (1 + 1e-9)):
            hi = mid
        else:
            lo = mid
    return float(cand[hi]) * (1 + 1e-9)


@dataclass(frozen=True)
class HybridCover:
    """Segment proofs of one loop over its box, reused across sub-boxes.

    ``proved`` holds ``(R, lo, hi)`` with no eigenvalue on ``Gamma_R`` for ``q`` in
    ``[lo, hi]``; ``failed`` the radii at which the whole box failed; ``stats`` counts
    cells, segment proofs, sub-boxes proved and the largest radius used.  Sub-boxes
    needing ``R > max_radius`` are not tried (speed only)."""

    loop: AffineLoop
    lo: np.ndarray
    hi: np.ndarray
    theta: float
    max_radius: float = np.inf
    global_cells: int = 300
    local_cells: int = 150
    proved: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    pending: list = field(default_factory=list)
    stats: dict = field(default_factory=lambda: {"cells": 0, "segments": 0,
                                                 "boxes": 0, "radius": 0.0})

    def covered(self, R: float, lo: np.ndarray, hi: np.ndarray) -> bool:
        """Whether a kept segment proof covers ``Gamma_R`` on ``[lo, hi]``."""
        return any(r >= R and np.all(a <= lo) and np.all(hi <= b) for r, a, b in self.proved)

    def _segment(self, R: float, lo, hi, cells: int, deadline: float) -> bool:
        res = exclude_segment(self.loop, R, lo, hi, self.theta, max_cells=cells,
                              deadline=deadline)
        self.stats["cells"] += res.cells
        if res.proved:
            self.proved.append((res.radius, np.array(lo), np.array(hi)))
            self.stats["segments"] += 1
        return res.proved

    def segment(self, R: float, lo: np.ndarray, hi: np.ndarray, deadline: float) -> bool:
        """Item 2 of the module docstring for ``[lo, hi]`` and ``R``: a kept proof, else a
        new one on the whole box (radius ``1.5 R``, unless that failed before), else on
        ``[lo, hi]``."""
        if self.covered(R, lo, hi):
            return True
        Rg = 1.5 * R
        if all(Rg < f for f in self.failed):
            if self._segment(Rg, self.lo, self.hi, self.global_cells, deadline):
                return True
            self.failed.append(Rg)
        return self._segment(R, lo, hi, self.local_cells, deadline)

    def prove(self, an, blo: np.ndarray, bhi: np.ndarray, deadline: float) -> bool:
        """Whether the sub-box ``[blo, bhi]`` with the box analysis ``an`` (which fails on
        ``Omega`` alone) satisfies items 1 and 2; it is then kept for :meth:`settle`."""
        b = an.bound
        if not b.ok or time.process_time() > deadline:
            return False
        rhos = [an.plain + b.zdiag, an.iso + b.zdiag] + [g.rad + b.zdiag for g in an.groups]
        ext = np.concatenate([set_extent(b, r) for r in rhos])
        R = least_radius(ext, lambda r: an.passes(self.theta, r)[0])
        if R is None or R > self.max_radius:
            return False
        if not self.segment(R, blo, bhi, deadline):
            return False
        self.pending.append((np.array(blo), np.array(bhi)))
        self.stats["boxes"] += 1
        self.stats["radius"] = max(self.stats["radius"], R)
        return True

    def settle(self, plain: list, anchor) -> list:
        """Item 3 for every kept hybrid sub-box (module docstring): ``plain`` are the
        sub-boxes proved without the disk, ``anchor(q)`` proves every eigenvalue of
        ``A(q)`` in ``Omega``.  Returns the hybrid sub-boxes left unsettled (an anchor
        failed), which are then not proved."""
        hyb = self.pending
        if not hyb:
            return []
        boxes = plain + hyb
        lo = np.array([b[0] for b in boxes])
        hi = np.array([b[1] for b in boxes])
        touch = np.all((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]),
                       axis=2)
        known = np.zeros(len(boxes), bool)
        known[:len(plain)] = True
        front = list(range(len(plain)))
        left = []
        while True:
            while front:
                i = front.pop()
                new = np.flatnonzero(touch[i] & ~known)
                known[new] = True
                front.extend(new.tolist())
            todo = [j for j in range(len(plain), len(boxes)) if not known[j]
                    and j not in left]
            if not todo:
                break
            j = todo[0]
            self.stats["anchors"] = self.stats.get("anchors", 0) + 1
            if anchor(0.5 * (lo[j] + hi[j])):
                known[j] = True
                front.append(j)
            else:
                left.append(j)
        return [boxes[j] for j in left if not known[j]]
