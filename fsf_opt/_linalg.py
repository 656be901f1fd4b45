"""Dense linear-algebra kernels shared by every layer: the real Schur form, the
Lyapunov solve from it, a recursive blocked solver of the quasi-triangular
Sylvester equation, and the remembered generalised symmetric eigenproblem of a
structure (private).

LAPACK ``dtrsyl`` solves ``op(A) X + X op(B) = C`` (``A``, ``B`` upper
quasi-triangular, i.e. real Schur forms) one 1x1 or 2x2 block at a time, with
level-2 BLAS; at a few hundred states with many complex pairs (lightly damped
modes) this dominates the Lyapunov solves of the index.  The recursive
formulation of Jonsson and Kagstrom [1]_ splits the larger of ``A`` and ``B``
in two (never inside a 2x2 block), solves the two half-size problems and couples
them with one matrix product, so that nearly all the work is level-3 BLAS
(``GEMM``); the leaves are ``dtrsyl`` itself.  The arithmetic is the same
back-substitution in a different order, so the result agrees with ``dtrsyl`` to
rounding.

``dtrsyl`` may scale the right-hand side to avoid overflow (``scale < 1``); the
recursion does not propagate such a scale, so when any leaf reports one the whole
problem is re-solved by a single unblocked ``dtrsyl`` call.

References
----------
.. [1] I. Jonsson, B. Kagstrom, "Recursive blocked algorithms for solving triangular
   systems - Part I: one-sided and coupled Sylvester-type matrix equations", ACM
   Trans. Math. Softw. 28(4), 392-415, 2002.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from fsf_opt._errors import SolverError

#: Below this size (rows plus columns of ``X``) a block is handed to ``dtrsyl``.
LEAF = 128


class _Scaled(Exception):
    """A leaf ``dtrsyl`` call scaled its right-hand side."""


def _split(T: np.ndarray) -> int:
    """A split index near the middle of ``T`` that does not cut a 2x2 block."""
    k = T.shape[0] // 2
    if T[k, k - 1] != 0.0:
        k += 1
    return k


def _leaf(A, B, C, trana, tranb, flag):
    X, scale, info = sla.lapack.dtrsyl(A, B, C, trana=trana, tranb=tranb)
    if info < 0:  # pragma: no cover - argument error inside LAPACK
        raise SolverError(f"dtrsyl failed with info = {info}")
    if scale != 1.0:
        raise _Scaled
    flag[0] = max(flag[0], int(info))
    return X


def _solve(A, B, C, trana, tranb, flag):
    """``op(A) X + X op(B) = C`` by recursion (module docstring)."""
    na, nb = A.shape[0], B.shape[0]
    if na + nb <= LEAF or (na < 2 and nb < 2):
        return _leaf(A, B, C, trana, tranb, flag)
    if na >= nb and na >= 2:
        k = _split(A)
        if k >= na:
            return _leaf(A, B, C, trana, tranb, flag)
        A11, A12, A22 = A[:k, :k], A[:k, k:], A[k:, k:]
        if trana == "N":  # A11 X1 + A12 X2 = ..., A22 X2 = ...
            X2 = _solve(A22, B, C[k:], trana, tranb, flag)
            X1 = _solve(A11, B, C[:k] - A12 @ X2, trana, tranb, flag)
        else:             # A11' X1 = ..., A12' X1 + A22' X2 = ...
            X1 = _solve(A11, B, C[:k], trana, tranb, flag)
            X2 = _solve(A22, B, C[k:] - A12.T @ X1, trana, tranb, flag)
        return np.vstack([X1, X2])
    k = _split(B)
    if k >= nb:
        return _leaf(A, B, C, trana, tranb, flag)
    B11, B12, B22 = B[:k, :k], B[:k, k:], B[k:, k:]
    if tranb == "N":      # X1 B11 = ..., X1 B12 + X2 B22 = ...
        X1 = _solve(A, B11, C[:, :k], trana, tranb, flag)
        X2 = _solve(A, B22, C[:, k:] - X1 @ B12, trana, tranb, flag)
    else:                 # X1 B11' + X2 B12' = ..., X2 B22' = ...
        X2 = _solve(A, B22, C[:, k:], trana, tranb, flag)
        X1 = _solve(A, B11, C[:, :k] - X2 @ B12.T, trana, tranb, flag)
    return np.hstack([X1, X2])


def trsyl(A: np.ndarray, B: np.ndarray, C: np.ndarray, *, trana: str = "N",
          tranb: str = "N") -> tuple[np.ndarray, float, int]:
    """Solve ``op(A) X + X op(B) = scale * C`` for quasi-triangular ``A``, ``B``.

    A drop-in for ``scipy.linalg.lapack.dtrsyl(A, B, C, trana=, tranb=)`` (``isgn = +1``).

    Parameters
    ----------
    A : (n, n) ndarray
        Upper quasi-triangular (standardised real Schur form).
    B : (k, k) ndarray
        Upper quasi-triangular.
    C : (n, k) ndarray
        Right-hand side.
    trana, tranb : {"N", "T"}
        ``op(A) = A`` or ``A'``; likewise for ``B``.

    Returns
    -------
    X : (n, k) ndarray
    scale : float
        As ``dtrsyl``'s (1.0 unless the unblocked fallback had to scale).
    info : int
        0, or 1 when eigenvalues of ``op(A)`` and ``-op(B)`` are close (a perturbed
        solution was used, as ``dtrsyl`` reports).
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    C = np.asarray(C, dtype=np.float64)
    try:
        flag = [0]
        return _solve(A, B, C, trana, tranb, flag), 1.0, flag[0]
    except _Scaled:
        X, scale, info = sla.lapack.dtrsyl(A, B, C, trana=trana, tranb=tranb)
        return X, float(scale), int(info)


