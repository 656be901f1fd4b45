"""``--method nlp``: choose the sensor DOFs and the gain on their fractional channels.

:func:`optimise_design` designs ``u = -G* y`` on the channels ``D^o w_d`` of a few
sensor DOFs ``d`` (every requested order ``o`` at each chosen DOF) against the
closed-loop index ``J`` of the realised loop (DESIGN.md), with both the realised
and the ideal fractional loop stable on the full model.

Stages
------
1. **Selection** (when the budget is smaller than the number of candidates):
   group-sparsity continuation on the realised loop of all candidates
   (:mod:`fsf_opt.optimise.selection`): a smoothed group lasso on the scaled gain whose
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
:func:`fsf_opt.optimise.selection.blas_threads`).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from fsf_opt._errors import FsfError, InputError, SolverError
from fsf_opt.fractional.design import Design
from fsf_opt.fractional.expanded import Channel
from fsf_opt.model.orders import base_denominator, format_order, parse_order
from fsf_opt.optimise.ideal_margin import STABILITY_FLOOR, IdealLoop, MarginConstraint
from fsf_opt.optimise.selection import balanced_loop, blas_threads, group_channels, select_dofs

__all__ = ["AUTO_IDEAL_MARGIN", "optimise_design"]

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
#: The continuation stops at ``budget + SHORTLIST_EXTRA`` DOFs.
SHORTLIST_EXTRA = 2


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

    def summary(self) -> dict:
        return {"dofs": list(self.dofs), "channels": [c.to_dict() for c in self.channels],
                "gain": self.gain.tolist(), "J": self.J, "ratio": self.ratio,
                "realised_max_real_eig": self.max_real_eig,
                "ideal_margin_rad": self.ideal_margin,
                "ideal_margin_tightened": self.tightened, "initialisation": self.initialisation}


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
    try:
        decay = float(min_decay)
    except (TypeError, ValueError):
        raise InputError(f"`min_decay` must be a number; got {min_decay!r}") from None
    if not (math.isfinite(decay) and decay >= 0):
        raise InputError(f"`min_decay` must be finite and >= 0; got {min_decay!r}")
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


# --------------------------------------------------------------------------- one support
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
                      max_homotopy_steps: int = 40, max_iter: int | None = None
                      ) -> SupportDesign:
    """Polish on the channels of ``dofs`` with the ideal-loop check (module docstring,
    stages 2-3).

    Raises
    ------
    SolverError
        IPOPT failure (status in the message, ``exc.result``), no stabilising gain, or
        an ideal-loop margin that cannot be reached.
    """
    from fsf_opt.optimise.nlp import design_output_feedback

    dofs = tuple(dofs)
    channels = group_channels(dofs, orders)
    loop = balanced_loop(problem, channels)
    F0 = _baseline_start(baseline, channels, loop.mask)
    stages: list = []
    res = design_output_feedback(
        loop.A, loop.B, loop.C, **loop.kwargs(), F0=F0, min_decay=min_decay,
        solver_options=POLISH_IPOPT if max_iter is None else dict(POLISH_IPOPT, max_iter=max_iter),
        progress=_iteration_progress(say, label, J_lqr),
        raise_on_failure=False, max_homotopy_steps=max_homotopy_steps)
    init = "baseline" if res.initialisation == "F0" else res.initialisation
    stages.append(_stage(f"{label} on {', '.join(dofs)}", res, init))
    where = f"{label} on {', '.join(dofs)} ({len(channels)} channels)"
    if not res.success:
        err = SolverError(f"nlp {where}: IPOPT {res.status}: {res.message}")
        err.result = res  # type: ignore[attr-defined]
        raise err
    ideal = IdealLoop(problem, channels)
    F = np.array(res.F)
    margin = ideal.margin(F)
    required = STABILITY_FLOOR if min_ideal_margin is None else min_ideal_margin
    tightened = False
    target = min_ideal_margin
    if not margin > required:
        target = AUTO_IDEAL_MARGIN if min_ideal_margin is None else max(min_ideal_margin,
                                                                          STABILITY_FLOOR)
        if say:
            say(f"nlp {label}: ideal-loop margin {margin:.3e} rad below {required:.1e}; "
                f"re-solving with the constraint margin >= {target:.1e} rad")
        con = MarginConstraint(ideal, target)
        res = design_output_feedback(
            loop.A, loop.B, loop.C, **loop.kwargs(), F0=F, min_decay=min_decay,
            constraint=con, solver_options=CONSTRAINED_IPOPT,
            progress=_iteration_progress(say, label + " (ideal margin)", J_lqr),
            raise_on_failure=False, max_homotopy_steps=max_homotopy_steps)
        stages.append(_stage(f"{label} with ideal margin >= {target:.1e} rad", res, "polish"))
        F = np.array(res.F)
        margin = ideal.margin(F)
        tightened = True
        if not res.success or not margin >= target * (1 - 1e-3):
            err = SolverError(
                f"nlp {where}: cannot reach the ideal-loop margin {target:.3e} rad (IPOPT "
                f"{res.status}, margin {margin:.3e} rad): {res.message}")
            err.result = res  # type: ignore[attr-defined]
            raise err
    return SupportDesign(dofs=dofs, channels=channels, gain=F, J=float(res.J),
                         ratio=float(res.J / J_lqr), max_real_eig=float(res.max_real_eig),
                         ideal_margin=float(margin), worst_modes=ideal.worst_modes(F),
                         tightened=tightened, target_margin=target, initialisation=init,
                         stages=stages)


def _stage(name: str, res, init: str) -> dict:
    return {"stage": name, "status": res.status, "iterations": int(res.iterations),
            "wall_s": float(res.wall_s), "J": float(res.J), "ratio": float(res.ratio),
            "initialisation": init}


# --------------------------------------------------------------------------- enumeration
def _subset_task(task) -> dict:
    """Polish one subset (a :func:`run_sweep` task; picklable)."""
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
    from fsf_opt.optimise._shortlist import polish_shortlist
    from fsf_opt.realised.evaluate import lqr_bound

    t0 = time.perf_counter()
    cands, ords, budget, decay, margin = _check_inputs(
        problem, budget, min_decay, min_ideal_margin, candidates, orders, progress)
    say = progress
    with blas_threads(1):
        J_lqr = lqr_bound(problem)
        baseline, base_info = _baseline(problem)
        stages: list = []
        if budget == len(cands):
            shortlist = cands
            sel_info = {"method": "none: the budget equals the number of candidates"}
        elif len(cands) <= budget + SHORTLIST_EXTRA:
            shortlist = cands
            sel_info = {"method": f"polish of every {budget}-subset (the {len(cands)} "
                                  "candidates already fit the short list)"}
        else:
            sel = select_dofs(problem, cands, ords, budget, min_decay=decay, stages=stages,
                              say=say or (lambda _msg: None), shortlist_extra=SHORTLIST_EXTRA)
            shortlist = tuple(d for d in cands if d in sel.dofs)
            sel_info = {"method": "group-sparsity continuation (smoothed group lasso on the "
                                  "scaled gain of all candidates, screening realisation, "
                                  "pruning) to a short list, then the polish of every "
                                  f"{budget}-subset of the short list",
                        "levels": sel.levels, "iterations": sel.iterations,
                        "wall_s": sel.wall_s}
        sel_info["shortlist"] = list(shortlist)
        if len(shortlist) == budget:
            if say:
                say(f"nlp polish: DOFs {', '.join(shortlist)}, orders "
                    f"{', '.join(format_order(o) for o in ords)}")
            main = design_on_support(problem, shortlist, ords, min_decay=decay,
                                     min_ideal_margin=margin, J_lqr=J_lqr, baseline=baseline,
                                     say=say)
        else:
            t1 = time.perf_counter()
            subsets = list(itertools.combinations(shortlist, budget))
            rows = polish_shortlist(problem, subsets, ords, min_decay=decay,
                                    min_ideal_margin=margin, J_lqr=J_lqr, baseline=baseline,
                                    scheduler=scheduler, say=say, label="polish")
            feasible = [r for r in rows if r["feasible"]]
            sel_info["shortlist_polish"] = [_row(r) for r in rows]
            sel_info["shortlist_wall_s"] = time.perf_counter() - t1
            if not feasible:
                raise SolverError(
                    f"nlp polish: no {budget}-subset of the short list "
                    f"{', '.join(shortlist)} gives a stable design; first error: "
                    f"{rows[0].get('error', '?')}")
            main = min(feasible, key=lambda r: r["ratio"])["design"]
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
    info = {
        "chosen_dofs": list(dofs),
        "candidates": list(cands),
        "orders": [format_order(o) for o in ords],
        "budget": budget,
        "selection": sel_info,
        "stages": stages,
        "J": main.J, "J_lqr": J_lqr, "ratio": main.ratio,
        "initialisation": main.initialisation,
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
    if validation is not None:
        info["validation"] = validation
    final = [s for s in stages if s["stage"].startswith("polish")][-1]
    solver = {"status": final["status"], "iterations": int(sum(s["iterations"] for s in stages)),
              "wall_s": wall, "solver": "IPOPT (CasADi), L-BFGS, adjoint-Lyapunov gradient"}
    m = IdealLoop(problem, main.channels).m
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
    ideal = IdealLoop(problem, design.channels).margin(np.array(design.gain))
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
