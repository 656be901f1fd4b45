"""The design's loops on the truth model at the nominal parameters (issue 9)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import load_problem
from problems import PROBLEM_DIR
from verification.design import certify_design
from verification.design._truth_nominal import truth_nominal, truth_nominal_findings

DATA = Path(__file__).parent / "data" / "abe_realistic_nlp"


@pytest.fixture(scope="module")
def coarse_truth(tmp_path_factory):
    """abe_beam_realistic with a 20-element truth model (the shipped one has 40: same
    checks, a quarter of the work)."""
    text = (PROBLEM_DIR / "abe_beam_realistic.toml").read_text()
    assert "truth = {elements = 40}" in text
    path = tmp_path_factory.mktemp("truth") / "abe20.toml"
    path.write_text(text.replace("truth = {elements = 40}", "truth = {elements = 20}"))
    return load_problem(str(path)), Design.read(DATA)


def test_truth_loops_certified_at_the_floor(coarse_truth):
    """The nominal NLP design on the 20-element truth model: both loops certified, their
    least damping (the high modes' inherent 0.5 %) above the 1e-3 floor."""
    problem, design = coarse_truth
    tn = truth_nominal(problem, design, "both", 1e-3, certify=certify_design)
    assert tn["dofs"] == 42 and set(tn["loops"]) == {"ideal", "realised"}
    for v in tn["loops"].values():
        assert v["verdict"] == "certified"
        assert 1e-3 <= v["least_damping"] <= 0.0051
    lines = truth_nominal_findings(tn)
    assert len(lines) == 2 and all("not over the box" in s for s in lines)


def test_truth_loop_below_the_floor_is_marginal(coarse_truth):
    """A floor above the truth model's inherent damping: stable, certified, but MARGINAL,
    never 'certified'."""
    problem, design = coarse_truth
    tn = truth_nominal(problem, design, "realised", 0.006, certify=certify_design)
    v = tn["loops"]["realised"]
    assert v["verdict"] == "marginal" and v["least_damping"] < 0.006


def test_no_truth_model_gives_none():
    p = load_problem("two_dof")
    assert truth_nominal(p, Design.read(DATA), "both", 1e-3, certify=certify_design) is None
