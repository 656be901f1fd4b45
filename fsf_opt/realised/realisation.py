"""Band-limited rational realisation of fractional differentiators (the realised loop).

The realised loop of docs/conventions.md replaces each ideal ``D^h`` (``0 < h < 1``) by an
Oustaloup recursive filter over a stated band ``[wb, wh]`` with a stated number of
first-order sections; a channel of order ``1 < k < 2`` is realised as ``D^(k-1)`` of
the velocity.  Each filter is realised in state space as a cascade of first-order
sections ``(s - z_k) / (s - p_k)``, one state per section, never through the
expanded transfer-function polynomials (whose coefficients span many decades and
lose all accuracy for 10+ sections).

References
----------
.. [1] A. Oustaloup, F. Levron, B. Mathieu, F. M. Nanot, "Frequency-band complex
   noninteger differentiator: characterization and synthesis", IEEE Trans. Circuits
   Syst. I 47(1), 25-39, 2000.
.. [2] C. A. Monje, Y. Q. Chen, B. M. Vinagre, D. Xue, V. Feliu, *Fractional-order
   Systems and Controls*, Springer, 2010, Sec. 12.3 (Oustaloup recursive
   approximation).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._validate import as_matrix, check_square
from fsf_opt.model.rolloff import RollOff, cascade

__all__ = [
    "RationalFilter",
    "ChannelFilter",
    "RealisedPlant",
    "oustaloup",
    "channel_filter",
    "realise_channels",
]

DISPLACEMENT = "displacement"
VELOCITY = "velocity"


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=np.float64)
    arr.setflags(write=False)
    return arr


def _check_band(band: object) -> tuple[float, float]:
    try:
        wb, wh = (float(v) for v in band)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise InputError(f"`band` must be a pair (wb, wh) of frequencies; got {band!r}") from None
    if not (np.isfinite(wb) and np.isfinite(wh) and 0.0 < wb < wh):
        raise InputError(f"`band` must satisfy 0 < wb < wh (finite); got {band!r}")
    return wb, wh


def _check_sections(sections: object) -> int:
    if isinstance(sections, bool) or not isinstance(sections, (int, np.integer)):
        raise InputError(f"`sections` must be an integer >= 1; got {sections!r}")
    if sections < 1:
        raise InputError(f"`sections` must be an integer >= 1; got {sections!r}")
    return int(sections)


def _check_order(value: object, name: str, lo: float, hi: float, *,
                 closed_lo: bool) -> float:
    try:
        h = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a number; got {value!r}") from None
    ok_lo = h >= lo if closed_lo else h > lo
    if not (np.isfinite(h) and ok_lo and h < hi):
        interval = f"{'[' if closed_lo else '('}{lo:g}, {hi:g})"
        raise InputError(f"`{name}` must lie in {interval}; got {value!r}")
    return h


@dataclass(frozen=True, kw_only=True)
class RationalFilter:
    """Oustaloup approximation ``H(s) = gain * prod_k (s - z_k) / (s - p_k)`` of ``s^h``.

    Attributes
    ----------
    order : float
        The approximated order ``h`` (``0 < h < 1``).
    zeros, poles : ndarray, shape (sections,)
        Real negative zeros ``z_k`` and poles ``p_k`` (increasing magnitude).
    gain : float
        Positive gain, set so that ``|H(j wu)| = wu^h`` at ``wu = sqrt(wb wh)``.
    band : tuple of float
        ``(wb, wh)`` in rad/s.
    sections : int
        Number of zero/pole pairs (= number of states of :meth:`state_space`).
    """

    order: float
    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    band: tuple[float, float]
    sections: int

    def __post_init__(self) -> None:
        z = _readonly(self.zeros)
        p = _readonly(self.poles)
        object.__setattr__(self, "zeros", z)
        object.__setattr__(self, "poles", p)
        if z.shape != (self.sections,) or p.shape != (self.sections,):
            raise InputError(f"`zeros` and `poles` must have shape ({self.sections},); got "
                             f"{z.shape} and {p.shape}")
        if not (np.all(z < 0) and np.all(p < 0)):
            raise InputError("`zeros` and `poles` must be real and negative")
        if not (np.isfinite(self.gain) and self.gain > 0):
            raise InputError(f"`gain` must be positive and finite; got {self.gain!r}")

    def frequency_response(self, w: object) -> np.ndarray:
        """Complex response ``H(j w)`` from the zero/pole/gain form.

        Parameters
        ----------
        w : array_like
            Angular frequencies in rad/s.

        Returns
        -------
        ndarray of complex
            Same shape as ``w``.
        """
        s = 1j * np.asarray(w, dtype=np.float64)
        ratio = (s[..., None] - self.zeros) / (s[..., None] - self.poles)
        return self.gain * np.prod(ratio, axis=-1)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Cascade of first-order sections as ``(A, B, C, D)`` (float64).

        Section ``k`` is ``x_k' = p_k x_k + u_k``, ``y_k = (p_k - z_k) x_k + u_k``
        (i.e. ``(s - z_k)/(s - p_k) = 1 + (p_k - z_k)/(s - p_k)``) with
        ``u_1 = u``, ``u_(k+1) = y_k`` and output ``gain * y_N``.  ``A`` is lower
        triangular with the poles on its diagonal, so its eigenvalues are exact.

        Returns
        -------
        A : ndarray, shape (N, N)
        B : ndarray, shape (N, 1)
        C : ndarray, shape (1, N)
        D : ndarray, shape (1, 1)
        """
        n = self.sections
        c = self.poles - self.zeros  # residue of each section (negative)
        # x_k' = p_k x_k + u_k and u_k = u + sum_{j<k} c_j x_j (every d_k = 1).
        A = np.diag(self.poles) + np.tril(np.ones((n, n)), -1) * c[None, :]
        B = np.ones((n, 1))
        C = self.gain * c[None, :].copy()
        D = np.array([[self.gain]])
        return A, B, C, D


