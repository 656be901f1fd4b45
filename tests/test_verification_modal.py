"""Modal certificate: block-diagonal LMI certificate plus a perturbation bound.

The 400-state case is the issue-3 scale target (a 50-element beam loop has
408 ideal-loop states; "under 60 s").  The test system is the commensurate
order-1/2 form of a lightly damped spring-mass chain,
``z = (x, D^1/2 x, x', D^3/2 x)``, whose eigenvalues ``lambda = s^(1/2)`` sit
``asin(zeta)/2`` rad from the sector boundary: 1e-6 rad and below here.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.linalg as sla

from verification import certify
from verification.eigen._balance import balance
from verification.modal._modal import modal_certificate


def chain_fractional(ndof: int, alpha: float) -> np.ndarray:
    """D^(1/2) z = A z for x'' + alpha x' + K x = 0, K the free-fixed chain Laplacian."""
    K = 2 * np.eye(ndof) - np.eye(ndof, k=1) - np.eye(ndof, k=-1)
    Z, I = np.zeros((ndof, ndof)), np.eye(ndof)
    return np.block([[Z, I, Z, Z], [Z, Z, I, Z], [Z, Z, Z, I], [-K, Z, -alpha * I, Z]])


def pair(z: complex) -> np.ndarray:
    return np.array([[z.real, z.imag], [-z.imag, z.real]])


def similar(L: np.ndarray, rng: np.random.Generator, cond: float = 10.0) -> np.ndarray:
    n = L.shape[0]
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = Q1 @ np.diag(np.logspace(0, np.log10(cond), n)) @ Q2
    return T @ L @ np.linalg.inv(T)


def test_400_state_lightly_damped_chain_certified(capsys):
    A = chain_fractional(100, 4e-6)
    t0 = time.perf_counter()
    cert = certify(A, 0.5)
    wall = time.perf_counter() - t0
    assert cert.verdict == "certified"
    assert cert.method == "modal blocks + perturbation bound"
    assert 1e-7 < cert.margin_rad < 1e-6
    assert cert.checks["E_bound"] <= cert.checks["E_bound_threshold"]
    with capsys.disabled():
        print(
            f"\n[modal] n=400 chain, margin {cert.margin_rad:.2e} rad: {cert.verdict} in "
            f"{wall:.2f} s (E bound {cert.checks['E_bound']:.2e}, smallest block margin "
            f"{cert.checks['block_margin_min']:.2e})"
        )


@pytest.mark.parametrize("q", [0.5, 1.0, 1.5])
def test_400_state_block_system_with_1e6_rad_margins(q, capsys):
    rng = np.random.default_rng(7)
    blocks = []
    for _ in range(200):
        delta = 10 ** rng.uniform(-6, -2)
        blocks.append(pair(10 ** rng.uniform(0, 2) * np.exp(1j * (q * np.pi / 2 + delta))))
    A = similar(sla.block_diag(*blocks), rng)
    t0 = time.perf_counter()
    cert = certify(A, q)
    wall = time.perf_counter() - t0
    assert cert.verdict == "certified"
    with capsys.disabled():
        print(
            f"\n[modal] n=400 blocks q={q}, margin {cert.margin_rad:.2e} rad: {cert.verdict} "
            f"in {wall:.2f} s"
        )


def test_88_state_loop_reports_residual_and_margins():
    A = chain_fractional(22, 1e-4)  # 88 states, like the ABE loop
    cert = certify(A, 0.5, method="modal")
    assert cert.verdict == "certified"
    c = cert.checks
    # the rigorous bound dominates the computed residual
    assert c["E_bound"] >= c["offblock_residual_computed"]
    assert c["E_bound"] < 1e-9 < c["block_margin_min"]
    assert c["n_blocks"] == 44 and c["largest_block"] == 2


def test_destabilised_chain_is_unstable():
    A = chain_fractional(100, 4e-6)
    A[-100:, 100:200] = 1e-3 * np.eye(100)  # positive D^(1/2) feedback
    cert = certify(A, 0.5)
    assert cert.verdict == "unstable" and cert.unstable_eigenvalues.size > 0


def test_modal_never_verifies_an_unstable_block():
    rng = np.random.default_rng(1)
    q = 0.5
    L = sla.block_diag(pair(np.exp(1j * (q * np.pi / 2 - 1e-3))), pair(2j - 1), [[-1.0]])
    res = modal_certificate(balance(similar(L, rng)).mats[0], q)
    assert not res.verified and "no certificate" in res.reason


def test_margin_below_rounding_is_inconclusive():
    q = 1.0
    L = sla.block_diag(*[pair(np.exp(1j * (np.pi / 2 + 1e-14))) for _ in range(3)], [[-1.0]])
    A = similar(L, np.random.default_rng(2))
    cert = certify(A, q, method="modal")
    assert cert.verdict in ("inconclusive", "unstable")
    assert not cert.certified


@pytest.mark.parametrize(
    "name",
    ["jordan-real", "jordan-complex", "repeated-pair", "jordan3-in-300"],
)
def test_clusters_and_defective_blocks(name):
    rng = np.random.default_rng(3)
    q = 0.5
    z = 2 * np.exp(1j * (q * np.pi / 2 + 0.2))
    if name == "jordan-real":
        L = np.array([[-1.0, 1, 0], [0, -1, 1], [0, 0, -1]])
    elif name == "jordan-complex":
        L = np.block([[pair(z), np.eye(2)], [np.zeros((2, 2)), pair(z)]])
    elif name == "repeated-pair":
        L = sla.block_diag(pair(z), pair(z), pair(z), pair(1.5 * z))
    else:
        blocks = [pair(3 * np.exp(1j * (q * np.pi / 2 + 1e-3 * (k + 1)))) for k in range(150)]
        L = sla.block_diag(*blocks, [[-1.0, 1, 0], [0, -1, 1], [0, 0, -1]])
    cert = certify(similar(L, rng), q, method="modal")
    assert cert.verdict == "certified", cert.reason


def test_large_defective_cluster_is_decided_soundly():
    """15 identical complex Jordan blocks 1e-5 rad inside the sector: one defective cluster
    of 60 eigenvalues, beyond the SDP size of the cluster blocks.  The truth (stable, exact
    margin 1e-5 rad) sits near the floating-point limit of a defective cluster, so either
    honest verdict is accepted: inconclusive (naming the block limit) or certified with a
    margin no larger than the true one; never unstable."""
    q = 0.5
    z = np.exp(1j * (q * np.pi / 2 + 1e-5))
    J = np.block([[pair(z), np.eye(2)], [np.zeros((2, 2)), pair(z)]])
    A = similar(sla.block_diag(*([J] * 15)), np.random.default_rng(4))
    cert = certify(A, q, method="modal")
    assert cert.verdict in ("inconclusive", "certified"), cert.verdict
    if cert.verdict == "inconclusive":
        assert cert.stable and "max_block" in cert.reason
    else:
        assert 0 < cert.margin_rad <= 1e-5 * (1 + 1e-6)
