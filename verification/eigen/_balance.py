r"""Exact pre-conditioning of ``A``: balancing and scaling by powers of two.

Every certificate in :mod:`verification` is computed for

.. math::  A_s = c \, T^{-1} A T ,

where ``T`` is a permuted diagonal matrix of integer powers of 2 and ``c`` a power
of 2 with :math:`\max_{ij} |(A_s)_{ij}| \in [1/2, 1)` (found from the binary
exponent of the largest entry, never from a norm, which overflows above about
:math:`10^{154}`).  ``T`` is that of :func:`scipy.linalg.matrix_balance` (LAPACK
``xGEBAL``, Parlett & Reinsch 1969), kept only where it lowers
:math:`\|A\|_F`, when ``c A`` itself is exact; when it is not (the entries of
``A`` span more than the binary64 range, so that any global scaling flushes the
small ones), ``T`` is found by the same Parlett-Reinsch iteration run on the
binary exponents of the entries (:func:`exponent_balance`), which never
overflows, and the global scaling comes after it.

**Exactness is checked, not assumed.**  ``A_s`` is formed entry by entry as
``ldexp(a_ij, k_ij)`` from the original entries, and every entry is verified to
map back exactly (``ldexp(b_ij, -k_ij) == a_ij``, which fails for an entry lost
to overflow, to zero or to a rounded subnormal).  A ``Balanced`` with
``exact=False`` says how many entries were lost; :mod:`verification.eigen._eigen`
then leaves the floating-point test undecided and no certificate is attempted
on ``A_s`` (it is no longer similar to ``A``).  When exact, ``A_s`` is exactly
similar to ``c A``; because the stability sector is a cone, :math:`D^q z = A z`
and :math:`D^q z = A_s z` are stable together.

A certificate found for ``A_s`` maps back exactly: for the congruences used in
:mod:`verification.lmi._lmi`,

.. math::  X = T X_s T^{\mathsf T}
           \quad\Longrightarrow\quad
           \mathcal L(A, X) = c^{-1} (I \otimes T)\, \mathcal L(A_s, X_s)\,
           (I \otimes T)^{\mathsf T},

so ``X`` is a certificate for ``A`` with the same inertia.  The numpy re-check is
done on ``A_s`` (well scaled); the matrix returned to the user is the mapped
``X`` for the original ``A``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["Balanced", "balance", "balance_common", "exponent_balance", "log2_fro", "shifted"]


@dataclass(frozen=True, kw_only=True)
class Balanced:
    """Balanced and scaled matrices ``A_s = c T^-1 A T`` (one ``T`` and ``c`` for all)."""

    mats: tuple[np.ndarray, ...]
    T: np.ndarray
    c: float
    #: every entry of ``mats`` is exactly ``c (T^-1 A T)_ij`` (checked entry by entry)
    exact: bool = True
    #: number of non-zero entries lost to overflow, to zero or to a rounded subnormal
    lost: int = 0
    #: why the scaling is not exact ("" when it is)
    reason: str = ""
    #: the diagonal blocks of the strongly connected components are exact (so the
    #: spectrum is that of ``c A``) even if entries between components were lost
    spectral: bool = True

    def to_original(self, X: np.ndarray) -> np.ndarray:
        """Map a certificate matrix for ``A_s`` to the original coordinates.

        ``X`` may be ``(n, n)`` or a block matrix of ``(k n, k n)``; each ``n x n``
        block is mapped by ``T (.) T^T`` (exact: ``T`` is a permuted diagonal of
        powers of two).  None when the mapped matrix is not representable in
        binary64 (a balancing by powers of two beyond about ``2^+-500``).
        """
        n = self.T.shape[0]
        k = X.shape[0] // n
        big = np.kron(np.eye(k), self.T)
        with np.errstate(all="ignore"):
            out = big @ X @ big.T
        return out if np.all(np.isfinite(out)) else None

    def to_original_dual(self, P: np.ndarray) -> np.ndarray:
        """Map a ``P`` of the form ``A^T P + P A`` back: ``T^{-T} P T^{-1}`` (exact)."""
        Tinv = np.zeros_like(self.T.T)
        nz = self.T.T != 0
        Tinv[nz] = 1.0 / self.T.T[nz]
        with np.errstate(all="ignore"):
            out = Tinv.T @ P @ Tinv
        return out if np.all(np.isfinite(out)) else None


def _pow2_of_max(M: np.ndarray) -> float:
    """Power of two ``c`` with ``c max|M_ij|`` in ``[1/2, 1)`` (1 for a zero matrix).

    Computed from the binary exponent of ``max|M_ij|`` (``frexp``), never from a
    norm, so it neither overflows nor underflows; clamped to the normal range.
    """
    m = float(np.max(np.abs(M))) if M.size else 0.0
    if not np.isfinite(m) or m <= 0:
        return 1.0
    e = math.frexp(m)[1]  # m = f 2^e, f in [1/2, 1)
    return math.ldexp(1.0, int(np.clip(-e, -1022, 1023)))


def log2_fro(M: np.ndarray) -> float:
    """``log2 ||M||_F`` computed without overflow or underflow (``-inf`` for 0)."""
    c = _pow2_of_max(M)
    f = float(np.linalg.norm(M * c, "fro"))
    return math.log2(f) - math.log2(c) if f > 0 else -math.inf


def _xgebal(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.linalg.matrix_balance``; ``(M, I)`` if its scale factors are not finite."""
    with np.errstate(all="ignore"):
        B, T = sla.matrix_balance(M, permute=True, scale=True)
    if not (np.all(np.isfinite(B)) and np.all(np.isfinite(T))):
        return M, np.eye(M.shape[0])
    return B, T


