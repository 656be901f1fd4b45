"""A persistent store of ``J_lqr`` for large plants: solve each CARE once (issue 8).

``J_lqr`` of a plant of thousands of states needs the full Newton-Kleinman CARE (minutes:
the 4080-state ``frame``), and every ``design``, ``bench`` and ``certify`` of the same
problem needs the same number.  From :data:`STORE_STATES` modal plant states on, the scalar
result ``(J_lqr, J_lqr_error)`` is kept in a small JSON file named by a SHA-256 digest of
everything it depends on (:func:`problem_key`: the model's matrices, the weights, the
``X0`` spec; their shapes and IEEE bytes) and :data:`STORE_VERSION` with the package
version.  A changed model, weight or solver gives a new name; nothing is ever looked up
by problem name.

The folder is ``$FSF_OPT_CACHE`` if set (an empty value or ``off`` turns the store off),
else ``$XDG_CACHE_HOME/fsf-opt``, else ``~/.cache/fsf-opt``.  Files are written
atomically; an unreadable, malformed or implausible file (non-finite, ``J <= 0``, a
negative error) is ignored and recomputed, never trusted.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["STORE_STATES", "lookup", "problem_key", "remember", "store_dir", "store_key"]

#: Plants from this many modal states (``2 N``) on use the store.
STORE_STATES = 1500
#: Bumped whenever the CARE or its error bound changes meaning.
STORE_VERSION = 1


def store_dir() -> Path | None:
    """The store's folder (module docstring), or ``None`` when it is turned off."""
    env = os.environ.get("FSF_OPT_CACHE")
    if env is not None:
        return None if env.strip() in ("", "off") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "fsf-opt"


def store_key(*arrays: np.ndarray) -> str:
    """SHA-256 of the arrays' shapes and float64 bytes, the store and package versions."""
    from fsf_opt import __version__

    h = hashlib.sha256(f"lqr-v{STORE_VERSION}-{__version__}".encode())
    for a in arrays:
        x = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
        h.update(repr(x.shape).encode())
        h.update(x.tobytes())
    return h.hexdigest()


def problem_key(problem) -> str:
    """:func:`store_key` of what a problem's ``J_lqr`` depends on: the structure's ``M``,
    ``K``, ``C``, ``D`` (and ``K_V``, with ``b`` and the realisation's band and sections,
    which shape a viscoelastic plant), the weights ``Q``, ``R`` and the ``X0`` spec.

    These are the model as read (not the plant's derived matrices, whose last bits depend
    on the BLAS thread count); a ``damping_ratio`` enters through ``C``, which the CLI and
    the tests compute with one BLAS thread."""
    s = problem.structure
    spec = [repr(problem.X0_spec)]
    arrays = [s.M, s.K, s.C, s.D, problem.Q, np.atleast_2d(problem.R)]
    if s.is_viscoelastic:
        arrays.append(s.K_V)
        spec += [str(s.b), repr(tuple(problem.band)), str(problem.sections)]
    return store_key(np.frombuffer("|".join(spec).encode(), dtype=np.uint8), *arrays)


def _path(key: str) -> Path | None:
    folder = store_dir()
    return None if folder is None else folder / f"lqr-{key}.json"


def lookup(key: str) -> tuple[float, float] | None:
    """``(J_lqr, J_lqr_error)`` stored under ``key``, or ``None`` (absent or implausible)."""
    path = _path(key)
    if path is None or not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        J, err = float(data["J_lqr"]), float(data["J_lqr_error"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if data.get("key") != key or not (math.isfinite(J) and math.isfinite(err)):
        return None
    if J <= 0 or err < 0:
        return None
    return J, err


def remember(key: str, J: float, J_error: float, meta: dict | None = None) -> None:
    """Store a result (silently skipped when the store is off or its folder unwritable)."""
    from fsf_opt._io import write_json

    path = _path(key)
    if path is None or not (math.isfinite(J) and math.isfinite(J_error)):
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, {"key": key, "J_lqr": float(J), "J_lqr_error": float(J_error),
                          **(meta or {})})
    except OSError:
        return
