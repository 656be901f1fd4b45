"""The Davenport wind spectrum: the rational shaping-filter fit against the exact
spectrum (band error, variance), J_d of a wind-loaded building against the frequency
integral of the exact spectrum, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsf_opt import InputError, ProblemFileError
from fsf_opt.model.problem import problem_from_dict
from fsf_opt.model.wind import FIT_BAND, FIT_DB, davenport_psd, davenport_variance
from fsf_opt.realised.ground_motion import load_psd, synthetic_record
from fsf_opt.realised.h2_index import stationary_rms

U, L, S0 = 30.0, 1200.0, 2.0e3


def _tower(**dist) -> dict:
    """Three storeys (stiff: modes in the Davenport tail), wind on the top floor."""
    return {"structure": {"kind": "chain", "masses": [10.0, 10.0, 10.0],
                          "springs": [4e4, 4e4, 4e4], "actuators": ["m3"]},
            "weights": {"R": 1.0, "damping_ratio": 0.02},
            "disturbance": {"kind": "force", "pattern": {"m3": 1.0}, "spectrum": "davenport",
                            "S0": S0, "U": U, "L": L, **dist},
            "outputs": {"displacement": {"m3": 1.0}, "drift": [{"upper": "m1", "weight": 1.0}],
                        "force": {"m3": 1e-6}}}


def _disturbance():
    return problem_from_dict(_tower()).loads.disturbance


def test_fit_within_its_stated_error_over_the_band():
    c = 2 * math.pi * U / L
    om = c * np.logspace(math.log10(FIT_BAND[0]), math.log10(FIT_BAND[1]), 2001)
    err_db = 10 * np.log10(load_psd(_disturbance(), om) / davenport_psd(om, S0, U, L))
    assert np.max(np.abs(err_db)) < FIT_DB
    assert np.max(np.abs(err_db)) > 0.01          # a fit, not the exact shape


def test_fit_variance_matches_the_exact_variance():
    c = 2 * math.pi * U / L
    om = c * np.logspace(-6, 6, 24001)
    fit = 2 * np.trapezoid(load_psd(_disturbance(), om), om)
    exact = 2 * np.trapezoid(davenport_psd(om, S0, U, L), om)
    assert exact == pytest.approx(davenport_variance(S0, U, L), rel=1e-3)
    assert fit == pytest.approx(exact, rel=5e-3)


def test_wind_index_matches_the_exact_spectrum_integral():
    """Uncontrolled: E[y^2] from the Lyapunov solve on the plant with the fitted filter
    against int S_davenport |H_y|^2 d omega (exact spectrum): within the fit error."""
    p = problem_from_dict(_tower())
    s = p.structure
    om = np.linspace(1e-4, 400.0, 400001)
    H = np.linalg.solve(-(om[:, None, None] ** 2) * s.M + 1j * om[:, None, None] * s.C + s.K,
                        np.broadcast_to(p.loads.disturbance.E[:, 0], (om.size, 3))[..., None])
    roof = np.abs(H[:, 2, 0]) ** 2 * davenport_psd(om, S0, U, L)
    expect = 2 * float(np.trapezoid(roof, om))
    got = stationary_rms(p)["outputs"]["m3"] ** 2
    assert got == pytest.approx(expect, rel=0.02)


def test_synthetic_wind_record_has_the_spectrum_variance():
    """Stationary record (its variance is the spectrum's integral up to pi / (2 dt))."""
    t, a = synthetic_record(_disturbance(), duration=300.0, dt=0.1, seed=3)
    om = np.linspace(0.0, math.pi / 0.2, 20001)
    target = 2 * np.trapezoid(load_psd(_disturbance(), om), om)
    assert np.mean(a ** 2) == pytest.approx(target, rel=0.02)


@pytest.mark.parametrize(("change", "err", "match"), [
    ({"U": -3.0}, InputError, "disturbance.U"),
    ({"L": 0.0}, InputError, "disturbance.L"),
    ({"omega_g": 15.0}, ProblemFileError, "takes no omega_g"),
])
def test_bad_davenport_input(change, err, match):
    with pytest.raises(err, match=match):
        problem_from_dict(_tower(**change))


def test_davenport_is_a_force_load():
    data = _tower()
    data["disturbance"] = {"kind": "ground", "spectrum": "davenport", "S0": S0, "U": U, "L": L}
    with pytest.raises(InputError, match="wind force"):
        problem_from_dict(data)
    data = _tower(pattern=[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    with pytest.raises(InputError, match="one pattern column"):
        problem_from_dict(data)
    del data["disturbance"]["U"]
    data["disturbance"]["pattern"] = {"m3": 1.0}
    with pytest.raises(ProblemFileError, match="needs `U`"):
        problem_from_dict(data)


def test_full_information_bound_passes_its_accuracy_rule():
    """The CARE of the plant with the 7-state fitted filter meets the J_lqr accuracy rule
    (it fails with the fit band started at x = 0.01) and lies below the uncontrolled J_d."""
    from fsf_opt.model.loads import with_index
    from fsf_opt.realised.evaluate import lqr_bound

    data = _tower()
    data["sensors"] = {"candidates": ["m3"]}
    data["realisation"] = {"band": [0.1, 1000.0], "sections": 8}
    data["outputs"] = {"displacement": {"m3": 1e4}, "drift": [{"upper": "m1", "weight": 1e4}],
                       "force": {"m3": 1e-4}}
    p = problem_from_dict(data)
    assert 0 < lqr_bound(with_index(p, "disturbance")) < stationary_rms(p)["J_d"]
