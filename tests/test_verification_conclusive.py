"""Conclusive certificates on ill-conditioned modal bases (issue 8 item 5), the
error-free residual behind them, the undecided-vertex rule of ``certify_common`` and
the eigen-test column of the report."""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import numpy as np
import pytest

from verification import certify, certify_common
from verification.design import DesignCertificate
from verification.modal._residual import accurate_residual, inverse_bound, split_product
from verification.report import markdown

Q = 0.5


def _pair(rho: float, psi: float) -> np.ndarray:
    a, b = rho * np.cos(psi), rho * np.sin(psi)
    return np.array([[a, b], [-b, a]])


def ill_conditioned(chain: int = 40, small: int = 20, lo: float = 1e-5, delta: float = 0.3,
                    bad: float | None = None, seed: int = 0) -> np.ndarray:
    """A non-normal chain of ``chain`` pairs (|lambda| 0.01..1, coupled by rho*I) and
    ``small`` normal pairs of modulus ``lo``..1e-3, mixed by a random orthogonal matrix.

    Every eigenvalue has angular margin ``delta`` at q = 1/2, except, with ``bad``, one
    extra pair at angular margin ``bad`` (negative: inside the unstable sector).  The
    modal basis has cond(T) ~ 1e8 and the smallest block margin is ~ ``lo``: the plain
    bound ``||R|| / sigma_min(T)`` fails (as it did on the 120-element cantilever).
    """
    psi = Q * np.pi / 2 + delta
    blocks = []
    rhos = np.logspace(-2, 0, chain)
    n1 = 2 * chain
    top = np.zeros((n1, n1))
    for k, rho in enumerate(rhos):
        top[2 * k:2 * k + 2, 2 * k:2 * k + 2] = _pair(rho, psi)
        if k + 1 < chain:
            top[2 * k:2 * k + 2, 2 * k + 2:2 * k + 4] = rho * np.eye(2)
    blocks.append(top)
    blocks += [_pair(rho, psi) for rho in np.logspace(np.log10(lo), -3, small)]
    if bad is not None:
        blocks.append(_pair(0.05, Q * np.pi / 2 + bad))
    from scipy.linalg import block_diag

    A = block_diag(*blocks)
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal(A.shape))
    return U @ A @ U.T


@pytest.mark.parametrize("chain", [40, 44])
def test_ill_conditioned_modal_basis_is_certified(chain):
    cert = certify(ill_conditioned(chain), Q)
    c = cert.checks
    assert cert.verdict == "certified", cert.reason
    assert cert.method == "modal blocks + perturbation bound"
    assert c["cond_T"] > 1e7
    # the plain bound (the only one before) fails, the sharper one decides
    assert c["E_bound_svd"] > c["E_bound_threshold"]
    assert c["bound_method"] == "error-free residual, approximate inverse of T"
    assert c["E_bound"] == c["E_bound_inverse"] <= c["E_bound_threshold"]
    assert "approximate inverse" in cert.reason
    # a bound, so never below the computed off-block part of T^-1 A T
    assert c["E_bound"] >= c["offblock_residual_computed"]
    assert c["inverse_theta"] < 0.5


@pytest.mark.parametrize("method", ["auto", "modal"])
def test_unstable_pair_stays_unstable(method):
    cert = certify(ill_conditioned(40, bad=-0.2), Q, method=method)
    assert cert.verdict == "unstable"
    assert cert.method == "eigen test"
    assert cert.unstable_eigenvalues.size == 2


def test_barely_stable_pair_is_not_called_unstable():
    cert = certify(ill_conditioned(40, bad=0.05), Q)
    assert cert.verdict == "certified", cert.reason


def _exact_product(X: np.ndarray, Y: np.ndarray) -> list[list[Fraction]]:
    Xf = [[Fraction(float(v)) for v in row] for row in X]
    Yf = [[Fraction(float(v)) for v in row] for row in Y]
    m = len(Yf)
    return [[sum(Xf[i][k] * Yf[k][j] for k in range(m)) for j in range(len(Yf[0]))]
            for i in range(len(Xf))]


def _frac_fro(D: list[list[Fraction]]) -> float:
    return float(sum(v * v for row in D for v in row)) ** 0.5


