"""The polish on one set of sensor DOFs (stages 2-3 of :mod:`fsf_opt.optimise.design_search`).

:func:`design_on_support` runs the unpenalised output-feedback NLP on the channels of the
chosen DOFs, checks the ideal fractional loop after every solve and, if its angular margin
is too small, re-solves with the margin constraint (:mod:`fsf_opt.optimise.ideal_margin`);
:func:`polish_subsets` does so for many subsets through
:func:`fsf_opt.optimise.sweep.run_sweep`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from fsf_opt._errors import FsfError, SolverError
from fsf_opt.fractional.expanded import Channel
from fsf_opt.optimise.ideal_margin import STABILITY_FLOOR, MarginConstraint, ideal_loop
from fsf_opt.optimise.selection import balanced_loop, blas_threads, group_channels

__all__ = ["AUTO_IDEAL_MARGIN", "SupportDesign", "design_on_support", "polish_subsets"]

#: Ideal-loop margin (rad) imposed automatically when an unconstrained solve leaves the
#: ideal loop unstable and no ``min_ideal_margin`` was given (100x the eigen floor;
#: the ABE full-state LQR loop has about 5e-6).
AUTO_IDEAL_MARGIN = 1e-7

POLISH_IPOPT = {"tol": 1e-8, "acceptable_tol": 1e-3, "acceptable_iter": 3,
                "acceptable_obj_change_tol": 1e-9, "max_iter": 500}
#: The constrained re-solve: the margin constraints make the objective change between
#: iterations noisy at ~1e-7 relative, so stagnation is judged at 1e-6.
CONSTRAINED_IPOPT = dict(POLISH_IPOPT, acceptable_obj_change_tol=1e-6, acceptable_iter=5)
ENUMERATION_HOMOTOPY_STEPS = 4


@dataclass(frozen=True, kw_only=True)
class SupportDesign:
    """The polished design on one set of DOFs (internal record)."""

    dofs: tuple[str, ...]
    channels: tuple[Channel, ...]
    gain: np.ndarray
    J: float
    ratio: float
    max_real_eig: float
    ideal_margin: float
    worst_modes: list
    tightened: bool
    target_margin: float | None
    initialisation: str
    stages: list = field(default_factory=list)
    reduction: dict | None = None
    """The full-model check of the reduced polish (:mod:`fsf_opt.optimise._reduction`)."""

    def summary(self) -> dict:
        return {"dofs": list(self.dofs), "channels": [c.to_dict() for c in self.channels],
                "gain": self.gain.tolist(), "J": self.J, "ratio": self.ratio,
                "realised_max_real_eig": self.max_real_eig,
                "ideal_margin_rad": self.ideal_margin,
                "ideal_margin_tightened": self.tightened, "initialisation": self.initialisation,
                "reduction": self.reduction}


def _baseline_start(baseline, channels, mask) -> np.ndarray | None:
    """The baseline gain on ``channels`` if its channels are a subset of them."""
    if baseline is None:
        return None
    index = {c: j for j, c in enumerate(channels)}
    if not all(c in index for c in baseline.channels):
        return None
    F0 = np.zeros(mask.shape)
    for j, c in enumerate(baseline.channels):
        F0[:, index[c]] = baseline.gain[:, j]
    F0[~mask] = 0.0
    return F0


def _iteration_progress(say, label, J_lqr):
    if say is None:
        return None
    last = [-1.0]

    def report(it, J):
        now = time.perf_counter()
        if now - last[0] >= 1.0:
            last[0] = now
            say(f"nlp {label}: iteration {it}, J/J_lqr = {J / J_lqr:.8f}")
    return report


def design_on_support(problem, dofs: Sequence[str], orders: Sequence[Fraction], *,
                      min_decay: float, min_ideal_margin: float | None, J_lqr: float,
                      baseline=None, say=None, label: str = "polish",
                      max_homotopy_steps: int = 40, max_iter: int | None = None,
                      reduce: bool = True) -> SupportDesign:
    """Polish on the channels of ``dofs`` with the ideal-loop check (module docstring,
    stages 2-3).

    With ``reduce`` (default) the NLP runs on the loop with the plant modes above
    :data:`fsf_opt.optimise._reduction.REDUCTION_CUTOFF` times the band edge truncated
    (and, above :data:`~fsf_opt.optimise._reduction.SECTIONS_REDUCTION_STATES` states, on
    the screening realisation), and its gain is checked (and if need be re-polished) on
    the full loop
    (:mod:`fsf_opt.optimise._reduction`); ``J``, ``ratio`` and ``max_real_eig`` are
    always the full loop's, the check is in ``SupportDesign.reduction``.

    Raises
    ------
    SolverError
        IPOPT failure (status in the message, ``exc.result``), no stabilising gain, or
        an ideal-loop margin that cannot be reached.
    """
    from fsf_opt.optimise._reduction import polish_model, reduction_cut

    dofs = tuple(dofs)
    channels = group_channels(dofs, orders)
    cut = reduction_cut(problem) if reduce else None
    model = polish_model(problem, channels, cut) if reduce else problem
    loop = balanced_loop(model, channels, max_frequency=cut)
    F0 = _baseline_start(baseline, channels, loop.mask)
    opts = POLISH_IPOPT if max_iter is None else dict(POLISH_IPOPT, max_iter=max_iter)
    solve = _solver(loop, min_decay, say, label, max_homotopy_steps)
    stages: list = []
    res = solve(F0, opts, None, "")
    init = "baseline" if res.initialisation == "F0" else res.initialisation
    stages.append(_stage(f"{label} on {', '.join(dofs)}", res, init))
    where = f"{label} on {', '.join(dofs)} ({len(channels)} channels)"
    _raise_unless(res.success, f"nlp {where}: IPOPT {res.status}: {res.message}", res)
    ideal = ideal_loop(problem, channels)
    F = np.array(res.F)
    margin = ideal.margin(F)
    required = STABILITY_FLOOR if min_ideal_margin is None else min_ideal_margin
    target, con = min_ideal_margin, None
    if not margin > required:
        target = AUTO_IDEAL_MARGIN if min_ideal_margin is None else max(min_ideal_margin,
                                                                          STABILITY_FLOOR)
        if say:
            say(f"nlp {label}: ideal-loop margin {margin:.3e} rad below {required:.1e}; "
                f"re-solving with the constraint margin >= {target:.1e} rad")
        con = MarginConstraint(ideal, target)
        res = solve(F, CONSTRAINED_IPOPT, con, " (ideal margin)")
        stages.append(_stage(f"{label} with ideal margin >= {target:.1e} rad", res, "polish"))
        F = np.array(res.F)
    reduction = None
    if (cut is not None or model is not problem) and res.success:
        sections = model.sections if model is not problem else None
        F, res, reduction = _checked(problem, channels, F, res, (cut, sections),
                                     loop.A.shape[0], J_lqr, con, opts, min_decay, say, label,
                                     stages, max_homotopy_steps)
    margin = ideal.margin(F)
    if con is None and reduction is not None and not margin > required:
        _raise_unless(False, f"nlp {where}: the full-model polish left the ideal loop with "
                             f"margin {margin:.3e} rad", res)
    if con is not None and (not res.success or not margin >= target * (1 - 1e-3)):
        _raise_unless(False, f"nlp {where}: cannot reach the ideal-loop margin {target:.3e} "
                             f"rad (IPOPT {res.status}, margin {margin:.3e} rad): "
                             f"{res.message}", res)
    _raise_unless(res.success, f"nlp {where} (full model): IPOPT {res.status}: "
                               f"{res.message}", res)
    J = float(res.J) if reduction is None else reduction["J_final"]
    alpha = float(res.max_real_eig) if reduction is None else reduction["max_real_eig_final"]
    return SupportDesign(dofs=dofs, channels=channels, gain=F, J=J, ratio=J / J_lqr,
                         max_real_eig=alpha, ideal_margin=float(margin),
                         worst_modes=ideal.worst_modes(F), tightened=con is not None,
                         target_margin=target, initialisation=init, stages=stages,
                         reduction=reduction)


def _raise_unless(ok: bool, message: str, res) -> None:
    if not ok:
        err = SolverError(message)
        err.result = res  # type: ignore[attr-defined]
        raise err


def _solver(loop, min_decay, say, label, max_homotopy_steps):
    """``solve(F0, options, constraint, suffix)``: the polish NLP on ``loop`` (progress
    ratios against the loop's own ``J_lqr``: a reduced model's ``J`` is below the full one's)."""
    from fsf_opt.optimise.nlp import design_output_feedback

    def solve(F0, options, constraint, suffix):
        return design_output_feedback(
            loop.A, loop.B, loop.C, **loop.kwargs(), F0=F0, min_decay=min_decay,
            constraint=constraint, solver_options=options,
            progress=_iteration_progress(say, label + suffix, loop.lqr.J),
            raise_on_failure=False, max_homotopy_steps=max_homotopy_steps)
    return solve


def _checked(problem, channels, F, res, reduced, n_reduced, J_lqr, con, opts, min_decay, say,
             label, stages, max_homotopy_steps):
    """The full-model check of a reduced-model gain, and the full polish if it fails
    (:mod:`fsf_opt.optimise._reduction`); ``reduced = (cut, sections)`` (either ``None``
    when not reduced); ``(F, res, reduction_info)``."""
    from fsf_opt.optimise._reduction import check_on_full, needs_full_polish, polish_on_full

    cut, sections = reduced
    check = check_on_full(problem, channels, F, float(res.J), cut=cut, n_reduced=n_reduced,
                          J_lqr=J_lqr, ratio_reduced=float(res.ratio),
                          sections_reduced=sections)
    check["J_final"], check["max_real_eig_final"] = check["J_full"], check["full_max_real_eig"]
    if say:
        how = "" if sections is None else f", {sections} sections"
        say(f"nlp {label}: reduced model ({check['states_reduced']} of "
            f"{check['states_full']} states{how}): full-model J/J_lqr = {check['ratio_full']:.8f}, "
            f"J/J_lqr gap {check['ratio_gap']:.2e}, full loop "
            f"{'stable' if check['full_stable'] else 'UNSTABLE'}")
    if not needs_full_polish(check):
        return F, res, check
    res = polish_on_full(problem, channels, F, min_decay=min_decay, constraint=con,
                         solver_options=CONSTRAINED_IPOPT if con is not None else opts,
                         progress=_iteration_progress(say, label + " (full model)", J_lqr),
                         max_homotopy_steps=max_homotopy_steps)
    stages.append(_stage(f"{label} on the full model (warm start)", res, "reduced"))
    check["full_polish"] = True
    check["J_final"], check["max_real_eig_final"] = float(res.J), float(res.max_real_eig)
    return np.array(res.F), res, check


def _stage(name: str, res, init: str) -> dict:
    return {"stage": name, "status": res.status, "iterations": int(res.iterations),
            "wall_s": float(res.wall_s), "J": float(res.J), "ratio": float(res.ratio),
            "initialisation": init}


def _subset_task(task) -> dict:
    """Polish one subset (a :func:`run_sweep` task; picklable)."""
    from fsf_opt._interrupt import raise_if_requested

    raise_if_requested()  # after Ctrl-C the queued subsets end at once
    problem, dofs, orders, decay, margin, J_lqr, baseline, label, max_iter = task
    t0 = time.perf_counter()
    with blas_threads(1):
        try:
            d = design_on_support(problem, dofs, orders, min_decay=decay,
                                  min_ideal_margin=margin, J_lqr=J_lqr, baseline=baseline,
                                  label=label, max_homotopy_steps=ENUMERATION_HOMOTOPY_STEPS,
                                  max_iter=max_iter)
        except FsfError as exc:
            res = getattr(exc, "result", None)
            return {"dofs": list(dofs), "ratio": math.inf, "feasible": False,
                    "error": str(exc)[:300], "wall_s": time.perf_counter() - t0,
                    "status": getattr(res, "status", "error"),
                    "best_ratio": float(getattr(res, "ratio", math.inf))}
    return {"dofs": list(dofs), "ratio": d.ratio, "feasible": True,
            "ideal_margin_rad": d.ideal_margin, "tightened": d.tightened,
            "wall_s": time.perf_counter() - t0, "design": d}


def polish_subsets(problem, subsets, orders, *, min_decay, min_ideal_margin, J_lqr,
                   baseline=None, scheduler=None, say=None, label="validation",
                   max_iter=None) -> list[dict]:
    """The polish on each subset of DOFs (via :func:`fsf_opt.optimise.sweep.run_sweep`); rows
    ``{"dofs", "ratio", "feasible", ...}`` in the order of ``subsets``."""
    from fsf_opt.optimise.sweep import run_sweep

    tasks = [(problem, tuple(s), tuple(orders), min_decay, min_ideal_margin, J_lqr, baseline,
              label, max_iter) for s in subsets]
    report = None
    if say is not None:
        def report(done, total):
            say(f"nlp {label}: {done}/{total} subsets done")
    return run_sweep(_subset_task, tasks, scheduler=scheduler, progress=report)
