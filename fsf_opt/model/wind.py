"""The Davenport wind spectrum as a rational shaping filter.

Davenport's spectrum of the along-wind gust speed (one-sided, in Hz) is
``n S_u(n) / sigma_u^2 = (2/3) x^2 / (1 + x^2)^(4/3)`` with ``x = L n / U`` (``U`` the
mean wind speed at 10 m, ``L`` = 1200 m).  A quasi-steady wind force ``f = rho C_D A U u``
has the same shape, so the load of ``spectrum = "davenport"`` has the two-sided PSD

    S(omega) = S0 x / (1 + x^2)^(4/3),   x = L |omega| / (2 pi U),

whose variance is ``int S d omega = 6 pi S0 U / L``.  The shape is not rational (``x`` at
low, ``x^(-5/3)`` at high frequency), so the filter is a fit: ``|G(j x)|^2`` with
``G(p) = k prod_(i<=m) (p + z_i) / prod_(i<=m+1) (p + p_i)`` (real, positive zeros and
poles: stable, minimum phase, strictly proper) minimises the log-magnitude error on
``FIT_BAND`` in ``x`` (least squares from interleaved starting values; deterministic),
and the load filter is ``H(s) = G(s L / (2 pi U))``.  Over ``0.1 <= x <= 1e3`` (for
``U = 30 m/s``, ``L = 1200 m`` that is 0.016 to 160 rad/s) the fit of ``m = 6`` is within
:data:`FIT_DB` dB (0.031 dB measured) and its variance within 0.2 % of
``6 pi S0 U / L`` (tested).  Outside the band the fit is flat below (it over-estimates
the quasi-static gusts of periods beyond ``10 L / U``: 1.6 dB at ``x = 0.03``, 5.7 dB at
``x = 0.01``) and falls as ``x^-2`` above.  The band starts at ``x = 0.1``, not lower,
because slower filter poles make the augmented plant's CARE too ill-conditioned for the
accuracy rule of ``J_lqr`` (a 3-storey test building fails it with the band from 0.01).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["FIT_BAND", "FIT_DB", "davenport_filter", "davenport_psd", "davenport_variance"]

FIT_BAND = (1e-1, 1e3)
"""Band of the reduced frequency ``x = L omega / (2 pi U)`` the rational fit covers."""
FIT_DB = 0.05
"""Largest error of the fitted ``|H|^2`` against the Davenport shape over ``FIT_BAND``, dB."""
_ZEROS = 6


def davenport_psd(omega: np.ndarray, S0: float, U: float, L: float) -> np.ndarray:
    """The exact two-sided Davenport PSD ``S0 x / (1 + x^2)^(4/3)`` at ``omega`` (rad/s)."""
    x = L * np.abs(np.asarray(omega, dtype=float)) / (2 * math.pi * U)
    return S0 * x / (1 + x**2) ** (4.0 / 3.0)


def davenport_variance(S0: float, U: float, L: float) -> float:
    """``int S d omega = 6 pi S0 U / L`` of the exact spectrum."""
    return 6 * math.pi * S0 * U / L


def _log_gain(theta: np.ndarray, x: np.ndarray) -> np.ndarray:
    m = _ZEROS
    jx = 1j * x[:, None]
    num = np.prod(jx + np.exp(theta[:m]), axis=1)
    den = np.prod(jx + np.exp(theta[m:2 * m + 1]), axis=1)
    return 2 * theta[-1] + 2 * np.log(np.abs(num / den))


@lru_cache(maxsize=1)
def _fit() -> tuple[np.ndarray, np.ndarray, float]:
    """``(zeros, poles, k)`` of ``G`` in the reduced frequency (module docstring)."""
    from scipy.optimize import least_squares

    lo, hi = (math.log10(v) for v in FIT_BAND)
    x = np.logspace(lo, hi, 300)
    target = np.log(x / (1 + x**2) ** (4.0 / 3.0))
    nodes = np.log(np.logspace(lo, hi, 2 * _ZEROS + 1))
    theta0 = np.r_[nodes[1::2], nodes[0::2], 0.0]
    theta = least_squares(lambda th: _log_gain(th, x) - target, theta0).x
    return np.exp(theta[:_ZEROS]), np.exp(theta[_ZEROS:2 * _ZEROS + 1]), math.exp(theta[-1])


def davenport_filter(U: float, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(As, Bs, Cs)`` of ``H(s) = G(s L / (2 pi U))``: ``xs' = As xs + Bs w``, load
    ``Cs xs``, as a chain of first-order sections ``(s + c z_i) / (s + c p_i)`` and a
    last ``k c / (s + c p_(m+1))`` (``c = 2 pi U / L``; lower-triangular ``As``)."""
    z, p, k = _fit()
    c = 2 * math.pi * U / L
    n = p.size
    As = np.diag(-c * p)
    for i in range(1, n):                       # input of section i: w + sum (z_j - p_j) x_j
        As[i, :i] = c * (z[:i] - p[:i])
    Bs = np.ones((n, 1))
    Cs = np.zeros((1, n))
    Cs[0, -1] = k * c
    return As, Bs, Cs
