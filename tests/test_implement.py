"""Tests of the discrete controller, its export and ``fsf-opt implement``.

Frequency-response tolerances (measured on the two_dof NLP design at 1000 Hz, band
[0.1, 100] rad/s, 9 sections, over [0.1, min(100, 0.1 * Nyquist)] rad/s): largest
relative error of ``H_d(exp(j w T))`` against the continuous Oustaloup filter
``H(j w)`` -- tustin 3.0e-4, foh 3.9e-4, zoh 2.3e-2 and backward 1.8e-2 (ZOH and
backward differences lag by about ``w T / 2``); Grunwald-Letnikov (memory 2000
samples = 2 s) against the ideal ``(j w)^h`` over [3, 0.01 * Nyquist] rad/s: 1.9e-2
(memory truncation at the low end, first-order accuracy ``h w T / 2`` at the top).
The tolerances are those figures rounded up.  Second-order sections reproduce the
state space of their channel to 6e-9 (cascade rounding near ``z = 1``).
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
import scipy.signal as sig

from fsf_opt._errors import InputError
from fsf_opt.commands.cli import main
from fsf_opt.realised.controller_export import c_header, write_controller
from fsf_opt.realised.discrete import band_warning, check_rate, discretise, gl_weights
from fsf_opt.realised.realisation import channel_filter

RATE = 1000.0
TOL = {"tustin": 1e-3, "foh": 1e-3, "zoh": 3e-2, "backward": 3e-2}


@pytest.mark.parametrize("method", sorted(TOL))
def test_frequency_response_matches_the_continuous_realisation(two_dof, design, method):
    ctrl = discretise(two_dof, design, RATE, method=method)
    w = np.geomspace(two_dof.band[0], min(two_dof.band[1], 0.1 * np.pi * RATE), 200)
    fractional = [c for c in ctrl.channels if c.kind == "ss"]
    assert [c.signal for c in ctrl.channels] == ["displacement", "displacement", "velocity",
                                                 "velocity"]
    assert len(fractional) == 2
    for ch in fractional:
        f = channel_filter(ch.order, band=two_dof.band, sections=two_dof.sections)
        Hd = ch.frequency_response(w, RATE)
        assert np.max(np.abs(Hd / f.rational.frequency_response(w) - 1)) < TOL[method]
        _, Hs = sig.sosfreqz(ch.sos, worN=w / RATE)
        assert np.max(np.abs(Hs / Hd - 1)) < 1e-7


def test_grunwald_letnikov_matches_the_ideal_derivative(two_dof, design):
    ctrl = discretise(two_dof, design, RATE, method="gl", memory=2000)
    w = np.geomspace(3.0, 0.01 * np.pi * RATE, 100)
    for ch in ctrl.channels:
        if ch.kind == "fir":
            h = ch.order if ch.order < 1 else ch.order - 1
            assert ch.taps.size == 2001
            assert np.max(np.abs(ch.frequency_response(w, RATE) / (1j * w) ** h - 1)) < 3e-2
    assert np.allclose(gl_weights(0.5, 3), [1, -0.5, -0.125, -0.0625])


def test_controller_is_the_gain_times_the_channels(two_dof, design):
    ctrl = discretise(two_dof, design, RATE)
    v = np.random.default_rng(1).standard_normal((50, 4))
    u = ctrl.simulate(v)
    y = np.column_stack([sig.sosfilt(c.sos, v[:, i]) for i, c in enumerate(ctrl.channels)])
    assert np.allclose(u, -y @ design.gain.T, rtol=0, atol=1e-9 * np.max(np.abs(u)))


def _compile_and_run(tmp_path, header: str, v: np.ndarray, n_out: int) -> np.ndarray:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc or gcc) on PATH: the C header is not compiled")
    (tmp_path / "controller.h").write_text(header)
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "controller.h"\n'
        "int main(void) {\n  double y[FSF_N_INPUTS], u[FSF_N_OUTPUTS];\n"
        "  fsf_controller_reset();\n"
        "  for (;;) {\n    for (int i = 0; i < FSF_N_INPUTS; ++i)\n"
        "      if (scanf(\"%lf\", &y[i]) != 1) return 0;\n"
        "    fsf_controller_step(y, u);\n"
        "    for (int j = 0; j < FSF_N_OUTPUTS; ++j) printf(\"%.17g \", u[j]);\n"
        "    printf(\"\\n\");\n  }\n}\n")
    exe = tmp_path / "ctrl"
    subprocess.run([cc, "-std=c99", "-O0", "-o", str(exe), str(tmp_path / "main.c")],
                   check=True, capture_output=True)
    text = "\n".join(" ".join(f"{x:.17g}" for x in row) for row in v)
    run = subprocess.run([str(exe)], input=text, text=True, capture_output=True, check=True)
    return np.array([[float(x) for x in line.split()] for line in run.stdout.splitlines()])


@pytest.mark.parametrize("method,memory", [("tustin", None), ("zoh", None), ("gl", 50)])
def test_c_header_step_matches_python(tmp_path, two_dof, design, method, memory):
    ctrl = discretise(two_dof, design, RATE, method=method, memory=memory)
    rng = np.random.default_rng(7)
    v = np.cumsum(rng.standard_normal((400, 4)), axis=0)
    u_c = _compile_and_run(tmp_path, c_header(ctrl), v, ctrl.gain.shape[0])
    u_py = ctrl.simulate(v)
    assert u_c.shape == u_py.shape
    assert np.max(np.abs(u_c - u_py)) <= 1e-12 * max(1.0, np.max(np.abs(u_py)))


def test_controller_json(tmp_path, two_dof, design):
    ctrl = discretise(two_dof, design, RATE)
    paths = write_controller(ctrl, tmp_path, problem=two_dof, design=design, delay=True)
    data = json.loads(paths["json"].read_text())
    assert data["format"] == "fsf-opt controller 1"
    assert data["rate_hz"] == RATE and data["method"] == "tustin"
    assert data["computation_delay_samples"] == 1
    assert [c["signal"] for c in data["inputs"]] == ["displacement", "displacement",
                                                    "velocity", "velocity"]
    assert np.allclose(data["state_space"]["A"], ctrl.A)
    assert len(data["channels"][1]["sos"]) == 5  # 9 first-order sections -> 5 SOS
    assert "fsf_controller_step(const double *y, double *u)" in paths["header"].read_text()
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_rate_rule():
    for bad in (0, -1.0, float("nan"), float("inf"), 2e9, "fast"):
        with pytest.raises(InputError, match="--rate"):
            check_rate(bad)
    assert check_rate(10) == 10.0
    assert band_warning(10.0, (0.1, 100.0)) is not None  # pi * 10 < 100 rad/s
    assert band_warning(100.0, (0.1, 100.0)) is None


def test_method_and_memory_errors(two_dof, design):
    with pytest.raises(InputError, match="--method"):
        discretise(two_dof, design, RATE, method="euler")
    with pytest.raises(InputError, match="--memory"):
        discretise(two_dof, design, RATE, method="gl", memory=0)
    with pytest.raises(InputError, match="--memory"):
        discretise(two_dof, design, RATE, method="tustin", memory=10)


def test_cli_implement(tmp_path, design, capsys):
    design.write(tmp_path)
    assert main(["implement", str(tmp_path), "--rate", "1000", "--no-sweep"]) == 0
    out = capsys.readouterr().out
    assert "CERTIFIED" in out
    assert (tmp_path / "controller.json").is_file() and (tmp_path / "controller.h").is_file()


def test_cli_implement_without_plot_removes_the_older_plot(tmp_path, design, capsys):
    """A folder holds one set: the responses.png of an earlier `implement --plot` does not
    stay beside a controller made without it, and the "wrote" line says so."""
    design.write(tmp_path)
    (tmp_path / "responses.png").write_bytes(b"an older plot")
    (tmp_path / "notes.png").write_bytes(b"the user's own file")
    assert main(["implement", str(tmp_path), "--rate", "1000", "--no-sweep"]) == 0
    out = capsys.readouterr().out
    assert not (tmp_path / "responses.png").exists()
    assert (tmp_path / "notes.png").read_bytes() == b"the user's own file"
    assert "removed stale responses.png" in out and "controller.h" in out


@pytest.mark.parametrize("rate", ["0", "-5", "nan", "1e10"])
def test_cli_implement_bad_rate(tmp_path, design, capsys, rate):
    design.write(tmp_path)
    assert main(["implement", str(tmp_path), f"--rate={rate}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rate" in err[0]


@pytest.fixture(scope="module")
def design(two_dof_nlp_design):
    return two_dof_nlp_design
