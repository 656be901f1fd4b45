r"""Accurate residual and approximate-inverse bound for the modal perturbation test.

:mod:`verification.modal._modal` needs a rigorous upper bound of
:math:`\|E\|_2 = \|T^{-1} R\|_2`, :math:`R = A_s T - T \Lambda`, for the stored
floating-point ``T`` and :math:`\Lambda`.  The classical bound
:math:`(\|\hat R\|_F + \gamma_{n+2}\||A_s||T| + |T||\Lambda|\|_F)/\sigma_{\min}(T)`
is dominated, for an ill-conditioned ``T`` (``cond(T)`` above about :math:`10^6`),
by the rounding allowance of computing ``R`` in double precision, not by ``R``
itself.  This module removes that allowance in two steps.

**Residual in error-free pieces** (:func:`accurate_residual`).  Each factor of a
product ``X Y`` (inner dimension ``m``) is split by Rump's extraction
(Rump, Ogita, Oishi 2008, Lemma 3.3): for :math:`\sigma = 2^{e+s}` and
:math:`|p| \le 2^e`, :math:`q = fl(fl(\sigma + p) - \sigma)` is a multiple of
:math:`2^{e+s-53}`, :math:`|q| \le 2^{e+1}`, and :math:`p - q` is exact.  With
``e`` per row of ``X`` and per column of ``Y`` and split widths
:math:`s_X + s_Y \ge 55 + \lceil\log_2 m\rceil`, every partial sum of a product of
slices is a multiple of the product of the two grids and below :math:`2^{53}`
grid units, hence **exact** whatever the summation order of the BLAS (Ozaki,
Ogita, Oishi, Rump 2012; the argument needs a classical, non-Strassen ``gemm``,
which OpenBLAS and MKL ``dgemm`` are, and no underflow, which is checked).
With slices :math:`X = X_1 + X_2 + X_3`, :math:`Y = Y_1 + Y_2 + Y_3`,

.. math::  XY = X_1Y_1 + X_1Y_2 + X_2Y_1
           + [X_1 Y_3 + X_2 (Y - Y_1) + X_3 Y],

the first three exact, the bracket computed in floating point with error at most
:math:`\gamma_m(\|X_1\|_F\|Y_3\|_F + \|X_2\|_F\|Y-Y_1\|_F + \|X_3\|_F\|Y\|_F)`
(:math:`X_3, Y_3` are :math:`2^{-40}` smaller than ``X``, ``Y``).  ``R`` is the sum of
these pieces for :math:`A_s T` and, negated, for :math:`T\Lambda`, formed by the
cascaded error-free summation ``Sum2`` (Ogita, Rump, Oishi 2005, Prop. 4.5),
whose error is at most :math:`u|S| + \gamma_{k-1}^2 \sum|p_i|` for ``k``
pieces.  The allowance on ``R`` is thus about :math:`u\|R\|` instead of
:math:`n u \||A_s||T|\|`.

**Approximate inverse** (:func:`inverse_bound`).  With ``Y`` a computed inverse of
``T``, :math:`\theta \ge \|I - YT\|_2` is bounded from
:math:`fl(YT)` and :math:`\gamma_n\|Y\|_F\|T\|_F`, or, when that allowance is
above :math:`10^{-3}`, from :math:`I - YT` formed in error-free pieces as above;
if :math:`\theta < 1`, ``YT`` and hence ``T`` are invertible and

.. math::  \|T^{-1}R\|_2 = \|(YT)^{-1} Y R\|_2 \le \frac{\|YR\|_2}{1-\theta},

with :math:`\|YR\|_2 \le \|fl(Y\hat R)\|_F + \gamma_n\|Y\|_F\|\hat R\|_F
+ \|Y\|_F\|R - \hat R\|_F`.  ``Y R`` sees the actual direction of ``R``, which
is far from the worst one :math:`1/\sigma_{\min}(T)` assumes.  Every computed
Frobenius norm is inflated by :math:`1 + 10^{-8}` (its own rounding is
:math:`O(nu)`).

References
----------
S. M. Rump, T. Ogita, S. Oishi, "Accurate floating-point summation part I:
faithful rounding", SIAM J. Sci. Comput. 31 (2008) 189-224.
T. Ogita, S. M. Rump, S. Oishi, "Accurate sum and dot product", SIAM J. Sci.
Comput. 26 (2005) 1955-1988.
K. Ozaki, T. Ogita, S. Oishi, S. M. Rump, "Error-free transformations of matrix
multiplication by using fast routines of matrix multiplication and its
applications", Numer. Algorithms 59 (2012) 95-118.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["accurate_residual", "gamma", "inverse_bound", "split_product"]

_U = np.finfo(np.float64).eps / 2
_INFL = 1.0 + 1e-8
#: Smallest binary exponent of a slice grid product kept clear of underflow.
_MIN_EXP = -960


def gamma(k: int) -> float:
    """Higham's :math:`\\gamma_k = k u / (1 - k u)`."""
    return k * _U / (1.0 - k * _U)


def _fro(M: np.ndarray) -> float:
    """Frobenius norm, inflated for its own rounding."""
    return float(np.linalg.norm(M.reshape(-1))) * _INFL


def _exponents(M: np.ndarray, axis: int) -> np.ndarray:
    """``e`` with ``max |M| <= 2^e`` along ``axis`` (0 where the slice is zero)."""
    big = np.max(np.abs(M), axis=axis, keepdims=True)
    _, e = np.frexp(np.where(big > 0, big, 1.0))  # big = f 2^e, f in [1/2, 1)
    return e.astype(np.int64)


