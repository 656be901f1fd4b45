"""A persistent store of the LQR solution of large plants: solve each CARE once.

``J_lqr`` of a plant of thousands of states needs the full Newton-Kleinman CARE (minutes:
the 4080-state ``frame``), and every ``design``, ``bench`` and ``certify`` of the same
problem needs the same number.  From :data:`STORE_STATES` modal plant states on, the
solution ``S`` is kept in a small JSON entry and a binary ``.npy`` file, both named by a
SHA-256 digest of everything it depends on (:func:`problem_key`: the model's matrices, the
weights, the ``X0`` spec; their shapes and IEEE bytes) and :data:`STORE_VERSION` with the
package version.  A changed model, weight or solver gives a new name; nothing is ever
looked up by problem name.

**Nothing read from the store is trusted.**  A stored number is never reported: ``J_lqr``
and its error bound are recomputed from the stored ``S`` by the checks a fresh solve
ends with (:func:`check`), which cost no Riccati solve:

* a full CARE solution is checked by :func:`~fsf_opt.realised.lqr_cost.lqr_from_solution`
  (the gain's loop must pass the stability margin, ``J_lqr`` is the index of that gain,
  and the error bound from the CARE residual of ``S`` must meet its tolerance);
* a modal bracket's ``S`` by :func:`~fsf_opt.realised.lqr_modal.bracket_of` (the
  Riccati-residual bracket holds for any symmetric ``S``; it must be as narrow as
  :data:`~fsf_opt.realised.lqr_modal.BRACKET_RTOL`, and a wider one, which a bracket
  that retained every mode can end with, is not stored).

A planted ``S`` can therefore only pass if it is itself a solution within the computed
error bound (at most :data:`~fsf_opt.realised.performance.INDEX_RTOL`, or
:data:`~fsf_opt.realised.lqr_modal.BRACKET_RTOL`, relative): it can move a reported
``J_lqr`` by no more than the ``J_lqr_error`` reported with it, and the stored scalars must
agree with the recomputed ones within that bound.

An entry that is not a regular file, larger than the size it must have,
not parseable (any depth), of the wrong types (a ``J_lqr`` must be a finite positive
JSON float: no string, boolean, integer, NaN) or failing the check is recomputed and
rewritten; a folder that cannot be read or written never costs the result.  Either way
one warning line goes to stderr, at most once per process for reading and once for
writing.

The folder is ``$FSF_OPT_CACHE`` if set (an empty value or ``off`` turns the store off),
else ``$XDG_CACHE_HOME/fsf-opt``, else ``~/.cache/fsf-opt``.  Files are written
atomically (the ``.npy`` first, the entry that names it last).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from fsf_opt._errors import ProblemFileError
from fsf_opt._json_input import read_bounded

__all__ = ["STORE_STATES", "check", "lookup", "problem_key", "remember", "store_dir",
           "store_key"]

#: Plants from this many modal states (``2 N``) on use the store.
STORE_STATES = 1500
#: Bumped whenever the CARE, its error bound or the entry format changes meaning.
STORE_VERSION = 2
#: Largest entry (JSON) read; a real one is a few hundred bytes.
MAX_ENTRY_BYTES = 1 << 16
#: Room for the ``.npy`` header on top of the ``n x n`` float64 data.
NPY_HEADER_BYTES = 1 << 12

_warned: set[str] = set()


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
    which shape a viscoelastic plant), the weights ``Q``, ``R`` and the ``X0`` spec, and
    for the disturbance index the load (kind, spectrum, ``S0``, its parameters, ``E``),
    which sets the covariance and the shaping filter's states.

    These are the model as read (not the plant's derived matrices, whose last bits depend
    on the BLAS thread count); a ``damping_ratio`` enters through ``C``, which the CLI and
    the tests compute with one BLAS thread."""
    s = problem.structure
    spec = [repr(problem.X0_spec)]
    arrays = [s.M, s.K, s.C, s.D, problem.Q, np.atleast_2d(problem.R)]
    if s.is_viscoelastic:
        arrays.append(s.K_V)
        spec += [str(s.b), repr(tuple(problem.band)), str(problem.sections)]
    loads = getattr(problem, "loads", None)
    if problem.X0_spec == "disturbance" and loads is not None:   # the load is X0 and A
        d = loads.disturbance
        spec += [d.kind, d.spectrum, repr(d.S0), repr(tuple(d.params))]
        arrays.append(np.atleast_2d(d.E))
    return store_key(np.frombuffer("|".join(spec).encode(), dtype=np.uint8), *arrays)


def _paths(key: str) -> tuple[Path, Path] | None:
    folder = store_dir()
    return None if folder is None else (folder / f"lqr-{key}.json", folder / f"lqr-{key}.npy")


def _warn(kind: str, message: str) -> None:
    """One line on stderr, at most once per ``kind`` (``"read"``, ``"write"``) and process."""
    if kind not in _warned:
        _warned.add(kind)
        print(f"fsf-opt: warning: {message}", file=sys.stderr, flush=True)


class _Rejected(Exception):
    """A stored entry that is not used (its reason is the message)."""


