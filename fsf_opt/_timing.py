"""Progress lines around long stages: ``timed_stage(say, what, run)`` (private)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def timed_stage(say: Callable[[str], None] | None, what: str, run: Callable[[], T]) -> T:
    """``run()``, with the lines ``what ...`` and ``what done (W s wall, C s CPU)`` passed
    to ``say`` (nothing when ``say`` is None)."""
    if say is None:
        return run()
    say(f"{what} ...")
    t0, c0 = time.perf_counter(), time.process_time()
    out = run()
    say(f"{what} done ({time.perf_counter() - t0:.1f} s wall, "
        f"{time.process_time() - c0:.1f} s CPU)")
    return out
