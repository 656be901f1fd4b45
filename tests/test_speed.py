"""Speed-ups that must not change results (issue 8 item 2): blocked Sylvester solver, the
LQR solution passed into the NLP instead of re-solved, the cached calibration."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from fsf_opt import _linalg as _trsyl
from fsf_opt._errors import InputError
from fsf_opt.model.problem import load_problem
from fsf_opt.optimise.nlp import design_output_feedback
from fsf_opt.optimise.selection import balanced_loop, group_channels
from fsf_opt.realised.evaluate import loop_lqr, lqr_plant
from fsf_opt.realised.lqr_cost import lqr_cost


def _quasi_triangular(n, rng, pairs=True):
    """Real Schur form of a matrix with (lightly damped) complex pairs."""
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    if pairs:
        for i in range(0, n - 1, 3):
            A[i, i + 1] += 8.0
            A[i + 1, i] -= 8.0
    return sla.schur(A, output="real")[0]


@pytest.mark.parametrize("trana, tranb", [("N", "N"), ("T", "N"), ("N", "T"), ("T", "T")])
def test_trsyl_matches_dtrsyl(trana, tranb):
    rng = np.random.default_rng(3)
    A = _quasi_triangular(300, rng)
    B = _quasi_triangular(170, rng)
    assert np.count_nonzero(np.diag(A, -1)) > 50  # 2x2 blocks present, some at splits
    C = rng.standard_normal((300, 170))
    X_ref, s_ref, info_ref = sla.lapack.dtrsyl(A, B, C, trana=trana, tranb=tranb)
    X, s, info = _trsyl.trsyl(A, B, C, trana=trana, tranb=tranb)
    assert s == s_ref == 1.0 and info == info_ref == 0
    assert np.linalg.norm(X - X_ref) <= 1e-12 * np.linalg.norm(X_ref)


def test_trsyl_small_and_leaf_sizes():
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 64, 65, 129):
        T = _quasi_triangular(n, rng, pairs=n > 1)
        C = rng.standard_normal((n, n))
        X_ref = sla.lapack.dtrsyl(T, T, C, trana="T", tranb="N")[0]
        X = _trsyl.trsyl(T, T, C, trana="T", tranb="N")[0]
        assert np.allclose(X, X_ref, rtol=1e-12, atol=1e-12 * np.abs(X_ref).max())


@pytest.mark.parametrize("name", ["two_dof", "two_dof_viscoelastic", "abe_beam"])
def test_loop_lqr_equals_the_care_of_the_loop(name):
    p = load_problem(name)
    loop = balanced_loop(p, group_channels(p.candidates[:2], p.orders))
    ref = lqr_cost(loop.A, loop.B, loop.Q, loop.R, loop.X0)
    got = loop.lqr
    assert abs(got.J - ref.J) <= 1e-10 * ref.J
    assert np.linalg.norm(got.S - ref.S) <= 1e-9 * np.linalg.norm(ref.S)
    assert np.linalg.norm(got.K - ref.K) <= 1e-9 * np.linalg.norm(ref.K)


def test_lqr_passed_in_gives_the_same_design(two_dof):
    loop = balanced_loop(two_dof, group_channels(("w1",), two_dof.orders))
    kw = loop.kwargs()
    with_lqr = design_output_feedback(loop.A, loop.B, loop.C, **kw)
    kw["lqr"] = None
    fresh = design_output_feedback(loop.A, loop.B, loop.C, **kw)
    assert with_lqr.success and fresh.success
    assert abs(with_lqr.J_lqr - fresh.J_lqr) <= 1e-10 * fresh.J_lqr
    assert abs(with_lqr.J - fresh.J) <= 1e-8 * fresh.J


def test_lqr_of_the_wrong_plant_is_refused(two_dof):
    loop = balanced_loop(two_dof, group_channels(("w1",), two_dof.orders))
    wrong = loop_lqr(lqr_plant(two_dof), loop.A.shape[0] + 1)
    with pytest.raises(InputError, match="`lqr`"):
        design_output_feedback(loop.A, loop.B, loop.C, **dict(loop.kwargs(), lqr=wrong))


def test_lqr_plant_is_solved_once_per_problem(two_dof):
    assert lqr_plant(two_dof) is lqr_plant(two_dof)


def test_cached_calibration_returns_identical_problems():
    a, b = load_problem("abe_beam"), load_problem("abe_beam")
    assert a.calibration.parameters == b.calibration.parameters
    assert a.calibration.frequencies == b.calibration.frequencies
    assert a.structure is not b.structure
    for attr in ("M", "K", "D"):
        x, y = getattr(a.structure, attr), getattr(b.structure, attr)
        assert x is not y and np.array_equal(x, y)
    assert a.calibration.max_rel_error <= 1e-9


@pytest.mark.parametrize("name", ["pad_chain:6", "cantilever_beam:6"])
def test_large_model_care_agrees_with_scipy(name, monkeypatch):
    from fsf_opt.model.problem import initial_covariance
    from fsf_opt.realised.plant import realised_plant
    from fsf_opt.thesis import lqr as lqr_mod

    p = load_problem(name)
    pl = realised_plant(p)
    Q, R = pl.weight(p.Q), np.atleast_2d(p.R)
    ref = sla.solve_continuous_are(pl.A, pl.B, Q, R)
    monkeypatch.setattr(lqr_mod, "LARGE_CARE", 2)  # the Newton-Kleinman branch
    S = lqr_mod.solve_care(pl.A, pl.B, Q, R, lqr_mod.newton_start(pl.A, pl.B, pl.N))
    assert np.linalg.norm(S - ref) <= 1e-10 * np.linalg.norm(ref)
    X0 = pl.covariance(initial_covariance(p))
    assert abs(np.sum(S * X0) - np.sum(ref * X0)) <= 1e-10 * np.sum(ref * X0)
    assert lqr_mod.care_residual(pl.A, pl.B, Q, R, S) <= 1e-12


def test_shortlist_repolishes_only_a_leading_subset_stopped_by_the_limit(monkeypatch):
    import fsf_opt.optimise._shortlist as ds
    from fsf_opt.optimise import _shortlist

    calls = []

    def fake(problem, subsets, orders, *, max_iter, **kw):
        calls.append((list(subsets), max_iter))
        table = {"ab": (True, 1.05, None), "ac": (False, None, 1.01),
                 "bc": (False, None, 1.20)}
        if max_iter is None:
            return [{"dofs": s, "ratio": 1.02, "feasible": True} for s in subsets]
        return [{"dofs": s, "ratio": r if ok else float("inf"), "feasible": ok,
                 "status": "Solve_Succeeded" if ok else "Maximum_Iterations_Exceeded",
                 "best_ratio": b if b is not None else r, "wall_s": 1.0}
                for s in subsets for ok, r, b in [table[s]]]

    monkeypatch.setattr(ds, "polish_subsets", fake)
    rows = _shortlist.polish_shortlist(None, ["ab", "ac", "bc"], (), J_lqr=1.0)
    assert calls == [(["ab", "ac", "bc"], _shortlist.FIRST_MAX_ITER), (["ac"], None)]
    assert [r["ratio"] for r in rows] == [1.05, 1.02, float("inf")]
    assert rows[1]["first_pass"]["best_ratio"] == 1.01


def test_screening_truncation_keeps_the_low_modes_and_their_lqr():
    p = load_problem("cantilever_beam:8")
    chans = group_channels(("y3", "y9"), p.orders)
    full = balanced_loop(p, chans)
    cut = balanced_loop(p, chans, max_frequency=1e4)
    n_high = int(np.sum(p.structure.natural_frequencies() > 1e4))
    assert n_high > 0 and cut.A.shape[0] == full.A.shape[0] - 2 * n_high
    ref = lqr_cost(cut.A, cut.B, cut.Q, cut.R, cut.X0)
    assert abs(cut.lqr.J - ref.J) <= 1e-10 * ref.J
    assert np.linalg.norm(cut.lqr.K - ref.K) <= 1e-8 * np.linalg.norm(ref.K)
    same = balanced_loop(p, chans, max_frequency=1e12)  # nothing above: the full loop
    assert np.array_equal(same.A, full.A)
