"""Values derived from a problem object, computed once while the object is alive.

Several stages derive something expensive from a :class:`~fsf_opt.model.problem.Problem`
(its LQR solution, its screening realisation, the LQR of a truncated plant) and are asked
for it again by later stages holding the same object.  :class:`PerProblem` keeps such
values keyed by the object's ``id`` (and an optional extra key), checks identity on every
hit (an ``id`` can be reused once an object is gone), and forgets everything when it
reaches its size, so that a long run over many problems holds only a few dense results.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PerProblem"]


class PerProblem:
    """A small identity-checked cache of values derived from problem objects.

    Parameters
    ----------
    size : int
        Entries kept before the cache is emptied.
    """

    def __init__(self, size: int = 8) -> None:
        self.size = int(size)
        self._entries: dict[tuple, tuple[Any, Any]] = {}

    def get(self, problem: Any, extra: Any = None) -> Any:
        """The value stored for ``problem`` (and ``extra``), or ``None``."""
        hit = self._entries.get((id(problem), extra))
        return hit[1] if hit is not None and hit[0] is problem else None

    def put(self, problem: Any, value: Any, extra: Any = None) -> Any:
        """Store ``value`` (never ``None``) for ``problem`` and return it."""
        if len(self._entries) >= self.size:
            self._entries.clear()
        self._entries[(id(problem), extra)] = (problem, value)
        return value

    def clear(self) -> None:
        """Forget every entry."""
        self._entries.clear()
