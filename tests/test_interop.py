"""python-control interop: exported loops, and LQR / H2 cross-checks (issue 5 item 5).

Note: without slycot, ``control.lqr`` and ``control.lyap`` call the same SciPy
solvers as fsf_opt, so the gain comparison checks conventions (transposes, sign of
``u = -G x``, ``R^-1 B' S``) rather than an independent algorithm; the H2 check is
independent (python-control uses the controllability Gramian, fsf_opt the
observability-type cost matrix).
"""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from fsf_opt._errors import InputError  # noqa: E402
from fsf_opt.model.problem import initial_covariance  # noqa: E402
from fsf_opt.realised.evaluate import lqr_bound, realised_loop  # noqa: E402
from fsf_opt.realised.interop import plant_statespace, to_statespace  # noqa: E402
from fsf_opt.realised.lqr_cost import lqr_cost  # noqa: E402
from fsf_opt.realised.performance import closed_loop_cost  # noqa: E402
from fsf_opt.realised.plant import realised_plant  # noqa: E402
from fsf_opt.simulate import simulate_structure_realised  # noqa: E402
from fsf_opt.thesis.baseline import lqr_baseline, reduced_baseline, transform_baseline  # noqa: E402
from fsf_opt.thesis.lqr import lqr, state_space  # noqa: E402


def relnorm(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def assert_same_spectrum(a, b, rtol: float) -> None:
    """Every eigenvalue of one set is within ``rtol * max|b|`` of one of the other."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    dist = np.abs(a[:, None] - b[None, :])
    tol = rtol * np.max(np.abs(b))
    assert np.max(dist.min(axis=0)) <= tol and np.max(dist.min(axis=1)) <= tol


@pytest.mark.parametrize("name", ["two_dof", "abe"])
def test_lqr_gain_matches_python_control(name, request):
    p = request.getfixturevalue(name)
    s = p.structure
    A, B = state_space(s.M, s.K, s.D, s.C)
    ours = lqr(A, B, p.Q, p.R)
    K, S, E = control.lqr(A, B, p.Q, p.R)
    assert relnorm(ours.G, K) < 1e-8
    assert relnorm(ours.S, S) < 1e-8
    assert_same_spectrum(ours.poles, E, 1e-8)


@pytest.mark.parametrize("name", ["two_dof", "abe"])
def test_lqr_bound_matches_python_control(name, request):
    """``J_lqr = trace(S X0)`` on the realised (modal) plant."""
    p = request.getfixturevalue(name)
    plant = realised_plant(p)
    Q, X0 = plant.weight(p.Q), plant.covariance(initial_covariance(p))
    _, S, _ = control.lqr(plant.A, plant.B, Q, p.R)
    J = float(np.sum(S * X0))
    assert abs(lqr_cost(plant.A, plant.B, Q, p.R, X0).J - J) < 1e-8 * J
    assert abs(lqr_bound(p) - J) < 1e-8 * J


CASES = [("two_dof", lqr_baseline), ("two_dof", transform_baseline),
         ("two_dof_visco", lqr_baseline), ("two_dof_visco", transform_baseline),
         ("abe", lqr_baseline)]  # the ABE reduced and transform loops are unstable


@pytest.mark.parametrize(("name", "method"), CASES)
def test_h2_index_matches_python_control(name, method, request):
    """``J`` of closed_loop_cost = ``||T||_2^2`` of the exported performance system and
    ``trace(P X0)`` with ``P`` from ``control.lyap`` (1e-8)."""
    p = request.getfixturevalue(name)
    d = method(p).design
    loop = realised_loop(p, d.channels)
    cost = closed_loop_cost(loop.A, loop.B, loop.C, d.gain, loop.Q, loop.R, loop.X0)
    assert cost.stable
    sys = to_statespace(p, d, inputs="initial", outputs="performance")
    assert abs(control.norm(sys, p=2) ** 2 - cost.J) < 1e-8 * cost.J
    A = loop.closed(d.gain)
    KC = d.gain @ loop.C
    W = loop.Q + KC.T @ loop.R @ KC
    P = control.lyap(A.T, 0.5 * (W + W.T))
    assert abs(float(np.sum(P * loop.X0)) - cost.J) < 1e-8 * cost.J


@pytest.mark.parametrize("method", [reduced_baseline, transform_baseline])
def test_unstable_loop_is_unstable_in_both(abe, method):
    """The thesis ABE reduced and transform designs are unstable on the full model."""
    d = method(abe).design
    loop = realised_loop(abe, d.channels)
    assert not closed_loop_cost(loop.A, loop.B, loop.C, d.gain, loop.Q, loop.R, loop.X0).stable
    assert np.max(control.poles(to_statespace(abe, d)).real) > 0


def test_exported_loop_structure(two_dof):
    d = transform_baseline(two_dof).design
    sys = to_statespace(two_dof, d)
    loop = realised_loop(two_dof, d.channels)
    assert sys.ninputs == 2 and sys.noutputs == 4 and sys.nstates == loop.A.shape[0]
    assert [sys.input_labels, sys.output_labels] == [["f_u1", "f_u2"],
                                                     ["w1", "w2", "u_u1", "u_u2"]]
    assert_same_spectrum(control.poles(sys), np.linalg.eigvals(loop.closed(d.gain)), 1e-10)
    plant = plant_statespace(two_dof)
    assert plant.output_labels == ["w1", "w2", "w1_dot", "w2_dot"]
    assert plant.input_labels == ["u1", "u2"]
    s = two_dof.structure
    A, B = state_space(s.M, s.K, s.D, s.C)
    assert_same_spectrum(control.poles(plant), np.linalg.eigvals(A), 1e-12)
    for kw in ({"inputs": "noise"}, {"outputs": "states"}):
        with pytest.raises(InputError):
            to_statespace(two_dof, d, **kw)


def test_impulse_response_matches_simulation(two_dof):
    """A unit force impulse on actuator u1, from rest, is the free response from
    ``w'(0) = M^-1 D e1`` with the filters at rest (history "released", ``w0 = 0``)."""
    d = transform_baseline(two_dof).design
    t = np.linspace(0, 10, 501)
    resp = control.impulse_response(to_statespace(two_dof, d), T=t, input=0)
    s = two_dof.structure
    v0 = np.linalg.solve(s.M, s.D[:, 0])
    sim = simulate_structure_realised(two_dof, d, None, v0, t)
    y = np.squeeze(resp.outputs)          # (outputs, time)
    np.testing.assert_allclose(y[:2].T, sim.w, atol=1e-9 * np.max(np.abs(sim.w)))
    np.testing.assert_allclose(y[2:].T, sim.u, atol=1e-9 * np.max(np.abs(sim.u)))
