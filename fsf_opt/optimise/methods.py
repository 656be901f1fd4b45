"""Every design method behind one call: ``make_design(problem, method)``.

``lqr``, ``reduced`` and ``transform`` are the thesis baselines
(:mod:`fsf_opt.thesis.baseline`); ``nlp`` is the optimised design
(:mod:`fsf_opt.optimise.design_search`).  The closed-loop objective on the realised
loop (:mod:`fsf_opt.realised.evaluate`) is filled in for all of them.
"""

from __future__ import annotations

import time
from pathlib import Path

from fsf_opt._timing import timed_stage
from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem


def make_design(problem: Problem, method: str, *, budget: int | None = None,
                min_decay: float = 0.0, min_ideal_margin: float | None = None,
                validate: bool = False, scheduler: str | None = None,
                progress=None, **robust) -> Design:
    """Design with ``method`` (``lqr``, ``reduced``, ``transform``, ``nlp`` or
    ``nlp-robust``), with the closed-loop objective on the realised loop filled in.

    ``nlp-robust`` takes the keywords of
    :func:`fsf_opt.optimise.robust_design.robust_optimise` (``nominal``,
    ``uncertainty``, ``floor``, ``certificate``, ...); the command layer supplies the
    certificate (:mod:`fsf_opt.commands.robust_design`)."""
    from fsf_opt.thesis.baseline import BASELINES

    t0 = time.perf_counter()
    full, problem = problem, _design_problem(problem, method, progress)
    if method in BASELINES:
        design = timed_stage(progress, f"{method}: thesis design",
                             lambda: BASELINES[method](problem).design)
    elif method == "nlp-robust":
        from fsf_opt.optimise.robust_design import robust_optimise

        nominal = robust.pop("nominal")
        design = robust_optimise(problem, robust.pop("uncertainty"), nominal,
                                 min_decay=min_decay, progress=progress, **robust)
        t0 -= float(nominal.solver.get("total_wall_s", 0.0))
    else:
        from fsf_opt.optimise.design_search import optimise_design

        design = optimise_design(problem, budget=budget, min_decay=min_decay,
                                 min_ideal_margin=min_ideal_margin, validate=validate,
                                 scheduler=scheduler, progress=progress)
    design = timed_stage(progress, f"{method}: J and J_lqr on the realised loop",
                         lambda: _with_objective(problem, design))
    if full is not problem:
        design = timed_stage(progress, f"{method}: J and J_lqr on the full model "
                             f"({full.structure.n_dof} DOFs)",
                             lambda: _on_full_model(full, problem, design))
        problem = full
    design = design.with_(problem=problem_reference(problem))
    solver = dict(design.solver)
    solver.setdefault("wall_s", time.perf_counter() - t0)
    solver["total_wall_s"] = time.perf_counter() - t0
    return design.with_(solver=solver)


def problem_reference(problem: Problem) -> str:
    """How a design names its problem: the shipped name, or the file's absolute path."""
    from problems import PROBLEM_DIR

    path = Path(problem.path).resolve() if problem.path else None
    if path is None or path.parent == PROBLEM_DIR:
        return problem.name
    return str(path)


def _design_problem(problem: Problem, method: str, progress) -> Problem:
    """The problem a method designs on: its ``[design_model]`` truncation if it has one
    (not for the full-state ``lqr``, which is the full model's CARE), else itself."""
    if problem.design_modes is None or method == "lqr":
        return problem
    return timed_stage(progress, f"design model: the {problem.design_modes} lowest of "
                       f"{problem.structure.n_dof} modes", lambda: design_model_of(problem))


def design_model_of(problem: Problem) -> Problem:
    """The ``[design_model]`` truncation of ``problem``
    (:func:`fsf_opt.model.design_model.design_model`), one object per problem object (kept
    by its design context), so that every stage scores on the same design model and its
    plant and CARE are built once."""
    from fsf_opt.model.design_model import design_model
    from fsf_opt.realised.context import context

    return context(problem).remember("design model", lambda: design_model(problem))


def _on_full_model(full: Problem, model: Problem, design: Design) -> Design:
    """The design evaluated on the full model; the design model's values and the gap
    ``(J/J_lqr)_full / (J/J_lqr)_model - 1`` go to ``info["design_model"]``."""
    from fsf_opt.realised.evaluate import objective

    own = design.objective
    obj = objective(full, design)
    gap = obj["ratio"] / own["ratio"] - 1.0 if obj["stable"] and own.get("stable") else None
    info = dict(design.info, design_model={
        "modes": full.design_modes, "n_dof": model.structure.n_dof,
        "full_n_dof": full.structure.n_dof, "J": own["J"], "J_error": own["J_error"],
        "J_lqr": own["J_lqr"], "ratio": own["ratio"], "stable": own["stable"],
        "ratio_gap": gap,
        "note": "designed on the lowest modes (sensor coordinates); J, J_lqr and the "
                "certificates are the full model's"})
    if isinstance(info.get("integer_only"), dict):  # its J was evaluated on the model
        info["integer_only"] = dict(info["integer_only"], on="design model")
    return design.with_(objective=obj, info=info)


def _with_objective(problem: Problem, design: Design) -> Design:
    from fsf_opt.realised.evaluate import objective

    return design.with_(objective=objective(problem, design))
