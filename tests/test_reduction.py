"""The checked modal reduction of the NLP polish and the modal J_lqr bracket (fast)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from fsf_opt.model.problem import load_problem
from fsf_opt.optimise import _reduction
from fsf_opt.optimise.support import design_on_support
from fsf_opt.realised.evaluate import lqr_bound

ORDERS = (Fraction(0), Fraction(1, 2), Fraction(1), Fraction(3, 2))


@pytest.mark.parametrize("name", ["two_dof", "two_dof_viscoelastic", "abe_beam"])
def test_small_problems_are_not_reduced(name):
    """No plant mode of the small problems lies above the cut: their polish runs on the
    full model exactly as before (identical J/J_lqr)."""
    assert _reduction.reduction_cut(load_problem(name)) is None


def test_check_catches_an_unstable_truncation(monkeypatch):
    """two_dof cut between its modes (2.83 and 4 rad/s): the reduced model has one mode.
    The reduced gain is evaluated on the full loop, the gap is reported, and the failing
    check triggers the warm-started polish on the full model, whose result is reported."""
    p = load_problem("two_dof")
    monkeypatch.setattr(_reduction, "reduction_cut", lambda problem, cutoff=None: 3.0)
    J_lqr = lqr_bound(p)
    d = design_on_support(p, ("w1",), ORDERS, min_decay=0.0, min_ideal_margin=None,
                          J_lqr=J_lqr)
    red = d.reduction
    assert red is not None and red["applied"] and red["modes_truncated"] == 1
    assert red["states_full"] == red["states_reduced"] + 2
    # the undamped second mode is not controlled by the one-mode design: not acceptable
    assert _reduction.needs_full_polish(red)
    assert red["full_polish"]
    assert "gap" in red and "J_full_error" in red
    full = design_on_support(p, ("w1",), ORDERS, min_decay=0.0, min_ideal_margin=None,
                             J_lqr=J_lqr, reduce=False)
    assert d.max_real_eig < 0
    assert d.ratio == pytest.approx(full.ratio, rel=1e-5)
    assert d.ratio >= 1.0


def test_sections_reduction_only_above_the_threshold():
    """Loops up to SECTIONS_REDUCTION_STATES states polish on their own realisation; above
    it on the screening one (the same object each time, so its LQR is solved once)."""
    from fsf_opt.optimise.selection import SCREEN_SECTIONS, group_channels

    p = load_problem("pad_chain:80")                   # 1144 realised-loop states
    ch = group_channels(("m1",), ORDERS)
    assert _reduction.polish_model(p, ch, None) is p
    big = load_problem("pad_chain:140")                # 2004 states
    red = _reduction.polish_model(big, ch, None)
    assert red is not big and red.sections == SCREEN_SECTIONS
    assert _reduction.polish_model(big, ch, None) is red


def test_sections_reduction_is_checked_on_the_full_loop(monkeypatch):
    """pad_chain:10 forced through the sections reduction: the reported J is the full
    loop's (equal to `objective`), the gap is recorded, and J/J_lqr stays >= 1."""
    from fsf_opt.fractional.design import Design
    from fsf_opt.realised.evaluate import objective

    p = load_problem("pad_chain:10")
    monkeypatch.setattr(_reduction, "SECTIONS_REDUCTION_STATES", 50)
    J_lqr = lqr_bound(p)
    d = design_on_support(p, ("m1",), ORDERS, min_decay=0.0, min_ideal_margin=None,
                          J_lqr=J_lqr)
    red = d.reduction
    assert red["sections_reduced"] == 3 and red["cut_rad_s"] is None
    assert red["states_reduced"] < red["states_full"] == 164
    assert red["modes_truncated"] == 0
    design = Design(problem=p.name, method="nlp", channels=d.channels, gain=d.gain,
                    base_order=Fraction(1, 2))
    obj = objective(p, design)
    assert d.J == pytest.approx(obj["J"], rel=1e-12)
    assert d.ratio >= 1.0
    assert red["full_polish"] or abs(red["ratio_gap"]) <= _reduction.GAP_RTOL
    full = design_on_support(p, ("m1",), ORDERS, min_decay=0.0, min_ideal_margin=None,
                             J_lqr=J_lqr, reduce=False)
    assert d.ratio == pytest.approx(full.ratio, rel=2 * _reduction.GAP_RTOL)


