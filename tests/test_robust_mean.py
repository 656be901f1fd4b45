"""``fsf-opt design --method nlp --robust --objective mean`` (issue 9, item 4).

The robust NLP minimises the mean of the realised-loop ``J`` over the nominal point and
the box scenarios instead of the nominal ``J``.  Checked: the sum it minimises is the
index of :func:`fsf_opt.realised.evaluate.objective` at each scenario, and the two designs
are each optimal for their own objective under the same scenario constraints (two_dof at
+-10 %: one round, the same five scenarios for both).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from fsf_opt.commands.cli import main
from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import load_problem
from fsf_opt.optimise.robust_design import initial_scenarios
from fsf_opt.optimise.scenarios import ScenarioMean
from fsf_opt.realised.evaluate import objective


@pytest.fixture(scope="module")
def designs(tmp_path_factory):
    root = tmp_path_factory.mktemp("mean")
    out = {}
    for obj in ("nominal", "mean"):
        d = root / obj
        assert main(["design", "two_dof", "--method", "nlp", "--robust", "10", "--objective",
                     obj, "--out", str(d), "--quiet"]) == 0
        out[obj] = Design.read(d / "design.json")
        out[obj + "_json"] = json.loads((d / "design.json").read_text())
    return out


def _mean(problem, design, unc) -> float:
    scen = initial_scenarios(problem, unc, tuple(design.channels))
    vals = [objective(s.problem, replace(design, channels=tuple(s.channels)))["J"]
            for s in scen if s.q is not None and s.kind != "nominal"]
    return (design.objective["J"] + sum(vals)) / (len(vals) + 1)


def test_each_design_is_optimal_for_its_own_objective(designs):
    from fsf_opt.commands.robust_design import resolve_box

    p = load_problem("two_dof")
    unc, _ = resolve_box(p, 10.0)
    nom, mean = designs["nominal"], designs["mean"]
    assert mean.info["robust"]["objective"] == "mean"
    assert nom.info["robust"]["objective"] == "nominal"
    m_nom, m_mean = _mean(p, nom, unc), _mean(p, mean, unc)
    rec = mean.info["robust"]["mean"]
    assert rec["robust_J_mean"] == pytest.approx(m_mean, rel=1e-9)
    assert rec["nominal_J_mean"] == pytest.approx(m_nom, rel=1e-9)
    assert rec["scenarios"] == 5
    assert m_mean <= m_nom * (1 + 1e-9)                       # the mean is what it minimised
    assert mean.objective["J"] >= nom.objective["J"] * (1 - 1e-9)   # and the nominal J the other
    assert mean.info["robust"]["verdict"] == "robust"


def test_scenario_mean_gradient_matches_differences():
    p = load_problem("two_dof")
    from fsf_opt.commands.robust_design import resolve_box

    unc, _ = resolve_box(p, 10.0)
    chans = (("w1", "0"), ("w1", "1/2"), ("w1", "1"), ("w1", "3/2"))
    d = Design(problem="two_dof", method="user", channels=chans,
               gain=[[1.0, 2.0, 3.0, 0.2], [0.0, 0.0, 0.0, 0.0]])
    sm = ScenarioMean(initial_scenarios(p, unc, tuple(d.channels)))
    F = np.asarray(d.gain, float)
    J, g = sm(F)
    assert sm.count == 4 and np.isfinite(J)
    h = 1e-6
    for i, j in ((0, 0), (0, 2), (1, 1)):
        E = np.zeros_like(F)
        E[i, j] = h
        fd = (sm(F + E)[0] - sm(F - E)[0]) / (2 * h)
        assert g[i, j] == pytest.approx(fd, rel=1e-5, abs=1e-6 * abs(J))


def test_objective_mean_needs_robust(tmp_path, capsys):
    code = main(["design", "two_dof", "--method", "nlp", "--objective", "mean", "--out",
                 str(tmp_path / "x"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "`--objective mean`" in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_design_json_records_the_objective_and_the_mean(designs):
    rob = designs["mean_json"]["info"]["robust"]
    assert rob["objective"] == "mean" and rob["mean"]["scenarios"] == 5
    assert designs["nominal_json"]["info"]["robust"]["objective"] == "nominal"
    assert "mean" not in designs["nominal_json"]["info"]["robust"]
