"""Discrete-time realisation of a design's controller (the controller that runs).

The realised controller of a design (:mod:`fsf_opt.realised.realisation`) is, per
channel ``i``, a filter ``H_i`` driven by the measured signal ``v_i`` of the channel's
DOF -- the displacement for orders below 1, the velocity for orders 1 and above
(``D^k w = D^(k-1) w'`` for ``1 < k < 2``) -- followed by the gain, ``u = -G* y``.
Integer orders are pass-throughs (``H_i = 1``).  :func:`discretise` turns it into one
discrete-time system at ``rate`` Hz::

    xc[k+1] = A xc[k] + B v[k],     u[k] = C xc[k] + D v[k]   (C = -G* Cy, D = -G* Dy)

with block-diagonal ``A`` (one block per fractional channel), by

* ``tustin`` / ``zoh`` / ``foh`` / ``backward``: :func:`scipy.signal.cont2discrete`
  (``bilinear``, ``zoh``, ``foh``, ``backward_diff``) of each channel's Oustaloup
  cascade; each channel also as second-order sections (:func:`scipy.signal.zpk2sos`
  of its discrete poles and zeros; for Tustin mapped exactly section by section);
* ``gl``: the Grunwald-Letnikov short-memory differentiator of the ideal ``D^h``
  (Podlubny 1999, Sec. 7.3): ``y[k] = T^-h sum_{j=0}^{L} c_j v[k-j]`` with
  ``c_0 = 1``, ``c_j = c_(j-1) (1 - (h + 1)/j)``, a finite impulse response on the last
  ``L = memory`` samples (memory ``L / rate`` seconds); no band, no Oustaloup filter.

Rate rule: a rate that is not a finite positive number, or above
:data:`MAX_RATE_HZ` (where ``expm(A / rate)`` is the identity to rounding), is bad
input (:class:`~fsf_opt._errors.InputError` naming ``--rate``).  A rate whose Nyquist
frequency ``pi * rate`` does not exceed the band edge ``wh`` is *accepted* with a
warning (:func:`band_warning`): the discrete filters then do not reproduce the band,
but the controller is well defined and the sampled-data certificate decides whether
the loop is stable -- this is exactly where destabilising rates are found.

References
----------
I. Podlubny, *Fractional Differential Equations*, Academic Press, 1999, Ch. 7.
G. F. Franklin, J. D. Powell, M. Workman, *Digital Control of Dynamic Systems*, 3rd
ed., Addison-Wesley, 1998, Ch. 6 (discrete equivalents).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from fsf_opt._errors import InputError
from fsf_opt.realised.realisation import channel_filter

__all__ = ["METHODS", "MAX_RATE_HZ", "DiscreteChannel", "DiscreteController",
           "band_warning", "check_rate", "discretise", "gl_weights", "measured_rows"]

METHODS = ("tustin", "zoh", "foh", "backward", "gl")
_SCIPY = {"tustin": "bilinear", "zoh": "zoh", "foh": "foh", "backward": "backward_diff"}
#: Above this the sampled plant ``expm(A/rate)`` is the identity to rounding.
MAX_RATE_HZ = 1e9
#: Largest Grunwald-Letnikov memory (samples per channel).
MAX_MEMORY = 2000


def check_rate(rate: object) -> float:
    """Validate a sampling rate in Hz (module docstring, "Rate rule").

    Raises
    ------
    InputError
        Non-numeric, non-finite, non-positive or above :data:`MAX_RATE_HZ`.
    """
    try:
        fs = float(rate)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"`--rate` must be a number of Hz; got {rate!r}") from None
    if not np.isfinite(fs) or fs <= 0:
        raise InputError(f"`--rate` must be a positive, finite number of Hz; got {rate!r}")
    if fs > MAX_RATE_HZ:
        raise InputError(f"`--rate` {fs:g} Hz is above {MAX_RATE_HZ:g} Hz, where the sampled "
                         "plant is the identity to rounding; use a realistic rate")
    return fs


def band_warning(rate: float, band: Sequence[float]) -> str | None:
    """A sentence when Nyquist ``pi * rate`` does not exceed the band edge ``wh``, else None."""
    wh = float(band[1])
    if np.pi * rate > wh:
        return None
    return (f"the Nyquist frequency {np.pi * rate:.4g} rad/s of {rate:g} Hz is below the "
            f"Oustaloup band edge {wh:g} rad/s: the discrete filters do not reproduce the "
            f"realised band (rates above {wh / np.pi:.4g} Hz do)")


def gl_weights(h: float, memory: int) -> np.ndarray:
    """Grunwald-Letnikov weights ``c_j = (-1)^j binom(h, j)``, ``j = 0..memory``."""
    j = np.arange(1, memory + 1, dtype=np.float64)
    return np.concatenate([[1.0], np.cumprod(1.0 - (h + 1.0) / j)])


@dataclass(frozen=True, kw_only=True)
class DiscreteChannel:
    """One channel ``y_i = H_i(z) v_i`` of the discrete controller.

    Attributes
    ----------
    dof, order : str, float
        The channel ``D^order`` of DOF ``dof``.
    signal : str
        ``"displacement"`` or ``"velocity"``: the measured input ``v_i``.
    A, B, C, D : ndarray
        Discrete state space of ``H_i`` (``(0, 0)`` ``A`` for a pass-through).
    kind : str
        ``"gain"`` (pass-through), ``"ss"`` (discretised Oustaloup filter) or
        ``"fir"`` (Grunwald-Letnikov).
    sos : ndarray or None
        ``(n_sections, 6)`` second-order sections ``[b0 b1 b2 1 a1 a2]`` (``"ss"``).
    taps : ndarray or None
        FIR coefficients ``T^-h c_j``, ``j = 0..memory`` (``"fir"``).
    """

    dof: str
    order: float
    signal: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    kind: str
    sos: np.ndarray | None = None
    taps: np.ndarray | None = None

    @property
    def n_states(self) -> int:
        """Number of filter states."""
        return self.A.shape[0]

    def frequency_response(self, w: object, rate: float) -> np.ndarray:
        """``H_i(exp(j w / rate))`` at angular frequencies ``w`` (rad/s)."""
        w = np.atleast_1d(np.asarray(w, dtype=np.float64))
        z = np.exp(1j * w / rate)
        if self.kind == "fir":
            return np.polyval(self.taps[::-1], 1.0 / z)
        if self.n_states == 0:
            return np.full(w.shape, self.D[0, 0], dtype=complex)
        eye = np.eye(self.n_states)
        out = [(self.C @ np.linalg.solve(zk * eye - self.A, self.B))[0, 0] for zk in z]
        return np.asarray(out) + self.D[0, 0]


@dataclass(frozen=True, kw_only=True)
class DiscreteController:
    """``xc[k+1] = A xc + B v``, ``u = C xc + D v`` at ``rate`` Hz (module docstring).

    Attributes
    ----------
    rate : float
        Sampling rate in Hz (period ``1 / rate``).
    method : str
        One of :data:`METHODS`.
    memory : int or None
        Grunwald-Letnikov memory in samples (``gl`` only).
    channels : tuple of DiscreteChannel
        Input ``v_i`` of channel ``i`` is column ``i`` of ``B`` and ``D``.
    gain : ndarray
        ``G*`` (actuators x channels).
    A, B, C, D : ndarray
        The whole controller from ``v`` (one entry per channel) to ``u``.
    band, sections
        The Oustaloup realisation the filters discretise.
    """

    rate: float
    method: str
    memory: int | None
    channels: tuple[DiscreteChannel, ...]
    gain: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    band: tuple[float, float]
    sections: int

    @property
    def n_states(self) -> int:
        """Controller states."""
        return self.A.shape[0]

    def simulate(self, v: object, x0: object = None) -> np.ndarray:
        """Outputs ``u[k]`` for inputs ``v[k]`` (rows), from state ``x0`` (default rest).

        This is the Python reference of the C step function of
        :mod:`fsf_opt.realised.controller_export`.
        """
        v = np.atleast_2d(np.asarray(v, dtype=np.float64))
        if v.shape[1] != len(self.channels):
            raise InputError(f"`v` must have one column per channel ({len(self.channels)}); "
                             f"got shape {v.shape}")
        x = np.zeros(self.n_states) if x0 is None else np.asarray(x0, dtype=np.float64)
        out = np.empty((v.shape[0], self.D.shape[0]))
        for k, vk in enumerate(v):
            out[k] = self.C @ x + self.D @ vk
            x = self.A @ x + self.B @ vk
        return out


def _sos(method: str, rate: float, f, A, B, C, D) -> np.ndarray:
    """Second-order sections of one discretised Oustaloup channel (and its roll-off)."""
    if f.rolloff is not None:  # may be strictly proper: zeros from the system pencil
        zd, pd, k = _pencil_zpk(A, B, C, D)
    elif method == "tustin":  # exact: (s - a) -> (2/T - a) z - (2/T + a), per section
        c = 2.0 * rate
        zd = (c + f.rational.zeros) / (c - f.rational.zeros)
        pd = (c + f.rational.poles) / (c - f.rational.poles)
        k = f.rational.gain * np.prod((c - f.rational.zeros) / (c - f.rational.poles))
    else:  # SISO, D != 0: zeros are eig(A - B C / D), poles eig(A), leading gain D
        d = float(D[0, 0])
        zd = np.linalg.eigvals(A - B @ C / d)
        pd = np.linalg.eigvals(A)
        zd = np.real_if_close(zd, tol=1e6)
        pd = np.real_if_close(pd, tol=1e6)
        k = d
    import scipy.signal as sig  # here, not at import: `implement` checks its input first

    lag = len(pd) - len(zd)   # strictly proper (zoh with a roll-off): zpk2sos pads zeros at
    sos = sig.zpk2sos(np.concatenate([zd, np.zeros(lag)]), pd, float(np.real(k)),
                      pairing="nearest")          # the origin, each a one-sample advance
    for _ in range(lag):      # undo each: shift one numerator with b2 = 0 by a sample
        i = next(i for i in range(sos.shape[0]) if sos[i, 2] == 0.0 and sos[i, :2].any())
        sos[i, :3] = (0.0, sos[i, 0], sos[i, 1])
    return sos


def _pencil_zpk(A, B, C, D) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros (finite generalised eigenvalues of the Rosenbrock pencil ``[[A, B], [C, D]] -
    z [[I, 0], [0, 0]]``), poles and the gain matching ``H(1)`` of a SISO system; no
    polynomial is formed (its coefficients would lose the accuracy of many sections)."""
    n = A.shape[0]
    E = np.zeros((n + 1, n + 1))
    E[:n, :n] = np.eye(n)
    alpha, beta = sla.eig(np.block([[A, B], [C, D]]), E, right=False, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-12 * np.maximum(np.abs(alpha), 1.0)
    zd = np.real_if_close(alpha[finite] / beta[finite], tol=1e6)
    pd = np.real_if_close(np.linalg.eigvals(A), tol=1e6)
    dc = (C @ np.linalg.solve(np.eye(n) - A, B) + D)[0, 0]
    k = dc * np.prod(1.0 - pd) / np.prod(1.0 - zd)
    return zd, pd, float(np.real(k))


def _fractional_part(order: float) -> float:
    return order if order < 1.0 else order - 1.0


def _channel(chan, method: str, rate: float, band, sections: int,
             memory: int | None, rolloff=None) -> DiscreteChannel:
    order = float(chan.order)
    f = channel_filter(order, band=band, sections=sections, rolloff=rolloff)
    common = dict(dof=chan.dof, order=order, signal=f.input)
    if f.n_states == 0:
        return DiscreteChannel(A=np.zeros((0, 0)), B=np.zeros((0, 1)), C=np.zeros((1, 0)),
                               D=np.ones((1, 1)), kind="gain",
                               sos=np.array([[1.0, 0, 0, 1.0, 0, 0]]), **common)
    if method == "gl":
        taps = gl_weights(_fractional_part(order), memory) * rate ** _fractional_part(order)
        A = np.eye(memory, k=-1)
        B = np.zeros((memory, 1))
        B[0, 0] = 1.0
        return DiscreteChannel(A=A, B=B, C=taps[None, 1:].copy(), D=taps[None, :1].copy(),
                               kind="fir", taps=taps, **common)
    import scipy.signal as sig

    A, B, C, D, _ = sig.cont2discrete(f.state_space(), 1.0 / rate, method=_SCIPY[method])
    return DiscreteChannel(A=A, B=B, C=C, D=D, kind="ss",
                           sos=_sos(method, rate, f, A, B, C, D), **common)


def discretise(problem, design, rate: float, *, method: str = "tustin",
               memory: int | None = None) -> DiscreteController:
    """The design's realised controller at ``rate`` Hz (module docstring).

    Parameters
    ----------
    problem : Problem
        Supplies the Oustaloup band and sections and the DOF labels.
    design : Design
        Channels and gain ``G*``.
    rate : float
        Sampling rate in Hz (:func:`check_rate`).
    method : str
        One of :data:`METHODS`.
    memory : int, optional
        ``gl`` only: samples of memory, ``1..MAX_MEMORY`` (default 200).

    Returns
    -------
    DiscreteController

    Raises
    ------
    InputError
        Bad rate, method, memory, or a design that does not fit the problem.
    """
    if method not in METHODS:
        raise InputError(f"`--method` must be one of {', '.join(METHODS)}; got {method!r}")
    rate = check_rate(rate)
    if method == "gl":
        memory = 200 if memory is None else memory
        if isinstance(memory, bool) or not isinstance(memory, int | np.integer) \
                or not 1 <= memory <= MAX_MEMORY:
            raise InputError(f"`--memory` must be an integer in 1..{MAX_MEMORY}; got {memory!r}")
        memory = int(memory)
    elif memory is not None:
        raise InputError("`--memory` applies to `--method gl` only")
    rolloff = getattr(problem, "rolloff", None)
    if method == "gl" and rolloff is not None:
        raise InputError("`--method gl` realises no roll-off, and this design has one "
                         f"({rolloff.describe()}): use tustin, zoh, foh or backward")
    for c in design.channels:
        problem.structure.dof_index(c.dof)
    G = np.asarray(design.gain, dtype=np.float64)
    if G.shape != (problem.structure.n_inputs, len(design.channels)):
        raise InputError(f"design `gain` must have shape ({problem.structure.n_inputs}, "
                         f"{len(design.channels)}) for this problem; got {G.shape}")
    chans = tuple(_channel(c, method, rate, problem.band, problem.sections, memory, rolloff)
                  for c in design.channels)
    p = len(chans)
    A = sla.block_diag(*[c.A for c in chans]) if any(c.n_states for c in chans) \
        else np.zeros((0, 0))
    n = A.shape[0]
    B = np.zeros((n, p))
    Cy = np.zeros((p, n))
    i0 = 0
    for i, c in enumerate(chans):
        B[i0:i0 + c.n_states, i] = c.B[:, 0]
        Cy[i, i0:i0 + c.n_states] = c.C[0]
        i0 += c.n_states
    Dy = np.diag([c.D[0, 0] for c in chans])
    return DiscreteController(rate=rate, method=method, memory=memory, channels=chans,
                              gain=G.copy(), A=A, B=B, C=-G @ Cy, D=-G @ Dy,
                              band=tuple(problem.band), sections=problem.sections)


def measured_rows(plant, problem, design) -> np.ndarray:
    """Rows of the realised plant state giving each channel's measured signal ``v``."""
    Cd, Cv = plant.measurement_rows(problem, design.channels)
    rows = [Cd[i] if float(c.order) < 1.0 else Cv[i] for i, c in enumerate(design.channels)]
    return np.array(rows)
