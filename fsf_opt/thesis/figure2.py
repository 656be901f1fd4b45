"""Thesis Figure 2: the normalised generalised sinusoid
``w_n^-a D^a[e^(-zeta w_n t) sin w_d t]`` by the short-range series (Eq 126), the
intermediate-range residue approximation (Eq 128) and the exact Mittag-Leffler value.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fsf_opt._errors import InputError
from fsf_opt.fractional.fracexp import (
    as_output,
    check_alpha,
    check_real,
    check_terms,
    check_times,
    exact,
    residue,
    series,
)

__all__ = ["generalized_sinusoid", "plot_figure2"]

Kind = Literal["series", "residue", "exact"]
_KINDS = ("series", "residue", "exact")


# --------------------------------------------------------------------------- Figure 2
def generalized_sinusoid(kind: Kind, alpha: float, zeta: float, omega_n: float,
                         theta: ArrayLike, *, terms: int = 60) -> NDArray:
    r"""Normalised fractional derivative of a damped sinusoid (thesis Eq 125-128, Figure 2).

    Returns

    .. math:: f(\theta) = \omega_n^{-\alpha}\,\mathrm{Im}\,D_t^\alpha[e^{zt}]
              = \omega_n^{-\alpha}\,D_t^\alpha\bigl[e^{-\zeta\omega_n t}\sin\omega_d t\bigr]
              = \tfrac12\,\omega_n^{-\alpha}\,D_t^\alpha\bigl[(e^{zt}-e^{\bar z t})/i\bigr]

    at ``t = theta / omega_n``, with ``z = (-zeta + i sqrt(1 - zeta^2)) omega_n``
    (Eq 93).  ``kind`` selects the approximation of ``D^alpha[e^{zt}]``:
    ``"series"`` (Eq 105, giving Eq 126), ``"residue"`` (Eq 123, giving Eq 128)
    or ``"exact"`` (``t^-alpha E_{1,1-alpha}(z t)``).

    Parameters
    ----------
    kind : {"series", "residue", "exact"}
    alpha : float
        Derivative order, ``0 < alpha < 1``.
    zeta : float
        Damping ratio, ``0 <= zeta < 1`` (underdamped).
    omega_n : float
        Natural frequency, ``> 0``.
    theta : array_like of float
        Dimensionless time ``omega_n t`` (Eq 103); ``> 0`` (``>= 0`` for
        ``"residue"``).
    terms : int, default 60
        ``N`` of Eq 105/126 (used by ``"series"`` only).

    Returns
    -------
    ndarray of float64
        ``f(theta)``, shaped like ``theta``.

    Raises
    ------
    InputError
        For an unknown ``kind`` or bad parameters.

    Notes
    -----
    Which real combination.  Eq 91 and the normalisation labels of Eq 126 and
    128 name ``(1/2) omega_n^-alpha D^alpha[e^{zt} + e^{conj(z) t}]``, which is
    ``omega_n^-alpha Re D^alpha[e^{zt}]`` (the cosine-like response).  But the
    formulas actually written, Eq 125 ``2 sum Im(z^n) t^{n-alpha}/Gamma(...)``
    and Eq 127 ``2 Im(z^alpha e^{zt})``, both take imaginary parts, and the text
    says they are for "zero initial displacement", i.e. the sine-like response
    ``X = e^{-zeta omega_n t} sin(omega_d t) = Im e^{zt}`` (``X(0) = 0``).  Since
    ``D^alpha`` is real-linear and ``t`` is real, ``D^alpha[Im e^{zt}] =
    Im D^alpha[e^{zt}]``, and dividing Eq 125/127 by ``2 omega_n^alpha`` gives
    ``omega_n^-alpha Im(.)`` for both.  That is the only combination consistent
    between Eq 125/126 and Eq 127/128, so all three kinds use it (it also stays
    finite as ``theta -> 0``, whereas the real part diverges like
    ``theta^-alpha``).  In ``theta`` the curve does not depend on ``omega_n``:
    ``omega_n^-alpha D_t^alpha[e^{zt}] = D_theta^alpha[e^{z theta / omega_n}]``.
    """
    if kind not in _KINDS:
        raise InputError(f"`kind` must be one of {', '.join(map(repr, _KINDS))}; got {kind!r}")
    a = check_alpha(alpha)
    zeta_ = check_real(zeta, "zeta", low=0.0, high=1.0, low_open=False, high_open=True)
    wn = check_real(omega_n, "omega_n", low=0.0, high=math.inf, low_open=True, high_open=True)
    th = check_times(theta, "theta", allow_zero=(kind == "residue"))
    n = check_terms(terms)
    z = complex(-zeta_, math.sqrt(1.0 - zeta_ * zeta_)) * wn
    t = th / wn
    if kind == "series":
        value = series(z, a, t, terms=n)
    elif kind == "residue":
        value = residue(z, a, t)
    else:
        value = exact(z, a, t)
    return as_output(np.asarray(np.imag(value) * wn ** (-a), dtype=np.float64))


def plot_figure2(path: str | os.PathLike[str], *, alpha: float = 0.5, zeta: float = 0.1,
                 omega_n: float = math.pi, terms: int = 60, theta_max: float = 30.0) -> Path:
    """Regenerate thesis Figure 2 as a PNG file.

    Plots the series (Eq 126), residue (Eq 128) and exact curves of
    :func:`generalized_sinusoid` against ``theta = omega_n t``.  The defaults are
    the thesis values (``alpha = 0.5``, ``zeta = 0.1``, ``omega_n = pi``,
    ``N = 60``); ``theta_max = 30`` shows the series breaking away near
    ``theta ~ 24`` and the residue curve joining the exact one within the
    first cycle.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; must end in ``.png`` and its directory must exist.  It is
        written atomically (temporary file in the same directory, then
        :func:`os.replace`).
    alpha, zeta, omega_n, terms
        As in :func:`generalized_sinusoid`.
    theta_max : float, default 30.0
        Right end of the ``theta`` axis, ``> 0``.

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    InputError
        For a bad path or parameters.
    """
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise InputError(f"`path` must end in .png; got {str(out)!r}")
    if not out.parent.is_dir():
        raise InputError(f"`path` directory does not exist: {str(out.parent)!r}")
    tmax = check_real(theta_max, "theta_max", low=0.0, high=math.inf, low_open=True,
                       high_open=True)
    theta = np.linspace(tmax / 3000.0, tmax, 3000)
    curves = {k: generalized_sinusoid(k, alpha, zeta, omega_n, theta, terms=terms)
              for k in ("exact", "series", "residue")}

    from matplotlib.backends.backend_agg import FigureCanvasAgg  # lazy: keeps import cheap
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 5.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(theta, curves["exact"], color="k", lw=2.0, label="exact  $t^{-\\alpha}E_{1,1-\\alpha}"
            "(zt)$")
    ax.plot(theta, curves["series"], color="tab:blue", ls="--", lw=1.5,
            label=f"short range, series Eq (126), N = {terms}")
    ax.plot(theta, curves["residue"], color="tab:red", ls=":", lw=2.0,
            label="intermediate range, residue Eq (128)")
    span = float(np.max(np.abs(curves["exact"])))
    ax.set_ylim(-1.3 * span, 1.6 * span)  # the diverging series runs off the axes
    ax.set_xlim(0.0, tmax)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel(r"dimensionless time $\theta = \omega_n t$")
    ax.set_ylabel(r"$\omega_n^{-\alpha}\,D^{\alpha}[e^{-\zeta\omega_n t}\sin\omega_d t]$")
    ax.set_title("Thesis Figure 2: fractional derivative of generalized sinusoid\n"
                 rf"$\alpha$ = {alpha:g}, $\zeta$ = {zeta:g}, $\omega_n$ = {omega_n:.4g}")
    ax.legend(loc="upper right", fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()

    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=".png.tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format="png")
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
