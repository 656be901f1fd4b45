"""The second-order box bound (verification.box._box_taylor): every eigenvalue of ``A(q)``
lies in its Gershgorin sets at sampled points, the proof still refutes nothing wrongly,
and the Monte-Carlo evidence does not depend on the Dask scheduler."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import problem_from_dict
from fsf_opt.model.uncertainty import scaling_box
from verification.box._affine_loop import loops_for
from verification.box._box_taylor import _inv_bound, taylor_bound
from verification.box._robust_box import analyse_box, prove_box, required_angle
from verification.robust._robust_cert import monte_carlo

BASE = {
    "structure": {"kind": "matrices", "M": [[0.5, 0.0], [0.0, 0.5]],
                  "K": [[6.0, -2.0], [-2.0, 6.0]], "D": [[1.0], [0.0]],
                  "dof_labels": ["w1", "w2"], "actuator_labels": ["u1"]},
    "weights": {"R": 1.0},
}


@pytest.fixture(scope="module")
def setup():
    p = problem_from_dict(BASE, name="two_dof_t")
    d = Design(problem="x", method="user", channels=[("w1", "0"), ("w1", "1")],
               gain=[[-4.0, 1.0]])
    unc = scaling_box(p.structure, 10.0)
    return p, d, unc


@pytest.mark.parametrize("kind", ["ideal", "realised"])
def test_eigenvalues_lie_in_the_second_order_sets(setup, kind):
    p, d, unc = setup
    loop = loops_for(p, d, unc, kind)[kind]
    lo, hi = unc.box()
    b = taylor_bound(loop, lo, hi)
    assert b.ok and b.psi is not None
    an = analyse_box(b)
    rng = np.random.default_rng(1)
    for q in rng.uniform(lo, hi, size=(40, lo.size)):
        delta = q - 0.5 * (lo + hi)
        centre = b.lam + b.phi @ delta + np.einsum("ikl,k,l->i", b.psi, delta, delta)
        rad = an.plain + b.zdiag
        for ev in np.linalg.eigvals(loop.matrix(q)):
            assert np.any(np.abs(ev - centre) <= rad * (1 + 1e-9) + 1e-12), (q, ev)


def test_inverse_bound_perron_tail():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (30, 30)) * 0.04
    bnd = _inv_bound(np.abs(X))
    assert bnd is not None
    assert np.all(np.abs(np.linalg.inv(np.eye(30) + X)) <= bnd)
    assert _inv_bound(np.full((4, 4), 0.5)) is None


def test_second_order_proves_and_refutes(setup):
    p, d, unc = setup
    lo, hi = unc.box()
    loop = loops_for(p, d, unc, "ideal")["ideal"]
    th = required_angle("ideal", loop.order, 0.0)
    r2 = prove_box(loop, lo, hi, th, max_boxes=400, second_order=True)
    r1 = prove_box(loop, lo, hi, th, max_boxes=400, second_order=False)
    assert r2.proved and r1.proved and r2.proved_boxes >= 1
    k = unc.parameters[1]
    bad = replace(unc, parameters=(unc.parameters[0], replace(k, low=0.6, high=0.9)))
    rb = prove_box(loops_for(p, d, bad, "ideal")["ideal"], *bad.box(), th, max_boxes=60)
    assert not rb.proved   # s_crit = 0.75 lies inside: no proof may close


def test_monte_carlo_same_on_every_scheduler(setup):
    p, d, unc = setup
    loops = loops_for(p, d, unc, "both")
    lo, hi = unc.box()
    a = monte_carlo(loops, lo, hi, 50, 3, scheduler="serial")
    b = monte_carlo(loops, lo, hi, 50, 3)
    assert a == b


def _reference_decoupled(lam, Phi, Psi, Z, w):
    """The second-order sums pair by pair, every product with its own rounding radius
    (the definition the factored products of ``_box_second.second_order`` must bound)."""
    from verification.box._box_bound import _U, _mul
    from verification.box._box_taylor import _decoupling

    n, K = lam.size, len(Phi)
    S, _, dec = _decoupling(lam, Phi, w)
    psi = np.zeros((n, K, K), complex)
    P2bar, C2, rnd, Dbar = (np.zeros((n, n)) for _ in range(4))
    for k in range(K):
        for l in range(K):
            ww = w[k] * w[l]
            a, ea = _mul(Phi[k], 0.0, S[l], 0.0)
            b, eb = _mul(S[l], 0.0, Phi[k], 0.0)
            d, ed = _mul(S[k], 0.0, np.where(dec, Phi[l], 0.0), 0.0)
            comm = a - b
            C2 += ww * (np.abs(comm) + 2 * _U * (np.abs(a) + np.abs(b)))
            p2 = comm + d + Psi.get((k, l), 0.0)
            rnd += ww * (ea + eb + ed + 4 * _U * (np.abs(p2) + np.abs(d) + np.abs(comm)))
            psi[:, k, l] = np.diag(p2)
            P2bar += ww * np.abs(p2)
            Dbar += ww * (np.abs(d) + ed)
    return psi, P2bar, C2, rnd, Dbar


@pytest.mark.parametrize("seed", range(6))
def test_factored_products_match_the_pairwise_sums(seed):
    """The second-order products through the rank-``N`` factors ``Phi_k = fl(WL Y_k)``
    (:mod:`verification.box._box_second`) give the pairwise values (to rounding), and their
    radii cover both the pairwise radii and the error against the products evaluated in
    extended precision (the floating-point ``Phi_k`` and ``S_l`` taken as exact)."""
    import verification.box._box_taylor as bt
    from verification.box._box_second import second_order

    rng = np.random.default_rng(seed)
    n, N, K = 12, 4, 3
    lam = -10.0 ** rng.uniform(-1, 1, n) + 1j * rng.uniform(-30, 30, n)
    lam[1] = lam[0] + 1e-6                                  # a clustered pair
    c = lambda *sh: rng.standard_normal(sh) + 1j * rng.standard_normal(sh)  # noqa: E731
    WL = c(n, N)
    Y = [c(N, n) * 10.0 ** rng.uniform(-2, 2) for _ in range(K)]
    Phi = [WL @ y for y in Y]
    Psi = {(1, l): 0.1 * c(n, n) for l in range(K)}
    w = 10.0 ** rng.uniform(-4, -2, K)
    Z = 1e-9 * np.abs(c(n, n))
    psi, P2bar, C2, rnd, Dbar = _reference_decoupled(lam, Phi, Psi, Z, w)
    S, _, dec = bt._decoupling(lam, Phi, w)
    assert not dec[0, 1]                                    # the pair stays coupled
    got_psi, got_P2, got_C2, _, got_D, eC2, e_rnd, eD = second_order(WL, Y, Phi, S, dec,
                                                                     Psi, w)
    assert np.allclose(got_psi, psi, rtol=1e-12, atol=1e-14 * np.abs(psi).max())
    for new, ref in ((got_P2, P2bar), (got_C2, C2), (got_D, Dbar)):
        assert np.allclose(new, ref, rtol=1e-6, atol=1e-13 * ref.max())
    assert np.all(e_rnd >= rnd * (1 - 1e-14))
    # against extended precision: |exact| <= computed + radius, entrywise
    L = np.clongdouble
    Pe = [P.astype(L) for P in Phi]
    Se = [x.astype(L) for x in S]
    C2x, Dx, rx = (np.zeros((n, n), np.longdouble) for _ in range(3))
    for k in range(K):
        for l in range(K):
            ww = w[k] * w[l]
            comm = Pe[k] @ Se[l] - Se[l] @ Pe[k]
            d = Se[k] @ np.where(dec, Pe[l], 0)
            p2 = comm + d + Psi.get((k, l), np.zeros((n, n))).astype(L)
            C2x += ww * np.abs(comm)
            Dx += ww * np.abs(d)
            rx[np.arange(n), np.arange(n)] += ww * np.abs(p2.diagonal() - got_psi[:, k, l])
    assert np.all(C2x <= got_C2 + eC2)
    assert np.all(Dx <= got_D + eD)
    # the centre motion: sum_kl w_k w_l |psi_kl exact - computed| <= diag(rnd)
    assert np.all(rx.diagonal() <= np.diag(e_rnd))