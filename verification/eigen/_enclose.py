r"""Rigorous eigenvalue enclosures of one irreducible block, in Arb (python-flint).

Used by :mod:`verification.eigen._verified`.  Every routine takes the block as an exact
matrix (each binary64 entry is exact in Arb, and so is every power-of-two
scaling) and returns :class:`Discs`: closed discs in the complex plane whose
union contains every eigenvalue, with the guarantee that a union of discs
disjoint from the others holds as many eigenvalues (with multiplicity) as it has
discs.  Three methods, in the order tried:

1. **Gershgorin discs of** :math:`M = V^{-1} B V` (:func:`gershgorin`).  ``V`` is
   an approximate eigenvector matrix (LAPACK in binary64 first); ``M`` is
   enclosed by Arb's verified linear solve at ``p`` bits, so the discs
   :math:`D(m_{ii}, \sum_{j \ne i} |m_{ij}|)` (rows or columns) are rigorous for
   ``B`` (similar to ``M``).  Between precisions ``V`` is refined by one Newton
   step, :math:`V \leftarrow V (I + F)` with
   :math:`F_{ij} = m_{ij} / (m_{jj} - m_{ii})` between separated eigenvalues and
   the eigenvectors of the (shifted) diagonal sub-block of a cluster, so the
   off-diagonal part shrinks quadratically until the precision limits it.
2. **Arb's** ``acb_mat.eig`` (van der Hoeven-Mourrain or Rump verification;
   ``multiple=True`` for clusters), one disc per returned enclosure.
3. **The exact characteristic polynomial** (``fmpq_mat.charpoly``) with certified
   complex root isolation (``fmpq_poly.complex_roots``, with multiplicities).

A disc is *stable* when it lies strictly inside :math:`|\arg z| > q\pi/2`, with
``0`` outside it; *unstable* when it lies strictly inside
:math:`0 < |\arg z| < q\pi/2`.  An eigenvalue exactly 0 is proved only by exact
singularity (:func:`verification.eigen._verified.exactly_singular`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["Discs", "gershgorin", "arb_eig", "charpoly_roots", "judge"]


@dataclass
class Discs:
    """Enclosing discs (exact Arb centres, upper-bound radii) and the precision used."""

    centres: list
    radii: list
    bits: int
    how: str


def _flint():
    import flint

    return flint


def _components(discs: Discs) -> list[np.ndarray]:
    """Groups of possibly overlapping discs (over-merged, never under-merged)."""
    c = np.array([complex(z.mid()) for z in discs.centres])
    r = np.array([float(x.upper()) for x in discs.radii]) * (1 + 1e-12) + 1e-300
    d = np.abs(c[:, None] - c[None, :]) * (1 - 1e-12)
    # the binary64 centres err by at most u |c| each (u = 2^-53): widen by 1e-15 |c|
    slack = 1e-15 * (np.abs(c)[:, None] + np.abs(c)[None, :])
    adj = d <= r[:, None] + r[None, :] + slack
    _, lab = connected_components(csr_matrix(adj), directed=False)
    return [np.flatnonzero(lab == k) for k in range(lab.max() + 1)]


def judge(discs: Discs, theta) -> dict:
    r"""Decide the sector test from enclosing discs.

    Returns ``status`` (``"stable"``, ``"unstable"`` or ``"open"``) and Arb bounds
    ``lo``, ``hi`` of :math:`\min |\arg\lambda|` over the eigenvalues of the block:
    ``lo`` the least ``|arg|`` over all discs, ``hi`` the least, over groups of
    overlapping discs, of the largest ``|arg|`` in the group (each group holds an
    eigenvalue).  ``maybe_zero`` is set when a disc may contain 0.
    """
    flint = _flint()
    arb = flint.arb
    pi = arb.pi()
    los, his, ok, bad, maybe_zero = [], [], [], [], False
    for c, r in zip(discs.centres, discs.radii, strict=True):
        mod = abs(c)
        if not r < mod:
            los.append(arb(0))
            his.append(pi)
            ok.append(False)
            bad.append(False)
            maybe_zero = True
            continue
        a = abs(c.arg())
        delta = (r / mod).asin()
        lo, hi = a - delta, a + delta
        ok.append(bool(lo > theta))
        bad.append(bool(hi < theta))
        los.append(lo if lo > 0 else arb(0))
        his.append(hi if hi < pi else pi)
    groups = _components(discs)
    lo = los[0]
    for x in los[1:]:
        lo = lo.min(x)
    hi = pi
    for g in groups:
        top = his[g[0]]
        for i in g[1:]:
            top = top.max(his[i])
        hi = hi.min(top)
    lo, hi = arb(lo.lower()), arb(hi.upper())
    unstable = [int(i) for g in groups if all(bad[i] for i in g) for i in g]
    if all(ok):
        status = "stable"
    elif unstable:
        status = "unstable"
    else:
        status = "open"
    return {"status": status, "lo": lo, "hi": hi, "unstable": unstable,
            "maybe_zero": maybe_zero}


def _rows(M, n: int, transpose: bool):
    """Gershgorin discs (exact centres, radii incl. the centre's own radius)."""
    flint = _flint()
    acb = flint.acb
    e = M.entries()
    centres, radii = [], []
    for i in range(n):
        d = e[i * n + i]
        c = acb(d.mid())
        r = (d - c).abs_upper()
        for j in range(n):
            if j != i:
                r += (e[j * n + i] if transpose else e[i * n + j]).abs_upper()
        centres.append(c)
        radii.append(r)
    return centres, radii


def _refine_step(M, n: int, radii) -> np.ndarray:
    """``G`` (binary64) with ``V (I + G)`` nearer to the eigenvectors (module docstring)."""
    mid = np.array([complex(z.mid()) for z in M.entries()]).reshape(n, n)
    d = np.diag(mid).copy()
    r = np.array([float(x.upper()) for x in radii])
    gap = d[None, :] - d[:, None]
    near = np.abs(gap) <= 4 * (r[:, None] + r[None, :])
    _, lab = connected_components(csr_matrix(near), directed=False)
    same = lab[:, None] == lab[None, :]
    with np.errstate(all="ignore"):
        F = np.where(same, 0.0, mid / np.where(same, 1.0, gap))
    G = F
    for k in range(lab.max() + 1):
        idx = np.flatnonzero(lab == k)
        if idx.size < 2:
            continue
        sub = mid[np.ix_(idx, idx)]
        shift = np.trace(sub) / idx.size
        sub = sub - shift * np.eye(idx.size)
        scale = float(np.max(np.abs(sub))) or 1.0
        _, W = np.linalg.eig(sub / scale)
        blk = np.eye(n, dtype=complex)
        blk[np.ix_(idx, idx)] = W
        G = G + (blk - np.eye(n)) + F @ (blk - np.eye(n))
    if not np.all(np.isfinite(G)):
        raise ValueError("non-finite refinement")
    return G


def gershgorin(B, V: np.ndarray, precisions, clock, *, theta) -> tuple[Discs | None, dict]:
    """Gershgorin discs of ``V^-1 B V``, refining ``V`` and raising the precision.

    ``B`` is an exact ``flint.arb_mat``; ``V`` a binary64 eigenvector matrix.
    ``clock(need)`` is False once ``need`` more CPU seconds would overrun the budget
    (a step is predicted to cost twice the last one).  Returns the last discs
    and their verdict (:func:`judge`); ``(None, {})`` if ``V`` is singular.
    """
    flint = _flint()
    n = B.nrows()
    Va = flint.acb_mat(V.tolist())
    discs, res, last = None, {}, 0.0
    for p in precisions:
        if discs is not None and not clock(2.0 * last):
            break
        t0 = time.thread_time()
        with flint.ctx.workprec(p):
            Ba = flint.acb_mat(B)
            try:
                M = Va.solve(Ba * Va)
            except (ZeroDivisionError, ValueError):
                return discs, res
            best = None
            for transpose in (False, True):
                cen, rad = _rows(M, n, transpose)
                cand = Discs(cen, rad, p, "Gershgorin discs of a refined modal form")
                got = judge(cand, theta)
                if best is None or got["status"] != "open":
                    best = (cand, got, rad)
                if got["status"] != "open":
                    break
            discs, res, rad = best
            if res["status"] != "open":
                return discs, res
            try:
                G = _refine_step(M, n, _rows(M, n, False)[1])
            except (ValueError, np.linalg.LinAlgError):
                return discs, res
            Va = (Va + Va * flint.acb_mat(G.tolist())).mid()
        last = time.thread_time() - t0
    return discs, res


def arb_eig(B, precisions, clock) -> Discs | None:
    """Discs from ``acb_mat.eig`` (simple, then ``multiple=True``); None if it fails."""
    flint = _flint()
    for p in precisions:
        if not clock():
            return None
        with flint.ctx.workprec(p):
            Ba = flint.acb_mat(B)
            for multiple in (False, True):
                try:
                    E = Ba.eig(multiple=multiple)
                except (ValueError, ZeroDivisionError):
                    continue
                cen = [flint.acb(z.mid()) for z in E]
                rad = [(z - c).abs_upper() for z, c in zip(E, cen, strict=True)]
                if all(x.is_finite() for x in rad):
                    return Discs(cen, rad, p, "acb_mat.eig")
    return None


def charpoly_roots(Q, precisions, clock) -> Discs | None:
    """Discs from the exact characteristic polynomial of the ``fmpq_mat`` ``Q``.

    ``complex_roots`` isolates the distinct roots (certified, with multiplicity);
    each root enclosure appears once per multiplicity.
    """
    flint = _flint()
    if not clock():
        return None
    poly = Q.charpoly()
    with flint.ctx.workprec(max(precisions)):
        try:
            roots = poly.complex_roots()
        except (ValueError, ZeroDivisionError):  # pragma: no cover - flint isolation failure
            return None
        cen, rad = [], []
        for z, mult in roots:
            c = flint.acb(z.mid())
            r = (z - c).abs_upper()
            cen += [c] * mult
            rad += [r] * mult
    if not all(x.is_finite() for x in rad):  # pragma: no cover
        return None
    return Discs(cen, rad, max(precisions), "exact characteristic polynomial, certified roots")
