"""Accurate Lyapunov solves with computed error bounds (the index ``J = trace(P X0)``).

A realised loop mixes structural modes of ``1e-1 .. 1e5`` rad/s with Oustaloup filter
poles spread over the whole band (``1e-3 .. 1e7`` rad/s and more), so ``A_cl`` has
entries of very different sizes.  Solving ``A' P + P A + W = 0`` in those coordinates
loses every digit of ``J`` (``J = -12620`` for a stable loop with true
``J = 1306``).  This module

1. **balances** the matrix, ``A_b = D^-1 A D`` with ``D`` a diagonal of powers of two
   (LAPACK ``dgebal`` without permutation, [1]_): exact in floating point, and every
   index is unchanged (``P_b = D P D``, ``W_b = D W D``, ``X0_b = D^-1 X0 D^-1``);
2. solves both Lyapunov equations from one real Schur form of ``A_b`` (Bartels-Stewart,
   ``dtrsyl``);
3. corrects ``J`` by the **dual-weighted residual**, exact in exact arithmetic::

       J_true - trace(P X0) = trace(R_P Y_true),   R_P = A'P + PA + W,
       A Y + Y A' + X0 = 0,

   so ``J = trace(P X0) + trace(R_P Y)`` leaves the error ``trace(R_P (Y_true - Y))``,
   a product of the two residuals, bounded by ``h ||R_P||_2 ||R_Y||_*`` with
   ``h = ||H||_2``, ``A'H + HA + I = 0`` (the inverse Lyapunov operator is a positive
   map, so its induced 2-norm is ``||H||_2`` exactly, [2]_);
4. bounds the rounding of the residuals themselves elementwise
   (``|dR| <= gamma_(n+2) (2 |A'||P| + |W|)``, [3]_ Sec. 3.5), and, when the bound is
   not below the tolerance, recomputes the residuals in ``np.longdouble`` and refines
   ``P`` and ``Y`` with the same Schur form (iterative refinement).

The bound is a first-principles bound on ``|J_true - J|`` given the computed
``P, Y, H``; the only estimate in it is the safety factor on ``h`` (from ``H``'s own
residual, see :func:`operator_norm_bound`).

References
----------
.. [1] B. N. Parlett, C. Reinsch, "Balancing a matrix for calculation of eigenvalues
   and eigenvectors", Numer. Math. 13, 293-304, 1969.
.. [2] G. Hewer, C. Kenney, "The sensitivity of the stable Lyapunov equation", SIAM
   J. Control Optim. 26(2), 321-344, 1988.
.. [3] N. J. Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., SIAM,
   2002.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from fsf_opt._errors import SolverError
from fsf_opt._linalg import trsyl

__all__ = [
    "SchurFactor",
    "IndexResult",
    "schur_factor",
    "solve",
    "residual",
    "operator_norm_bound",
    "trace_index",
    "eigen_radii",
]

_U64 = np.finfo(np.float64).eps / 2
_ULD = float(np.finfo(np.longdouble).eps) / 2
#: Eigenvalues closer than this many normal-matrix error radii to the stability
#: boundary get their own condition number (``dtrsen``).
_KAPPA_CHECK = 1e4


def _gamma(k: int, u: float) -> float:
    """``gamma_k = k u / (1 - k u)`` (Higham's rounding constant), slightly inflated."""
    return 1.01 * k * u / (1.0 - k * u)


@dataclass(frozen=True)
class SchurFactor:
    """Balanced real Schur form ``D^-1 A D = A_b = U T U'``.

    Attributes
    ----------
    A : ndarray
        The balanced matrix ``A_b``.
    d : ndarray
        Diagonal of ``D`` (powers of two).
    T, U : ndarray
        Real Schur form of ``A_b``.
    """

    A: np.ndarray
    d: np.ndarray
    T: np.ndarray
    U: np.ndarray

    def to_balanced(self, X: np.ndarray, *, weight: bool) -> np.ndarray:
        """``D X D`` for a weight (``weight=True``), ``D^-1 X D^-1`` for a covariance."""
        s = self.d if weight else 1.0 / self.d
        return X * s[:, None] * s[None, :]

    def from_balanced(self, X: np.ndarray, *, weight: bool) -> np.ndarray:
        """Inverse of :meth:`to_balanced` (``P = D^-1 P_b D^-1``, ``Y = D Y_b D``)."""
        s = 1.0 / self.d if weight else self.d
        return X * s[:, None] * s[None, :]

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues read off ``T`` (complex)."""
        n = self.T.shape[0]
        lam = np.diag(self.T).astype(complex)
        for i in np.flatnonzero(np.diag(self.T, -1) != 0):
            if i + 1 < n:
                im = np.sqrt(abs(self.T[i, i + 1] * self.T[i + 1, i]))
                lam[i] += 1j * im
                lam[i + 1] -= 1j * im
        return lam


def schur_factor(A: np.ndarray) -> SchurFactor:
    """Balance ``A`` (powers of two, no permutation) and take the real Schur form."""
    Ab, (d, _) = sla.matrix_balance(A, permute=False, separate=True)
    d = np.asarray(d, dtype=np.float64)
    T, U = sla.schur(Ab, output="real")
    return SchurFactor(A=Ab, d=d, T=T, U=U)


def solve(fac: SchurFactor, W: np.ndarray, *, adjoint: bool, shift: float = 0.0) -> np.ndarray:
    """``(A+sI)' X + X (A+sI) + W = 0`` (``adjoint``) or ``(A+sI) X + X (A+sI)' + W = 0``
    in balanced coordinates; symmetrised solution."""
    T = fac.T if shift == 0.0 else fac.T + shift * np.eye(fac.T.shape[0])
    U = fac.U
    Wt = U.T @ W @ U
    trana, tranb = ("T", "N") if adjoint else ("N", "T")
    Xt, scale, info = trsyl(T, T, -Wt, trana=trana, tranb=tranb)  # blocked dtrsyl
    if info < 0:  # pragma: no cover - argument error inside LAPACK
        raise SolverError(f"dtrsyl failed with info = {info}")
    X = U @ (Xt / scale) @ U.T
    return 0.5 * (X + X.T)


def residual(A: np.ndarray, X: np.ndarray, W: np.ndarray, *, adjoint: bool,
             extended: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Residual ``R = A'X + XA + W`` (``adjoint``; else ``AX + XA' + W``) of a symmetric
    ``X`` and an elementwise bound ``|R_computed - R_exact| <= dR``.

    With ``extended`` the products are formed in ``np.longdouble`` (64-bit mantissa on
    x86) and ``R`` is returned in ``longdouble``.
    """
    n = A.shape[0]
    Aop = A.T if adjoint else A
    if extended:
        M = Aop.astype(np.longdouble) @ X.astype(np.longdouble)
        R = M + M.T + W.astype(np.longdouble)
        u = _ULD
    else:
        M = Aop @ X
        R = M + M.T + W
        u = _U64
    absM = np.abs(Aop) @ np.abs(X)
    dR = _gamma(n + 2, u) * (absM + absM.T + np.abs(W))
    return R, dR


def operator_norm_bound(fac: SchurFactor) -> tuple[float, np.ndarray]:
    """Upper bound ``h >= ||H||_2``, ``A_b'H + HA_b + I = 0``, and the computed ``H``.

    ``h = ||H_c||_2 / (1 - rho)`` with ``rho >= h_true ||R_H||_2 / h_true`` the bound on
    the residual of ``H_c`` (``inf`` when ``rho >= 1/2``): since ``E = H - H_c`` solves
    the same equation with ``R_H`` in place of ``I``, ``||E||_2 <= ||H||_2 ||R_H||_2``.
    """
    n = fac.A.shape[0]
    H = solve(fac, np.eye(n), adjoint=True)
    R, dR = residual(fac.A, H, np.eye(n), adjoint=True)
    rho = float(np.linalg.norm(R) + np.linalg.norm(dR))
    hc = float(abs(sla.eigh(H, eigvals_only=True, subset_by_index=[n - 1, n - 1])[0]))
    h = hc / (1.0 - rho) if rho < 0.5 else np.inf
    return h * (1 + 1e-10), H


@dataclass(frozen=True)
class IndexResult:
    """``J = trace(P X0)`` with a bound on its error.

    Attributes
    ----------
    J : float
        Residual-corrected index.
    error : float
        Bound on ``|J_true - J|``.
    P, Y : ndarray
        Cost matrix and dual Gramian in balanced coordinates (after refinement).
    refinements : int
        Refinement steps taken (0: the first solve met the tolerance).
    extended : bool
        Whether the residuals were formed in extended precision.
    h : float
        The bound on ``||H||_2`` used.
    """

    J: float
    error: float
    P: np.ndarray
    Y: np.ndarray
    refinements: int
    extended: bool
    h: float


def _estimate(fac: SchurFactor, P: np.ndarray, Y: np.ndarray, W: np.ndarray, X0: np.ndarray,
              h: float, extended: bool) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Corrected ``J`` and its error bound for the current ``P, Y`` (module docstring)."""
    n = fac.A.shape[0]
    R_P, dR_P = residual(fac.A, P, W, adjoint=True, extended=extended)
    R_Y, dR_Y = residual(fac.A, Y, X0, adjoint=False, extended=extended)
    ld = np.longdouble
    J0 = np.sum(P.astype(ld) * X0.astype(ld))
    corr = np.sum(R_P * Y.astype(ld))
    J = float(J0 + corr)
    R_P64, R_Y64 = np.asarray(R_P, dtype=np.float64), np.asarray(R_Y, dtype=np.float64)
    # ||.||_2 <= ||.||_F and ||.||_* <= sqrt(n) ||.||_F (no SVD on the common path)
    rp2 = float(np.linalg.norm(R_P64) + np.linalg.norm(dR_P))
    ry_nuc = float(np.sqrt(n) * (np.linalg.norm(R_Y64) + np.linalg.norm(dR_Y)))
    second = h * rp2 * ry_nuc
    rounding = float(np.sum(dR_P * np.abs(Y)))
    sums = _gamma(n * n + 2, _ULD) * float(np.sum(np.abs(P) * np.abs(X0))
                                           + np.sum(np.abs(R_P64) * np.abs(Y)))
    return J, (second + rounding + sums) * (1 + 1e-6), R_P64, R_Y64


def trace_index(fac: SchurFactor, W: np.ndarray, X0: np.ndarray, *, rtol: float = 1e-6,
                max_refine: int = 3, h: float | None = None,
                P: np.ndarray | None = None, Y: np.ndarray | None = None) -> IndexResult:
    """``J = trace(P X0)``, ``A_b'P + PA_b + W = 0``, with a bound on its error.

    Parameters
    ----------
    fac : SchurFactor
    W, X0 : ndarray
        Weight and covariance **in balanced coordinates** (:meth:`SchurFactor.to_balanced`).
    rtol : float
        Target relative bound; residuals are first formed in float64, then (if the bound
        exceeds ``rtol |J|``) in extended precision, then ``P`` and ``Y`` are refined.
    max_refine : int
        Refinement steps at most.
    h : float, optional
        Bound on ``||H||_2`` (:func:`operator_norm_bound`), computed if omitted.
    P, Y : ndarray, optional
        Solutions already computed with ``fac``.

    Returns
    -------
    IndexResult
        The caller decides what an unmet tolerance means (``error > rtol |J|``).
    """
    P = solve(fac, W, adjoint=True) if P is None else P
    Y = solve(fac, X0, adjoint=False) if Y is None else Y
    if h is None:
        h = operator_norm_bound(fac)[0]
    extended, steps = False, 0
    while True:
        J, err, R_P, R_Y = _estimate(fac, P, Y, W, X0, h, extended)
        if err <= rtol * abs(J) or not np.isfinite(err):
            break
        if not extended:
            extended = True
            continue
        if steps >= max_refine:
            break
        P = P + solve(fac, R_P, adjoint=True)
        Y = Y + solve(fac, R_Y, adjoint=False)
        steps += 1
    return IndexResult(J=J, error=err, P=P, Y=Y, refinements=steps, extended=extended, h=h)


def eigen_radii(fac: SchurFactor, lam: np.ndarray, need: np.ndarray) -> np.ndarray:
    """Error radii ``kappa_i * n eps ||A_b||_F`` of the eigenvalues ``lam`` of ``T``.

    ``kappa_i`` (the reciprocal of LAPACK ``dtrsen``'s ``s``) is computed only where
    ``need`` is set; elsewhere ``kappa_i = 1`` (used for eigenvalues that are more than
    :data:`_KAPPA_CHECK` normal-matrix radii inside the stable half-plane).
    """
    n = fac.T.shape[0]
    r0 = _gamma(n, _U64) * 2 * float(np.linalg.norm(fac.A))
    kappa = np.ones(n)
    done = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(need):
        if done[i]:
            continue
        sub = np.diag(fac.T, -1)
        block = [i]
        if i + 1 < n and sub[i] != 0:
            block.append(i + 1)
        elif i > 0 and sub[i - 1] != 0:
            block.append(i - 1)
        sel = np.zeros(n, dtype=np.int32)
        sel[block] = 1
        *_, s, _sep, info = sla.lapack.dtrsen(sel, fac.T, fac.U, job="E", wantq=0,
                                              lwork=max(1, 2 * n))
        kappa[block] = 1.0 / s if info == 0 and s > 0 else np.inf
        done[block] = True
    return kappa * r0
