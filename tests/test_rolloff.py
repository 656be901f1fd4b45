"""The optional roll-off of the realised channels (issue 9, item 4).

``fsf_opt.model.rolloff``: a low-pass of ``m`` lags (corners a factor 2 apart, centred on
``w_r``) after every channel filter,
set in ``[realisation] rolloff`` or by ``fsf-opt design --rolloff``; recorded in
``design.json`` and used by ``certify`` and ``implement``; its price is the
``without roll-off`` row of the realisation variants.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal as sig

from fsf_opt._errors import InputError
from fsf_opt.commands.cli import main
from fsf_opt.model.problem import load_problem
from fsf_opt.model.rolloff import RollOff, cascade, parse_rolloff
from fsf_opt.realised.evaluate import objective, realised_loop
from fsf_opt.realised.realisation import channel_filter
from fsf_opt.realised.variants import (
    NO_ROLLOFF,
    compare_realisations,
    design_realisation,
    with_realisation,
)


def _response(A, B, C, D, w):
    s = 1j * np.asarray(w)
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(si * np.eye(n) - A, B) + D)[0, 0] for si in s])


@pytest.mark.parametrize("order", [0.0, 0.5, 1.0, 1.5])
@pytest.mark.parametrize("m", [1, 3])
def test_channel_response_is_filter_times_lowpass(order, m):
    """The cascade's frequency response is the channel filter's times ``L(jw)`` exactly."""
    roll = RollOff(300.0, m)
    plain = channel_filter(order, band=(0.1, 1e4), sections=9)
    rolled = channel_filter(order, band=(0.1, 1e4), sections=9, rolloff=roll)
    assert rolled.n_states == plain.n_states + m and rolled.D[0, 0] == 0.0
    w = np.logspace(-2, 5, 29)
    want = _response(*plain.state_space(), w) * roll.frequency_response(w)
    got = _response(*rolled.state_space(), w)
    np.testing.assert_allclose(got, want, rtol=1e-9)
    # the low-pass itself: lags at 300 * 2^((2k - m - 1)/2); phase -m pi/4 at w_r
    L = roll.frequency_response([300.0])[0]
    corners = 300.0 * 2.0 ** ((2 * np.arange(1, m + 1) - m - 1) / 2)
    assert abs(L) == pytest.approx(np.prod(1 / np.sqrt(1 + (300.0 / corners) ** 2)), rel=1e-12)
    assert np.angle(L) == pytest.approx(-m * np.pi / 4, rel=1e-12)


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_rolloff_poles_are_distinct_lags(m):
    """Unit DC gain, poles ``-w_k`` exact and a factor 2 apart (no Jordan block: equal lags
    made the realised loop's eigen test undecided)."""
    roll = RollOff(300.0, m)
    A, B, C, D = roll.state_space()
    assert _response(A, B, C, D, [0.0])[0] == pytest.approx(1.0, rel=1e-14)
    assert np.all(np.triu(A, 1) == 0.0)
    w = -np.diag(A)
    np.testing.assert_allclose(w, roll.corners(), rtol=0)
    np.testing.assert_allclose(w[1:] / w[:-1], 2.0, rtol=1e-15)
    assert np.sqrt(w[0] * w[-1]) == pytest.approx(300.0, rel=1e-15)


def test_cascade_keeps_poles_exact():
    A = np.array([[-1.0, 0.0], [2.0, -5.0]])
    B, C, D = np.array([[1.0], [0.0]]), np.array([[0.0, 3.0]]), np.array([[0.5]])
    As, Bs, Cs, Ds = cascade(A, B, C, D, RollOff(7.0, 2))
    assert np.allclose(np.triu(As, 1), 0.0)       # still lower triangular
    w1, w2 = 7.0 / np.sqrt(2.0), 7.0 * np.sqrt(2.0)
    np.testing.assert_allclose(sorted(np.diag(As)), [-w2, -5.0, -w1, -1.0], rtol=1e-15)
    assert Ds[0, 0] == 0.0 and Bs[2, 0] == pytest.approx(w1 * 0.5, rel=1e-15)


def test_realised_loop_has_the_rolloff_poles_and_the_plant_filter_none():
    """The roll-off is control: every channel gets it, the plant's viscoelastic filter not."""
    p = load_problem("two_dof_viscoelastic")
    q = with_realisation(p, rolloff="50,2")
    chans = p.baseline_channels() if hasattr(p, "baseline_channels") else None
    from fsf_opt.fractional.design import Channel

    chans = chans or (Channel("w1", 0), Channel("w1", 1))
    a, b = realised_loop(p, chans), realised_loop(q, chans)
    assert b.A.shape[0] == a.A.shape[0] + 2 * len(chans)
    assert b.plant.A.shape == a.plant.A.shape       # the plant (its own filter) unchanged
    open_poles = np.linalg.eigvals(b.A)
    for wk in (50.0 / np.sqrt(2.0), 50.0 * np.sqrt(2.0)):   # once per channel, not defective
        assert np.sum(np.isclose(open_poles, -wk, rtol=1e-9, atol=0)) == len(chans)


@pytest.mark.parametrize("value, want", [
    (None, None), ("none", None), (200, RollOff(200.0, 1)), ("2e4", RollOff(2e4, 1)),
    ("2e4, 3", RollOff(2e4, 3)), ({"frequency": 10.0, "order": 2}, RollOff(10.0, 2)),
    (RollOff(7.0, 3), RollOff(7.0, 3)),
])
def test_parse_rolloff(value, want):
    assert parse_rolloff(value) == want


@pytest.mark.parametrize("value", [0, -3.0, "inf", "nan", "fast", "1e3,0", "1e3,5", "1e3,1.5",
                                   "1,2,3", {"order": 2}, {"frequency": 1.0, "shape": 2},
                                   True])
def test_bad_rolloff_names_the_field(value):
    with pytest.raises(InputError, match="realisation.rolloff"):
        parse_rolloff(value)


def test_problem_file_rolloff(tmp_path):
    from problems import PROBLEM_DIR

    text = (PROBLEM_DIR / "two_dof.toml").read_text()
    head, _, _ = text.partition("[realisation]")
    path = tmp_path / "r.toml"
    path.write_text(head + "[realisation]\nband = [0.1, 100.0]\nrolloff = "
                           "{ frequency = 300.0, order = 2 }\n")
    assert load_problem(str(path)).rolloff == RollOff(300.0, 2)
    path.write_text(head + '[realisation]\nrolloff = "quick"\n')
    with pytest.raises(InputError, match="realisation.rolloff"):
        load_problem(str(path))


@pytest.mark.parametrize("arg", ["0", "1e3,9", "soon"])
def test_bad_rolloff_option_exits_2_before_computing(tmp_path, capsys, arg):
    code = main(["design", "two_dof", "--out", str(tmp_path / "x"), "--quiet",
                 "--rolloff", arg])
    err = capsys.readouterr().err
    assert code == 2 and "`--rolloff`" in err and err.count("\n") == 1
    assert "Traceback" not in err and not (tmp_path / "x").exists()


@pytest.fixture(scope="module")
def rolled_design(tmp_path_factory):
    """A two_dof transform design realised with a 200 rad/s second-order roll-off."""
    out = tmp_path_factory.mktemp("roll") / "d"
    assert main(["design", "two_dof", "--method", "transform", "--out", str(out), "--quiet",
                 "--rolloff", "200,2"]) == 0
    return out


def test_design_records_and_prices_the_rolloff(rolled_design, capsys):
    from fsf_opt.fractional.design import Design

    data = json.loads((rolled_design / "design.json").read_text())
    obj = data["objective"]
    assert obj["rolloff"] == {"frequency": 200.0, "order": 2}
    rows = {r["name"]: r for r in obj["realisations"]["variants"]}
    assert all(r["rolloff"] == obj["rolloff"] for n, r in rows.items() if n != NO_ROLLOFF)
    plain = rows[NO_ROLLOFF]
    assert plain["rolloff"] is None
    # the same gain without the roll-off is the design scored on the problem file as is
    design = Design.read(rolled_design / "design.json")
    ref = objective(load_problem("two_dof"), design)
    assert plain["ratio"] == pytest.approx(ref["ratio"], rel=1e-12)
    cost = obj["realisations"]["rolloff_cost"]
    assert cost["with"] == pytest.approx(obj["ratio"], rel=1e-12)
    assert cost["change"] == pytest.approx(obj["ratio"] / ref["ratio"] - 1.0, rel=1e-9)
    assert not obj["realisations"]["dependent"]     # the price decides no dependence
    assert design_realisation(load_problem("two_dof"), design).rolloff == RollOff(200.0, 2)


def test_designs_without_rolloff_are_read_as_none():
    from types import SimpleNamespace

    p = with_realisation(load_problem("two_dof"), rolloff=300.0)
    made = SimpleNamespace(objective={"band": [0.1, 100.0], "sections": 9})
    assert design_realisation(p, made).rolloff is None     # scored by fsf-opt without one
    foreign = SimpleNamespace(objective={})                 # a user's gain: the problem's
    assert design_realisation(p, foreign).rolloff == RollOff(300.0, 1)


def test_certify_and_implement_use_the_recorded_rolloff(rolled_design, tmp_path, capsys):
    assert main(["certify", str(rolled_design), "--loop", "realised", "--out",
                 str(tmp_path / "c")]) == 0
    text = (tmp_path / "c" / "certificate.md").read_text()
    assert "roll-off 200 rad/s, order 2" in text
    assert main(["implement", str(rolled_design), "--rate", "2000", "--method", "zoh",
                 "--no-sweep", "--out", str(tmp_path / "i")]) == 0
    ctrl = json.loads((tmp_path / "i" / "controller.json").read_text())
    assert ctrl["rolloff"] == {"frequency": 200.0, "order": 2}
    for ch in ctrl["channels"]:       # the second-order sections are the state space
        A, B, C, D = (np.array(ch[k], dtype=float) for k in "ABCD")
        assert A.shape[0] >= 2
        w = np.linspace(1.0, 5000.0, 13)
        z = np.exp(1j * w / 2000.0)
        want = np.array([(C @ np.linalg.solve(zi * np.eye(A.shape[0]) - A, B) + D)[0, 0]
                         for zi in z])
        _, got = sig.sosfreqz(np.array(ch["sos"], dtype=float), worN=w / 2000.0)
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-12 * np.abs(want).max())
    code = main(["implement", str(rolled_design), "--rate", "2000", "--method", "gl",
                 "--out", str(tmp_path / "g")])
    err = capsys.readouterr().err
    assert code == 2 and "roll-off" in err and not (tmp_path / "g").exists()


