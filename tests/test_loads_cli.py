"""``design --index disturbance`` and ``fsf-opt loads`` on a small ground-motion problem;
bad input in the load sections and record files: one line, exit 2, nothing written."""

from __future__ import annotations

import json

import pytest

from fsf_opt.commands.cli import main

BUILDING = """
name = "building2"
[structure]
kind = "chain"
masses = [1.0, 1.0]
springs = [400.0, 300.0]
actuators = ["m1", "m2"]
[weights]
R = 1.0
damping_ratio = 0.03
[sensors]
candidates = ["m1", "m2"]
orders = ["0", "1/2", "1", "3/2"]
[realisation]
band = [0.1, 1000.0]
sections = 6
[disturbance]
kind = "ground"
spectrum = "kanai_tajimi"
S0 = {S0}
omega_g = 15.0
zeta_g = 0.6
[outputs]
drift = [{{upper = "m1", weight = 100.0}}, {{upper = "m2", lower = "m1", weight = 50.0}}]
acceleration = ["m2"]
force = {{m1 = 1e-3, m2 = 2e-3}}
"""


def _problem(tmp_path, S0="0.02"):
    f = tmp_path / "building2.toml"
    f.write_text(BUILDING.format(S0=S0))
    return str(f)


def _one_line_error(capsys, match):
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and match in lines[0], cap.err
    assert "Traceback" not in cap.err


def test_design_disturbance_index_and_loads(tmp_path, capsys):
    out = tmp_path / "lqr"
    assert main(["design", _problem(tmp_path), "--method", "lqr", "--index", "disturbance",
                 "--out", str(out), "--quiet"]) == 0
    obj = json.loads((out / "design.json").read_text())["objective"]
    assert obj["index"] == "disturbance" and obj["load"]["spectrum"] == "kanai_tajimi"
    st = obj["stationary"]
    assert obj["J"] == pytest.approx(st["controlled"]["J_d"], rel=1e-7)
    assert obj["J_lqr"] <= obj["J"] < st["uncontrolled"]["J_d"]
    assert all(0 < r < 1 for r in st["ratio"]["outputs"].values())
    assert "J is J_d" in capsys.readouterr().out
    assert main(["certify", str(out), "--loop", "both", "--quiet"]) == 0
    cert = json.loads((out / "certificate.json").read_text())
    assert cert["verdict"] == "certified"
    assert cert["realisations"]["variants"][0]["ratio"] == pytest.approx(obj["ratio"], rel=1e-6)
    rep = tmp_path / "rep"
    assert main(["loads", str(out), "--duration", "8", "--dt", "0.02", "--out", str(rep),
                 "--quiet"]) == 0
    report = json.loads((rep / "loads.json").read_text())
    row = report["designs"][0]
    assert row["index"] == "disturbance" and row["verdicts"]["realised"] == "certified"
    assert set(row["ratios"]["outputs"]) == {"m1-ground", "m2-m1"}
    assert (rep / "loads.png").read_bytes()[:4] == b"\x89PNG"
    assert "| lqr | disturbance |" in (rep / "loads.md").read_text()
    assert row["ratio_J_d"] == pytest.approx(obj["ratio"], rel=1e-6)
    # integer-order channels: the exact fractional loop is the realised loop
    ideal = row["ideal_loop"]["ratios"]["outputs"]
    for k, v in row["ratios"]["outputs"].items():
        assert ideal[k]["rms"] == pytest.approx(v["rms"], rel=1e-6)


@pytest.mark.parametrize(("S0", "match"), [("-0.5", "disturbance.S0"),
                                           ("nan", "disturbance.S0")])
def test_design_bad_spectrum_exit_2(tmp_path, capsys, S0, match):
    out = tmp_path / "d"
    assert main(["design", _problem(tmp_path, S0), "--method", "lqr", "--index",
                 "disturbance", "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys, match)
    assert not out.exists()


def test_index_disturbance_without_sections_exit_2(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["design", "two_dof", "--method", "lqr", "--index", "disturbance",
                 "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys, "[disturbance]")
    assert not out.exists()


@pytest.mark.parametrize(("text", "match"), [("0 0\n0.01 nan\n", "NaN"),
                                             ("0 0\n0.02 1\n0.01 2\n", "not increasing")])
def test_loads_bad_record_exit_2(tmp_path, capsys, text, match):
    out = tmp_path / "lqr"
    assert main(["design", _problem(tmp_path), "--method", "lqr", "--out", str(out),
                 "--quiet"]) == 0
    capsys.readouterr()
    rec = tmp_path / "rec.txt"
    rec.write_text(text)
    rep = tmp_path / "rep"
    assert main(["loads", str(out), "--record", str(rec), "--out", str(rep), "--quiet"]) == 2
    _one_line_error(capsys, match)
    assert not rep.exists()


def test_loads_bad_envelope_exit_2(tmp_path, capsys):
    out = tmp_path / "lqr"
    assert main(["design", _problem(tmp_path), "--method", "lqr", "--out", str(out),
                 "--quiet"]) == 0
    capsys.readouterr()
    assert main(["loads", str(out), "--envelope", "5,1,0.3", "--quiet"]) == 2
    _one_line_error(capsys, "--envelope")


def test_bench_disturbance_index_appends_the_loads_table(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["bench", _problem(tmp_path), "--index", "disturbance", "--out", str(out),
                 "--quiet"]) == 0
    rows = json.loads((out / "bench.json").read_text())["rows"]
    ok = {r["method"]: r for r in rows if r.get("stable")}
    assert {"lqr", "nlp"} <= set(ok) and ok["nlp"]["ratio"] < ok["lqr"]["ratio"]
    md = (out / "bench.md").read_text()
    assert "--index disturbance" in md and "## Loads: building2" in md
    assert "| nlp | disturbance |" in md
    assert (out / "loads_building2.png").read_bytes()[:4] == b"\x89PNG"


def test_loads_without_sections_and_robust_index_exit_2(tmp_path, capsys):
    out = tmp_path / "two"
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["loads", str(out), "--out", str(tmp_path / "rep"), "--quiet"]) == 2
    _one_line_error(capsys, "[disturbance]")
    assert main(["design", _problem(tmp_path), "--robust", "10", "--index", "disturbance",
                 "--out", str(tmp_path / "r"), "--quiet"]) == 2
    _one_line_error(capsys, "--index disturbance")
    assert not (tmp_path / "rep").exists() and not (tmp_path / "r").exists()


def test_default_folder_names_the_index(tmp_path, capsys, monkeypatch):
    problem = _problem(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["design", problem, "--method", "lqr", "--index", "disturbance",
                 "--quiet"]) == 0
    assert (tmp_path / "out" / "building2-lqr-disturbance" / "design.json").is_file()
    assert not (tmp_path / "out" / "building2-lqr").exists()
