"""Known answers of the frequency-domain segment proof and the hybrid box proof (issue 9).

* :func:`verification.box._freq_pencil.exclude_segment` on a 1-DOF oscillator whose damping
  ratio ``c / (2 sqrt(k m))`` is the parameter: proved when the whole range is above
  the floor, never proved when it crosses the floor (an eigenvalue lies on the ray);
* the hybrid proof (:mod:`verification.box._box_hybrid`) on the realised loop of the ABE
  realistic NLP design: a sub-box the eigenvalue box proof alone cannot prove is proved;
* adversarial random loops near the floor with the hybrid tried on every failing
  sub-box: "robust" never where a sampled point is below the floor.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from verification.box import _robust_box
from verification.box._affine_loop import AffineLoop
from verification.box._freq_pencil import exclude_segment
from verification.box._robust_box import prove_box, required_angle

DATA = Path(__file__).parent / "data" / "abe_realistic_nlp"


def _oscillator(k: float = 100.0, c0: float = 1.0) -> AffineLoop:
    """``w'' + c w' + k w = 0`` with ``q = c``."""
    A_fix = np.array([[0.0, 1.0], [0.0, 0.0]])
    return AffineLoop(A_fix=A_fix, rows=np.array([1]), L=np.eye(1), M0=np.eye(1),
                      F0=np.array([[-k, -c0]]), Mk=(None,), Fk=(np.array([[0.0, -1.0]]),),
                      q0=np.array([c0]), order=1.0, kind="realised")


@pytest.mark.parametrize("zeta", [0.01, 0.05])
def test_segment_proved_when_damping_stays_above_the_floor(zeta):
    theta = required_angle("realised", 1.0, zeta)
    c_lo = 2 * 10.0 * zeta * 1.05            # damping ratio >= 1.05 zeta on the box
    res = exclude_segment(_oscillator(), 40.0, np.array([c_lo]), np.array([3.0]), theta)
    assert res.proved


@pytest.mark.parametrize("zeta", [0.01, 0.05])
def test_segment_never_proved_across_the_floor(zeta):
    theta = required_angle("realised", 1.0, zeta)
    c_lo, c_hi = 2 * 10.0 * zeta * 0.999, 2 * 10.0 * zeta * 1.5
    res = exclude_segment(_oscillator(), 40.0, np.array([c_lo]), np.array([c_hi]), theta,
                          max_cells=3000)
    assert not res.proved
    # the eigenvalue crosses at |s| = 10: a segment that stops short of it is proved
    assert exclude_segment(_oscillator(), 9.0, np.array([c_lo]), np.array([c_hi]),
                           theta).proved


def test_segment_never_proved_at_an_eigenvalue_at_zero():
    """``k`` through 0: ``A(q)`` singular for one ``q``; ``s = 0`` is on the segment."""
    loop = AffineLoop(A_fix=np.array([[0.0, 1.0], [0.0, 0.0]]), rows=np.array([1]),
                      L=np.eye(1), M0=np.eye(1), F0=np.array([[-1.0, -1.0]]), Mk=(None,),
                      Fk=(np.array([[-1.0, 0.0]]),), q0=np.array([1.0]), order=1.0,
                      kind="realised")
    theta = required_angle("realised", 1.0, 0.001)
    assert not exclude_segment(loop, 5.0, np.array([-0.01]), np.array([1.0]), theta,
                               max_cells=2000).proved
    assert exclude_segment(loop, 5.0, np.array([0.5]), np.array([1.0]), theta).proved


@pytest.fixture(scope="module")
def abe_realised():
    from fsf_opt.fractional.design import Design
    from fsf_opt.model.problem import load_problem
    from fsf_opt.realised.variants import design_realisation
    from verification.box._affine_loop import realised_affine_loop

    design = Design.read(DATA)
    problem = design_realisation(load_problem(design.problem), design)
    unc = problem.uncertainty
    return realised_affine_loop(problem, design, unc), unc


