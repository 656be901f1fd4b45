"""``fsf-opt design``: the design report (issue 4, item 5) and its bad-input paths."""

from __future__ import annotations

import json

import pytest

from fsf_opt.commands.cli import main


def test_design_report_has_objective_verification_and_validation(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["design", "two_dof", "--method", "nlp", "--validate", "--out", str(out),
                 "--quiet"]) == 0
    d = json.loads((out / "design.json").read_text())
    assert {"problem", "method", "channels", "gain", "objective", "solver"} <= set(d)
    assert {"J", "J_lqr", "ratio"} <= set(d["objective"])
    assert d["objective"]["ratio"] < 1.001          # excess below 0.1 % (thesis G*: 1.3 %)
    assert d["info"]["integer_only"]["ratio"] > d["objective"]["ratio"]
    assert d["info"]["validation"]["gap"] == pytest.approx(0.0, abs=1e-9)
    ver = d["info"]["verification"]
    assert ver["ideal"]["verdict"] == ver["realised"]["verdict"] == "certified"
    assert {"status", "iterations", "wall_s"} <= set(d["solver"])
    assert "ideal loop: certified" in capsys.readouterr().out


@pytest.mark.parametrize("args, match", [
    (["--budget", "5"], "budget"),
    (["--min-ideal-margin", "3.0"], "infeasible"),
    (["--scheduler", "tcp://127.0.0.1:9", "--validate"], "Dask scheduler"),
])
def test_design_bad_options(tmp_path, capsys, args, match):
    code = main(["design", "two_dof", "--method", "nlp", "--out", str(tmp_path), "--quiet",
                 *args])
    err = capsys.readouterr().err
    assert code == 2 and match in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "design.json").exists()
