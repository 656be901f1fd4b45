"""Accuracy of the index ``J`` and of ``J_lqr`` against an extended-precision reference
(issue 8, item 1).

The reference solves the balanced Lyapunov equation by iterative refinement with
residuals in 256-bit ball arithmetic (python-flint ``arb_mat``; the float64 Schur
solve serves only as the approximate inverse), until the residual is ``1e-40`` of
the weight: about 30 correct digits, with no error formula shared with
:mod:`fsf_opt.realised.lyapunov`.  ``J_lqr`` is referenced by two Newton-Kleinman steps
from the computed gain (``J(K) - J_lqr`` is quadratic in the gain error).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import flint  # python-flint (test extra): the 256-bit reference must run, never skip
import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import initial_covariance, load_problem
from fsf_opt.realised import lyapunov
from fsf_opt.realised.evaluate import lqr_bound, lqr_bound_error, objective, realised_loop
from fsf_opt.realised.lqr_cost import lqr_cost
from fsf_opt.realised.performance import closed_loop_cost
from fsf_opt.realised.plant import realised_plant
from fsf_opt.thesis.baseline import transform_baseline

DATA = Path(__file__).parent / "data"


def _arb(M: np.ndarray):
    return flint.arb_mat(M.tolist())


def _mid(M) -> np.ndarray:
    return np.array([[float(M[i, j].mid()) for j in range(M.ncols())]
                     for i in range(M.nrows())])


def reference_index(Acl: np.ndarray, W: np.ndarray, X0: np.ndarray, *, prec: int = 256,
                    iters: int = 20) -> tuple[float, np.ndarray]:
    """``trace(P X0)``, ``Acl'P + P Acl + W = 0``, to ~30 digits, and ``P`` (float64)."""
    flint.ctx.prec = prec
    fac = lyapunov.schur_factor(Acl)
    Wb = fac.to_balanced(W, weight=True)
    Xb = fac.to_balanced(X0, weight=False)
    A, Wm, Xm = _arb(fac.A), _arb(Wb), _arb(Xb)
    At = A.transpose()
    n = Acl.shape[0]
    P = flint.arb_mat(n, n)
    scale = float(np.linalg.norm(Wb))
    for _ in range(iters):
        R = _mid(At * P + P * A + Wm)
        P = P + _arb(lyapunov.solve(fac, R, adjoint=True))
        if np.linalg.norm(R) < 1e-40 * scale:
            break
    else:  # pragma: no cover - the reference itself did not converge
        raise AssertionError("reference refinement did not converge")
    J = float((P * Xm).trace().mid())
    return J, fac.from_balanced(_mid(P), weight=True)


def reference_lqr(A, B, Q, R, X0, K) -> float:
    """``J_lqr`` from two Newton-Kleinman steps (each an exact-to-30-digits index)."""
    for _ in range(2):
        _, P = reference_index(A - B @ K, Q + K.T @ R @ K, X0)
        K = np.linalg.solve(R, B.T @ P)
    return reference_index(A - B @ K, Q + K.T @ R @ K, X0)[0]


def _abe(wide: bool):
    design = Design.read(DATA / "abe_nlp")
    problem = load_problem(design.problem)
    if wide:
        problem = dataclasses.replace(problem, band=(1e-3, 1e7), sections=60)
    return problem, design


def _beam(size: int):
    problem = load_problem(f"cantilever_beam:{size}")
    return problem, transform_baseline(problem).design


CASES = {
    "abe_band": lambda: _abe(False),
    "abe_wide": lambda: _abe(True),
    "beam4": lambda: _beam(4),
    "beam8": lambda: _beam(8),
}


def _loop_and_cost(problem, design, threads=None):
    loop = realised_loop(problem, design.channels)
    if threads is None:
        cost = closed_loop_cost(loop.A, loop.B, loop.C, design.gain, loop.Q, loop.R,
                                loop.X0, gradient=True)
    else:
        with threadpool_limits(threads):
            cost = closed_loop_cost(loop.A, loop.B, loop.C, design.gain, loop.Q, loop.R,
                                    loop.X0, gradient=True)
    return loop, cost


@pytest.mark.parametrize("case", sorted(CASES))
def test_index_matches_extended_precision_and_bound_covers_error(case):
    problem, design = CASES[case]()
    loop, cost = _loop_and_cost(problem, design)
    FC = design.gain @ loop.C
    J_ref, _ = reference_index(loop.closed(design.gain), loop.Q + FC.T @ loop.R @ FC, loop.X0)
    assert cost.stable and J_ref > 0
    err = abs(cost.J - J_ref)
    assert err <= cost.J_error, (case, cost.J, J_ref, cost.J_error)
    assert err <= 1e-6 * J_ref
    assert cost.J_error <= 1e-6 * cost.J


def test_wide_band_abe_index_is_positive_and_above_lqr():
    """Issue 8: the unbalanced solve gave J = -12620 here (284 states)."""
    problem, design = _abe(True)
    obj = objective(problem, design)
    assert obj["n_states"] == 284 and obj["stable"]
    assert obj["J"] == pytest.approx(1306.3487647364415, rel=1e-9)
    assert obj["J"] - obj["J_error"] > obj["J_lqr"] + obj["J_lqr_error"]
    assert 75.0 < obj["ratio"] < 75.2


@pytest.mark.parametrize("case", ["abe_wide", "beam8"])
def test_index_does_not_depend_on_blas_threads(case):
    problem, design = CASES[case]()
    _, one = _loop_and_cost(problem, design, threads=1)
    _, two = _loop_and_cost(problem, design, threads=2)
    assert abs(one.J - two.J) <= one.J_error + two.J_error
    np.testing.assert_allclose(one.gradient, two.gradient, rtol=1e-6,
                               atol=1e-8 * np.abs(one.gradient).max())


@pytest.mark.parametrize("case", ["abe_band", "beam4"])
def test_lqr_bound_matches_newton_reference(case):
    problem, _ = CASES[case]()
    plant = realised_plant(problem)
    Q = plant.weight(problem.Q)
    X0 = plant.covariance(initial_covariance(problem))
    lqr = lqr_cost(plant.A, plant.B, Q, problem.R, X0)
    J_ref = reference_lqr(plant.A, plant.B, Q, problem.R, X0, lqr.K)
    assert abs(lqr.J - J_ref) <= lqr.J_error
    assert abs(lqr.J - J_ref) <= 1e-6 * J_ref
    assert lqr_bound(problem) == pytest.approx(lqr.J, rel=1e-12)
    assert lqr_bound_error(problem) <= 1e-6 * lqr.J
