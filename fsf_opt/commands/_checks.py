"""Checks of command-line options, run before any computation starts.

Each raises :class:`~fsf_opt._errors.InputError` with a one-line message that
names the option as the user wrote it.  The resource-sized options have upper
bounds (:data:`MAX_SAMPLES`, :data:`MAX_SIZES`; the family sizes are bounded by
each problem file's ``family.max``).
"""

from __future__ import annotations

import math

from fsf_opt._errors import InputError
from fsf_opt._validate import check_interval

#: Largest ``certify --samples`` (Monte-Carlo samples of the robustness evidence).
MAX_SAMPLES = 100_000
#: Largest number of sizes in ``bench --scale --sizes``.
MAX_SIZES = 50


def check_int(value: int | None, option: str, low: int, high: int | None = None) -> None:
    """``low <= value <= high`` (``None`` passes: the option was not given)."""
    if value is None:
        return
    if value < low or (high is not None and value > high):
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise InputError(f"`{option}` must be an integer {span}; got {value}")


def check_float(value: float | None, option: str, low: float = 0.0, high: float = math.inf,
                *, low_open: bool = False) -> None:
    """A finite ``value`` in ``[low, high]`` (``(low, high]`` with ``low_open``); ``None``
    passes (:func:`fsf_opt._validate.check_interval`)."""
    if value is not None:
        check_interval(value, option, low=low, high=high, low_open=low_open)


def check_scheduler(scheduler: str | None, option: str = "--scheduler") -> None:
    """A local scheduler name, or the address of a Dask scheduler that answers now."""
    from fsf_opt.optimise.sweep import LOCAL_SCHEDULERS, connect

    if scheduler is None or scheduler in LOCAL_SCHEDULERS:
        return
    if "://" not in scheduler and ":" not in scheduler:
        raise InputError(f"`{option}` must be one of {', '.join(LOCAL_SCHEDULERS)} or a Dask "
                         f"scheduler address such as tcp://HOST:8786; got {scheduler!r}")
    connect(scheduler, 5.0).close()


def parse_sizes(text: str | None, family_bounds: dict[str, tuple[int, int]]) -> tuple | None:
    """``--sizes "3,5,8"`` -> ``(3, 5, 8)``, each inside every family's ``[min, max]``."""
    if text is None:
        return None
    parts = [s.strip() for s in text.split(",")]
    try:
        sizes = tuple(int(s) for s in parts)
    except ValueError:
        raise InputError(f"`--sizes` must be comma-separated integers such as 10,20,40; got "
                         f"{text!r}") from None
    if not 1 <= len(sizes) <= MAX_SIZES:
        raise InputError(f"`--sizes` must list 1 to {MAX_SIZES} sizes; got {len(sizes)}")
    for fam, (lo, hi) in family_bounds.items():
        bad = [n for n in sizes if not lo <= n <= hi]
        if bad:
            raise InputError(f"`--sizes` {bad[0]} is outside [{lo}, {hi}], the sizes of "
                             f"{fam} (`family.min`, `family.max`)")
    return sizes
