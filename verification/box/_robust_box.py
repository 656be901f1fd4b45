r"""Robust stability over a parameter box, proved by branch and bound.

On each sub-box :func:`verification.box._box_bound.box_bound` gives, for every ``q`` in it,
``V^-1 A(q) V = Lambda + sum_k delta_k Phi_k + Z(q)`` with ``|Z| <= Zbar``.  Gershgorin's
theorem (Horn & Johnson 1985, Thm 6.1.1 and its counting corollary 6.1.3, applied to
``D^-1 B D`` for positive diagonal ``D``) then places the eigenvalues:

* centre of disk ``i``: ``lambda_i + sum_k delta_k phi_ik + z_ii`` -- a zonotope ``Z_i``
  (``|delta_k| <= w_k``) widened by ``Zbar_ii``: the first-order motion of the
  eigenvalue is followed exactly, not bounded by a disk;
* radius: ``r_i = sum_{j != i} Obar_ij`` (plain), or, for an isolated eigenvalue,
  ``t r_i`` under the scaling ``D = diag(t, .., 1 (at i), .., t)``, which makes the
  radius second order in ``w`` whenever the disk stays disjoint from the others
  (whose radii grow by ``Obar_ji (1/t - 1)``); or, for a group of close (or equal)
  eigenvalues isolated together, the group radii of :mod:`verification.box._box_groups`.

Counting (for every ``q`` at once, since all bounds hold on the whole box): disks that
may touch (lower bound of ``|c_i - c_j|`` not above ``r_i + r_j``) form components; a
component of ``k`` disks disjoint from the rest holds exactly ``k`` eigenvalues.  A
component is proved stable if every plain set ``Z_i + disk(r_i + Zbar_ii)`` lies in the
stable region, or if each of its members is isolated, the isolated disks are pairwise
disjoint (so they hold ``k`` distinct eigenvalues, all of the component's) and each lies
in the region.  A convex set lies in ``{|arg z| >= theta}`` if it lies in a half-plane
``H_phi = {Im(z e^{-i phi}) >= 0}`` with ``theta <= phi <= pi - theta`` (``theta <=
pi/2``), or in both ``H_theta`` and ``H_{pi - theta}`` (``theta > pi/2``); the minimum of
``Im(z e^{-i phi})`` over ``Z_i + disk(rho)`` is exact: ``Im(lambda e^{-i phi}) -
sum_k w_k |Im(phi_ik e^{-i phi})| - rho``.

Regions: ideal loop ``|arg lambda| > g pi/2`` (Matignon); a damping floor ``zeta`` of
the physical poles ``s = lambda^n`` is ``|arg lambda| >= (pi/2 + asin zeta)/n``; realised
loop ``|arg lambda| >= pi/2 + asin zeta``.  A box that fails is split in half along
the parameter with the largest share in the radii and the second-order centre motion
of the failing disks (:func:`_split_axis`; their first-order motion is followed exactly,
so it only breaks ties), within a budget of boxes and CPU seconds; the
share of the box volume proved so far is reported when the budget runs out.  A box
whose neighbour of the same size failed is split unanalysed (:func:`prove_box`): this
saves work and proves nothing (only boxes that pass their own analysis count).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ._affine_loop import AffineLoop
from ._box_bound import BoxBound, box_bound, rounding_slack
from ._box_groups import components, group_isolations
from ._box_hybrid import HybridCover, default_max_radius, set_extent
from ._box_taylor import taylor_bound

_T_GRID = np.array([1.0, 0.3, 0.1, 0.03, 0.01, 3e-3, 1e-3, 3e-4, 1e-4, 1e-5, 1e-6])
_N_PHI = 9
#: The first-order fallback of :func:`prove_box` is dropped (for sets that fail on a valid
#: second-order bound) after this many tries without a proof (speed only).
FALLBACK_TRIES = 16


def required_angle(kind: str, order: float, zeta: float) -> float:
    """``theta`` of the region ``|arg lambda| >= theta`` for damping ratio ``zeta``
    (``zeta = 0``: the stability boundary)."""
    base = np.pi / 2 + np.arcsin(zeta)
    return base * order if kind == "ideal" else base


def _set_min(b: BoxBound, rho, ang) -> np.ndarray:
    """Lower bound of ``Im(z e^{-i ang})`` over ``Z_i + disk(rho)`` for every set ``i``
    (with the second-order centre motion of ``b.psi``, :meth:`BoxBound.quad_min`)."""
    e = np.exp(-1j * ang)
    lin = np.abs((b.phi * e).imag) @ b.w
    val = (b.lam * e).imag - lin - rho + b.quad_min(e)
    scale = np.abs(b.lam) + np.abs(b.phi) @ b.w + rho + b.quad_size()
    return val - rounding_slack(b.w.size) * scale


def _region_parts(b: BoxBound, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """``(base, s0)`` of :func:`_sets_in_region` for every set and direction (columns):
    ``base = Im(lambda e) - sum_k w_k |Im(phi_k e)| + quad_min(e)`` and ``s0 = |lambda| +
    |phi| w + quad_size``, so that ``_set_min(b, rho, ang) = base - rho - slack (s0 +
    rho)`` (:func:`rounding_slack`) up to the order of the floating-point operations.
    They do not depend on ``rho``: kept per box and ``theta`` (speed only)."""
    cache = b.region_cache
    got = cache.get(theta)
    if got is None:
        angs = ([theta, np.pi - theta] if theta > np.pi / 2
                else np.linspace(theta, np.pi - theta, _N_PHI))
        e = np.exp(-1j * np.asarray(angs))
        lin = np.einsum("ikm,k->im", np.abs((b.phi[:, :, None] * e).imag), b.w)
        base = (b.lam[:, None] * e).imag - lin + b.quad_min_many(e)
        s0 = np.abs(b.lam) + np.abs(b.phi) @ b.w + b.quad_size()
        got = cache[theta] = (base, s0)
    return got


def _sets_in_region(b: BoxBound, rho, theta: float) -> np.ndarray:
    """Whether each set lies in ``{|arg z| >= theta}`` (module docstring): in both
    ``H_theta`` and ``H_{pi - theta}`` (``theta > pi/2``), else in one ``H_phi`` of
    :data:`_N_PHI` directions (:func:`_set_min`, through :func:`_region_parts`)."""
    base, s0 = _region_parts(b, theta)
    rho = np.broadcast_to(np.asarray(rho, float), s0.shape)
    val = base - rho[:, None] - rounding_slack(b.w.size) * (s0 + rho)[:, None]
    return np.all(val > 0, axis=1) if theta > np.pi / 2 else np.any(val > 0, axis=1)


def _sets_in_disk(b: BoxBound, rho, radius: float) -> np.ndarray:
    """Whether each set lies in the open disk ``|z| < radius``."""
    return set_extent(b, rho) < radius


@dataclass
class BoxAnalysis:
    """Disks of one box: components, plain and isolated radii (independent of ``theta``)."""

    bound: BoxBound
    labels: np.ndarray
    plain: np.ndarray
    iso: np.ndarray
    iso_ok: np.ndarray  # per component: every member isolated and pairwise disjoint
    groups: list = field(default_factory=list)  # verification.box._box_groups.GroupIsolation

    def passes(self, theta: float, radius: float = 0.0) -> tuple[bool, np.ndarray]:
        """``(proved, failing sets)`` for the region ``|arg| >= theta``, or, with
        ``radius > 0``, for its union with the open disk ``|z| < radius`` (a set counts
        if it lies in either: :mod:`verification.box._box_hybrid`)."""
        b = self.bound
        if not b.ok:
            return False, np.ones(b.lam.size, bool)
        inside = lambda rho: _sets_in_region(b, rho, theta) | (  # noqa: E731
            _sets_in_disk(b, rho, radius) if radius > 0 else False)
        p_ok = inside(self.plain + b.zdiag)
        i_ok = inside(self.iso + b.zdiag)
        ncomp = int(self.labels.max()) + 1 if self.labels.size else 0
        comp_plain = np.ones(ncomp, bool)
        comp_iso = self.iso_ok.copy()
        np.logical_and.at(comp_plain, self.labels, p_ok)
        np.logical_and.at(comp_iso, self.labels, i_ok)
        comp = comp_plain | comp_iso
        for gi in self.groups:
            if (gi.comp_ok & ~comp).any():
                g_ok = inside(gi.rad + b.zdiag)
                comp_g = gi.comp_ok.copy()
                np.logical_and.at(comp_g, self.labels, g_ok)
                comp |= comp_g
        fail = ~comp[self.labels]
        return bool(comp.all()), fail


def perron_scaling(O: np.ndarray) -> np.ndarray:
    """Positive ``d`` with ``O d ~ rho(O) d`` (power iteration on ``O + eps``): under
    ``D^-1 O D`` every Gershgorin radius is about ``rho(O)``, the least uniform radius."""
    n = O.shape[0]
    eps = 1e-3 * float(O.max(initial=0.0)) / max(n, 1) + 1e-300
    d = np.ones(n)
    for _ in range(60):
        d_new = O @ d + eps * d.sum()
        d_new /= d_new.max()
        if np.max(np.abs(d_new - d)) < 1e-6:
            d = d_new
            break
        d = d_new
    return np.maximum(d, 1e-150)


def analyse_box(bound: BoxBound, scaling: np.ndarray | None = None) -> BoxAnalysis:
    """Components of the touch graph and the isolating scalings (module docstring), for
    the Gershgorin disks of ``D^-1 B D`` with ``D = diag(scaling)`` (default ``I``)."""
    n = bound.lam.size
    if not bound.ok:
        z = np.zeros(n)
        return BoxAnalysis(bound, np.zeros(n, int), z + np.inf, z + np.inf, np.zeros(1, bool))
    O = bound.off
    if scaling is not None:
        O = O * scaling[None, :] / scaling[:, None]
    r = O.sum(axis=1)
    s = np.abs(bound.phi) @ bound.w + bound.zdiag + bound.quad_size()
    d = np.abs(bound.lam[:, None] - bound.lam[None, :]) - s[:, None] - s[None, :]
    touch = d <= r[:, None] + r[None, :]
    np.fill_diagonal(touch, False)
    ncomp, labels = components(touch)
    iso = np.full(n, np.inf)
    for t in _T_GRID:
        # disk i under D_i: radius t r_i; disk j: r_j - O_ji + O_ji / t
        rj = r[None, :] - O.T + O.T / t
        sep = d > t * r[:, None] + rj
        np.fill_diagonal(sep, True)
        good = sep.all(axis=1)
        iso = np.where(good, np.minimum(iso, t * r), iso)
    iso_ok = np.ones(ncomp, bool)
    np.logical_and.at(iso_ok, labels, np.isfinite(iso))
    pair = d <= iso[:, None] + iso[None, :]
    np.fill_diagonal(pair, False)
    same = labels[:, None] == labels[None, :]
    clash = np.any(pair & same, axis=1)
    np.logical_and.at(iso_ok, labels, ~clash)
    return BoxAnalysis(bound, labels, r, iso, iso_ok, group_isolations(O, r, d, labels))


def proved_angle(an: BoxAnalysis, lo: float = 0.0, hi: float = np.pi, tol: float = 1e-9
                 ) -> float:
    """A proved ``theta`` within ``tol`` of the largest one in ``[lo, hi]`` (bisection; the
    value returned is always one for which the box passes); -inf if none."""
    if not an.passes(lo + 1e-15)[0]:
        return -np.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if an.passes(mid)[0] else (lo, mid)
        if hi - lo < tol:
            break
    return lo


@dataclass
class BoxResult:
    """Outcome of :func:`prove_box` over one loop."""

    proved: bool
    theta: float
    boxes: int
    remaining: list = field(default_factory=list)  # [(lo, hi)] not proved
    min_angle: float = np.inf   # least proved |arg| over the proved boxes
    cpu_s: float = 0.0
    reason: str = ""
    proved_boxes: int = 0   # sub-boxes proved (the others were split or are left)
    proved_fraction: float = 0.0  # share of the box volume covered by proved sub-boxes
    hybrid: dict | None = None  # HybridCover.stats when prove_box(hybrid=True)


def prove_box(loop: AffineLoop, lo: np.ndarray, hi: np.ndarray, theta: float, *,
              max_boxes: int = 400, max_cpu: float = 60.0, second_order: bool = True,
              hybrid: bool = False, infer: bool = True) -> BoxResult:
    """Prove ``|arg lambda(A(q))| >= theta`` for every ``q`` in ``[lo, hi]`` by branch and
    bound (module docstring); unproved sub-boxes are returned when the budget runs out.

    ``second_order`` (default) bounds each box by :func:`verification.box._box_taylor.
    taylor_bound` (second-order centres, decoupled radii) and falls back to the first-
    order :func:`verification.box._box_bound.box_bound` when that one proves the box (tried
    only when fewer than half of the second-order sets fail: the first-order radii are
    larger; and no more once :data:`FALLBACK_TRIES` tries proved nothing, unless the
    second-order bound itself failed).  The choice of split axis and of the fallback
    affect speed, not soundness.

    ``hybrid``: a sub-box that fails may still be proved by :mod:`verification.
    _box_hybrid` (its sets in ``Omega`` or in a disk about 0, plus a frequency-domain
    segment proof); the result then counts those sub-boxes and segment cells.

    ``infer`` (default): a sub-box is split unanalysed, along the neighbour's axis, when
    its sibling failed (siblings are queued together and mostly fail together), or when
    its parent was split so and the first analysed child of the parent's sibling failed
    (ABE realistic: 529 -> 361 sub-boxes analysed on the ideal loop, 273 -> 166 on the
    realised loop).  A wrong guess costs one analysis more (the halves of a box that
    would have passed); every counted sub-box passed its own analysis."""
    t0 = time.process_time()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    cover = HybridCover(loop, lo, hi, theta, max_radius=default_max_radius(loop, lo, hi)
                        ) if hybrid else None
    # (box, pair, parent's pair, parent inferred); a pair (two siblings) holds the split
    # axis of a failed sibling and that of the first failed child of either sibling
    queue = deque([(lo, hi, [None, None], [None, None], False)])
    done, min_angle, plain, fallback = 0, np.inf, [], [0, 0]   # fallback: tries, proofs
    while queue:
        if done >= max_boxes or time.process_time() - t0 > max_cpu:
            why = (f"budget of {max_boxes} boxes" if done >= max_boxes
                   else f"budget of {max_cpu:g} CPU s")
            return _result(loop, theta, lo, hi, done, plain, cover,
                           [b[:2] for b in queue], min_angle, t0, f"{why} used up")
        blo, bhi, sib, up, guessed = queue.popleft()
        k = None if not infer else sib[0] if sib[0] is not None or not guessed else up[1]
        if k is None:
            done += 1
            hyb = None if cover is None else (
                lambda a, b=(blo, bhi): cover.prove(a, *b, t0 + max_cpu))  # noqa: B023
            an, ok, fail = _try_box(taylor_bound(loop, blo, bhi) if second_order
                                    else box_bound(loop, blo, bhi), theta, hyb)
            if not ok and second_order and (not an.bound.ok or (
                    fail.mean() < 0.5 and (fallback[1] > 0 or fallback[0] < FALLBACK_TRIES))):
                an1, ok1, fail1 = _try_box(box_bound(loop, blo, bhi), theta)
                fallback[0] += 1
                if ok1:
                    an, ok, fail = an1, ok1, fail1
                    fallback[1] += 1
            if ok and fail is None:   # proved by the hybrid proof (sets in Omega u D_R)
                min_angle = min(min_angle, theta)
                continue
            if ok:   # the least proved angle, to 1e-6 rad (a lower bound: reported only)
                min_angle = _least_angle(an, theta, min_angle)
                plain.append((blo, bhi))
                continue
            k = sib[0] = _split_axis(an.bound, fail, blo, bhi, theta)
            up[1] = k if up[1] is None else up[1]
            guessed_here = False
        else:
            guessed_here = True
        if k < 0:
            return _result(loop, theta, lo, hi, done, plain, cover,
                           [(blo, bhi), *(b[:2] for b in queue)], min_angle, t0,
                           "a sub-box cannot be split further")
        mid = 0.5 * (blo[k] + bhi[k])
        a_hi, b_lo = bhi.copy(), blo.copy()
        a_hi[k], b_lo[k] = mid, mid
        pair = [None, None]
        queue.extend([(blo, a_hi, pair, sib, guessed_here),
                      (b_lo, bhi, pair, sib, guessed_here)])
    return _result(loop, theta, lo, hi, done, plain, cover, [], min_angle, t0, "")


def _least_angle(an: BoxAnalysis, theta: float, least: float) -> float:
    """The least proved angle so far, ``least``, updated with the box of ``an`` (which
    passes at ``theta``): unchanged if the box passes at ``least`` (its proved angle is at
    least that), else a bisection below ``least`` (:func:`proved_angle`, to 1e-6 rad)."""
    if least == -np.inf or (np.isfinite(least) and an.passes(least)[0]):
        return least
    return min(least, proved_angle(an, lo=theta, hi=min(np.pi, theta + 0.1, least), tol=1e-6))


def _result(loop, theta, lo, hi, done, plain, cover, remaining, min_angle, t0, why
            ) -> BoxResult:
    """The :class:`BoxResult`; hybrid sub-boxes are settled first
    (:meth:`verification.box._box_hybrid.HybridCover.settle`)."""
    span = np.where(hi > lo, hi - lo, 1.0)
    vol = lambda b: float(np.prod(np.where(b[1] > b[0], (b[1] - b[0]) / span, 1.0)))  # noqa
    proved = list(plain)
    if cover is not None:
        left = cover.settle(plain, lambda q: _anchor(loop, q, theta))
        ids = {id(b) for b in left}
        proved += [b for b in cover.pending if id(b) not in ids]
        remaining = remaining + left
        if left:
            why = why or "an anchor point failed"
    frac = sum(vol(b) for b in proved) if remaining else 1.0
    stats = None if cover is None else dict(cover.stats)
    if not remaining:
        return BoxResult(True, theta, done, [], min_angle, time.process_time() - t0,
                         f"proved on {len(proved)} sub-box(es) ({done} analysed)",
                         len(proved), 1.0, stats)
    return BoxResult(False, theta, done, remaining, min_angle, time.process_time() - t0,
                     f"{why}; {len(remaining)} sub-box(es) remain unproved "
                     f"({100 * frac:.3g} % of the box volume proved)", len(proved), frac,
                     stats)


def _anchor(loop: AffineLoop, q: np.ndarray, theta: float) -> bool:
    """Every eigenvalue of ``A(q)`` in ``|arg| >= theta`` (the box proof at one point)."""
    return _try_box(taylor_bound(loop, q, q), theta)[1]


def gap_scaling(b: BoxBound, theta: float) -> np.ndarray:
    """Positive ``d`` making each radius of ``D^-1 B D`` about proportional to the room
    of its disk: the Perron scaling of ``G^-1 Obar`` (``G = diag(g)``), so that
    ``(Obar d)_i / d_i = rho(G^-1 Obar) g_i``, with ``g_i`` the smaller of half the
    distance to the nearest centre set outside its cluster (eigenvalues within 2 % of each
    other, left to :mod:`verification.box._box_groups`) and the distance of the centre set to
    the boundary ``|arg| = theta`` (:func:`_set_min` at radius 0).  Any positive ``d``
    is valid; this one only aims at small radii where there is little room."""
    s = np.abs(b.phi) @ b.w + b.zdiag + b.quad_size()
    d = np.abs(b.lam[:, None] - b.lam[None, :]) - s[:, None] - s[None, :]
    mag = np.maximum(np.abs(b.lam)[:, None], np.abs(b.lam)[None, :])
    d = np.where((d > 0) & (np.abs(b.lam[:, None] - b.lam[None, :]) > 0.02 * mag), d, np.inf)
    np.fill_diagonal(d, np.inf)
    half = 0.5 * d.min(axis=1)   # to the nearest eigenvalue outside its 2 % cluster
    room = np.maximum(_set_min(b, 0.0, theta), _set_min(b, 0.0, np.pi - theta))
    g = np.minimum(half, np.abs(room))
    g = np.where(np.isfinite(g) & (g > 0), g, np.abs(b.lam) + 1.0)
    g = np.maximum(g, 1e-12 * (np.abs(b.lam) + 1.0))
    return perron_scaling(b.off / g[:, None])


def _try_box(bound: BoxBound, theta: float, hybrid=None
             ) -> tuple[BoxAnalysis, bool, np.ndarray | None]:
    """Analyse ``bound`` plainly, under the Perron scaling and under the gap scaling;
    the first that proves the box, else the one with the fewest failing sets.  With
    ``hybrid`` (``analysis -> bool``, :meth:`verification.box._box_hybrid.HybridCover.prove`)
    each failing analysis is offered to it first; ``(an, True, None)`` if it proves."""
    an = analyse_box(bound)
    ok, fail = an.passes(theta)
    if not bound.ok:
        return an, ok, fail
    if not ok and hybrid is not None and hybrid(an):
        return an, True, None
    for scale in (perron_scaling, lambda b: gap_scaling(b, theta)):
        if ok:
            break
        an2 = analyse_box(bound, scale(bound) if scale is not perron_scaling
                          else perron_scaling(bound.off))
        ok2, fail2 = an2.passes(theta)
        if not ok2 and hybrid is not None and hybrid(an2):
            return an2, True, None
        if ok2 or fail2.sum() < fail.sum():
            an, ok, fail = an2, ok2, fail2
    return an, ok, fail


def _split_axis(b: BoxBound, fail: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                theta: float = np.pi / 2) -> int:
    """The parameter with the largest share in what splitting can win back for the
    failing disks: their radii (:attr:`BoxBound.coupling`, when known) and their
    second-order centre motion (``sum_l |psi_ikl| w_k w_l``); the first-order motion of
    the centres towards the boundary ``|arg| = theta`` only breaks ties (weight 1e-3):
    the sets follow it exactly (a zonotope), so on the worse half of a split box its
    centre has moved as far as the whole box's set reached, and splitting along it
    gains nothing (ABE realistic: 781 -> 361 sub-boxes analysed on the ideal loop, 1289
    -> 166 on the realised loop).  Without the coupling, the largest first-order motion.
    Any choice is sound; this one is about speed."""
    width = hi - lo
    if not np.any(width > 1e-12 * np.maximum(1.0, np.abs(hi))):
        return -1
    if not b.ok or not np.isfinite(b.phi).all():
        score = width / np.maximum(np.abs(hi), 1e-300)
    elif b.coupling is not None and np.isfinite(b.coupling).all():
        toward = np.abs((b.phi[fail] * np.exp(-1j * theta)).imag) * b.w
        quad = (0.0 if b.psi is None or not np.isfinite(b.psi).all() else
                np.einsum("ikl,k,l->ik", np.abs(b.psi[fail]), b.w, b.w))
        score = np.sum(b.coupling[fail] + quad + 1e-3 * toward, axis=0)
    else:
        score = np.sum(np.abs(b.phi[fail]), axis=0) * b.w
        score = score + 1e-3 * width / np.maximum(np.abs(hi), 1e-300) * score.max(initial=0)
    score[width <= 1e-12 * np.maximum(1.0, np.abs(hi))] = -1
    return int(np.argmax(score))
