"""``--method nlp --robust``: the scenario / cutting-plane robust design.

The NLP minimises the **nominal** index ``J`` of the realised loop (or, with
``objective="mean"``, the mean of ``J`` over the box scenarios:
:class:`fsf_opt.optimise.scenarios.ScenarioMean`) subject to the damping floor on a
growing set of *scenarios* (:mod:`fsf_opt.optimise.scenarios`):

1. the nominal design (:func:`fsf_opt.optimise.design_search.optimise_design`) chooses
   the sensor DOFs and gives the start ``F0``;
2. the initial scenarios are the nominal point, the box vertices (``2^K <=``
   :data:`MAX_VERTICES`; otherwise a seeded subset of ``MAX_VERTICES`` of them) and the
   point with every parameter nominal but the damping ratio at its low end;
3. the polish (:func:`fsf_opt.optimise.nlp.design_output_feedback` with the scenario
   constraint, warm-started from the previous gain) is solved; the floor of the NLP is
   ``(1 + slack)`` times the required one (``slack = FLOOR_SLACK`` at first), so that
   the design clears the floor the certificate checks;
4. the **certificate callable** (passed in by the command layer, which may use
   :mod:`verification`; this module does not) returns a verdict and the parameter
   points (and truth model) where the floor is missed; those become scenarios and
   step 3 is repeated; a verdict short of ``robust`` without a new point raises the
   slack 3x (up to :data:`MAX_SLACK`: a wider margin is easier to prove); the loop
   ends when the certificate says ``robust``, the slack is exhausted or the budget of
   rounds runs out.

The price of robustness, ``J/J_lqr`` of the robust design against the nominal one, is
recorded in ``info["robust"]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from fsf_opt._errors import InputError, SolverError
from fsf_opt.fractional.design import Design
from fsf_opt.model.uncertainty import Uncertainty
from fsf_opt.optimise.scenarios import ScenarioConstraint, ScenarioMean, scenario_loops

__all__ = ["FLOOR_SLACK", "MAX_VERTICES", "OBJECTIVES", "Scenario", "robust_optimise"]

#: What the robust NLP minimises: the nominal ``J`` or its mean over the box scenarios.
OBJECTIVES = ("nominal", "mean")

#: Relative slack on the damping floor in the NLP (the design aims at ``1.1 zeta``).
FLOOR_SLACK = 0.1
#: Largest slack: an inconclusive proof without a new point raises the slack 3x up to it.
MAX_SLACK = 0.3
#: At most this many box vertices are initial scenarios.
MAX_VERTICES = 8
ROBUST_IPOPT = {"tol": 1e-8, "acceptable_tol": 1e-3, "acceptable_iter": 5,
                "acceptable_obj_change_tol": 1e-6, "max_iter": 300}


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One scenario: a parameter point ``q`` of the box (``None``: truth model) and the
    problem there, with its channels (truth: the mapped DOF labels)."""

    name: str
    kind: str  # nominal, vertex, damping, worst, truth
    q: np.ndarray | None
    problem: object
    channels: tuple

    def to_dict(self) -> dict:
        """JSON record (name, kind, point)."""
        return {"name": self.name, "kind": self.kind,
                "q": None if self.q is None else [float(x) for x in self.q]}


def point_name(unc: Uncertainty, q: np.ndarray) -> str:
    """``"EI = 0.9, rhoA = 1.1"`` (parameters away from nominal only)."""
    parts = [f"{p.name} = {x:.4g}" for p, x in zip(unc.parameters, q, strict=True)
             if abs(x - p.nominal) > 1e-12]
    return ", ".join(parts) or "nominal"


def at_point(problem, unc: Uncertainty, channels, q, kind: str) -> Scenario:
    """The scenario of ``problem`` at the box point ``q``."""
    q = np.clip(np.asarray(q, dtype=float), *unc.box())
    return Scenario(name=point_name(unc, q), kind=kind, q=q,
                    problem=unc.problem_at(problem, q), channels=tuple(channels))


