"""``fsf-opt design``: run a design method on a problem and write ``design.json``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fsf_opt._errors import InputError
from fsf_opt._io import check_output_dir, json_bytes, stale_names, write_set
from fsf_opt._timing import timed_stage
from fsf_opt.commands._checks import check_float, check_int, check_scheduler
from fsf_opt.fractional.design import Design
from fsf_opt.model.loads import with_index
from fsf_opt.model.problem import Problem, load_problem
from fsf_opt.optimise.methods import make_design
from fsf_opt.realised.performance import INDEX_RTOL
from fsf_opt.realised.variants import (
    compare_realisations,
    format_realisations,
    override_realisation,
    parse_band,
)


def default_out(problem_name: str, method: str) -> Path:
    """``out/PROBLEM-METHOD``; a family size ``NAME:N`` becomes ``NAME_N`` (as in bench)."""
    return Path("out") / f"{problem_name.replace(':', '_')}-{method}"


def check_design_options(args: argparse.Namespace) -> None:
    """Validate the options of ``design`` before anything is computed."""
    check_int(args.budget, "--budget", 1)
    check_float(args.min_margin, "--min-margin")
    check_float(args.min_ideal_margin, "--min-ideal-margin", high=math.pi)
    check_scheduler(args.scheduler)
    check_realisation_options(args)
    check_robust_options(args)
    if getattr(args, "index", "initial") == "disturbance" and args.method == "nlp-robust":
        raise InputError("`--index disturbance` is not available with `--robust` (the robust "
                         "design minimises the initial-condition J)")
    if args.out:
        check_output_dir(args.out)


def check_realisation_options(args: argparse.Namespace) -> None:
    """``--band LOW,HIGH|auto``, ``--sections N`` (1 to 200) and ``--rolloff W[,ORDER]|none``,
    before computing."""
    from fsf_opt.model.problem_sections import MAX_SECTIONS
    from fsf_opt.model.rolloff import parse_rolloff

    if getattr(args, "band", None) is not None:
        parse_band(args.band)
    check_int(getattr(args, "sections", None), "--sections", 1, MAX_SECTIONS)
    if getattr(args, "rolloff", None) is not None:
        parse_rolloff(args.rolloff, "--rolloff")


def check_robust_options(args: argparse.Namespace) -> None:
    """``--robust`` only with the NLP; ``--robust PCT`` in ``[0, 100)``; ``--min-damping``."""
    robust = getattr(args, "robust", None)
    if robust is None and args.method != "nlp-robust":
        if getattr(args, "min_damping", None) is not None:
            raise InputError("`--min-damping` needs `--robust` (the robust design)")
        if getattr(args, "objective", None) not in (None, "nominal"):
            raise InputError("`--objective mean` needs `--robust` (the robust design)")
        return
    if args.method not in ("nlp", "nlp-robust"):
        raise InputError(f"`--robust` needs `--method nlp`; got `--method {args.method}`")
    if robust not in (None, "problem"):
        from fsf_opt.model.perturb import check_percentage

        check_percentage(robust)
    md = getattr(args, "min_damping", None)
    if md is not None:
        check_float(md, "--min-damping", high=1.0)
        if not 0 <= md < 1:
            raise InputError(f"`--min-damping` must be a damping ratio in [0, 1); got {md!r}")
    args.method = "nlp-robust"
    args.robust = "problem" if robust is None else robust


def run_design(args: argparse.Namespace) -> int:
    """CLI handler: returns 0 on success (errors propagate as FsfError)."""
    check_design_options(args)
    loaded, index = load_problem(args.problem), getattr(args, "index", "initial")
    shipped = with_index(loaded, index)
    rolloff = getattr(args, "rolloff", None)
    base = override_realisation(loaded, getattr(args, "band", None),
                                getattr(args, "sections", None),
                                ... if rolloff is None else rolloff)
    problem = with_index(base, index)  # the index every method optimises
    suffix = "-disturbance" if index == "disturbance" else ""  # never over an initial design
    out = Path(args.out) if args.out else check_output_dir(default_out(problem.name,
                                                                       args.method + suffix))
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    if args.method == "nlp-robust":
        from fsf_opt.commands.robust_design import make_robust_design, resolve_box

        resolve_box(problem, args.robust)  # bad input before anything is computed
        design = make_robust_design(problem, args.robust, budget=args.budget,
                                    min_decay=args.min_margin,
                                    min_ideal_margin=args.min_ideal_margin,
                                    min_damping=args.min_damping, scheduler=args.scheduler,
                                    objective=getattr(args, "objective", None) or "nominal",
                                    progress=progress)
    else:
        design = make_design(problem, args.method, budget=args.budget,
                             min_decay=args.min_margin, min_ideal_margin=args.min_ideal_margin,
                             validate=args.validate, scheduler=args.scheduler,
                             progress=progress)
    verification = timed_stage(progress, "certificates of the ideal and realised loops",
                               lambda: verification_summary(base, design))
    design = design.with_(info=dict(design.info, verification=verification))
    realisations = timed_stage(progress, "realisation variants",
                               lambda: realisation_summary(shipped, problem, design))
    design = design.with_(objective=dict(design.objective, realisations=realisations))
    if shipped.X0_spec == "disturbance":
        from fsf_opt.commands.loads_report import disturbance_objective

        design = design.with_(objective=disturbance_objective(problem, design))
    files = {"design.json": json_bytes(design.to_dict())}
    written = write_set(out, files, stale=stale_names(out, "design", files))
    obj = design.objective
    chans = ", ".join(str(c) for c in design.channels)
    print(f"{problem.name}: method {design.method}, {len(design.channels)} channels ({chans})")
    if obj:
        print(f"  J = {obj['J']:.6g}, J_lqr = {obj['J_lqr']:.6g}, J/J_lqr = {obj['ratio']:.6g}"
              + ("" if obj.get("stable", True) else "  (realised loop UNSTABLE: J = inf)"))
    for line in design_model_lines(design):
        print(line)
    if shipped.X0_spec == "disturbance":
        from fsf_opt.commands.loads_report import stationary_lines

        print("\n".join(stationary_lines(design.objective)))
    for name, v in design.info["verification"].items():
        below = (f"; {v['below_floor']} pole(s) below the damping floor, least damping "
                 f"{v['least_damping']:.2g}") if v.get("below_floor") else ""
        margin = (f"{v['margin_rad']:.3g} rad" if math.isfinite(v["margin_rad"]) else
                  "n/a")   # the modal Nyquist count of an unstable loop gives no margin
        print(f"  {name} loop: {v['verdict']} (margin {margin}, {v['method']}{below})")
    io = design.info.get("integer_only")
    if isinstance(io, dict) and io.get("feasible") and obj:  # orders 0, 1 on the same sensors
        on = f" on the {io['on']}" if io.get("on") else ""
        print(f"  integer channels only (orders 0, 1){on}: J = {io['J']:.6g}, "
              f"J/J_lqr = {io['ratio']:.6g}")
    if realisations["dependent"] or problem.rolloff is not None or any(
            getattr(args, name, None) is not None for name in ("band", "sections", "rolloff")):
        print("  J/J_lqr across realisations:")
        for line in format_realisations(realisations):
            print(line)
    for line in robust_lines(design):
        print(line)
    val = design.info.get("validation")
    if isinstance(val, dict) and val.get("gap") is not None:
        print(f"  exhaustive enumeration: gap J_selected/J_best - 1 = {val['gap']:.3g}")
    print(f"  {written.wrote_line()}")
    return 0


def realisation_summary(shipped: Problem, problem: Problem, design: Design) -> dict:
    """:func:`compare_realisations` on the full model, or, when its loops are too large and
    the problem has a ``[design_model]``, on the design model (``"on": "design model"``)."""
    out = compare_realisations(shipped, design, own=problem)
    if not out.get("skipped") or problem.design_modes is None:
        return out
    from fsf_opt.optimise.methods import design_model_of

    model = compare_realisations(design_model_of(shipped), design,
                                 own=design_model_of(problem))
    return dict(model, on="design model", full_model_skipped=out["skipped"])


def design_model_lines(design: Design) -> list[str]:
    """What the ``[design_model]`` truncation a design was optimised on gave, and the gap
    to the full model (whose ``J``, ``J_lqr`` and certificates are the ones reported)."""
    dm = design.info.get("design_model")
    if not isinstance(dm, dict):
        return []
    gap = dm.get("ratio_gap")
    if not design.objective.get("stable", True):
        full = "the full-model realised loop is unstable"
    elif gap is None:
        full = "the design model's realised loop is unstable"
    elif abs(gap) < INDEX_RTOL:
        full = f"full model within the index accuracy ({INDEX_RTOL:g} relative)"
    else:
        full = f"full model {100 * gap:+.3g} %"
    return [f"  designed on the {dm['modes']} lowest of {dm['full_n_dof']} modes "
            f"([design_model]): J/J_lqr = {dm['ratio']:.6g} there; {full}"]


def verification_summary(problem: Problem, design: Design) -> dict:
    """Ideal- and realised-loop verdicts and margins for the design report (``fsf-opt
    certify`` writes the full certificate and report)."""
    from verification.design import certify_design

    cert = certify_design(problem, design, loop="both")
    damping = cert.damping or {"loops": {}}
    out = {}
    for name, c in cert.loops.items():
        d = damping["loops"].get(name, {})
        out[name] = {"verdict": cert.loop_verdict(name), "margin_rad": c.margin_rad,
                     "method": c.method,
                     "unstable_modes": len(cert.unstable_modes.get(name, [])),
                     "least_damping": d.get("least_damping"),
                     "below_floor": len(d.get("marginal", []))}
    return out


def _scope(rob: dict) -> str:
    """What a design-loop verdict covers when a truth model was checked (its box proof is
    ``certify --robust``'s, whose overall verdict includes it)."""
    if not (rob.get("certificate") or {}).get("truth_nominal"):
        return ""
    return " (the design model over the box, the truth model at its nominal parameters)"


def robust_lines(design: Design) -> list[str]:
    """The price of robustness and the robust verdict of an ``nlp-robust`` design."""
    rob = design.info.get("robust")
    if not isinstance(rob, dict):
        return []
    pr = rob["price"]
    box = ", ".join(f"{k} in [{a:.4g}, {b:.4g}]" for k, (a, b) in rob["box"].items())
    inc = pr["increase"]
    change = (f"{100 * inc:+.3g} %" if abs(inc) >= INDEX_RTOL else
              f"+0 % (below the index accuracy, {INDEX_RTOL:g} relative)")
    lines = [f"  price of robustness: J/J_lqr = {pr['robust_ratio']:.6g} (robust) vs "
             f"{pr['nominal_ratio']:.6g} (nominal), {change}",
             f"  robust over the box ({box}; damping floor {rob['floor']:.3g}): "
             f"{str(rob['verdict']).upper()}{_scope(rob)} after {len(rob['rounds'])} "
             f"round(s), {len(rob['scenarios'])} scenarios ({rob['cpu_s']:.1f} CPU s)"]
    mean = rob.get("mean")
    if mean:
        lines.insert(1, f"  mean J over {mean['scenarios']} scenarios (--objective mean): "
                        f"{mean['robust_J_mean']:.6g} (robust) vs {mean['nominal_J_mean']:.6g} "
                        "(nominal design)")
    cert = rob.get("certificate") or {}
    for name, v in cert.get("loops", {}).items():
        lines.append(f"    {name} loop: {v['verdict']} ({v.get('reason', '')})")
    for name, v in (cert.get("truth_nominal") or {}).items():
        least = v.get("least_damping")
        lines.append(f"    truth model {name} loop at the nominal parameters: {v['verdict']}"
                     + ("" if least is None else f" (least damping {least:.3g})"))
    return lines
