"""The modal Nyquist certificate (verification.nyquist._nyquist*) against the dense certificates.

Small beams with modal damping (``with_modal_damping``, as ``[weights] damping_ratio``
builds it) are certified both ways: the verdicts agree, the dense least damping ratio lies
in the proved bracket, the winding count equals the number of dense unstable poles, and a
sharp resonance missed by a coarse grid is still counted (adaptive refinement).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fsf_opt import InputError
from fsf_opt.fractional.design import Design, ideal_loop_matrix
from fsf_opt.model.problem import load_problem
from fsf_opt.model.problem_sections import with_modal_damping
from fsf_opt.model.rolloff import RollOff
from fsf_opt.model.structure import Structure
from fsf_opt.realised.evaluate import realised_loop
from verification.design import certify_design
from verification.nyquist import _nyquist
from verification.nyquist._nyquist_cert import METHOD, modal_loop


def _damped(problem, zeta, **changes):
    s = with_modal_damping(problem.structure, zeta)
    return dataclasses.replace(problem, structure=s, damping_ratio=zeta, **changes)


@pytest.fixture(scope="module")
def beam():
    """14-DOF cantilever, 2 % modal damping, one actuator."""
    return _damped(load_problem("cantilever_beam:6"), 0.02)


@pytest.fixture(scope="module")
def beam2():
    """18-DOF cantilever, 1.5 % modal damping, two actuators, roll-off on the channels."""
    p = load_problem("cantilever_beam:8")
    s = p.structure
    D = np.zeros((s.n_dof, 2))
    D[s.dof_index("y4"), 0] = D[s.dof_index("y9"), 1] = 1.0
    s2 = Structure(M=s.M, K=s.K, D=D, dof_labels=s.dof_labels, actuator_labels=("a", "b"),
                   name="beam2")
    return dataclasses.replace(_damped(dataclasses.replace(p, structure=s2), 0.015),
                               rolloff=RollOff(3000.0, 2))


def _design(problem, channels, gain):
    return Design(problem=problem.name, method="user",
                  channels=[{"dof": d, "order": o} for d, o in channels], gain=gain)


def _dense_poles(problem, design, kind):
    """Physical closed-loop poles by dense eigenvalues (principal sheet for ideal)."""
    if kind == "ideal":
        A, m = ideal_loop_matrix(problem, design)
        lam = np.linalg.eigvals(A)
        return lam[np.abs(np.angle(lam)) < np.pi / m] ** m
    return np.linalg.eigvals(realised_loop(problem, design.channels).closed(design.gain))


def _zeta(s):
    return -s.real / np.abs(s)


CASES = [
    ("beam", [("y6", "1")], [[1.0]]),
    ("beam", [("y6", "1/2")], [[1.0]]),
    ("beam", [("y6", "1")], [[-0.05]]),
    ("beam2", [("y4", "1"), ("y9", "1/2")], [[0.5, 0.0], [0.0, 0.3]]),
    ("beam2", [("y4", "3/2"), ("th9", "0")], [[0.02, -0.5], [0.1, 0.3]]),
]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_agrees_with_the_dense_certificates(case, request):
    name, channels, gain = CASES[case]
    problem = request.getfixturevalue(name)
    design = _design(problem, channels, gain)
    ny = certify_design(problem, design, loop="both", nyquist=True)
    dense = certify_design(problem, design, loop="both", nyquist=False)
    for kind in ("ideal", "realised"):
        a, b = ny.loops[kind], dense.loops[kind]
        assert a.method == METHOD and b.method != METHOD
        assert a.verdict == b.verdict, (kind, a.reason, b.reason)
        assert a.eigenvalues.size == 0
        if a.stable:
            lo, hi = a.details["nyquist"]["damping_bracket"]
            least = float(np.min(_zeta(_dense_poles(problem, design, kind))))
            assert lo <= least and (hi is None or least <= hi), (kind, lo, least, hi)
            assert ny.damping["loops"][kind]["least_damping"] == lo
    assert ny.verdict == dense.verdict


@pytest.mark.parametrize("channels,gain", [([("y6", "1")], [[1.0]]),
                                           ([("y6", "3/2")], [[0.3]])])
def test_unstable_count_equals_the_dense_unstable_poles(beam, channels, gain):
    design = _design(beam, channels, gain)
    cert = certify_design(beam, design, loop="both", nyquist=True)
    assert cert.verdict == "unstable"
    for kind in ("ideal", "realised"):
        k = int(np.sum(_dense_poles(beam, design, kind).real > 0))
        assert k > 0
        c = cert.loops[kind]
        assert c.verdict == "unstable" and c.checks["winding_count_rhp"] == k
    assert any("UNSTABLE" in f and "argument principle" in f for f in cert.findings)


@pytest.mark.parametrize("factor,expected", [(1.05, "marginal"), (0.95, "certified")])
def test_floor_just_above_or_below_the_least_damped_pole(beam, factor, expected):
    design = _design(beam, [("y6", "1")], [[-0.05]])
    least = float(np.min(_zeta(_dense_poles(beam, design, "realised"))))
    cert = certify_design(beam, design, loop="realised", nyquist=True,
                          min_damping=factor * least)
    assert cert.verdict == expected
    lo, hi = cert.loops["realised"].details["nyquist"]["damping_bracket"]
    assert lo <= least and hi is not None and least <= hi
    marg = cert.damping["loops"]["realised"]["marginal"]
    assert bool(marg) == (expected == "marginal")
    if marg:
        assert marg[0]["count"] == 2  # the conjugate pair
        assert any("MARGINAL" in f for f in cert.findings)


def test_sharp_resonance_between_coarse_samples_is_counted(beam, monkeypatch):
    """0.2 % damping and positive feedback destabilise resonances of relative width
    ~1e-3; the initial grid is made coarse (a factor 2 in frequency), so a count from the
    samples alone misses them; the refinement must find them all."""
    problem = _damped(beam, 0.002)
    design = _design(problem, [("y6", "1")], [[-0.3]])
    loop = modal_loop(problem, design, "realised", 0)
    k = int(np.sum(_dense_poles(problem, design, "realised").real > 0))
    assert k > 0

    def coarse(loop, theta, R):
        return np.concatenate([[0.0], np.geomspace(1e-3 * float(np.min(loop.w)), R, 40)])

    monkeypatch.setattr(_nyquist, "initial_grid", coarse)
    r = coarse(loop, math.pi / 2, _nyquist.tail_radius(loop)[0])
    vals = _nyquist.point_values(loop, r, math.pi / 2)
    naive = -float(np.sum(np.angle(vals.f[1:] / vals.f[:-1]))) / math.pi
    assert round(naive) != k  # the samples alone give a wrong count
    w = _nyquist.winding(loop, 0.0)
    assert w.count == k and w.segments > 100


def test_segment_cap_gives_inconclusive(beam, monkeypatch):
    design = _design(beam, [("y6", "1/2")], [[1.0]])
    monkeypatch.setattr(_nyquist, "MAX_SEGMENTS", 10)
    cert = certify_design(beam, design, loop="ideal", nyquist=True)
    c = cert.loops["ideal"]
    assert c.verdict == "inconclusive" and not c.eigen_decided and cert.verdict == "inconclusive"
    assert "segments" in c.reason


def test_route_thresholds_and_refusals(beam, two_dof, two_dof_visco, monkeypatch):
    import verification.nyquist as nc

    design = _design(beam, [("y6", "1/2")], [[1.0]])
    small = certify_design(beam, design, loop="realised")
    assert small.loops["realised"].method != METHOD  # below the thresholds: dense
    monkeypatch.setattr(nc, "NYQUIST_REALISED_STATES", 10)
    big = certify_design(beam, design, loop="realised")
    assert big.loops["realised"].method == METHOD
    with pytest.raises(InputError, match="viscoelastic"):
        certify_design(two_dof_visco, Design(problem="two_dof_viscoelastic", method="user",
                                             channels=[{"dof": "w1", "order": "1"}],
                                             gain=[[1.0], [0.0]]), nyquist=True)
    with pytest.raises(InputError, match="undamped"):
        certify_design(two_dof, Design(problem="two_dof", method="user",
                                       channels=[{"dof": "w1", "order": "1"}],
                                       gain=[[1.0], [0.0]]), nyquist=True)
    loop = modal_loop(beam, design, "realised", 0)
    zmin = float(np.min(loop.c / (2 * loop.w)))
    with pytest.raises(InputError, match="floor"):
        certify_design(beam, design, nyquist=True, min_damping=0.95 * zmin)


def test_report_renders_without_eigenvalues(beam, tmp_path):
    import json

    from verification.report import write_report

    design = _design(beam, [("y6", "1/2")], [[1.0]])
    cert = certify_design(beam, design, loop="both", nyquist=True)
    paths = write_report(cert, tmp_path)
    md = paths["markdown"].read_text()
    assert "argument principle (modal Nyquist)" in md and "| ideal | 56 |" in md
    data = json.loads(paths["json"].read_text())
    assert data["loops"]["realised"]["checks"]["winding_count_rhp"] == 0
    assert paths["plot"].stat().st_size > 10_000


@pytest.mark.parametrize("kind", ["ideal", "realised"])
def test_channels_of_one_order_are_grouped(beam2, kind):
    """A full-state LQR design (2N channels, orders 0 and 1) is counted on one virtual
    channel per order and input; the return difference is the same function and the
    certificate agrees with the dense one."""
    from fsf_opt.optimise.methods import make_design
    from verification.nyquist._nyquist_bounds import point_values

    beam2 = dataclasses.replace(beam2, R=np.eye(2))
    design = make_design(beam2, "lqr")
    loop = modal_loop(beam2, design, kind, 0)
    assert loop.info["grouped"] and loop.p == 2 * beam2.structure.n_inputs
    plain = dataclasses.replace(loop, **_ungrouped(beam2, design))
    r = np.geomspace(1.0, 1e5, 40)
    theta = math.pi / 2 + 1e-3
    np.testing.assert_allclose(point_values(loop, r, theta).f, point_values(plain, r, theta).f,
                               rtol=1e-9, atol=1e-12)
    nyq = certify_design(beam2, design, loop=kind, nyquist=True)
    dense = certify_design(beam2, design, loop=kind, nyquist=False)
    assert nyq.loops[kind].method == METHOD
    assert nyq.loop_verdict(kind) == dense.loop_verdict(kind) == "certified"


def _ungrouped(problem, design):
    """The ModalLoop fields of ``design`` with one channel per design channel."""
    s = problem.structure
    from verification.nyquist._nyquist_cert import _factors, modal_data

    phi = modal_data(problem)["phi"]
    idx = [s.dof_index(ch.dof) for ch in design.channels]
    W = (phi[idx].T[:, :, None] * (phi.T @ s.D)[:, None, :]).reshape(phi.shape[1], -1)
    alpha = np.array([float(ch.order) for ch in design.channels])
    return {"weights": W, "gain": np.asarray(design.gain, float), "alpha": alpha,
            "factors": tuple(_factors(problem, a) for a in alpha)}