def test_split_product_pieces_are_exact_and_bounded():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((6, 7)) * np.logspace(-3, 3, 7)
    Y = rng.standard_normal((7, 5)) * np.logspace(2, -2, 5)
    pieces, err = split_product(X, Y)
    assert len(pieces) == 6
    exact = _exact_product(X, Y)
    total = [[sum(Fraction(float(p[i, j])) for p in pieces) for j in range(5)] for i in range(6)]
    diff = [[total[i][j] - exact[i][j] for j in range(5)] for i in range(6)]
    assert _frac_fro(diff) <= err
    # the three leading pieces are exact products of slices, so the error is far
    # below the rounding of a double-precision product (~1e-16 ||X|| ||Y||)
    assert err < 1e-25 * np.linalg.norm(X) * np.linalg.norm(Y)


def test_accurate_residual_matches_exact_arithmetic():
    rng = np.random.default_rng(4)
    n = 6
    As = rng.standard_normal((n, n)) / 4
    w, V = np.linalg.eig(As)
    T = np.column_stack([V[:, 0].real, V[:, 1].real, rng.standard_normal((n, 4))])
    blocks = [(slice(0, 1), np.array([[w[0].real]])), (slice(1, 3), _pair(0.3, 2.0)),
              (slice(3, 6), rng.standard_normal((3, 3)))]
    Lam = np.zeros((n, n))
    for sl, b in blocks:
        Lam[sl, sl] = b
    R, err = accurate_residual(As, T, blocks)
    AT, TL = _exact_product(As, T), _exact_product(T, Lam)
    diff = [[Fraction(float(R[i, j])) - (AT[i][j] - TL[i][j]) for j in range(n)]
            for i in range(n)]
    assert _frac_fro(diff) <= err
    assert err <= 1e-15 * np.linalg.norm(R) + 1e-28


def test_inverse_bound_is_an_upper_bound():
    rng = np.random.default_rng(5)
    n = 30
    T = rng.standard_normal((n, n)) @ np.diag(np.logspace(0, -7, n)) @ rng.standard_normal((n, n))
    R = 1e-12 * rng.standard_normal((n, n))
    got = inverse_bound(T, R, 0.0)
    assert got["theta"] < 1
    assert got["E_bound"] >= np.linalg.norm(np.linalg.solve(T, R), 2)
    singular = inverse_bound(np.zeros((3, 3)), np.eye(3), 0.0)
    assert singular["E_bound"] == np.inf


UNDECIDED = np.diag([-1e-18, -1.0, -2.0])  # an eigenvalue that cannot be told from 0


def test_undecided_vertex_makes_common_verdict_inconclusive():
    cert = certify_common([UNDECIDED, np.diag([-1.0, -1.5, -2.0])], Q, n_samples=0)
    assert cert.verdict == "inconclusive"
    assert not cert.eigen_decided and not cert.stable
    assert "cannot decide at vertex 0" in cert.reason


def test_resolvably_unstable_vertex_still_decides_unstable():
    cert = certify_common([UNDECIDED, np.diag([1.0, -1.5, -2.0])], Q, n_samples=0)
    assert cert.verdict == "unstable" and cert.eigen_decided
    assert "vertex 1" in cert.reason


def test_report_says_undecided_in_the_eigen_column():
    loop = certify(UNDECIDED, Q, verified=False)
    assert not loop.eigen_decided
    cert = DesignCertificate(problem="p", method="m", loops={"ideal": loop},
                             unstable_modes={"ideal": []}, base_order=Fraction(1, 2))
    row = next(line for line in markdown(cert).splitlines() if line.startswith("| ideal |"))
    cells = [c.strip() for c in row.split("|")]
    assert cells[4] == "inconclusive" and cells[5] == "undecided"
    stable = dataclasses.replace(loop, verdict="certified", stable=True, certified=True,
                                 eigen_decided=True)
    cert = dataclasses.replace(cert, loops={"ideal": stable})
    row = next(line for line in markdown(cert).splitlines() if line.startswith("| ideal |"))
    assert [c.strip() for c in row.split("|")][5] == "stable"


@pytest.mark.slow
@pytest.mark.parametrize("size", [120, 200])
def test_cantilever_transform_ideal_loop_is_certified(size):
    """The loops that were inconclusive (cond(T) 1.3e7 at 120 elements, 8e7 at 200)."""
    from fsf_opt.model.problem import load_problem
    from fsf_opt.thesis.baseline import transform_baseline
    from verification.design import certify_design

    problem = load_problem(f"cantilever_beam:{size}")
    cert = certify_design(problem, transform_baseline(problem).design, loop="ideal")
    ideal = cert.loops["ideal"]
    assert ideal.verdict == "certified", ideal.reason
    assert ideal.checks["bound_method"] == "error-free residual, approximate inverse of T"
