"""Tests of the sampled-data loop: certificate, index, rate range and responses.

Measured on the two_dof NLP design (Tustin controller): at 1000 Hz the loop is
certified with spectral radius 0.99993, least damping 0.0174 (FE mode 2), and
J_d = 185.0997 against the continuous realised J = 185.1008 (-5.8e-4 %); the
certified rate range starts at 1.53 Hz (4.09 Hz with one sample of delay) and the
loop is unstable at 1 Hz.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fsf_opt.commands.cli import main
from fsf_opt.fractional.design import Design
from fsf_opt.realised.discrete import discretise
from fsf_opt.realised.evaluate import objective
from fsf_opt.realised.sampled import sampled_cost, sampled_loop, simulate_structure_sampled
from fsf_opt.realised.simulate import simulate_structure_realised
from verification.design import certify_design
from verification.sampled._rates import certified_range
from verification.sampled._sampled import certify_sampled, recheck_discrete


def _loop(problem, design, rate, method="tustin", delay=False, memory=None):
    return sampled_loop(problem, design, discretise(problem, design, rate, method=method,
                                                    memory=memory), delay=delay)


def test_certified_at_1khz_and_index_close_to_continuous(two_dof, design):
    loop = _loop(two_dof, design, 1000.0)
    cert = certify_sampled(loop.A, 1000.0)
    assert cert.verdict == "certified"
    d = cert.details["sampled"]
    assert 0.0173 < d["least_damping"] < 0.0175
    assert [a["method"] for a in d["attempts"]][:1] == ["discrete Lyapunov equation"]
    J = objective(two_dof, design)["J"]
    assert abs(sampled_cost(loop) / J - 1) < 1e-4


def test_index_converges_to_the_continuous_one(two_dof, design):
    J = objective(two_dof, design)["J"]
    err = [abs(sampled_cost(_loop(two_dof, design, r, method="zoh")) / J - 1)
           for r in (50.0, 500.0, 5000.0)]
    assert err[0] > err[1] > err[2] and err[2] < 1e-5


def test_sdp_form_verifies_a_small_loop():
    A = np.array([[0.9, 0.2], [0.0, 0.5]])
    cert = certify_sampled(A, 10.0)
    assert cert.certified
    methods = [a["method"] for a in cert.details["sampled"]["attempts"]]
    assert "discrete Lyapunov LMI (SDP)" in methods
    assert all(a["verified"] for a in cert.details["sampled"]["attempts"])


def test_recheck_rejects_a_wrong_certificate():
    A = np.array([[0.9, 0.2], [0.0, 0.5]])
    assert not recheck_discrete(A, -np.eye(2), 1e-9)[0]
    assert not recheck_discrete(2 * np.eye(2), np.eye(2), 1e-9)[0]


def test_destabilising_rate_is_unstable_with_its_mode(two_dof, design):
    cert = certify_design(two_dof, design, loop="sampled",
                          sampled={"rate": 1.0, "method": "tustin"})
    assert cert.loops["sampled"].verdict == "unstable"
    assert cert.verdict == "unstable"
    modes = cert.unstable_modes["sampled"]
    assert modes and modes[0]["nearest_fe_mode"] in (1, 2) and modes[0]["growth_rate"] > 0
    assert "UNSTABLE" in cert.findings[-1] and "nearest open-loop FE mode" in cert.findings[-1]


def test_minimum_safe_rate_and_delay(two_dof, design):
    r0 = certified_range(two_dof, design, 1000.0, scheduler="serial")
    r1 = certified_range(two_dof, design, 1000.0, delay=True, scheduler="serial")
    assert 1.4 < r0["min_rate_hz"] < 1.7 and r0["below_min"] == "unstable"
    assert r1["min_rate_hz"] > r0["min_rate_hz"]
    assert not r0["max_bounded"]  # certified up to the top of the sweep (100 kHz)


def test_viscoelastic_sampled_loop(two_dof_visco):
    d = Design(problem="two_dof_viscoelastic", method="nlp",
               channels=[{"dof": "w1", "order": o} for o in ("0", "1/2", "1", "3/2")],
               gain=[[-0.08, 0.014, 0.158, -0.017], [0.0, 0.0, 0.0, 0.0]])
    loop = _loop(two_dof_visco, d, 1000.0)
    assert loop.plant.n_visco > 0
    assert certify_sampled(loop.A, 1000.0).certified


def test_sampled_response_follows_the_continuous_one(two_dof, design):
    loop = _loop(two_dof, design, 1000.0)
    samp = simulate_structure_sampled(two_dof, design, loop, [1.0, 0.0], [0.0, 0.0], 5.0,
                                      substeps=2)
    cont = simulate_structure_realised(two_dof, design, [1.0, 0.0], [0.0, 0.0], samp.t)
    assert samp.loop == "sampled" and samp.t[-1] == pytest.approx(5.0)
    assert np.max(np.abs(samp.w - cont.w)) < 2e-3
    assert np.max(np.abs(samp.u - cont.u)) < 2e-3


def test_cli_certify_sampled(tmp_path, design, capsys):
    design.write(tmp_path)
    code = main(["certify", str(tmp_path), "--loop", "sampled", "--rate", "1000",
                 "--scheduler", "serial"])
    out = capsys.readouterr().out
    assert code == 0, out
    data = json.loads((tmp_path / "certificate.json").read_text())
    assert data["loop"] == "sampled" and set(data["loops"]) == {"ideal", "realised", "sampled"}
    s = data["sampled"]
    assert s["J_change_pct"] is not None and abs(s["J_change_pct"]) < 1e-2
    assert 1.4 < s["range"]["min_rate_hz"] < 1.7
    assert "sampled" in (tmp_path / "certificate.md").read_text()


def test_cli_certify_sampled_needs_a_rate(tmp_path, design, capsys):
    design.write(tmp_path)
    assert main(["certify", str(tmp_path), "--loop", "sampled"]) == 2
    assert "--rate" in capsys.readouterr().err


@pytest.mark.slow
def test_abe_beam_end_to_end(tmp_path, capsys):
    """NLP design of the ABE beam, controller at 50 kHz, certified; C header compiled."""
    assert main(["design", "abe_beam", "--method", "nlp", "--out", str(tmp_path),
                 "--quiet"]) == 0
    assert main(["implement", str(tmp_path), "--rate", "50000", "--scheduler",
                 "serial"]) == 0
    out = capsys.readouterr().out
    assert "CERTIFIED" in out
    data = json.loads((tmp_path / "controller.json").read_text())
    assert data["rate_hz"] == 50000.0 and len(data["inputs"]) == 8
    from test_implement import _compile_and_run  # tests/ is on sys.path (rootdir conftest)

    ctrl = discretise(_problem("abe_beam"), Design.read(tmp_path), 50000.0)
    v = np.random.default_rng(3).standard_normal((200, 8))
    from fsf_opt.realised.controller_export import c_header

    u_c = _compile_and_run(tmp_path, c_header(ctrl), v, 1)
    u_py = ctrl.simulate(v)
    assert np.max(np.abs(u_c - u_py)) <= 1e-12 * max(1.0, np.max(np.abs(u_py)))


def _problem(name):
    from fsf_opt.model.problem import load_problem

    return load_problem(name)


@pytest.fixture(scope="module")
def design(two_dof_nlp_design):
    return two_dof_nlp_design
