"""Robust certificates over parameter boxes (issue 9): known answers, bad input, truth models.

The 2-DOF loop below has a closed-form critical stiffness.  ``M = I/2``,
``K = s [[6, -2], [-2, 6]]``, actuator and sensor at m1, ``u = g w1 - c w1'``
(positive position feedback ``g``, velocity feedback ``c > 0``).  The closed loop
``M w'' + c e1 e1' w' + (K - g e1 e1') w = 0`` is asymptotically stable iff
``K - g e1 e1'`` is positive definite (the damper at m1 sees both modes), i.e.
``(6 s - g) 6 s > 4 s^2``, i.e. ``s > 3 g / 16``.  In the ideal loop (base order 1/2,
channels of order 0 and 1 only) the eigenvalues are ``lambda = s_pole^(1/2)``, so
Matignon's sector test is the same condition.
"""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt import InputError
from fsf_opt.commands.cli import main
from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import problem_from_dict
from fsf_opt.model.uncertainty import Uncertainty, scaling_box
from verification.box._affine_loop import loops_for
from verification.box._worst_case import angle_margin
from verification.robust._robust_cert import loop_verdict

BASE = {
    "structure": {"kind": "matrices", "M": [[0.5, 0.0], [0.0, 0.5]],
                  "K": [[6.0, -2.0], [-2.0, 6.0]], "D": [[1.0], [0.0]],
                  "dof_labels": ["w1", "w2"], "actuator_labels": ["u1"]},
    "weights": {"R": 1.0},
}


def _design(g: float, c: float = 1.0) -> Design:
    return Design(problem="x", method="user", channels=[("w1", "0"), ("w1", "1")],
                  gain=[[-g, c]])


def _k_box(problem, lo: float, hi: float) -> Uncertainty:
    box = scaling_box(problem.structure, 0.0)
    k = box.parameters[1]
    from dataclasses import replace
    return replace(box, parameters=(replace(k, low=lo, high=hi),))


@pytest.fixture(scope="module")
def plant():
    return problem_from_dict(BASE, name="two_dof_k")


@pytest.mark.parametrize("kind", ["ideal", "realised"])
def test_box_inside_the_stable_range_is_robust(plant, kind):
    g = 4.0                                       # s_crit = 3 g / 16 = 0.75
    unc = _k_box(plant, 0.80, 1.2)
    loop = loops_for(plant, _design(g), unc, kind)[kind]
    v = loop_verdict(loop, *unc.box(), unc.names, floor=0.0, max_cpu=20, max_boxes=400)
    assert v["verdict"] == "robust", v


def test_box_across_the_critical_stiffness_is_not_robust(plant):
    g = 4.0
    unc = _k_box(plant, 0.6, 0.9)
    loop = loops_for(plant, _design(g), unc, "ideal")["ideal"]
    v = loop_verdict(loop, *unc.box(), unc.names, floor=0.0, max_cpu=20, max_boxes=400)
    assert v["verdict"] == "not robust"
    assert v["worst_point"]["K"] <= 0.75 * (1 + 1e-6)     # the unstable side, s <= 3 g / 16
    assert v["unstable_pole"]["s_real"] >= 0


def test_box_just_above_the_critical_stiffness(plant):
    """Lower edge 0.5 % above s_crit: proved robust; 0.5 % below: refuted."""
    g = 4.0
    for lo, want in ((0.75 * 1.005, "robust"), (0.75 * 0.995, "not robust")):
        unc = _k_box(plant, lo, 1.0)
        loop = loops_for(plant, _design(g), unc, "ideal")["ideal"]
        v = loop_verdict(loop, *unc.box(), unc.names, floor=0.0, max_cpu=20, max_boxes=2000)
        assert v["verdict"] == want, (lo, v)


@pytest.mark.parametrize("seed", range(6))
def test_random_boxes_near_instability_are_never_called_robust_wrongly(plant, seed):
    rng = np.random.default_rng(seed)
    g = rng.uniform(2.0, 8.0)
    c = rng.uniform(0.2, 2.0)
    s_crit = 3 * g / 16
    lo = s_crit * (1 + rng.uniform(-0.01, 0.01))
    hi = lo * rng.uniform(1.05, 1.3)
    unc = _k_box(plant, lo, hi)
    loop = loops_for(plant, _design(g, c), unc, "ideal")["ideal"]
    v = loop_verdict(loop, *unc.box(), unc.names, floor=0.0, max_cpu=10, max_boxes=300)
    dense = np.linspace(lo, hi, 400)
    unstable = [s for s in dense if angle_margin(loop.matrix(np.array([s])), "ideal", 0.5)[0]
                <= 0]
    if unstable or lo <= s_crit:
        assert v["verdict"] != "robust", (lo, s_crit, v)
    if v["verdict"] == "not robust":
        assert v["worst_point"]["K"] <= s_crit * (1 + 1e-6)