def test_hybrid_proves_an_abe_sub_box_the_eigenvalue_proof_cannot(abe_realised):
    loop, unc = abe_realised
    lo, hi = unc.box()
    c = unc.nominal()
    w = 0.25 * (hi - lo) / 2
    blo, bhi = np.maximum(lo, c - w), np.minimum(hi, c + w)
    theta = required_angle("realised", 1.0, unc.min_damping)
    plain = prove_box(loop, blo, bhi, theta, max_boxes=1)
    assert not plain.proved
    hyb = prove_box(loop, blo, bhi, theta, max_boxes=1, hybrid=True)
    assert hyb.proved and hyb.hybrid["boxes"] == 1 and hyb.hybrid["cells"] > 0
    # a floor the nominal closed loop misses (0.5 % inherent damping on the high
    # modes, 1 % required) is never proved, with or without the frequency test
    theta_hi = required_angle("realised", 1.0, 0.01)
    assert not prove_box(loop, blo, bhi, theta_hi, max_boxes=3, hybrid=True).proved


def _random_loop(rng: np.random.Generator) -> AffineLoop:
    """A 3-DOF non-collocated loop with a stiffness and a damping parameter."""
    N = 3

    def spd(scale):
        X = rng.normal(size=(N, N))
        return scale * (X @ X.T / N + np.eye(N))

    F0 = np.hstack([-(spd(20.0) + rng.normal(scale=2.0, size=(N, N))),
                    -(spd(0.6) + rng.normal(scale=0.2, size=(N, N)))])
    Fk = (np.hstack([-spd(5.0), np.zeros((N, N))]), np.hstack([np.zeros((N, N)),
                                                                -spd(0.4)]))
    A_fix = np.zeros((2 * N, 2 * N))
    A_fix[:N, N:] = np.eye(N)
    return AffineLoop(A_fix=A_fix, rows=np.arange(N, 2 * N), L=np.eye(N), M0=spd(1.0),
                      F0=F0, Mk=(None, None), Fk=Fk, q0=np.zeros(2), order=1.0,
                      kind="realised")


def _least_damping(loop, q) -> float:
    ev = np.linalg.eigvals(loop.matrix(np.asarray(q, float)))
    return float(np.min(-ev.real / np.maximum(np.abs(ev), 1e-300)))


@functools.lru_cache(maxsize=1)
def _crossing_cases(k: int = 10) -> tuple:
    """The first ``k`` seeds whose random loop is above the floor at 0 and crosses it
    along a random direction (so no test case is skipped): ``(loop, d, ts, cross)``."""
    cases = []
    for seed in range(500):
        rng = np.random.default_rng(seed)
        loop = _random_loop(rng)
        if _least_damping(loop, [0.0, 0.0]) <= 0.002:
            continue
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        ts = np.linspace(0.0, 3.0, 301)
        z = np.array([_least_damping(loop, t * d) for t in ts])
        cross = np.flatnonzero(z < 0.001)
        if cross.size:
            cases.append((loop, d, ts, cross))
        if len(cases) == k:
            return tuple(cases)
    raise AssertionError(f"only {len(cases)} crossing cases in 500 seeds")


def crossing_box(case: int) -> tuple:
    """``(loop, lo, hi, worst)``: a box from the nominal point to just beyond the floor
    crossing of crossing case ``case`` along its direction, and the least damping on a
    15 x 15 grid of it and at its far corner (the sampled truth)."""
    loop, d, ts, cross = _crossing_cases()[case]
    t_far = ts[cross[0]] * 1.002            # just beyond the floor crossing
    ends = np.sort(np.stack([np.zeros(2), t_far * d]), axis=0)
    lo, hi = ends[0] - 1e-9, ends[1] + 1e-9
    grid = [np.array([a, b]) for a in np.linspace(lo[0], hi[0], 15)
            for b in np.linspace(lo[1], hi[1], 15)]
    return loop, lo, hi, min(_least_damping(loop, q) for q in grid + [t_far * d])


@pytest.mark.parametrize("case", range(10))
def test_hybrid_never_robust_below_the_floor(monkeypatch, case):
    """The hybrid is offered every failing sub-box (no radius cap); a box whose far corner
    sits just beyond the floor along the diagonal must never be proved."""
    monkeypatch.setattr(_robust_box, "default_max_radius", lambda *a: np.inf)
    loop, lo, hi, worst = crossing_box(case)
    theta = required_angle("realised", 1.0, 0.001)
    res = prove_box(loop, lo, hi, theta, max_boxes=60, max_cpu=2.0, hybrid=True)
    if res.proved:
        assert worst >= 0.001, f"proved, but damping {worst:.6g} in the box"
