"""Group isolation of Gershgorin disks (verification._box_groups) and the gap scaling:
equal eigenvalues are accounted for as a group, every eigenvalue lies in the shrunk
disks, and a matrix with an eigenvalue outside the region is never passed."""

from __future__ import annotations

import numpy as np
import pytest

from verification._box_bound import BoxBound
from verification._box_groups import group_isolations
from verification._robust_box import _try_box, analyse_box, gap_scaling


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