def initial_scenarios(problem, unc: Uncertainty, channels, *, seed: int = 0) -> list[Scenario]:
    """Nominal point, vertices (all, or a seeded subset) and the low-damping point."""
    lo, hi = unc.box()
    K = lo.size
    out = [at_point(problem, unc, channels, unc.nominal(), "nominal")]
    if K == 0:
        return out
    corners = np.array(np.meshgrid(*[(0, 1)] * K, indexing="ij")).reshape(K, -1).T
    if corners.shape[0] > MAX_VERTICES:
        rng = np.random.default_rng(seed)
        corners = corners[rng.choice(corners.shape[0], MAX_VERTICES, replace=False)]
    out += [at_point(problem, unc, channels, lo + c * (hi - lo), "vertex") for c in corners]
    names = unc.names
    if "damping_ratio" in names:
        q = unc.nominal()
        q[names.index("damping_ratio")] = lo[names.index("damping_ratio")]
        out.append(at_point(problem, unc, channels, q, "damping"))
    return out


def scenario_constraint(scenarios: list[Scenario], floor: float, loop: str
                        ) -> ScenarioConstraint:
    """The :class:`ScenarioConstraint` of every scenario's loops at ``floor``."""
    loops = []
    for s in scenarios:
        loops += scenario_loops(s.problem, s.channels, floor, loop=loop, name=s.name)
    return ScenarioConstraint(loops)


def feasible_start(F: np.ndarray, con: ScenarioConstraint) -> np.ndarray:
    """``alpha F`` for the largest ``alpha`` in ``1, 0.8, ..., 0`` that meets every scenario
    (an interior start for IPOPT; ``0``: the open loop, which meets the floor whenever the
    inherent damping does), else ``F``."""
    for alpha in (1.0, 0.8, 0.6, 0.4, 0.2, 0.1, 0.0):
        if np.all(con(alpha * F)[0] > 0):
            return alpha * F
    return F


def solve_scenarios(problem, channels, F0: np.ndarray, con: ScenarioConstraint, *,
                    min_decay: float, say=None, mean: ScenarioMean | None = None):
    """The nominal-``J`` polish under ``con`` (plus ``mean``, the other scenarios' ``J``,
    for the mean objective), warm-started at ``F0`` (an IPOPT result)."""
    from fsf_opt.optimise.nlp import design_output_feedback
    from fsf_opt.optimise.selection import balanced_loop

    loop = balanced_loop(problem, channels)
    last = [0.0]

    def report(it, J):
        if say is not None and time.perf_counter() - last[0] >= 1.0:
            last[0] = time.perf_counter()
            say(f"nlp robust: iteration {it}, J = {J:.6g}")
    return design_output_feedback(
        loop.A, loop.B, loop.C, **loop.kwargs(), F0=F0, min_decay=min_decay,
        constraint=con, solver_options=ROBUST_IPOPT, progress=report,
        raise_on_failure=False, max_homotopy_steps=8, penalty=mean)


