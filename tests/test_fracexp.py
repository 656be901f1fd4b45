"""Tests of :mod:`fsf_opt.fractional.fracexp`: ``D^alpha[e^{zt}]``, thesis Eq 90-128, Figure 2."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymittagleffler import mittag_leffler
from scipy import special

from fsf_opt._errors import InputError
from fsf_opt.fractional import fracexp as fe
from fsf_opt.fractional.fracexp_quadrature import exact_quadrature
from fsf_opt.thesis.figure2 import generalized_sinusoid, plot_figure2

#: Figure 2 data (thesis p. 45): alpha = 0.5, zeta = 0.1, omega_n = pi, N = 60; z from Eq 93.
ZETA, OMEGA_N = 0.1, math.pi
Z_FIG2 = complex(-ZETA, math.sqrt(1.0 - ZETA**2)) * OMEGA_N
PERIOD = 2.0 * math.pi / math.sqrt(1.0 - ZETA**2)  # one damped cycle in theta = omega_n t

MODULI = (0.3, 1.0, math.pi, 4.0)
ARGS = (0.0, 0.25, -0.25, 0.5, -0.5, 0.75, -0.75, 0.95, -0.95)  # arg z / pi
Z_GRID = [m * complex(math.cos(a * math.pi), math.sin(a * math.pi))
          for m in MODULI for a in ARGS] + [Z_FIG2]
ALPHAS = (0.1, 0.5, 0.9)
TIMES = np.array([0.05, 0.3, 1.0, 3.0, 10.0])


def rel_err(value, ref) -> float:
    return float(np.max(np.abs(np.asarray(value) - ref) / np.abs(ref)))


# --------------------------------------------------------------------------- exact values
@pytest.mark.parametrize("z", Z_GRID, ids=lambda z: f"{z:.3g}")
def test_exact_matches_branch_cut_quadrature(z):
    for alpha in ALPHAS:
        assert rel_err(exact_quadrature(z, alpha, TIMES), fe.exact(z, alpha, TIMES)) < 1e-9


@settings(max_examples=25, deadline=None)
@given(mod=st.floats(0.05, 5.0), arg=st.floats(-0.95, 0.95), alpha=st.floats(0.02, 0.98),
       t=st.floats(0.05, 10.0))
def test_exact_matches_quadrature_property(mod, arg, alpha, t):
    z = mod * complex(math.cos(arg * math.pi), math.sin(arg * math.pi))
    assert rel_err(exact_quadrature(z, alpha, t), fe.exact(z, alpha, t)) < 1e-9


@pytest.mark.parametrize("x", [0.3, 1.0, 4.0])
def test_quadrature_on_branch_cut_uses_principal_value(x):
    # z = -x: the pole sits on the cut; the identity holds as the limit from either side.
    for alpha in ALPHAS:
        q = exact_quadrature(-x, alpha, TIMES)
        assert np.all(q.imag == 0.0)
        assert rel_err(q, fe.exact(-x, alpha, TIMES)) < 1e-9
        # ... and it is the limit of the off-cut identity (|arg z| -> pi).
        near = exact_quadrature(complex(-x, 1e-9), alpha, TIMES)
        assert rel_err(near, q) < 1e-7


def test_z_zero_gives_power_law():
    for alpha in ALPHAS:
        ref = TIMES ** (-alpha) / math.gamma(1.0 - alpha)  # D^alpha[1], thesis Eq 100
        assert rel_err(fe.exact(0.0, alpha, TIMES), ref) < 1e-13
        assert rel_err(exact_quadrature(0.0, alpha, TIMES), ref) < 1e-9
        assert rel_err(fe.series(0.0, alpha, TIMES, terms=3), ref) < 1e-15


@pytest.mark.parametrize("z", [2.0, Z_FIG2, 1 + 1j, -3 + 0.5j, 0.5 - 4j])
def test_exact_half_order_closed_form(z):
    # D^{1/2}[e^{zt}] = 1/sqrt(pi t) + sqrt(z) e^{zt} erf(sqrt(z t)) (principal roots).
    t = np.array([0.1, 1.0, 3.0])
    ref = 1.0 / np.sqrt(np.pi * t) + np.sqrt(complex(z)) * np.exp(z * t) * special.erf(
        np.sqrt(z * t + 0j))
    assert rel_err(fe.exact(z, 0.5, t), ref) < 1e-12


def test_mittag_leffler_known_values():
    x = np.linspace(0.0, 6.0, 31)
    w = np.linspace(-5.0, 5.0, 20) + 1j * np.linspace(-3.0, 3.0, 20)  # avoids w = 0
    assert rel_err(mittag_leffler(w, 1.0, 1.0), np.exp(w)) < 1e-14          # E_{1,1} = exp
    assert np.max(np.abs(mittag_leffler(-(x**2), 2.0, 1.0) - np.cos(x))) < 1e-13
    assert rel_err(mittag_leffler(-x, 0.5, 1.0), special.erfcx(x)) < 1e-13   # e^{x^2} erfc x
    assert rel_err(mittag_leffler(w, 1.0, 2.0), np.expm1(w) / w) < 1e-13     # E_{1,2}
    xs = x[1:]
    assert np.max(np.abs(mittag_leffler(-(xs**2), 2.0, 2.0) - np.sin(xs) / xs)) < 1e-13


@pytest.mark.parametrize("z", [Z_FIG2, 2.0, -1.5, 0.7 - 2j])
def test_integer_order_limits(z):
    # alpha -> 0: D^0 e^{zt} = e^{zt}; alpha -> 1: D^1 e^{zt} = z e^{zt}.
    t = np.array([0.1, 1.0, 3.0])
    for f in (fe.exact, fe.series, fe.residue, exact_quadrature):
        assert rel_err(f(z, 1e-9, t), np.exp(z * t)) < 1e-7
        assert rel_err(f(z, 1.0 - 1e-9, t), z * np.exp(z * t)) < 1e-7


# --------------------------------------------------------------------------- approximations
@pytest.mark.parametrize("z", [Z_FIG2, 1.5, -2.0 + 1j, 3.0j])
def test_series_converges_for_small_t(z):
    t = np.linspace(0.05, 2.0, 40)
    for alpha in ALPHAS:
        assert rel_err(fe.series(z, alpha, t, terms=60), fe.exact(z, alpha, t)) < 1e-12
        # remainder E_N of Eq 106 shrinks with N
        errs = [rel_err(fe.series(z, alpha, 1.0, terms=n), fe.exact(z, alpha, 1.0))
                for n in (2, 5, 10, 20)]
        assert all(e1 > e2 for e1, e2 in zip(errs, errs[1:], strict=False))


def test_series_remainder_grows_with_t():
    # Eq 106: for fixed N the error grows without bound with t (theta ~ 30 for N = 60).
    t = np.array([1.0, 5.0, 10.0]) * 1.0
    err = np.abs(fe.series(Z_FIG2, 0.5, t) - fe.exact(Z_FIG2, 0.5, t))
    assert err[0] < 1e-13 and err[2] > 1e3


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("terms", [None, 4])
def test_asymptotic_improves_with_t(alpha, terms):
    err5, err50 = (abs(fe.asymptotic(Z_FIG2, alpha, t, terms=terms) - fe.exact(Z_FIG2, alpha, t))
                   for t in (5.0, 50.0))
    assert err50 < 1e-3 * err5
    if terms is None:  # optimal truncation: exponentially small error
        assert rel_err(fe.asymptotic(Z_FIG2, alpha, 50.0), fe.exact(Z_FIG2, alpha, 50.0)) < 1e-12


@pytest.mark.parametrize("alpha", ALPHAS)
def test_residue_error_decays_like_leading_watson_term(alpha):
    t = np.array([2.0, 5.0, 10.0, 20.0, 50.0])
    err = np.abs(fe.residue(Z_FIG2, alpha, t) - fe.exact(Z_FIG2, alpha, t))
    assert np.all(np.diff(err) < 0)
    # corrected Eq 124: R ~ sin(alpha pi) Gamma(alpha+1) / (pi z t^{alpha+1})
    lead = math.sin(alpha * math.pi) * math.gamma(alpha + 1) / (math.pi * abs(Z_FIG2)
                                                                 * t[-1] ** (alpha + 1))
    assert err[-1] / lead == pytest.approx(1.0, rel=0.01)


def test_shapes_and_scalars():
    t2 = np.array([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]])
    for f in (fe.series, fe.residue, fe.asymptotic, fe.exact, exact_quadrature):
        out = f(Z_FIG2, 0.5, t2)
        assert out.shape == t2.shape and out.dtype == np.complex128
        assert np.ndim(f(Z_FIG2, 0.5, 1.0)) == 0
    assert fe.residue(Z_FIG2, 0.5, 0.0) == pytest.approx(Z_FIG2**0.5)


# --------------------------------------------------------------------------- Figure 2
def test_generalized_sinusoid_uses_imaginary_part_for_every_kind():
    theta = np.linspace(0.1, 20.0, 50)
    t = theta / OMEGA_N
    pairs = {"exact": fe.exact(Z_FIG2, 0.5, t), "residue": fe.residue(Z_FIG2, 0.5, t),
             "series": fe.series(Z_FIG2, 0.5, t, terms=60)}
    for kind, raw in pairs.items():
        f = generalized_sinusoid(kind, 0.5, ZETA, OMEGA_N, theta)
        assert f.dtype == np.float64
        np.testing.assert_allclose(f, OMEGA_N**-0.5 * raw.imag, rtol=1e-13, atol=1e-15)


def test_generalized_sinusoid_zero_initial_displacement_and_omega_independence():
    theta = np.array([1e-8, 1e-6, 1e-4])
    f = generalized_sinusoid("exact", 0.5, ZETA, OMEGA_N, theta)
    # Im D^alpha e^{zt} ~ Im(zhat) theta^{1-alpha} / Gamma(2-alpha) -> 0 (sine-like response)
    ref = math.sqrt(1 - ZETA**2) * theta**0.5 / math.gamma(1.5)
    np.testing.assert_allclose(f, ref, rtol=1e-3)
    theta = np.linspace(0.1, 18.0, 40)  # series still converged (it breaks near 22)
    # the series sum cancels terms of size ~e^theta, so it agrees only to ~e^18 * eps
    for kind, atol in (("exact", 1e-12), ("residue", 1e-12), ("series", 1e-8)):
        a = generalized_sinusoid(kind, 0.5, ZETA, OMEGA_N, theta)
        b = generalized_sinusoid(kind, 0.5, ZETA, 7.3, theta)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=atol)


def test_figure2_behaviour():
    theta = np.linspace(0.01, 30.0, 1500)
    ex, res, ser = (generalized_sinusoid(k, 0.5, ZETA, OMEGA_N, theta)
                    for k in ("exact", "residue", "series"))
    amp = np.max(np.abs(ex))
    first = theta < PERIOD / 4
    later = theta > PERIOD  # "converges onto the exact behavior in less than one cycle"
    assert np.max(np.abs(res - ex)[first]) > 0.5 * amp
    assert np.max(np.abs(res - ex)[later]) < 0.03 * amp
    assert np.max(np.abs(ser - ex)[theta < 15.0]) < 1e-10
    assert np.max(np.abs(ser - ex)[theta > 28.0]) > 1e3 * amp  # short range only (Eq 106)


def test_plot_figure2_writes_png(tmp_path):
    out = plot_figure2(tmp_path / "figure2.png")
    assert out == tmp_path / "figure2.png"
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figure2.png"]  # no temp left


def test_import_does_not_load_matplotlib():
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get(
        "PYTHONPATH", "")])}
    code = "import sys, fsf_opt.fractional.fracexp; print('matplotlib' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=root, check=True)
    assert res.stdout.strip() == "False"


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("alpha", [0.0, 1.0, 1.5, -0.1, float("nan"), True, "0.5"])
def test_bad_alpha(alpha):
    for f in (fe.series, fe.residue, fe.asymptotic, fe.exact, exact_quadrature):
        with pytest.raises(InputError, match="`alpha`"):
            f(1j, alpha, 1.0)


@pytest.mark.parametrize("z", [float("nan"), complex(1.0, float("nan")), complex("inf"), "x"])
def test_bad_z(z):
    for f in (fe.series, fe.residue, fe.asymptotic, fe.exact, exact_quadrature):
        with pytest.raises(InputError, match="`z`"):
            f(z, 0.5, 1.0)
    with pytest.raises(InputError, match="`z` must be non-zero"):
        fe.asymptotic(0.0, 0.5, 1.0)


@pytest.mark.parametrize("t", [-1.0, [0.5, -0.1], float("nan"), float("inf"), [1j]])
def test_bad_t(t):
    for f in (fe.series, fe.residue, fe.asymptotic, fe.exact, exact_quadrature):
        with pytest.raises(InputError, match="`t`"):
            f(1j, 0.5, t)
    with pytest.raises(InputError, match="`t` must be finite and > 0"):
        fe.exact(1j, 0.5, 0.0)


@pytest.mark.parametrize("terms", [0, -3, 2.5, True])
def test_bad_terms(terms):
    with pytest.raises(InputError, match="`terms`"):
        fe.series(1j, 0.5, 1.0, terms=terms)
    with pytest.raises(InputError, match="`terms`"):
        fe.asymptotic(1j, 0.5, 1.0, terms=terms)
    with pytest.raises(InputError, match="`terms`"):
        generalized_sinusoid("series", 0.5, 0.1, 1.0, 1.0, terms=terms)


def test_bad_sinusoid_and_plot_arguments(tmp_path):
    with pytest.raises(InputError, match="`kind`"):
        generalized_sinusoid("asymptotic", 0.5, 0.1, 1.0, 1.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="`zeta`"):
        generalized_sinusoid("exact", 0.5, 1.0, 1.0, 1.0)
    with pytest.raises(InputError, match="`omega_n`"):
        generalized_sinusoid("exact", 0.5, 0.1, 0.0, 1.0)
    with pytest.raises(InputError, match="`theta`"):
        generalized_sinusoid("exact", 0.5, 0.1, 1.0, [0.0, 1.0])
    assert generalized_sinusoid("residue", 0.5, 0.1, 1.0, 0.0) > 0.0
    with pytest.raises(InputError, match="`path`"):
        plot_figure2(tmp_path / "figure2.pdf")
    with pytest.raises(InputError, match="`path`"):
        plot_figure2(tmp_path / "missing" / "figure2.png")
    with pytest.raises(InputError, match="`theta_max`"):
        plot_figure2(tmp_path / "figure2.png", theta_max=-1.0)
    assert list(tmp_path.iterdir()) == []
