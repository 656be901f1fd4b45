"""Exact Matignon test: margins, zero and defective eigenvalues (Matignon 1996)."""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt._errors import InputError
from verification import certify, eigen_test
from verification.eigen._eigen import sector_distance


def pair(z: complex) -> np.ndarray:
    return np.array([[z.real, z.imag], [-z.imag, z.real]])


@pytest.mark.parametrize("q", [0.25, 0.5, 1.0, 1.5, 1.9])
def test_margin_of_a_placed_pair(q):
    for delta in (0.1, -0.1):
        rep = eigen_test(pair(2.0 * np.exp(1j * (q * np.pi / 2 + delta))), q)
        assert rep.stable is (delta > 0)
        assert rep.margin_rad == pytest.approx(delta, abs=1e-12)
        # distance to the boundary ray: rho sin|delta|, divided by rho
        assert rep.distance_margin == pytest.approx(np.sign(delta) * np.sin(0.1), abs=1e-12)
        assert rep.unstable_eigenvalues.size == (0 if delta > 0 else 2)


def test_sector_distance_closed_form():
    q = 0.5  # sector |arg z| <= pi/4
    z = np.array([-1.0, 1.0, 1j, 2 * np.exp(1j * np.pi / 4), 0.0, np.exp(1j * (np.pi / 4 + 2.0))])
    d = sector_distance(z, q)
    np.testing.assert_allclose(
        d, [1.0, -np.sin(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0, 1.0], atol=1e-15
    )


def test_real_eigenvalues_both_signs():
    rep = eigen_test(np.diag([-1.0, -3.0]), 0.7)
    assert rep.stable and rep.margin_rad == pytest.approx(np.pi - 0.7 * np.pi / 2)
    assert rep.distance_margin == pytest.approx(1 / 3)
    rep = eigen_test(np.diag([-1.0, 0.5]), 1.3)
    assert not rep.stable and rep.unstable_eigenvalues.tolist() == [0.5]


def test_zero_eigenvalue_is_not_asymptotically_stable():
    rep = eigen_test(np.diag([0.0, -1.0]), 0.5)
    assert not rep.stable and rep.n_zero == 1
    assert rep.distance_margin == 0.0


def test_tiny_negative_eigenvalue_counts_as_zero():
    # -1e-18 cannot be told apart from 0 at this scale (arg flips between 0 and pi)
    rep = eigen_test(np.diag([-1e-18, -1.0]), 1.0)
    assert not rep.stable and rep.n_zero == 1
    rep = eigen_test(np.diag([-1e-6, -1.0]), 1.0)
    assert rep.stable  # well above rounding: genuinely (if barely) stable
    assert rep.distance_margin == pytest.approx(1e-6)
    assert rep.margin_rad == pytest.approx(np.pi / 2)  # the angular margin is misleading


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("q", [0.5, 1.0, 1.5])
def test_defective_zero_under_similarity_is_unstable(seed, q):
    # a double integrator: computed eigenvalues ~1e-8 with arbitrary argument
    rng = np.random.default_rng(seed)
    T = rng.standard_normal((4, 4))
    J = np.zeros((4, 4))
    J[0, 1] = 1.0
    J[2:, 2:] = np.round(pair(np.exp(1j * (q * np.pi / 2 + 0.5))) * 2**20) / 2**20
    A = T @ J @ np.linalg.inv(T)
    rep = eigen_test(A, q)
    # rounded, A is not exactly singular: its tiny eigenvalues are not a verdict
    assert not rep.stable and rep.n_zero >= 1 and not rep.decided
    # under an exact (unimodular integer) similarity it is singular: unstable
    Ti = np.eye(4) + np.triu(rng.integers(-3, 4, (4, 4)), 1)
    A = np.linalg.inv(Ti) @ J @ Ti
    assert np.array_equal(Ti @ A, J @ Ti)
    rep = eigen_test(A, q)
    assert not rep.stable and rep.n_zero >= 1
    assert certify(A, q).verdict == "unstable"
    assert certify(A, q, method="sdp").verdict == "unstable"


def test_defective_stable_eigenvalue_is_not_zero():
    J = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    rep = eigen_test(J, 0.5)
    assert rep.stable and rep.n_zero == 0
    assert certify(J, 0.5).verdict == "certified"


def test_uncertain_eigenvalues_are_flagged():
    import scipy.linalg as sla

    q = 1.0  # error radius ~ n u ||A||_F = 10 * 1.1e-16 * 3.2 > 1e-15
    rep = eigen_test(sla.block_diag(pair(np.exp(1j * (np.pi / 2 + 1e-15))), -np.eye(8)), q)
    assert rep.stable and rep.uncertain_eigenvalues.size == 2
    assert "not reliable" in rep.reason
    rep = eigen_test(sla.block_diag(pair(np.exp(1j * (np.pi / 2 - 1e-15))), -np.eye(8)), q)
    assert not rep.stable and rep.uncertain_eigenvalues.size == 2
    assert "not reliable" in rep.reason


def test_report_is_immutable():
    rep = eigen_test(-np.eye(2), 0.5)
    with pytest.raises(ValueError):
        rep.eigenvalues[0] = 1.0


@pytest.mark.parametrize("order", [0, 2, 2.5, -0.1, float("nan"), True, None])
def test_bad_order(order):
    with pytest.raises(InputError, match="`order`"):
        eigen_test(-np.eye(2), order)


def test_bad_matrix():
    with pytest.raises(InputError, match=r"`A` must be square; got shape \(2, 3\)"):
        eigen_test(np.zeros((2, 3)), 0.5)
    with pytest.raises(InputError, match="`A` must be finite; got 1 NaN"):
        eigen_test(np.array([[np.inf, 0.0], [0.0, 1.0]]), 0.5)
