"""Fractional derivative of the complex exponential, ``D^alpha[e^{zt}]``.

Thesis chapter IV ("Numerical Approximation of D^a[e^{zt}]", Eq 90-128) studies

    F(t) = D_t^alpha [e^{zt}],   0 < alpha < 1,  z complex          (thesis Eq 90)

with the Riemann-Liouville derivative of thesis Eq 9.  This module provides

* :func:`series` -- the short-range partial sum of thesis Eq 101/105;
* :func:`residue` -- the intermediate-range residue approximation of Eq 123;
* :func:`asymptotic` -- residue plus the Watson expansion of the branch-cut
  integral (Eq 121 with the factors the OCR lost restored, see docs/thesis-notes.md);
* :func:`exact` -- the exact value ``t^{-alpha} E_{1,1-alpha}(z t)``.

Elsewhere: :func:`fsf_opt.fractional.fracexp_quadrature.exact_quadrature`, an
independent evaluation of the branch-cut identity (Eq 115-116) by adaptive
quadrature; :mod:`fsf_opt.thesis.figure2`, the normalised curves of thesis Figure 2
(Eq 125-128).

All functions are vectorised over the time argument ``t``; ``z`` and ``alpha``
are scalars.  Complex powers use the principal branch ``-pi < arg z <= pi``
(the branch cut of ``s^alpha`` lies on the negative real axis, thesis Fig 1).
"""

from __future__ import annotations

import math
import operator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fsf_opt._errors import InputError, SolverError

__all__ = ["asymptotic", "exact", "residue", "series"]

#: Cap on the number of Watson terms under optimal truncation: beyond ``|z t| ~ 100``
#: the 100th term is below ``1e-40`` of the first, far under double precision.
_MAX_WATSON_TERMS = 100


# --------------------------------------------------------------------------- validation
def check_alpha(alpha: object) -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.integer, np.floating)):
        raise InputError(f"`alpha` must be a real number in (0, 1); got {alpha!r}")
    a = float(alpha)
    if not 0.0 < a < 1.0:  # also rejects NaN
        raise InputError(f"`alpha` must lie in (0, 1); got {a!r}")
    return a


def check_z(z: object) -> complex:
    if isinstance(z, bool):
        raise InputError(f"`z` must be a complex number; got {z!r}")
    try:
        w = complex(z)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"`z` must be a complex number; got {z!r}") from None
    if not (math.isfinite(w.real) and math.isfinite(w.imag)):
        raise InputError(f"`z` must be finite; got {w!r}")
    # Put z = -x - 0j on the upper side of the cut, so that arg z = +pi (principal branch).
    return complex(w.real, w.imag + 0.0)


