"""Tests of the CasADi/IPOPT output-feedback design.

NLP results are compared by objective and closed-loop poles (gains are not unique),
against the LQR bound, the initial gain and independent optimisers.

Recorded on the thesis 2-DOF plant (M = diag(0.5, 0.5), K = [[6, -2], [-2, 6]],
force at mass 1, Q = blkdiag(K, M), R = 100, X0 = I, sensor at mass 1):

- integer channels (w1, w1'):             J/J_lqr - 1 = 0.19015 %  (J_lqr = 185.00498)
- realised fractional channels D^{3/2}, D^1, D^{1/2}, D^0 of w1, Oustaloup band
  [0.1, 100] rad/s, 9 sections (22 states):  J/J_lqr - 1 = 0.05179 %

(The issue's derivative-free search reported about 0.05 % and 0.19 %.)
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize

from fsf_opt._errors import InputError, SolverError
from fsf_opt.optimise._callbacks import objective_callback
from fsf_opt.optimise._nlp_problem import NlpProblem
from fsf_opt.optimise.nlp import (
    SUCCESS_STATUSES,
    OutputFeedbackResult,
    design_output_feedback,
)
from fsf_opt.realised.lqr_cost import lqr_cost
from fsf_opt.realised.performance import closed_loop_cost
from fsf_opt.realised.realisation import realise_channels

J_LQR_2DOF = 185.0049792220699
EXCESS_INTEGER = 0.0019015  # J/J_lqr - 1, this NLP, 5 digits
EXCESS_FRACTIONAL = 0.00051795


def two_dof():
    M = np.diag([0.5, 0.5])
    K = np.array([[6.0, -2.0], [-2.0, 6.0]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), np.zeros((2, 2))]])
    B = np.array([[0.0], [0.0], [2.0], [0.0]])
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])  # w1, w1'
    return A, B, C, sla.block_diag(K, M), 100.0, np.eye(4)


def random_plant(seed, n=None, m=None, p=2):
    """Random plant with open-loop abscissa in [-0.5, 0.5] (stable or not)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 7)) if n is None else n
    m = int(rng.integers(1, 3)) if m is None else m
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(-0.5, 0.5)) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n))


def check_design(res, A, B, C, Q, R, X0):
    """Re-check a successful design independently of the solver."""
    assert isinstance(res, OutputFeedbackResult)
    assert res.success and res.status in SUCCESS_STATUSES
    eig = np.linalg.eigvals(A - B @ res.F @ C)
    assert np.max(eig.real) < 0
    assert abs(np.max(eig.real) - res.max_real_eig) < 1e-9 * max(1, np.abs(eig).max())
    cl = closed_loop_cost(A, B, C, res.F, Q, R, X0)
    assert abs(cl.J - res.J) < 1e-12 * res.J
    assert res.J >= res.J_lqr * (1 - 1e-10)
    assert res.J <= res.J_init * (1 + 1e-12)
    assert abs(res.ratio - res.J / res.J_lqr) < 1e-15 * res.ratio
    assert res.wall_s > 0 and res.iterations >= 0


# ----------------------------------------------------------------- full state recovers LQR
def test_full_state_recovers_lqr_from_a_poor_start():
    A, B, _, Q, R, X0 = two_dof()
    F0 = np.array([[0.0, 0.0, 0.1, 0.0]])  # collocated velocity feedback
    res = design_output_feedback(A, B, np.eye(4), Q=Q, R=R, X0=X0, F0=F0)
    check_design(res, A, B, np.eye(4), Q, R, X0)
    assert res.initialisation == "F0" and res.iterations > 0
    assert res.ratio - 1 < 1e-6
    lqr = lqr_cost(A, B, Q, R, X0)
    np.testing.assert_allclose(res.F, lqr.K, rtol=1e-3, atol=1e-5)
    assert abs(res.J_lqr - J_LQR_2DOF) < 1e-10 * J_LQR_2DOF


