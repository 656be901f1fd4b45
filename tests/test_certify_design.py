"""Design-level certificates and ``fsf-opt certify`` (docs/conventions.md, certificates)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fsf_opt import InputError
from fsf_opt.commands.cli import main
from fsf_opt.fractional.design import ideal_loop_matrix
from fsf_opt.thesis.baseline import reduced_baseline, transform_baseline
from verification.design import certify_design


@pytest.mark.parametrize("fixture", ["two_dof", "two_dof_visco"])
def test_thesis_example1_loops_are_certified(fixture, request):
    problem = request.getfixturevalue(fixture)
    design = transform_baseline(problem).design
    cert = certify_design(problem, design, loop="both")
    assert cert.verdict == "certified"
    for c in cert.loops.values():
        assert c.stable and c.certified and c.margin_rad > 0
    assert not any(cert.unstable_modes.values())


def test_destabilised_gain_is_reported_with_the_failing_mode(two_dof):
    design = transform_baseline(two_dof).design
    bad = design.with_(gain=-20 * np.asarray(design.gain))
    cert = certify_design(two_dof, bad, loop="both")
    assert cert.verdict == "unstable" and not cert.certified
    modes = cert.unstable_modes["ideal"]
    assert modes and all(m["growth_rate"] >= 0 for m in modes)
    assert {m["nearest_fe_mode"] for m in modes} <= {1, 2}
    assert any("UNSTABLE" in f for f in cert.findings)


@pytest.mark.parametrize("baseline", [reduced_baseline, transform_baseline])
def test_abe_thesis_loops_are_refuted_on_the_full_model(abe, baseline):
    design = baseline(abe).design
    cert = certify_design(abe, design, loop="ideal")
    assert cert.verdict == "unstable"
    A, m = ideal_loop_matrix(abe, design)
    assert A.shape == (88, 88) and m == 2
    # every growing mode is one the transform left out (spillover), and the report says so
    assert all(md["nearest_fe_mode"] > 4 for md in cert.unstable_modes["ideal"])
    assert any("spillover" in f for f in cert.findings)


def test_abe_lqr_ideal_loop_is_certified(abe):
    from fsf_opt.thesis.baseline import lqr_baseline

    cert = certify_design(abe, lqr_baseline(abe).design, loop="ideal")
    assert cert.loops["ideal"].verdict == "certified"
    # issue 9: the undamped thesis model leaves FE modes above the band at zeta ~ 1e-5,
    # below the default floor 1e-4, so the design-level verdict is marginal
    assert cert.verdict == "marginal" and cert.damping["loops"]["ideal"]["marginal"]
    assert cert.loops["ideal"].method.startswith("modal")


def test_design_that_does_not_fit_the_problem(two_dof, abe):
    design = transform_baseline(two_dof).design
    with pytest.raises(InputError):
        certify_design(abe, design)
    with pytest.raises(InputError, match="--loop"):
        certify_design(two_dof, design, loop="imaginary")


def test_robust_polytope(two_dof):
    design = transform_baseline(two_dof).design
    cert = certify_design(two_dof, design, loop="ideal", robust=5.0, samples=20)
    assert cert.robust is not None and cert.robust.stable
    assert cert.robust.details.get("n_vertices") == 4
    assert any("Robustness" in f for f in cert.findings)


def _design_file(tmp_path, problem, method="transform"):
    out = tmp_path / method
    assert main(["design", problem, "--method", method, "--out", str(out), "--quiet"]) == 0
    return out / "design.json"


def test_cli_certify_outputs_and_exit_codes(tmp_path, capsys):
    path = _design_file(tmp_path, "two_dof")
    assert main(["certify", str(path), "--loop", "both"]) == 0
    data = json.loads((path.parent / "certificate.json").read_text())
    assert {"loop", "stable", "certified", "margin_rad", "unstable_modes"} <= set(data)
    assert data["certified"] is True and data["loop"] == "both"
    assert (path.parent / "poles.png").stat().st_size > 10_000
    assert "CERTIFIED" in (path.parent / "certificate.md").read_text()
    capsys.readouterr()
    abe = _design_file(tmp_path, "abe_beam")
    assert main(["certify", str(abe)]) == 1
    data = json.loads((abe.parent / "certificate.json").read_text())
    assert data["stable"] is False and data["unstable_modes"]
    assert {"s_real", "s_imag"} <= set(data["unstable_modes"][0])


@pytest.mark.parametrize("content, match", [
    ("{not json", "malformed JSON"),
    ('{"problem": "two_dof", "method": "transform"}', "missing the field"),
    ('{"problem": "two_dof", "method": "transform", "channels": [{"dof": "w1", "order": "1/2"}],'
     ' "gain": [[1.0, 2.0]]}', "one column per channel"),
    ('{"problem": "two_dof", "method": "transform", "channels": [{"dof": "w9", "order": "1/2"}],'
     ' "gain": [[1.0], [0.0]]}', "unknown DOF"),
    ('{"problem": "two_dof", "method": "transform", "channels": [{"dof": "w1", "order": 0.3183}],'
     ' "gain": [[1.0], [0.0]]}', "not a fraction"),
    ('{"problem": "two_dof", "method": "transform", "channels": [{"dof": "w1", "order": "5/2"}],'
     ' "gain": [[1.0], [0.0]]}', "base grid"),
    ('{"problem": "two_dof", "method": "magic", "channels": [{"dof": "w1", "order": "1/2"}],'
     ' "gain": [[1.0], [0.0]]}', "`method`"),
])
def test_cli_certify_bad_input(tmp_path, capsys, content, match):
    good = _design_file(tmp_path, "two_dof")
    assert main(["certify", str(good)]) == 0
    before = (good.parent / "certificate.json").read_text()
    bad = good.parent / "bad.json"
    bad.write_text(content)
    capsys.readouterr()
    assert main(["certify", str(bad), "--out", str(good.parent)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert match in err
    # a failed run leaves the earlier results in place
    assert (good.parent / "certificate.json").read_text() == before


def test_user_channel_off_the_problem_grid_is_rejected(two_dof):
    # the order rule (docs/cli.md, "Orders"): a D^(1/3) channel on a base-1/2 problem is an error
    # (it used to refine the base order to 1/6 silently)
    from fsf_opt._errors import InputError
    from fsf_opt.fractional.design import Design

    d = Design(problem="two_dof", method="user", channels=[("w1", "1/3"), ("w1", "1")],
               gain=[[0.0, 0.1], [0.0, 0.0]])
    with pytest.raises(InputError, match=r"`channels\[0\].order` 1/3 is off the base grid"):
        certify_design(two_dof, d, loop="ideal")


def test_cli_certify_missing_file(capsys):
    assert main(["certify", "/nonexistent/design.json"]) == 2
    assert "does not exist" in capsys.readouterr().err
