"""The robust design's cutting-plane loop with the certificate (``design --robust``).

:func:`fsf_opt.optimise.robust_design.robust_optimise` re-solves the scenario NLP
until a certificate passes; the optimiser may not import :mod:`verification`, so the
certificate is built here and handed in as a callable (:func:`box_check`):

1. **refutation first** (cheap): the worst-case local search of the certificate
   (:func:`verification.box.worst_case`) on every loop over the box, and the
   eigen test of the truth model at its nominal point; a point below the damping floor
   is returned at once as a new scenario;
2. otherwise the **box certificate** of the design model's loops
   (:func:`verification.robust.robust_certificate`, within ``max_cpu`` CPU
   seconds per loop) and of the truth model's loops over the same box, when the
   frequency-domain low-rank proof applies to it (:func:`truth_box_applies`; the
   40-element ABE beam); otherwise the truth model's loops are **certified at the
   nominal parameters** (:func:`verification.design.truth_nominal`).  ``robust`` (every box
   proved, or box proved and every truth loop certified with the floor met) ends the
   loop; the worst points of ``marginal`` / ``not robust`` loops become scenarios, a
   truth loop below the floor tightens the truth scenario; ``inconclusive`` without a
   point ends it with that verdict.
"""

from __future__ import annotations

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt.fractional.design import Design
from fsf_opt.model.uncertainty import Uncertainty, scaling_box

#: CPU seconds per loop of the box certificate inside the design loop (as ``certify``'s
#: default: the ABE realistic loops need about 30 s each).
DESIGN_CERT_CPU = 60.0
#: Sub-boxes per loop of that certificate (the CPU cap binds first on large loops).
DESIGN_CERT_BOXES = 20000


def resolve_box(problem, robust) -> tuple[Uncertainty, bool]:
    """``(box, truth)`` of ``--robust`` (``"problem"``: the file's ``[uncertainty]``,
    truth model included; a number: ``+-PCT %`` on ``M``, ``K``, ``K_V``).

    Raises
    ------
    InputError
        ``--robust`` without a percentage on a problem without ``[uncertainty]``.
    """
    if robust == "problem":
        unc = problem.uncertainty
        if unc is None or not unc.parameters:
            raise InputError(f"`--robust` without a percentage needs an [uncertainty] box in "
                             f"problem {problem.name!r}; give `--robust PCT` instead")
        return unc, unc.truth is not None
    from fsf_opt.model.perturb import check_percentage

    check_percentage(robust)
    return scaling_box(problem.structure, float(robust)), False


def damping_floor(problem, min_damping: float | None = None) -> float:
    """``--min-damping``, else ``[uncertainty] min_damping``, else the default floor."""
    from verification.design import damping_floor as floor_of

    return floor_of(problem, min_damping)


def _worst_points(problem, design, unc, loop, floor, seed) -> list[np.ndarray]:
    from verification.box import loops_for, required_angle, worst_case

    out = []
    for al in loops_for(problem, design, unc, loop).values():
        gap = required_angle(al.kind, al.order, floor) - required_angle(al.kind, al.order, 0.0)
        wc = worst_case(al, *unc.box(), seed=seed)
        if wc.margin_rad < gap:
            out.append(np.array(wc.q))
    return out


def box_check(problem, unc: Uncertainty, *, floor: float, loop: str = "both",
              truth: bool = True, max_cpu: float = DESIGN_CERT_CPU, seed: int = 0,
              progress=None):
    """The certificate callable of
    :func:`~fsf_opt.optimise.robust_design.robust_optimise` (module docstring)."""
    from fsf_opt.optimise.robust_design import truth_scenario
    from fsf_opt.optimise.scenarios import scenario_loops
    from verification.robust import robust_certificate

    say = progress or (lambda _msg: None)

    def check(design: Design, scenarios: list) -> dict:
        points = _worst_points(problem, design, unc, loop, floor, seed)
        tpts: list = []
        if truth:
            t = truth_scenario(problem, design.channels)
            worst = min(lp.margin(design.gain) for lp in scenario_loops(
                t.problem, t.channels, floor, loop=loop))
            if worst < 0:
                tpts.append(None)
        if points or tpts:
            say(f"nlp robust: floor missed at {len(points)} box point(s)"
                + (" and on the truth model" if tpts else "") + " (worst-case search)")
            return {"verdict": "floor missed (worst-case search)", "points": points,
                    "truth_points": tpts}
        say("nlp robust: worst-case search finds no point below the floor; box certificate")
        rob = robust_certificate(problem, design, unc, loop, floor=floor, max_cpu=max_cpu,
                                 max_boxes=DESIGN_CERT_BOXES, truth=truth_box, seed=seed)
        bad = ("not robust", "marginal")
        pts = [np.array(list(v["worst_point"].values()), dtype=float)
               for k, v in rob["loops"].items()
               if v["verdict"] in bad and not k.startswith("truth")]
        tbad = [k for k, v in rob["loops"].items() if k.startswith("truth")
                and v["verdict"] in bad]
        out = {"verdict": rob["verdict"], "points": pts, "truth_points": [None] * bool(tbad),
               "loops": {k: summary(v) for k, v in rob["loops"].items()}}
        if truth and not truth_box:
            out.update(_truth_at_nominal(problem, design, loop, floor, rob["verdict"]))
        return out

    truth_box = truth and truth_box_applies(problem, floor)
    return check