@pytest.mark.parametrize("seed", [0, 1])
def test_full_state_recovers_lqr_random(seed):
    A, B, _ = random_plant(seed, n=5, m=2)
    A = A - (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(5)  # so F0 = 0 is stabilising
    Q, X0 = np.eye(5), np.eye(5)
    res = design_output_feedback(A, B, np.eye(5), Q=Q, R=np.eye(2), X0=X0,
                                 F0=np.zeros((2, 5)))
    check_design(res, A, B, np.eye(5), Q, np.eye(2), X0)
    assert res.ratio - 1 < 1e-6


# ----------------------------------------------------------------- random output feedback
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 5])
def test_random_plant_improves_on_initial_gain(seed):
    A, B, C = random_plant(seed)
    n, m = B.shape
    Q, R, X0 = np.eye(n), np.eye(m), np.eye(n)
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    check_design(res, A, B, C, Q, R, X0)
    assert res.J < res.J_init or res.iterations == 0
    # First-order optimality, re-checked with the adjoint gradient.
    G = closed_loop_cost(A, B, C, res.F, Q, R, X0, gradient=True).gradient
    G0 = closed_loop_cost(A, B, C, np.zeros_like(res.F) if res.initialisation == "zero"
                          else res.F, Q, R, X0, gradient=True).gradient
    assert np.linalg.norm(G) <= 1e-4 * res.J * max(1.0, 1 / np.linalg.norm(res.F))
    assert np.isfinite(G0).all()


def test_homotopy_when_lqr_projection_does_not_stabilise():
    """Seed 6: open-loop unstable, the LQR projection does not stabilise."""
    A, B, C = random_plant(6)
    n, m = B.shape
    Q, R, X0 = np.eye(n), np.eye(m), np.eye(n)
    assert np.max(np.linalg.eigvals(A).real) > 0
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    assert res.initialisation == "homotopy"
    check_design(res, A, B, C, Q, R, X0)


# ----------------------------------------------------------------- gradient through CasADi
def test_casadi_callback_gradient_matches_finite_differences():
    import casadi as ca

    A, B, C = random_plant(2, n=5, m=2)
    A = A - (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(5)
    Q, R, X0 = np.eye(5), np.eye(2), np.eye(5)
    rows, cols = np.nonzero(np.ones((2, 2), dtype=bool))
    F_ref = 0.05 * np.ones((2, 2))
    problem = NlpProblem(A, B, C, Q, R, X0, rows, cols, decay=0.0, rtol=1e-10, F_ref=F_ref)
    f = objective_callback(problem)
    z = ca.MX.sym("z", rows.size)
    jac = ca.Function("dJdz", [z], [ca.jacobian(f(z), z)])
    z0 = problem.z_of(F_ref) + 0.1
    g = np.asarray(jac(z0)).ravel()
    g_fd = np.zeros_like(g)
    for k in range(g.size):
        e = np.zeros_like(z0)
        e[k] = 1e-5
        g_fd[k] = (float(f(z0 + e)) - float(f(z0 - e))) / 2e-5
    assert np.linalg.norm(g - g_fd) < 1e-6 * np.linalg.norm(g)
    # f(z) is J/J0 in scaled variables.
    J = closed_loop_cost(A, B, C, problem.gain(z0), Q, R, X0).J
    assert abs(float(f(z0)) - J / problem.J0) < 1e-14 * J / problem.J0


# ----------------------------------------------------------------- masks
def test_mask_is_respected_exactly():
    A, B, C = random_plant(3, n=5, m=2)
    Q, R, X0 = np.eye(5), np.eye(2), np.eye(5)
    mask = np.eye(2, dtype=bool)  # decentralised: actuator i uses output i only
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0, mask=mask)
    check_design(res, A, B, C, Q, R, X0)
    assert res.F[0, 1] == 0.0 and res.F[1, 0] == 0.0
    np.testing.assert_array_equal(res.mask, mask)
    full = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    assert res.J >= full.J * (1 - 1e-9)


# ----------------------------------------------------------------- decay rate
def test_min_decay_active_constraint():
    """Seed 0 (n=5, m=1): optimum has max Re eig = -0.43; require -0.65."""
    rng = np.random.default_rng(0)
    A = rng.standard_normal((5, 5))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.2) * np.eye(5)
    B, C = rng.standard_normal((5, 1)), rng.standard_normal((2, 5))
    Q, R, X0 = np.eye(5), 1.0, np.eye(5)
    free = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    decay = 1.5 * -free.max_real_eig
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0, min_decay=decay)
    check_design(res, A, B, C, Q, R, np.eye(5))
    assert res.max_real_eig <= -decay
    assert res.max_real_eig > -decay * (1 + 1e-4)  # active, within the barrier's bias
    assert res.J > free.J


