"""The design's loops on the truth model at the nominal parameters.

The robust certificate (:mod:`verification.robust._robust_cert`) tries to prove the truth
model's loops over the whole box; at 40 beam elements that box proof is often
inconclusive within its budget.  The truth model *at the nominal parameters* is one
fixed pair of loops, and the nominal certificate (:func:`verification.design.certify_design`:
Matignon eigen test, modal-block or Lyapunov certificate re-checked in numpy) decides it
at any size the project certifies.  That answers a different, narrower question -- does
the design survive the modes the design model leaves out, at the stated parameters --
and is reported as such, beside the box verdict, never in its place.

A loop counts here as ``"certified"`` only if its certificate verified *and* its least
physical damping ratio meets the floor; a certified loop below the floor is
``"marginal"``.
"""

from __future__ import annotations

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem

__all__ = ["truth_nominal", "truth_nominal_findings"]


def truth_nominal(problem: Problem, design: Design, loop: str, floor: float, *,
                  certify, progress=None) -> dict | None:
    """``{"elements" or "model", "loops": {name: {...}}}`` for the truth model of
    ``problem`` at its nominal parameters, or ``None`` when it declares no truth model.

    Each loop entry has ``verdict`` (``certified``, ``marginal``, ``inconclusive``,
    ``unstable``; :meth:`verification.design.DesignCertificate.loop_verdict` with the
    floor), ``least_damping``, ``margin_rad``, ``method`` and ``states``.  ``certify`` is
    :func:`verification.design.certify_design` (passed in: that module calls this one).
    """
    unc = problem.uncertainty
    if unc is None or unc.truth is None:
        return None
    from fsf_opt.model.truth import truth_design, truth_problem

    tp, labels = truth_problem(problem)
    td = truth_design(design, labels, tp)
    which = "both" if loop == "sampled" else loop
    cert = certify(tp, td, loop=which, min_damping=floor, progress=progress)
    damping = (cert.damping or {"loops": {}})["loops"]
    loops = {}
    for name, c in cert.loops.items():
        least = damping.get(name, {}).get("least_damping")
        verdict = cert.loop_verdict(name)
        if verdict == "certified" and least is not None and least < floor:
            verdict = "marginal"
        loops[name] = {"verdict": verdict, "least_damping": least,
                       "margin_rad": c.margin_rad, "method": c.method,
                       "states": int(len(c.eigenvalues))}
    return {"model": tp.name, "dofs": tp.structure.n_dof, "floor": floor, "loops": loops}


def truth_nominal_findings(tn: dict) -> list[str]:
    """One plain-language line per loop of :func:`truth_nominal`."""
    out = []
    for name, v in tn["loops"].items():
        least = v["least_damping"]
        damp = "" if least is None else f", least damping {least:.3g} (floor {tn['floor']:.3g})"
        out.append(f"Truth model ({tn['dofs']} DOFs) at the nominal parameters, {name} loop: "
                   f"{v['verdict'].upper()} ({v['method']}{damp}). A proof at one parameter "
                   f"point, not over the box.")
    return out
