"""The persistent J_lqr store (fsf_opt.realised.lqr_store, issue 8): a large plant's CARE
is solved once across runs, and a stored solution is only used when it is plausible and its
name (a digest of plant and weights) matches."""

import json

import pytest

from fsf_opt import load_problem
from fsf_opt.realised import context, evaluate, lqr_store


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("FSF_OPT_CACHE", str(tmp_path))
    monkeypatch.setattr(lqr_store, "STORE_STATES", 0)   # two_dof qualifies
    return tmp_path


def _no_care(*args):
    raise AssertionError("the CARE was solved again")


def test_solved_once_across_problem_objects(store, monkeypatch):
    J, err = evaluate.lqr_value(load_problem("two_dof"))
    files = list(store.glob("lqr-*.json"))
    assert len(files) == 1 and json.loads(files[0].read_text())["J_lqr"] == J
    monkeypatch.setattr(context, "_solve_lqr", _no_care)
    assert evaluate.lqr_value(load_problem("two_dof")) == (J, err)


@pytest.mark.parametrize("edit", [
    lambda d: d.update(J_lqr=-1.0),
    lambda d: d.update(J_lqr_error=-1e-9),
    lambda d: d.update(key="0" * 64),
    lambda d: d.pop("J_lqr"),
    lambda d: d.update(J_lqr="nan"),
])
def test_implausible_entries_are_recomputed(store, edit):
    J, err = evaluate.lqr_value(load_problem("two_dof"))
    path = next(store.glob("lqr-*.json"))
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    assert evaluate.lqr_value(load_problem("two_dof")) == pytest.approx((J, err), rel=1e-12)


def test_malformed_file_is_recomputed(store):
    J, _ = evaluate.lqr_value(load_problem("two_dof"))
    next(store.glob("lqr-*.json")).write_text("{not json")
    assert evaluate.lqr_value(load_problem("two_dof"))[0] == pytest.approx(J, rel=1e-12)


def test_a_changed_weight_has_another_name(store):
    from dataclasses import replace

    p = load_problem("two_dof")
    evaluate.lqr_value(p)
    evaluate.lqr_value(replace(p, R=2 * p.R))
    assert len(list(store.glob("lqr-*.json"))) == 2


@pytest.mark.parametrize("value", ["", "off"])
def test_store_can_be_turned_off(monkeypatch, value):
    monkeypatch.setenv("FSF_OPT_CACHE", value)
    assert lqr_store.store_dir() is None


def test_default_folder(monkeypatch, tmp_path):
    monkeypatch.delenv("FSF_OPT_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert lqr_store.store_dir() == tmp_path / "fsf-opt"
