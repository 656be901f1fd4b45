"""Structures, builders, calibration and input validation (thesis Eq 50, 68, 163-166)."""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt import InputError, SolverError
from fsf_opt.model.builders import euler_bernoulli_beam, spring_mass_chain
from fsf_opt.model.calibration import calibrate
from fsf_opt.model.orders import base_denominator, parse_order
from fsf_opt.model.structure import Structure

M2 = np.diag([0.5, 0.5])
K2 = np.array([[6.0, -2.0], [-2.0, 6.0]])
D2 = np.array([[1.0], [0.0]])


def test_chain_builder_reproduces_example1():
    s = spring_mass_chain(masses=[0.5, 0.5], springs=[4, 2, 4], pads=[0, 0.1], b="1/2",
                          actuators=["m1"])
    np.testing.assert_array_equal(s.K, K2)
    np.testing.assert_array_equal(s.K_V, np.diag([0, 0.1]))
    np.testing.assert_allclose(s.natural_frequencies(), [2 * np.sqrt(2), 4.0], rtol=1e-14)


def test_beam_element_is_standard():
    s = euler_bernoulli_beam(elements=1, length=2.0, EI=3.0, rhoA=1.0)
    # rigid-body modes of a free-free beam: two zero frequencies
    om = s.natural_frequencies()
    assert om[0] < 1e-6 and om[1] < 1e-6 and om[2] > 1
    # total mass from the consistent mass matrix: translational rigid-body mode
    r = np.array([1.0, 0.0, 1.0, 0.0])
    assert r @ s.M @ r == pytest.approx(2.0, rel=1e-14)


def test_clamped_cantilever_first_frequency():
    # Euler-Bernoulli cantilever: omega_1 = 1.87510407^2 sqrt(EI / (rhoA L^4))
    s = euler_bernoulli_beam(elements=20, length=1.0, EI=1.0, rhoA=1.0, clamped=True)
    assert s.natural_frequencies()[0] == pytest.approx(1.87510407**2, rel=1e-6)


def test_abe_calibration_five_significant_digits(abe):
    om = abe.structure.natural_frequencies()
    assert om[0] == pytest.approx(12.355, rel=5e-6)
    assert om[1] == pytest.approx(147.24, rel=5e-6)
    assert abe.structure.n_dof == 22 and abe.structure.dof_index("y5") == 8
    assert all(k > 0 for k in abe.calibration.parameters)


def test_calibration_rejects_unreachable_targets():
    def build(p):
        return spring_mass_chain(masses=[1.0], springs=[p["k"]])

    with pytest.raises(SolverError, match="cannot meet"):
        # a single spring cannot give a second frequency
        calibrate(lambda p: spring_mass_chain(masses=[1.0, 1.0], springs=[p["k"], 1.0]),
                  names=["k"], targets=[1.0, 100.0])
    cal = calibrate(build, names=["k"], targets=[3.0])
    assert cal.parameters[0] == pytest.approx(9.0, rel=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    ({"M": [[1, 0], [0, -1]]}, "`M` must be positive definite"),
    ({"M": [[1, 0.5], [0, 1]]}, "`M` must be symmetric"),
    ({"K": [[6, -2], [-1, 6]]}, "`K` must be symmetric"),
    ({"K": [[-6, 0], [0, 1]]}, "`K` must be positive semidefinite"),
    ({"K": np.eye(3)}, "`K` has the wrong shape"),
    ({"M": [[np.nan, 0], [0, 1]]}, "`M` must be finite"),
    ({"D": [[1, 0, 0]]}, "`D` must have shape"),
    ({"K_V": np.eye(2)}, "`K_V` and `b` go together"),
    ({"K_V": np.eye(2), "b": "5/2"}, "`b`"),
    ({"K_V": np.eye(2), "b": 0.123456}, "not a fraction"),
    ({"dof_labels": ("a", "a")}, "`dof_labels` must be unique"),
])
def test_structure_validation(kwargs, match):
    base = {"M": M2, "K": K2, "D": D2}
    base.update(kwargs)
    with pytest.raises(InputError, match=match):
        Structure(**base)


def test_unknown_dof_label():
    s = Structure(M=M2, K=K2, D=D2)
    with pytest.raises(InputError, match="unknown DOF label 'w9'"):
        s.dof_index("w9")


def test_orders():
    assert parse_order("3/2") == parse_order(1.5)
    assert base_denominator(2, [parse_order("1/3")]) == 6
    with pytest.raises(InputError, match="denominator"):
        parse_order("1/97")
    with pytest.raises(InputError, match="non-negative"):
        parse_order("-1/2")
    with pytest.raises(InputError, match="rational"):
        parse_order("half")
    with pytest.raises(InputError):
        base_denominator(0)


def test_permuted_structure_is_validated():
    s = Structure(M=M2, K=K2, D=D2, dof_labels=("a", "b"))
    p = s.permuted([1, 0])
    assert p.dof_labels == ("b", "a") and p.D[1, 0] == 1.0
    with pytest.raises(InputError):
        s.permuted([0, 0])