def test_affine_beam_model_matches_a_rebuilt_beam():
    from fsf_opt.model.builders import euler_bernoulli_beam
    from fsf_opt.model.problem import load_problem

    p = load_problem("abe_beam_realistic")
    unc = p.uncertainty
    q = np.array([1.07, 0.93, 1.2, 0.8, p.damping_ratio])
    s = unc.structure_at(p.structure, q)
    kt, kr = p.calibration.parameters
    ref = euler_bernoulli_beam(elements=10, length=70.75, EI=10.8e6 * 6.508e-2 * 1.07,
                               rhoA=2.591e-4 * 0.7656 * 0.93, root_translational=1.2 * kt,
                               root_rotational=0.8 * kr, tip_mass=2.847e-2,
                               tip_inertia=0.2562, actuators=("y5",))
    assert np.allclose(s.K, ref.K, rtol=1e-12, atol=1e-9 * np.abs(ref.K).max())
    assert np.allclose(s.M, ref.M, rtol=1e-12, atol=1e-12 * np.abs(ref.M).max())


def test_truth_model_maps_labels_by_position():
    from fsf_opt.model.problem import load_problem
    from fsf_opt.model.truth import truth_design, truth_problem

    p = load_problem("abe_beam_realistic")
    t, labels = truth_problem(p)
    assert t.structure.n_dof == 82 and labels["y5"] == "y17" and labels["y1"] == "y1"
    assert t.structure.D[t.structure.dof_index("y17"), 0] == 1.0
    assert t.structure.natural_frequencies()[0] == pytest.approx(12.355, rel=1e-3)
    d = truth_design(_design(1.0).with_(channels=(("y5", "1"), ("y11", "0"))), labels, t)
    assert [c.dof for c in d.channels] == ["y17", "y41"]


def _with_unc(unc: dict, base: dict | None = None) -> dict:
    data = {k: dict(v) for k, v in (base or BASE).items()}
    data["uncertainty"] = unc
    return data


@pytest.mark.parametrize("unc, field", [
    ({"K": -0.1}, "uncertainty.K"),
    ({"K": [0.1, -0.1]}, "uncertainty.K"),
    ({"EI": 0.1}, "uncertainty.EI"),
    ({"damping_ratio": [0.0, 1.2]}, "uncertainty.damping_ratio"),
    ({"damping_ratio": [-0.1, 0.1]}, "uncertainty.damping_ratio"),
    ({"min_damping": 2.0}, "uncertainty.min_damping"),
    ({"truth": {"file": "x.toml", "labels": {"y9": "y1"}}}, "uncertainty.truth.labels"),
    ({"truth": {"elements": 40}}, "uncertainty.truth.elements"),
])
def test_bad_uncertainty_names_the_field(unc, field):
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        problem_from_dict(_with_unc(unc))


def test_cli_bad_uncertainty_exit_2(tmp_path, capsys):
    d = _design(4.0)
    d = d.with_(problem=str(tmp_path / "p.toml"))
    d.write(tmp_path)
    (tmp_path / "p.toml").write_text(
        "[structure]\nkind = \"matrices\"\nM = [[0.5, 0.0], [0.0, 0.5]]\n"
        "K = [[6.0, -2.0], [-2.0, 6.0]]\nD = [[1.0], [0.0]]\ndof_labels = [\"w1\", \"w2\"]\n"
        "[uncertainty]\nK = -0.1\n")
    capsys.readouterr()
    assert main(["certify", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "uncertainty.K" in err and "Traceback" not in err


def test_cli_robust_without_box_is_bad_input(tmp_path, capsys):
    from fsf_opt.model.problem import load_problem
    from fsf_opt.thesis.baseline import transform_baseline

    transform_baseline(load_problem("two_dof")).design.write(tmp_path)
    capsys.readouterr()
    assert main(["certify", str(tmp_path), "--robust"]) == 2
    assert "[uncertainty]" in capsys.readouterr().err


def test_two_dof_transform_robust_at_10_percent(two_dof):
    from fsf_opt.thesis.baseline import transform_baseline
    from verification.design import certify_design

    cert = certify_design(two_dof, transform_baseline(two_dof).design, loop="both",
                          robust=10.0, samples=4)
    rb = cert.robust_box
    assert rb["verdict"] == "robust"
    assert set(rb["loops"]) == {"ideal", "realised"}
    assert any(f.startswith("Robust certificate") for f in cert.findings)


def test_marginal_below_the_floor(two_dof):
    from fsf_opt.thesis.baseline import transform_baseline
    from verification.design import certify_design

    d = transform_baseline(two_dof).design
    assert certify_design(two_dof, d, loop="ideal").verdict == "certified"
    cert = certify_design(two_dof, d, loop="ideal", min_damping=0.5)
    assert cert.verdict == "marginal"
    marg = cert.damping["loops"]["ideal"]["marginal"]
    assert marg and all(m["damping"] < 0.5 and m["frequency_rad_s"] > 0 for m in marg)
    with pytest.raises(InputError, match="--min-damping"):
        certify_design(two_dof, d, min_damping=1.5)


@pytest.mark.parametrize("cpu", ["0", "-5", "nan", "40000"])
def test_cli_bad_robust_cpu_exit_2(tmp_path, capsys, cpu):
    from fsf_opt.model.problem import load_problem
    from fsf_opt.thesis.baseline import transform_baseline

    transform_baseline(load_problem("two_dof")).design.write(tmp_path)
    capsys.readouterr()
    assert main(["certify", str(tmp_path), "--robust", "10", "--robust-cpu", cpu]) == 2
    err = capsys.readouterr().err
    assert "--robust-cpu" in err and "Traceback" not in err