def robust_optimise(problem, unc: Uncertainty, nominal: Design, *, floor: float,
                    certificate: Callable[[Design, list], dict], loop: str = "both",
                    max_rounds: int = 6, min_decay: float = 0.0, seed: int = 0,
                    objective: str = "nominal", progress=None) -> Design:
    """The robust design (module docstring) from the nominal NLP design ``nominal``.

    Parameters
    ----------
    unc
        The parameter box (the problem's ``[uncertainty]`` or a ``--robust PCT`` box).
    floor
        The required damping ratio of every physical pole.
    certificate
        ``certificate(design, scenarios) -> {"verdict": str, "points": [q, ...],
        "truth_points": [q, ...], ...}``: the verdict of the robust certificate, the box
        points where the floor is missed (new scenarios) and the points of the truth
        model's box where it is missed (``None``: the nominal truth model).
    loop
        The loops constrained at every scenario: ``ideal``, ``realised`` or ``both``.
    objective
        ``"nominal"`` (the nominal ``J``) or ``"mean"`` (the mean of ``J`` over the
        nominal point and the box scenarios of each round).

    Raises
    ------
    SolverError
        IPOPT finds no gain meeting the floor on the scenarios.
    """
    from fsf_opt.realised.evaluate import lqr_bound

    if objective not in OBJECTIVES:
        raise InputError(f"`--objective` must be one of {', '.join(OBJECTIVES)}; got "
                         f"{objective!r}")
    say = progress or (lambda _msg: None)
    t0, c0 = time.perf_counter(), time.process_time()
    J_lqr = lqr_bound(problem)
    chans = tuple(nominal.channels)
    scen = initial_scenarios(problem, unc, chans, seed=seed)
    F = np.array(nominal.gain, dtype=float)
    rounds: list[dict] = []
    verdict: dict = {"verdict": "not run"}
    slack = FLOOR_SLACK
    zeta = floor * (1.0 + slack)
    for r in range(max_rounds):
        say(f"nlp robust: round {r + 1}, {len(scen)} scenarios, floor {zeta:.3g}")
        con = scenario_constraint(scen, zeta, loop)
        mean = ScenarioMean(scen) if objective == "mean" else None
        if r == 0 and mean is None and np.all(con(F)[0] >= 0):  # the nominal optimum
            res = _Kept(F=F, J=float(nominal.objective.get("J", nominal.info.get("J"))))
        else:                                                   # meets every scenario
            res = solve_scenarios(problem, chans, feasible_start(F, con), con,
                                  min_decay=min_decay, say=say, mean=mean)
        if not res.success and rounds:  # keep the last design that met its scenarios
            rounds[-1]["next_round_failed"] = f"IPOPT {res.status}: {res.message}"[:300]
            break
        if not res.success:
            err = SolverError(f"nlp robust, round {r + 1}: no gain meets the damping floor "
                              f"{zeta:.3g} on {len(scen)} scenarios (IPOPT {res.status}: "
                              f"{res.message})")
            err.result = res  # type: ignore[attr-defined]
            raise err
        F = np.array(res.F)
        design = _design(nominal, F, chans)
        verdict = certificate(design, scen)
        worst = min(con.margins(F), key=lambda x: x[1])
        rounds.append({"round": r + 1, "scenarios": len(scen), "design_floor": zeta,
                       "J": float(res.J),
                       "ratio": float(res.J / J_lqr), "status": res.status,
                       **_mean_of(mean, F, float(res.J)),
                       "iterations": int(res.iterations), "wall_s": float(res.wall_s),
                       "worst_scenario": worst[0], "worst_scenario_margin_rad": worst[1],
                       "verdict": verdict["verdict"],
                       "new_points": [list(map(float, q)) for q in verdict.get("points", [])],
                       "truth_points": len(verdict.get("truth_points", []))})
        new = _new_scenarios(problem, unc, chans, scen, verdict)
        if verdict["verdict"] == "robust":
            break
        if not new:  # nothing to cut: give the proof room, once per factor
            if slack >= MAX_SLACK:
                break
            slack = min(3 * slack, MAX_SLACK)
            zeta = floor * (1.0 + slack)
        scen += new
    design = _finish(problem, nominal, design, unc, scen, rounds, verdict, floor, J_lqr,
                     time.perf_counter() - t0, time.process_time() - c0)
    design.info["robust"]["objective"] = objective
    if objective == "mean":   # the nominal design's mean over the same scenarios, beside
        last = ScenarioMean(scen)
        design.info["robust"]["mean"] = {
            "robust_J_mean": _mean_of(last, F, rounds[-1]["J"])["J_mean"],
            "nominal_J_mean": _mean_of(last, np.asarray(nominal.gain, float),
                                       float(nominal.objective.get("J", np.nan)))["J_mean"],
            "scenarios": last.count + 1}
    return design


