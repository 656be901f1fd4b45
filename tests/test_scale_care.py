"""Large-model CARE and candidate pre-screen (issue 8: designs at 200 elements)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from fsf_opt.model.problem import load_problem
from fsf_opt.realised.plant import realised_plant
from fsf_opt.thesis import lqr as lqr_mod


@pytest.fixture(scope="module")
def beam60():
    return load_problem("cantilever_beam:60")


def test_modal_start_stabilises_and_newton_converges_in_few_steps(beam60, monkeypatch):
    pl = realised_plant(beam60)
    Q, R = pl.weight(beam60.Q), np.atleast_2d(beam60.R)
    G0 = lqr_mod.modal_start(pl.A, pl.B, Q, R, pl.N)
    assert G0 is not None
    assert np.count_nonzero(np.any(G0 != 0, axis=0)) == 2 * lqr_mod.START_MODES
    assert np.max(np.linalg.eigvals(pl.A - pl.B @ G0).real) < 0
    import fsf_opt._linalg as lin

    steps = []
    orig = lin.real_schur

    def counting(A):
        steps.append(1)
        return orig(A)
    monkeypatch.setattr(lin, "real_schur", counting)
    S = lqr_mod.care_newton(pl.A, pl.B, Q, R, G0)
    assert len(steps) <= 5
    ref = sla.solve_continuous_are(pl.A, pl.B, Q, R)
    assert np.linalg.norm(S - ref) <= 1e-9 * np.linalg.norm(ref)
    assert lqr_mod.care_residual(pl.A, pl.B, Q, R, 0.5 * (S + S.T)) <= 1e-12


def test_modal_start_is_none_for_small_plants():
    p = load_problem("cantilever_beam:6")
    pl = realised_plant(p)
    assert lqr_mod.modal_start(pl.A, pl.B, pl.weight(p.Q), np.atleast_2d(p.R), pl.N) is None


def test_the_thesis_lqr_and_the_realised_lqr_share_one_care(monkeypatch):
    from fsf_opt.realised import evaluate
    from fsf_opt.thesis.baseline import lqr_baseline

    p = load_problem("cantilever_beam:8")  # a new object: its context has solved nothing
    lqr_mod._CARE_CACHE.clear()
    calls = []
    orig = lqr_mod._solve_care

    def counting(*args):
        calls.append(args[0].shape[0])
        return orig(*args)
    monkeypatch.setattr(lqr_mod, "_solve_care", counting)
    base = lqr_baseline(p)
    cost = evaluate.lqr_plant(p)
    assert len(calls) == 1
    pl = realised_plant(p)
    # the same gain, in physical (thesis) and modal (realised) coordinates
    assert np.allclose(base.lqr.G, cost.K @ pl.T_inv, rtol=1e-10, atol=1e-12)


def test_care_cache_returns_copies():
    p = load_problem("cantilever_beam:4")
    pl = realised_plant(p)
    Q, R = pl.weight(p.Q), np.atleast_2d(p.R)
    S1 = lqr_mod.solve_care(pl.A, pl.B, Q, R)
    S1[:] = 0.0
    S2 = lqr_mod.solve_care(pl.A, pl.B, Q, R)
    assert np.linalg.norm(S2) > 0


def test_modal_basis_is_shared_and_copied():
    from fsf_opt.model.normal_modes import modal_basis

    p = load_problem("cantilever_beam:5")
    phi, sigma = modal_basis(p)
    phi[:] = 0.0
    phi2, _ = modal_basis(p)
    assert np.linalg.norm(phi2) > 0


def test_prescreen_keeps_the_requested_number_in_candidate_order():
    from fsf_opt.optimise._prescreen import prescreen

    p = load_problem("cantilever_beam:20")
    cands = tuple(d for d in p.structure.dof_labels if d.startswith("y"))
    kept, info = prescreen(p, cands, keep=5, max_frequency=3e5)
    assert len(kept) == 5 and info["applied"]
    assert list(kept) == [d for d in cands if d in kept]
    captured = [r["captured"] for r in info["path"]]
    assert all(b >= a - 1e-12 for a, b in zip(captured, captured[1:], strict=False))
    assert 0 < captured[0] <= captured[-1] <= 1 + 1e-9
    same, info2 = prescreen(p, cands[:4], keep=5)
    assert same == cands[:4] and not info2["applied"]


def test_long_candidate_lists_are_prescreened_before_the_continuation(monkeypatch):
    from fsf_opt.optimise import design_search as ds
    from fsf_opt.optimise.selection import Selection

    p = load_problem("cantilever_beam:20")
    cands = tuple(d for d in p.structure.dof_labels if d.startswith("y"))
    seen = {}

    def fake_select(problem, candidates, orders, budget, **kw):
        seen["candidates"] = tuple(candidates)
        return Selection(dofs=tuple(candidates[:budget + 2]))
    monkeypatch.setattr(ds, "select_dofs", fake_select)
    monkeypatch.setattr(ds, "PRESCREEN_ABOVE", 10)
    monkeypatch.setattr(ds, "PRESCREEN_KEEP", 6)
    lines = []
    shortlist, info = ds._shortlist(p, cands, p.orders, 1, 0.0, [], lines.append)
    assert len(seen["candidates"]) == 6 and info["prescreen"]["applied"]
    assert len(shortlist) == 3
    assert any("pre-screen kept 6 of" in line for line in lines)


def test_scale_nlp_max_dof_option_is_checked(tmp_path):
    import argparse

    from fsf_opt._errors import InputError
    from fsf_opt.commands.scale import run_scale

    args = argparse.Namespace(problems=["pad_chain"], sizes="5", out=str(tmp_path),
                              quiet=True, nlp_max_dof=-1)
    with pytest.raises(InputError, match="nlp-max-dof"):
        run_scale(args)


def test_scale_point_runs_the_nlp_up_to_the_given_dofs(monkeypatch):
    from fsf_opt.commands import scale
    from fsf_opt.optimise import design_search

    class _D:
        info = {"ratio": 1.5}
    monkeypatch.setattr(design_search, "optimise_design", lambda p: _D())
    row = scale.scale_point("pad_chain", 5, nlp_max_dof=4)
    assert "nlp_s" not in row
    row = scale.scale_point("pad_chain", 5, nlp_max_dof=5)
    assert row["nlp_ratio"] == 1.5 and row["nlp_cpu_s"] >= 0


def test_timed_stage_reports_before_and_after():
    from fsf_opt._timing import timed_stage

    lines = []
    assert timed_stage(lines.append, "stage x", lambda: 42) == 42
    assert lines[0] == "stage x ..." and lines[1].startswith("stage x done (")
    assert "s CPU)" in lines[1]
    assert timed_stage(None, "quiet", lambda: 7) == 7


def test_an_interrupt_stays_visible_to_worker_threads():
    """After Ctrl-C leaves the CLI's handler, sweep workers still running must see the
    request (it used to be reset, so each queued subset ran to the end)."""
    from fsf_opt import _interrupt

    try:
        with pytest.raises(KeyboardInterrupt):
            with _interrupt.sigint_handler():
                _interrupt._state["requested"] = True
                raise KeyboardInterrupt
        assert _interrupt.requested()
        with pytest.raises(ValueError):
            with _interrupt.sigint_handler():
                raise ValueError("not an interrupt")
        assert not _interrupt.requested()  # entry resets it; other errors leave it clear
    finally:
        _interrupt._state["requested"] = False