def oustaloup(h: float, *, band: Sequence[float] = (0.1, 100.0),
              sections: int = 9) -> RationalFilter:
    """Oustaloup recursive approximation of ``s^h`` over ``band``.

    With ``N = sections`` and ``r = wh / wb`` the zeros and poles are
    (Oustaloup et al. 2000 [1]_, Monje et al. 2010 [2]_ Eq 12.6 with ``2N+1 -> N``)::

        z_k = -wb r^((2k - 1 - h) / (2N)),   p_k = -wb r^((2k - 1 + h) / (2N)),
        k = 1, ..., N,

    and the gain makes ``|H(j wu)| = wu^h`` at the geometric centre
    ``wu = sqrt(wb wh)``.  For odd ``N = 2M + 1`` this is the usual ``k = -M..M``
    form.  Outside the band ``H`` flattens (``gain`` at ``w -> 0``, a constant
    ``~ wh^h`` at ``w -> inf``), so the filter is proper and stable.

    Parameters
    ----------
    h : float
        Order, ``0 < h < 1``.
    band : (float, float)
        ``(wb, wh)`` with ``0 < wb < wh``, rad/s.
    sections : int
        Number of zero/pole pairs, ``>= 1``.

    Returns
    -------
    RationalFilter

    Raises
    ------
    InputError
        ``h`` outside ``(0, 1)``, a bad band or ``sections < 1``.

    References
    ----------
    .. [1] Oustaloup, Levron, Mathieu, Nanot, IEEE TCAS-I 47(1), 2000.
    .. [2] Monje, Chen, Vinagre, Xue, Feliu, *Fractional-order Systems and Controls*,
       Springer, 2010.
    """
    h = _check_order(h, "h", 0.0, 1.0, closed_lo=False)
    wb, wh = _check_band(band)
    n = _check_sections(sections)
    k = np.arange(1, n + 1, dtype=np.float64)
    log_r = np.log(wh / wb)
    zeros = -wb * np.exp(log_r * (2 * k - 1 - h) / (2 * n))
    poles = -wb * np.exp(log_r * (2 * k - 1 + h) / (2 * n))
    wu = np.sqrt(wb * wh)
    unit = np.prod(np.abs((1j * wu - zeros) / (1j * wu - poles)))
    gain = wu**h / unit
    return RationalFilter(order=h, zeros=zeros, poles=poles, gain=float(gain),
                          band=(wb, wh), sections=n)


