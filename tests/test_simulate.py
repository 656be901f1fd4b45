"""Time responses: exact Mittag-Leffler solution of the ideal loop, its fallback, the
initial-state rule, the realised loop and the response plots (issue 5 item 2)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import erfcx, gamma, wofz

from fsf_opt._errors import InputError, SolverError
from fsf_opt.fractional.design import Design
from fsf_opt.fractional.expanded import Channel, expand
from fsf_opt.fractional.simulate import _mittag_leffler
from fsf_opt.fractional.structure_response import _forced_terms
from fsf_opt.model.structure import Structure
from fsf_opt.simulate import (
    CONDITION_LIMIT,
    HISTORIES,
    StructureResponse,
    initial_state,
    plot_responses,
    simulate_ideal,
    simulate_realised,
    simulate_structure_ideal,
    simulate_structure_realised,
)
from fsf_opt.thesis.baseline import lqr_baseline, transform_baseline
from fsf_opt.thesis.lqr import lqr, state_space


def rel(a, b) -> float:
    """Max-norm error relative to the peak of the reference ``b``."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def ode(structure: Structure, gain: np.ndarray, w0, v0, t) -> np.ndarray:
    """Reference: ``x = [w; w']`` of ``x' = (A - B G) x`` by ``expm`` at every time."""
    A, B = state_space(structure.M, structure.K, structure.D, structure.C)
    x0 = np.r_[w0, v0]
    return np.array([sla.expm((A - B @ gain) * tk) @ x0 for tk in t])


# --------------------------------------------------------------------------- Mittag-Leffler
class TestMittagLeffler:
    """The scalar function used by the eigen method, against closed forms (1e-10)."""

    def test_e1_is_exp(self):
        x = np.linspace(-20, 5, 51)
        np.testing.assert_allclose(_mittag_leffler(x, 1.0).real, np.exp(x), rtol=1e-10)
        z = np.array([-3 + 4j, 1 - 2j, -0.5 + 10j])
        np.testing.assert_allclose(_mittag_leffler(z, 1.0), np.exp(z), rtol=1e-10)

    def test_e2_of_minus_square_is_cos(self):
        x = np.linspace(0, 30, 61)
        np.testing.assert_allclose(_mittag_leffler(-x**2, 2.0).real, np.cos(x), rtol=1e-10,
                                   atol=1e-10)

    def test_e_half_is_erfcx(self):
        x = np.concatenate([np.linspace(0, 5, 26), [10.0, 30.0, 100.0]])
        np.testing.assert_allclose(_mittag_leffler(-x, 0.5).real, erfcx(x), rtol=1e-10)
        # complex arguments: E_(1/2)(z) = exp(z^2) erfc(-z) = w(-i z) (Faddeeva)
        z = np.array([1.2 + 0.8j, -2 + 3j, -0.3 - 4j, 2.5j])
        np.testing.assert_allclose(_mittag_leffler(z, 0.5), wofz(-1j * z), rtol=1e-10)


