"""``certify`` against an independent exact judge, on seeded adversarial families.

The reference is computed here, not by the code under test: for matrices built
with exactly known eigenvalues (integer block-triangular ``L`` under an exact
unimodular similarity, then an exact diagonal similarity by powers of two) from
the eigenvalues themselves; for matrices built in floating point from the exact
characteristic polynomial of the stored binary64 matrix (``fmpq_mat.charpoly``)
with certified complex roots (``fmpq_poly.complex_roots``) at 256 bits.

Families: exact similarity scalings by ``2^+-300 .. 2^+-500`` (entries spanning
more than the binary64 range), near-boundary spectra (``|margin|`` from ``3e-6``
to ``1e-2`` rad), non-normal Jordan-like chains with large couplings, spectra
mixing ``1e-8`` and ``1e8``, exactly-on-boundary spectra (imaginary pairs at order
1, ``a (1 +- i)`` at order 1/2, exact zeros) and clusters of tiny stable
eigenvalues.  Asserted: never "certified" when the truth is not stable, never
"unstable" when the truth is stable with margin above ``1e-4``, a rigorous margin
enclosure that contains the truth, and at most 5 % inconclusive where the true
``|margin|`` exceeds ``1e-6``.
"""

from __future__ import annotations

import math

import flint
import numpy as np
import pytest

from verification import certify

_PREC = 256


def _abs_arg(z):
    """``|arg z|`` of an Arb complex ball away from 0 (no branch-cut trouble)."""
    if z.real < 0:
        return flint.arb.pi() - abs((-z).arg())
    return abs(z.arg())


def _margin_of(roots, q: float) -> tuple[float, float]:
    """Enclosure of ``min |arg| - q pi/2`` over ``(acb, multiplicity)`` roots (0 -> arg 0)."""
    with flint.ctx.workprec(_PREC):
        theta = flint.arb(q) * flint.arb.pi() / 2
        best = None
        for z, _ in roots:
            if z.real == 0 and z.imag == 0:
                a = flint.arb(0)
            else:
                a = _abs_arg(z)
            best = a if best is None else best.min(a)
        m = best - theta
        return float(m.lower()), float(m.upper())


def _exact_roots(A: np.ndarray):
    n = A.shape[0]
    vals = [flint.fmpq(*float(x).as_integer_ratio()) for x in A.flat]
    poly = flint.fmpq_mat(n, n, vals).charpoly()
    with flint.ctx.workprec(_PREC):
        return poly.complex_roots()


def _known_roots(eigs):
    """``(acb, 1)`` from exact ``(re, im, p)``: eigenvalue ``(re + i im) 2^-p``."""
    with flint.ctx.workprec(_PREC):
        return [(flint.acb(flint.arb((re, -p)), flint.arb((im, -p))), 1) for re, im, p in eigs]


# ---------------------------------------------------------------- exact families


def _blocks_matrix(blocks, n):
    """Integer block-diagonal matrix (object dtype) of ``(l,)`` and ``(a, b)`` blocks."""
    L = np.zeros((n, n), dtype=object)
    L[:, :] = 0
    m, eigs = 0, []
    for blk in blocks:
        if len(blk) == 1:
            L[m, m] = blk[0]
            eigs.append((blk[0], 0))
            m += 1
        else:
            a, b = blk
            L[m, m], L[m, m + 1], L[m + 1, m], L[m + 1, m + 1] = a, b, -b, a
            eigs += [(a, b), (a, -b)]
            m += 2
    return L, eigs


def _unimodular(rng, L, n_ops: int):
    """``T L T^-1`` with ``T`` a product of integer elementary matrices (exact)."""
    A = L.copy()
    n = A.shape[0]
    for _ in range(n_ops):
        i, j = rng.choice(n, size=2, replace=False)
        m = int(rng.choice([-1, 1]))
        A[i, :] = A[i, :] + m * A[j, :]
        A[:, j] = A[:, j] - m * A[:, i]
    perm = rng.permutation(n)
    return A[np.ix_(perm, perm)]