def _extract(M: np.ndarray, axis: int, s: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Rump's extraction ``M = Q + (M - Q)`` (both exact) with ``Q`` on a grid.

    Returns ``Q``, ``M - Q`` and the smallest grid exponent ``e + s - 53``.
    """
    e = _exponents(M, axis)
    sigma = np.ldexp(1.0, e + s)
    Q = (sigma + M) - sigma
    return Q, M - Q, int(np.min(e)) + s - 53


def split_product(X: np.ndarray, Y: np.ndarray) -> tuple[list[np.ndarray], float] | None:
    """Pieces whose sum is ``X @ Y`` up to a rigorous Frobenius-norm error.

    Parameters
    ----------
    X, Y : ndarray
        Conformable real matrices (or stacks of matrices, as for ``@``).

    Returns
    -------
    (pieces, err) or None
        ``X @ Y = sum(pieces) + D`` with ``||D||_F <= err``; the first three
        pieces are exact products of slices (module docstring).  None if a
        slice grid could underflow (the caller then falls back).
    """
    m = X.shape[-1]
    s = (56 + max(1, math.ceil(math.log2(max(m, 2))))) // 2 + 1  # 2 s >= 55 + log2 m
    X1, Xr, gx1 = _extract(X, -1, s)
    X2, X3, gx2 = _extract(Xr, -1, s)
    Y1, Yr, gy1 = _extract(Y, -2, s)
    Y2, Y3, gy2 = _extract(Yr, -2, s)
    if min(gx1, gx2) + min(gy1, gy2) < _MIN_EXP:
        return None
    pieces = [X1 @ Y1, X1 @ Y2, X2 @ Y1, X1 @ Y3, X2 @ Yr, X3 @ Y]
    err = gamma(m) * (_fro(X1) * _fro(Y3) + _fro(X2) * _fro(Yr) + _fro(X3) * _fro(Y)) * _INFL
    return pieces, err


def _sum2(pieces: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """Cascaded error-free summation; returns the sum and ``gamma_{k-1}^2 sum ||p||_F``."""
    s = pieces[0].copy()
    comp = np.zeros_like(s)
    for p in pieces[1:]:
        t = s + p
        z = t - s
        comp += (s - (t - z)) + (p - z)
        s = t
    k = len(pieces)
    return s + comp, gamma(k - 1) ** 2 * sum(_fro(p) for p in pieces) * _INFL


def accurate_residual(
    As: np.ndarray, T: np.ndarray, blocks: list[tuple[slice, np.ndarray]]
) -> tuple[np.ndarray, float] | None:
    """``R = As T - T Lambda`` with a rigorous bound of ``||R - R_hat||_F``.

    Parameters
    ----------
    As, T : (n, n) ndarray
    blocks : list of (slice, ndarray)
        The diagonal blocks of ``Lambda`` with the column range of each.

    Returns
    -------
    (R_hat, err) or None
        None when the splitting could underflow.
    """
    first = split_product(As, T)
    if first is None:
        return None
    pieces, err = first
    # T Lambda block by block, stacked by block size (one batched product per size)
    neg = [np.zeros_like(T) for _ in range(6)]
    sizes = sorted({b.shape[0] for _, b in blocks})
    for m in sizes:
        group = [(sl, b) for sl, b in blocks if b.shape[0] == m]
        Tb = np.stack([T[:, sl] for sl, _ in group])
        Lb = np.stack([b for _, b in group])
        got = split_product(Tb, Lb)
        if got is None:
            return None
        parts, e = got
        err += e
        for acc, part in zip(neg, parts, strict=True):
            for k, (sl, _) in enumerate(group):
                acc[:, sl] = -part[k]
    R, e_sum = _sum2(pieces + neg)
    err += _U * _fro(R) + e_sum
    return R, err * _INFL


def inverse_bound(T: np.ndarray, R: np.ndarray, r_err: float) -> dict:
    """Rigorous bound of ``||T^{-1} R||_2`` from a computed inverse ``Y`` of ``T``.

    Parameters
    ----------
    T, R : (n, n) ndarray
        Basis and computed residual ``R_hat``.
    r_err : float
        Bound of ``||R - R_hat||_F``.

    Returns
    -------
    dict
        ``theta`` (bound of ``||I - Y T||_2``; ``T`` is invertible if below 1),
        ``YR_norm`` (bound of ``||Y R||_2``) and ``E_bound``
        (``YR_norm / (1 - theta)``, ``inf`` if ``theta >= 1``).
    """
    n = T.shape[0]
    try:
        Y = np.linalg.inv(T)
    except np.linalg.LinAlgError:
        return {"theta": math.inf, "YR_norm": math.inf, "E_bound": math.inf}
    if not np.all(np.isfinite(Y)):
        return {"theta": math.inf, "YR_norm": math.inf, "E_bound": math.inf}
    ny, nt = _fro(Y), _fro(T)
    theta = (_fro(np.eye(n) - Y @ T) * (1 + 2 * _U) + gamma(n) * ny * nt) * _INFL
    if theta > 1e-3:  # the rounding allowance dominates: form I - Y T error-free
        got = split_product(Y, T)
        if got is not None:
            pieces, err = got
            F, e_sum = _sum2([np.eye(n)] + [-p for p in pieces])
            theta = min(theta, (_fro(F) * (1 + 2 * _U) + err + e_sum) * _INFL)
    yr = (_fro(Y @ R) + gamma(n) * ny * _fro(R) + ny * r_err) * _INFL
    bound = yr / (1.0 - theta) if theta < 1 else math.inf
    return {"theta": float(theta), "YR_norm": float(yr), "E_bound": float(bound)}
