"""Realised plant and closed-loop index of designs (docs/conventions.md, "performance index")."""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt.fractional.expanded import expand
from fsf_opt.fractional.modal import principal_modes
from fsf_opt.model.problem import initial_covariance
from fsf_opt.realised.evaluate import lqr_bound, objective, realised_loop
from fsf_opt.realised.plant import realised_plant
from fsf_opt.thesis.baseline import lqr_baseline, transform_baseline
from fsf_opt.thesis.lqr import state_space


@pytest.mark.parametrize("name", ["two_dof", "two_dof_viscoelastic", "abe_beam"])
def test_lqr_design_attains_the_bound_on_elastic_plants(name, request):
    p = request.getfixturevalue({"two_dof": "two_dof", "two_dof_viscoelastic": "two_dof_visco",
                                 "abe_beam": "abe"}[name])
    obj = objective(p, lqr_baseline(p).design)
    assert obj["stable"] and obj["ratio"] >= 1 - 1e-9
    if not p.structure.is_viscoelastic:
        assert obj["ratio"] == pytest.approx(1.0, abs=1e-8)
    else:  # LQR of the equivalent C*, K* model on the realised viscoelastic plant
        assert obj["ratio"] == pytest.approx(1.0, abs=1e-4)


def test_thesis_transform_excess_cost_two_dof(two_dof):
    # issue 4 guide: about 1.3 % excess for the thesis's G* (X0 = I, band [0.1, 100], 9 sections)
    obj = objective(two_dof, transform_baseline(two_dof).design)
    assert obj["ratio"] - 1 == pytest.approx(0.0129, abs=0.0005)


def test_modal_plant_is_similar_to_the_physical_one(abe):
    s = abe.structure
    A, B = state_space(s.M, s.K, s.D)
    plant = realised_plant(abe)
    np.testing.assert_allclose(plant.T @ plant.A @ plant.T_inv, A, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(plant.T @ plant.B, B, atol=1e-9 * np.abs(B).max())
    np.testing.assert_allclose(plant.T @ plant.T_inv, np.eye(44), atol=1e-9)
    Qm = plant.weight(abe.Q)
    np.testing.assert_allclose(Qm, np.eye(44), atol=1e-9)  # energy-normalised coordinates


def test_realised_viscoelastic_plant_matches_principal_poles(two_dof_visco):
    plant = realised_plant(two_dof_visco)
    ev = np.linalg.eigvals(plant.A)
    modes = principal_modes(expand(two_dof_visco.structure, two_dof_visco.n))
    for s in modes.s:  # the band [0.1, 100] contains both modes: poles agree to ~1e-3
        assert np.min(np.abs(ev - s)) < 2e-3 * abs(s)


def test_lqr_bound_is_cached_and_positive(two_dof):
    assert lqr_bound(two_dof) == lqr_bound(two_dof) > 0
    loop = realised_loop(two_dof, transform_baseline(two_dof).design.channels)
    n_plant = loop.plant.n
    assert loop.X0.shape == loop.A.shape and loop.A.shape[0] > n_plant  # filters present
    assert not np.any(loop.X0[n_plant:]) and not np.any(loop.Q[n_plant:])  # filters at rest
    # X0 = I in physical coordinates maps back exactly
    phys = loop.plant.T @ loop.X0[:n_plant, :n_plant] @ loop.plant.T.T
    np.testing.assert_allclose(phys, initial_covariance(two_dof), atol=1e-12)
