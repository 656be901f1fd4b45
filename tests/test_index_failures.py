"""The index is a number only when it is accurate (issue 8): failures are raised."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fsf_opt.realised.evaluate as evaluate
from fsf_opt._errors import SolverError
from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import load_problem
from fsf_opt.realised.performance import STABILITY_RTOL, closed_loop_cost


def _slow_mode_with_fast_filters(pole: float) -> np.ndarray:
    """A lightly damped mode (Re = -1e-3, |l| = 1) driving a cascade of fast poles."""
    A = np.zeros((5, 5))
    A[:2, :2] = [[-1e-3, 1.0], [-1.0, -1e-3]]
    for k, p in enumerate(np.geomspace(pole / 1e3, pole, 3)):
        A[2 + k, 2 + k] = -p
        A[2 + k, 0 if k == 0 else 1 + k] = p
    return A


@pytest.mark.parametrize("pole", [1e4, 1e8, 1e10])
def test_fast_filter_poles_do_not_make_a_stable_loop_unstable(pole):
    """The old rho-relative margin (-1e-10 * rho) called these loops unstable at 1e8."""
    A = _slow_mode_with_fast_filters(pole)
    res = closed_loop_cost(A, np.ones((5, 1)), np.ones((1, 5)), [[0.0]], np.eye(5), 1.0,
                           np.eye(5))
    assert res.stable and res.max_real_eig == pytest.approx(-1e-3, rel=1e-6)
    assert res.margin > STABILITY_RTOL
    assert res.J > 0 and res.J_error <= 1e-6 * res.J


def test_unmeetable_tolerance_is_a_solver_error():
    A = _slow_mode_with_fast_filters(1e6)
    with pytest.raises(SolverError, match="accurate only to"):
        closed_loop_cost(A, np.ones((5, 1)), np.ones((1, 5)), [[0.0]], np.eye(5), 1.0,
                         np.eye(5), index_rtol=1e-30)


def test_index_below_lqr_bound_is_a_solver_error(monkeypatch):
    design = Design.read(Path(__file__).parent / "data" / "abe_nlp")
    problem = load_problem(design.problem)
    J_true = evaluate.objective(problem, design)["J"]
    monkeypatch.setattr(evaluate, "lqr_bound", lambda p: 10 * J_true)
    with pytest.raises(SolverError, match="below J_lqr"):
        evaluate.objective(problem, design)
