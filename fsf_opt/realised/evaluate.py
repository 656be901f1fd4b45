"""Closed-loop performance of a design on the realised loop (docs/conventions.md).

``J = E int (x'Qx + u'Ru) dt`` with ``x(0) ~ (0, X0)``, evaluated on the realised
loop (plant plus Oustaloup channel filters, filters at rest at ``t = 0``) by a
Lyapunov equation; ``J_lqr = trace(S X0)`` is the full-state LQR bound on the same
realised plant, so ``J / J_lqr >= 1`` for every design.
"""

from __future__ import annotations

import numpy as np

from fsf_opt._errors import SolverError
from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem
from fsf_opt.realised.context import RealisedLoop, context

__all__ = ["RealisedLoop", "loop_lqr", "lqr_bound", "lqr_bound_error", "lqr_plant",
           "lqr_value", "objective", "realised_loop"]


def realised_loop(problem: Problem, channels) -> RealisedLoop:
    """The realised plant augmented with the filters of ``channels``: the loop of the
    problem's :func:`~fsf_opt.realised.context.context` (built once per channel set)."""
    return context(problem).loop(channels)


def lqr_plant(problem: Problem):
    """Full-state LQR (:class:`~fsf_opt.realised.performance.LqrCost`) of the realised plant.

    The CARE is solved once per problem object, by its
    :func:`~fsf_opt.realised.context.context` (:func:`~fsf_opt.realised.context.solve_plant_lqr`,
    which also keeps large solutions across runs), and every NLP on a realised loop of that
    problem reuses it (:func:`loop_lqr`); its error bound is :func:`lqr_bound_error`.
    """
    return context(problem).lqr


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
    ctx = context(problem)
    cost = ctx.index(design.channels, design.gain)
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
        "n_states": int(ctx.loop(design.channels).A.shape[0]),
        "lyap_cond": float(cost.lyap_cond),
        "band": list(problem.band),
        "sections": problem.sections,
        "X0": problem.X0_spec if isinstance(problem.X0_spec, str) else dict(problem.X0_spec),
    }
    if getattr(problem, "rolloff", None) is not None:  # part of the controller (docs)
        out["rolloff"] = problem.rolloff.to_json()
    return out