def check_times(t: ArrayLike, name: str = "t", *, allow_zero: bool = False) -> NDArray:
    arr = np.asarray(t)
    if arr.dtype.kind not in "iuf":
        raise InputError(f"`{name}` must be real (float) time(s); got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    bad = ~np.isfinite(arr) | ((arr < 0.0) if allow_zero else (arr <= 0.0))
    if np.any(bad):
        idx = np.argwhere(bad)[0]
        where = f" (entry {tuple(int(i) for i in idx)})" if arr.ndim else ""
        need = "finite and >= 0" if allow_zero else "finite and > 0"
        hint = "" if allow_zero else " (D^alpha[e^{zt}] ~ t^-alpha is singular at t = 0)"
        raise InputError(f"`{name}` must be {need}{hint}; got {arr[tuple(idx)]!r}{where}")
    return arr


def check_terms(terms: object, *, minimum: int = 1) -> int:
    if isinstance(terms, bool):
        raise InputError(f"`terms` must be an integer >= {minimum}; got {terms!r}")
    try:
        n = operator.index(terms)  # type: ignore[arg-type]
    except TypeError:
        raise InputError(f"`terms` must be an integer >= {minimum}; got {terms!r}") from None
    if n < minimum:
        raise InputError(f"`terms` must be an integer >= {minimum}; got {n}")
    return n


def check_real(value: object, name: str, *, low: float, high: float,
                low_open: bool, high_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"`{name}` must be a real number; got {value!r}")
    x = float(value)
    ok_low = x > low if low_open else x >= low
    ok_high = x < high if high_open else x <= high
    if not (math.isfinite(x) and ok_low and ok_high):
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise InputError(f"`{name}` must lie in {interval}; got {x!r}")
    return x


def as_output(arr: NDArray) -> NDArray:
    """Return 0-d results as numpy scalars, arrays unchanged."""
    return arr[()]


# --------------------------------------------------------------------------- approximations
def series(z: complex, alpha: float, t: ArrayLike, *, terms: int = 60) -> NDArray:
    r"""Short-range partial sum of thesis Eq 105.

    .. math:: D^\alpha[e^{zt}] \approx \sum_{k=0}^{N} \frac{z^k t^{k-\alpha}}{\Gamma(k-\alpha+1)}

    The full series (thesis Eq 101) is ``t^{-alpha} E_{1,1-alpha}(z t)``; the
    truncation error is the remainder ``E_N`` of Eq 106, which grows without
    bound with ``t`` for fixed ``N``.

    Parameters
    ----------
    z : complex
        Exponent of ``e^{zt}``; finite.
    alpha : float
        Derivative order, ``0 < alpha < 1``.
    t : array_like of float
        Times, ``t > 0`` (the ``k = 0`` term ``t^-alpha`` is singular at 0).
    terms : int, default 60
        The upper summation index ``N`` of Eq 105 (the sum has ``N + 1`` terms,
        ``k = 0..N``); ``N >= 1``.  Thesis Figure 2 uses ``N = 60``.

    Returns
    -------
    ndarray of complex128
        Partial sums, shaped like ``t`` (a numpy scalar for scalar ``t``).

    Raises
    ------
    InputError
        For ``alpha`` outside (0, 1), non-finite ``z``, non-positive or
        non-finite ``t``, or ``terms < 1``.

    Notes
    -----
    The terms are generated by the recurrence
    ``c_0 = t^-alpha / Gamma(1-alpha)``, ``c_k = c_{k-1} z t / (k - alpha)``,
    so no Gamma function of large argument is formed and large ``N`` only
    underflows the tail terms to zero.  For ``Re z < 0`` and ``|z t| >> 1`` the
    sum suffers cancellation of order ``e^{|z t|}`` times machine epsilon,
    which is intrinsic to Eq 105.
    """
    zc = check_z(z)
    a = check_alpha(alpha)
    tt = check_times(t)
    n = check_terms(terms)
    w = zc * tt
    term = (tt ** (-a) / math.gamma(1.0 - a)).astype(np.complex128)
    total = term.copy()
    for k in range(1, n + 1):
        term = term * (w / (k - a))
        total += term
    return as_output(total)


def residue(z: complex, alpha: float, t: ArrayLike) -> NDArray:
    r"""Intermediate-range residue approximation ``z^alpha e^{zt}`` (thesis Eq 114, 123).

    This is the residue of ``s^alpha e^{st} / (s - z)`` at its pole ``s = z``;
    the neglected branch-cut integral decays algebraically, like
    ``sin(alpha pi) Gamma(alpha+1) / (pi z t^{alpha+1})`` (the leading term of
    the corrected Eq 124), see :func:`asymptotic`.

    Parameters
    ----------
    z : complex
        Pole; finite.  ``z^alpha`` uses the principal branch,
        ``-pi < arg z <= pi``.
    alpha : float
        Derivative order, ``0 < alpha < 1``.
    t : array_like of float
        Times, ``t >= 0``.

    Returns
    -------
    ndarray of complex128
        ``z^alpha e^{zt}``, shaped like ``t``.

    Raises
    ------
    InputError
        For ``alpha`` outside (0, 1), non-finite ``z`` or negative / non-finite ``t``.

    Notes
    -----
    On the branch cut itself (``z`` real and negative) the pole lies on the
    cut and the principal value ``|z|^alpha e^{i alpha pi}`` carries a spurious
    imaginary part ``|z|^alpha sin(alpha pi) e^{zt}``: the exact derivative is
    real there, and this approximation is not meaningful.
    """
    zc = check_z(z)
    a = check_alpha(alpha)
    tt = check_times(t, allow_zero=True)
    za = 0j if zc == 0 else complex(np.power(zc, a))
    return as_output(za * np.exp(zc * tt))


def asymptotic(z: complex, alpha: float, t: ArrayLike, *, terms: int | None = None) -> NDArray:
    r"""Large-``t`` asymptotic expansion of ``D^alpha[e^{zt}]`` (corrected thesis Eq 121).

    .. math::
        D^\alpha[e^{zt}] \sim z^\alpha e^{zt} + \frac{\sin\alpha\pi}{\pi}
        \sum_{n\ge 0} \frac{(-1)^n\,\Gamma(\alpha+n+1)}{z^{n+1}\,t^{\alpha+n+1}},
        \qquad t \to \infty

    The sum is Watson's lemma applied to the branch-cut integral of Eq 116/118;
    the OCR of Eq 120-122 and 124 lost the factor ``(-1)^n / z^{n+1}`` (and wrote
    the prefactor as ``1/(Gamma(alpha) Gamma(1-alpha))``, which equals
    ``sin(alpha pi)/pi`` by the reflection formula Eq 117).

    Parameters
    ----------
    z : complex
        Finite and non-zero.
    alpha : float
        Derivative order, ``0 < alpha < 1``.
    t : array_like of float
        Times, ``t > 0``.
    terms : int or None, default None
        Number of Watson terms kept, ``n = 0..terms-1`` (``terms >= 1``).  The
        series diverges for fixed ``t``; ``None`` applies optimal truncation at
        each ``t``: it keeps the terms up to and including the smallest one
        (``n < |z t| - alpha``, at most 100 terms), which leaves an error of
        roughly ``exp(-|z t|)`` times the leading term.

    Returns
    -------
    ndarray of complex128
        Shaped like ``t``.

    Raises
    ------
    InputError
        For ``z = 0`` or non-finite, ``alpha`` outside (0, 1), non-positive
        ``t`` or ``terms < 1``.

    Notes
    -----
    On the negative real axis the residue term has the spurious imaginary part
    described in :func:`residue`; the real part is still asymptotically correct.
    """
    zc = check_z(z)
    if zc == 0:
        raise InputError("`z` must be non-zero for the asymptotic expansion; got 0j")
    a = check_alpha(alpha)
    tt = check_times(t)
    w = zc * tt
    if terms is None:
        n_keep = np.clip(np.ceil(np.abs(w) - a), 1, _MAX_WATSON_TERMS)
        n_max = int(n_keep.max()) if n_keep.size else 1
    else:
        n_max = check_terms(terms)
        n_keep = np.full(tt.shape, n_max)
    term = math.gamma(a + 1.0) / (w * tt**a)  # n = 0: Gamma(alpha+1) / (z t^{alpha+1})
    total = term.copy()
    for n in range(1, n_max):
        term = term * (-(a + n) / w)
        total += np.where(n < n_keep, term, 0.0)
    return as_output(residue(zc, a, tt) + (math.sin(a * math.pi) / math.pi) * total)


# --------------------------------------------------------------------------- exact values
def exact(z: complex, alpha: float, t: ArrayLike) -> NDArray:
    r"""Exact ``D^alpha[e^{zt}] = t^{-alpha} E_{1,1-alpha}(z t)`` (sum of thesis Eq 101).

    ``E_{a,b}(w) = sum_k w^k / Gamma(a k + b)`` is the two-parameter
    Mittag-Leffler function, evaluated with ``pymittagleffler`` (Garrappa's
    algorithm, accurate to about 1e-13 relative on the tested range).  It is an
    entire function of ``z``, so there is no branch cut here.

    Parameters
    ----------
    z : complex
        Finite.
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
    SolverError
        If the Mittag-Leffler routine returns a non-finite value, e.g. because
        ``Re(z t) > ~709`` overflows double precision.
    """
    from pymittagleffler import mittag_leffler

    zc = check_z(z)
    a = check_alpha(alpha)
    tt = check_times(t)
    w = (zc * tt).ravel()
    ml = np.asarray(mittag_leffler(w, 1.0, 1.0 - a), dtype=np.complex128).reshape(tt.shape)
    bad = ~np.isfinite(ml)
    if np.any(bad):
        wb = w[int(np.flatnonzero(bad.ravel())[0])]
        raise SolverError(
            f"Mittag-Leffler evaluation returned a non-finite value at z*t = {wb:.6g}"
            + (" (e^{zt} overflows double precision)" if wb.real > 700 else "")
        )
    return as_output(tt ** (-a) * ml)
