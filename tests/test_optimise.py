"""Tests of the NLP design with channel selection (``fsf-opt design --method nlp``).

Reference values (this NLP; realised loop as in the problem files; 5 digits):

- two_dof, one sensor at w1, X0 = I, Oustaloup band [0.1, 100] rad/s, 9 sections:
  J/J_lqr - 1 = 0.051795 % with D^0, D^1/2, D^1, D^3/2 of w1 and 0.19015 % with
  D^0, D^1 only (the issue's derivative-free search: about 0.05 % and 0.19 %; the
  same figures are recorded in tests/test_nlp.py); thesis G* = 1.29140 %.
- two_dof_viscoelastic: thesis G* ratio 1.017642.

NLP results are compared by objective and by closed-loop eigenvalues (gains are not
unique), and every loop is re-checked here independently of the optimiser.
"""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt._errors import InputError, SolverError
from fsf_opt.fractional.design import Design
from fsf_opt.fractional.expanded import expand
from fsf_opt.optimise.design_search import AUTO_IDEAL_MARGIN, optimise_design
from fsf_opt.optimise.ideal_margin import IdealLoop, MarginConstraint
from fsf_opt.optimise.selection import balanced_loop, blas_threads, group_channels, select_dofs
from fsf_opt.realised.evaluate import lqr_bound, objective, realised_loop

EXCESS_FRACTIONAL = 0.00051795  # two_dof, w1, four channels
EXCESS_INTEGER = 0.0019015      # two_dof, w1, D^0 and D^1
BASELINE_RATIO = {"two_dof": 1.0129141, "two_dof_viscoelastic": 1.0176420}  # 8 digits printed


def ideal_margin(problem, design: Design) -> float:
    """Independent eigen test of the ideal loop (Matignon): min |arg l| - pi/(2m)."""
    fs = expand(problem.structure, problem.n, extra_orders=tuple(c.order for c in design.channels))
    lam = np.linalg.eigvals(fs.closed(design.gain, design.channels))
    return float(np.min(np.abs(np.angle(lam))) - np.pi / (2 * fs.m))


def realised_max_real(problem, design: Design) -> float:
    loop = realised_loop(problem, design.channels)
    return float(np.max(np.linalg.eigvals(loop.closed(design.gain)).real))


@pytest.fixture(scope="module")
def two_dof_design(two_dof):
    lines = []
    design = optimise_design(two_dof, validate=True, progress=lines.append)
    return design, lines


# ----------------------------------------------------------------- thesis 2-DOF problems
def test_two_dof_beats_the_baseline_with_one_sensor(two_dof, two_dof_design):
    design, _ = two_dof_design
    assert isinstance(design, Design) and design.method == "nlp"
    assert {c.dof for c in design.channels} == {"w1"}
    assert [str(c.order) for c in design.channels] == ["0", "1/2", "1", "3/2"]
    obj = objective(two_dof, design)
    assert obj["stable"]
    assert obj["ratio"] <= BASELINE_RATIO["two_dof"]
    assert obj["ratio"] - 1 < 1e-3
    assert obj["ratio"] - 1 == pytest.approx(EXCESS_FRACTIONAL, rel=1e-3)
    assert obj["ratio"] >= 1 - 1e-12
    assert design.info["baseline"]["ratio"] == pytest.approx(BASELINE_RATIO["two_dof"],
                                                            rel=1e-7)


def test_two_dof_integer_only_is_worse(two_dof, two_dof_design):
    design, _ = two_dof_design
    ints = design.info["integer_only"]
    assert ints["feasible"]
    assert [c["order"] for c in ints["channels"]] == ["0", "1"]
    assert ints["ratio"] >= design.info["ratio"]
    assert ints["ratio"] - 1 == pytest.approx(EXCESS_INTEGER, rel=1e-3)
    d = Design(problem="two_dof", method="nlp", channels=ints["channels"], gain=ints["gain"])
    assert objective(two_dof, d)["ratio"] == pytest.approx(ints["ratio"], rel=1e-9)


