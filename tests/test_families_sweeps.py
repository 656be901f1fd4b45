"""Problem families, Newton-Kleinman CARE, parameter perturbations and Dask sweeps."""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt import InputError, ProblemFileError
from fsf_opt.model.perturb import polytope_vertices, sample_scalings, scaled_problem
from fsf_opt.model.problem import load_problem
from fsf_opt.optimise.sweep import run_sweep, task_seeds
from fsf_opt.thesis.lqr import care_newton


def test_families_instantiate_at_a_size():
    beam = load_problem("cantilever_beam:30")
    assert beam.structure.n_dof == 62 and beam.name == "cantilever_beam:30"
    assert beam.baseline["sensors"] == ["y16", "y31"] and beam.structure.D[30, 0] == 1.0
    assert len(beam.candidates) == 31 and all(c.startswith("y") for c in beam.candidates)
    chain = load_problem("pad_chain:7")
    assert chain.structure.n_dof == 7 and chain.structure.is_viscoelastic
    assert np.allclose(np.diag(chain.structure.K_V), 0.1)
    assert load_problem("pad_chain").structure.n_dof == 10  # the family default


@pytest.mark.parametrize("name, err", [("pad_chain:1", InputError), ("pad_chain:501", InputError),
                                       ("two_dof:5", ProblemFileError),
                                       ("pad_chain:abc", ProblemFileError)])
def test_family_sizes_are_checked(name, err):
    with pytest.raises(err):
        load_problem(name)


def test_newton_kleinman_matches_schur_care():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(6, 6)) - 3 * np.eye(6)
    B = rng.normal(size=(6, 2))
    Q, R = np.eye(6), np.diag([1.0, 2.0])
    from scipy.linalg import solve_continuous_are

    S = care_newton(A, B, Q, R, np.zeros((2, 6)))
    np.testing.assert_allclose(S, solve_continuous_are(A, B, Q, R), rtol=1e-9, atol=1e-11)
    from fsf_opt import NotStabilisableError

    with pytest.raises(NotStabilisableError, match="stabilising initial gain"):
        care_newton(A + 10 * np.eye(6), B, Q, R, np.zeros((2, 6)))


def test_lqr_on_a_wide_band_beam_uses_the_fallback():
    # 50 elements: frequencies from 12 to 1.8e6 rad/s; the Schur CARE cannot reorder
    from fsf_opt.thesis.baseline import lqr_baseline

    p = load_problem("cantilever_beam:50")
    res = lqr_baseline(p).lqr
    assert np.max(res.poles.real) < 0
    from fsf_opt.thesis.lqr import state_space

    A, B = state_space(p.structure.M, p.structure.K, p.structure.D, p.structure.C)
    resid = A.T @ res.S + res.S @ A - res.S @ B @ res.G + p.Q
    assert np.linalg.norm(resid) <= 1e-6 * np.linalg.norm(p.Q)
    np.testing.assert_allclose(res.G, np.linalg.solve(p.R, B.T @ res.S), rtol=1e-9)


def test_perturbations(two_dof_visco):
    verts = polytope_vertices(two_dof_visco, 10)
    assert len(verts) == 8 and {v["K_V"] for v in verts} == {0.9, 1.1}
    s = sample_scalings(two_dof_visco, 10, 5, seed=1)
    assert s == sample_scalings(two_dof_visco, 10, 5, seed=1)
    assert all(0.9 <= x <= 1.1 for d in s for x in d.values())
    q = scaled_problem(two_dof_visco, {"M": 1.1, "K": 0.9, "K_V": 1.05})
    np.testing.assert_allclose(q.structure.M, 1.1 * two_dof_visco.structure.M)
    np.testing.assert_allclose(q.structure.K_V, 1.05 * two_dof_visco.structure.K_V)
    with pytest.raises(InputError, match="--robust"):
        polytope_vertices(two_dof_visco, 150)


def _draw(seed: int) -> float:
    return float(np.random.default_rng(seed).normal())


def test_sweep_on_dask_equals_serial():
    seeds = task_seeds(11, 12)
    serial = run_sweep(_draw, seeds, scheduler="serial")
    assert run_sweep(_draw, seeds) == serial                      # local threads
    assert run_sweep(_draw, seeds, scheduler="synchronous") == serial
    done = []
    assert run_sweep(_draw, seeds, progress=lambda d, t: done.append((d, t))) == serial
    assert done[-1] == (12, 12)


def test_sweep_on_a_local_cluster_equals_serial():
    distributed = pytest.importorskip("distributed")
    seeds = task_seeds(5, 6)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=":0") as cluster:
        assert run_sweep(_draw, seeds, scheduler=cluster.scheduler_address) == \
            run_sweep(_draw, seeds, scheduler="serial")


def test_bad_scheduler_address_is_a_one_line_error():
    with pytest.raises(InputError, match="cannot connect to the Dask scheduler"):
        run_sweep(_draw, [1], scheduler="tcp://127.0.0.1:9", connect_timeout=1.0)
    with pytest.raises(InputError, match="`scheduler` must be"):
        run_sweep(_draw, [1], scheduler="bogus")
