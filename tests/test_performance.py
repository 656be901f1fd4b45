"""Tests of the closed-loop index J, its adjoint gradient and the LQR bound.

J is checked against python-control's Lyapunov solver and against a direct
time-domain integration of x'Qx + u'Ru from the columns of X0^(1/2); the gradient
against central finite differences.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from fsf_opt._errors import InputError, NotStabilisableError, SolverError
from fsf_opt.realised.lqr_cost import lqr_cost
from fsf_opt.realised.performance import (
    STABILITY_RTOL,
    closed_loop_cost,
    max_real_eig,
)


def two_dof():
    """Thesis 2-DOF spring-mass plant, force at mass 1, Q = blkdiag(K, M), R = 100."""
    M = np.diag([0.5, 0.5])
    K = np.array([[6.0, -2.0], [-2.0, 6.0]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), np.zeros((2, 2))]])
    B = np.array([[0.0], [0.0], [2.0], [0.0]])
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])  # w1 and w1'
    Q = sla.block_diag(K, M)
    return A, B, C, Q, np.array([[100.0]]), np.eye(4)


def random_plant(seed, n=5, m=2, p=3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)  # open-loop stable
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    G = rng.standard_normal((n, n))
    Q = G @ G.T / n
    H = rng.standard_normal((m, m))
    R = H @ H.T + np.eye(m)
    X = rng.standard_normal((n, n))
    X0 = X @ X.T / n
    F = 0.1 * rng.standard_normal((m, p))
    return A, B, C, Q, R, X0, F


def test_J_matches_python_control_lyap():
    A, B, C, Q, R, X0 = two_dof()
    F = np.array([[0.02, 0.15]])
    res = closed_loop_cost(A, B, C, F, Q, R, X0)
    Acl = A - B @ F @ C
    W = Q + C.T @ F.T @ R @ F @ C
    P = control.lyap(Acl.T, W)  # solves Acl' P + P Acl + W = 0
    assert res.stable
    assert abs(res.J - np.trace(P @ X0)) < 1e-11 * res.J
    np.testing.assert_allclose(res.P, P, rtol=1e-9, atol=1e-11 * np.abs(P).max())
    np.testing.assert_array_equal(res.A_cl, Acl)
    assert res.residual < 1e-13
    assert np.isfinite(res.lyap_cond) and res.lyap_cond > 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_J_matches_python_control_random(seed):
    A, B, C, Q, R, X0, F = random_plant(seed)
    res = closed_loop_cost(A, B, C, F, Q, R, X0)
    Acl = A - B @ F @ C
    P = control.lyap(Acl.T, Q + C.T @ F.T @ R @ F @ C)
    assert abs(res.J - np.trace(P @ X0)) < 1e-10 * res.J


def _time_domain_cost(A, B, C, F, Q, R, X0, T):
    Acl = A - B @ F @ C
    K = F @ C
    W = Q + K.T @ R @ K
    n = A.shape[0]

    def rhs(_, z):
        x = z[:n]
        return np.concatenate([Acl @ x, [x @ W @ x]])

    root = np.real(sla.sqrtm(X0))
    total = 0.0
    for i in range(n):
        sol = solve_ivp(rhs, (0.0, T), np.concatenate([root[:, i], [0.0]]), method="DOP853",
                        rtol=1e-11, atol=1e-13)
        total += sol.y[n, -1]
    return total


def test_J_matches_time_domain_integration_two_dof():
    """Slowest closed-loop mode decays like exp(-0.07 t): T = 500 leaves < 1e-14."""
    A, B, C, Q, R, X0 = two_dof()
    F = np.array([[0.0138, 0.140]])
    res = closed_loop_cost(A, B, C, F, Q, R, X0)
    assert res.max_real_eig < -0.06
    J_t = _time_domain_cost(A, B, C, F, Q, R, X0, T=500.0)
    assert abs(J_t - res.J) < 1e-8 * res.J


def test_J_matches_time_domain_integration_random():
    A, B, C, Q, R, X0, F = random_plant(3)
    res = closed_loop_cost(A, B, C, F, Q, R, X0)
    T = 40.0 / -res.max_real_eig
    J_t = _time_domain_cost(A, B, C, F, Q, R, X0, T=T)
    assert abs(J_t - res.J) < 1e-8 * res.J


def _fd_gradient(A, B, C, F, Q, R, X0):
    G = np.zeros_like(F)
    for idx in np.ndindex(F.shape):
        h = 1e-5 * max(1.0, abs(F[idx]))
        E = np.zeros_like(F)
        E[idx] = h
        Jp = closed_loop_cost(A, B, C, F + E, Q, R, X0).J
        Jm = closed_loop_cost(A, B, C, F - E, Q, R, X0).J
        G[idx] = (Jp - Jm) / (2 * h)
    return G


def test_gradient_matches_finite_differences_two_dof():
    A, B, C, Q, R, X0 = two_dof()
    F = np.array([[0.02, 0.15]])
    G = closed_loop_cost(A, B, C, F, Q, R, X0, gradient=True).gradient
    G_fd = _fd_gradient(A, B, C, F, Q, R, X0)
    assert np.linalg.norm(G - G_fd) < 1e-6 * np.linalg.norm(G)


@pytest.mark.parametrize("seed", [0, 4, 5])
def test_gradient_matches_finite_differences_random(seed):
    A, B, C, Q, R, X0, F = random_plant(seed)
    G = closed_loop_cost(A, B, C, F, Q, R, X0, gradient=True).gradient
    G_fd = _fd_gradient(A, B, C, F, Q, R, X0)
    assert G.shape == F.shape
    assert np.linalg.norm(G - G_fd) < 1e-6 * np.linalg.norm(G)


def test_gradient_formula_explicit():
    """dJ/dF = 2 (R F C L C' - B' P L C') with A_cl L + L A_cl' + X0 = 0."""
    A, B, C, Q, R, X0, F = random_plant(6)
    res = closed_loop_cost(A, B, C, F, Q, R, X0, gradient=True)
    L = sla.solve_continuous_lyapunov(res.A_cl, -X0)
    G = 2 * (R @ F @ C @ L @ C.T - B.T @ res.P @ L @ C.T)
    np.testing.assert_allclose(res.gradient, G, rtol=1e-9, atol=1e-12 * np.abs(G).max())


def test_full_state_lqr_gain_gives_lqr_cost():
    A, B, _, Q, R, X0 = two_dof()
    lqr = lqr_cost(A, B, Q, R, X0)
    res = closed_loop_cost(A, B, None, lqr.K, Q, R, X0, gradient=True)
    assert abs(res.J - lqr.J) < 1e-10 * lqr.J
    # K is stationary for the full-state problem.
    assert np.linalg.norm(res.gradient) < 1e-9 * lqr.J
    # Reference: python-control's LQR.
    K, S, _ = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(lqr.K, K, rtol=1e-9)
    assert abs(lqr.J - np.trace(S @ X0)) < 1e-10 * lqr.J
    assert lqr.residual < 1e-13 and lqr.max_real_eig < 0


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(0.01, 3.0))
def test_J_never_below_J_lqr(seed, scale):
    rng = np.random.default_rng(seed)
    n, m, p = int(rng.integers(2, 6)), int(rng.integers(1, 3)), int(rng.integers(1, 4))
    A, B, C, Q, R, X0, _ = random_plant(seed, n, m, p)
    F = scale * rng.standard_normal((m, p))
    res = closed_loop_cost(A, B, C, F, Q, R, X0)
    lqr = lqr_cost(A, B, Q, R, X0)
    if res.stable:
        assert res.J >= lqr.J * (1 - 1e-10)
    else:
        assert res.J == np.inf and res.P is None


def test_unstable_loop_is_flagged_with_infinite_J():
    A, B, C, Q, R, X0 = two_dof()
    res = closed_loop_cost(A, B, C, np.zeros((1, 2)), Q, R, X0)  # undamped: marginal
    assert not res.stable and res.J == np.inf and res.P is None
    res = closed_loop_cost(A, B, C, np.array([[0.0, -0.1]]), Q, R, X0)  # negative damping
    assert not res.stable and res.max_real_eig > 0


def test_stability_margin_is_scale_aware():
    """Re = -1e-12 on a loop with ||A|| ~ 1e4 is not stable; Re = -1e-3 is."""
    w = 1e4
    for sigma, stable in [(1e-12, False), (1e-3, True)]:
        A = np.array([[-sigma, w], [-w, -sigma]])
        res = closed_loop_cost(A, np.ones((2, 1)), np.ones((1, 2)), [[0.0]], np.eye(2),
                               1.0, np.eye(2))
        assert res.stable is stable
        assert (res.margin > STABILITY_RTOL) is stable
    assert max_real_eig(np.diag([-1.0, -2.0])) == -1.0


def test_ill_conditioning_is_reported():
    """A lightly damped loop has a large Hewer-Kenney condition estimate."""
    sigma, w = 1e-6, 1.0
    A = np.array([[-sigma, w], [-w, -sigma]])
    res = closed_loop_cost(A, np.ones((2, 1)), np.ones((1, 2)), [[0.0]], np.eye(2), 1.0,
                           np.eye(2))
    assert res.stable and res.lyap_cond > 1e5


def test_lqr_not_stabilisable_raises_solver_error():
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])  # unstable mode not reached
    with pytest.raises(NotStabilisableError, match="LQR failed"):
        lqr_cost(A, B, np.eye(2), 1.0, np.eye(2))
    assert issubclass(NotStabilisableError, SolverError)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (dict(Q=-np.eye(4)), "`Q` must be positive semidefinite"),
        (dict(Q=np.triu(np.ones((4, 4)))), "`Q` must be symmetric"),
        (dict(R=np.array([[0.0]])), "`R` must be positive definite"),
        (dict(R=-1.0), "`R` must be positive definite"),
        (dict(X0=-np.eye(4)), "`X0` must be positive semidefinite"),
        (dict(Q=np.eye(3)), "`Q` has the wrong shape"),
        (dict(R=np.eye(2)), "`R` has the wrong shape"),
        (dict(B=np.ones((3, 1))), "`B`"),
        (dict(C=np.ones((2, 3))), "`C`"),
        (dict(F=np.ones((2, 2))), "`F` has the wrong shape"),
        (dict(A=np.full((4, 4), np.nan)), "`A` must be finite"),
        (dict(A=np.ones((4, 3))), "`A` must be square"),
    ],
)
def test_input_errors_name_the_argument(change, needle):
    A, B, C, Q, R, X0 = two_dof()
    args = dict(A=A, B=B, C=C, F=np.array([[0.02, 0.15]]), Q=Q, R=R, X0=X0)
    args.update(change)
    with pytest.raises(InputError, match=needle):
        closed_loop_cost(**args)
    assert issubclass(InputError, ValueError)


def test_lqr_input_errors():
    A, B, _, Q, R, X0 = two_dof()
    with pytest.raises(InputError, match="`R` must be positive definite"):
        lqr_cost(A, B, Q, 0.0, X0)
    with pytest.raises(InputError, match="`X0` has the wrong shape"):
        lqr_cost(A, B, Q, R, np.eye(2))