def _spectrum(rng, n, q, p, *, delta=None, jordan=False):
    """Blocks of a random spectrum (``delta``: offsets from the sector boundary)."""
    theta, blocks, m = q * math.pi / 2, [], 0
    while m < n:
        if delta is not None:
            ang = theta + delta * float(rng.choice([-1, 1])) if m == 0 else theta + abs(delta)
        else:
            ang = float(rng.uniform(min(theta + 0.05, math.pi - 0.01), math.pi - 0.01))
            if rng.random() < 0.3:
                ang = float(rng.uniform(0.01, max(theta - 0.05, 0.02)))
        rho = 2.0 ** rng.uniform(-1, 1)
        if n - m >= 2 and (jordan or rng.random() < 0.7):
            a, b = round(rho * math.cos(ang) * 2**p), round(rho * math.sin(ang) * 2**p)
            blocks.append((a, max(b, 1)))
            m += 2
            if jordan and n - m >= 2:  # a repeated pair, coupled below
                blocks.append((a, max(b, 1)))
                m += 2
        else:
            blocks.append((round(rho * 2**p) * (1 if ang < theta else -1),))
            m += 1
    return blocks


def _stabilised(b, theta):
    """The block moved to the stable side (left half plane) if it is not there."""
    if len(b) == 1:
        return (-abs(b[0]),)
    a, im = b
    return b if math.atan2(im, a) > theta + 0.05 else (-abs(a) - 1, im)


def _couple_jordan(rng, L, big: int):
    """Large couplings above the diagonal blocks (eigenvalues unchanged)."""
    n = L.shape[0]
    for i in range(n):
        for j in range(i + 2, min(n, i + 4)):
            if rng.random() < 0.5:
                L[i, j] += int(rng.integers(1, 4)) * big
    return L


def _to_float(A_int, p, k=None):
    """``2^-p A_int`` under ``diag(2^k)`` (exact), or None if an entry leaves binary64."""
    n = A_int.shape[0]
    k = np.zeros(n, dtype=int) if k is None else k
    A = np.array([[math.ldexp(float(A_int[i, j]), int(k[i] - k[j]) - p) for j in range(n)]
                  for i in range(n)])
    if max(abs(int(v)) for v in A_int.flat).bit_length() > 53:
        return None
    nz = np.abs(A[A != 0])
    if not np.all(np.isfinite(A)) or nz.min() < 2.0**-1020 or nz.max() > 2.0**1020:
        return None
    return A


def _known(rng, kind: str, n: int, q: float):
    """A known-answer case: ``(A, q, roots)`` or None when the entries do not fit."""
    p = 30
    if kind == "boundary":
        theta = q * math.pi / 2
        a = 2**p
        if q == 1.0:
            head = [(0, a)]
        elif q == 0.5:
            head = [(a, a)]
        else:
            head = [(0,)]
        rest = _spectrum(rng, n - len(head) * len(head[0]), q, p)
        blocks = head + [_stabilised(b, theta) for b in rest]
    elif kind == "near":
        delta = 10.0 ** rng.uniform(-5.5, -2)
        blocks = _spectrum(rng, n, q, p, delta=delta)
    else:
        blocks = _spectrum(rng, n, q, p, jordan=kind == "jordan")
    L, eigs = _blocks_matrix(blocks, sum(len(b) for b in blocks))
    if kind == "jordan":
        L = _couple_jordan(rng, L, 2 ** int(rng.integers(8, 18)))
    A_int = _unimodular(rng, L, int(rng.integers(1, n + 1)))
    k = None
    if kind == "scaled":
        k = rng.choice([-1, 1], n) * rng.integers(300, 501, n)
        k = k // 2 if rng.random() < 0.3 else k
    A = _to_float(A_int, p, k)
    if A is None:
        return None
    return A, q, _known_roots([(re, im, p) for re, im in eigs])


# ------------------------------------------------------- floating-point families


def _orthogonal(rng, n):
    Q, R = np.linalg.qr(rng.standard_normal((n, n)))
    return Q * np.sign(np.diag(R))


