"""Tests of the Oustaloup realisation of D^h and of the channel filters.

Accuracy figures (measured with this implementation, formula of Oustaloup et al.
2000 with N zero/pole pairs):

- band [0.1, 100] rad/s, N = 9, over the inner decade [1, 10]: phase error
  1.53 / 3.09 / 4.66 deg and magnitude error 0.010 / 0.020 / 0.031 dB for
  h = 1/4, 1/2, 3/4.  The phase error is the band truncation (it is 1.8 deg at the
  band centre for h = 1/2 even with N = 50), not the ripple;
- band [1e-3, 1e4], N = 21, over [0.1, 100]: phase error 0.14 / 0.28 / 0.43 deg,
  magnitude error < 3e-4 dB.

Tolerances below are those figures rounded up.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import numpy as np
import pytest

from fsf_opt._errors import InputError
from fsf_opt.realised.realisation import (
    ChannelFilter,
    RationalFilter,
    channel_filter,
    oustaloup,
    realise_channels,
)

ORDERS = [0.25, 0.5, 0.75]


def _phase_mag_errors(f: RationalFilter, w: np.ndarray) -> tuple[float, float]:
    H = f.frequency_response(w)
    phase_err = np.max(np.abs(np.degrees(np.angle(H)) - 90.0 * f.order))
    mag_err_db = np.max(np.abs(20 * (np.log10(np.abs(H)) - f.order * np.log10(w))))
    return float(phase_err), float(mag_err_db)


def _ss_response(A, B, C, D, w):
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(1j * x * np.eye(n) - A, B) + D)[0, 0] for x in w])


@pytest.mark.parametrize("h", ORDERS)
def test_zeros_poles_follow_the_recursive_formula(h):
    wb, wh, N = 0.1, 100.0, 9
    f = oustaloup(h, band=(wb, wh), sections=N)
    k = np.arange(1, N + 1)
    np.testing.assert_allclose(-f.zeros, wb * (wh / wb) ** ((2 * k - 1 - h) / (2 * N)),
                               rtol=1e-14)
    np.testing.assert_allclose(-f.poles, wb * (wh / wb) ** ((2 * k - 1 + h) / (2 * N)),
                               rtol=1e-14)
    # Interlaced, inside the band, geometric ratio (wh/wb)^(1/N).
    mags = np.ravel(np.column_stack([-f.zeros, -f.poles]))
    assert np.all(np.diff(mags) > 0)
    assert wb < mags[0] and mags[-1] < wh
    np.testing.assert_allclose(f.zeros[1:] / f.zeros[:-1], (wh / wb) ** (1 / N), rtol=1e-13)


@pytest.mark.parametrize("h", ORDERS)
def test_gain_matches_s_to_the_h_at_band_centre(h):
    f = oustaloup(h, band=(0.1, 100.0), sections=9)
    wu = np.sqrt(0.1 * 100.0)
    assert abs(abs(f.frequency_response(wu)) - wu**h) < 1e-13 * wu**h


@pytest.mark.parametrize(("h", "phase_tol"), [(0.25, 1.6), (0.5, 3.2), (0.75, 4.8)])
def test_phase_and_magnitude_in_band(h, phase_tol):
    """Measured 1.53/3.09/4.66 deg, 0.010/0.020/0.031 dB over [1, 10] (module doc)."""
    f = oustaloup(h, band=(0.1, 100.0), sections=9)
    phase_err, mag_err = _phase_mag_errors(f, np.logspace(0, 1, 801))
    assert phase_err < phase_tol
    assert mag_err < 0.04


@pytest.mark.parametrize(("h", "phase_tol"), [(0.25, 0.16), (0.5, 0.3), (0.75, 0.45)])
def test_wider_band_gives_sub_degree_phase(h, phase_tol):
    """A band one decade wider on each side: < 0.5 deg over [0.1, 100]."""
    f = oustaloup(h, band=(1e-3, 1e4), sections=21)
    phase_err, mag_err = _phase_mag_errors(f, np.logspace(-1, 2, 1201))
    assert phase_err < phase_tol
    assert mag_err < 1e-3


@pytest.mark.parametrize("N", [1, 2, 5, 9, 20, 40])
@pytest.mark.parametrize("h", ORDERS)
def test_state_space_matches_zpk(h, N):
    f = oustaloup(h, band=(0.1, 100.0), sections=N)
    A, B, C, D = f.state_space()
    assert A.dtype == B.dtype == C.dtype == D.dtype == np.float64
    assert A.shape == (N, N) and B.shape == (N, 1) and C.shape == (1, N) and D.shape == (1, 1)
    w = np.logspace(-4, 5, 97)
    H_zpk = f.frequency_response(w)
    H_ss = _ss_response(A, B, C, D, w)
    assert np.max(np.abs(H_ss - H_zpk) / np.abs(H_zpk)) < 1e-12
    # Static gain and feed-through.
    assert abs(D[0, 0] - f.gain) <= 1e-15 * f.gain


@pytest.mark.parametrize("h", ORDERS)
def test_poles_real_negative_and_exact(h):
    f = oustaloup(h, band=(0.1, 100.0), sections=9)
    A = f.state_space()[0]
    assert np.all(f.poles < 0) and np.all(f.zeros < 0)
    assert np.allclose(np.triu(A, 1), 0.0)  # lower triangular: eigenvalues = diagonal
    np.testing.assert_array_equal(np.diag(A), f.poles)
    eig = np.linalg.eigvals(A)
    assert np.max(np.abs(eig.imag)) == 0.0 and np.all(eig.real < 0)


def test_rational_filter_is_frozen_and_readonly():
    f = oustaloup(0.5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.gain = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        f.poles[0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        (dict(h=0.0), "`h`"),
        (dict(h=1.0), "`h`"),
        (dict(h=-0.5), "`h`"),
        (dict(h=float("nan")), "`h`"),
        (dict(h="half"), "`h`"),
        (dict(h=0.5, band=(1.0, 1.0)), "`band`"),
        (dict(h=0.5, band=(0.0, 1.0)), "`band`"),
        (dict(h=0.5, band=(10.0, 1.0)), "`band`"),
        (dict(h=0.5, band=(1.0, np.inf)), "`band`"),
        (dict(h=0.5, band=1.0), "`band`"),
        (dict(h=0.5, sections=0), "`sections`"),
        (dict(h=0.5, sections=2.5), "`sections`"),
        (dict(h=0.5, sections=True), "`sections`"),
    ],
)
def test_oustaloup_validation(kwargs, needle):
    with pytest.raises(InputError, match=needle):
        oustaloup(**kwargs)


def test_channel_filter_integer_orders_are_pass_through():
    f0 = channel_filter(0)
    f1 = channel_filter(1)
    assert f0.input == "displacement" and f1.input == "velocity"
    for f in (f0, f1):
        assert f.n_states == 0 and f.rational is None
        A, B, C, D = f.state_space()
        assert A.shape == (0, 0) and B.shape == (0, 1) and C.shape == (1, 0)
        assert D[0, 0] == 1.0


@pytest.mark.parametrize(
    ("order", "signal", "h"),
    [(0.5, "displacement", 0.5), (Fraction(1, 4), "displacement", 0.25),
     (1.5, "velocity", 0.5), (Fraction(7, 4), "velocity", 0.75)],
)
def test_channel_filter_fractional_orders(order, signal, h):
    f = channel_filter(order, band=(0.1, 100.0), sections=9)
    assert isinstance(f, ChannelFilter)
    assert f.input == signal and f.n_states == 9
    assert f.rational is not None and abs(f.rational.order - h) < 1e-15
    ref = oustaloup(h, band=(0.1, 100.0), sections=9).state_space()
    for got, want in zip(f.state_space(), ref, strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("order", [-0.1, 2.0, 2.5, float("nan"), None])
def test_channel_filter_validation(order):
    with pytest.raises(InputError, match="`order`"):
        channel_filter(order)


def _two_dof():
    M = np.diag([0.5, 0.5])
    K = np.array([[6.0, -2.0], [-2.0, 6.0]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), np.zeros((2, 2))]])
    B = np.array([[0.0], [0.0], [2.0], [0.0]])
    return A, B


def test_realise_channels_transfer_functions():
    """y_i(jw)/u(jw) = H_i(jw) * (jw)^{0 or 1} * w1(jw)/u(jw) for each channel."""
    A, B = _two_dof()
    cd = np.array([[1.0, 0, 0, 0]] * 4)
    cv = np.array([[0, 0, 1.0, 0]] * 4)
    orders = [1.5, 1, 0.5, 0]
    rp = realise_channels(A, B, cd, cv, orders, band=(0.1, 100.0), sections=9)
    assert rp.n_plant == 4 and rp.n_filter == 18 and rp.C.shape == (4, 22)
    n = rp.A.shape[0]
    for w in (0.05, 0.7, 3.0, 40.0):
        s = 1j * w
        y = rp.C @ np.linalg.solve(s * np.eye(n) - rp.A, rp.B)
        w1 = (cd[0] @ np.linalg.solve(s * np.eye(4) - A, B))[0]
        for i, f in enumerate(rp.filters):
            base = w1 if f.input == "displacement" else s * w1
            Hf = 1.0 if f.rational is None else f.rational.frequency_response(w)
            assert abs(y[i, 0] - Hf * base) < 1e-10 * abs(Hf * base)
    # Filters start at rest and carry no weight.
    X0 = rp.embed(np.eye(4), "X0")
    assert X0.shape == (22, 22) and np.trace(X0) == 4.0
    # Filter modes are the Oustaloup poles, the plant's stay.
    def canonical(z):
        z = np.asarray(z, dtype=complex)
        return z[np.lexsort((np.round(z.imag, 8), np.round(z.real, 8)))]

    eig = canonical(np.linalg.eigvals(rp.A))
    want = canonical(np.concatenate(
        [np.linalg.eigvals(A), rp.filters[0].rational.poles, rp.filters[2].rational.poles]))
    np.testing.assert_allclose(eig, want, atol=1e-9)


def test_realise_channels_validation():
    A, B = _two_dof()
    with pytest.raises(InputError, match="`C_disp`"):
        realise_channels(A, B, np.ones((2, 3)), np.ones((2, 4)), [0, 1])
    with pytest.raises(InputError, match="`orders`"):
        realise_channels(A, B, np.ones((0, 4)), np.ones((0, 4)), [])
    with pytest.raises(InputError, match="`B`"):
        realise_channels(A, np.ones((3, 1)), np.ones((1, 4)), np.ones((1, 4)), [0])
    with pytest.raises(InputError, match="`order`"):
        realise_channels(A, B, np.ones((1, 4)), np.ones((1, 4)), [2])