def test_min_decay_inactive_changes_nothing():
    A, B, C, Q, R, X0 = two_dof()
    free = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0, min_decay=0.05)
    assert res.success and free.max_real_eig < -0.05
    assert abs(res.J - free.J) < 1e-6 * free.J


# ----------------------------------------------------------------- failures
def test_max_iter_one_is_a_failure_not_a_design():
    A, B, C = random_plant(1)
    n, m = B.shape
    with pytest.raises(SolverError, match="Maximum_Iterations_Exceeded") as info:
        design_output_feedback(A, B, C, Q=np.eye(n), R=np.eye(m), X0=np.eye(n),
                               solver_options={"max_iter": 1})
    result = info.value.result
    assert result.success is False and result.status == "Maximum_Iterations_Exceeded"
    assert "not a design" in result.message
    res = design_output_feedback(A, B, C, Q=np.eye(n), R=np.eye(m), X0=np.eye(n),
                                 solver_options={"max_iter": 1}, raise_on_failure=False)
    assert res.success is False


def test_impossible_min_decay_fails_clearly():
    A, B, C, Q, R, X0 = two_dof()
    with pytest.raises(SolverError, match="no stabilising initial gain") as info:
        design_output_feedback(A, B, C, Q=Q, R=R, X0=X0, min_decay=10.0)
    assert info.value.result.status == "No_Stabilising_Start"
    assert not info.value.result.success


def test_displacement_only_cannot_damp_an_undamped_structure():
    A, B, C, Q, R, X0 = two_dof()
    with pytest.raises(SolverError, match="may not be able to stabilise"):
        design_output_feedback(A, B, C[:1], Q=Q, R=R, X0=X0)


def test_success_result_cannot_carry_a_failed_status():
    A, B, C, Q, R, X0 = two_dof()
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    fields = {k: getattr(res, k) for k in res.__dataclass_fields__}
    fields["status"] = "Maximum_Iterations_Exceeded"
    with pytest.raises(InputError, match="inconsistent"):
        OutputFeedbackResult(**fields)


def test_non_stabilising_F0_falls_back_and_says_so():
    A, B, C, Q, R, X0 = two_dof()
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0, F0=[[0.0, -1.0]])
    assert res.success and res.initialisation != "F0"
    assert "F0 not stabilising" in res.message


# ----------------------------------------------------------------- the thesis 2-DOF plant
def test_two_dof_output_feedback_ratio():
    A, B, C, Q, R, X0 = two_dof()
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    check_design(res, A, B, C, Q, R, X0)
    assert abs((res.ratio - 1) - EXCESS_INTEGER) < 1e-7
    # Independent derivative-free check: Nelder-Mead cannot do better.
    def J(f):
        return closed_loop_cost(A, B, C, f.reshape(1, 2), Q, R, X0).J

    nm = minimize(J, res.F.ravel() * 1.3, method="Nelder-Mead",
                  options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})
    assert res.J <= nm.fun * (1 + 1e-9)