def test_compare_without_rolloff_has_no_price_row():
    p = load_problem("two_dof")
    from fsf_opt.thesis.baseline import transform_baseline

    d = transform_baseline(p).design
    s = compare_realisations(p, d)
    assert s["rolloff_cost"] is None and NO_ROLLOFF not in [r["name"] for r in s["variants"]]


def test_truth_model_keeps_the_designs_realisation():
    """The truth model is the same controller on another structure: band, sections and
    roll-off come from the design's realisation, not from the problem file."""
    from fsf_opt.model.truth import truth_problem

    p = with_realisation(load_problem("abe_beam_realistic"), (1.0, 1e6), 12, "3e5,2")
    truth, labels = truth_problem(p)
    assert truth.structure.n_dof > p.structure.n_dof and labels["y5"] != "y5"
    assert (truth.band, truth.sections, truth.rolloff) == ((1.0, 1e6), 12, RollOff(3e5, 2))


def test_second_order_rolloff_loop_is_certified(tmp_path):
    """Regression: with equal lags (a Jordan block per channel) every eigenvalue of this
    realised loop was 'cannot be told from 0' and the verdict INCONCLUSIVE."""
    out = tmp_path / "d"
    assert main(["design", "abe_beam_realistic", "--method", "transform", "--rolloff",
                 "2e4,2", "--out", str(out), "--quiet"]) == 0
    assert main(["certify", str(out), "--loop", "realised", "--quiet"]) == 0
    cert = json.loads((out / "certificate.json").read_text())
    assert cert["verdict"] == "certified" and cert["certified"] is True
    assert "cannot be told from 0" not in json.dumps(cert)
