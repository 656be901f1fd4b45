"""An optional roll-off of the realised channels (the realisation helps the robust design).

The Oustaloup filter of a channel ``D^h`` (:mod:`fsf_opt.realised.realisation`) flattens to
a constant gain ``~ wh^h`` above its band, and an integer channel (``D^0``, ``D^1``) has no
filter at all: the realised controller keeps its full gain at every FE mode above the band,
where the structure is least damped and least well known.  A roll-off puts the low-pass

.. math:: L(s) = \\prod_{k=1}^{m} \\frac{w_k}{s + w_k}, \\qquad
          w_k = w_r\\, 2^{(2k - m - 1)/2}

(``m`` lags whose corners are spaced by a factor 2 and centred geometrically on ``w_r``;
unit DC gain, phase ``-m pi/4`` at ``w_r``; order 1 is the lag ``w_r / (s + w_r)``)

after every channel filter (the plant's own viscoelastic filter is physics, not control,
and never gets one).  It is part of the controller: the design is optimised with it, the
realised loop is certified with it, and ``fsf-opt implement`` discretises it.  Its price is
the index: :func:`fsf_opt.realised.variants.compare_realisations` reports ``J/J_lqr`` of the
same gain without the roll-off beside the design's own.

``L`` is realised as a cascade of ``m`` first-order lags ``x_k' = w_k (x_(k-1) - x_k)``,
``x_0 = v`` (the channel filter's output), lower bidiagonal, so its poles ``-w_k`` are exact.
The corners are distinct on purpose: ``m`` equal lags ``(w_r/(s + w_r))^m`` (the first
version) form a Jordan block, and with one copy per channel the realised loop carried
clusters of defective eigenvalues whose rounding radius (a Hoelder bound) exceeded their
modulus, so the eigen test could not tell them from 0 (``--rolloff 2e4,2`` on
``abe_beam_realistic``: 16 such eigenvalues, realised loop inconclusive).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import InputError

__all__ = ["MAX_ROLLOFF_ORDER", "RollOff", "cascade", "parse_rolloff"]

#: Largest order ``m`` of the roll-off low-pass.
MAX_ROLLOFF_ORDER = 4


@dataclass(frozen=True)
class RollOff:
    """The low-pass ``prod_k w_k / (s + w_k)`` (module docstring) after every channel filter.

    Attributes
    ----------
    frequency : float
        Corner ``w_r`` in rad/s (finite, positive).
    order : int
        ``m``, from 1 to :data:`MAX_ROLLOFF_ORDER`.
    """

    frequency: float
    order: int = 1

    def __post_init__(self) -> None:
        w = self.frequency
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w) \
                or w <= 0:
            raise InputError(f"roll-off `frequency` must be a finite positive number of rad/s; "
                             f"got {w!r}")
        m = self.order
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= MAX_ROLLOFF_ORDER:
            raise InputError(f"roll-off `order` must be an integer from 1 to "
                             f"{MAX_ROLLOFF_ORDER}; got {m!r}")
        object.__setattr__(self, "frequency", float(w))

    def frequency_response(self, w: object) -> np.ndarray:
        """``L(j w)`` at angular frequencies ``w`` (rad/s)."""
        s = 1j * np.asarray(w, dtype=np.float64)
        out = np.ones_like(s)
        for wk in self.corners():
            out = out * (wk / (s + wk))
        return out

    def corners(self) -> np.ndarray:
        """The lag corners ``w_k`` (rad/s, ascending; module docstring)."""
        k = np.arange(1, self.order + 1)
        return self.frequency * 2.0 ** ((2 * k - self.order - 1) / 2)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of the lag cascade (``m`` states, ``D = 0``)."""
        m, w = self.order, self.corners()
        A = np.diag(-w) + np.diag(w[1:], k=-1)
        B = np.zeros((m, 1))
        B[0, 0] = w[0]
        C = np.zeros((1, m))
        C[0, -1] = 1.0
        return A, B, C, np.zeros((1, 1))

    def describe(self) -> str:
        """``"roll-off 2e+04 rad/s, order 2"``."""
        return f"roll-off {self.frequency:.4g} rad/s, order {self.order}"

    def to_json(self) -> dict:
        """``{"frequency": w_r, "order": m}`` (as in a problem file's ``[realisation]``)."""
        return {"frequency": self.frequency, "order": self.order}


def cascade(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
            rolloff: RollOff) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The SISO system ``(A, B, C, D)`` followed by ``rolloff``.

    With the roll-off ``(Ar, Br, Cr, 0)`` the series connection is::

        A_s = [[A, 0], [Br C, Ar]],  B_s = [B; Br D],  C_s = [0, Cr],  D_s = 0.

    A lower-triangular ``A`` stays lower triangular, so every pole stays exact.
    """
    Ar, Br, Cr, _ = rolloff.state_space()
    n, m = A.shape[0], Ar.shape[0]
    As = np.zeros((n + m, n + m))
    As[:n, :n] = A
    As[n:, :n] = Br @ C
    As[n:, n:] = Ar
    Bs = np.vstack([B, Br @ D])
    Cs = np.hstack([np.zeros((1, n)), Cr])
    return As, Bs, Cs, np.zeros((1, 1))


def parse_rolloff(value: object, field: str = "realisation.rolloff") -> RollOff | None:
    """A roll-off from a problem file, ``design.json`` or the command line.

    Accepted: ``None`` or ``"none"`` (no roll-off); a :class:`RollOff`; a number ``w_r``;
    a string ``"W"`` or ``"W,ORDER"``; a table ``{frequency = W, order = M}``.

    Raises
    ------
    InputError
        Anything else; the message names ``field`` and the accepted forms.
    """
    hint = (f"`{field}` must be a corner frequency in rad/s, \"W,ORDER\" (order 1 to "
            f"{MAX_ROLLOFF_ORDER}) or {{frequency = W, order = M}}")
    if value is None or (isinstance(value, str) and value.strip().lower() == "none"):
        return None
    if isinstance(value, RollOff):   # already parsed (checked when it was made)
        return value
    if isinstance(value, dict):
        extra = set(value) - {"frequency", "order"}
        if extra or "frequency" not in value:
            raise InputError(f"{hint}; got keys {sorted(value)}")
        freq, order = value["frequency"], value.get("order", 1)
    elif isinstance(value, str):
        parts = [p.strip() for p in value.split(",")]
        try:
            freq = float(parts[0])
            order = int(parts[1]) if len(parts) == 2 else 1
        except (ValueError, IndexError):
            raise InputError(f"{hint}; got {value!r}") from None
        if len(parts) > 2:
            raise InputError(f"{hint}; got {value!r}")
    else:
        freq, order = value, 1
    try:
        return RollOff(freq, order)
    except InputError as exc:
        raise InputError(f"{hint}; got {value!r} ({exc})") from None
