"""The second-order box bound (verification._box_taylor): every eigenvalue of ``A(q)``
lies in its Gershgorin sets at sampled points, the proof still refutes nothing wrongly,
and the Monte-Carlo evidence does not depend on the Dask scheduler."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import problem_from_dict
from fsf_opt.model.uncertainty import scaling_box
from verification._affine_loop import loops_for
from verification._box_taylor import _inv_bound, taylor_bound
from verification._robust_box import analyse_box, prove_box, required_angle
from verification._robust_cert import monte_carlo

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
    (the definition the side-by-side products of ``_second_order`` must bound)."""
    from verification._box_bound import _U, _mul
    from verification._box_taylor import _decoupling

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
def test_side_by_side_products_match_the_pairwise_sums(seed):
    """``_decoupled`` with the products of one ``k`` side by side and the rounding radii in
    closed form gives the pairwise values (to rounding) and never smaller radii."""
    import verification._box_taylor as bt

    rng = np.random.default_rng(seed)
    n, K = 12, 3
    lam = -10.0 ** rng.uniform(-1, 1, n) + 1j * rng.uniform(-30, 30, n)
    lam[1] = lam[0] + 1e-6
    c = lambda: rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))  # noqa: E731
    Phi = [c() for _ in range(K)]
    Psi = {(1, l): 0.1 * c() for l in range(K)}
    w = 10.0 ** rng.uniform(-4, -2, K)
    Z = 1e-9 * np.abs(c())
    psi, P2bar, C2, rnd, Dbar = _reference_decoupled(lam, Phi, Psi, Z, w)
    got = bt._second_order(Phi, *bt._decoupling(lam, Phi, w)[::2], Psi, w)
    assert np.allclose(got[0], psi, rtol=1e-12, atol=1e-15 * np.abs(psi).max())
    for new, ref in ((got[1], P2bar), (got[2], C2), (got[4], Dbar)):
        assert np.allclose(new, ref, rtol=1e-6, atol=1e-13 * ref.max())
    S, _, dec = bt._decoupling(lam, Phi, w)
    Sbar = sum(wk * np.abs(x) for wk, x in zip(w, S, strict=True))
    Odec = sum(wk * np.abs(np.where(dec, P, 0.0)) for wk, P in zip(w, Phi, strict=True))
    eC2, e_rnd, eD = bt._second_rounding(Phi, Sbar, Odec, got[3], w)
    # never below the pairwise radii (up to the rounding of the other evaluation order)
    assert np.all(got[2] + eC2 >= C2 * (1 - 1e-14))
    assert np.all(e_rnd >= rnd)
    assert np.all(got[4] + eD >= Dbar * (1 - 1e-14))
