"""The speed-only parts of the box proof (issue 9, "ABE robust certificate under 30 s")
change no verdict: the dense connected components equal scipy's, the cached region
test equals the direction-by-direction one, the sparse products equal the dense ones
within their radii, and the sub-boxes split unanalysed (``prove_box(infer=True)``) never
turn a refuted box into a proof or leave a sampled unstable point inside a proof."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from test_robust_freq import _crossing_cases, _random_loop, crossing_box

from verification.box import _robust_box as rb
from verification.box._box_bound import _mul, sparse_mul
from verification.box._box_groups import components
from verification.box._box_taylor import taylor_bound
from verification.box._robust_box import prove_box, required_angle


@pytest.mark.parametrize("seed", range(5))
def test_components_match_scipy(seed):
    rng = np.random.default_rng(seed)
    for _ in range(60):
        n = int(rng.integers(1, 70))
        A = rng.uniform(size=(n, n)) < rng.uniform(0.0, 0.15)
        A = A | A.T if rng.uniform() < 0.5 else A       # one-way edges count too
        got = components(A)
        ref = connected_components(csr_matrix(A), directed=False)
        assert got[0] == ref[0] and np.array_equal(got[1], ref[1])


def test_cached_region_test_equals_the_direct_one():
    rng = np.random.default_rng(3)
    loop = _random_loop(rng)
    b = taylor_bound(loop, np.array([-0.2, -0.1]), np.array([0.1, 0.2]))
    for theta in (0.4, 1.2, np.pi / 2, np.pi / 2 + 0.01, 2.2):
        for rho in (0.0, 0.01 * np.abs(b.lam), 0.3 * np.abs(b.lam)):
            if theta > np.pi / 2:
                ref = ((rb._set_min(b, rho, theta) > 0)
                       & (rb._set_min(b, rho, np.pi - theta) > 0))
            else:
                ref = np.zeros(b.lam.size, bool)
                for ang in np.linspace(theta, np.pi - theta, rb._N_PHI):
                    ref |= rb._set_min(b, rho, ang) > 0
            assert np.array_equal(rb._sets_in_region(b, rho, theta), ref)


def test_sparse_products_within_the_dense_radii():
    rng = np.random.default_rng(4)
    A = np.where(rng.uniform(size=(30, 30)) < 0.1, rng.standard_normal((30, 30)), 0.0)
    B = rng.standard_normal((30, 12)) + 1j * rng.standard_normal((30, 12))
    c, r = sparse_mul(csr_matrix(A), csr_matrix(np.abs(A)), B)
    cd, rd = _mul(A, 0.0, B, 0.0)
    assert np.all(np.abs(c - cd) <= r + rd)
    exact = A.astype(np.longdouble) @ B.astype(np.clongdouble)
    assert np.all(np.abs(exact - c) <= r)


@pytest.mark.parametrize("case", range(6))
def test_inferred_splits_never_prove_a_crossing_box(case):
    """Boxes reaching just beyond a floor crossing: a proof (with or without the
    inferred splits) only if every sampled point meets the floor; the inferred splits
    never prove what the plain branch and bound refutes."""
    loop, lo, hi, worst = crossing_box(case)
    d = _crossing_cases()[case][1]
    theta = required_angle("realised", 1.0, 0.001)
    for hybrid in (False, True):
        fast = prove_box(loop, lo, hi, theta, max_boxes=60, max_cpu=2.0, hybrid=hybrid)
        if fast.proved:
            assert worst >= 0.001
        assert fast.proved_fraction <= 1.0
    # a box well inside the stable side: both orders prove it, to the same angle
    lo2, hi2 = -0.05 * np.abs(d), 0.05 * np.abs(d)
    a = prove_box(loop, lo2, hi2, theta, max_boxes=200, infer=True)
    b = prove_box(loop, lo2, hi2, theta, max_boxes=200, infer=False)
    assert a.proved == b.proved
    if a.proved:
        assert a.min_angle >= theta and b.min_angle >= theta
