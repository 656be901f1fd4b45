"""``--method nlp``: choose the sensor DOFs and the gain on their fractional channels.

:func:`optimise_design` designs ``u = -G* y`` on the channels ``D^o w_d`` of a few
sensor DOFs ``d`` (every requested order ``o`` at each chosen DOF) against the
closed-loop index ``J`` of the realised loop (docs/conventions.md), with both the realised
and the ideal fractional loop stable on the full model.

Stages
------
1. **Selection** (when the budget is smaller than the number of candidates):
   group-sparsity continuation on the realised loop of all candidates
   (:mod:`fsf_opt.optimise.selection`; above ``PRESCREEN_ABOVE`` candidates, of the
   ``PRESCREEN_KEEP`` kept by a greedy LQR-gain projection,
   :mod:`fsf_opt.optimise._prescreen`): a smoothed group lasso on the scaled gain whose
   weight grows, pruning groups as they vanish, until a short list of
   ``budget + SHORTLIST_EXTRA`` DOFs remains; then stages 2-3 run on every
   ``budget``-subset of the short list (through ``run_sweep``; a first pass with
   an iteration limit, :mod:`fsf_opt.optimise._shortlist`) and the best stable
   design wins.  With at most ``budget + SHORTLIST_EXTRA`` candidates (the
   2-DOF problems) the continuation is skipped and that comparison is exhaustive.
2. **Polish**: the unpenalised NLP (:func:`fsf_opt.optimise.nlp.design_output_feedback`,
   on the balanced realised loop) on the channels of the chosen DOFs, started
   from the thesis baseline
   (:func:`fsf_opt.thesis.baseline.transform_baseline`) when its channels fit the support
   and its realised loop is stable, otherwise from the NLP's documented default
   (LQR projection, zero gain, shift homotopy).
3. **Ideal loop**: after every solve the ideal loop ``expand(...).closed(G*, y)`` is
   checked by the eigenvalue test (:mod:`fsf_opt.optimise.ideal_margin`).  If its angular
   margin ``min |arg lambda| - pi/(2m)`` is below ``min_ideal_margin`` (or, when
   that is None, not above the floating-point floor ``1e-9`` rad), the polish is
   repeated with the constraint ``margin_i >= target`` on the six eigenvalues
   nearest the sector boundary (exact eigenvalue-sensitivity Jacobian, the set
   re-chosen at every evaluation), ``target = min_ideal_margin`` or
   :data:`AUTO_IDEAL_MARGIN`.  A design whose ideal or realised loop is unstable
   is never returned.
4. **Integer-only comparison**: the same polish with orders 0 and 1 on the same
   DOFs (``info["integer_only"]``), so that a reader sees what the fractional
   channels add.
5. **Validation** (``validate=True``): the polish on every subset of ``budget``
   candidates, run through :func:`fsf_opt.optimise.sweep.run_sweep`; the gap
   ``J_selected / J_best - 1`` is recorded in ``info["validation"]``.  A subset
   from which the NLP finds no stabilising gain counts as infeasible (static output
   feedback stabilisation is NP-hard in general, so that is the heuristic's verdict,
   not a proof).

OpenBLAS is limited to one thread for the whole call (see
:func:`fsf_opt.optimise.selection.blas_threads`), even for the large serial stages: two
BLAS threads made the 2800-state ``J_lqr`` CARE of ``pad_chain:200`` 1.5 times faster on
an idle 2-core machine and 4 times slower (565 s wall, 475 s CPU against 122 s) on one
shared with another job, where OpenBLAS threads spin waiting for a core.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from fractions import Fraction

import numpy as np

from fsf_opt._errors import FsfError, InputError, SolverError
from fsf_opt._timing import timed_stage
from fsf_opt._validate import check_interval
from fsf_opt.fractional.design import Design
from fsf_opt.model.orders import base_denominator, format_order, parse_order
from fsf_opt.optimise._prescreen import PRESCREEN_ABOVE, PRESCREEN_KEEP, prescreen
from fsf_opt.optimise._shortlist import polish_shortlist
from fsf_opt.optimise.ideal_margin import STABILITY_FLOOR, ideal_loop
from fsf_opt.optimise.selection import SCREEN_MODE_CUTOFF, blas_threads, select_dofs
from fsf_opt.optimise.support import (
    AUTO_IDEAL_MARGIN,
    SupportDesign,
    design_on_support,
    polish_subsets,
)

__all__ = ["AUTO_IDEAL_MARGIN", "optimise_design"]

#: The continuation stops at ``budget + SHORTLIST_EXTRA`` DOFs.
SHORTLIST_EXTRA = 2


# --------------------------------------------------------------------------- validation
def _check_inputs(problem, budget, min_decay, min_ideal_margin, candidates, orders, progress):
    s = problem.structure
    cands = tuple(problem.candidates if candidates is None else candidates)
    if isinstance(candidates, str):
        cands = (candidates,)
    if not cands:
        raise InputError("`candidates` must list at least one sensor DOF; got none")
    for d in cands:
        if str(d) not in s.dof_labels:
            raise InputError(f"`candidates`: unknown DOF {d!r}; the structure has "
                             f"{', '.join(s.dof_labels)}")
    cands = tuple(str(d) for d in cands)
    if len(set(cands)) != len(cands):
        raise InputError(f"`candidates` lists a DOF twice: {list(cands)}")
    n = problem.n
    grid = tuple(Fraction(k, n) for k in range(2 * n))
    ords = problem.orders if orders is None else orders
    if isinstance(ords, str | int | float | Fraction):
        ords = (ords,)
    ords = tuple(parse_order(o, name="orders") for o in ords)
    if not ords:
        raise InputError("`orders` must list at least one channel order; got none")
    for o in ords:
        if o not in grid:
            raise InputError(f"`orders`: {format_order(o)} is outside the base grid "
                             f"{{{', '.join(format_order(g) for g in grid)}}}")
    if len(set(ords)) != len(ords):
        raise InputError(f"`orders` lists an order twice: {[format_order(o) for o in ords]}")
    b = problem.budget if budget is None else budget
    if isinstance(b, bool) or not isinstance(b, int | np.integer) or b < 1:
        raise InputError(f"`budget` must be an integer >= 1; got {b!r}")
    if b > len(cands):
        raise InputError(f"`budget` = {b} exceeds the {len(cands)} candidate DOFs "
                         f"({', '.join(cands)})")
    decay = check_interval(min_decay, "min_decay", low=0.0, high=np.inf, high_open=True)
    extra = list(ords) + ([s.b] if s.b is not None else [])
    m = base_denominator(n, extra)
    margin = None
    if min_ideal_margin is not None:
        try:
            margin = float(min_ideal_margin)
        except (TypeError, ValueError):
            raise InputError(f"`min_ideal_margin` must be a number (rad) or None; got "
                             f"{min_ideal_margin!r}") from None
        top = math.pi - math.pi / (2 * m)
        if not (math.isfinite(margin) and 0 <= margin < top):
            raise InputError(f"`min_ideal_margin` = {min_ideal_margin!r} rad is infeasible: "
                             f"it must lie in [0, pi - pi/(2m)) = [0, {top:.6f}) (m = {m})")
    if progress is not None and not callable(progress):
        raise InputError(f"`progress` must be callable or None; got {progress!r}")
    return cands, ords, int(b), decay, margin


# --------------------------------------------------------------------------- public API
def optimise_design(problem, *, budget: int | None = None, min_decay: float = 0.0,
                    min_ideal_margin: float | None = None,
                    candidates: Sequence[str] | None = None,
                    orders: Sequence[object] | None = None, validate: bool = False,
                    scheduler: str | None = None,
                    progress: Callable[[str], None] | None = None) -> Design:
    """NLP design with channel selection (``fsf-opt design PROBLEM --method nlp``).

    Parameters
    ----------
    problem : Problem
        From :func:`fsf_opt.model.problem.load_problem`; its ``Q``, ``R``, ``X0``, band and
        sections define ``J``.
    budget : int, optional
        Number of sensor DOFs (default ``problem.budget``, the thesis's count).
    min_decay : float
        Required decay rate of the realised loop, ``max Re eig <= -min_decay``.
    min_ideal_margin : float, optional
        Required ideal-loop margin ``min |arg lambda| - pi/(2m)`` in rad.  Default:
        the ideal loop must be stable (margin above 1e-9 rad); if the unconstrained
        optimum is not, :data:`AUTO_IDEAL_MARGIN` is imposed.
    candidates : sequence of str, optional
        Sensor DOFs to choose from (default ``problem.candidates``).
    orders : sequence, optional
        Channel orders at each chosen DOF (default ``problem.orders``), on the base
        grid ``{0, 1/n, ..., 2 - 1/n}``.
    validate : bool
        Also polish every ``budget``-subset (exhaustive enumeration through
        :func:`fsf_opt.optimise.sweep.run_sweep`) and record the gap in ``info["validation"]``.
    scheduler : str, optional
        Dask scheduler of the enumeration (:func:`fsf_opt.optimise.sweep.run_sweep`).
    progress : callable, optional
        ``progress(line)`` with stage, iterations, ``J/J_lqr`` and subsets done.

    Returns
    -------
    Design
        ``method = "nlp"``; ``info`` holds the chosen DOFs, the selection path, the
        per-stage IPOPT statuses, iterations and wall times, the ideal-loop margin,
        the integer-only optimum on the same DOFs and the baseline's ratio.

    Raises
    ------
    InputError
        Budget larger than the candidates, unknown DOF, order off the base grid,
        impossible ``min_ideal_margin``, bad ``min_decay``.
    SolverError
        IPOPT failure (its status in the message), no stabilising gain, or an
        ideal-loop margin that the NLP cannot reach.
    """
    from fsf_opt.realised.evaluate import lqr_bound

    t0 = time.perf_counter()
    cands, ords, budget, decay, margin = _check_inputs(
        problem, budget, min_decay, min_ideal_margin, candidates, orders, progress)
    say = progress
    with blas_threads(1):
        J_lqr = timed_stage(say, "nlp: J_lqr (full-state LQR of the realised plant)",
                            lambda: lqr_bound(problem))
        baseline, base_info = timed_stage(say, "nlp: thesis transform baseline",
                                          lambda: _baseline(problem))
        stages: list = []
        shortlist, sel_info = _shortlist(problem, cands, ords, budget, decay, stages, say)
        main = _polish_shortlist(problem, shortlist, ords, budget, decay, margin, J_lqr,
                                 baseline, scheduler, say, sel_info)
        dofs = main.dofs
        stages.extend(main.stages)
        integer = _integer_only(problem, dofs, ords, decay, margin, J_lqr, baseline, say)
        stages.extend(integer.pop("_stages", []))
        validation = None
        if validate:
            t1 = time.perf_counter()
            rows = polish_subsets(problem, list(itertools.combinations(cands, budget)), ords,
                                  min_decay=decay, min_ideal_margin=margin, J_lqr=J_lqr,
                                  baseline=baseline, scheduler=scheduler, say=say)
            validation = _validation_summary(rows, main, time.perf_counter() - t1)
    wall = time.perf_counter() - t0
    info = _design_info(problem, main, cands, ords, budget, sel_info, stages, J_lqr, margin,
                        integer, base_info, decay)
    if validation is not None:
        info["validation"] = validation
    final = [s for s in stages if s["stage"].startswith("polish")][-1]
    solver = {"status": final["status"], "iterations": int(sum(s["iterations"] for s in stages)),
              "wall_s": wall, "solver": "IPOPT (CasADi), L-BFGS, adjoint-Lyapunov gradient"}
    m = ideal_loop(problem, main.channels).m
    return Design(problem=problem.name, method="nlp", channels=main.channels, gain=main.gain,
                  base_order=Fraction(1, m), solver=solver, info=info)


def _baseline(problem):
    """The thesis transform design and its figures, or ``(None, {...})``."""
    from fsf_opt.realised.evaluate import objective
    from fsf_opt.thesis.baseline import transform_baseline

    try:
        design = transform_baseline(problem).design
    except FsfError as exc:
        return None, {"available": False, "error": str(exc)}
    obj = objective(problem, design)
    ideal = ideal_loop(problem, design.channels).margin(np.array(design.gain))
    info = {"available": True, "channels": [c.to_dict() for c in design.channels],
            "ratio": obj["ratio"], "realised_stable": obj["stable"],
            "ideal_margin_rad": ideal, "ideal_stable": bool(ideal > STABILITY_FLOOR)}
    return (design if obj["stable"] else None), info


def _integer_only(problem, dofs, ords, decay, margin, J_lqr, baseline, say) -> dict:
    ints = (Fraction(0), Fraction(1))
    if tuple(ords) == ints:
        return {"same_as_design": True}
    try:
        d = design_on_support(problem, dofs, ints, min_decay=decay, min_ideal_margin=margin,
                              J_lqr=J_lqr, baseline=baseline, say=say, label="integer-only")
    except FsfError as exc:
        return {"feasible": False, "error": str(exc), "dofs": list(dofs)}
    out = d.summary()
    out["feasible"] = True
    out["_stages"] = d.stages
    return out


def _row(r: dict) -> dict:
    return {k: v for k, v in r.items() if k != "design"}


def _validation_summary(rows: list[dict], main: SupportDesign, wall: float) -> dict:
    feasible = [r for r in rows if r["feasible"]]
    best = min(feasible, key=lambda r: r["ratio"]) if feasible else None
    out = {"subsets": len(rows), "feasible": len(feasible), "wall_s": wall,
           "results": [_row(r) for r in rows]}
    if best is not None:
        out["best_dofs"] = best["dofs"]
        out["best_ratio"] = best["ratio"]
        out["gap"] = main.ratio / best["ratio"] - 1.0
        out["selected_is_best"] = sorted(best["dofs"]) == sorted(main.dofs)
    return out

def _shortlist(problem, cands, ords, budget, decay, stages, say) -> tuple[tuple, dict]:
    """The short list of DOFs to polish and how it was chosen (stage 1)."""
    if budget == len(cands):
        return cands, {"method": "none: the budget equals the number of candidates",
                       "shortlist": list(cands)}
    if len(cands) <= budget + SHORTLIST_EXTRA:
        return cands, {"method": f"polish of every {budget}-subset (the {len(cands)} "
                                 "candidates already fit the short list)",
                       "shortlist": list(cands)}
    pre: dict = {"applied": False}
    if len(cands) > PRESCREEN_ABOVE:
        t0 = time.perf_counter()
        cands, pre = prescreen(problem, cands, keep=max(PRESCREEN_KEEP, 4 * budget),
                               max_frequency=SCREEN_MODE_CUTOFF * float(problem.band[1]))
        pre["wall_s"] = time.perf_counter() - t0
        if say:
            say(f"nlp selection: pre-screen kept {len(cands)} of {pre['candidates']} "
                f"candidate DOFs (greedy LQR-gain projection, {pre['wall_s']:.1f} s)")
    sel = select_dofs(problem, cands, ords, budget, min_decay=decay, stages=stages,
                      say=say or (lambda _msg: None), shortlist_extra=SHORTLIST_EXTRA)
    shortlist = tuple(d for d in cands if d in sel.dofs)
    return shortlist, {"method": "group-sparsity continuation (smoothed group lasso on the "
                                 "scaled gain of all candidates, screening realisation, "
                                 "pruning) to a short list, then the polish of every "
                                 f"{budget}-subset of the short list",
                       "prescreen": pre, "levels": sel.levels, "iterations": sel.iterations,
                       "wall_s": sel.wall_s, "shortlist": list(shortlist)}


def _polish_shortlist(problem, shortlist, ords, budget, decay, margin, J_lqr, baseline,
                      scheduler, say, sel_info: dict) -> SupportDesign:
    """The best polished design over the ``budget``-subsets of the short list (stages
    2-3); the per-subset rows go into ``sel_info``."""
    if len(shortlist) == budget:
        if say:
            say(f"nlp polish: DOFs {', '.join(shortlist)}, orders "
                f"{', '.join(format_order(o) for o in ords)}")
        return design_on_support(problem, shortlist, ords, min_decay=decay,
                                 min_ideal_margin=margin, J_lqr=J_lqr, baseline=baseline,
                                 say=say)
    t1 = time.perf_counter()
    subsets = list(itertools.combinations(shortlist, budget))
    rows = polish_shortlist(problem, subsets, ords, min_decay=decay, min_ideal_margin=margin,
                            J_lqr=J_lqr, baseline=baseline, scheduler=scheduler, say=say,
                            label="polish")
    feasible = [r for r in rows if r["feasible"]]
    sel_info["shortlist_polish"] = [_row(r) for r in rows]
    sel_info["shortlist_wall_s"] = time.perf_counter() - t1
    if not feasible:
        raise SolverError(
            f"nlp polish: no {budget}-subset of the short list {', '.join(shortlist)} "
            f"gives a stable design; first error: {rows[0].get('error', '?')}")
    return min(feasible, key=lambda r: r["ratio"])["design"]


def _design_info(problem, main, cands, ords, budget, sel_info, stages, J_lqr, margin,
                 integer, base_info, decay) -> dict:
    """``Design.info`` of an NLP design."""
    return {
        "chosen_dofs": list(main.dofs),
        "candidates": list(cands),
        "orders": [format_order(o) for o in ords],
        "budget": budget,
        "selection": sel_info,
        "stages": stages,
        "J": main.J, "J_lqr": J_lqr, "ratio": main.ratio,
        "initialisation": main.initialisation,
        "reduction": main.reduction or {"applied": False, "reason": "no plant mode above "
                                        "the cut (full model throughout)"},
        "realised_loop": {"max_real_eig": main.max_real_eig, "band": list(problem.band),
                          "sections": problem.sections},
        "ideal_loop": {"margin_rad": main.ideal_margin,
                       "required_rad": STABILITY_FLOOR if margin is None else margin,
                       "tightened": main.tightened,
                       "target_rad": main.target_margin if main.tightened else None,
                       "worst_modes": main.worst_modes},
        "integer_only": integer,
        "baseline": base_info,
        "min_decay": decay,
    }
