"""The frequency-domain low-rank box proof (issue 9: the truth model over the box).

Reference values: the scaled-time low-rank determinant must equal the determinant of the
full FE matrices (same ``q``, same ``s``); every "proved" must agree with dense eigen
tests at sampled parameter points (a sampled point below the floor must never be
proved over).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import load_problem
from fsf_opt.realised.variants import design_realisation
from verification.box._affine_loop import loops_for
from verification.box._worst_case import angle_margin, worst_case
from verification.lowrank._lowrank_bounds import controller_variation, permanent_excess
from verification.lowrank._lowrank_model import lowrank_loop, lowrank_value, not_applicable
from verification.lowrank._lowrank_proof import prove_lowrank, tail_bound, tail_radius
from verification.nyquist._nyquist_bounds import channel_values
from verification.nyquist._nyquist_cert import modal_data

DATA = Path(__file__).parent / "data" / "abe_realistic_nlp"
FLOOR = 1e-3


@pytest.fixture(scope="module")
def abe():
    """abe_beam_realistic (10-element design model) and its stored NLP design."""
    design = Design.read(DATA)
    return design_realisation(load_problem("abe_beam_realistic"), design), design


def _scaled(design: Design, factor: float) -> Design:
    return design.with_(gain=np.asarray(design.gain) * factor)


def _sampled_min_damping(problem, design, kind: str, n: int = 120, seed: int = 0) -> float:
    """Least physical damping ratio at the box vertices, ``n`` seeded random points and
    the worst-case search (dense eigenvalues: an upper bound on the true minimum)."""
    unc = problem.uncertainty
    al = loops_for(problem, design, unc, kind)[kind]
    lo, hi = unc.box()

    def damping(q):
        m, _ = angle_margin(al.matrix(q), al.kind, al.order)
        theta = m + (al.order * np.pi / 2 if al.kind == "ideal" else np.pi / 2)
        phys = theta / al.order if al.kind == "ideal" else theta
        return math.sin(min(phys, math.pi) - math.pi / 2)

    rng = np.random.default_rng(seed)
    pts = [np.array(v) for v in itertools.product(*zip(lo, hi, strict=True))]
    pts += list(rng.uniform(lo, hi, (n, lo.size)))
    return min(min(damping(q) for q in pts), damping(worst_case(al, lo, hi, seed=seed).q))


@pytest.mark.parametrize("kind", ["ideal", "realised"])
def test_lowrank_determinant_equals_the_full_matrices(abe, kind):
    """det(I + Theta Y' D^-1 X) in scaled time == det(Phi0' (Z_q(a s) + D G* H E') Phi0)
    / (q_E prod d_k): the decomposition the proof rests on (random q in the box, random s
    on the ray)."""
    problem, design = abe
    unc, s = problem.uncertainty, problem.structure
    lr = lowrank_loop(problem, design, unc, kind)
    phi = modal_data(problem)["phi"]
    idx = [s.dof_index(c.dof) for c in design.channels]
    names = unc.names
    rng = np.random.default_rng(3)
    lo, hi = unc.box()
    for _ in range(6):
        q = rng.uniform(lo, hi)
        st = unc.structure_at(s, q)
        qE, qR = q[names.index("EI")], q[names.index("rhoA")]
        zeta = q[names.index("damping_ratio")] / math.sqrt(qE * qR)
        sp = 10 ** rng.uniform(0.5, 4.5) * np.exp(1j * (math.pi / 2 + 0.003))
        sphys = math.sqrt(qE / qR) * sp
        h, _ = channel_values(lr.channels, np.array([abs(sphys)]), float(np.angle(sphys)))
        order_of = list(lr.channels.alpha)
        H = np.diag([h[0][order_of.index(float(c.order))] for c in design.channels])
        E = np.zeros((len(idx), s.n_dof))
        E[np.arange(len(idx)), idx] = 1.0
        Z = sphys ** 2 * st.M + sphys * st.C + st.K + s.D @ design.gain @ H @ E
        d = sp ** 2 + zeta * 2 * lr.zk * lr.w * sp + lr.w ** 2
        direct = np.prod(np.linalg.eigvals((phi.T @ Z @ phi / qE) / d[:, None]))
        assert lowrank_value(lr, sp, q) == pytest.approx(direct, rel=1e-8)


def test_applicability(abe):
    """The beam box applies; a per-element box or a viscoelastic structure does not."""
    problem, _ = abe
    assert not_applicable(problem, problem.uncertainty, FLOOR) is None
    assert "floor" in not_applicable(problem, problem.uncertainty, 0.002)
    chain = load_problem("pad_chain")
    assert "viscoelastic" in (not_applicable(chain, problem.uncertainty, FLOOR) or "")


def test_tail_radius(abe):
    """The tail bound is below 1/2 at the chosen R and refuses radii inside the modes."""
    problem, design = abe
    lr = lowrank_loop(problem, design, problem.uncertainty, "realised")
    R, t = tail_radius(lr)
    assert t <= 0.5 and R > 2 * float(np.max(lr.w))
    assert tail_bound(lr, float(np.max(lr.w))) == float("inf")


def test_design_model_box_proved_and_consistent_with_samples(abe):
    """The NLP design's realised loop: proved over the whole box at the 1e-3 floor
    (about 14 CPU s), and no sampled point is below it."""
    problem, design = abe
    lr = lowrank_loop(problem, design, problem.uncertainty, "realised")
    res = prove_lowrank(lr, FLOOR, max_cpu=120)
    assert res.proved and res.nominal_count == 0 and res.cells > 1000, res.reason
    assert _sampled_min_damping(problem, design, "realised", n=60) >= FLOOR


@pytest.mark.parametrize("factor, floor", [(-0.01, 0.0013), (-0.04, 0.0)])
def test_box_with_a_point_below_the_floor_is_never_proved(abe, factor, floor):
    """Gains turned against the structure: a sampled point has damping below the floor
    (-0.04: unstable), so the proof must not succeed, whatever its budget."""
    problem, design = abe
    bad = _scaled(design, factor)
    assert _sampled_min_damping(problem, bad, "realised", n=40) < floor
    res = prove_lowrank(lowrank_loop(problem, bad, problem.uncertainty, "realised"), floor,
                        max_cpu=8)
    assert not res.proved and res.reason


@pytest.mark.slow
def test_random_gain_changes_never_proved_wrongly(abe):
    """Random changes of the gains (up to x2 either way, a fifth of them sign-flipped):
    every loop the proof calls robust has no sampled point below the floor, and at
    least one of them is proved (so the check is not vacuous)."""
    problem, design = abe
    proved = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        g = np.asarray(design.gain) * np.exp(rng.uniform(-0.7, 0.7, design.gain.shape))
        g *= np.where(rng.random(g.shape) < 0.2, -1.0, 1.0)
        d = design.with_(gain=g)
        res = prove_lowrank(lowrank_loop(problem, d, problem.uncertainty, "realised"),
                            FLOOR, max_cpu=40)
        if res.proved:
            proved += 1
            assert _sampled_min_damping(problem, d, "realised", n=40, seed=seed) >= FLOOR
    assert proved >= 1


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ideal", "realised"])
def test_truth_model_proved_over_the_box(abe, kind):
    """Issue 9: the 40-element truth model (82 DOFs) of the NLP design over the whole box,
    damping range included, at the 1e-3 floor (about 12 CPU s per loop)."""
    from fsf_opt.model.truth import truth_design, truth_problem

    problem, design = abe
    tp, labels = truth_problem(problem)
    td = truth_design(design, labels, tp)
    res = prove_lowrank(lowrank_loop(tp, td, tp.uncertainty, kind), FLOOR, max_cpu=120)
    assert res.proved, res.reason


def test_permanent_excess_bounds_determinants():
    """perm(I + Y) - 1 (Ryser) equals the brute-force permanent and bounds |det(I + X) -
    1| for random complex X with |X| <= Y; a one-row perturbation costs its diagonal."""
    rng = np.random.default_rng(5)
    for n in (3, 5, 7):
        Y = rng.uniform(0, 0.4, (n, n))
        perm = sum(np.prod([(np.eye(n) + Y)[i, p[i]] for i in range(n)])
                   for p in itertools.permutations(range(n)))
        assert permanent_excess(Y[None])[0] == pytest.approx(perm - 1, rel=1e-9)
        assert permanent_excess(Y[None])[0] >= perm - 1
        for _ in range(20):
            X = Y * np.exp(2j * np.pi * rng.random((n, n))) * rng.random((n, n))
            assert abs(np.linalg.det(np.eye(n) + X) - 1) <= permanent_excess(Y[None])[0]
    row = np.zeros((5, 5))
    row[2] = [0.1, 0.2, 0.3, 0.4, 0.5]
    assert permanent_excess(row[None])[0] == pytest.approx(0.3, abs=1e-13)


@pytest.mark.parametrize("kind", ["ideal", "realised"])
def test_controller_variation_covers_sampled_values(abe, kind):
    """The bound on |h(s) - h(s0)| over a radial segment holds at 200 points of it (the
    realised bound through the filters' logarithmic derivative)."""
    problem, design = abe
    ch = lowrank_loop(problem, design, problem.uncertainty, kind).channels
    theta = math.pi / 2 + 1e-3
    for ra, rb in ((3.0, 3.6), (900.0, 1100.0), (2.2e4, 2.6e4)):
        r0 = np.array([(ra + rb) / 2])
        h0, eh = channel_values(ch, r0, theta)
        dh = controller_variation(ch, np.array([ra]), np.array([rb]), theta, r0,
                                  np.abs(h0) + eh)
        h, _ = channel_values(ch, np.linspace(ra, rb, 200), theta)
        assert np.all(np.abs(h - h0) <= dh * (1 + 1e-12))
        assert np.all(dh <= 3 * np.max(np.abs(h - h0), axis=0) + 1e-9 * np.abs(h0))