def _read_bounded(path: Path, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes
    (:func:`fsf_opt._json_input.read_bounded`; anything else is :class:`_Rejected`)."""
    try:
        return read_bounded(path, "store entry", limit)
    except ProblemFileError as exc:
        raise _Rejected(str(exc)) from None


def _strict_float(data: dict, name: str) -> float:
    x = data.get(name)
    if type(x) is not float or not math.isfinite(x) or x < 0:
        raise _Rejected(f"{name} is {x!r}, not a finite non-negative float")
    return x


def _entry(key: str, path: Path, n: int) -> tuple[dict, np.ndarray]:
    """The parsed entry at ``path`` and its ``S`` (type- and size-checked)."""
    try:
        data = json.loads(_read_bounded(path, MAX_ENTRY_BYTES).decode("utf-8"))
    except (ValueError, RecursionError, UnicodeError) as exc:
        raise _Rejected(f"unreadable ({type(exc).__name__})") from None
    if not isinstance(data, dict) or data.get("key") != key:
        raise _Rejected("not an entry of this problem")
    if data.get("kind") not in ("care", "bracket"):
        raise _Rejected(f"unknown kind {data.get('kind')!r}")
    J = _strict_float(data, "J_lqr")
    _strict_float(data, "J_lqr_error")
    if not J > 0:
        raise _Rejected("J_lqr is not positive")
    raw = _read_bounded(path.with_suffix(".npy"), 8 * n * n + NPY_HEADER_BYTES)
    try:
        S = np.load(io.BytesIO(raw), allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise _Rejected(f"unreadable solution ({type(exc).__name__})") from None
    if not isinstance(S, np.ndarray) or S.dtype != np.float64 or S.shape != (n, n):
        raise _Rejected("the stored solution has the wrong type or shape")
    return data, S


def check(kind: str, A, B, Q, R, X0, S):
    """The :class:`~fsf_opt.realised.lqr_cost.LqrCost` certified by a candidate ``S``.

    ``kind`` ``"care"``: :func:`~fsf_opt.realised.lqr_cost.lqr_from_solution`;
    ``"bracket"``: :func:`~fsf_opt.realised.lqr_modal.bracket_of`, which must be
    within :data:`~fsf_opt.realised.lqr_modal.BRACKET_RTOL`.  Either gives the same
    numbers as the solve that produced ``S``.

    Raises
    ------
    ValueError
        (or an :class:`~fsf_opt._errors.InputError` / ``SolverError``) when ``S``
        certifies nothing to the tolerance.
    """
    from fsf_opt.realised.lqr_cost import LqrCost, lqr_from_solution
    from fsf_opt.realised.lqr_modal import BRACKET_RTOL, bracket_of

    if kind == "care":
        return lqr_from_solution(A, B, Q, R, X0, S)
    if not np.array_equal(S, S.T) or not np.all(np.isfinite(S)):
        raise ValueError("the stored solution is not finite and symmetric")
    b = bracket_of(A, B, Q, np.atleast_2d(R), X0, S)
    if not b["J_up"] - b["J_low"] <= BRACKET_RTOL * b["J_low"]:
        raise ValueError(f"the bracket [{b['J_low']:.10g}, {b['J_up']:.10g}] is wider "
                         f"than {BRACKET_RTOL:g}")
    K = np.linalg.solve(np.atleast_2d(R), B.T @ S)
    return LqrCost(J=b["J_low"], S=S, K=K, max_real_eig=np.nan, residual=b["mu_lo"],
                   J_error=b["J_up"] - b["J_low"],
                   bracket={"J_low": b["J_low"], "J_up": b["J_up"], "stored": True,
                            "trace_S_X0": b["trace_S_X0"]})


def lookup(key: str, A, B, Q, R, X0):
    """The checked :class:`~fsf_opt.realised.lqr_cost.LqrCost` stored under ``key`` for
    the plant ``A, B`` with weights ``Q, R`` and covariance ``X0``, or ``None`` (absent,
    unreadable, or failing :func:`check`: then one warning line, once per process)."""
    from fsf_opt._errors import FsfError

    paths = _paths(key)
    if paths is None:
        return None
    path = paths[0]
    try:
        if not path.exists():
            return None
    except OSError:
        return None
    try:
        data, S = _entry(key, path, A.shape[0])
        try:
            cost = check(data["kind"], A, B, Q, R, X0, S)
        except (ValueError, FsfError, np.linalg.LinAlgError) as exc:
            raise _Rejected(f"its solution fails the check ({exc})") from None
        if not abs(cost.J - data["J_lqr"]) <= max(cost.J_error, 4 * np.finfo(float).eps
                                                   * cost.J):
            raise _Rejected(f"J_lqr = {data['J_lqr']!r} is not the {cost.J:.10g} its "
                            "solution proves")
    except _Rejected as exc:
        _warn("read", f"the stored J_lqr {str(path)!r} is not used: {exc}; recomputed")
        return None
    return cost


def remember(key: str, cost, meta: dict | None = None) -> None:
    """Store a solved :class:`~fsf_opt.realised.lqr_cost.LqrCost` under ``key`` (skipped
    when the store is off; a folder that cannot be written gives one warning line, once
    per process, and nothing else)."""
    from fsf_opt._errors import InputError
    from fsf_opt._io import write_atomic, write_json
    from fsf_opt.realised.lqr_modal import BRACKET_RTOL

    paths = _paths(key)
    J, J_error = float(cost.J), float(cost.J_error)
    if paths is None or not (math.isfinite(J) and math.isfinite(J_error)):
        return
    if cost.bracket is not None and not J_error <= BRACKET_RTOL * J:
        return      # a bracket :func:`check` would refuse: recomputed every run instead
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(cost.S, dtype=np.float64), allow_pickle=False)
    entry = {**(meta or {}), "key": key, "kind": "care" if cost.bracket is None else "bracket",
             "J_lqr": J, "J_lqr_error": J_error, "solution": paths[1].name}
    try:
        paths[0].parent.mkdir(parents=True, exist_ok=True)
        write_atomic(paths[1], buf.getvalue())
        write_json(paths[0], entry)
    except (OSError, InputError) as exc:
        _warn("write", f"cannot write the J_lqr store {str(paths[0].parent)!r} ({exc}); "
                       "going on without it (set FSF_OPT_CACHE to a writable folder, or "
                       "to `off`)")