def _keep_if_lower(M: np.ndarray, B: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Balanced ``(B, T)`` if balancing lowers ``||.||_F``, else ``(M, I)``."""
    if log2_fro(B) < log2_fro(M):
        return B, T
    return M, np.eye(M.shape[0])


def _lost_mask(M: np.ndarray, K) -> tuple[np.ndarray, np.ndarray]:
    K = np.asarray(K, dtype=np.int64)
    with np.errstate(all="ignore"):
        B = np.ldexp(M, np.clip(K, -4000, 4000).astype(np.int32))
        ok = np.isfinite(B) & (np.ldexp(B, np.clip(-K, -4000, 4000).astype(np.int32)) == M)
    return B, ~ok


def _between_components(M: np.ndarray, lost: np.ndarray) -> bool:
    """Whether every lost entry joins two different strongly connected components."""
    _, lab = connected_components(csr_matrix(M != 0), directed=True, connection="strong")
    i, j = np.nonzero(lost)
    return bool(np.all(lab[i] != lab[j]))


def shifted(M: np.ndarray, K) -> tuple[np.ndarray, int]:
    """``ldexp(M, K)`` entry by entry and the number of non-zero entries it loses.

    An entry is lost when it overflows, or underflows to zero or to a rounded
    subnormal: exactly when ``ldexp(result, -K)`` does not give it back (scaling
    up is exact below overflow, so the round trip fails only for a lost entry).
    """
    B, lost = _lost_mask(M, K)
    return B, int(np.count_nonzero(lost))


def _exponent(x: float) -> int:
    """``e`` with ``|x| = f 2^e``, ``f`` in ``[1/2, 1)`` (``x != 0``)."""
    return math.frexp(x)[1]


def _perm_exponents(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``perm, e`` with ``T[:, j] = 2^(e_j - 1) e_{perm_j}`` (``T`` a permuted diagonal)."""
    perm = np.argmax(np.abs(T), axis=0)
    e = np.frexp(np.abs(T[perm, np.arange(T.shape[0])]))[1].astype(np.int64)
    return perm, e


def _log2_sum(x: np.ndarray) -> float:
    """``log2 sum 2^x`` over the finite entries of ``x`` (``-inf`` if none)."""
    fin = x[np.isfinite(x)]
    if not fin.size:
        return -math.inf
    m = float(np.max(fin))
    return m + math.log2(float(np.sum(np.exp2(fin - m))))


def exponent_balance(A: np.ndarray, *, sweeps: int = 40) -> np.ndarray:
    """Integer exponents ``d`` of a balancing ``T = diag(2^d)``, found in exponent space.

    The Parlett-Reinsch iteration (as LAPACK ``xGEBAL``: scale row and column
    ``i`` by ``2^-delta`` and ``2^delta`` to equalise their off-diagonal 1-norms,
    where that lowers their sum by 5 %) run on ``log2 |a_ij|``, so it neither
    overflows nor underflows whatever the range of the entries.  ``T^-1 A T`` has
    entries ``a_ij 2^(d_j - d_i)``.  ``d`` is centred so that ``2^d`` is finite.
    """
    n = A.shape[0]
    L = np.full((n, n), -np.inf)
    nz = A != 0
    np.fill_diagonal(nz, False)
    L[nz] = np.log2(np.abs(A[nz]))
    d = np.zeros(n)
    drop = math.log2(0.95)
    for _ in range(sweeps):
        changed = False
        for i in range(n):
            C = _log2_sum(L[:, i] + d[i] - d)
            R = _log2_sum(L[i, :] - d[i] + d)
            if not (math.isfinite(C) and math.isfinite(R)):
                continue
            delta = float(np.round((R - C) / 2))
            if delta and np.logaddexp2(C + delta, R - delta) < np.logaddexp2(C, R) + drop:
                d[i] += delta
                changed = True
        if not changed:
            break
    d = d.astype(np.int64)
    return d - (int(d.max()) + int(d.min())) // 2 if n else d


def _global(B: np.ndarray) -> int:
    """Exponent ``g`` with ``2^g max|b_ij|`` in ``[1/2, 1)``, clamped to the normal range."""
    m = float(np.max(np.abs(B))) if B.size else 0.0
    if not np.isfinite(m) or m <= 0:
        return 0
    return int(np.clip(-_exponent(m), -1022, 1023))


def _lost_reason(A: np.ndarray, lost: int) -> str:
    nz = np.abs(A[A != 0])
    lo, hi = _exponent(float(nz.min())), _exponent(float(nz.max()))
    return (
        f"the non-zero entries of A span 2^{lo - 1} to 2^{hi}, more than binary64 holds "
        f"even after exact power-of-two balancing: {lost} of them would overflow or be "
        "lost to underflow, so the scaled matrix would not be similar to A"
    )


def _by_exponents(A: np.ndarray) -> Balanced:
    """Balance in exponent space first, then scale globally (entries beyond one scaling)."""
    n = A.shape[0]
    d = exponent_balance(A)
    K = d[None, :] - d[:, None]
    with np.errstate(all="ignore"):
        approx = np.ldexp(np.abs(A), np.clip(K, -4000, 4000).astype(np.int32))
    g = _global(np.where(np.isfinite(approx), approx, np.finfo(float).max))
    B, lost = shifted(A, K + g)
    with np.errstate(over="ignore"):
        T = np.diag(np.ldexp(1.0, np.clip(d, -1100, 1100).astype(np.int32)))
    if lost == 0 and not np.all(np.isfinite(T)):  # pragma: no cover - |d| > 1023
        lost = n
    reason = _lost_reason(A, lost) if lost else ""
    return Balanced(mats=(B,), T=T, c=math.ldexp(1.0, g), exact=lost == 0, lost=lost,
                    reason=reason, spectral=lost == 0)


def balance(A: np.ndarray) -> Balanced:
    """Balance where it helps and scale by a power of 2, exactly (module docstring).

    When ``c0 A`` (``c0`` from the largest entry) is exact, ``c0 A`` is balanced by
    LAPACK ``xGEBAL``; the balanced matrix is kept only if its Frobenius norm is
    lower (``xGEBAL`` can inflate the norm of block-triangular matrices by many
    orders of magnitude), and the result is scaled again to ``max`` in
    ``[1/2, 1)``.  ``A_s`` is rebuilt from ``A`` with one power of two per entry
    and checked to be exact.  Otherwise :func:`exponent_balance` is used.
    """
    g0 = _global(A)
    A0, lost0 = shifted(A, np.full(A.shape, g0))
    if lost0:
        return _by_exponents(A)
    B, T = _keep_if_lower(A0, *_xgebal(A0))
    perm, e = _perm_exponents(T)
    P = A[np.ix_(perm, perm)]
    K = g0 + e[None, :] - e[:, None]
    g1 = _global(shifted(P, K)[0])
    Bs, lost = _lost_mask(P, K + g1)
    if not np.any(lost):
        return Balanced(mats=(Bs,), T=T, c=math.ldexp(1.0, g0 + g1))
    # LAPACK's scaling pushed entries below the binary64 range (typically couplings
    # between diagonal blocks that balancing shrinks): harmless for the spectrum
    # when they join different components, but the matrix is no longer similar
    n_lost = int(np.count_nonzero(lost))
    if _between_components(P, lost):
        why = (f"balancing would lose {n_lost} entries between strongly connected "
               "components to underflow; the spectrum is kept but the balanced matrix "
               "is not similar to A")
        return Balanced(mats=(Bs,), T=T, c=math.ldexp(1.0, g0 + g1), exact=False,
                        lost=n_lost, reason=why, spectral=True)
    g1 = _global(A0)
    return Balanced(mats=(shifted(A, np.full(A.shape, g0 + g1))[0],), T=np.eye(A.shape[0]),
                    c=math.ldexp(1.0, g0 + g1))


def balance_common(mats: list[np.ndarray]) -> Balanced:
    """One similarity ``T`` (from the mean matrix) and one scale ``c`` for a list.

    Used for common certificates, which need a single ``X`` for every matrix.
    ``T`` is still a permuted diagonal of powers of two, so ``T^{-1} A_k T`` is
    exact; this is checked entry by entry (``exact`` False, with the number of
    lost entries, when it cannot be kept).  ``T`` is kept only if it lowers the
    largest Frobenius norm of the list.
    """
    g0 = min(_global(M) for M in mats)
    scaled = [shifted(M, np.full(M.shape, g0))[0] for M in mats]
    mean = sum(scaled) / len(scaled)
    _, T = _xgebal(mean)
    perm, e = _perm_exponents(T)
    K = g0 + e[None, :] - e[:, None]
    bal = [shifted(M[np.ix_(perm, perm)], K)[0] for M in mats]
    if not max(log2_fro(M) for M in bal) < max(log2_fro(M) for M in scaled):
        perm, K, T = np.arange(T.shape[0]), np.full(K.shape, g0), np.eye(T.shape[0])
        bal = scaled
    g1 = min(_global(M) for M in bal)
    out = [shifted(M[np.ix_(perm, perm)], K + g1) for M in mats]
    lost = sum(k for _, k in out)
    reason = _lost_reason(mats[int(np.argmax([k for _, k in out]))], lost) if lost else ""
    return Balanced(mats=tuple(B for B, _ in out), T=T, c=math.ldexp(1.0, g0 + g1),
                    exact=lost == 0, lost=lost, reason=reason, spectral=lost == 0)
