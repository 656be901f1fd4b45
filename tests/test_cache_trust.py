"""The J_lqr store (fsf_opt.realised.lqr_store) trusts nothing it reads: a stored number is
recomputed from the stored CARE solution by the checks a fresh solve ends with, a planted
or malformed entry is recomputed and rewritten with one warning line, and a store that
cannot be written never costs the result."""

from __future__ import annotations

import io
import json
import os

import numpy as np
import pytest

from fsf_opt import load_problem
from fsf_opt.commands.cli import main
from fsf_opt.realised import evaluate, lqr_modal, lqr_store


@pytest.fixture
def store(tmp_path, monkeypatch):
    folder = tmp_path / "store"
    monkeypatch.setenv("FSF_OPT_CACHE", str(folder))
    monkeypatch.setattr(lqr_store, "STORE_STATES", 0)   # two_dof qualifies
    monkeypatch.setattr(lqr_store, "_warned", set())
    return folder


def _entry(folder):
    (path,) = folder.glob("lqr-*.json")
    return path, json.loads(path.read_text())


def _value():
    return evaluate.lqr_value(load_problem("two_dof"))


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if "warning" in line]


def _design(out, capsys) -> dict:
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    return json.loads((out / "design.json").read_text())["objective"]


def test_a_planted_J_lqr_changes_no_reported_number(store, tmp_path, capsys):
    clean = _design(tmp_path / "clean", capsys)
    path, data = _entry(store)
    assert data["J_lqr"] == clean["J_lqr"] and data["kind"] == "care"
    path.write_text(json.dumps(dict(data, J_lqr=0.9 * data["J_lqr"])))
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(tmp_path / "planted"),
                 "--quiet"]) == 0
    err = capsys.readouterr().err
    assert len(_warnings(err)) == 1 and "J_lqr" in err and "Traceback" not in err
    planted = json.loads((tmp_path / "planted" / "design.json").read_text())["objective"]
    for name in ("J", "J_lqr", "J_lqr_error", "ratio"):
        assert planted[name] == clean[name]
    assert _entry(store)[1]["J_lqr"] == clean["J_lqr"]        # the entry was rewritten


def test_a_planted_solution_does_not_pass_its_check(store, capsys):
    J, err = _value()
    path, data = _entry(store)
    S = np.load(path.with_suffix(".npy"))
    np.save(path.with_suffix(".npy"), 0.9 * S)               # and a J that matches it
    path.write_text(json.dumps(dict(data, J_lqr=0.9 * data["J_lqr"])))
    assert _value() == (J, err)
    assert len(_warnings(capsys.readouterr().err)) == 1
    assert np.array_equal(np.load(path.with_suffix(".npy")), S)


@pytest.mark.parametrize("text", ['"7"', "true", "NaN", "Infinity", "-1.0", "185", "null",
                                  "[185.0]"])
def test_stored_J_lqr_of_the_wrong_type_is_recomputed(store, capsys, text):
    J, err = _value()
    path, data = _entry(store)
    raw = json.dumps(dict(data, J_lqr="@")).replace('"@"', text)
    path.write_text(raw)
    assert _value() == (J, err)
    assert len(_warnings(capsys.readouterr().err)) == 1
    assert _entry(store)[1]["J_lqr"] == J


@pytest.mark.parametrize("content", [
    "[" * 100_000 + "]" * 100_000,          # deeper than the parser (and too large)
    "[" * 30_000 + "]" * 30_000,            # within the size bound, deeper than the parser
    b"\xff\xfe{}",                          # not UTF-8
    "{not json",
], ids=["deep-and-large", "deep", "not-utf8", "not-json"])
def test_unreadable_entries_are_recomputed(store, capsys, content):
    J, err = _value()
    path, _ = _entry(store)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    assert _value() == (J, err)
    err_text = capsys.readouterr().err
    assert len(_warnings(err_text)) == 1 and "Traceback" not in err_text


def test_a_huge_entry_is_not_read(store, capsys):
    J, err = _value()
    path, _ = _entry(store)
    with open(path, "r+b") as fh:                 # sparse: 4 GiB without writing them
        fh.truncate(4 << 30)
    assert _value() == (J, err)
    assert "bytes" in capsys.readouterr().err
    assert path.stat().st_size < lqr_store.MAX_ENTRY_BYTES


def test_a_fifo_or_a_pickled_solution_is_not_read(store, capsys):
    J, err = _value()
    path, _ = _entry(store)
    npy = path.with_suffix(".npy")
    buf = io.BytesIO()
    np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    npy.write_bytes(buf.getvalue())
    assert _value() == (J, err)
    npy.unlink()
    os.mkfifo(npy)                                # would block a plain open()
    assert _value() == (J, err)
    assert len(_warnings(capsys.readouterr().err)) == 1       # once per process


def test_a_modal_bracket_is_stored_and_checked(store, monkeypatch, capsys):
    monkeypatch.setattr(lqr_modal, "MODAL_LQR_STATES", 0)
    J, err = _value()
    path, data = _entry(store)
    assert data["kind"] == "bracket"
    assert _value() == (J, err) and not capsys.readouterr().err
    S = np.load(path.with_suffix(".npy"))
    np.save(path.with_suffix(".npy"), 0.9 * S)
    assert _value() == (J, err)
    assert len(_warnings(capsys.readouterr().err)) == 1


def test_a_wide_bracket_is_not_stored(store, monkeypatch, capsys):
    monkeypatch.setattr(lqr_modal, "MODAL_LQR_STATES", 0)
    monkeypatch.setattr(lqr_modal, "BRACKET_RTOL", 0.0)     # what check() would refuse
    J, err = _value()
    assert err > 0 and not list(store.glob("lqr-*"))
    assert _value() == (J, err) and not capsys.readouterr().err


def test_an_unwritable_store_costs_nothing(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("FSF_OPT_CACHE", str(blocker / "sub"))
    monkeypatch.setattr(lqr_store, "STORE_STATES", 0)
    monkeypatch.setattr(lqr_store, "_warned", set())
    out = tmp_path / "d"
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert (out / "design.json").is_file()
    assert len(_warnings(err)) == 1 and "FSF_OPT_CACHE" in err
    assert _value() == evaluate.lqr_value(load_problem("two_dof"))
    assert not capsys.readouterr().err                        # warned once per process
