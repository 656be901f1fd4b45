"""``fsf-opt bench`` rows, tables and plots, and ``fsf-opt bench --scale`` (issue 5)."""

from __future__ import annotations

import json

import pytest

from fsf_opt.commands.bench import applicable_methods, bench_row, markdown_table
from fsf_opt.commands.cli import main
from fsf_opt.commands.scale import growth_exponent, scale_point


def test_rows_state_stability_on_the_full_model(two_dof, abe):
    assert applicable_methods(two_dof) == ["lqr", "transform", "nlp"]
    assert applicable_methods(abe) == ["lqr", "reduced", "transform", "nlp"]
    row, design = bench_row(two_dof, "transform")
    assert row["ideal"] == row["realised"] == "certified" and row["stable"]
    assert row["ratio"] == pytest.approx(1.0129, abs=5e-4) and row["sensors"] == 1
    bad, _ = bench_row(abe, "reduced")
    assert bad["ideal"] == "unstable" and not bad["stable"] and "FE mode" in bad["worst_mode"]
    table = markdown_table([row, bad])
    assert "| two_dof | transform | 1 |" in table and "unstable" in table


def test_growth_exponent():
    assert growth_exponent([10, 20, 40], [0.1, 0.8, 6.4]) == pytest.approx(3.0)
    assert growth_exponent([10, 20], [0.01, 0.02]) is None  # below the 0.05 s floor


def test_scale_point_small_beam():
    row = scale_point("cantilever_beam", 4)
    assert row["dof"] == 10 and row["ideal_states"] == 40
    assert row["ideal"] in ("certified", "unstable", "inconclusive")
    assert {"design_s", "certify_s", "objective_s"} <= set(row)
    assert {"nlp_s", "nlp_cpu_s", "design_cpu_s", "certify_cpu_s"} <= set(row)
    assert row["nlp_ratio"] >= 1.0


def test_cli_scale(tmp_path, capsys):
    out = tmp_path / "scale"
    assert main(["bench", "--scale", "cantilever_beam", "--sizes", "3,5", "--out", str(out),
                 "--quiet"]) == 0
    data = json.loads((out / "scale.json").read_text())
    assert len(data["rows"]) == 2 and "growth_exponents" in data
    assert (out / "scale.png").stat().st_size > 5000
    assert main(["bench", "--scale", "abe_beam", "--out", str(out)]) == 2
    assert main(["bench", "--scale", "--sizes", "x", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_bench_cells_say_what_is_not_a_number():
    """A margin the certificate does not give (an unstable loop decided by the
    argument-principle count) is "n/a", not "inf"; infinities keep their sign."""
    from fsf_opt.commands.bench import _fmt

    assert _fmt(float("nan")) == "n/a"
    assert _fmt(float("inf")) == "inf" and _fmt(float("-inf")) == "-inf"
    assert _fmt(1.5) == "1.5"


def test_bench_worst_mode_of_a_counted_loop():
    from types import SimpleNamespace

    from fsf_opt.commands.bench import _counted

    loops = {"ideal": SimpleNamespace(verdict="unstable", checks={"winding_count_rhp": 6}),
             "realised": SimpleNamespace(verdict="certified", checks={"winding_count_rhp": 0})}
    assert _counted(SimpleNamespace(loops=loops)) == (
        "ideal: 6 unstable poles (argument-principle count)")