@dataclass(frozen=True, kw_only=True)
class ChannelFilter:
    """State-space realisation of one channel ``D^order w`` of a displacement ``w``.

    Attributes
    ----------
    order : float
        Channel order in ``[0, 2)``.
    input : str
        ``"displacement"`` (order < 1) or ``"velocity"`` (order >= 1): the signal
        the filter is driven by.
    A, B, C, D : ndarray
        ``xf' = A xf + B v``, ``y = C xf + D v`` with ``v`` the input signal;
        ``A`` is ``(0, 0)`` for the integer orders 0 and 1 (pass-through).
    rational : RationalFilter or None
        The Oustaloup filter used (``None`` for integer orders).
    rolloff : RollOff or None
        The low-pass cascaded after it (:mod:`fsf_opt.model.rolloff`), if any.
    """

    order: float
    input: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    rational: RationalFilter | None = field(default=None)
    rolloff: RollOff | None = field(default=None)

    def __post_init__(self) -> None:
        if self.input not in (DISPLACEMENT, VELOCITY):
            raise InputError(f"`input` must be {DISPLACEMENT!r} or {VELOCITY!r}; got "
                             f"{self.input!r}")
        for name in ("A", "B", "C", "D"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        n = self.A.shape[0]
        if (self.A.shape != (n, n) or self.B.shape != (n, 1) or self.C.shape != (1, n)
                or self.D.shape != (1, 1)):
            raise InputError("`A, B, C, D` must have shapes (n, n), (n, 1), (1, n), (1, 1); "
                             f"got {self.A.shape}, {self.B.shape}, {self.C.shape}, "
                             f"{self.D.shape}")

    @property
    def n_states(self) -> int:
        """Number of filter states."""
        return self.A.shape[0]

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` as writable float64 copies."""
        return (self.A.copy(), self.B.copy(), self.C.copy(), self.D.copy())


def channel_filter(order: float, *, band: Sequence[float] = (0.1, 100.0),
                   sections: int = 9, rolloff: RollOff | None = None) -> ChannelFilter:
    """Realise the channel ``D^order`` of a displacement signal, ``0 <= order < 2``.

    - ``order == 0``: the displacement itself (``D = 1``, no states);
    - ``order == 1``: the velocity itself (``D = 1``, no states);
    - ``0 < order < 1``: Oustaloup filter of order ``order`` on the displacement;
    - ``1 < order < 2``: Oustaloup filter of order ``order - 1`` on the velocity
      (docs/conventions.md, "realised loop").

    Parameters
    ----------
    order : float
        Channel order (a ``fractions.Fraction`` is fine).
    band, sections
        As in :func:`oustaloup` (ignored for the integer orders).
    rolloff : RollOff, optional
        A low-pass after the filter (:func:`fsf_opt.model.rolloff.cascade`); then every
        channel, the integer ones included, has ``rolloff.order`` more states and no
        feedthrough.

    Returns
    -------
    ChannelFilter

    Raises
    ------
    InputError
        ``order`` outside ``[0, 2)``, a bad band or ``sections``.
    """
    k = _check_order(order, "order", 0.0, 2.0, closed_lo=True)
    wb, wh = _check_band(band)
    n = _check_sections(sections)
    signal = DISPLACEMENT if k < 1.0 else VELOCITY
    rational = None
    if k in (0.0, 1.0):  # the displacement or the velocity itself
        A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    else:
        rational = oustaloup(k if k < 1.0 else k - 1.0, band=(wb, wh), sections=n)
        A, B, C, D = rational.state_space()
    if rolloff is not None:
        A, B, C, D = cascade(A, B, C, D, rolloff)
    return ChannelFilter(order=k, input=signal, A=A, B=B, C=C, D=D, rational=rational,
                         rolloff=rolloff)


@dataclass(frozen=True, kw_only=True)
class RealisedPlant:
    """Plant augmented with the channel filters: ``xa = [x; xf]``, ``y = C xa``.

    Attributes
    ----------
    A, B, C : ndarray
        Augmented matrices (``n_plant + n_filter`` states, one output per channel).
    n_plant : int
        Number of plant states (the first ones of ``xa``).
    filters : tuple of ChannelFilter
        One per channel, in output order.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    n_plant: int
    filters: tuple[ChannelFilter, ...]

    def __post_init__(self) -> None:
        for name in ("A", "B", "C"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def n_filter(self) -> int:
        """Number of filter states."""
        return self.A.shape[0] - self.n_plant

    def embed(self, X: object, name: str = "X") -> np.ndarray:
        """``blkdiag(X, 0)``: a plant weight or covariance padded with zeros.

        Used for ``Q`` and ``X0`` of the realised loop (filters start at rest and
        carry no weight).
        """
        X = as_matrix(X, name, shape=(self.n_plant, self.n_plant))
        out = np.zeros(self.A.shape)
        out[: self.n_plant, : self.n_plant] = X
        return out


def realise_channels(A: object, B: object, C_disp: object, C_vel: object,
                     orders: Sequence[float], *, band: Sequence[float] = (0.1, 100.0),
                     sections: int = 9, rolloff: RollOff | None = None) -> RealisedPlant:
    """Augment ``x' = A x + B u`` with a realised channel ``D^order_i`` per output.

    Channel ``i`` measures ``D^orders[i]`` of the displacement ``C_disp[i] @ x``,
    whose velocity is ``C_vel[i] @ x``; its filter (:func:`channel_filter`) is
    driven by whichever of the two it needs.  The augmented plant is::

        [x ]'   [A       0 ] [x ]   [B]
        [xf]  = [Bf Cin  Af] [xf] + [0] u,   y = [Df Cin, Cf] [x; xf].

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C_disp, C_vel : (p, n) array_like
        Rows giving the displacement and velocity of each channel's DOF.
    orders : sequence of float, length p
        Channel orders in ``[0, 2)``.
    band, sections
        Oustaloup band and sections (:func:`oustaloup`).
    rolloff : RollOff, optional
        A low-pass after every channel filter (:func:`channel_filter`).

    Returns
    -------
    RealisedPlant

    Raises
    ------
    InputError
        Inconsistent shapes or a bad order, band or sections.
    """
    A = as_matrix(A, "A")
    n = check_square(A, "A")
    B = as_matrix(B, "B")
    if B.shape[0] != n:
        raise InputError(f"`B` must have {n} rows; got shape {B.shape}")
    orders = list(orders)
    p = len(orders)
    if p == 0:
        raise InputError("`orders` must list at least one channel; got none")
    C_disp = as_matrix(C_disp, "C_disp", shape=(p, n))
    C_vel = as_matrix(C_vel, "C_vel", shape=(p, n))
    filters = tuple(channel_filter(k, band=band, sections=sections, rolloff=rolloff)
                    for k in orders)
    nf = sum(f.n_states for f in filters)
    Aa = np.zeros((n + nf, n + nf))
    Aa[:n, :n] = A
    Ba = np.zeros((n + nf, B.shape[1]))
    Ba[:n] = B
    Ca = np.zeros((p, n + nf))
    i0 = n
    for i, f in enumerate(filters):
        cin = C_disp[i] if f.input == DISPLACEMENT else C_vel[i]
        i1 = i0 + f.n_states
        Aa[i0:i1, i0:i1] = f.A
        Aa[i0:i1, :n] = f.B @ cin[None, :]
        Ca[i, :n] = f.D[0, 0] * cin
        Ca[i, i0:i1] = f.C[0]
        i0 = i1
    return RealisedPlant(A=Aa, B=Ba, C=Ca, n_plant=n, filters=filters)
