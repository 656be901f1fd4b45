"""Problem files and the CLI's handling of bad input (one line, exit 2, no traceback)."""

from __future__ import annotations

import pytest

from fsf_opt import InputError, ProblemFileError
from fsf_opt.commands.cli import main
from fsf_opt.model.problem import initial_covariance, load_problem
from problems import shipped_problems

GOOD = """
name = "t"
[structure]
kind = "matrices"
M = [[0.5, 0.0], [0.0, 0.5]]
K = [[6.0, -2.0], [-2.0, 6.0]]
D = [[1.0], [0.0]]
[baseline]
sensors = ["w1"]
"""


def test_shipped_problems_load():
    names = set(shipped_problems())
    assert {"two_dof", "two_dof_viscoelastic", "abe_beam"} <= names
    for name in names:
        p = load_problem(name)
        assert p.structure.n_dof >= 2 and p.Q.shape == (2 * p.structure.n_dof,) * 2


def test_cli_problems(capsys):
    assert main(["problems"]) == 0
    assert "abe_beam" in capsys.readouterr().out


@pytest.mark.parametrize("text, match", [
    ("this is = = not toml", "malformed TOML"),
    ("[weights]\nR = 1", r"missing section \[structure\]"),
    (GOOD.replace('kind = "matrices"', 'kind = "truss"'), "structure.kind"),
    (GOOD.replace("[[0.5, 0.0], [0.0, 0.5]]", "[[0.5, 0.1], [0.0, 0.5]]"),
     "`structure.M` must be symmetric"),
    (GOOD.replace("[[0.5, 0.0], [0.0, 0.5]]", "[[-0.5, 0.0], [0.0, 0.5]]"),
     "`structure.M` must be positive definite"),
    (GOOD.replace("D = [[1.0], [0.0]]", "D = [[1.0, 0.0, 1.0]]"), "`structure.D` must have shape"),
    (GOOD.replace('sensors = ["w1"]', 'sensors = ["w7"]'), "unknown DOF label 'w7'"),
    (GOOD + "[fractional]\nn = 0\n", "fractional.n"),
    (GOOD.replace("[baseline]", "[baseline]\norders = [\"1/97\"]"), "denominator"),
    (GOOD + "[weights]\nR = -1\n", "weights.R"),
    (GOOD + "[weights]\nX0 = \"random\"\n", "weights.X0"),
    (GOOD + "[sensors]\nbudget = 5\n", "budget"),
    (GOOD + "[realisation]\nband = [10, 1]\n", "realisation.band"),
    ("bogus = 1\n" + GOOD, "unknown top-level key"),
    (GOOD + "bogus = 1\n", r"unknown field\(s\) in \[baseline\]"),
    (GOOD.replace('kind = "matrices"', 'kind = "matrices"\nE = 1'), "unknown field"),
])
def test_bad_problem_files(tmp_path, capsys, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises((InputError, ProblemFileError), match=match):
        load_problem(str(path))
    assert main(["design", str(path), "--method", "lqr", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and err.startswith("fsf-opt: error:")


def test_unknown_problem_name(capsys):
    assert main(["design", "no_such_problem", "--method", "lqr"]) == 2
    assert "unknown problem" in capsys.readouterr().err


def test_calibration_without_targets(tmp_path):
    text = (shipped_problems()["abe_beam"].read_text()
            .replace("[calibration]\ntargets = [12.355, 147.24]", ""))
    path = tmp_path / "abe.toml"
    path.write_text(text)
    with pytest.raises(ProblemFileError, match="calibration.targets"):
        load_problem(str(path))


def test_initial_covariances(two_dof, tmp_path):
    import numpy as np

    assert np.array_equal(initial_covariance(two_dof), np.eye(4))
    path = tmp_path / "imp.toml"
    path.write_text(GOOD + '[weights]\nX0 = {impulse = ["w1"]}\n')
    X0 = initial_covariance(load_problem(str(path)))
    assert X0[2, 2] == pytest.approx(4.0) and np.count_nonzero(X0) == 1
    path.write_text(GOOD + '[weights]\nX0 = "modal"\n')
    p = load_problem(str(path))
    X0 = initial_covariance(p)
    # unit modal energy: trace(blkdiag(K, M) X0) = 2 per mode
    assert np.trace(p.Q @ X0) == pytest.approx(4.0)