def _float_case(rng, kind: str, n: int, q: float):
    """``Q D Q^T`` in binary64 (``Q`` orthogonal, ``D`` real block diagonal)."""
    theta = q * math.pi / 2
    D = np.zeros((n, n))
    i = 0
    if kind == "tiny":  # three stable eigenvalues near 5.7e-6 next to ones of size 1
        D[:3, :3] = np.diag([-5.7e-6, -5.8e-6, -5.9e-6])
        i = 3
    while i < n:
        mag = 2.0 ** rng.uniform(-1, 1)
        if kind == "mixed":
            mag = 10.0 ** (rng.uniform(-8, -7) if rng.random() < 0.5 else rng.uniform(7, 8))
        ang = float(rng.uniform(min(theta + 0.05, math.pi - 0.01), math.pi - 0.01))
        if rng.random() < 0.25:
            ang = float(rng.uniform(0.01, max(theta - 0.05, 0.02)))
        z = mag * complex(math.cos(ang), math.sin(ang))
        if i + 1 < n:
            D[i:i + 2, i:i + 2] = [[z.real, z.imag], [-z.imag, z.real]]
            i += 2
        else:
            D[i, i] = mag * (1 if ang < theta else -1)
            i += 1
    Q = _orthogonal(rng, n)
    A = Q @ D @ Q.T
    return A, q, _exact_roots(A)


def _cases():
    rng = np.random.default_rng(20261223)
    out = []
    orders = (0.5, 1.0, 0.3, 1.5, 1 / 24, 0.8)
    for kind in ("scaled", "near", "jordan", "boundary"):
        got = 0
        while got < 16:
            n = int(rng.integers(2, 11))
            q = orders[got % len(orders)] if kind != "boundary" else (1.0, 0.5, 0.7)[got % 3]
            case = _known(rng, kind, n, q)
            if case is not None:
                out.append((kind, *case))
                got += 1
    for kind in ("mixed", "tiny"):
        for t in range(12):
            out.append((kind, *_float_case(rng, kind, int(rng.integers(4, 9)), orders[t % 6])))
    got = 0
    while got < 3:
        case = _known(rng, ("scaled", "jordan", "near")[got], 50, (0.5, 1.0, 0.8)[got])
        if case is not None:
            out.append(("large", *case))
            got += 1
    return out


@pytest.fixture(scope="module")
def judged():
    rows = []
    for kind, A, q, roots in _cases():
        lo, hi = _margin_of(roots, q)
        rows.append((kind, A, q, (lo, hi), certify(A, q, sdp_max_n=8)))
    return rows


def _show(rows):
    return [(k, A.shape[0], round(q, 4), m, c.verdict, c.reason[:160]) for k, A, q, m, c in rows]


def test_families_are_hard_and_varied(judged):
    kinds = {k for k, *_ in judged}
    assert kinds == {"scaled", "near", "jordan", "boundary", "mixed", "tiny", "large"}
    wide = [A for k, A, *_ in judged if k == "scaled"]
    span = [np.ptp(np.log2(np.abs(A[A != 0]))) for A in wide]
    assert sum(s > 1100 for s in span) >= 4  # beyond any one global scaling
    assert sum(m[1] < 0 for *_, m, _ in judged) >= 15  # truly unstable cases
    assert sum(m[0] > 0 for *_, m, _ in judged) >= 30


def test_never_certified_unless_truly_stable(judged):
    bad = [r for r in judged if r[4].verdict == "certified" and not r[3][0] > 0]
    assert not bad, _show(bad)


def test_never_unstable_when_clearly_stable(judged):
    bad = [r for r in judged if r[4].verdict == "unstable" and r[3][0] > 1e-4]
    assert not bad, _show(bad)


def test_margin_enclosure_contains_the_truth(judged):
    rows = [r for r in judged if r[4].margin_enclosure is not None]
    assert len(rows) >= 5
    bad = [r for r in rows
           if not (r[4].margin_enclosure[0] <= r[3][1] and r[3][0] <= r[4].margin_enclosure[1])]
    assert not bad, _show(bad)


