"""Closed-loop performance of a design on the realised loop (docs/conventions.md).

``J = E int (x'Qx + u'Ru) dt`` with ``x(0) ~ (0, X0)``, evaluated on the realised
loop (plant plus Oustaloup channel filters, filters at rest at ``t = 0``) by a
Lyapunov equation; ``J_lqr = trace(S X0)`` is the full-state LQR bound on the same
realised plant, so ``J / J_lqr >= 1`` for every design.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt._errors import SolverError
from fsf_opt._memo import PerProblem
from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem, initial_covariance
from fsf_opt.realised.plant import Plant, realised_plant


@dataclass(frozen=True, kw_only=True)
class RealisedLoop:
    """Augmented plant ``[x; xf]`` with output ``y`` (one row per channel)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    X0: np.ndarray
    R: np.ndarray
    plant: Plant

    def closed(self, gain: np.ndarray) -> np.ndarray:
        """``A - B G* C`` for ``u = -G* y``."""
        return self.A - self.B @ gain @ self.C


def realised_loop(problem: Problem, channels) -> RealisedLoop:
    """The realised plant augmented with the filters of ``channels``."""
    from fsf_opt.realised.realisation import realise_channels

    plant = realised_plant(problem)
    Cd, Cv = plant.measurement_rows(problem, channels)
    aug = realise_channels(plant.A, plant.B, Cd, Cv, [float(c.order) for c in channels],
                           band=problem.band, sections=problem.sections,
                           rolloff=getattr(problem, "rolloff", None))
    Q = plant.weight(problem.Q)
    X0 = plant.covariance(initial_covariance(problem))
    return RealisedLoop(A=np.array(aug.A), B=np.array(aug.B), C=np.array(aug.C),
                        Q=aug.embed(Q, "Q"), X0=aug.embed(X0, "X0"), R=problem.R, plant=plant)


#: Problems whose LQR solution is kept (``S`` is dense, ``n x n``).
_LQR_CACHE = PerProblem(8)


def lqr_plant(problem: Problem):
    """Full-state LQR (:class:`~fsf_opt.realised.performance.LqrCost`) of the realised plant.

    Cached per problem object: the CARE is solved once per problem, and every NLP on
    a realised loop of that problem reuses it (:func:`loop_lqr`); its error bound is
    :func:`lqr_bound_error`.  From :data:`~fsf_opt.realised.lqr_store.STORE_STATES`
    modal plant states on, the solution is also kept across runs by
    :mod:`fsf_opt.realised.lqr_store` (named by a digest of the model as read,
    :func:`~fsf_opt.realised.lqr_store.problem_key`), and a stored one is used only
    after its check (:func:`~fsf_opt.realised.lqr_store.check`) has recomputed ``J_lqr``
    and its bound from it.
    """
    from fsf_opt.realised import lqr_store

    hit = _LQR_CACHE.get(problem)
    if hit is not None:
        return hit
    plant = realised_plant(problem)
    Q, X0 = plant.weight(problem.Q), plant.covariance(initial_covariance(problem))
    key = None
    # modal states (a disturbance index: the key includes the load)
    if 2 * problem.structure.n_dof >= lqr_store.STORE_STATES:
        key = lqr_store.problem_key(problem)
        cost = lqr_store.lookup(key, plant.A, plant.B, Q, problem.R, X0)
        if cost is not None:
            return _LQR_CACHE.put(problem, cost)
    cost = _solve_lqr(plant, Q, problem.R, X0)
    if key is not None:
        lqr_store.remember(key, cost, meta={"problem": problem.name, "states": plant.n})
    return _LQR_CACHE.put(problem, cost)


def _solve_lqr(plant: Plant, Q, R, X0):
    """The modal bracket (:func:`_modal_lqr`) where it applies, else the full CARE."""
    from fsf_opt.realised.lqr_cost import lqr_cost
    from fsf_opt.thesis.lqr import newton_start

    cost = _modal_lqr(plant, Q, R, X0)
    if cost is None:
        cost = lqr_cost(plant.A, plant.B, Q, R, X0,
                        G0=newton_start(plant.A, plant.B, plant.N, Q=Q, R=R))
    return cost


