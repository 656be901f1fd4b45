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
