"""A plain text progress bar on stderr, shared by ``bench`` and ``bench --scale``."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """A plain text progress bar on stderr (no dependency)."""

    def __init__(self, total: int, label: str, *, enabled: bool = True, width: int = 28):
        self.total, self.label, self.enabled, self.width = max(total, 1), label, enabled, width
        self.done = 0
        self.t0 = time.perf_counter()

    def step(self, what: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        frac = self.done / self.total
        bar = "#" * int(frac * self.width)
        print(f"\r{self.label} [{bar:<{self.width}}] {self.done}/{self.total} "
              f"{time.perf_counter() - self.t0:6.1f}s  {what[:40]:<40}", end="",
              file=sys.stderr, flush=True)
        if self.done >= self.total:
            print(file=sys.stderr, flush=True)