def _modal_lqr(plant: Plant, Q, R, X0):
    """From :data:`~fsf_opt.realised.lqr_modal.MODAL_LQR_STATES` plant states on (no
    viscoelastic states): the rigorous bracket of :mod:`fsf_opt.realised.lqr_modal`, as an
    ``LqrCost`` with ``J`` its lower end and ``J_error`` its width; ``None`` when it does
    not apply (then the full CARE is solved)."""
    from fsf_opt.realised.lqr_cost import LqrCost
    from fsf_opt.realised.lqr_modal import MODAL_LQR_STATES, modal_lqr_bracket

    if plant.n < MODAL_LQR_STATES or plant.n_visco or plant.n_shaping:
        return None
    try:
        b = modal_lqr_bracket(plant.A, plant.B, Q, np.atleast_2d(R), X0, plant.N)
    except ValueError:
        return None
    K = np.linalg.solve(np.atleast_2d(R), plant.B.T @ b["S"])
    return LqrCost(J=b["J_low"], S=b["S"], K=K, max_real_eig=np.nan,
                   residual=b["rounds"][-1]["mu_lo"], J_error=b["J_up"] - b["J_low"],
                   bracket={k: v for k, v in b.items() if k != "S"})


def lqr_value(problem: Problem) -> tuple[float, float]:
    """``(J_lqr, J_lqr_error)`` of :func:`lqr_plant`."""
    cost = lqr_plant(problem)
    return float(cost.J), float(cost.J_error)


def lqr_bound(problem: Problem) -> float:
    """``J_lqr = trace(S X0)`` of full-state LQR on the realised plant (:func:`lqr_value`)."""
    return lqr_value(problem)[0]


def lqr_bound_error(problem: Problem) -> float:
    """Computed bound on the error of :func:`lqr_bound` (``LqrCost.J_error``)."""
    return lqr_value(problem)[1]


def loop_lqr(plant_lqr, n: int, scale: np.ndarray | None = None):
    """The LQR solution of a realised loop ``[x; xf]`` from that of its plant.

    The filter states are driven by the plant, carry no weight and start at rest, so
    the stabilising CARE solution of the loop is ``blkdiag(S, 0)`` and its gain
    ``[K, 0]`` (the residual is ``blkdiag(CARE(S), 0)`` and ``A - B K`` is block
    triangular with the stable filters on the diagonal).  ``scale`` is the diagonal
    similarity ``x = diag(scale) x_bal`` of a balanced loop.

    Returns
    -------
    LqrCost
        In the coordinates of the (balanced) loop; same ``J``.
    """
    from fsf_opt.realised.lqr_cost import LqrCost

    n_p = plant_lqr.S.shape[0]
    S = np.zeros((n, n))
    S[:n_p, :n_p] = plant_lqr.S
    K = np.zeros((plant_lqr.K.shape[0], n))
    K[:, :n_p] = plant_lqr.K
    if scale is not None:
        S = S * scale[:, None] * scale[None, :]
        K = K * scale[None, :]
    return LqrCost(J=plant_lqr.J, S=S, K=K, max_real_eig=plant_lqr.max_real_eig,
                   residual=plant_lqr.residual, J_error=plant_lqr.J_error,
                   bracket=plant_lqr.bracket)


def objective(problem: Problem, design: Design) -> dict:
    """``{"J", "J_error", "J_lqr", "J_lqr_error", "ratio", "stable", "max_real_eig",
    "n_states", ...}``; ``J_error``, ``J_lqr_error`` are computed error bounds.

    Raises
    ------
    SolverError
        An index could not be computed to its tolerance, or ``J`` came out below
        ``J_lqr`` beyond the combined bounds (never returned as a number).
    """
    from fsf_opt.realised.performance import closed_loop_cost

    loop = realised_loop(problem, design.channels)
    cost = closed_loop_cost(loop.A, loop.B, loop.C, design.gain, loop.Q, loop.R, loop.X0,
                            remember=True)
    J_lqr, J_lqr_error = lqr_bound(problem), lqr_bound_error(problem)
    if cost.stable and cost.J + cost.J_error < J_lqr - J_lqr_error:
        raise SolverError(f"J = {cost.J:.10g} +- {cost.J_error:.1e} is below J_lqr = "
                          f"{J_lqr:.10g} +- {J_lqr_error:.1e}: an index solve failed")
    out = {
        "J": float(cost.J),
        "J_error": float(cost.J_error),
        "J_lqr": J_lqr,
        "J_lqr_error": J_lqr_error,
        "ratio": float(cost.J / J_lqr),
        "stable": bool(cost.stable),
        "max_real_eig": float(cost.max_real_eig),
        "n_states": int(loop.A.shape[0]),
        "lyap_cond": float(cost.lyap_cond),
        "band": list(problem.band),
        "sections": problem.sections,
        "X0": problem.X0_spec if isinstance(problem.X0_spec, str) else dict(problem.X0_spec),
    }
    if getattr(problem, "rolloff", None) is not None:  # part of the controller (docs)
        out["rolloff"] = problem.rolloff.to_json()
    return out
