"""The ideal fractional loop solved exactly: ``z(t) = E_q(A t^q) z0``.

Ideal loop (docs/conventions.md): ``D^q z = A z`` with the Caputo derivative, ``z(0) = z0``, has
the solution ``z(t) = E_q(A t^q) z0`` (Mittag-Leffler function of a matrix;
Diethelm 2010 [1]_, ch. 7).  :func:`simulate_ideal` computes it by one of

``"eigen"``
    balance ``A`` (``scipy.linalg.matrix_balance``), diagonalise ``A = V diag(lam) V^-1``
    and evaluate the scalar ``E_q(lam t^q)`` with pymittagleffler (Garrappa 2015 [2]_).
    Forward error about ``cond(V) * 1e-15`` relative: used by ``"auto"`` when
    ``cond(V) <= CONDITION_LIMIT = 1e6`` (keeps the error indicator below 1e-9, and a
    Jordan block, for which ``eig`` returns ``cond(V) ~ 1e8 .. 1e16``, never passes).
``"reduction"``
    the fallback, exact for every rational order ``q = p/m``.  A ``p/m`` system is the
    first block of the ``1/m`` system with the companion matrix of ``x^p - A`` (Laplace:
    both are ``s^(q-1) (s^q - A)^-1 z0``), and for ``q = 1/m``, grouping the series by
    ``n mod m`` gives ``E_(1/m)(x) = sum_j x^j E_(1,1+j/m)(x^m)``, hence::

        z(t) = sum_(j=0)^(m-1) A^j I^(j/m)[y](t),    y(tau) = expm(X tau) z0,  X = A^m,

    with ``I^a`` the Riemann-Liouville integral.  ``y`` is propagated exactly on a
    uniform grid (``expm`` is fine for defective ``X``); on each step
    ``y(t_k + s) = expm(X s) y_k``, so ``I^a[y]`` is a convolution whose lag weights are
    integrated by 12-point Gauss-Jacobi (lag 1, weight ``(h - s)^(a-1)``) and
    Gauss-Legendre (lags >= 2) rules, with the step cut until ``||X||_1 h <= 4``; the
    convolutions run by FFT.  Accuracy about 1e-12 relative to ``max |z|`` (tested
    against the eigen method and a Jordan-block closed form); needs ``t = k h``.

References
----------
.. [1] K. Diethelm, *The Analysis of Fractional Differential Equations*, Springer, 2010.
.. [2] R. Garrappa, "Numerical evaluation of two and three parameter Mittag-Leffler
   functions", SIAM J. Numer. Anal. 53(3), 1350-1369, 2015.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import scipy.linalg as sla

from fsf_opt._errors import InputError, SolverError
from fsf_opt._validate import as_matrix, check_square
from fsf_opt.fractional.responses import TimeResponse, check_times, check_vector, time_grid

__all__ = ["CONDITION_LIMIT", "simulate_ideal"]

CONDITION_LIMIT = 1e6
"""``"auto"`` uses the eigen method only while ``cond(V)`` (balanced ``A``) is at most this."""
_METHODS = ("auto", "eigen", "reduction")
_NODES = 12           # Gauss rule of the reduction's lag weights
_STEP_NORM = 4.0      # reduction step: ||A^m||_1 h <= this (12 nodes: error ~1e-16)
_MAX_WORK = 10_000_000  # reduction: internal steps * state size (peak memory ~50 bytes each)
_MAX_DEN = 48         # largest denominator of an order the reduction accepts


def _state_matrix(A: object) -> tuple[np.ndarray, int]:
    """``A`` as a finite square float matrix of at least one state, and its size."""
    A = as_matrix(A, "A")
    n = check_square(A, "A")
    if n == 0:
        raise InputError("`A` must have at least one state; got shape (0, 0)")
    return A, n


def _order(order: object) -> tuple[float, Fraction | None]:
    """``(q, exact)``: the order as a float and as a fraction (``None`` if not rational)."""
    if isinstance(order, bool):
        raise InputError(f"`order` must be a number in (0, 2); got {order!r}")
    try:
        frac = Fraction(order.strip()) if isinstance(order, str) else None  # type: ignore[union-attr]
        q = float(frac if frac is not None else order)  # type: ignore[arg-type]
    except (TypeError, ValueError, ZeroDivisionError):
        raise InputError(f"`order` must be a number in (0, 2); got {order!r}") from None
    if not (math.isfinite(q) and 0.0 < q < 2.0):
        raise InputError(f"`order` must lie in (0, 2); got {order!r}")
    if frac is None:
        frac = Fraction(order) if isinstance(order, int | Fraction) else \
            Fraction(q).limit_denominator(_MAX_DEN)
        if abs(float(frac) - q) > 1e-12 * q:
            frac = None
    if frac is not None and frac.denominator > _MAX_DEN:
        frac = None
    return q, frac


def _mittag_leffler(z: np.ndarray, alpha: float, beta: float = 1.0) -> np.ndarray:
    """``E_(alpha, beta)(z)`` elementwise (pymittagleffler), checked finite."""
    from pymittagleffler import mittag_leffler

    out = np.asarray(mittag_leffler(np.asarray(z, dtype=complex), float(alpha), float(beta)))
    if not np.all(np.isfinite(out)):
        raise SolverError("the Mittag-Leffler function overflowed (an unstable eigenvalue "
                          "grows beyond floating point on this time grid); shorten `t`")
    return out


def _eigen(A: np.ndarray, q: float, z0: np.ndarray, t: np.ndarray
           ) -> tuple[np.ndarray, float, float]:
    Ab, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    lam, V = np.linalg.eig(Ab)
    cond = float(np.linalg.cond(V))
    if not np.isfinite(cond) or cond > 1e14:
        return np.empty(0), cond, math.nan
    c = np.linalg.solve(V, (z0 / scale).astype(complex))
    E = _mittag_leffler(lam[None, :] * (t[:, None] ** q), q)
    Z = ((E * c) @ V.T) * scale
    peak = float(np.max(np.abs(Z))) or 1.0
    return Z.real.copy(), cond, float(np.max(np.abs(Z.imag))) / peak


def _companion(A: np.ndarray, p: int) -> np.ndarray:
    """Companion matrix of ``x^p - A``: ``D^(1/m) Z_i = Z_(i+1)``, ``D^(1/m) Z_p = A Z_1``."""
    n = A.shape[0]
    C = np.zeros((p * n, p * n))
    for i in range(p - 1):
        C[i * n:(i + 1) * n, (i + 1) * n:(i + 2) * n] = np.eye(n)
    C[(p - 1) * n:, :n] = A
    return C


def _frac_integral(Y: np.ndarray, X: np.ndarray, a: float, h: float) -> np.ndarray:
    """``I^a[y](k h)`` for ``y(k h + s) = expm(X s) Y[k]`` (module docstring).

    Lag 1 by a Gauss-Jacobi rule, lags ``>= 2`` by a Gauss-Legendre rule in ``s``:
    ``sum_i g_i * (Y expm(X s_i)')`` with one FFT of ``Y`` and one inverse FFT.
    """
    from scipy.fft import irfft, next_fast_len, rfft
    from scipy.special import gamma, roots_jacobi, roots_legendre

    n = Y.shape[0]
    out = np.zeros_like(Y)
    xj, wj = roots_jacobi(_NODES, a - 1.0, 0.0)
    W1 = sum(w * sla.expm(X * (h * (1 + x) / 2)) for x, w in zip(xj, wj, strict=True))
    out[1:] = Y[:-1] @ (W1 * (h / 2) ** a / gamma(a)).T
    if n > 2:
        L = next_fast_len(2 * n, real=True)
        Yf = rfft(Y, n=L, axis=0)
        acc = np.zeros_like(Yf)
        xl, wl = roots_legendre(_NODES)
        lag = np.arange(2, n) * h
        for x, w in zip(xl, wl, strict=True):
            s = h * (1 + x) / 2
            g = np.zeros(n)
            g[2:] = (h / 2) * w * (lag - s) ** (a - 1.0) / gamma(a)
            acc += rfft(g, n=L)[:, None] * (Yf @ sla.expm(X * s).T)
        out += irfft(acc, n=L, axis=0)[:n]
    return out


def _reduction(A: np.ndarray, q: Fraction, z0: np.ndarray, t: np.ndarray
               ) -> tuple[np.ndarray, int]:
    p, m = q.numerator, q.denominator
    n = A.shape[0]
    Ab, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    Ac = _companion(Ab, p) if p > 1 else Ab
    Z0 = np.zeros(Ac.shape[0])
    Z0[:n] = z0 / scale
    X = np.linalg.matrix_power(Ac, m)
    if m == 1 and not time_grid(t).uniform:  # plain expm on any grid
        ts = np.concatenate([[0.0], t])
        Z = np.empty((t.size, Ac.shape[0]))
        x = Z0
        for k in range(t.size):
            x = sla.expm(X * (ts[k + 1] - ts[k])) @ x
            Z[k] = x
        return Z[:, :n] * scale, 1
    grid = time_grid(t)
    if not grid.uniform:
        raise InputError("`t` must be a uniform grid t_k = k h (k integer) for the "
                         "reduction method (used when A is defective or ill-conditioned); "
                         "resample `t`")
    K = int(grid.index[-1])
    if K == 0:
        return np.tile(z0, (t.size, 1)), 1
    r = max(1, math.ceil(np.linalg.norm(X, 1) * grid.h / _STEP_NORM))
    steps = K * r
    if steps * Ac.shape[0] > _MAX_WORK:
        raise SolverError(f"the reduction method needs {steps} internal steps of size "
                          f"{Ac.shape[0]} (||A^m||_1 h = {np.linalg.norm(X, 1) * grid.h:.3g}); "
                          "shorten `t` or use method='eigen'")
    hi = grid.h / r
    Phi = sla.expm(X * hi)
    Y = np.empty((steps + 1, Ac.shape[0]))
    Y[0] = Z0
    for k in range(steps):
        Y[k + 1] = Phi @ Y[k]
    Z = Y.copy()
    Apow = np.eye(Ac.shape[0])
    for j in range(1, m):
        Apow = Apow @ Ac
        Z += _frac_integral(Y, X, j / m, hi) @ Apow.T
    return Z[grid.index * r, :n] * scale, r


def simulate_ideal(A: object, order: object, z0: object, t: object, *, method: str = "auto",
                   cond_limit: float = CONDITION_LIMIT) -> TimeResponse:
    """Exact solution ``z(t) = E_q(A t^q) z0`` of the Caputo system ``D^q z = A z``.

    Parameters
    ----------
    A : (n, n) array_like
        System matrix, e.g. ``FractionalSystem.closed(...)``.
    order : float, Fraction or str
        ``q`` in ``(0, 2)`` (for ``1 < q < 2`` the solution has ``z'(0) = 0``).
    z0 : (n,) array_like
        Initial state (see :func:`initial_state` for a structure).
    t : (nt,) array_like
        Strictly increasing times ``>= 0``.
    method : {"auto", "eigen", "reduction"}
        ``"auto"``: eigen method if ``cond(V) <= cond_limit``, else the reduction
        (module docstring).
    cond_limit : float
        Threshold of ``"auto"`` on the balanced eigenvector condition number.

    Returns
    -------
    TimeResponse

    Raises
    ------
    InputError
        Bad shapes, non-finite values, ``order`` outside ``(0, 2)``, non-increasing
        ``t``, an unknown ``method``, or (reduction) a non-uniform ``t``.
    SolverError
        The eigen method is asked for a defective ``A``; the reduction is asked for an
        irrational order or needs too many steps; the response overflows.
    """
    A, n = _state_matrix(A)
    q, frac = _order(order)
    z0 = check_vector(z0, n, "z0")
    t = check_times(t)
    if method not in _METHODS:
        raise InputError(f"`method` must be one of {_METHODS}; got {method!r}")
    if not (np.isfinite(cond_limit) and cond_limit >= 1):
        raise InputError(f"`cond_limit` must be a finite number >= 1; got {cond_limit!r}")
    cond = math.nan
    reason = "requested"
    if method in ("auto", "eigen"):
        Z, cond, imag = _eigen(A, q, z0, t)
        if Z.size and (method == "eigen" or cond <= cond_limit):
            return TimeResponse(t=t, z=Z, order=q, method="eigen", cond_V=cond,
                                imag_residual=imag,
                                reason="requested" if method == "eigen" else
                                f"cond(V) = {cond:.2e} <= {cond_limit:.0e}")
        if method == "eigen":
            raise SolverError(f"`A` is defective (cond(V) = {cond:.2e}); use method='auto' "
                              "or 'reduction'")
        reason = f"cond(V) = {cond:.2e} > {cond_limit:.0e}"
    if frac is None:
        raise SolverError(f"the reduction method needs a rational order p/m (m <= {_MAX_DEN}); "
                          f"got {order!r}" + (f" and {reason}" if method == "auto" else ""))
    Z, r = _reduction(A, frac, z0, t)
    return TimeResponse(t=t, z=Z, order=q, method="reduction", cond_V=cond, substeps=r,
                        reason=reason)
