"""The ``[design_model]`` truncation (fsf_opt.model.design_model, issue 8).

Reference values are the full model's own: the design model's frequencies are its
lowest ones, its sensor coordinates are the full model's sensor displacements, and a
design made on it is evaluated and reported on the full model.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fsf_opt import load_problem
from fsf_opt._errors import InputError, ProblemFileError
from fsf_opt.model.design_model import design_model, sensor_dofs
from fsf_opt.model.normal_modes import modal_basis
from fsf_opt.optimise.methods import make_design
from fsf_opt.realised.evaluate import objective
from problems import PROBLEM_DIR

BEAM = "cantilever_beam:12"


@pytest.fixture(scope="module")
def beam():
    return replace(load_problem(BEAM), candidates=("y4", "y7", "y10", "y13"))


def test_frequencies_and_damping_are_the_lowest_modes(beam):
    model = design_model(replace(beam, design_modes=9))
    full = np.sort(beam.structure.natural_frequencies())[:9]
    got = np.sort(model.structure.natural_frequencies())
    np.testing.assert_allclose(got, full, rtol=1e-9)
    phi, _ = modal_basis(model)
    modal_c = phi.T @ model.structure.C @ phi
    np.testing.assert_allclose(np.diag(modal_c) / (2 * got), beam.damping_ratio, rtol=1e-8)
    assert np.abs(modal_c - np.diag(np.diag(modal_c))).max() < 1e-9 * np.abs(modal_c).max()


def test_sensor_coordinates_are_sensor_displacements(beam):
    """The first p coordinates of the model are the full model's sensor DOFs: a static
    load on the model deflects them as the full model's retained modes do."""
    r = 9
    model = design_model(replace(beam, design_modes=r))
    labels = sensor_dofs(beam)
    assert model.structure.dof_labels[:len(labels)] == labels
    phi, _ = modal_basis(beam)
    lam = np.sort(beam.structure.natural_frequencies())[:r] ** 2
    f = beam.structure.D[:, 0]
    rows = [beam.structure.dof_index(x) for x in labels]
    w_trunc = phi[:, :r] @ ((phi[:, :r].T @ f) / lam)      # retained-mode static deflection
    z = np.linalg.solve(model.structure.K, model.structure.D[:, 0])
    np.testing.assert_allclose(z[:len(labels)], w_trunc[rows], rtol=1e-8,
                               atol=1e-12 * np.abs(w_trunc).max())


def test_design_on_model_is_reported_on_full_model(beam):
    p = replace(beam, design_modes=10)
    design = make_design(p, "transform")
    dm = design.info["design_model"]
    assert dm["modes"] == 10 and dm["full_n_dof"] == beam.structure.n_dof
    full = objective(beam, design)
    assert design.objective["J"] == pytest.approx(full["J"], rel=1e-9)
    assert design.objective["J_lqr"] == pytest.approx(full["J_lqr"], rel=1e-12)
    model = objective(design_model(p), design)
    assert dm["ratio"] == pytest.approx(model["ratio"], rel=1e-9)
    assert dm["ratio_gap"] == pytest.approx(full["ratio"] / model["ratio"] - 1, abs=1e-9)
    assert dm["ratio"] != pytest.approx(full["ratio"], rel=1e-6)   # the gap is real


def test_model_only_values_are_labelled(beam):
    """What was evaluated on the design model only (the NLP's integer-channel variant)
    says so once the design is reported on the full model."""
    from fsf_opt.optimise.methods import _on_full_model
    from fsf_opt.thesis.baseline import transform_baseline

    p = replace(beam, design_modes=10)
    model = design_model(p)
    design = transform_baseline(model).design
    design = design.with_(objective=objective(model, design),
                          info=dict(design.info, integer_only={"J": 1.0, "ratio": 1.0}))
    out = _on_full_model(p, model, design)
    assert out.info["integer_only"]["on"] == "design model"
    assert out.objective["J"] == pytest.approx(objective(beam, design)["J"], rel=1e-12)


