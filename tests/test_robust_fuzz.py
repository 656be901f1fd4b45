"""Adversarial check of the robust box verdicts (issue 9: never "robust" with an unstable point).

Random mass-spring-damper loops with non-collocated feedback, written directly as
:class:`verification.box._affine_loop.AffineLoop` (``A(q) = A_fix + P M(q)^-1 F(q)`` with two
to three parameters entering ``M`` and ``F`` affinely).  Each box is placed so that its
far corner sits within +-1 % of the stability (or damping-floor) boundary along the box
diagonal.  The truth is decided independently of the proof: the exact spectrum at a dense
set of points (the corners, a grid and seeded random points) and a local search from the
worst of them.  The verdicts must agree with it:

* ``robust`` only if no sampled point has a pole below the floor;
* ``not robust`` only with a reported point that is unstable by the exact eigen test;
* ``marginal`` only if every sampled point is stable.

The same is checked on the ideal fractional loop (base order 1/2, Matignon's sector with
the floor) of random lightly damped 3-DOF structures with a non-collocated sensor.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize

from verification.box._affine_loop import AffineLoop
from verification.robust._robust_cert import loop_verdict

N_DOF = 3


def _random_loop(rng: np.random.Generator, k: int) -> AffineLoop:
    """A 3-DOF loop ``x = [w; w']``: ``M(q) w'' = -(K(q) + Gp) w - (C(q) + Gv) w'``."""
    N = N_DOF

    def spd(scale):
        X = rng.normal(size=(N, N))
        return scale * (X @ X.T / N + np.eye(N))

    M0, K0, C0 = spd(1.0), spd(20.0), spd(0.3)
    Gp = rng.normal(scale=4.0, size=(N, N))          # non-collocated, non-symmetric
    Gv = rng.normal(scale=0.6, size=(N, N))
    F0 = np.hstack([-(K0 + Gp), -(C0 + Gv)])
    Mk, Fk = [], []
    for j in range(k):
        which = j % 3
        if which == 0:                                   # a stiffness parameter
            Mk.append(None)
            Fk.append(np.hstack([-spd(5.0), np.zeros((N, N))]))
        elif which == 1:                                 # a mass parameter
            Mk.append(spd(0.3))
            Fk.append(None)
        else:                                            # a damping parameter
            Mk.append(None)
            Fk.append(np.hstack([np.zeros((N, N)), -spd(0.2)]))
    A_fix = np.zeros((2 * N, 2 * N))
    A_fix[:N, N:] = np.eye(N)
    return AffineLoop(A_fix=A_fix, rows=np.arange(N, 2 * N), L=np.eye(N), M0=M0, F0=F0,
                      Mk=tuple(Mk), Fk=tuple(Fk), q0=np.zeros(k), order=1.0,
                      kind="realised")


def _least_damping(loop: AffineLoop, q) -> float:
    ev = np.linalg.eigvals(loop.matrix(np.asarray(q, float)))
    return float(np.min(-ev.real / np.maximum(np.abs(ev), 1e-300)))


def _truth(loop: AffineLoop, lo, hi, rng) -> float:
    """Least damping ratio found at corners, a grid, random points and a local search."""
    k = len(lo)
    grid = [np.linspace(a, b, 9) for a, b in zip(lo, hi, strict=True)]
    pts = [np.array(p) for p in itertools.product(*grid)]
    pts += list(rng.uniform(lo, hi, size=(300, k)))
    vals = [_least_damping(loop, p) for p in pts]
    best = pts[int(np.argmin(vals))]
    res = minimize(lambda p: _least_damping(loop, np.clip(p, lo, hi)), best,
                   method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12,
                                                   "maxiter": 400})
    return float(min(min(vals), _least_damping(loop, np.clip(res.x, lo, hi))))


def _critical_box(loop: AffineLoop, rng, floor: float, offset: float):
    """A box ``[-w, t (1 + offset)] d`` (per parameter) whose far corner is ``offset``
    beyond the point of the diagonal where the least damping reaches ``floor``; ``None``
    when the diagonal never reaches it within ``t <= 2``."""
    k = len(loop.q0)
    d = rng.uniform(0.5, 1.0, size=k) * rng.choice([-1.0, 1.0], size=k)
    f = lambda t: _least_damping(loop, t * d) - floor  # noqa: E731
    if f(0.0) <= 0:
        return None
    ts = np.linspace(0.0, 2.0, 81)
    vals = np.array([f(t) for t in ts])
    cross = np.nonzero(vals <= 0)[0]
    if cross.size == 0:
        return None
    a, b = ts[cross[0] - 1], ts[cross[0]]
    for _ in range(60):
        mid = 0.5 * (a + b)
        a, b = (mid, b) if f(mid) > 0 else (a, mid)
    far = b * (1 + offset) * d
    near = -0.2 * b * d
    return np.minimum(near, far), np.maximum(near, far)


CASES = [(seed, 2 + seed % 2, (0.0, 0.01)[(seed // 2) % 2],
          (-0.01, 0.01, -0.002, 0.002)[(seed // 4) % 4]) for seed in range(16)]


@pytest.mark.parametrize("seed, k, floor, offset", CASES)
def test_verdict_agrees_with_the_exact_spectrum(seed, k, floor, offset):
    rng = np.random.default_rng(1000 + seed)
    for _ in range(100):                      # draw until the diagonal meets the floor
        loop = _random_loop(rng, k)
        box = _critical_box(loop, rng, floor, offset)
        if box is not None:
            break
    else:
        raise AssertionError("no random loop met the floor on its diagonal")
    lo, hi = box
    names = tuple(f"p{j}" for j in range(k))
    v = loop_verdict(loop, lo, hi, names, floor=floor, max_cpu=3.0, max_boxes=3000)
    least = _truth(loop, lo, hi, rng)
    if v["verdict"] == "robust":
        assert least >= floor - 1e-9, (v, least)
    if v["verdict"] == "marginal":
        assert least >= -1e-9, (v, least)
    if v["verdict"] == "not robust":
        q = np.array([v["worst_point"][n] for n in names])
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
        assert _least_damping(loop, q) < 0, v
    if least < -1e-6:                          # clearly unstable somewhere in the box
        assert v["verdict"] in ("not robust", "inconclusive"), (v, least)
    if least < floor - 1e-6:
        assert v["verdict"] != "robust", (v, least)


def _ideal_case(rng: np.random.Generator):
    """A random 3-DOF structure, four fractional channels (orders 0, 1/2, 1, 3/2) of one
    non-collocated sensor, random gains; the ideal loop over a scaling of the masses and
    of one random part of the stiffness (``K(q) = K + (q_K - 1) K_part``)."""
    from fsf_opt.fractional.design import Design
    from fsf_opt.model.problem import problem_from_dict
    from fsf_opt.model.uncertainty import Parameter, Uncertainty
    from verification.box._affine_loop import ideal_affine_loop

    N = N_DOF
    X = rng.normal(size=(N, N))
    K = 10.0 * (X @ X.T / N + np.eye(N))
    M = np.diag(rng.uniform(0.5, 1.5, size=N))
    C = 0.01 * K + 0.05 * M                     # light Rayleigh damping
    data = {"structure": {"kind": "matrices", "M": M.tolist(), "K": K.tolist(),
                          "C": C.tolist(), "D": [[1.0], [0.0], [0.0]],
                          "dof_labels": ["w1", "w2", "w3"], "actuator_labels": ["u1"]},
            "weights": {"R": 1.0}}
    problem = problem_from_dict(data, name="fuzz")
    sensor = ("w2", "w3")[int(rng.integers(0, 2))]      # non-collocated
    gains = list(rng.normal(scale=(1.0, 0.5, 0.3, 0.05)))
    design = Design(problem="fuzz", method="user",
                    channels=[(sensor, o) for o in ("0", "1/2", "1", "3/2")], gain=[gains])
    Y = rng.normal(size=(N, N))
    K_part = 5.0 * (Y @ Y.T / N)                 # one stiffness part and the masses
    unc = Uncertainty(parameters=(
        Parameter(name="K", nominal=1.0, low=1.0, high=1.0, dK=K_part),
        Parameter(name="M", nominal=1.0, low=1.0, high=1.0, dM=M)))
    return ideal_affine_loop(problem, design, unc), unc.nominal()


def _ideal_margin(loop: AffineLoop, q, floor: float) -> float:
    from verification.box._robust_box import required_angle

    lam = np.linalg.eigvals(loop.matrix(np.asarray(q, float)))
    return float(np.min(np.abs(np.angle(lam))) - required_angle("ideal", loop.order, floor))


@pytest.mark.parametrize("seed", range(8))
def test_ideal_loop_verdict_agrees_with_the_exact_sector_test(seed):
    """The same check on the fractional (ideal) loop: Matignon's sector with the floor."""
    rng = np.random.default_rng(2000 + seed)
    floor, offset = (0.0, 0.005)[seed % 2], (-0.01, 0.01, -0.002, 0.002)[(seed // 2) % 4]
    for _ in range(400):
        loop, q0 = _ideal_case(rng)
        if _ideal_margin(loop, q0, floor) <= 0:
            continue
        d = rng.uniform(0.3, 0.9, size=2) * rng.choice([-1.0, 1.0], size=2)
        ts = np.linspace(0.0, 1.0, 41)
        vals = [_ideal_margin(loop, q0 + t * d, floor) for t in ts]
        cross = np.nonzero(np.array(vals) <= 0)[0]
        if cross.size and np.all(q0 + ts[cross[0]] * d > 0.05):
            break
    else:
        raise AssertionError("no random ideal loop met the floor on its diagonal")
    a, b = ts[cross[0] - 1], ts[cross[0]]
    for _ in range(60):
        mid = 0.5 * (a + b)
        a, b = (mid, b) if _ideal_margin(loop, q0 + mid * d, floor) > 0 else (a, mid)
    far, near = q0 + b * (1 + offset) * d, q0 - 0.1 * b * d
    lo, hi = np.minimum(near, far), np.maximum(near, far)
    v = loop_verdict(loop, lo, hi, ("M", "K"), floor=floor, max_cpu=3.0, max_boxes=3000)
    grid = [np.array(p) for p in itertools.product(*[np.linspace(x, y, 21)
                                                   for x, y in zip(lo, hi, strict=True)])]
    worst = min(_ideal_margin(loop, p, floor) for p in grid)
    stab = min(_ideal_margin(loop, p, 0.0) for p in grid)
    if v["verdict"] == "robust":
        assert worst >= -1e-9, (v, worst)
    if v["verdict"] == "marginal":
        assert stab >= -1e-9, (v, stab)
    if v["verdict"] == "not robust":
        q = np.array([v["worst_point"]["M"], v["worst_point"]["K"]])
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
        assert _ideal_margin(loop, q, 0.0) < 0, v
    if stab < -1e-6:
        assert v["verdict"] in ("not robust", "inconclusive"), (v, stab)