# --------------------------------------------------------------------------- initial state
class TestInitialStateRule:
    """``z(0)``: ``w0`` in the ``w`` block, ``v0`` in ``D^1``, 0 in every fractional block,
    verified where the ideal loop is an ODE (gain on orders 0 and 1 only)."""

    def test_layout(self, two_dof):
        fs = expand(two_dof.structure, 2)
        z0 = initial_state(fs, [1.0, 2.0], {"w2": 3.0})
        expect = np.zeros(8)
        expect[fs.row(0, 0)], expect[fs.row(1, 0)], expect[fs.row(1, 1)] = 1.0, 2.0, 3.0
        np.testing.assert_array_equal(z0, expect)

    def test_two_dof_lqr_equals_ode(self, two_dof):
        d = lqr_baseline(two_dof).design
        t = np.linspace(0, 15, 751)
        w0, v0 = np.array([1.0, -0.4]), np.array([0.3, 0.7])
        r = simulate_structure_ideal(two_dof, d, w0, v0, t)
        X = ode(two_dof.structure, d.gain, w0, v0, t)
        assert r.state.method == "eigen"
        assert rel(r.w, X[:, :2]) < 1e-8 and rel(r.v, X[:, 2:]) < 1e-8
        assert rel(r.u, -X @ d.gain.T) < 1e-8

    def test_any_other_fractional_start_breaks_it(self, two_dof):
        d = lqr_baseline(two_dof).design
        fs = expand(two_dof.structure, 2)
        A = fs.closed(d.gain, d.channels)
        t = np.linspace(0, 10, 201)
        X = ode(two_dof.structure, d.gain, [1.0, 0.0], [0.0, 0.0], t)
        for order in ("1/2", "3/2"):
            z0 = initial_state(fs, [1.0, 0.0])
            z0[fs.row(0, order)] = 0.1
            assert rel(simulate_ideal(A, "1/2", z0, t).z[:, fs.state_rows()], X) > 1e-3

    def test_abe_lqr_equals_ode(self, abe):
        d = lqr_baseline(abe).design
        t = np.linspace(0, 1, 401)
        w0 = np.zeros(22)
        w0[abe.structure.dof_index("y11")] = 1.0
        r = simulate_structure_ideal(abe, d, w0, None, t)
        X = ode(abe.structure, d.gain, w0, np.zeros(22), t)
        assert r.state.cond_V <= CONDITION_LIMIT
        assert rel(r.w, X[:, :22]) < 1e-8 and rel(r.v, X[:, 22:]) < 1e-8

    @settings(max_examples=12, deadline=None)
    @given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 3), n=st.sampled_from([1, 2, 3]))
    def test_random_viscous_structure_equals_ode(self, seed, N, n):
        rng = np.random.default_rng(seed)
        L = rng.normal(size=(N, N))
        M = L @ L.T + N * np.eye(N)
        L = rng.normal(size=(N, N))
        K = L @ L.T + 0.5 * np.eye(N)
        L = rng.normal(size=(N, N))
        C = 0.2 * L @ L.T
        s = Structure(M=M, K=K, C=C, D=rng.normal(size=(N, 1)))
        A, B = state_space(s.M, s.K, s.D, s.C)
        G = lqr(A, B, np.eye(2 * N), np.eye(1)).G
        chans = [Channel(lab, o) for o in (0, 1) for lab in s.dof_labels]
        fs = expand(s, n)
        w0, v0 = rng.normal(size=N), rng.normal(size=N)
        t = np.linspace(0, 6, 121)
        r = simulate_ideal(fs.closed(G, chans), fs.g, initial_state(fs, w0, v0), t)
        assert rel(r.z[:, fs.state_rows()], ode(s, G, w0, v0, t)) < 1e-8

    def test_order_one_is_expm(self):
        rng = np.random.default_rng(3)
        A = rng.normal(size=(5, 5)) - 2 * np.eye(5)
        z0 = rng.normal(size=5)
        t = np.array([0.0, 0.1, 0.35, 1.0, 2.2])  # non-uniform: expm per interval
        ref = np.array([sla.expm(A * tk) @ z0 for tk in t])
        assert simulate_ideal(A, 1, z0, t).method == "eigen"
        assert rel(simulate_ideal(A, 1, z0, t).z, ref) < 1e-10
        assert rel(simulate_ideal(A, 1, z0, t, method="reduction").z, ref) < 1e-12