def test_lqr_method_designs_on_the_full_model(beam):
    design = make_design(replace(beam, design_modes=10), "lqr")
    assert "design_model" not in design.info
    assert len(design.channels) == 2 * beam.structure.n_dof


def _write(tmp_path: Path, extra: str, x0: str = '"modal"') -> Path:
    text = (PROBLEM_DIR / "cantilever_beam.toml").read_text().replace('X0 = "modal"',
                                                                       f"X0 = {x0}")
    path = tmp_path / "beam.toml"
    path.write_text(text + "\n" + extra if extra.startswith("[") else extra + text)
    return path


@pytest.mark.parametrize(("extra", "x0", "error", "field"), [
    ("[design_model]\nmodes = 1.5\n", '"modal"', ProblemFileError, "design_model.modes"),
    ("[design_model]\nmodes = 1\n", '"modal"', InputError, "design_model.modes"),
    ("[design_model]\nmodes = 26\n", '"modal"', InputError, "design_model.modes"),
    ("[design_model]\nmodes = 8\ncut = 3\n", '"modal"', ProblemFileError, "cut"),
    ("design_model = 8\n", '"modal"', ProblemFileError, "[design_model] must be a table"),
    ("[design_model]\nmodes = 8\n", '"identity"', InputError, "weights.X0"),
])
def test_bad_design_model_names_the_field(tmp_path, extra, x0, error, field):
    with pytest.raises(error, match=field.replace("[", r"\[").replace(".", r"\.")):
        load_problem(str(_write(tmp_path, extra, x0)))


def test_design_model_from_file(tmp_path):
    p = load_problem(str(_write(tmp_path, "[design_model]\nmodes = 16\n")))
    assert p.design_modes == 16 and design_model(p).structure.n_dof == 16
    with pytest.raises(InputError, match="fewer than the 11 sensor DOFs"):
        design_model(replace(p, design_modes=8))


def test_cli_reports_the_design_model_and_the_gap(tmp_path, capsys):
    import json

    from fsf_opt.commands.cli import main

    path = _write(tmp_path, "[design_model]\nmodes = 16\n")
    out = tmp_path / "d"
    assert main(["design", str(path), "--method", "transform", "--out", str(out),
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "designed on the 16 lowest of 22 modes ([design_model])" in text
    d = json.loads((out / "design.json").read_text())
    dm = d["info"]["design_model"]
    assert dm["modes"] == 16 and dm["full_n_dof"] == 22
    assert d["objective"]["ratio"] == pytest.approx(dm["ratio"] * (1 + dm["ratio_gap"]),
                                                    rel=1e-12)


def test_cli_bad_design_model_is_one_line(tmp_path, capsys):
    from fsf_opt.commands.cli import main

    path = _write(tmp_path, "[design_model]\nmodes = 0\n")
    assert main(["design", str(path), "--method", "transform", "--out",
                 str(tmp_path / "d"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "design_model.modes" in err and err.count("\n") == 1 and "Traceback" not in err


def test_gap_line_names_the_unstable_loop():
    from fsf_opt.commands.design import design_model_lines
    from fsf_opt.fractional.design import Design

    base = Design(problem="p", method="user", channels=[("y2", 0)], gain=[[1.0]])
    dm = {"modes": 4, "full_n_dof": 9, "ratio": 1.1, "ratio_gap": None}
    full_unstable = base.with_(objective={"stable": False}, info={"design_model": dm})
    model_unstable = base.with_(objective={"stable": True}, info={"design_model": dm})
    assert "full-model realised loop is unstable" in design_model_lines(full_unstable)[0]
    assert "design model's realised loop is unstable" in design_model_lines(model_unstable)[0]
    ok = base.with_(objective={"stable": True}, info={"design_model": dict(dm, ratio_gap=0.01)})
    assert "full model +1 %" in design_model_lines(ok)[0]