def real_schur(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real Schur form ``A = U T U'`` (standardised: the eigenvalues' real parts are
    exactly ``diag(T)``, LAPACK dgees)."""
    T, U = sla.schur(A, output="real")
    return T, U


def lyap_from_schur(T: np.ndarray, U: np.ndarray, W: np.ndarray, *, adjoint: bool
                    ) -> np.ndarray:
    """Solve ``A' X + X A + W = 0`` (``adjoint``) or ``A X + X A' + W = 0`` from the
    Schur form ``A = U T U'`` (Bartels-Stewart with :func:`trsyl`); the symmetrised
    solution."""
    Wt = U.T @ W @ U
    trana, tranb = ("T", "N") if adjoint else ("N", "T")
    Xt, scale, info = trsyl(T, T, -Wt, trana=trana, tranb=tranb)
    if info < 0:  # pragma: no cover - argument error inside LAPACK
        raise SolverError(f"dtrsyl failed with info = {info}")
    X = U @ (Xt / scale) @ U.T
    return 0.5 * (X + X.T)


def digest(*arrays: np.ndarray) -> bytes:
    """A digest of float arrays (shapes and bytes): the key of a remembered result."""
    import hashlib

    h = hashlib.blake2b(digest_size=20)
    for X in arrays:
        X = np.ascontiguousarray(X, dtype=np.float64)
        h.update(repr(X.shape).encode())
        h.update(X.tobytes())
    return h.digest()


_EIGH_CACHE: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
#: Eigen-decompositions kept (a 2040-DOF ``eigh`` takes seconds; the problem loader's
#: modal damping and every realised plant need the same one).
_EIGH_CACHE_SIZE = 4


def generalized_modes(K: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``eigh(K, M)``: eigenvalues and mass-normalised modes, remembered by a digest of
    ``K`` and ``M`` (copies are returned)."""
    key = digest(K, M)
    if key not in _EIGH_CACHE:
        if len(_EIGH_CACHE) >= _EIGH_CACHE_SIZE:
            _EIGH_CACHE.clear()
        _EIGH_CACHE[key] = sla.eigh(K, M)
    lam, phi = _EIGH_CACHE[key]
    return lam.copy(), phi.copy()
