"""Seeded adversarial matrices with exactly known eigenvalues (helper for the tests).

Every matrix is built in exact integer arithmetic and is exactly representable in
binary floating point, so its eigenvalues are known exactly:

* ``L`` is block upper triangular, scaled by ``2^p`` to integers; its diagonal
  blocks are real eigenvalues ``[l]`` or pairs ``[[a, b], [-b, a]]``
  (eigenvalues ``a +- i b``); entries above the blocks (Jordan-like couplings,
  huge badly balanced blocks) leave the eigenvalues unchanged;
* a similarity ``T = prod (I + m e_i e_j^T)`` with integer ``m`` (unimodular,
  ``T^{-1}`` integer) is applied by exact row and column operations, then a
  symmetric permutation;
* the integer matrix is accepted only if every entry has at most 53 bits; it is
  then multiplied by ``2^(k-p)``, which is exact in binary floating point.

The reference margin ``min |arg lambda| - q pi/2`` is computed with mpmath at 60
digits from the exact eigenvalues; an eigenvalue 0 counts as unstable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mpmath
import numpy as np

mpmath.mp.dps = 60

CATEGORIES = (
    "scaled",
    "near_zero",
    "ill_cond",
    "near_jordan",
    "block_tri",
    "magnitudes",
    "boundary",
)


@dataclass(frozen=True)
class Case:
    """One adversarial matrix with its exact reference."""

    A: np.ndarray
    q: float
    category: str
    margin: float  # exact min |arg lambda| - q pi/2 (rounded to float), -q pi/2 for a zero
    stable: bool  # exact Matignon verdict
    eigs: tuple  # exact eigenvalues as (re, im) Fractions-free integer pairs over 2^p


def _ref_margin(eigs: list[tuple[int, int]], q: float) -> tuple[float, bool]:
    beta = mpmath.mpf(q) * mpmath.pi / 2
    worst = mpmath.inf
    for re, im in eigs:
        psi = mpmath.mpf(0) if re == 0 and im == 0 else abs(mpmath.atan2(im, re))
        worst = min(worst, psi - beta)
    return float(worst), bool(worst > 0)


def _pair(rng, rho: float, theta: float, p: int) -> tuple[int, int]:
    a = int(round(rho * math.cos(theta) * 2**p))
    b = int(round(rho * math.sin(theta) * 2**p))
    if b == 0:
        b = 1
    return a, b


def _angle(rng, q: float, stable: bool, lo: float = 0.02) -> float:
    beta = q * math.pi / 2
    if stable:
        return float(rng.uniform(min(beta + lo, math.pi - 1e-3), math.pi - 1e-3))
    return float(rng.uniform(1e-3, max(beta - lo, 2e-3)))


def _blocks_to_L(blocks: list, n: int) -> tuple[np.ndarray, list, list[tuple[int, int]]]:
    """Integer block-diagonal ``L`` (object dtype), block offsets, exact eigenvalues."""
    L = np.zeros((n, n), dtype=object)
    L[:, :] = 0
    offs, eigs, m = [], [], 0
    for blk in blocks:
        if len(blk) == 1:
            L[m, m] = blk[0]
            eigs.append((blk[0], 0))
            offs.append((m, 1))
            m += 1
        else:
            a, b = blk
            L[m, m], L[m, m + 1], L[m + 1, m], L[m + 1, m + 1] = a, b, -b, a
            eigs += [(a, b), (a, -b)]
            offs.append((m, 2))
            m += 2
    return L, offs, eigs


def _similar(rng, L: np.ndarray, n_ops: int, mult: int) -> np.ndarray:
    """``T L T^{-1}`` for ``T`` a product of integer elementary matrices (exact)."""
    A = L.copy()
    n = A.shape[0]
    for _ in range(n_ops):
        i, j = rng.choice(n, size=2, replace=False)
        m = int(rng.integers(-mult, mult + 1)) or 1
        A[i, :] = A[i, :] + m * A[j, :]  # E A, E = I + m e_i e_j^T
        A[:, j] = A[:, j] - m * A[:, i]  # (E A) E^{-1}
    perm = rng.permutation(n)
    return A[np.ix_(perm, perm)]


def _spectrum_blocks(rng, n, q, p, stable, cat):
    """Diagonal blocks (pairs ``(a, b)`` or reals ``(l,)``) for a category."""
    blocks, m = [], 0
    bad = not stable
    while m < n:
        unstable_here = bad and (m == 0 or rng.random() < 0.1)
        st = not unstable_here
        if cat == "magnitudes":
            rho = 2.0 ** rng.uniform(-12, 12)
        else:
            rho = 2.0 ** rng.uniform(-2, 2)
        if cat == "boundary" and rng.random() < 0.5:
            d = 10 ** rng.uniform(-8, -2) * (1 if st else -1)
            theta = float(np.clip(q * math.pi / 2 + d, 1e-4, math.pi - 1e-4))
        else:
            theta = _angle(rng, q, st)
        if n - m >= 2 and (cat == "boundary" or rng.random() < 0.75):
            blocks.append(_pair(rng, rho, theta, p))
            m += 2
        else:
            blocks.append(((1 if not st else -1) * max(1, int(round(rho * 2**p))),))
            m += 1
    return blocks


def _couple(rng, L, offs, cat, p, jordan_pairs):
    """Add entries above the diagonal blocks (eigenvalues unchanged)."""
    n = L.shape[0]
    if cat == "near_jordan":
        for (m1, s1), (m2, s2) in jordan_pairs:
            for r in range(s1):
                L[m1 + r, m2 + r if s2 == s1 else m2] += 2**p
    elif cat == "block_tri":
        cut = offs[len(offs) // 2][0] if len(offs) > 1 else 0
        if cut:
            e = int(rng.integers(20, 48))
            big = rng.integers(-(2**10), 2**10, size=(cut, n - cut))
            scale = rng.choice([2**e, 1])
            for i in range(cut):
                for j in range(cut, n):
                    L[i, j] = int(big[i, j - cut]) * int(scale) * 2 ** int(rng.integers(0, 8))
    return L


def _jordan_blocks(rng, n, q, p, stable):
    """Repeated or close eigenvalues coupled by 1 (near-Jordan chains)."""
    blocks, pairs = [], []
    m = 0
    while m < n:
        st = stable or (m > 0 and rng.random() < 0.8)
        k = int(rng.integers(2, 5))
        cplx = n - m >= 2 * k and rng.random() < 0.5
        rho = 2.0 ** rng.uniform(-1, 1)
        theta = _angle(rng, q, st, lo=0.05) if cplx else math.pi
        if not st and not cplx:
            theta = 0.0
        delta = 0 if rng.random() < 0.4 else 2.0 ** -rng.uniform(4, 30)
        start = len(blocks)
        for t in range(k):
            if m + (2 if cplx else 1) > n:
                break
            r = rho * (1 + t * delta)
            blocks.append(_pair(rng, r, theta, p) if cplx else (int(round(
                r * 2**p * (1 if theta == 0.0 else -1))),))
            m += 2 if cplx else 1
        pairs += [(start + t, start + t + 1) for t in range(len(blocks) - start - 1)]
    return blocks, pairs


def make_case(rng: np.random.Generator, category: str, n: int, q: float) -> Case | None:
    """One matrix of ``category`` with ``n`` states at order ``q`` (None if too many bits)."""
    stable = bool(rng.random() < 0.7)
    e = int(rng.integers(16, 47))
    p = e if category == "near_zero" else 24
    jordan_pairs: list = []
    if category == "near_jordan":
        blocks, jp = _jordan_blocks(rng, n, q, p, stable)
    else:
        blocks, jp = _spectrum_blocks(rng, n, q, p, stable, category), []
    if category == "near_zero":
        # one real eigenvalue -2^-e, +2^-e or 0 next to eigenvalues of size ~1
        kind = str(rng.choice(["neg", "neg", "neg", "pos", "zero"]))
        blocks.insert(int(rng.integers(len(blocks) + 1)), ({"neg": -1, "pos": 1, "zero": 0}[kind],))
    L, offs, eigs = _blocks_to_L(blocks, sum(len(b) for b in blocks))
    n = L.shape[0]
    jordan_pairs = [(offs[a], offs[b]) for a, b in jp if offs[a][1] == offs[b][1]]
    L = _couple(rng, L, offs, category, p, jordan_pairs)
    if category == "ill_cond":
        n_ops, mult = int(rng.integers(n, 3 * n + 1)), int(2 ** rng.integers(3, 8))
    else:
        n_ops, mult = int(rng.integers(1, 2 * n + 1)), 2
    for _ in range(6):
        A_int = _similar(rng, L, n_ops, mult)
        if max(abs(int(v)) for v in A_int.flat).bit_length() <= 53:
            break
        n_ops = max(1, n_ops // 2)
    else:
        return None
    shift = 0
    if category == "scaled":
        shift = int(rng.choice([-1, 1]) * rng.integers(400, 960))
    A = np.array([[math.ldexp(float(v), shift - p) for v in row] for row in A_int])
    if not np.all(np.isfinite(A)) or not np.any(A):
        return None
    margin, st = _ref_margin(eigs, q)
    return Case(A=A, q=q, category=category, margin=margin, stable=st, eigs=tuple(eigs))


def family(seed: int, n_cases: int, n_max: int = 60) -> list[Case]:
    """``n_cases`` seeded cases, categories in turn, sizes 2..n_max, orders 0.3..1.8."""
    rng = np.random.default_rng(seed)
    out: list[Case] = []
    k = 0
    while len(out) < n_cases:
        cat = CATEGORIES[k % len(CATEGORIES)]
        k += 1
        n = int(rng.integers(2, n_max + 1)) if rng.random() < 0.3 else int(rng.integers(2, 13))
        q = float(rng.uniform(0.3, 1.8))
        case = make_case(rng, cat, n, q)
        if case is not None:
            out.append(case)
    return out