# --------------------------------------------------------------------------- fallback
class TestReduction:
    """The fallback for defective or ill-conditioned ``A`` (documented accuracy ~1e-12)."""

    def test_agrees_with_eigen_on_the_thesis_loop(self, two_dof):
        d = transform_baseline(two_dof).design
        fs = expand(two_dof.structure, 2, extra_orders=[c.order for c in d.channels])
        A = fs.closed(d.gain, d.channels)
        z0 = initial_state(fs, [1.0, 0.0], [0.0, 0.5])
        t = np.linspace(0, 10, 501)
        e = simulate_ideal(A, "1/2", z0, t, method="eigen")
        r = simulate_ideal(A, "1/2", z0, t, method="reduction")
        assert r.method == "reduction" and e.cond_V < 100
        assert rel(r.z, e.z) < 1e-10

    @pytest.mark.parametrize("order", ["2/3", "3/2", "1/3"])
    def test_agrees_with_eigen_for_rational_orders(self, order):
        rng = np.random.default_rng(7)
        q = float(Fraction(order))
        # eigenvalues in the stable sector |arg| > q pi / 2
        ang = 0.5 * q * np.pi + 0.6 * (np.pi - 0.5 * q * np.pi)
        lam = np.array([2 * np.exp(1j * ang), 2 * np.exp(-1j * ang), -1.0, -3.0])
        V = rng.normal(size=(4, 4))
        T = np.array([[1, 1, 0, 0], [1j, -1j, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        A = np.real(V @ np.linalg.solve(T, np.diag(lam) @ T) @ np.linalg.inv(V))
        z0 = rng.normal(size=4)
        t = np.linspace(0, 4, 201)
        e = simulate_ideal(A, order, z0, t, method="eigen")
        r = simulate_ideal(A, order, z0, t, method="reduction")
        assert rel(r.z, e.z) < 1e-10

    def test_jordan_block_against_closed_form(self):
        A = np.array([[-1.0, 1.0], [0.0, -1.0]])
        t = np.linspace(0, 5, 251)
        r = simulate_ideal(A, 0.5, [0.0, 1.0], t)
        assert r.method == "reduction" and r.cond_V > CONDITION_LIMIT
        # E(A t^q) e2 = [t^q E'(-t^q), E(-t^q)], E'_(1/2)(x) = 2 x E(x) + 2/sqrt(pi)
        E = erfcx(np.sqrt(t))
        ref = np.c_[np.sqrt(t) * (2 / np.sqrt(np.pi) - 2 * np.sqrt(t) * E), E]
        assert rel(r.z, ref) < 1e-10
        with pytest.raises(SolverError, match="defective"):
            simulate_ideal(A, 0.5, [0.0, 1.0], t, method="eigen")

    def test_critically_damped_structure(self):
        s = Structure(M=[[1.0]], K=[[1.0]], C=[[2.0]], D=[[1.0]])
        fs = expand(s, 2)
        G = np.zeros((1, 1))
        chans = [Channel("w1", 0)]
        t = np.linspace(0, 8, 161)
        r = simulate_ideal(fs.closed(G, chans), "1/2", initial_state(fs, [1.0], [0.5]), t)
        assert r.method == "reduction"
        assert rel(r.z[:, fs.state_rows()], ode(s, G, [1.0], [0.5], t)) < 1e-10

    def test_non_uniform_grid_is_refused(self):
        A = np.array([[-1.0, 1.0], [0.0, -1.0]])
        with pytest.raises(InputError, match="uniform"):
            simulate_ideal(A, 0.5, [0.0, 1.0], [0.0, 0.1, 0.3])

    def test_irrational_order_has_no_fallback(self):
        A = np.array([[-1.0, 1.0], [0.0, -1.0]])
        with pytest.raises(SolverError, match="rational"):
            simulate_ideal(A, np.pi / 4, [0.0, 1.0], [0.0, 0.1])


# --------------------------------------------------------------------------- history terms
@pytest.mark.parametrize("k", [1, 2, 3])
def test_forced_terms_closed_form(k):
    """``D^q z = lam z + t^(-kq)/Gamma(1-kq)``, ``z(0) = 0``: ``t^-(k-1)q E_(q,1-(k-1)q)``."""
    m, lam = 4, -1.5 + 0.7j
    q = 1 / m
    A = np.array([[lam.real, -lam.imag], [lam.imag, lam.real]])  # acts as lam on (1, -i)
    shift, terms = _forced_terms(A, m, {k: np.array([1.0, 0.0])})
    t = np.linspace(0.05, 3, 60)
    z = simulate_ideal(A, q, shift, t).z[:, 0]
    for e, c in terms.items():
        z = z + c[0] * t ** -float(e) / gamma(1 - float(e))
    beta = 1 - (k - 1) * q
    ref = (t ** -((k - 1) * q) * _mittag_leffler(lam * t**q, q, beta)).real
    assert rel(z, ref) < 1e-10


# --------------------------------------------------------------------------- ideal vs realised
class TestIdealVersusRealised:
    """Within the Oustaloup band the realised loop follows the ideal one."""

    def test_lqr_loops_coincide(self, two_dof):
        d = lqr_baseline(two_dof).design
        t = np.linspace(0, 20, 1001)
        for history in HISTORIES:
            ri = simulate_structure_ideal(two_dof, d, [1.0, 0.0], None, t, history=history)
            rr = simulate_structure_realised(two_dof, d, [1.0, 0.0], None, t, history=history)
            assert rel(ri.w, rr.w) < 1e-10 and rel(ri.u, rr.u) < 1e-10

    def test_thesis_transform(self, two_dof):
        d = transform_baseline(two_dof).design
        t = np.linspace(0, 20, 1001)
        late = t > 0.05
        out = {}
        for history in ("released", "rest"):
            ri = simulate_structure_ideal(two_dof, d, [1.0, 0.0], None, t, history=history)
            rr = simulate_structure_realised(two_dof, d, [1.0, 0.0], None, t, history=history)
            out[history] = (rel(ri.w, rr.w), rel(ri.u[late], rr.u[late]))
        # measured: released w 1.2e-2, u 1.1e-1; rest w 7.4e-3, u 4.9e-2
        assert out["released"][0] < 0.02 and out["rest"][0] < 0.01
        assert out["rest"][1] < 0.08
        # mixing the histories is visibly worse than matching them
        ri = simulate_structure_ideal(two_dof, d, [1.0, 0.0], None, t, history="released")
        rr = simulate_structure_realised(two_dof, d, [1.0, 0.0], None, t, history="rest")
        assert rel(ri.w, rr.w) > 2 * out["released"][0]

    def test_base_order_quarter_histories(self, two_dof):
        """Base order 1/4 (``t^-(k/4)`` history terms with ``k = 3``): each history
        matches its realisation, the gap closes as the band widens, and a mismatched
        pair is far apart."""
        import dataclasses

        lq = lqr_baseline(two_dof).design
        chans = [*lq.channels, Channel("w1", "3/4"), Channel("w1", "7/4")]
        gain = np.hstack([lq.gain, [[0.3, 0.2], [0.0, 0.0]]])
        d = Design(problem="two_dof", method="user", channels=chans, gain=gain)
        wide = dataclasses.replace(two_dof, band=(0.01, 1000.0), sections=21)
        t = np.linspace(0, 20, 1001)
        late = t > 0.05
        for w0, v0 in (([1.0, 0.0], None), (None, [1.0, 0.0])):
            for history in HISTORIES:
                ri = simulate_structure_ideal(wide, d, w0, v0, t, history=history)
                rr = simulate_structure_realised(wide, d, w0, v0, t, history=history)
                # measured: 1.6e-3 .. 6.1e-3 (w), 4.0e-3 .. 1.2e-2 (u)
                assert rel(ri.w, rr.w) < 1e-2 and rel(ri.u[late], rr.u[late]) < 2.5e-2
            narrow = simulate_structure_realised(two_dof, d, w0, v0, t, history="rest")
            ideal = simulate_structure_ideal(two_dof, d, w0, v0, t, history="rest")
            assert rel(ideal.w, narrow.w) < 0.03          # measured 1.6e-2, 1.9e-2
        relaxed = simulate_structure_ideal(two_dof, d, [1.0, 0.0], None, t, history="relaxed")
        rest = simulate_structure_realised(two_dof, d, [1.0, 0.0], None, t, history="rest")
        assert rel(relaxed.w, rest.w) > 0.05                # measured 0.11

    def test_singular_control_at_zero(self, two_dof):
        d = transform_baseline(two_dof).design
        t = np.linspace(0, 1, 11)
        r = simulate_structure_ideal(two_dof, d, None, [1.0, 0.0], t)  # impulse: D^(3/2) jumps
        assert r.singular and np.isinf(r.u[0, 0]) and np.all(np.isfinite(r.u[1:]))
        r = simulate_structure_ideal(two_dof, d, [1.0, 0.0], None, t)  # released displacement
        assert not r.singular and np.all(np.isfinite(r.u))

    def test_impulse_starts_filters_at_rest(self, two_dof_visco):
        d = transform_baseline(two_dof_visco).design
        r = simulate_structure_realised(two_dof_visco, d, None, [0.0, 1.0], [0.0, 0.5])
        assert np.all(r.state.z[0, 4:] == 0)
        r = simulate_structure_realised(two_dof_visco, d, [0.0, 1.0], None, [0.0, 0.5])
        assert np.any(r.state.z[0, 4:] != 0)   # released: displacement filters relaxed


def test_simulate_realised_against_solve_ivp():
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(11)
    A = rng.normal(size=(6, 6)) - 2.5 * np.eye(6)
    x0 = rng.normal(size=6)
    for t in (np.linspace(0.5, 3, 26), np.array([0.0, 0.2, 0.25, 1.7, 3.0])):
        ref = solve_ivp(lambda _, x: A @ x, (0, t[-1]), x0, t_eval=t, rtol=1e-12,
                        atol=1e-14, method="DOP853").y.T
        r = simulate_realised(A, x0, t)
        assert r.method == "expm" and rel(r.z, ref) < 1e-9


# --------------------------------------------------------------------------- bad input
class TestBadInput:
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])

    @pytest.mark.parametrize("order", [0, 2, -0.5, 2.5, float("nan"), "abc", True, None])
    def test_order(self, order):
        with pytest.raises(InputError, match="order"):
            simulate_ideal(self.A, order, [1.0, 0.0], [0.0, 1.0])

    def test_matrix(self):
        with pytest.raises(InputError, match="`A`"):
            simulate_ideal([[np.nan, 0.0], [0.0, 1.0]], 0.5, [1.0, 0.0], [0.0, 1.0])
        with pytest.raises(InputError, match="`A`"):
            simulate_ideal(np.ones((2, 3)), 0.5, [1.0, 0.0], [0.0, 1.0])

    def test_initial_state(self):
        with pytest.raises(InputError, match="`z0`"):
            simulate_ideal(self.A, 0.5, [1.0, 0.0, 0.0], [0.0, 1.0])
        with pytest.raises(InputError, match="`z0`"):
            simulate_ideal(self.A, 0.5, [1.0, np.nan], [0.0, 1.0])

    @pytest.mark.parametrize("t", [[0.0, 1.0, 1.0], [0.0, 2.0, 1.0], [-1.0, 0.0], [],
                                   [0.0, np.nan], [[0.0, 1.0]]])
    def test_times(self, t):
        with pytest.raises(InputError, match="`t`"):
            simulate_ideal(self.A, 0.5, [1.0, 0.0], t)
        with pytest.raises(InputError, match="`t`"):
            simulate_realised(self.A, [1.0, 0.0], t)

    def test_options(self, two_dof):
        with pytest.raises(InputError, match="method"):
            simulate_ideal(self.A, 0.5, [1.0, 0.0], [0.0, 1.0], method="rk4")
        d = lqr_baseline(two_dof).design
        with pytest.raises(InputError, match="history"):
            simulate_structure_ideal(two_dof, d, [1, 0], None, [0, 1], history="past")
        with pytest.raises(InputError, match="`w0`"):
            simulate_structure_realised(two_dof, d, [1, 0, 0], None, [0, 1])
        with pytest.raises(InputError, match="unknown DOF"):
            simulate_structure_ideal(two_dof, d, {"w9": 1.0}, None, [0, 1])


# --------------------------------------------------------------------------- plot
def test_plot_writes_png(two_dof, tmp_path):
    t = np.linspace(0, 15, 601)
    lqr_d = lqr_baseline(two_dof).design
    tr = transform_baseline(two_dof).design
    user = Design(problem="two_dof", method="user", channels=tr.channels, gain=0.8 * tr.gain)
    results = {
        "lqr": simulate_structure_ideal(two_dof, lqr_d, [1.0, 0.0], None, t),
        "transform": simulate_structure_ideal(two_dof, tr, [1.0, 0.0], None, t),
        "transform realised": simulate_structure_realised(two_dof, tr, [1.0, 0.0], None, t),
        "0.8 x transform": simulate_structure_realised(two_dof, user, [1.0, 0.0], None, t),
    }
    assert all(isinstance(r, StructureResponse) for r in results.values())
    path = plot_responses(results, tmp_path / "sub" / "responses.png",
                          title="two_dof: w1(0) = 1")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in path.parent.iterdir()] == ["responses.png"]  # no temp file left
    with pytest.raises(InputError, match="results"):
        plot_responses({}, tmp_path / "x.png")
