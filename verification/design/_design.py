"""Certificates of a design's closed loops on the full model (docs/conventions.md, "Certificates").

:func:`certify_design` builds, from a problem and a design (channels + gain),

- the **ideal** fractional loop ``D^(1/m) z = (A - B G* C_y) z`` of the expanded
  system on every FE mode (and, for a viscoelastic structure, the exact
  ``K_V D^b`` term), certified by :func:`verification.certify`;
- the **realised** loop (plant plus Oustaloup channel filters, an ordinary LTI
  system in modal coordinates), certified by :func:`verification.certify_lti`;
- optionally the **robust** evidence over the ``+-p %`` polytope of ``M``, ``K``
  and ``K_V`` (:func:`verification.certify_common`).

A structure with an exact modal plant gets, for a loop above
:data:`~verification.nyquist._nyquist_cert.NYQUIST_IDEAL_STATES` /
:data:`~verification.nyquist.NYQUIST_REALISED_STATES` states (or always with
``nyquist=True``), the modal Nyquist certificate instead
(:mod:`verification.nyquist`, routed by :mod:`verification.design._loop_route`): a proved
argument-principle count, no eigenvalues.

Unstable eigenvalues are mapped to physical poles ``s = lambda^m`` (ideal loop) or
``s = lambda`` (realised loop) and to the nearest open-loop FE mode.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

from fsf_opt._errors import InputError
from fsf_opt.fractional.design import Design, ideal_loop_matrix
from fsf_opt.model.problem import Problem

from .._certificate import Certificate, json_safe
from ._findings import (
    _finding,
    _names,
    _scaling_text,
    _sentence,
    _spillover_findings,
    _unique_upper,
    nearest_modes,
)
from ._loop_route import LoopRoute, ideal_size, realised_size

LOOPS = ("ideal", "realised", "both", "sampled")


@dataclass(frozen=True, kw_only=True)
class DesignCertificate:
    """The certificates of one design, with plain-language findings."""

    problem: str
    method: str
    loops: dict  # name -> Certificate
    unstable_modes: dict  # name -> list of mode dicts
    base_order: Fraction
    robust: Certificate | None = None
    montecarlo: dict | None = None
    findings: tuple[str, ...] = ()
    wall_s: float = 0.0
    meta: dict = field(default_factory=dict)
    damping: dict | None = None  # verification.design._damping.damping_report
    robust_box: dict | None = None  # verification.robust._robust_cert.robust_certificate

    @property
    def stable(self) -> bool:
        """Every certified loop passes the exact eigen test (and the robust one if asked)."""
        ok = all(c.stable for c in self.loops.values())
        if self.montecarlo is not None and self.montecarlo["n_stable"] < self.montecarlo["samples"]:
            return False
        return ok and (self.robust is None or self.robust.stable)

    @property
    def certified(self) -> bool:
        """Every requested loop carries a verified certificate."""
        ok = all(c.certified for c in self.loops.values())
        return ok and (self.robust is None or self.robust.verdict != "unstable")

    def loop_verdict(self, name: str) -> str:
        """The verdict of one loop with the damping floor: ``marginal`` where the loop is
        certified but some physical pole is damped below the floor."""
        c = self.loops[name]
        below = (self.damping or {}).get("loops", {}).get(name, {}).get("marginal")
        return "marginal" if c.verdict == "certified" and below else c.verdict

    @property
    def verdict(self) -> str:
        """``unstable`` (some loop resolvably unstable, or a Monte-Carlo sample),
        ``inconclusive`` (a loop the eigen test cannot decide, or no verified
        certificate), ``marginal`` (certified below the damping floor) or ``certified``."""
        if any(c.verdict == "unstable" for c in self.loops.values()):
            return "unstable"
        if not self.stable and all(c.verdict != "inconclusive" for c in self.loops.values()):
            return "unstable"
        if not self.certified:
            return "inconclusive"
        below = any(r["marginal"] for r in (self.damping or {}).get("loops", {}).values())
        return "marginal" if below else "certified"

    def to_dict(self) -> dict:
        """``certificate.json`` (docs/conventions.md keys at the top level)."""
        main = self.loops.get("ideal") or next(iter(self.loops.values()))
        modes = [dict(m, loop=name) for name, ms in self.unstable_modes.items() for m in ms]
        return json_safe(
            {
                "problem": self.problem,
                "method": self.method,
                "loop": "both" if len(self.loops) > 1 else next(iter(self.loops)),
                "verdict": self.verdict,
                "stable": self.stable,
                "certified": self.certified,
                "margin_rad": main.margin_rad,
                "distance_margin": main.distance_margin,
                "unstable_modes": modes,
                "base_order": str(self.base_order),
                "findings": list(self.findings),
                "loops": {name: _loop_dict(c) for name, c in self.loops.items()},
                "robust": None if self.robust is None else _loop_dict(self.robust),
                "montecarlo": self.montecarlo,
                "damping": self.damping,
                "robust_box": self.robust_box,
                "wall_s": self.wall_s,
                **self.meta,
            }
        )


def _loop_dict(c: Certificate) -> dict:
    d = c.to_dict()
    d.pop("eigenvalues", None)  # large; the pole map shows them
    return d


def certify_design(
    problem: Problem,
    design: Design,
    *,
    loop: str = "ideal",
    robust: float | None = None,
    samples: int = 200,
    seed: int = 0,
    scheduler: str | None = None,
    solver_options: dict | None = None,
    progress=None,
    sampled: dict | None = None,
    min_damping: float | None = None,
    robust_cpu: float = 60.0,
    nyquist: bool | None = None,
) -> DesignCertificate:
    """Certify the loops of ``design`` on ``problem`` (see module docstring).

    Parameters
    ----------
    loop
        ``"ideal"``, ``"realised"``, ``"both"`` or ``"sampled"`` (all three: ideal,
        realised and the sampled-data loop, :mod:`verification.sampled._rates`).
    sampled
        With ``loop="sampled"``: ``{"rate": Hz, "method", "memory", "delay"}``.
    robust
        Percentage ``p`` of the parameter polytope (``None``: nominal only), or
        ``"problem"``: the problem's ``[uncertainty]`` box.  Either way a proof over the
        box is attempted (:mod:`verification.robust._robust_cert`, within ``robust_cpu`` CPU s
        per loop); with a percentage the vertex certificate is added.
    min_damping
        The required damping ratio (default ``[uncertainty] min_damping``, else
        :data:`verification.design._damping.DEFAULT_MIN_DAMPING`); a stable loop below it is
        **marginal**.
    samples, seed, scheduler
        Monte-Carlo samples inside the polytope for the eigen evidence, run on Dask
        (:func:`verification.montecarlo.monte_carlo_robustness`).
    nyquist
        The modal Nyquist certificate (:mod:`verification.nyquist._nyquist_cert`) for the ideal and
        realised loops: ``None`` (default) uses it when the structure qualifies and the loop
        is larger than :data:`~verification.nyquist._nyquist_cert.NYQUIST_IDEAL_STATES` /
        :data:`~verification.nyquist.NYQUIST_REALISED_STATES` states, ``True`` forces
        it (``InputError`` if the structure does not qualify), ``False`` never uses it.

    Raises
    ------
    InputError
        Unknown loop, or a design that does not fit the problem (unknown DOF,
        wrong gain shape, order off the base grid).
    """
    if loop not in LOOPS:
        raise InputError(f"`--loop` must be one of {', '.join(LOOPS)}; got {loop!r}")
    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    loops: dict = {}
    unstable: dict = {}
    findings: list[str] = []
    m = ideal_size(problem, design)[1]
    floor = damping_floor(problem, min_damping)
    route = LoopRoute(problem, nyquist, floor)
    if loop == "sampled" and not (sampled or {}).get("rate"):
        raise InputError("`--rate` is required with `--loop sampled`")
    if loop == "sampled":
        from fsf_opt.realised.discrete import check_rate

        check_rate(sampled["rate"])
    kinds = [k for k in ("ideal", "realised") if loop in (k, "both", "sampled")]
    for kind in kinds:
        loops[kind], unstable[kind], text = _loop_part(problem, design, kind, route, m,
                                                       solver_options, say)
        findings.append(text)
    meta: dict = {}
    if loop == "sampled":
        from ..sampled import sampled_part

        say(f"sampled-data loop at {sampled['rate']:g} Hz, with a rate sweep")
        opts = {k: sampled[k] for k in ("method", "memory", "delay") if k in sampled}
        cert, unstable["sampled"], text, meta["sampled"] = sampled_part(
            problem, design, sampled["rate"], nearest=nearest_modes, scheduler=scheduler,
            solver_options=solver_options, **opts)
        loops["sampled"] = cert
        findings.append(text)
        meta["loop"] = "sampled"
    findings += _spillover_findings(design, unstable)
    from ._damping import damping_report, marginal_text

    damping = damping_report(problem, design, loops, floor, m)
    findings += marginal_text(damping)
    box = _robust_box_part(problem, design, robust, loop, floor, robust_cpu, samples, seed, say,
                           scheduler)
    if box is not None:
        findings += box[1]
    rob = mc = None
    if robust is not None and robust != "problem":
        rob, mc, texts = _vertex_part(problem, design, robust, m, samples, seed, scheduler,
                                      solver_options, say)
        findings += texts
    return DesignCertificate(
        problem=design.problem,
        method=design.method,
        loops=loops,
        unstable_modes=unstable,
        base_order=Fraction(1, m),
        robust=rob,
        montecarlo=mc,
        findings=tuple(findings),
        wall_s=time.perf_counter() - t0,
        meta={"channels": [c.to_dict() for c in design.channels], **meta},
        damping=damping,
        robust_box=None if box is None else box[0],
    )


def _loop_part(problem, design, kind, route, m, solver_options, say) -> tuple:
    """``(certificate, unstable modes, finding)`` of the ideal or realised loop, by the
    modal Nyquist count or the dense certificate (:class:`~._loop_route.LoopRoute`)."""
    if kind == "ideal":
        n = ideal_size(problem, design)[0]
        say(f"ideal loop: {n} states, order 1/{m}")
    else:
        n = realised_size(problem, design)
    if route.modal(kind, n):
        return route.part(design, kind, n, m, say)
    if kind == "ideal":
        return _ideal_part(problem, ideal_loop_matrix(problem, design)[0], m, solver_options)
    return _realised_part(problem, design, solver_options, say)


def _ideal_part(problem, A_ideal, m, solver_options) -> tuple:
    """``(certificate, unstable modes, finding)`` of the ideal loop."""
    from .._certify import certify

    cert = certify(A_ideal, 1.0 / m, loop="ideal", solver_options=solver_options)
    modes = nearest_modes(problem, _unique_upper(cert.unstable_eigenvalues**m))
    return cert, modes, _finding("ideal", cert, modes, A_ideal.shape[0], m)


def _realised_part(problem, design, solver_options, say) -> tuple:
    """``(certificate, unstable modes, finding)`` of the realised loop."""
    from fsf_opt.realised.evaluate import realised_loop

    from ..lti import certify_lti

    A_cl = realised_loop(problem, design.channels).closed(design.gain)
    rolloff = getattr(problem, "rolloff", None)
    say(f"realised loop: {A_cl.shape[0]} states (band {problem.band}, "
        f"{problem.sections} sections{'' if rolloff is None else ', ' + rolloff.describe()})")
    cert = certify_lti(A_cl, loop="realised", solver_options=solver_options)
    modes = nearest_modes(problem, _unique_upper(cert.unstable_eigenvalues))
    return cert, modes, _finding("realised", cert, modes, A_cl.shape[0], 1, band=problem.band,
                                 sections=problem.sections, rolloff=rolloff)


def _vertex_part(problem, design, robust, m, samples, seed, scheduler, solver_options,
                 say) -> tuple:
    """The older ``--robust PCT`` evidence: a common LMI over the polytope vertices and
    Monte-Carlo eigen tests; ``(certificate, Monte-Carlo dict, findings)``."""
    from fsf_opt.model.perturb import polytope_vertices, scaled_problem

    from .._robust import certify_common
    from ._montecarlo import monte_carlo_robustness

    verts = polytope_vertices(problem, robust)
    say(f"robustness: {len(verts)} vertices, {samples} Monte-Carlo samples, +-{robust:g} %")
    mats = [ideal_loop_matrix(scaled_problem(problem, v), design)[0] for v in verts]
    rob = certify_common(mats, 1.0 / m, n_samples=20, seed=seed, loop="robust-ideal",
                         solver_options=solver_options)
    names = ", ".join(_names(problem))
    why = f" {_sentence(rob.reason)}" if rob.verdict == "inconclusive" else ""
    texts = [
        f"Robustness, vertices (+-{robust:g} % on {names}): {rob.verdict}. "
        f"{_sentence(rob.details.get('evidence', rob.reason))}{why} A common certificate "
        "covers the convex hull of the vertex matrices, which approximates (does not "
        "contain exactly) every scaling inside the box."]
    mc = monte_carlo_robustness(problem, design, robust, samples=samples, seed=seed,
                                scheduler=scheduler).to_dict()
    texts.append(
        f"Robustness, Monte-Carlo: {mc['n_stable']} of {mc['samples']} random scalings "
        f"(seed {seed}) pass the exact eigen test; worst angular margin "
        f"{mc['worst_margin_rad']:.3g} rad at {_scaling_text(mc['worst_scaling'])}. "
        "This is sampled evidence, not a certificate.")
    return rob, mc, texts


def damping_floor(problem: Problem, min_damping: float | None) -> float:
    """The damping floor: ``--min-damping``, ``[uncertainty] min_damping`` or the default."""
    from ._damping import DEFAULT_MIN_DAMPING

    if min_damping is not None:
        if not 0 <= float(min_damping) < 1:
            raise InputError(f"`--min-damping` must be a damping ratio in [0, 1); got "
                             f"{min_damping!r}")
        return float(min_damping)
    unc = problem.uncertainty
    return DEFAULT_MIN_DAMPING if unc is None or unc.min_damping is None else unc.min_damping


def _robust_box_part(problem, design, robust, loop, floor, cpu, samples, seed, say,
                     scheduler=None):
    """``(robust_certificate dict, findings)`` or ``None``."""
    if robust is None:
        return None
    from fsf_opt.model.uncertainty import scaling_box

    from ..robust import robust_certificate, robust_findings

    if robust == "problem":
        unc = problem.uncertainty
        if unc is None or not unc.parameters:
            raise InputError(f"`--robust` without a percentage needs an [uncertainty] box in "
                             f"problem {problem.name!r}; give `--robust PCT` instead")
    else:
        from fsf_opt.model.perturb import polytope_vertices

        polytope_vertices(problem, robust)  # validates PCT
        unc = scaling_box(problem.structure, robust)
    rob = robust_certificate(problem, design, unc, "both" if loop == "sampled" else loop,
                             floor=floor, max_cpu=cpu, samples=samples if robust == "problem"
                             else 0, seed=seed, truth=robust == "problem", progress=say,
                             scheduler=scheduler)
    findings = robust_findings(rob)
    if robust == "problem":
        from ._truth_nominal import truth_nominal, truth_nominal_findings

        say("truth model at the nominal parameters")
        tn = truth_nominal(problem, design, loop, floor, certify=certify_design)
        if tn is not None:
            rob["truth_nominal"] = tn
            findings += truth_nominal_findings(tn)
    return rob, findings


