"""LMI forms and sign conventions, checked on systems with known eigenvalues.

Each example has eigenvalues placed at ``q*pi/2 +- delta``: the LMI must verify
exactly on the ``+`` side (Matignon 1996).  This pins down the sign conventions
of the Sabatier-Moze-Farges (2010), Lu-Chen (2010) and Moze-Sabatier-Oustaloup
(2007) forms as implemented.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from fsf_opt._errors import InputError
from verification import certify
from verification.eigen._balance import balance, balance_common
from verification.lmi._lmi import lmi_blocks
from verification.lmi._sdp import solve_lmi


def pair(z: complex) -> np.ndarray:
    return np.array([[z.real, z.imag], [-z.imag, z.real]])


def placed(q: float, delta: float, rho: float = 1.5) -> np.ndarray:
    """Eigenvalues rho*exp(+-i(q pi/2 + delta)), a stable pair half-way to pi, -2."""
    half = q * np.pi / 2 + 0.5 * (np.pi - q * np.pi / 2)
    L = sla.block_diag(
        pair(rho * np.exp(1j * (q * np.pi / 2 + delta))), pair(0.4 * np.exp(1j * half)), [[-2.0]]
    )
    T = np.array(
        [
            [1.0, 0.3, -0.2, 0.0, 0.5],
            [0.1, 2.0, 0.0, 0.4, 0.0],
            [0.0, -0.5, 1.0, 0.2, 0.1],
            [0.3, 0.0, 0.1, 0.7, -0.2],
            [0.0, 0.2, 0.0, 0.1, 1.2],
        ]
    )
    return T @ L @ np.linalg.inv(T)


Q_SMALL = [0.1, 0.3, 0.5, 0.7, 0.9, 0.99]
Q_LARGE = [1.0, 1.2, 1.5, 1.8, 1.95]


@pytest.mark.parametrize("q", Q_SMALL)
@pytest.mark.parametrize("form", ["smf", "lu-chen"])
def test_small_order_forms_follow_matignon(q, form):
    for delta, expect in ((0.05, True), (-0.05, False)):
        bal = balance(placed(q, delta))
        res = solve_lmi(bal.mats, q, form=form)
        assert res.verified is expect, (form, q, delta, res.reason)


@pytest.mark.parametrize("q", Q_LARGE)
def test_sector_form_follows_matignon(q):
    for delta, expect in ((0.05, True), (-0.05, False)):
        res = solve_lmi(balance(placed(q, delta)).mats, q, form="sector")
        assert res.verified is expect, (q, delta, res.reason)


@pytest.mark.parametrize("q", [1.0, 1.3, 1.7])
def test_sector_block_eigenvalues_closed_form(q):
    # for lambda = x + iy and X = I the sector LMI has eigenvalues
    # 2(x sin(theta) +- |y| cos(theta)), theta = pi - q pi/2 (Chilali-Gahinet 1996)
    theta = np.pi - q * np.pi / 2
    for psi in (0.5, 1.9, 2.8):
        z = 1.3 * np.exp(1j * psi)
        _, stab, _ = lmi_blocks("sector", q, pair(z), {"X": np.eye(2)})
        ev = np.sort(np.linalg.eigvalsh(stab))
        x, y = z.real, abs(z.imag)
        expect = np.sort([2 * (x * np.sin(theta) + s * y * np.cos(theta)) for s in (1, 1, -1, -1)])
        np.testing.assert_allclose(ev, expect, atol=1e-12)
        # largest eigenvalue = -2 rho sin(angular margin)
        assert ev[-1] == pytest.approx(-2 * 1.3 * np.sin(psi - q * np.pi / 2), abs=1e-12)


def test_certificate_maps_back_to_the_original_matrix():
    q = 0.5
    D = np.diag([1e-3, 1.0, 1e2, 10.0, 1e3])
    A = D @ placed(q, 0.2) @ np.linalg.inv(D) * 37.0  # badly scaled, large norm
    cert = certify(A, q, method="sdp")
    assert cert.verdict == "certified"
    n = A.shape[0]
    X = cert.X
    Xr, Xi = X[:n, :n], X[n:, :n]
    phi = (1 - q) * np.pi / 2
    Q = np.cos(phi) * Xr - np.sin(phi) * Xi
    Lmat = A @ Q + Q.T @ A.T
    # congruence-invariant tests on the original coordinates
    np.linalg.cholesky(X)
    np.linalg.cholesky(-Lmat)


def test_balancing_is_exact():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 6)) * np.logspace(-4, 4, 6)[:, None]
    bal = balance(A)
    T, c = bal.T, bal.c
    assert np.array_equal(T @ bal.mats[0], c * (A @ T))
    assert np.log2(c) == np.round(np.log2(c))
    nz = T[T != 0]
    assert nz.size == 6 and np.all(np.log2(np.abs(nz)) % 1 == 0)
    common = balance_common([A, A.T @ A])
    assert np.array_equal(common.T @ common.mats[0], common.c * (A @ common.T))


def test_solver_iteration_limit_is_inconclusive():
    A = placed(0.5, 0.3)
    cert = certify(A, 0.5, method="sdp", solver_options={"max_iter": 1})
    assert cert.stable
    assert cert.verdict == "inconclusive"
    assert not cert.certified
    assert cert.solver_status not in (None, "optimal")
    assert "status" in cert.reason and cert.solver_status in cert.reason


def test_inaccurate_status_is_inconclusive():
    # unattainable tolerances: Clarabel stops "almost solved" -> optimal_inaccurate
    opts = {"tol_gap_abs": 1e-16, "tol_gap_rel": 1e-16, "tol_feas": 1e-16}
    cert = certify(placed(0.5, 0.3), 0.5, method="sdp", solver_options=opts)
    assert cert.stable and cert.verdict == "inconclusive"
    assert cert.solver_status == "optimal_inaccurate"
    assert "optimal_inaccurate" in cert.reason


def test_solver_exception_is_inconclusive_not_a_crash():
    A = placed(1.5, 0.3)
    cert = certify(A, 1.5, method="sdp", solver_options={"no_such_clarabel_option": 3})
    assert cert.stable and cert.verdict == "inconclusive"
    assert "raised" in cert.reason


def test_unstable_never_certified_even_with_explicit_sdp():
    A = placed(0.5, -0.3)
    cert = certify(A, 0.5, method="sdp")
    assert cert.verdict == "unstable" and not cert.certified
    assert cert.method == "eigen test"
    assert cert.unstable_eigenvalues.size == 2


def test_auto_skips_lmi_for_unstable():
    cert = certify(placed(1.2, -0.2), 1.2)
    assert cert.verdict == "unstable"
    assert cert.details["attempts"] == []


@pytest.mark.parametrize(
    ("A", "order", "match"),
    [
        (np.ones((3, 4)), 0.5, r"`A` must be square; got shape \(3, 4\)"),
        (np.array([[1.0, np.nan], [0.0, 1.0]]), 0.5, "`A` must be finite"),
        (np.eye(2), 0.0, r"`order` must lie in \(0, 2\)"),
        (np.eye(2), 2.0, r"`order` must lie in \(0, 2\)"),
        (np.eye(2), -1.0, r"`order` must lie in \(0, 2\)"),
        (np.eye(2), "half", "`order` must be a real number"),
        (np.eye(2) * 1j, 0.5, "`A` must be real"),
        ([[1.0, 2.0], [3.0]], 0.5, "`A` must be"),
        (np.zeros((0, 0)), 0.5, "`A` must be non-empty"),
    ],
)
def test_bad_inputs_raise_input_error(A, order, match):
    with pytest.raises(InputError, match=match):
        certify(A, order)


def test_bad_options_raise_input_error():
    with pytest.raises(InputError, match="`method` must be one of"):
        certify(np.eye(2), 0.5, method="magic")
    with pytest.raises(InputError, match="'lu-chen' needs 0 < order < 1"):
        certify(-np.eye(2), 1.5, method="lu-chen")
    with pytest.raises(InputError, match="`rel_margin`"):
        certify(-np.eye(2), 0.5, rel_margin=-1.0)
    with pytest.raises(InputError, match="`solver_options` must be a mapping"):
        certify(-np.eye(2), 0.5, solver_options=[("max_iter", 3)])


def test_import_is_cheap():
    import subprocess
    import sys

    code = "import sys, verification; print('cvxpy' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=str(__import__("pathlib").Path(__file__).parents[1]),
    )
    assert out.stdout.strip() == "False"
