"""Fixed numerical cases of issue 10: scaling, zeros, balancing, conditioning, margin error."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from verification import certify, eigen_test
from verification.eigen._balance import balance, log2_fro

SPIRAL = np.array([[-1.0, 3.0], [-3.0, -1.0]])
SPIRAL_MARGIN = math.pi - math.atan(3.0) - math.pi / 4  # 1.107 rad at q = 1/2


@pytest.mark.parametrize("s", [1e154, 1e-200, 1e300, 1e-300, 2.0**-1000])
def test_scaling_is_invariant(s):
    cert = certify(SPIRAL * s, 0.5)
    assert cert.verdict == "certified"
    assert cert.margin_rad == pytest.approx(SPIRAL_MARGIN, abs=1e-12)
    assert 0 < cert.margin_error_rad < 1e-10
    assert cert.to_dict()["margin_error_rad"] == cert.margin_error_rad


def test_tiny_stable_eigenvalue_is_not_unstable():
    cert = certify(np.diag([-1e-15, -1.0, -2.0]), 0.5)
    assert cert.verdict != "unstable"
    cert = certify(np.diag([-1e-18, -1.0, -2.0]), 0.5, verified=False)
    assert cert.verdict == "inconclusive" and not cert.eigen_decided
    assert "cannot be told from 0" in cert.reason
    # the verified layer decides it exactly (three 1 x 1 blocks)
    cert = certify(np.diag([-1e-18, -1.0, -2.0]), 0.5)
    assert cert.verdict == "certified" and cert.margin_enclosure[0] > 0
    # a genuinely singular matrix stays unstable
    assert certify(np.diag([0.0, -1.0, -2.0]), 0.5).verdict == "unstable"


def test_tiny_eigenvalue_under_similarity_is_not_unstable():
    T = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 3.0], [0.0, 0.0, 1.0]])  # unimodular
    Ti = np.linalg.inv(T)
    A = T @ np.diag([-2.0**-60, -1.0, -2.0]) @ Ti
    assert certify(A, 0.5).verdict != "unstable"


def test_balancing_is_kept_only_where_it_lowers_the_norm():
    rng = np.random.default_rng(3)
    n = 33
    A = np.triu(rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-8, 8, (n, n)), 1)
    A[np.diag_indices(n)] = -np.linspace(1.0, 2.0, n)
    with np.errstate(all="ignore"):
        B, _ = sla.matrix_balance(A * 2.0**-30)
    bal = balance(A)
    assert log2_fro(bal.mats[0]) <= log2_fro(A * bal.c) + 1e-12
    if not np.all(np.isfinite(B)) or log2_fro(B) > log2_fro(A * 2.0**-30):
        assert np.array_equal(bal.T, np.eye(n))
    rep = eigen_test(A, 1.0)
    assert rep.stable and rep.n_zero == 0
    assert rep.margin_rad == pytest.approx(np.pi / 2, abs=1e-12)


def test_block_triangular_near_boundary_is_resolved():
    # margin 1e-4 rad pairs on the diagonal, huge coupling above: exact spectrum known
    q = 1.0
    z = np.exp(1j * (np.pi / 2 + 1e-4))
    pair = np.array([[z.real, z.imag], [-z.imag, z.real]])
    rng = np.random.default_rng(0)
    k = 16
    A = np.kron(np.eye(k), pair) + np.triu(rng.standard_normal((2 * k, 2 * k)) * 1e30, 2)
    rep = eigen_test(A, q)
    assert rep.stable and rep.n_zero == 0
    assert rep.margin_rad == pytest.approx(1e-4, abs=1e-10)


def _similar(L, n_ops, mult, seed):
    """Exact integer similarity (unimodular) applied to an integer-valued L."""
    rng = np.random.default_rng(seed)
    A = L.astype(object)
    n = A.shape[0]
    for _ in range(n_ops):
        i, j = rng.choice(n, size=2, replace=False)
        m = int(rng.integers(1, mult + 1))
        A[i, :] = A[i, :] + m * A[j, :]
        A[:, j] = A[:, j] - m * A[:, i]
    assert max(abs(int(v)) for v in A.flat).bit_length() <= 53
    return A


def test_ill_conditioned_stable_matrix_is_not_unstable():
    q, p = 0.5, 20
    th = q * np.pi / 2 + 0.01
    a, b = round(math.cos(th) * 2**p), round(math.sin(th) * 2**p)
    L = np.zeros((4, 4), dtype=np.int64)
    L[:2, :2] = [[a, b], [-b, a]]
    L[2, 2], L[3, 3] = -(2**p), -3 * 2**p
    Ai = _similar(L, 0, 1, 0)
    T = np.array([[1, 10**4, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=object)
    Ti = np.array([[1, -(10**4), 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=object)
    P = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 1, 0], [1, 0, 0, 1]], dtype=object)
    Pi = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, -1, 1, 0], [-1, 0, 0, 1]], dtype=object)
    Ai = P.dot(T).dot(Ai).dot(Ti).dot(Pi)
    A = np.array([[math.ldexp(float(v), -p) for v in row] for row in Ai])
    assert np.linalg.cond(np.asarray(P.dot(T), dtype=float)) > 1e8
    exact = abs(math.atan2(b, a)) - q * np.pi / 2
    cert = certify(A, q)
    assert cert.verdict != "unstable"
    assert abs(cert.margin_rad - exact) <= cert.margin_error_rad


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("q", [0.5, 1.2])
def test_margin_error_covers_near_jordan(seed, q):
    p = 24
    th = q * np.pi / 2 + 0.05
    a, b = round(math.cos(th) * 2**p), round(math.sin(th) * 2**p)
    delta = [0, 1, 2**6][seed % 3]
    L = np.zeros((9, 9), dtype=np.int64)
    for t in range(3):  # complex Jordan-like chain of three close pairs
        L[2 * t : 2 * t + 2, 2 * t : 2 * t + 2] = [[a + t * delta, b], [-b, a + t * delta]]
        if t:
            L[2 * t - 2 : 2 * t, 2 * t : 2 * t + 2] = np.eye(2, dtype=np.int64) * 2**p
    for t in range(3):  # a real Jordan chain
        L[6 + t, 6 + t] = -(2**p) - t * delta
        if t:
            L[5 + t, 6 + t] = 2**p
    Ai = _similar(L, 6, 2, seed)
    A = np.array([[math.ldexp(float(v), -p) for v in row] for row in Ai])
    exact = min(abs(math.atan2(b, a + t * delta)) for t in range(3)) - q * np.pi / 2
    rep = eigen_test(A, q)
    assert rep.stable
    assert abs(rep.margin_rad - exact) <= rep.margin_error_rad
    assert rep.margin_error_rad < 0.05