def test_two_dof_both_loops_stable_on_the_full_model(two_dof, two_dof_design):
    design, _ = two_dof_design
    margin = ideal_margin(two_dof, design)
    assert margin > 1e-3  # 8.76e-3 rad
    assert margin == pytest.approx(design.info["ideal_loop"]["margin_rad"], rel=1e-6)
    assert not design.info["ideal_loop"]["tightened"]
    assert realised_max_real(two_dof, design) < 0


def test_two_dof_validation_agrees_with_the_selection(two_dof_design):
    design, _ = two_dof_design
    v = design.info["validation"]
    assert v["subsets"] == 2 and v["feasible"] == 2
    assert v["best_dofs"] == ["w1"] and v["selected_is_best"]
    assert abs(v["gap"]) < 1e-9


def test_two_dof_info_and_progress(two_dof_design):
    design, lines = two_dof_design
    info = design.info
    assert info["chosen_dofs"] == ["w1"]
    assert info["selection"]["method"]
    for stage in info["stages"]:
        assert {"stage", "status", "iterations", "wall_s"} <= set(stage)
    assert design.solver["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert design.solver["wall_s"] >= 0  # the time is reported (its value: fsf-opt bench)
    assert any("polish" in s for s in lines) and any("validation" in s for s in lines)
    design.to_dict()  # JSON-serialisable


def test_unused_actuator_gets_a_zero_gain_row(two_dof_design):
    """The mask: u2 has no input column in the thesis D, so its gain row is exactly 0."""
    design, _ = two_dof_design
    assert design.gain.shape == (2, 4)
    assert np.all(design.gain[1] == 0)
    assert np.all(np.array(design.info["integer_only"]["gain"])[1] == 0)


def test_two_dof_viscoelastic_beats_the_baseline(two_dof_visco):
    design = optimise_design(two_dof_visco)
    obj = objective(two_dof_visco, design)
    assert {c.dof for c in design.channels} == {"w1"}
    assert obj["stable"] and 1 - 1e-12 <= obj["ratio"] <= BASELINE_RATIO["two_dof_viscoelastic"]
    assert ideal_margin(two_dof_visco, design) > 1e-3
    assert design.info["integer_only"]["ratio"] >= design.info["ratio"] * (1 - 1e-9)


def test_group_continuation_alone_picks_w1(two_dof):
    """The group-sparsity continuation itself (no short-list comparison) drops w2."""
    stages: list = []
    with blas_threads(1):
        sel = select_dofs(two_dof, ("w1", "w2"), two_dof.orders, 1, min_decay=0.0,
                          stages=stages, say=lambda _m: None, shortlist_extra=0)
    assert sel.dofs == ("w1",)
    assert sel.levels and "pruned" in sel.levels[-1]


# ----------------------------------------------------------------- full state recovers LQR
def test_full_state_channels_recover_lqr_two_dof(two_dof):
    design = optimise_design(two_dof, candidates=["w1", "w2"], orders=["0", "1"], budget=2)
    obj = objective(two_dof, design)
    assert obj["ratio"] - 1 < 1e-6
    assert obj["J"] >= obj["J_lqr"] * (1 - 1e-12)


def test_full_state_channels_recover_lqr_abe(abe):
    dofs = list(abe.structure.dof_labels)
    design = optimise_design(abe, candidates=dofs, orders=["0", "1"], budget=len(dofs))
    assert design.info["ratio"] - 1 < 1e-6
    assert design.info["J"] >= lqr_bound(abe) * (1 - 1e-12)
    assert ideal_margin(abe, design) > 0


# ----------------------------------------------------------------- ideal-loop margin
def test_abe_fixed_support_is_tightened_to_a_stable_ideal_loop(abe):
    """On (y1, y5) the realised-loop optimum leaves the 8.0e4 rad/s mode (above the
    Oustaloup band) unstable in the ideal loop (margin -6.1e-6 rad); the margin
    constraint brings it back at a cost of 4e-4 in the ratio."""
    design = optimise_design(abe, candidates=["y1", "y5"], budget=2)
    info = design.info
    assert info["ideal_loop"]["tightened"]
    margin = ideal_margin(abe, design)
    assert margin >= AUTO_IDEAL_MARGIN * (1 - 1e-3)
    assert realised_max_real(abe, design) < 0
    assert 1 < info["ratio"] < 1.13
    assert info["integer_only"]["ratio"] > info["ratio"]
    assert info["baseline"]["realised_stable"] is False  # thesis ABE loop unstable


def test_explicit_ideal_margin_is_met(two_dof):
    design = optimise_design(two_dof, min_ideal_margin=0.02)
    assert ideal_margin(two_dof, design) >= 0.02 * (1 - 1e-3)
    assert design.info["ratio"] > 1 + EXCESS_FRACTIONAL  # the margin costs performance


def test_min_decay_is_met(two_dof):
    design = optimise_design(two_dof, min_decay=0.08)
    assert realised_max_real(two_dof, design) <= -0.08
    assert design.info["ratio"] > 1 + EXCESS_FRACTIONAL


def test_margin_jacobian_matches_finite_differences(abe):
    from fsf_opt.thesis.baseline import transform_baseline

    d = transform_baseline(abe).design
    loop = IdealLoop(abe, d.channels)
    G = np.array(d.gain)
    a, jac = loop.margins_and_jacobian(G, 4)
    dG = np.random.default_rng(1).standard_normal(G.shape) * 1e-7 * np.abs(G).max()
    ap, _ = loop.margins_and_jacobian(G + dG, 4)
    am, _ = loop.margins_and_jacobian(G - dG, 4)
    fd = (ap - am) / 2
    an = np.einsum("kij,ij->k", jac, dG)
    np.testing.assert_allclose(fd, an, rtol=1e-4, atol=1e-6 * np.abs(an).max())
    con = MarginConstraint(loop, 1e-6)
    g, J = con(G)
    assert g.shape == (con.size,) and J.shape == (con.size, *G.shape)


def test_balancing_leaves_the_index_unchanged(two_dof, two_dof_design):
    design, _ = two_dof_design
    loop = balanced_loop(two_dof, design.channels)
    from fsf_opt.realised.performance import closed_loop_cost

    J = closed_loop_cost(loop.A, loop.B, loop.C, design.gain, loop.Q, loop.R, loop.X0).J
    assert J == pytest.approx(objective(two_dof, design)["J"], rel=1e-10)
    assert group_channels(["w1"], two_dof.orders) == design.channels


# ----------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs, field", [
    ({"budget": 3}, "budget"),
    ({"budget": 0}, "budget"),
    ({"candidates": ["w1", "w9"]}, "candidates"),
    ({"orders": ["0", "5/2"]}, "orders"),
    ({"orders": ["1/3"]}, "orders"),
    ({"min_ideal_margin": 3.0}, "min_ideal_margin"),
    ({"min_ideal_margin": -1e-3}, "min_ideal_margin"),
    ({"min_decay": -1.0}, "min_decay"),
])
def test_bad_input_names_the_field(two_dof, kwargs, field):
    with pytest.raises(InputError, match=f"`{field}`") as exc:
        optimise_design(two_dof, **kwargs)
    assert "\n" not in str(exc.value)