def test_check_on_full_flags_instability(monkeypatch):
    """A gain that destabilises the full loop is reported unstable with an infinite gap."""
    p = load_problem("two_dof")
    from fsf_opt.optimise.selection import group_channels

    ch = group_channels(("w1",), (Fraction(1),))
    F = np.array([[-50.0], [0.0]])          # negative rate feedback: unstable
    chk = _reduction.check_on_full(p, ch, F, 1.0, cut=3.0, n_reduced=2, J_lqr=1.0)
    assert not chk["full_stable"]
    assert _reduction.needs_full_polish(chk)


def test_reduced_gap_tolerance():
    ok = {"full_stable": True, "gap": 0.5 * _reduction.GAP_RTOL}
    assert not _reduction.needs_full_polish(ok)
    assert _reduction.needs_full_polish(dict(ok, gap=2 * _reduction.GAP_RTOL))


@pytest.mark.parametrize("first_modes", [8, 16, 42])
def test_modal_lqr_bracket_contains_the_care_value(first_modes):
    """The modal bracket (CARE on the lowest modes, Gramians for the rest, Riccati-residual
    proof) contains the full-CARE J_lqr at every truncation: J_low is a valid lower bound."""
    from fsf_opt.model.problem import initial_covariance
    from fsf_opt.realised.evaluate import lqr_plant
    from fsf_opt.realised.lqr_modal import modal_lqr_bracket
    from fsf_opt.realised.plant import realised_plant

    p = load_problem("cantilever_beam:20")
    pl = realised_plant(p)
    Q, X0 = pl.weight(p.Q), pl.covariance(initial_covariance(p))
    dense = lqr_plant(p)
    assert dense.bracket is None                    # small plant: the full CARE
    b = modal_lqr_bracket(pl.A, pl.B, Q, np.atleast_2d(p.R), X0, pl.N,
                          first_modes=first_modes, rtol=np.inf)
    assert b["J_low"] <= dense.J + dense.J_error
    assert b["J_up"] >= dense.J - dense.J_error
    if first_modes == pl.N:
        assert (b["J_up"] - b["J_low"]) / dense.J < 1e-6


def test_modal_lqr_bracket_refuses_undamped_modes():
    from fsf_opt.model.problem import initial_covariance
    from fsf_opt.realised.lqr_modal import modal_lqr_bracket
    from fsf_opt.realised.plant import realised_plant

    p = load_problem("abe_beam")
    pl = realised_plant(p)
    with pytest.raises(ValueError, match="damped"):
        modal_lqr_bracket(pl.A, pl.B, pl.weight(p.Q), np.atleast_2d(p.R),
                          pl.covariance(initial_covariance(p)), pl.N, first_modes=4)


def test_modal_lqr_bracket_gives_up_when_it_stalls(monkeypatch):
    """A bracket whose residual ratio mu_lo falls too slowly as modes are doubled gives up
    (the caller then solves the full CARE) instead of spending rounds that cost more than
    it; on cantilever_beam:20 mu_lo goes 6.95 -> 1.76 from 4 to 8 modes (ratio 0.25)."""
    from fsf_opt.model.problem import initial_covariance
    from fsf_opt.realised import lqr_modal
    from fsf_opt.realised.plant import realised_plant

    p = load_problem("cantilever_beam:20")
    pl = realised_plant(p)
    args = (pl.A, pl.B, pl.weight(p.Q), np.atleast_2d(p.R), pl.covariance(initial_covariance(p)),
            pl.N)
    assert lqr_modal.modal_lqr_bracket(*args, first_modes=4)["modes"] == pl.N
    monkeypatch.setattr(lqr_modal, "STALL_RATIO", 0.2)
    with pytest.raises(lqr_modal.BracketStalled, match="does not close"):
        lqr_modal.modal_lqr_bracket(*args, first_modes=4)
