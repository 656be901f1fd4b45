"""Argument checks of :func:`fsf_opt.optimise.nlp.design_output_feedback` (private)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._validate import check_gain as _gain
from fsf_opt._validate import check_interval

_DEFAULT_IPOPT = {
    "tol": 1e-8,
    "acceptable_tol": 1e-6,
    "acceptable_iter": 5,
    "max_iter": 2000,
    "hessian_approximation": "limited-memory",
    "limited_memory_max_history": 20,
    "print_level": 0,
    "sb": "yes",
}


def _check_mask(mask: object | None, m: int, p: int) -> np.ndarray:
    if mask is None:
        return np.ones((m, p), dtype=bool)
    raw = np.asarray(mask)
    if raw.shape != (m, p):
        raise InputError(f"`mask` has the wrong shape; expected {(m, p)} but found "
                         f"{raw.shape}")
    if raw.dtype != bool and not np.all((raw == 0) | (raw == 1)):
        raise InputError("`mask` must be boolean (True = free entry)")
    if not raw.astype(bool).any():
        raise InputError("`mask` must leave at least one free entry of `F`; got none")
    return raw.astype(bool)


def _check_hooks(min_decay, max_restarts, stability_rtol, progress, penalty,
                 constraint) -> float:
    """Validate the scalar options and hooks; return ``min_decay`` as a float."""
    min_decay = check_interval(min_decay, "min_decay", low=0.0, high=np.inf, high_open=True)
    if isinstance(max_restarts, bool) or not isinstance(max_restarts, (int, np.integer)) \
            or max_restarts < 0:
        raise InputError(f"`max_restarts` must be an integer >= 0; got {max_restarts!r}")
    if not (np.isfinite(stability_rtol) and 0 <= stability_rtol < 1):
        raise InputError(f"`stability_rtol` must lie in [0, 1); got {stability_rtol!r}")
    for name, hook in (("progress", progress), ("penalty", penalty)):
        if hook is not None and not callable(hook):
            raise InputError(f"`{name}` must be callable or None; got {hook!r}")
    if constraint is not None and not (callable(constraint) and hasattr(constraint, "size")
                                       and hasattr(constraint, "lower")):
        raise InputError("`constraint` must be callable with attributes `size` and `lower`; "
                         f"got {constraint!r}")
    return min_decay


def _ipopt_options(solver_options: Mapping[str, object] | None) -> dict:
    opts = dict(_DEFAULT_IPOPT)
    if solver_options is not None:
        if not isinstance(solver_options, Mapping):
            raise InputError(f"`solver_options` must be a mapping; got {solver_options!r}")
        opts.update({str(k).removeprefix("ipopt."): v for k, v in solver_options.items()})
    return opts


def _check_lqr(lqr: object, n: int, m: int) -> None:
    S, K = getattr(lqr, "S", None), getattr(lqr, "K", None)
    if np.shape(S) != (n, n) or np.shape(K) != (m, n) or not np.isfinite(getattr(lqr, "J", 0)):
        raise InputError(f"`lqr` must be an LqrCost of this plant (S {(n, n)}, K {(m, n)}); "
                         f"got S {np.shape(S)}, K {np.shape(K)}")


def _check_start(F0: object, mask: np.ndarray) -> np.ndarray:
    F0_arr = _gain(F0, *mask.shape, "F0")
    bad = np.abs(F0_arr[~mask]) > 0
    if bad.any():
        where = [tuple(int(i) for i in ij) for ij in np.argwhere(~mask)[bad]]
        raise InputError(f"`F0` must be zero where `mask` is False; nonzero at {where}")
    return F0_arr
