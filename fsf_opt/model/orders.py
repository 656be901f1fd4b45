"""Rational derivative orders and the commensurate base order.

The thesis poses every equation in derivatives of order ``k/n`` (thesis Eq 25,
70): the base order ``g = 1/n`` must divide every order that appears, including
the viscoelastic order ``b`` of ``K_V D^b`` (thesis Eq 68-70).  Orders are kept
as :class:`fractions.Fraction` so that this test is exact.
"""

from __future__ import annotations

import math
from fractions import Fraction

from fsf_opt._errors import InputError

#: Largest denominator accepted for an order: larger ones make the expanded
#: system (of size ``2 N n``) impractically large and are almost always typos.
MAX_DENOMINATOR = 24


def parse_order(value: object, *, name: str = "order") -> Fraction:
    """Read a derivative order given as ``"3/2"``, ``1.5``, ``Fraction`` or int.

    Parameters
    ----------
    value
        The order.  Floats are accepted when they are (to 1e-12) a fraction with
        denominator at most :data:`MAX_DENOMINATOR`.
    name
        Field name used in error messages.

    Raises
    ------
    InputError
        If the value is not a finite, non-negative rational with a small
        denominator.
    """
    if isinstance(value, bool):
        raise InputError(f"`{name}` must be a rational number such as '1/2'; got {value!r}")
    if isinstance(value, Fraction):
        frac = value
    elif isinstance(value, int):
        frac = Fraction(value)
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(f"`{name}` must be finite; got {value!r}")
        frac = Fraction(value).limit_denominator(MAX_DENOMINATOR)
        if abs(float(frac) - value) > 1e-12:
            raise InputError(
                f"`{name}` = {value!r} is not a fraction with denominator <= "
                f"{MAX_DENOMINATOR}; give it as 'p/q'"
            )
    elif isinstance(value, str):
        try:
            frac = Fraction(value.strip())
        except (ValueError, ZeroDivisionError):
            raise InputError(
                f"`{name}` must be a rational number such as '1/2'; got {value!r}"
            ) from None
    else:
        raise InputError(f"`{name}` must be a rational number such as '1/2'; got {value!r}")
    if frac < 0:
        raise InputError(f"`{name}` must be non-negative; got {frac}")
    if frac.denominator > MAX_DENOMINATOR:
        raise InputError(
            f"`{name}` = {frac} has denominator {frac.denominator} > {MAX_DENOMINATOR}; "
            "orders must be commensurate with a small base order"
        )
    return frac


def format_order(order: Fraction) -> str:
    """Return ``"p/q"`` (or ``"p"`` for integers), the JSON form of an order."""
    return str(Fraction(order))


def base_denominator(n: int, orders: list[Fraction] | tuple[Fraction, ...] = ()) -> int:
    """Smallest ``m`` that is a multiple of ``n`` and makes every order a multiple of ``1/m``.

    Parameters
    ----------
    n
        The requested base-order denominator (thesis: ``alpha = 1/n``).
    orders
        Other orders of the model (viscoelastic ``b``, channel orders).

    Raises
    ------
    InputError
        If ``n < 1`` or the common denominator exceeds :data:`MAX_DENOMINATOR`.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InputError(f"`n` (base order 1/n) must be an integer >= 1; got {n!r}")
    m = n
    for order in orders:
        m = math.lcm(m, Fraction(order).denominator)
    if m > MAX_DENOMINATOR:
        raise InputError(
            f"orders {[format_order(o) for o in orders]} with base 1/{n} need base order "
            f"1/{m}; denominators above {MAX_DENOMINATOR} are not supported"
        )
    return m