def truth_box_applies(problem, floor: float) -> bool:
    """Whether the truth model's loops get their box proof inside the design loop: only
    when the frequency-domain low-rank proof applies to it (about 12 CPU s per loop on
    the 40-element ABE beam); otherwise they are certified at the nominal parameters."""
    from fsf_opt.model.truth import truth_problem
    from verification.lowrank import not_applicable

    tp, _ = truth_problem(problem)
    return not_applicable(tp, tp.uncertainty or problem.uncertainty, floor) is None


def _truth_at_nominal(problem, design: Design, loop: str, floor: float, box: str) -> dict:
    """The truth model's part of the design loop's verdict: its loops certified at the
    nominal parameters (:func:`verification.design.truth_nominal`; a box proof of the 40-element
    truth model does not close within a design round's budget).  ``robust`` needs the
    box verdict ``robust`` *and* every truth loop certified with the floor met; a truth
    loop below the floor or unstable is a cut on the truth scenario."""
    from verification.design import certify_design, truth_nominal

    tn = truth_nominal(problem, design, loop, floor, certify=certify_design)
    verdicts = [v["verdict"] for v in tn["loops"].values()]
    out: dict = {"truth_nominal": {k: {"verdict": v["verdict"],
                                       "least_damping": v["least_damping"]}
                                   for k, v in tn["loops"].items()}}
    if any(v in ("marginal", "unstable") for v in verdicts):
        out.update(verdict="floor missed on the truth model", truth_points=[None])
    elif box == "robust" and any(v != "certified" for v in verdicts):
        out["verdict"] = "inconclusive"
    return out


def summary(v: dict) -> dict:
    """The short record of one loop's robust verdict (for ``design.json``)."""
    keys = ("verdict", "reason", "cpu_s", "worst_point", "worst_damping", "proved_damping",
            "boxes", "n_remaining")
    return {k: v.get(k) for k in keys if k in v}


def make_robust_design(problem, robust="problem", *, budget=None, min_decay: float = 0.0,
                       min_ideal_margin=None, min_damping=None, loop: str = "both",
                       max_cpu: float = DESIGN_CERT_CPU, max_rounds: int = 6,
                       objective: str = "nominal", scheduler=None, progress=None) -> Design:
    """The nominal NLP design, then the robust cutting-plane design from it, with the
    objective on the realised loop filled in (:func:`fsf_opt.optimise.methods.make_design`)."""
    from fsf_opt.optimise.methods import make_design

    unc, truth = resolve_box(problem, robust)
    floor = damping_floor(problem, min_damping)
    nominal = make_design(problem, "nlp", budget=budget, min_decay=min_decay,
                          min_ideal_margin=min_ideal_margin, scheduler=scheduler,
                          progress=progress)
    check = box_check(problem, unc, floor=floor, loop=loop, truth=truth, max_cpu=max_cpu,
                      progress=progress)
    return make_design(problem, "nlp-robust", nominal=nominal, uncertainty=unc, floor=floor,
                       certificate=check, max_rounds=max_rounds, min_decay=min_decay,
                       objective=objective, progress=progress)


_ORDER = ("not robust", "inconclusive", "marginal", "robust")


def robust_columns(problem, design: Design, *, max_cpu: float) -> dict:
    """The bench columns ``robust`` (box certificate of the ideal and realised loops) and
    ``truth`` (the same on the truth model, then in brackets the worse nominal-parameter
    verdict of its loops, :func:`verification.design.truth_nominal`): the worse verdict of the
    loops, or ``"no box"`` / ``"no truth model"``; the certificate is capped at
    ``max_cpu`` CPU s per loop.
    An ``nlp-robust`` design's own final certificate is reused."""
    unc = problem.uncertainty
    if unc is None or not unc.parameters:
        return {"robust": "no box", "truth": "no truth model"}
    own_cert = (design.info.get("robust") or {}).get("certificate") or {}
    loops = own_cert.get("loops")
    if not loops:
        from verification.robust import robust_certificate

        floor = damping_floor(problem)
        loops = robust_certificate(problem, design, unc, "both", floor=floor, max_cpu=max_cpu,
                                   truth=unc.truth is not None)["loops"]
    nominal = [v["verdict"] for k, v in loops.items() if not k.startswith("truth")]
    truth = [v["verdict"] for k, v in loops.items() if k.startswith("truth")]
    out = {"robust": min(nominal, key=_ORDER.index),
           "truth": min(truth, key=_ORDER.index) if truth else "no truth model"}
    if unc.truth is not None:  # and the proof at the nominal parameters
        tn = own_cert.get("truth_nominal")
        if tn is None:
            from verification.design import certify_design, truth_nominal

            tn = truth_nominal(problem, design, "both", damping_floor(problem),
                               certify=certify_design)["loops"]
        worst = min((v["verdict"] for v in tn.values()), key=_NOMINAL.index)
        box = out["truth"] if truth else "box not tried"
        out["truth"] = f"{box} (nominal: {worst})"
    return out


_NOMINAL = ("unstable", "inconclusive", "marginal", "certified")
