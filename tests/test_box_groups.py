"""Group isolation of Gershgorin disks (verification.box._box_groups) and the gap scaling:
equal eigenvalues are accounted for as a group, every eigenvalue lies in the shrunk
disks, and a matrix with an eigenvalue outside the region is never passed."""

from __future__ import annotations

import numpy as np
import pytest

from verification.box._box_bound import BoxBound
from verification.box._box_groups import group_isolations
from verification.box._robust_box import _try_box, analyse_box, gap_scaling


def _bound(B: np.ndarray) -> BoxBound:
    """The exact Gershgorin data of one matrix (a box of width zero)."""
    n = B.shape[0]
    off = np.abs(B - np.diag(np.diag(B)))
    return BoxBound(lam=np.diag(B).astype(complex), phi=np.zeros((n, 1), complex),
                    w=np.zeros(1), zdiag=np.zeros(n), off=off)


def _matrix(rng, lam, eps):
    n = lam.size
    E = eps * (rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n)))
    # strong one-way coupling (large rows, tiny columns), as in the realised loop
    E[-2:, :] *= 1e3
    E[:, -2:] *= 1e-3
    np.fill_diagonal(E, 0.0)
    return np.diag(lam) + E


def test_equal_eigenvalues_are_isolated_as_a_group():
    rng = np.random.default_rng(0)
    lam = np.array([-1.0 + 5j, -1.0 - 5j, -2.0 + 9j, -2.0 - 9j, -0.5, -0.5, -0.5], complex)
    B = _matrix(rng, lam, 1e-4)
    b = _bound(B)
    an = analyse_box(b)
    assert not np.isfinite(an.iso[-3:]).any()          # equal: never isolated one by one
    assert an.groups, "the triple must be accounted for as a group"
    ev = np.linalg.eigvals(B)
    for gi in an.groups:
        for comp in np.flatnonzero(gi.comp_ok):
            idx = np.flatnonzero(an.labels == comp)
            dist = np.abs(ev[:, None] - b.lam[None, idx])
            inside = np.any(dist <= gi.rad[idx][None, :] * (1 + 1e-9), axis=1)
            assert inside.sum() == idx.size                # exactly |P| eigenvalues
    assert an.passes(np.pi / 2)[0]


@pytest.mark.parametrize("seed", range(40))
def test_never_passes_with_an_eigenvalue_outside(seed):
    rng = np.random.default_rng(seed)
    n = 6
    lam = -10.0 ** rng.uniform(-1, 1, n) + 1j * rng.uniform(-3, 3, n)
    lam[:3] = lam[0]                                       # a triple
    B = _matrix(rng, lam, 10.0 ** rng.uniform(-3, 0))
    theta = np.pi / 2 + rng.uniform(0, 0.3)
    ev = np.linalg.eigvals(B)
    outside = np.any(np.abs(np.angle(ev)) < theta - 1e-9)
    _, ok, _ = _try_box(_bound(B), theta)
    if outside:
        assert not ok, (seed, ev)


def test_gap_scaling_is_positive_and_finite():
    rng = np.random.default_rng(3)
    lam = np.array([-1.0 + 5j, -1.0 - 5j, -0.5, -0.5, -0.2], complex)
    b = _bound(_matrix(rng, lam, 1e-3))
    d = gap_scaling(b, np.pi / 2)
    assert np.all(np.isfinite(d)) and np.all(d > 0)


def test_no_groups_without_a_multi_disk_component():
    O = np.zeros((3, 3))
    d = np.full((3, 3), 10.0)
    assert group_isolations(O, O.sum(1), d, np.arange(3)) == []


def _reference_groups(O, r, d, labels):
    """The plain loops over every partition and scaling (the definition)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from verification.box._box_groups import T_GROUPS

    n = r.size
    ncomp = int(labels.max()) + 1
    multi = np.bincount(labels, minlength=ncomp) > 1
    same_plain = labels[:, None] == labels[None, :]
    out = []
    for tp in T_GROUPS:
        close = d <= tp * (r[:, None] + r[None, :])
        np.fill_diagonal(close, False)
        ng, g = connected_components(csr_matrix(close), directed=False)
        member = np.zeros((n, ng))
        member[np.arange(n), g] = 1.0
        Og = O @ member
        inner, into_T = Og[np.arange(n), g], Og[:, g].T
        other = g[:, None] != g[None, :]
        rad = np.full(n, np.inf)
        for t in T_GROUPS:
            rad_t = inner + t * (r - inner)
            sep = d > rad_t[:, None] + r[None, :] + (1.0 / t - 1.0) * into_T
            iso = np.ones(ng, bool)
            np.logical_and.at(iso, g, np.all(sep | ~other, axis=1))
            rad = np.where(iso[g], rad_t, rad)
        clash = other & same_plain & (d <= rad[:, None] + rad[None, :])
        ok = np.isfinite(rad) & ~np.any(clash, axis=1)
        comp_ok = np.ones(ncomp, bool)
        np.logical_and.at(comp_ok, labels, ok)
        comp_ok &= multi
        if comp_ok.any():
            out.append((tp, ng < n, rad, comp_ok))
    return out


@pytest.mark.parametrize("seed", range(30))
def test_group_isolations_match_the_plain_loops(seed):
    """The vectorised partitions give exactly the results of the plain loops, less the
    repeats and the all-singleton partitions (which the single-disk isolations cover)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 14))
    lam = -10.0 ** rng.uniform(-1, 1, n) + 1j * rng.uniform(-3, 3, n)
    k = int(rng.integers(0, 4))
    lam[:k] = lam[0]
    b = _bound(_matrix(rng, lam, 10.0 ** rng.uniform(-4, -1)))
    an = analyse_box(b)
    r = b.off.sum(axis=1)
    d = np.abs(b.lam[:, None] - b.lam[None, :])
    got = group_isolations(b.off, r, d, an.labels)
    ref = _reference_groups(b.off, r, d, an.labels)
    for gi in got:
        assert any(np.array_equal(gi.rad, rad) and np.array_equal(gi.comp_ok, ok)
                   for _, _, rad, ok in ref)
    for _, grouped, rad, ok in ref:
        found = any(np.array_equal(gi.rad, rad) and np.array_equal(gi.comp_ok, ok)
                    for gi in got)
        assert found or not grouped
        if not grouped:   # singletons: every such component already isolated disk by disk
            assert np.all(an.iso <= rad)
