"""The exact fractional (ideal) loop under a load record: the forced Mittag-Leffler
convolution against ``lsim`` for an ordinary system, zero record, and the realised loop
converging to the ideal one as the Oustaloup band widens."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lsim
from test_loads import _building

from fsf_opt import InputError, SolverError
from fsf_opt.fractional.design import Design
from fsf_opt.fractional.expanded import Channel
from fsf_opt.fractional.forced import simulate_ideal_forced
from fsf_opt.model.problem import problem_from_dict
from fsf_opt.realised import ground_motion
from fsf_opt.realised.ground_motion import simulate_record, simulate_record_ideal, synthetic_record

A2 = np.array([[0.0, 1.0], [-40.0, -0.8]])
B2 = np.array([0.0, 1.0])


def _record(n=1001, h=0.01, a0=0.7):
    t = h * np.arange(n)
    a = np.sin(3 * t) + 0.3 * np.random.default_rng(1).standard_normal(n)
    a[0] = a0
    return t, a


def test_order_one_is_the_first_order_hold():
    """q = 1: the convolution is lsim's exact linear-interpolation solution (a jump at 0)."""
    t, a = _record()
    _, _, x = lsim((A2, B2[:, None], np.eye(2), np.zeros((2, 1))), a, t, interp=True)
    z = simulate_ideal_forced(A2, 1, B2, t, a).z
    assert np.max(np.abs(z - x)) < 1e-9 * np.max(np.abs(x))


def test_half_order_chain_of_an_ordinary_system():
    """``D^(1/2) z1 = A z2 + b a``, ``D^(1/2) z2 = z1`` is ``x' = A x + b a`` for ``z2``."""
    t, a = _record()
    _, _, x = lsim((A2, B2[:, None], np.eye(2), np.zeros((2, 1))), a, t, interp=True)
    Z = np.block([[np.zeros((2, 2)), A2], [np.eye(2), np.zeros((2, 2))]])
    r = simulate_ideal_forced(Z, "1/2", np.r_[B2, 0.0, 0.0], t, a)
    assert np.max(np.abs(r.z[:, 2:] - x)) < 1e-9 * np.max(np.abs(x))
    assert r.imag_residual < 1e-12


def test_zero_record_gives_zero():
    t, _ = _record()
    Z = np.block([[np.zeros((2, 2)), A2], [np.eye(2), np.zeros((2, 2))]])
    assert not np.any(simulate_ideal_forced(Z, 0.5, np.r_[B2, 0, 0], t, 0 * t).z)


def test_bad_grids_and_defective_loops():
    t, a = _record(11)
    with pytest.raises(InputError, match="uniform grid"):
        simulate_ideal_forced(A2, 1, B2, t ** 1.5, a)
    with pytest.raises(InputError, match="uniform grid"):
        simulate_ideal_forced(A2, 1, B2, t + 0.01, a)
    with pytest.raises(SolverError, match="diagonalisable"):
        simulate_ideal_forced(np.array([[-1.0, 1.0], [0.0, -1.0]]), 1, B2, t, a)


def _fractional(band, sections):
    spec = _building()
    spec["realisation"] = {"band": list(band), "sections": sections}
    p = problem_from_dict(spec)
    d = Design(problem="b", method="nlp", channels=(Channel("m1", "1/2"), Channel("m2", "1/2"),
                                                    Channel("m1", 1)),
               gain=np.array([[3.0, 0.0, 2.0], [0.0, 3.0, 0.0]]))
    t, a = synthetic_record(p.loads.disturbance, duration=20.0, dt=0.01, seed=0,
                            envelope=(2.0, 8.0, 0.3))
    return simulate_record(p, d, t, a), simulate_record_ideal(p, d, t, a)


def _gap(real, ideal) -> float:
    """Largest RMS of (realised - ideal) over the RMS of realised, every output."""
    return max(float(np.sqrt(np.mean((ideal[g][k] - v) ** 2) / np.mean(v ** 2)))
               for g in ("outputs", "acceleration", "force") for k, v in real[g].items())


def test_realised_loop_converges_to_the_ideal_loop():
    """Fractional channels D^(1/2): the realised loop of a wide band agrees with the exact
    fractional loop to well under a per cent in RMS, and closer than a narrow band."""
    wide = _fractional((1e-2, 1e4), 24)
    narrow = _fractional((1.0, 100.0), 4)
    for g in ("outputs", "force"):
        for k, v in wide[0][g].items():
            rms = np.sqrt(np.mean(v ** 2))
            assert np.sqrt(np.mean(wide[1][g][k] ** 2)) == pytest.approx(rms, rel=0.01)
    assert _gap(*wide) < 0.01 < _gap(*narrow)


def test_large_loops_are_not_simulated(monkeypatch):
    monkeypatch.setattr(ground_motion, "IDEAL_MAX_STATES", 4)
    p = problem_from_dict(_building())
    d = Design(problem="b", method="lqr", channels=(Channel("m1", 1),), gain=np.ones((2, 1)))
    with pytest.raises(SolverError, match="states"):
        simulate_record_ideal(p, d, *_record(11))
