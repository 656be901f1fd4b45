"""What ``fsf-opt design --index disturbance`` adds to ``design.json`` and prints: the
stationary RMS of every output under the load, controlled and uncontrolled, and their
ratios (:func:`fsf_opt.realised.h2_index.stationary_rms`)."""

from __future__ import annotations

import math

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem


def _ratios(ctrl: dict, free: dict) -> dict:
    return {k: (v / free[k] if 0 < free.get(k, 0) < math.inf else math.nan)
            for k, v in ctrl.items()}


def stationary_summary(problem: Problem, design: Design) -> dict:
    """``{"controlled", "uncontrolled", "ratio"}``: stationary RMS of the outputs and
    absolute accelerations (and the controlled loop's RMS control forces); a ratio is
    ``nan`` when the uncontrolled RMS is zero or infinite (an undamped structure)."""
    from fsf_opt.realised.h2_index import stationary_rms

    ctrl, free = stationary_rms(problem, design), stationary_rms(problem, None)
    ratio = {"outputs": _ratios(ctrl["outputs"], free["outputs"]),
             "acceleration": _ratios(ctrl["acceleration"], free["acceleration"])}
    return {"controlled": ctrl, "uncontrolled": free, "ratio": ratio}


def disturbance_objective(problem: Problem, design: Design) -> dict:
    """``design.objective`` with ``index = "disturbance"`` and the stationary summary
    (``J``, ``J_lqr`` there are ``J_d`` and its full-information H2 bound)."""
    d = problem.loads.disturbance
    load = {"kind": d.kind, "spectrum": d.spectrum, "S0": d.S0, **dict(d.params)}
    return dict(design.objective, index="disturbance", load=load,
                stationary=stationary_summary(problem, design))


def stationary_lines(objective: dict) -> list[str]:
    """Printed lines: RMS ratio (controlled / uncontrolled) of each output."""
    st = objective["stationary"]
    lines = ["  J is J_d = E[z'z] under the load (stationary); RMS controlled / uncontrolled:"]
    for group in ("outputs", "acceleration"):
        for name, r in st["ratio"][group].items():
            c = st["controlled"][group][name]
            kind = "acceleration " if group == "acceleration" else ""
            lines.append(f"    {kind}{name}: {c:.4g} ({r:.3f})")
    forces = ", ".join(f"{k} {v:.4g}" for k, v in st["controlled"]["force"].items())
    lines.append(f"    RMS control force: {forces}")
    return lines