def test_unreachable_margin_is_a_solver_error(two_dof):
    with pytest.raises(SolverError, match="ideal-loop margin"):
        optimise_design(two_dof, candidates=["w1"], min_ideal_margin=1.0)


def test_cli_bad_budget_exits_2(tmp_path, capsys):
    from fsf_opt.commands.cli import main

    assert main(["design", "two_dof", "--method", "nlp", "--budget", "5",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "budget" in err and len(err.splitlines()) == 1


def test_cli_design_nlp_writes_design_json(tmp_path):
    import json

    from fsf_opt.commands.cli import main

    assert main(["design", "two_dof", "--method", "nlp", "--out", str(tmp_path), "--quiet"]) == 0
    data = json.loads((tmp_path / "design.json").read_text())
    assert data["method"] == "nlp" and data["objective"]["ratio"] < BASELINE_RATIO["two_dof"]
    assert data["info"]["integer_only"]["ratio"] >= data["objective"]["ratio"]


# ----------------------------------------------------------------- ABE selection
def test_abe_selection_uses_two_sensors_and_is_stable(abe):
    design = optimise_design(abe)
    info = design.info
    assert len(info["chosen_dofs"]) == 2
    assert ideal_margin(abe, design) > 0
    assert realised_max_real(abe, design) < 0
    assert info["ratio"] < 1.2  # (y1, y5): 1.12141; the best exhaustive pair