def _mean_of(mean: ScenarioMean | None, F: np.ndarray, J0: float) -> dict:
    """``{"J_mean": (J_0 + sum_s J_s) / (S + 1)}`` for the mean objective, else ``{}``."""
    if mean is None:
        return {}
    return {"J_mean": float((J0 + sum(mean.values(F))) / (mean.count + 1))}


@dataclass(frozen=True)
class _Kept:
    """The nominal gain kept (it meets every initial scenario): a solve of 0 iterations."""

    F: np.ndarray
    J: float
    success: bool = True
    status: str = "nominal gain meets every scenario"
    iterations: int = 0
    wall_s: float = 0.0
    message: str = ""


def _design(nominal: Design, F: np.ndarray, chans) -> Design:
    return replace(nominal, method="nlp-robust", gain=np.array(F), channels=chans,
                   objective={})


def _new_scenarios(problem, unc, chans, scen, verdict) -> list[Scenario]:
    have = [s.q for s in scen if s.q is not None]
    out = []
    for q in verdict.get("points", []):
        q = np.asarray(q, dtype=float)
        if not any(np.allclose(q, h, rtol=0, atol=1e-9) for h in have):
            out.append(at_point(problem, unc, chans, q, "worst"))
            have.append(q)
    names = {s.name for s in scen}
    for q in verdict.get("truth_points", []):
        t = truth_scenario(problem, chans, q)
        if t.name not in names:
            out.append(t)
            names.add(t.name)
    return out


def truth_scenario(problem, chans, q=None) -> Scenario:
    """The truth model (same band and sections as ``problem``) as a scenario, at its own
    box point ``q`` (``None``: nominal)."""
    from fsf_opt.fractional.expanded import Channel
    from fsf_opt.model.truth import truth_problem

    tp, labels = truth_problem(problem)
    tp = replace(tp, band=problem.band, sections=problem.sections)
    mapped = tuple(Channel(labels.get(c.dof, c.dof), c.order) for c in chans)
    name = "truth model"
    if q is not None and tp.uncertainty is not None:
        q = np.clip(np.asarray(q, dtype=float), *tp.uncertainty.box())
        name += f" at {point_name(tp.uncertainty, q)}"
        tp = tp.uncertainty.problem_at(tp, q)
    return Scenario(name=name, kind="truth", q=None, problem=tp, channels=mapped)


def _finish(problem, nominal, design, unc, scen, rounds, verdict, floor, J_lqr, wall, cpu
            ) -> Design:
    nom_ratio = float(nominal.info.get("ratio", nominal.objective.get("ratio", np.nan)))
    rob_ratio = rounds[-1]["ratio"]
    info = dict(nominal.info)
    info["ratio"] = rob_ratio
    info["J"] = rounds[-1]["J"]
    info["robust"] = {
        "box": {p.name: [p.low, p.high] for p in unc.parameters},
        "floor": floor, "design_floor": rounds[-1]["design_floor"],
        "price": {"nominal_ratio": nom_ratio, "robust_ratio": rob_ratio,
                  "J_lqr": J_lqr, "increase": rob_ratio / nom_ratio - 1.0},
        "nominal_gain": np.asarray(nominal.gain).tolist(),
        "scenarios": [s.to_dict() for s in scen], "rounds": rounds,
        "certificate": verdict, "verdict": verdict.get("verdict"),
        "wall_s": wall, "cpu_s": cpu,
    }
    solver = dict(nominal.solver)
    solver["iterations"] = int(solver.get("iterations", 0)) + sum(r["iterations"]
                                                                   for r in rounds)
    solver["status"] = rounds[-1]["status"]
    return replace(design, info=info, solver=solver, base_order=Fraction(design.base_order))

