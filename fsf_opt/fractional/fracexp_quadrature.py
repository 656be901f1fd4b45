"""An independent evaluation of ``D^alpha[e^{zt}]`` by adaptive quadrature of the
branch-cut identity (thesis Eq 115-116, factors restored as in docs/conventions.md):
``D^a[e^{zt}] = z^a e^{zt} + (sin(a pi)/pi) int_0^inf r^a e^{-rt} / (r + z) dr``.

Used to check :func:`fsf_opt.fractional.fracexp.exact` without the Mittag-Leffler
series.
"""

from __future__ import annotations

import cmath
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fsf_opt.fractional.fracexp import as_output, check_alpha, check_times, check_z

_QUAD_RTOL = 1e-12

__all__ = ["exact_quadrature"]


def _quad_parts(f, a: float, b: float, **kw) -> tuple[complex, float]:
    """Integrate the complex ``f`` over [a, b] as two real quadratures."""
    from scipy import integrate

    value, error = 0j, 0.0
    for part, unit in ((np.real, 1.0), (np.imag, 1j)):
        res = integrate.quad(lambda u, p=part: float(p(f(u))), a, b, epsabs=0.0,
                             epsrel=_QUAD_RTOL, limit=500, full_output=1, **kw)
        value += unit * res[0]
        error += res[1]
    return value, error


def _cut_integral(w: complex, a: float) -> tuple[complex, float]:
    """``int_0^inf u^a e^{-u} / (u + w) du`` and quad's error estimate.

    For ``Re w < 0`` the integrand peaks at ``u = c = -Re w`` (width ``|Im w|``);
    the pole part is subtracted on ``[0, 2c]``,
    ``int (g(u) - g(c)) / (u + w) du + g(c) [log(2c + w) - log(w)]`` with
    ``g(u) = u^a e^{-u}``, which stays smooth as ``Im w -> 0`` and gives, on the
    cut itself (``Im w = +0``), the principal value minus ``i pi g(c)``.
    """

    def g(u: float) -> float:
        return u**a * math.exp(-u)

    c = -w.real
    value, error, lower = 0j, 0.0, 0.0
    if c > 0.0:
        gc = g(c)
        v, e = _quad_parts(lambda u: (g(u) - gc) / (u + w), 0.0, 2.0 * c, points=[c])
        value += v + gc * (cmath.log(2.0 * c + w) - cmath.log(w))
        error += e
        lower = 2.0 * c
    upper = max(60.0, 2.0 * lower, 2.0 * abs(w))
    pts = [abs(w)] if lower < abs(w) < upper else None
    for lo, hi, kw in ((lower, upper, {"points": pts}), (upper, math.inf, {})):
        v, e = _quad_parts(lambda u: g(u) / (u + w), lo, hi, **kw)
        value += v
        error += e
    return value, error


def exact_quadrature(z: complex, alpha: float, t: ArrayLike) -> NDArray:
    r"""``D^alpha[e^{zt}]`` from the residue + branch-cut identity (thesis Eq 115-116).

    .. math::
        D^\alpha[e^{zt}] = z^\alpha e^{zt} + \frac{\sin\alpha\pi}{\pi}
        \int_0^\infty \frac{r^\alpha e^{-rt}}{r+z}\,dr

    evaluated by ``scipy.integrate.quad`` (real and imaginary parts separately,
    substituting ``u = r t``; for ``Re z < 0`` the near-pole at ``u = -Re(z t)``
    is subtracted and integrated analytically).
    It is independent of the Mittag-Leffler routine behind :func:`exact` and is
    meant as a cross-check (it costs a few quadratures per time).

    Parameters
    ----------
    z : complex
        Finite; any argument, see Notes.  ``z = 0`` gives ``t^-alpha / Gamma(1-alpha)``.
    alpha : float
        Derivative order, ``0 < alpha < 1``.
    t : array_like of float
        Times, ``t > 0``.

    Returns
    -------
    ndarray of complex128
        Shaped like ``t``.

    Raises
    ------
    InputError
        For bad ``z``, ``alpha`` or ``t``.

    Warns
    -----
    RuntimeWarning
        If quad's error estimate exceeds 1e-8 of the result.

    Notes
    -----
    Validity (branch cut).  The identity comes from closing the Bromwich contour
    of Eq 111 around the cut of ``s^alpha`` on the negative real axis (thesis
    Fig 1), so it holds for every ``z`` with ``|arg z| < pi`` -- including
    ``Re z < 0``, ``Im z != 0`` (damped oscillations), where the pole ``s = z`` is
    still enclosed -- with the principal ``z^alpha``.  The integrand
    ``1/(r + z)`` then has no pole on ``r >= 0``.  On the cut (``z = -x``, ``x > 0``)
    the pole sits on the integration path; the value is the common limit from
    either side, ``x^alpha cos(alpha pi) e^{-xt} + (sin(alpha pi)/pi) PV int
    r^alpha e^{-rt} / (r - x) dr``, which is real.  The pole subtraction makes
    the computation continuous up to the cut: there ``z^alpha = x^alpha
    e^{i alpha pi}`` (``arg z = +pi``, the upper side) and the subtracted
    logarithm supplies ``-i pi`` times the pole weight, so the imaginary parts
    cancel (and are set to zero) and the real value above is returned.
    """
    zc = check_z(z)
    a = check_alpha(alpha)
    tt = check_times(t)
    flat = tt.ravel()
    out = np.empty(flat.shape, dtype=np.complex128)
    pref = math.sin(a * math.pi) / math.pi
    on_cut = zc.imag == 0.0 and zc.real < 0.0
    za = complex(np.power(zc, a)) if zc != 0 else 0j
    for i, ti in enumerate(flat):
        w = complex(zc.real * ti, zc.imag * ti)
        integral, err = _cut_integral(w, a)
        value = za * cmath.exp(w) + pref * ti ** (-a) * integral
        # On the cut the imaginary parts cancel analytically (the exact value is real).
        out[i] = value.real if on_cut else value
        if pref * ti ** (-a) * err > 1e-8 * max(abs(value), 1e-300):
            warnings.warn(f"exact_quadrature: quad error estimate {err:.1e} is large at "
                          f"t = {ti:g} (z = {zc:.6g}, alpha = {a:g})", RuntimeWarning,
                          stacklevel=2)
    return as_output(out.reshape(tt.shape))
