"""Loads: the disturbance index J_d against closed forms, frequency integrals and long
simulated records; bad input in [disturbance] and [outputs] and in record files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsf_opt import InputError, ProblemFileError
from fsf_opt.fractional.design import Design
from fsf_opt.fractional.expanded import Channel
from fsf_opt.model.loads import with_index
from fsf_opt.model.problem import problem_from_dict
from fsf_opt.realised.evaluate import lqr_bound, objective
from fsf_opt.realised.ground_motion import load_psd, read_record, simulate_record, synthetic_record
from fsf_opt.realised.h2_index import stationary_rms

M1, K1, Z1, S0 = 2.0, 50.0, 0.05, 0.3


def _sdof(**dist) -> dict:
    return {"structure": {"kind": "matrices", "M": [[M1]], "K": [[K1]], "D": [[1.0]],
                          "dof_labels": ["x"], "actuator_labels": ["u"]},
            "weights": {"R": 1.0, "damping_ratio": Z1}, "sensors": {"candidates": ["x"]},
            "disturbance": {"kind": "force", "pattern": {"x": 1.0}, "S0": S0, **dist},
            "outputs": {"displacement": {"x": 1.0}, "force": {"u": 0.5}}}


def _building(**dist) -> dict:
    """Two storeys, 3 % damping, ground motion, an actuator at each floor."""
    return {"structure": {"kind": "chain", "masses": [1.0, 1.0], "springs": [400.0, 300.0],
                          "actuators": ["m1", "m2"]},
            "weights": {"R": 1.0, "damping_ratio": 0.03},
            "realisation": {"band": [0.1, 1000.0], "sections": 6},
            "disturbance": {"kind": "ground", "spectrum": "kanai_tajimi", "S0": 0.02,
                            "omega_g": 15.0, "zeta_g": 0.6, **dist},
            "outputs": {"drift": [{"upper": "m1", "weight": 100.0},
                                  {"upper": "m2", "lower": "m1", "weight": 50.0}],
                        "acceleration": ["m2"], "force": {"m1": 1e-3, "m2": 2e-3}}}


def test_sdof_white_force_closed_form():
    """m x'' + c x' + k x = w (two-sided PSD S0): E[x^2] = pi S0 / (2 zeta omega^3 m^2);
    with velocity feedback u = -g x' (c -> c + g): J_d = q pi S0 / (k c') + r g^2 pi S0 /
    (m c'), through the accurate index of the realised loop."""
    p = problem_from_dict(_sdof())
    w = math.sqrt(K1 / M1)
    free = stationary_rms(p)
    assert free["outputs"]["x"] ** 2 == pytest.approx(math.pi * S0 / (2 * Z1 * w**3 * M1**2),
                                                      rel=1e-10)
    g = 3.0
    design = Design(problem="sdof", method="lqr", channels=(Channel("x", 1),),
                    gain=np.array([[g]]))
    c = 2 * Z1 * w * M1 + g
    expect = math.pi * S0 / (K1 * c) + 0.5 * g**2 * math.pi * S0 / (M1 * c)
    obj = objective(with_index(p, "disturbance"), design)
    assert obj["J"] == pytest.approx(expect, rel=1e-9)
    assert stationary_rms(p, design)["J_d"] == pytest.approx(expect, rel=1e-8)
    assert obj["J_lqr"] <= obj["J"] + obj["J_error"]


def test_kanai_tajimi_index_matches_frequency_integral():
    """Uncontrolled 2-storey building under Kanai-Tajimi ground motion: J_d (Lyapunov, on
    the plant augmented with the shaping filter) equals int S_ag |H_z|^2 d omega."""
    p = problem_from_dict(_building())
    s = p.structure
    om = np.linspace(-400.0, 400.0, 80001)
    Sa = load_psd(p.loads.disturbance, om)
    r = np.ones(2)
    Cw = p.loads.outputs.Cw
    q = p.loads.outputs.q
    H = np.linalg.solve(-(om[:, None, None] ** 2) * s.M + 1j * om[:, None, None] * s.C + s.K,
                        np.broadcast_to(-(s.M @ r), (om.size, 2))[..., None])[..., 0]
    total = (np.abs(H @ Cw.T) ** 2 @ q) * Sa
    integral = float(np.sum(total) * (om[1] - om[0]))
    assert stationary_rms(p)["J_d"] == pytest.approx(integral, rel=2e-3)


def test_kanai_tajimi_psd_formula():
    p = problem_from_dict(_building())
    wg, zg, w = 15.0, 0.6, np.array([0.0, 5.0, 15.0, 40.0])
    expect = 0.02 * (wg**4 + 4 * zg**2 * wg**2 * w**2) / ((wg**2 - w**2) ** 2
                                                          + 4 * zg**2 * wg**2 * w**2)
    assert np.allclose(load_psd(p.loads.disturbance, w), expect, rtol=1e-12)


def test_lqr_bound_below_designs_and_uncontrolled():
    p = problem_from_dict(_building())
    dp = with_index(p, "disturbance")
    design = Design(problem="b", method="lqr", channels=(Channel("m1", 1), Channel("m2", 1)),
                    gain=np.diag([5.0, 5.0]))
    obj = objective(dp, design)
    assert lqr_bound(dp) < obj["J"] < stationary_rms(p)["J_d"]
    assert obj["J"] == pytest.approx(stationary_rms(p, design)["J_d"], rel=1e-7)


def test_long_record_rms_matches_stationary():
    """A 200 s stationary synthetic record: the RMS drift and force of the controlled
    realised loop agree with the stationary (Lyapunov) values to a few per cent."""
    p = problem_from_dict(_building())
    design = Design(problem="b", method="lqr",
                    channels=(Channel("m1", "1/2"), Channel("m2", 1)),
                    gain=np.array([[20.0, 0.0], [0.0, 5.0]]))
    st = stationary_rms(p, design)
    t, a = synthetic_record(p.loads.disturbance, duration=200.0, dt=0.02, seed=3,
                            omega_max=100.0)
    res = simulate_record(p, design, t, a)
    skip = t > 20.0                                 # past the start-up transient
    for name, y in res["outputs"].items():
        assert np.sqrt(np.mean(y[skip] ** 2)) == pytest.approx(st["outputs"][name], rel=0.05)
    for name, u in res["force"].items():
        assert np.sqrt(np.mean(u[skip] ** 2)) == pytest.approx(st["force"][name], rel=0.05)
    acc = res["acceleration"]["m2"]
    assert np.sqrt(np.mean(acc[skip] ** 2)) == pytest.approx(st["acceleration"]["m2"],
                                                             rel=0.05)


@pytest.mark.parametrize(("section", "change", "match"), [
    ("disturbance", {"S0": -1.0}, "disturbance.S0"),
    ("disturbance", {"omega_g": float("nan")}, "disturbance.omega_g"),
    ("disturbance", {"zeta_g": -0.1}, "disturbance.zeta_g"),
    ("disturbance", {"influence": ["q9"]}, "disturbance.influence"),
    ("disturbance", {"spectrum": "pink"}, "disturbance.spectrum"),
    ("disturbance", {"omega_f": 1.0}, "omega_f"),
    ("outputs", {"drift": [{"upper": "m7"}]}, "outputs.drift"),
    ("outputs", {"force": {"m1": 1.0}}, "outputs.force"),
    ("outputs", {"acceleration": ["top"]}, "outputs.acceleration"),
    ("outputs", {"drift": [{"upper": "m1", "weight": 0.0}]}, "positive weight"),
    ("outputs", {"drift": [{"upper": "m1", "weight": -1.0}]}, r"outputs.drift\[0\].weight"),
])
def test_bad_sections_name_the_field(section, change, match):
    data = _building()
    data[section] = dict(data[section], **change)
    with pytest.raises((InputError, ProblemFileError), match=match):
        problem_from_dict(data)


def test_bad_force_pattern_shape():
    data = _sdof()
    data["disturbance"]["pattern"] = [[1.0], [2.0]]
    with pytest.raises(InputError, match="disturbance.pattern"):
        problem_from_dict(data)


def _storeys(**extra) -> dict:
    """Five storeys, ground motion, drifts at the bottom and the top, two sensor DOFs."""
    return {"structure": {"kind": "chain", "count": 5, "masses": 100.0, "springs": [1e5] * 5,
                          "actuators": ["m1", "m2"]},
            "weights": {"R": 1e-4, "damping_ratio": 0.02, "X0": "modal"},
            "sensors": {"candidates": ["m1", "m2"]},
            "realisation": {"band": [0.5, 1000.0], "sections": 8},
            "disturbance": {"kind": "ground", "spectrum": "kanai_tajimi", "S0": 0.01,
                            "omega_g": 15.6, "zeta_g": 0.6},
            "outputs": {"drift": [{"upper": "m1", "weight": 1e4},
                                  {"upper": "m5", "lower": "m4", "weight": 1e4}],
                        "acceleration": ["m5"], "force": {"m1": 1e-4, "m2": 1e-4}}, **extra}


_FRAC = Design(problem="b", method="nlp", channels=(Channel("m1", "1/2"), Channel("m1", 1),
                                                    Channel("m2", 1)),
               gain=np.array([[300.0, 200.0, 0.0], [0.0, 0.0, 200.0]]))


@pytest.mark.parametrize("spectrum", ["kanai_tajimi", "white"])
def test_design_model_of_every_mode_carries_the_load_exactly(spectrum):
    """A [design_model] keeping every mode projects the load V' E: the same J_d and
    J_lqr as the full model (Kanai-Tajimi and white ground motion)."""
    import dataclasses

    from fsf_opt.model.design_model import design_model

    data = _storeys()
    if spectrum == "white":
        data["disturbance"] = {"kind": "ground", "spectrum": "white", "S0": 0.01}
    full = with_index(problem_from_dict(data), "disturbance")
    model = design_model(dataclasses.replace(full, design_modes=5))
    assert model.structure.dof_labels[:2] == ("m1", "m2")
    assert objective(model, _FRAC)["J"] == pytest.approx(objective(full, _FRAC)["J"],
                                                         rel=1e-9)
    assert lqr_bound(model) == pytest.approx(lqr_bound(full), rel=1e-9)


def test_design_model_truncation_gap_is_small():
    """Four of five modes (the file's largest truncation): J_d within 0.2 % of the full
    model's, J_lqr within 0.1 % (the dropped top mode carries little drift)."""
    from fsf_opt.model.design_model import design_model

    full = with_index(problem_from_dict(_storeys()), "disturbance")
    model = design_model(with_index(problem_from_dict(_storeys(design_model={"modes": 4})),
                                    "disturbance"))
    assert model.structure.n_dof == 4 and model.loads.outputs.acceleration == ()
    gap = objective(model, _FRAC)["J"] / objective(full, _FRAC)["J"] - 1
    assert 0 < abs(gap) < 2e-3
    assert lqr_bound(model) == pytest.approx(lqr_bound(full), rel=1e-3)


def test_lqr_store_key_includes_the_load():
    from fsf_opt.realised.lqr_store import problem_key

    keys = set()
    for S0, wg in ((0.01, 15.6), (0.02, 15.6), (0.01, 12.0)):
        data = _storeys()
        data["disturbance"].update(S0=S0, omega_g=wg)
        keys.add(problem_key(with_index(problem_from_dict(data), "disturbance")))
    data["disturbance"]["spectrum"] = "white"
    del data["disturbance"]["omega_g"], data["disturbance"]["zeta_g"]
    keys.add(problem_key(with_index(problem_from_dict(data), "disturbance")))
    keys.add(problem_key(problem_from_dict(data)))
    assert len(keys) == 5


def test_index_disturbance_needs_the_sections():
    data = _sdof()
    del data["disturbance"], data["outputs"]
    with pytest.raises(InputError, match="--index disturbance"):
        with_index(problem_from_dict(data), "disturbance")


@pytest.mark.parametrize(("text", "match"), [
    ("0 0.1\n0.01 nan\n", "NaN"),
    ("0 0.1\n0.02 0.2\n0.01 0.3\n", "not increasing"),
    ("0 0.1 3\n", "columns"),
    ("0 0.1\n", "at least 2 rows"),
])
def test_bad_record_files(tmp_path, text, match):
    f = tmp_path / "rec.txt"
    f.write_text(text)
    with pytest.raises(InputError, match=match):
        read_record(f)


def test_record_file_reads(tmp_path):
    f = tmp_path / "rec.csv"
    f.write_text("# t, a\n0, 0.0\n0.01, 0.5\n0.02, -0.25\n")
    t, a = read_record(f)
    assert t.tolist() == [0.0, 0.01, 0.02] and a.tolist() == [0.0, 0.5, -0.25]


def test_record_response_ignores_the_index_view():
    """The record drives the structure directly: the loop of the disturbance view (with
    the idle shaping-filter states) responds exactly as the initial-index loop."""
    p = problem_from_dict(_building())
    design = Design(problem="b", method="lqr", channels=(Channel("m1", "1/2"),),
                    gain=np.array([[10.0], [0.0]]))
    t, a = synthetic_record(p.loads.disturbance, duration=5.0, dt=0.02, seed=1,
                            envelope=(0.5, 2.0, 0.5))
    r0 = simulate_record(p, design, t, a)
    r1 = simulate_record(with_index(p, "disturbance"), design, t, a)
    for group in ("outputs", "acceleration", "force"):
        for k, v in r0[group].items():
            assert np.allclose(r1[group][k], v, rtol=1e-9, atol=1e-12 * np.max(np.abs(v)))
    assert np.max(np.abs(r0["force"]["m1"])) > 0


def test_clough_penzien_psd_formula():
    p = problem_from_dict(_building(spectrum="clough_penzien", omega_f=1.5, zeta_f=0.6))
    wg, zg, wf, zf = 15.0, 0.6, 1.5, 0.6
    w = np.array([0.3, 1.5, 5.0, 15.0, 40.0])
    kt = 0.02 * (wg**4 + 4 * zg**2 * wg**2 * w**2) / ((wg**2 - w**2) ** 2
                                                      + 4 * zg**2 * wg**2 * w**2)
    hp = w**4 / ((wf**2 - w**2) ** 2 + 4 * zf**2 * wf**2 * w**2)
    assert np.allclose(load_psd(p.loads.disturbance, w), kt * hp, rtol=1e-12)


def test_disturbance_index_gradient_matches_finite_differences():
    """dJ_d/dF of the realised loop augmented with the Kanai-Tajimi filter (rank-one X0
    on the filter states) against central differences."""
    from fsf_opt.realised.evaluate import realised_loop
    from fsf_opt.realised.performance import closed_loop_cost

    dp = with_index(problem_from_dict(_building()), "disturbance")
    loop = realised_loop(dp, (Channel("m1", "1/2"), Channel("m2", 1)))
    F = np.array([[20.0, 1.0], [-2.0, 5.0]])
    cost = closed_loop_cost(loop.A, loop.B, loop.C, F, loop.Q, loop.R, loop.X0, gradient=True)
    fd = np.zeros_like(F)
    for i in range(F.shape[0]):
        for j in range(F.shape[1]):
            h = 1e-5 * max(1.0, abs(F[i, j]))
            E = np.zeros_like(F)
            E[i, j] = h
            Jp = closed_loop_cost(loop.A, loop.B, loop.C, F + E, loop.Q, loop.R, loop.X0).J
            Jm = closed_loop_cost(loop.A, loop.B, loop.C, F - E, loop.Q, loop.R, loop.X0).J
            fd[i, j] = (Jp - Jm) / (2 * h)
    assert np.allclose(cost.gradient, fd, rtol=1e-5, atol=1e-9 * abs(cost.J))


def test_initial_view_undoes_the_disturbance_view():
    from fsf_opt.model.loads import initial_view
    from fsf_opt.realised.plant import realised_plant

    p = problem_from_dict(_building())
    dp = with_index(p, "disturbance")
    assert realised_plant(dp).n == realised_plant(p).n + 2       # Kanai-Tajimi states
    back = initial_view(dp)
    assert back.X0_spec == p.X0_spec and np.array_equal(back.Q, p.Q)
    assert np.array_equal(back.R, p.R) and realised_plant(back).n == realised_plant(p).n
    assert with_index(dp, "disturbance") is dp and initial_view(p) is p


def test_undamped_structure_has_no_stationary_ratio():
    """Without damping the uncontrolled response to a load has no stationary RMS: the
    ratios are nan, never 0."""
    from fsf_opt.commands.loads_report import stationary_summary

    data = _building()
    data["weights"] = {"R": 1.0}
    p = problem_from_dict(data)
    design = Design(problem="b", method="lqr", channels=(Channel("m1", 1), Channel("m2", 1)),
                    gain=np.diag([5.0, 5.0]))
    st = stationary_summary(p, design)
    assert st["uncontrolled"]["J_d"] == np.inf
    assert all(np.isnan(r) for r in st["ratio"]["outputs"].values())
    assert np.isfinite(st["controlled"]["J_d"])