def test_realised_loop_fractional_channels_beat_integer_ones():
    """The realised loop of docs/conventions.md: D^{3/2}, D^1, D^{1/2}, D^0 of w1, band
    [0.1, 100], 9 sections."""
    A, B, _, Q, R, X0 = two_dof()
    cd = np.array([[1.0, 0, 0, 0]] * 4)
    cv = np.array([[0, 0, 1.0, 0]] * 4)
    frac = realise_channels(A, B, cd, cv, [1.5, 1, 0.5, 0], band=(0.1, 100.0), sections=9)
    Qa, X0a = frac.embed(Q, "Q"), frac.embed(X0, "X0")
    res_f = design_output_feedback(frac.A, frac.B, frac.C, Q=Qa, R=R, X0=X0a)
    check_design(res_f, frac.A, frac.B, frac.C, Qa, np.array([[R]]), X0a)
    integer = realise_channels(A, B, cd[:2], cv[:2], [1, 0])
    res_i = design_output_feedback(integer.A, integer.B, integer.C, Q=Q, R=R, X0=X0)
    # Same bound: the filters are stable, start at rest and carry no weight.
    assert abs(res_f.J_lqr - J_LQR_2DOF) < 1e-9 * J_LQR_2DOF
    excess_f, excess_i = res_f.ratio - 1, res_i.ratio - 1
    assert abs(excess_i - EXCESS_INTEGER) < 1e-7
    assert abs(excess_f - EXCESS_FRACTIONAL) < 1e-7
    # The integer design is feasible for the fractional problem, so never better.
    F_emb = np.array([[0.0, res_i.F[0, 0], 0.0, res_i.F[0, 1]]])
    J_emb = closed_loop_cost(frac.A, frac.B, frac.C, F_emb, Qa, R, X0a).J
    assert abs(J_emb - res_i.J) < 1e-9 * res_i.J
    assert res_f.J < J_emb
    # Derivative-free polish from the NLP optimum finds nothing better.
    def J(f):
        return closed_loop_cost(frac.A, frac.B, frac.C, f.reshape(1, 4), Qa, R, X0a).J

    nm = minimize(J, res_f.F.ravel(), method="Nelder-Mead",
                  options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 600})
    assert res_f.J <= nm.fun * (1 + 1e-9)


# ----------------------------------------------------------------- progress and silence
def test_progress_lines_and_default_silence(capfd):
    A, B, C, Q, R, X0 = two_dof()
    design_output_feedback(A, B, C, Q=Q, R=R, X0=X0)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    lines = []
    res = design_output_feedback(A, B, C, Q=Q, R=R, X0=X0,
                                 progress=lambda it, J: lines.append((it, J)))
    assert lines and all(isinstance(it, int) and np.isfinite(J) for it, J in lines)
    assert [it for it, _ in lines] == sorted(it for it, _ in lines)
    assert abs(lines[-1][1] - res.J) < 1e-9 * res.J
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_casadi_is_imported_lazily():
    code = "import sys, fsf_opt.optimise.nlp; print('casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


# ----------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (dict(mask=np.ones((2, 1), dtype=bool)), "`mask` has the wrong shape"),
        (dict(mask=np.zeros((1, 2), dtype=bool)), "`mask` must leave at least one free"),
        (dict(mask=[[0.5, 1.0]]), "`mask` must be boolean"),
        (dict(F0=np.ones((2, 2))), "`F0` has the wrong shape"),
        (dict(mask=[[True, False]], F0=[[0.1, 0.2]]), "`F0` must be zero where `mask`"),
        (dict(min_decay=-1.0), "`min_decay`"),
        (dict(max_restarts=-1), "`max_restarts`"),
        (dict(solver_options=[("max_iter", 3)]), "`solver_options`"),
        (dict(progress=3), "`progress`"),
        (dict(C=np.ones((2, 3))), "`C`"),
        (dict(Q=-np.eye(4)), "`Q` must be positive semidefinite"),
        (dict(R=0.0), "`R` must be positive definite"),
        (dict(X0=np.eye(3)), "`X0` has the wrong shape"),
    ],
)
def test_validation(change, needle):
    A, B, C, Q, R, X0 = two_dof()
    args = dict(Q=Q, R=R, X0=X0)
    args.update(change)
    C = args.pop("C", C)
    with pytest.raises(InputError, match=needle):
        design_output_feedback(A, B, C, **args)


def test_restarts_resume_from_the_best_iterate(monkeypatch):
    """Make the iteration limit restartable to exercise the restart loop."""
    import fsf_opt.optimise._nlp_runner as nlp

    A, B, C = random_plant(5)
    n, m = B.shape
    args = dict(Q=np.eye(n), R=np.eye(m), X0=np.eye(n), solver_options={"max_iter": 2},
                raise_on_failure=False)
    once = design_output_feedback(A, B, C, max_restarts=0, **args)
    monkeypatch.setattr(nlp, "_RESTARTABLE", frozenset({"Maximum_Iterations_Exceeded"}))
    again = design_output_feedback(A, B, C, max_restarts=3, **args)
    assert once.n_restarts == 0
    assert 1 <= again.n_restarts <= 3
    assert again.iterations > once.iterations
    assert again.J <= once.J * (1 + 1e-12)
    if not again.success:
        assert again.status == "Maximum_Iterations_Exceeded"
