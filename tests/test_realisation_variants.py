"""A design's J and stability across realisations (issue 8, item 3).

``fsf_opt.realised.variants``: the covering band, the ``--band/--sections`` overrides of
``fsf-opt design``, the variants in ``design.json`` and in ``fsf-opt certify``'s findings,
and the ``realisation-dependent`` flag.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fsf_opt._errors import InputError
from fsf_opt.commands.cli import main
from fsf_opt.fractional.design import Design
from fsf_opt.model.normal_modes import modal_basis
from fsf_opt.model.problem import load_problem
from fsf_opt.realised.variants import (
    compare_realisations,
    covering_band,
    design_realisation,
    format_realisations,
    override_realisation,
    parse_band,
    realisation_variants,
)

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("name", ["two_dof", "cantilever_beam:4", "abe_beam"])
def test_auto_band_covers_every_fe_mode(name):
    p = load_problem(name)
    _, omega = modal_basis(p)
    lo, hi = covering_band(p)
    assert lo == pytest.approx(omega.min() / 10) and hi == pytest.approx(omega.max() * 10)
    assert lo < omega.min() and hi > omega.max()
    q = override_realisation(p, "auto")
    assert q.band == (lo, hi)
    # the problem file's sections per decade are kept: abe_beam 15 over 5 -> 18 over 5.8
    density = p.sections / np.log10(p.band[1] / p.band[0])
    assert q.sections == int(np.ceil(density * np.log10(hi / lo) - 1e-9))
    if name == "abe_beam":
        assert q.sections == 18 and hi > 80126.0 * 9.99


def test_variants_cover_shipped_band_every_mode_and_more_sections():
    p = load_problem("cantilever_beam:4")
    own = override_realisation(p, (0.1, 300.0), 6)
    names = [n for n, _ in realisation_variants(p, own)]
    assert names == ["design", "problem file", "every FE mode", "2x sections", "wider band"]
    by = dict(realisation_variants(p, own))
    assert by["problem file"].band == p.band and by["problem file"].sections == p.sections
    assert by["every FE mode"].band == covering_band(p)
    assert by["2x sections"].band == own.band and by["2x sections"].sections == 12
    # a variant equal to the design's own realisation is named there, not run twice
    names = [n for n, _ in realisation_variants(p, p)]
    assert names[0] == "design = problem file" and len(names) == 4


def test_dependent_flag_for_a_narrow_band_design(tmp_path, capsys):
    """An NLP design tuned on a band that ends below both two_dof modes costs 1.5-2 % more
    on the faithful ones: flagged, with the variants named."""
    out = tmp_path / "narrow"
    assert main(["design", "two_dof", "--band", "0.1,2", "--sections", "5", "--out", str(out),
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "J/J_lqr across realisations:" in text and "realisation-dependent: " in text
    d = json.loads((out / "design.json").read_text())
    obj = d["objective"]
    assert obj["band"] == [0.1, 2.0] and obj["sections"] == 5
    real = obj["realisations"]
    assert real["dependent"] and real["variants"][0]["name"] == "design"
    assert any(b.startswith("problem file") for b in real["breaks"])
    assert all(v["stable"] and v["ratio_error"] < 1e-9 for v in real["variants"])
    # certify re-uses the design's own realisation and reports the variants
    assert main(["certify", str(out), "--loop", "realised", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "Oustaloup band [0.1, 2] rad/s, 5 sections" in text
    assert "REALISATION-DEPENDENT" in text
    cert = json.loads((out / "certificate.json").read_text())
    assert any("Across realisations" in f for f in cert["findings"])


def test_shipped_abe_design_is_unstable_on_a_band_that_covers_its_modes():
    """The NLP design on the shipped ABE band ([0.1, 1e4] rad/s, below the 57 and 80 krad/s
    modes) goes unstable once the filters are faithful there."""
    p = load_problem("abe_beam")
    design = Design.read(DATA / "abe_nlp")
    assert design_realisation(p, design).band == (0.1, 1e4)
    s = compare_realisations(p, design)
    rows = {r["name"]: r for r in s["variants"]}
    assert rows["design = problem file"]["stable"]
    assert rows["design = problem file"]["ratio"] == pytest.approx(1.1214, abs=1e-3)
    assert not rows["every FE mode"]["stable"] and rows["every FE mode"]["max_real_eig"] > 0
    assert rows["2x sections"]["stable"]
    assert s["dependent"] and s["breaks"][0].startswith("every FE mode")
    lines = format_realisations(s)
    assert "UNSTABLE (growth" in lines[1] and lines[-1].strip().startswith(
        "realisation-dependent: every FE mode")


def test_realisation_independent_design_is_not_flagged(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["design", "two_dof", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "across realisations" not in text      # printed only when asked or dependent
    real = json.loads((out / "design.json").read_text())["objective"]["realisations"]
    assert not real["dependent"] and real["spread"] < 0.01
    assert [v["name"] for v in real["variants"]][:2] == ["design = problem file",
                                                          "every FE mode"]


@pytest.mark.parametrize("args, option", [
    (["--band", "5,1"], "--band"),
    (["--band", "0,10"], "--band"),
    (["--band", "1,inf"], "--band"),
    (["--band", "banana"], "--band"),
    (["--band", "1,2,3"], "--band"),
    (["--sections", "0"], "--sections"),
    (["--sections", "201"], "--sections"),
])
def test_bad_realisation_options_exit_2_before_computing(tmp_path, capsys, args, option):
    code = main(["design", "two_dof", "--out", str(tmp_path / "x"), "--quiet", *args])
    err = capsys.readouterr().err
    assert code == 2 and f"`{option}`" in err and err.count("\n") == 1
    assert "Traceback" not in err and not (tmp_path / "x").exists()


def test_parse_band():
    assert parse_band(" 0.5, 1e6 ") == (0.5, 1e6)
    assert parse_band("AUTO") == "auto"
    with pytest.raises(InputError, match="--band"):
        parse_band("1e6,0.5")


@pytest.mark.slow
def test_abe_faithful_design(tmp_path, capsys):
    """Issue 8 "Done means": an NLP design on a band covering every FE mode, certified on
    both loops, J/J_lqr within 1 % on the shipped band, every FE mode and 2x sections, and
    below the integer-channel optimum."""
    out = tmp_path / "abe"
    assert main(["design", "abe_beam", "--band", "auto", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    d = json.loads((out / "design.json").read_text())
    real = d["objective"]["realisations"]
    assert not real["dependent"] and real["spread"] < 0.01
    names = [v["name"] for v in real["variants"]]
    assert names[0] == "design = every FE mode" and "problem file" in names
    assert "2x sections" in names
    assert d["objective"]["ratio"] < d["info"]["integer_only"]["ratio"]
    assert d["objective"]["ratio"] == pytest.approx(1.1306, abs=2e-3)
    # both loops are certified stable; the undamped beam's modes above the actuator's reach
    # keep damping ratios near 1e-5, so at the default floor 1e-4 the design is MARGINAL
    # (exit 1) and with the floor below them it is CERTIFIED (exit 0)
    assert main(["certify", str(out), "--loop", "both", "--quiet"]) == 1
    text = capsys.readouterr().out
    assert "abe_beam (nlp): MARGINAL" in text and "realisation-independent" in text
    cert = json.loads((out / "certificate.json").read_text())
    assert {k: v["verdict"] for k, v in cert["loops"].items()} == {
        "ideal": "certified", "realised": "certified"}
    assert main(["certify", str(out), "--loop", "both", "--quiet", "--min-damping", "1e-5"]) == 0
    assert "abe_beam (nlp): CERTIFIED" in capsys.readouterr().out


def test_large_realised_loops_are_not_evaluated(monkeypatch):
    import fsf_opt.realised.variants as variants
    from fsf_opt.thesis.baseline import transform_baseline

    p = load_problem("two_dof")
    design = transform_baseline(p).design
    monkeypatch.setattr(variants, "MAX_VARIANT_STATES", 10)
    s = compare_realisations(p, design)
    assert s["variants"] == [] and s["dependent"] is None and "above 10" in s["skipped"]
    assert format_realisations(s)[-1].strip().startswith("variants not evaluated")


def test_problem_file_band_auto(tmp_path):
    from problems import PROBLEM_DIR

    text = (PROBLEM_DIR / "two_dof.toml").read_text()
    head, _, _ = text.partition("[realisation]")
    path = tmp_path / "auto.toml"
    path.write_text(head + '[realisation]\nband = "auto"\nsections = 7\n')
    p = load_problem(str(path))
    assert p.band == pytest.approx((2.8284271 / 10, 40.0), rel=1e-6) and p.sections == 7
    path.write_text(head + '[realisation]\nband = "wide"\n')
    with pytest.raises(InputError, match="realisation.band"):
        load_problem(str(path))


def test_a_loop_refused_with_a_negative_growth_is_not_called_unstable():
    """The index's stability test refuses loops within its relative rounding margin of the
    axis; only a positive largest real part is reported as UNSTABLE."""
    from fsf_opt.realised.variants import describe_variant

    refused = {"name": "wider band", "stable": False, "max_real_eig": -1.7e-6}
    assert describe_variant(refused).startswith("NOT SHOWN STABLE (largest real part -1.7e-06")
    growing = dict(refused, max_real_eig=0.03)
    assert describe_variant(growing) == "UNSTABLE (growth 0.03 1/s)"
