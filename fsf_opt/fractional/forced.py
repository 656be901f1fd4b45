"""The ideal fractional loop under a load record: ``D^q z = A z + b a(t)`` from rest.

From rest (``z = 0`` and ``a = 0`` for ``t < 0``, so Caputo and Riemann-Liouville agree)
the solution is the convolution ``z(t) = int_0^t k(t - s) b a(s) ds`` with the kernel
``k(tau) = tau^(q-1) E_(q,q)(A tau^q)`` (Diethelm 2010 [1]_, ch. 7).  With ``a`` the
piecewise-linear interpolant of its samples on a uniform grid ``t_k = k h`` (what the
realised loop's ``lsim(..., interp=True)`` sees) the convolution is exact on the grid:
a ramp ``(t - t_k)_+`` gives ``R(t - t_k)`` with ``R(tau) = tau^(q+1) E_(q,q+2)(A tau^q)``
and a step gives ``S(tau) = tau^q E_(q,q+1)(A tau^q)``, so, with hat functions,

    z_n = a_0 (S(t_n) - (R(t_n) - R(t_(n-1))) / h) + sum_(j=0)^(n-1) W_j a_(n-j),
    W_j = (R_(j+1) - 2 R_j + R_(j-1)) / h,   R_j = R(j h) b,  R_(-1) = R_0 = 0.

``R`` and ``S`` are evaluated on the eigenvalues of the balanced ``A`` by the scalar
Mittag-Leffler function (the eigen method of :mod:`fsf_opt.fractional.simulate`, with the
same condition limit), and the sum runs by FFT.  For ``q = 1`` it is the exact
first-order-hold discretisation of ``x' = A x + b a`` (tested against ``lsim``).  A
defective or ill-conditioned ``A`` (``cond(V)`` above the limit) is refused: the free
response's reduction method has no forced counterpart here.

References
----------
.. [1] K. Diethelm, *The Analysis of Fractional Differential Equations*, Springer, 2010.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.fft import fft, ifft, next_fast_len

from fsf_opt._errors import InputError, SolverError
from fsf_opt.fractional.responses import TimeResponse, check_times, check_vector, time_grid
from fsf_opt.fractional.simulate import CONDITION_LIMIT, _mittag_leffler, _order, _state_matrix

__all__ = ["MAX_FORCED_WORK", "simulate_ideal_forced"]

MAX_FORCED_WORK = 5_000_000
"""Largest ``states * samples`` the forced response evaluates (memory ~100 bytes each)."""


def simulate_ideal_forced(A: object, order: object, b: object, t: object, a: object, *,
                          cond_limit: float = CONDITION_LIMIT) -> TimeResponse:
    """Response from rest of ``D^q z = A z + b a(t)`` to a piecewise-linear ``a``.

    Parameters
    ----------
    A : (n, n) array_like
        System matrix (e.g. ``FractionalSystem.closed(...)``).
    order : float, Fraction or str
        ``q`` in ``(0, 2)``.
    b : (n,) array_like
        Input vector of the load.
    t : (nt,) array_like
        Uniform times ``t_k = k h`` starting at 0.
    a : (nt,) array_like
        Load samples at ``t`` (linear between samples).
    cond_limit : float
        Largest accepted condition number of the balanced eigenvector matrix.

    Returns
    -------
    TimeResponse
        ``method = "eigen"``.

    Raises
    ------
    InputError
        Bad shapes, non-finite values, a grid that is not uniform from 0.
    SolverError
        ``cond(V) > cond_limit`` (defective or ill-conditioned ``A``), too much work,
        or an overflowing Mittag-Leffler function.
    """
    A, n = _state_matrix(A)
    q, _ = _order(order)
    b = check_vector(b, n, "b")
    t = check_times(t)
    a = check_vector(a, t.size, "a")
    grid = time_grid(t)
    if not (grid.uniform and t[0] == 0.0 and t.size >= 2):
        raise InputError("`t` must be a uniform grid t_k = k h from 0 for the forced ideal "
                         "response; resample the record")
    if n * t.size > MAX_FORCED_WORK:
        raise SolverError(f"the forced ideal response of {n} states on {t.size} samples "
                          f"exceeds {MAX_FORCED_WORK} state-samples; shorten the record")
    Ab, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    lam, V = np.linalg.eig(Ab)
    cond = float(np.linalg.cond(V))
    if not (np.isfinite(cond) and cond <= cond_limit):
        raise SolverError(f"the forced ideal response needs a diagonalisable loop matrix; "
                          f"cond(V) = {cond:.2e} > {cond_limit:.0e}")
    c = np.linalg.solve(V, (b / scale).astype(complex))
    h = float(grid.h)
    tau = h * np.arange(t.size + 1, dtype=float)       # lags 0 .. nt
    x = lam[None, :] * tau[1:, None] ** q             # tau = 0 is 0 (and E(0) may be nan)
    zero = np.zeros((1, n), dtype=complex)
    R = np.vstack([zero, _mittag_leffler(x, q, q + 2.0) * tau[1:, None] ** (q + 1.0)])
    Rm = np.vstack([np.zeros((1, n)), R])               # R_(-1) = 0, R_0 .. R_nt
    W = (Rm[2:] - 2.0 * Rm[1:-1] + Rm[:-2]) / h         # W_0 .. W_(nt-1)
    L = next_fast_len(2 * t.size)
    rest = a.copy()
    rest[0] = 0.0                                       # a_0 enters as the half hat below
    Y = ifft(fft(W, n=L, axis=0) * fft(rest, n=L)[:, None], axis=0)[:t.size]
    if a[0] != 0.0:
        S = np.vstack([zero, _mittag_leffler(x[:t.size - 1], q, q + 1.0)
                       * tau[1:t.size, None] ** q])
        Y = Y + a[0] * (S - (R[:t.size] - Rm[:t.size]) / h)
    Z = ((Y * c) @ V.T) * scale
    peak = float(np.max(np.abs(Z))) or 1.0
    return TimeResponse(t=t, z=Z.real.copy(), order=q, method="eigen", cond_V=cond,
                        imag_residual=float(np.max(np.abs(Z.imag))) / peak,
                        reason=f"forced, cond(V) = {cond:.2e} <= {cond_limit:.0e}")
