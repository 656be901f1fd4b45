r"""Exact pre-conditioning of ``A``: balancing and scaling by powers of two.

Every certificate in :mod:`verification` is computed for

.. math::  A_s = c \, T^{-1} A T ,

where ``T`` is the permuted diagonal matrix returned by
:func:`scipy.linalg.matrix_balance` (LAPACK ``xGEBAL``, Parlett & Reinsch 1969;
entries are integer powers of 2), kept only where it lowers
:math:`\|A\|_F`, and ``c`` is a power of 2 with
:math:`\max_{ij} |(A_s)_{ij}| \in [1/2, 1)`, found from the binary exponent of
the largest entry (never from a norm, which overflows above about
:math:`10^{154}`).  Both operations are **exact in floating
point** (barring overflow or underflow): multiplying by a power of two and
permuting change no significant digit.  ``A_s`` is therefore exactly similar to
``c A``; because the stability sector is a cone, :math:`D^q z = A z` and
:math:`D^q z = A_s z` are stable together.

A certificate found for ``A_s`` maps back exactly: for the congruences used in
:mod:`verification._lmi`,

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

__all__ = ["Balanced", "balance", "balance_common", "log2_fro"]


@dataclass(frozen=True, kw_only=True)
class Balanced:
    """Balanced and scaled matrices ``A_s = c T^-1 A T`` (one ``T`` and ``c`` for all)."""

    mats: tuple[np.ndarray, ...]
    T: np.ndarray
    c: float

    def to_original(self, X: np.ndarray) -> np.ndarray:
        """Map a certificate matrix for ``A_s`` to the original coordinates.

        ``X`` may be ``(n, n)`` or a block matrix of ``(k n, k n)``; each ``n x n``
        block is mapped by ``T (.) T^T`` (exact: ``T`` is a permuted diagonal of
        powers of two).
        """
        n = self.T.shape[0]
        k = X.shape[0] // n
        big = np.kron(np.eye(k), self.T)
        return big @ X @ big.T

    def to_original_dual(self, P: np.ndarray) -> np.ndarray:
        """Map a ``P`` of the form ``A^T P + P A`` back: ``T^{-T} P T^{-1}`` (exact)."""
        Tinv = np.zeros_like(self.T.T)
        nz = self.T.T != 0
        Tinv[nz] = 1.0 / self.T.T[nz]
        return Tinv.T @ P @ Tinv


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


def balance(A: np.ndarray) -> Balanced:
    """Balance (LAPACK ``xGEBAL``) where it helps, and scale by a power of 2.

    ``A`` is first scaled so that ``max|a_ij|`` is in ``[1/2, 1)`` (exact), then
    balanced; the balanced matrix is kept only if its Frobenius norm is lower
    (``xGEBAL`` can inflate the norm of block-triangular matrices by many orders
    of magnitude), and the result is scaled again to ``max`` in ``[1/2, 1)``.
    """
    c0 = _pow2_of_max(A)
    A0 = A * c0
    B, T = _keep_if_lower(A0, *_xgebal(A0))
    c1 = _pow2_of_max(B)
    c = c0 * c1
    if not (np.isfinite(c) and c > 0):  # pragma: no cover - needs max|a_ij| near 2^-1074
        c, c1 = c0, 1.0
    return Balanced(mats=(c1 * B,), T=T, c=c)


def balance_common(mats: list[np.ndarray]) -> Balanced:
    """One similarity ``T`` (from the mean matrix) and one scale ``c`` for a list.

    Used for common certificates, which need a single ``X`` for every matrix.
    ``T`` is still a permuted diagonal of powers of two, so ``T^{-1} A_k T`` is
    exact.  ``T`` is kept only if it lowers the largest Frobenius norm of the list.
    """
    c0 = min(_pow2_of_max(M) for M in mats)
    scaled = [M * c0 for M in mats]
    mean = sum(scaled) / len(scaled)
    _, T = _xgebal(mean)
    d = np.abs(T).sum(axis=0)  # column j of T holds one power of two
    perm = np.argmax(np.abs(T), axis=0)
    # T^{-1} M T with T[:, j] = d_j e_{perm_j}: entry (i, j) = M[p_i, p_j] d_j / d_i
    bal = [M[np.ix_(perm, perm)] * (d[None, :] / d[:, None]) for M in scaled]
    if not max(log2_fro(M) for M in bal) < max(log2_fro(M) for M in scaled):
        bal, T = scaled, np.eye(T.shape[0])
    c1 = min(_pow2_of_max(M) for M in bal)
    c = c0 * c1
    if not (np.isfinite(c) and c > 0):  # pragma: no cover
        c, c1 = c0, 1.0
    return Balanced(mats=tuple(c1 * M for M in bal), T=T, c=c)
