"""Calibration of unknown spring constants to target natural frequencies.

The thesis tunes the two ABE root springs so that the first two frequencies of
the FE model are 12.355 and 147.24 rad/s (Example 2, after Table 1); it prints
neither the constants nor the procedure.  :func:`calibrate` solves the square
(or over-determined) nonlinear system ``omega_i(k) = target_i`` in log-parameters
with a Levenberg-Marquardt least-squares solver from a few starting points, and
refuses a result that misses any target by more than ``rtol``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from fsf_opt._errors import InputError, SolverError
from fsf_opt._validate import MAX_BAND_EDGE, MIN_BAND_EDGE
from fsf_opt.model.structure import Structure


@dataclass(frozen=True, kw_only=True)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    parameters
        Calibrated values, in the order of ``names``.
    names
        Parameter names.
    frequencies
        Natural frequencies of the calibrated model for the targeted modes (rad/s).
    targets
        The target frequencies (rad/s).
    max_rel_error
        ``max |omega_i / target_i - 1|``.
    structure
        The calibrated structure.
    """

    parameters: tuple[float, ...]
    names: tuple[str, ...]
    frequencies: tuple[float, ...]
    targets: tuple[float, ...]
    max_rel_error: float
    structure: Structure


def calibrate(
    build: Callable[[dict[str, float]], Structure],
    *,
    names: Sequence[str],
    targets: Sequence[float],
    modes: Sequence[int] | None = None,
    initial: Sequence[float] | None = None,
    rtol: float = 1e-8,
) -> Calibration:
    """Find positive parameters so that the structure's frequencies meet ``targets``.

    Parameters
    ----------
    build
        Maps ``{name: value}`` to a :class:`Structure`.
    names
        Names of the unknown (positive) parameters.
    targets
        Target natural frequencies in rad/s.
    modes
        0-based mode numbers the targets refer to (default ``0..len(targets)-1``).
    initial
        Starting values (default: a log-spaced sweep of starts is tried).
    rtol
        Largest accepted relative frequency error.

    Raises
    ------
    InputError
        For non-positive targets or mismatched lengths.
    SolverError
        When no start reaches every target within ``rtol`` (the message gives the
        best frequencies found, so that the user sees how far off the targets are).
    """
    from scipy.optimize import least_squares

    names = tuple(names)
    tgt = np.array(targets, dtype=float)
    if tgt.ndim != 1 or tgt.size == 0 or not np.all(np.isfinite(tgt)) or np.any(tgt <= 0):
        raise InputError("`targets` must be a non-empty list of positive frequencies (rad/s)")
    if np.any(tgt < MIN_BAND_EDGE) or np.any(tgt > MAX_BAND_EDGE):
        raise InputError(f"`targets` must lie within [{MIN_BAND_EDGE:g}, {MAX_BAND_EDGE:g}] "
                         f"rad/s (the Oustaloup band edges); got {tgt.tolist()}")
    if len(names) == 0 or len(names) > tgt.size:
        raise InputError(f"`names` must list 1..{tgt.size} parameters (one per target at most); "
                         f"got {len(names)}")
    idx = np.arange(tgt.size) if modes is None else np.array(modes, dtype=int)
    if idx.shape != tgt.shape:
        raise InputError("`modes` must have one entry per target")

    def freqs(logk: np.ndarray) -> np.ndarray:
        s = build(dict(zip(names, np.exp(logk), strict=True)))
        return s.natural_frequencies()[idx]

    def residual(logk: np.ndarray) -> np.ndarray:
        return np.log(np.maximum(freqs(logk), 1e-300) / tgt)

    if initial is not None:
        starts = [np.log(np.array(initial, dtype=float))]
        if starts[0].shape != (len(names),) or not np.all(np.isfinite(starts[0])):
            raise InputError(f"`initial` must list {len(names)} positive numbers")
    else:
        grid = np.linspace(np.log(1e-2), np.log(1e8), 6)
        mesh = np.meshgrid(*[grid] * len(names), indexing="ij")
        starts = [np.array(p) for p in zip(*(g.ravel() for g in mesh), strict=True)]
    best = None
    for x0 in starts:
        try:
            with np.errstate(all="ignore"):  # a start far off overflows exp(logk)
                sol = least_squares(residual, x0, method="lm", xtol=1e-15, ftol=1e-15,
                                    gtol=1e-15)
        except (ValueError, np.linalg.LinAlgError):
            continue
        err = float(np.max(np.abs(np.expm1(sol.fun))))
        if best is None or err < best[0]:
            best = (err, sol.x)
        if err <= rtol:
            break
    if best is None:
        raise SolverError("calibration failed: the frequency solver did not run from any start")
    err, x = best
    values = np.exp(x)
    achieved = freqs(x)
    if err > rtol:
        raise SolverError(
            f"calibration cannot meet the targets {tgt.tolist()} rad/s: best frequencies "
            f"{np.round(achieved, 6).tolist()} (rel. error {err:.2e}) with "
            + ", ".join(f"{n}={v:.6g}" for n, v in zip(names, values, strict=True))
        )
    params = dict(zip(names, values, strict=True))
    return Calibration(parameters=tuple(float(v) for v in values), names=names,
                       frequencies=tuple(float(f) for f in achieved),
                       targets=tuple(float(t) for t in tgt), max_rel_error=err,
                       structure=build(params))


_CACHE: dict[str, Calibration] = {}


def _content_key(value: object) -> str:
    """A JSON stand-in for an array in a structure section: its shape and a hash of its
    bytes (``repr`` would elide the middle of a large array and let two differ)."""
    import hashlib

    arr = np.asarray(value.toarray() if hasattr(value, "toarray") else value)
    digest = hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()
    return f"array{arr.shape}:{arr.dtype}:{digest}"


def calibrate_cached(spec: Mapping, build: Callable[[dict[str, float]], Structure], *,
                     names: Sequence[str], targets: Sequence[float],
                     initial: Sequence[float] | None = None, rtol: float = 1e-8
                     ) -> Calibration:
    """:func:`calibrate`, memoised on the content of the structure section ``spec``.

    A problem file is loaded many times in one run (design, certify, bench); its
    springs depend only on the ``[structure]`` fields, the targets, the starts and
    ``rtol``, so the key is their canonical JSON (content, not file name or time: an
    edited file is recalibrated, a copy is not).  The cached parameters are reused and
    the structure is rebuilt by ``build`` on every call, so no two problems share
    mutable arrays.
    """
    key = json.dumps({"spec": spec, "names": list(names), "targets": list(targets),
                      "initial": None if initial is None else list(initial),
                      "rtol": rtol}, sort_keys=True, default=_content_key)
    hit = _CACHE.get(key)
    if hit is None:
        hit = calibrate(build, names=names, targets=targets, initial=initial, rtol=rtol)
        _CACHE[key] = hit
        return hit
    return replace(hit, structure=build(dict(zip(hit.names, hit.parameters, strict=True))))
