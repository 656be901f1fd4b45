"""Robust design (issue 9, items 4-5): scenario constraint, cutting plane, CLI and bench."""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest

from fsf_opt.commands.cli import main
from fsf_opt.fractional.expanded import Channel
from fsf_opt.model.problem import load_problem
from fsf_opt.model.uncertainty import scaling_box
from fsf_opt.optimise.robust_design import initial_scenarios, scenario_constraint

CASE = "chain_robust"


def _channels():
    return tuple(Channel("w1", Fraction(k, 2)) for k in range(4))


def test_scenario_constraint_gradient_matches_finite_differences():
    p = load_problem("two_dof")
    unc = scaling_box(p.structure, 10.0)
    chans = _channels()
    con = scenario_constraint(initial_scenarios(p, unc, chans), 1e-3, "both")
    G = np.array([[0.3, 0.8, 1.2, 0.4], [0.0, 0.0, 0.0, 0.0]])
    g, jac = con(G)
    assert g.shape == (con.size,) and jac.shape == (con.size, 2, 4)
    h = 1e-6
    for i, j in [(0, 0), (0, 1), (0, 2), (0, 3)]:
        E = np.zeros_like(G)
        E[i, j] = h
        fd = (con(G + E)[0] - con(G - E)[0]) / (2 * h)
        np.testing.assert_allclose(jac[:, i, j], fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())


def test_design_json_records_price_of_robustness(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["design", "two_dof", "--robust", "10", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "price of robustness: J/J_lqr =" in text and "ROBUST" in text
    d = json.loads((out / "design.json").read_text())
    assert d["method"] == "nlp-robust"
    price = d["info"]["robust"]["price"]
    assert set(price) >= {"nominal_ratio", "robust_ratio", "increase"}
    assert price["robust_ratio"] >= price["nominal_ratio"] * (1 - 1e-9)
    assert d["info"]["robust"]["verdict"] == "robust"


@pytest.mark.parametrize("argv", [["design", "abe_beam", "--robust"],
                                  ["design", "two_dof", "--method", "lqr", "--robust", "5"],
                                  ["design", "two_dof", "--robust", "150"]])
def test_bad_robust_input_is_one_line_exit_2(argv, tmp_path, capsys):
    assert main(argv + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fsf-opt: error:")
    assert not (tmp_path / "x" / "design.json").exists()


def test_bench_has_robust_and_truth_columns():
    from fsf_opt.commands.bench import COLUMNS, applicable_methods, bench_row, markdown_table

    assert "robust" in COLUMNS and "truth" in COLUMNS
    p = load_problem(CASE)
    assert "nlp-robust" in applicable_methods(p)
    assert "nlp-robust" not in applicable_methods(load_problem("two_dof"))
    row, _ = bench_row(p, "lqr")
    assert row["robust"] in ("robust", "marginal", "inconclusive", "not robust")
    assert row["truth"] == "no truth model"
    row2, _ = bench_row(load_problem("two_dof"), "transform")
    assert row2["robust"] == "no box"
    head = markdown_table([row, row2]).splitlines()[0]
    assert "| robust | truth |" in head


def test_robustness_costs_on_the_shipped_case():
    """Nominal NLP: not robust, at a point re-checked by the exact eigen test; the robust
    design meets the floor at that point and on every sample, at a price in J/J_lqr."""
    from fsf_opt.commands.robust_design import make_robust_design
    from fsf_opt.optimise.methods import make_design
    from verification.box._affine_loop import loops_for
    from verification.box._worst_case import worst_case
    from verification.eigen._eigen import eigen_test

    p = load_problem(CASE)
    unc = p.uncertainty
    nominal = make_design(p, "nlp")
    bad = []
    for al in loops_for(p, nominal, unc, "both").values():
        wc = worst_case(al, *unc.box())
        if wc.margin_rad < 0:
            assert not eigen_test(al.matrix(wc.q), al.order).stable
            bad.append(wc.q)
    assert bad, "the nominal design should be unstable somewhere in the box"
    robust = make_robust_design(p, "problem", max_cpu=10.0)
    rob = robust.info["robust"]
    assert rob["price"]["increase"] > 0.01
    rng = np.random.default_rng(0)
    lo, hi = unc.box()
    pts = [*bad, *rng.uniform(lo, hi, size=(50, lo.size))]
    for al in loops_for(p, robust, unc, "both").values():
        for q in pts:
            lam = np.linalg.eigvals(al.matrix(q))
            theta0 = al.order * np.pi / 2 if al.kind == "ideal" else np.pi / 2
            assert np.min(np.abs(np.angle(lam))) > theta0
    assert rob["verdict"] in ("robust", "marginal", "inconclusive")


@pytest.mark.slow
def test_abe_realistic_robust_design(tmp_path):
    out = tmp_path / "abe"
    assert main(["design", "abe_beam_realistic", "--robust", "--out", str(out),
                 "--quiet"]) == 0
    d = json.loads((out / "design.json").read_text())
    rob = d["info"]["robust"]
    assert len({c["dof"] for c in d["channels"]}) == 2
    assert rob["verdict"] in ("robust", "inconclusive")
    assert rob["cpu_s"] > 0  # reported; timings live in fsf-opt bench