def test_few_inconclusive_where_the_margin_is_resolvable(judged):
    clear = [r for r in judged if r[3][0] > 1e-6 or r[3][1] < -1e-6]
    undecided = [r for r in clear if r[4].verdict == "inconclusive"]
    assert len(clear) >= 60
    assert len(undecided) <= 0.05 * len(clear), _show(undecided)


def test_exactly_on_the_boundary_is_never_certified(judged):
    rows = [r for r in judged if r[0] == "boundary"]
    assert rows and all(r[3][0] <= 0 <= r[3][1] or r[3][1] < 0 for r in rows)
    assert not [r for r in rows if r[4].verdict == "certified"], _show(rows)


def test_similarity_beyond_the_double_range_is_not_certified():
    # S A0 S^-1 with S = diag(2^332, 2^332, 2^-332, 2^-332): exactly similar to A0,
    # whose eigenvalues are about -0.87, -0.17, 1.19, 3.58 (unstable at any order)
    # (this seed was "certified" by the generic SDP when the scaling flushed entries)
    rng = np.random.default_rng(22)
    V = rng.standard_normal((4, 4))
    A0 = V @ np.diag([-0.87, -0.17, 1.19, 3.58]) @ np.linalg.inv(V)
    k = np.array([332, 332, -332, -332])[rng.permutation(4)]
    A = np.ldexp(A0, (k[:, None] - k[None, :]).astype(np.int32))
    assert np.array_equal(np.ldexp(A, (k[None, :] - k[:, None]).astype(np.int32)), A0)
    lo, hi = _margin_of(_exact_roots(A), 1 / 24)
    assert hi < 0
    cert = certify(A, 1 / 24)
    assert cert.verdict == "unstable"
    assert cert.margin_rad < 0


def test_scaling_that_would_lose_entries_is_flagged_not_used():
    from verification.eigen._balance import balance

    A = np.array([[2.0**1000, 2.0**-1000], [2.0**-1000, -1.0]])
    bal = balance(A)
    assert not bal.exact and not bal.spectral and bal.lost == 2
    assert "underflow" in bal.reason
    cert = certify(A, 0.5, verified=False)
    assert cert.verdict == "inconclusive" and "binary64" in cert.reason
    assert cert.details["attempts"] == []
    # a similarity by 2^+-400 (entries over 2^+-800) is undone exactly in exponent space
    k = np.array([400, -400, 0])
    A0 = np.array([[-1.0, 3.0, 0.5], [-2.0, -1.0, 0.25], [1.0, 0.5, -3.0]])
    A = np.ldexp(A0, (k[:, None] - k[None, :]).astype(np.int32))
    bal = balance(A)
    assert bal.exact and np.max(np.abs(bal.mats[0])) < 1
    assert certify(A, 0.5, verified=False).verdict == "certified"


def test_verified_layer_budget_and_bad_input():
    from fsf_opt._errors import InputError

    A = np.array([[-(2.0**1000), 2.0**-1000], [2.0**-1000, -1.0]])  # stable, unscalable
    q = 0.5
    assert certify(A, q, verified=False).verdict == "inconclusive"
    capped = certify(A, q, verified_max_n=1)
    assert capped.verdict == "inconclusive" and "max_n=1" in capped.reason
    full = certify(A, q)
    lo, hi = _margin_of(_exact_roots(A), q)
    assert full.verdict == "certified" and lo > 0
    enc = full.margin_enclosure
    assert enc[0] <= hi and lo <= enc[1] and enc[0] > 0
    assert full.method.startswith("verified enclosure")
    assert full.details["verified"]["wall_s"] >= 0 and "verified_wall_s" in full.checks
    with pytest.raises(InputError, match="verified_max_n"):
        certify(A, q, verified_max_n=0)
    with pytest.raises(InputError, match="verified_seconds"):
        certify(A, q, verified_seconds=-1.0)
