"""Rigour of the box bounds (issue 9): the floating-point centre and half-widths cover
the box, ``M(c)`` and ``F(c)`` are within their rounding radii (exact rational
arithmetic), and on a 5-parameter ABE box (damping range included) every eigenvalue at
sampled points lies in the second-order sets, one in each isolated disk."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import load_problem
from verification.box._affine_loop import loops_for
from verification.box._box_bound import centre_parts
from verification.box._box_taylor import taylor_bound
from verification.box._robust_box import _split_axis, analyse_box, perron_scaling

ULP = np.finfo(float).eps


@pytest.fixture(scope="module")
def abe():
    p = load_problem("abe_beam_realistic")
    d = Design(problem=p.name, method="user", channels=[("y5", "1")], gain=[[0.05]])
    return p, d, p.uncertainty


def _covers(lo, hi, c, w) -> bool:
    return all(Fraction(float(ci)) - Fraction(float(wi)) <= Fraction(float(a))
               and Fraction(float(b)) <= Fraction(float(ci)) + Fraction(float(wi))
               for a, b, ci, wi in zip(lo, hi, c, w, strict=True))


def test_centre_and_widths_cover_the_box_exactly(abe):
    p, d, unc = abe
    loop = loops_for(p, d, unc, "ideal")["ideal"]
    rng = np.random.default_rng(0)
    # a few ulps wide near 1 (where a rounded centre misses the box edge), and random
    cases = [(np.ones(5), np.ones(5) + 3 * ULP)]
    for _ in range(30):
        lo = rng.uniform(0.5, 2.0, 5)
        cases.append((lo, lo + lo * 10.0 ** rng.uniform(-16, -1, 5)))
    for lo, hi in cases:
        c, w, *_ = centre_parts(loop, lo, hi)
        assert _covers(lo, hi, c, w)
    # the former half-width 0.5 (hi - lo) (1 + 4u) did not cover the first case
    lo, hi = cases[0]
    c = 0.5 * (lo + hi)
    w_old = np.nextafter(0.5 * (hi - lo), np.inf) * (1 + 2 * ULP)
    assert not _covers(lo, hi, c, w_old)


def test_centre_matrices_within_their_rounding_radii(abe):
    p, d, unc = abe
    loop = loops_for(p, d, unc, "ideal")["ideal"]
    lo, hi = unc.box()
    c, w, Mc, Fc, eM, eF = centre_parts(loop, lo, hi)
    rows = np.unique(np.argwhere(np.abs(loop.F0) > 0)[:, 0])[:3]
    for i in rows:
        for j in np.flatnonzero(loop.F0[i])[:6]:
            exact = Fraction(float(loop.F0[i, j]))
            for ck, qk, Fk in zip(c, loop.q0, loop.Fk, strict=True):
                if Fk is not None:
                    exact += (Fraction(float(ck)) - Fraction(float(qk))) * Fraction(float(Fk[i, j]))
            assert abs(exact - Fraction(float(Fc[i, j]))) <= Fraction(float(eF[i, j]))
        for j in range(0, loop.M0.shape[1], 3):
            exact = Fraction(float(loop.M0[i, j]))
            for ck, qk, Mk in zip(c, loop.q0, loop.Mk, strict=True):
                if Mk is not None:
                    exact += (Fraction(float(ck)) - Fraction(float(qk))) * Fraction(float(Mk[i, j]))
            assert abs(exact - Fraction(float(Mc[i, j]))) <= Fraction(float(eM[i, j]))


@pytest.mark.parametrize("kind", ["ideal", "realised"])
def test_abe_eigenvalues_in_the_sets_one_per_isolated_disk(abe, kind):
    p, d, unc = abe
    loop = loops_for(p, d, unc, kind)[kind]
    lo, hi = unc.box()
    c, w = 0.5 * (lo + hi), 0.5 * (hi - lo)
    blo, bhi = c - 0.2 * w, c + 0.2 * w
    blo[-1], bhi[-1] = lo[-1], hi[-1]          # the whole damping range
    b = taylor_bound(loop, blo, bhi)
    assert b.ok and b.coupling is not None and np.all(b.coupling >= 0)
    an = analyse_box(b, perron_scaling(b.off))
    assert np.isfinite(an.iso).sum() > 0.5 * an.iso.size
    rng = np.random.default_rng(2)
    for q in rng.uniform(blo, bhi, size=(6, lo.size)):
        dq = q - 0.5 * (blo + bhi)
        centre = b.lam + b.phi @ dq + np.einsum("ikl,k,l->i", b.psi, dq, dq)
        ev = np.linalg.eigvals(loop.matrix(q))
        dist = np.abs(ev[:, None] - centre[None, :])
        assert np.all(np.any(dist <= (an.plain + b.zdiag) * (1 + 1e-9), axis=1))
        for i in np.flatnonzero(np.isfinite(an.iso)):
            inside = dist[:, i] <= (an.iso[i] + b.zdiag[i]) * (1 + 1e-9)
            assert inside.sum() == 1, (kind, i)   # exactly one (Gershgorin counting)


def test_split_axis_prefers_the_coupling_parameter(abe):
    p, d, unc = abe
    loop = loops_for(p, d, unc, "ideal")["ideal"]
    lo, hi = unc.box()
    b = taylor_bound(loop, lo, hi)
    fail = np.ones(b.lam.size, bool)
    k = _split_axis(b, fail, lo, hi, np.pi / 4)
    assert unc.names[k] != "damping_ratio"   # damping couples no modes: never split first


@pytest.mark.slow
def test_abe_realistic_ideal_loop_proved_over_the_whole_box(tmp_path):
    """The NLP design's ideal loop, the whole box (damping range included), the floor of
    the problem file: proved (about 8 CPU s; 8784 sub-boxes were not enough before)."""
    from fsf_opt.commands.cli import main
    from fsf_opt.realised.variants import design_realisation
    from verification.box._robust_box import prove_box, required_angle

    assert main(["design", "abe_beam_realistic", "--method", "nlp", "--quiet",
                 "--out", str(tmp_path)]) == 0
    design = Design.read(tmp_path / "design.json")
    p = design_realisation(load_problem("abe_beam_realistic"), design)
    unc = p.uncertainty
    loop = loops_for(p, design, unc, "ideal")["ideal"]
    theta = required_angle("ideal", loop.order, unc.min_damping)
    res = prove_box(loop, *unc.box(), theta, max_boxes=20000, max_cpu=600)
    assert res.proved and res.proved_fraction == 1.0
    assert res.min_angle >= theta


def test_cached_quadratic_parts_match_the_direct_sums():
    """``BoxBound.quad_min`` / ``quad_size`` from the parts kept per box equal the direct
    sums over ``k, l`` (to rounding) for every direction."""
    from verification.box._box_bound import BoxBound

    rng = np.random.default_rng(1)
    n, K = 7, 5
    psi = rng.standard_normal((n, K, K)) + 1j * rng.standard_normal((n, K, K))
    w = rng.uniform(0.01, 0.1, K)
    b = BoxBound(np.zeros(n, complex), np.zeros((n, K), complex), w, np.zeros(n),
                 np.zeros((n, n)), psi=psi)
    size = np.einsum("ikl,k,l->i", np.abs(psi), w, w)
    for ang in np.linspace(0.0, np.pi, 9):
        e = np.exp(-1j * ang)
        a = (psi * e).imag
        ref = (np.minimum(np.einsum("ikk->ik", a), 0.0) @ w ** 2
               - np.einsum("ikl,kl->i", np.abs(a + a.transpose(0, 2, 1)),
                           np.triu(np.outer(w, w), 1)))
        assert np.all(np.abs(b.quad_min(e) - ref) <= 1e-14 * size)
    assert np.array_equal(b.quad_size(), size)


def test_rounding_slack_covers_many_parameters():
    """The allowance of the sector test grows with the parameter count (quadratic terms):
    the old fixed 1e-13 up to 22 parameters, more beyond (a 40-element per-element box
    has 83)."""
    from verification.box._box_bound import rounding_slack

    u = np.finfo(float).eps / 2
    assert rounding_slack(5) == 1e-13
    for K in (23, 40, 83, 400):
        assert rounding_slack(K) >= (K * K / 2 + K + 20) * u
