"""Bad design files and options: one line naming the file and the field, exit 2, nothing
written (``fsf-opt implement`` and ``certify``; both read the design the same way)."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import pytest

import fsf_opt._json_input as json_input
from fsf_opt._json_input import MAX_JSON_DEPTH, json_depth, read_json_file
from fsf_opt.commands.cli import main
from fsf_opt.fractional.design import Design

GOOD = {"problem": "two_dof", "method": "nlp", "base_order": "1/2",
        "channels": [{"dof": "w1", "order": o} for o in ("0", "1/2", "1", "3/2")],
        "gain": [[-0.0809651115716679, 0.014406826778087408, 0.157952819626063,
                  -0.017403635336990245], [0.0, 0.0, 0.0, 0.0]],
        "objective": {"J": 185.1, "band": [0.1, 100.0], "sections": 9},
        "solver": {"status": "ok"}, "info": {}}


def _with(**changes) -> dict:
    d = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        head, _, tail = key.partition("__")
        if tail:
            d[head][tail] = value
        else:
            d[head] = value
    return d


def _refused(capsys, folder: Path, argv: list[str], *needles: str) -> str:
    before = sorted(p.name for p in folder.iterdir())
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("fsf-opt: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    assert sorted(p.name for p in folder.iterdir()) == before  # nothing written
    return err


def _implement(folder: Path) -> list[str]:
    return ["implement", str(folder), "--rate", "1000", "--no-sweep"]


def _write(tmp_path: Path, content: str | dict) -> Path:
    text = content if isinstance(content, str) else json.dumps(content)
    (tmp_path / "design.json").write_text(text)
    return tmp_path


@pytest.mark.parametrize("key", ["objective", "info", "solver"])
@pytest.mark.parametrize("value, shown", [([1, 2], "[1, 2]"), ("abc", "'abc'")])
def test_sections_must_be_objects(key, value, shown, tmp_path, capsys):
    folder = _write(tmp_path, _with(**{key: value}))
    _refused(capsys, folder, _implement(folder), f"{folder / 'design.json'}: `{key}` must be "
             f"a JSON object", shown)


@pytest.mark.parametrize("key, value, needle", [
    ("objective__band", "abc", "`objective.band` must be [low, high]"),
    ("objective__band", [100.0, 0.1], "`objective.band`"),
    ("objective__band", [0.1, 100.0, 1e3], "`objective.band`"),
    ("objective__band", [True, 100.0], "`objective.band`"),
    ("objective__band", [1e200, 1e300], "`objective.band` = [1e+200, 1e+300] rad/s must lie "
                                        "within"),
    ("objective__band", [1e-4, 1e9], "`objective.band`"),  # 13 decades
    ("objective__sections", "x", "`objective.sections`"),
    ("objective__sections", 0, "`objective.sections`"),
    ("objective__rolloff", "bad", "`objective.rolloff`"),
    ("objective__rolloff", -5, "`objective.rolloff`"),
    ("channels", [{"dof": 7, "order": "1/2"}], "`channels[0].dof`"),
    ("problem", {"name": "two_dof"}, "`problem` must be a string"),
    ("problem", "", "`problem` must be a shipped problem name or the path"),
    ("problem", "two\x00dof", "no control character"),
    ("problem", "x" * 5000, "1 to 4096 characters"),
])
def test_stored_realisation_is_named_as_the_design_field(key, value, needle, tmp_path,
                                                         capsys):
    folder = _write(tmp_path, _with(**{key: value}))
    err = _refused(capsys, folder, _implement(folder), str(folder / "design.json"), needle)
    assert "--rolloff" not in err and "`gain`" not in err and "`band`" not in err


def test_a_channel_listed_twice_is_refused(tmp_path, capsys):
    # the channels of a design are then bounded by its model (DOFs x orders on the grid)
    folder = _write(tmp_path, _with(channels=[{"dof": "w1", "order": "1/2"}] * 3,
                                    gain=[[0.1] * 3, [0.0] * 3]))
    _refused(capsys, folder, _implement(folder), "`channels[1]` repeats `channels[0]` "
             "(D^1/2 w1)")


def test_certify_reads_the_design_the_same_way(tmp_path, capsys):
    folder = _write(tmp_path, _with(objective__rolloff="bad"))
    _refused(capsys, folder, ["certify", str(folder), "--quiet"], "`objective.rolloff`")


@pytest.mark.parametrize("text, needle", [
    ("[" * 100_000 + "]" * 100_000, "nested 100000 deep"),
    (json.dumps(GOOD)[:-1] + ', "x": ' + "[" * 100_000 + "]" * 100_000 + "}",
     "nested 100001 deep"),
    (json.dumps(GOOD).replace("0.157952819626063", "1" + "0" * 400), "`gain` entries must be "
     "finite"),
    (json.dumps(GOOD).replace("0.157952819626063", "1" + "0" * 5000), "`gain` entries must be "
     "finite"),
    ("{not json", "malformed JSON"),
], ids=["deep-array", "deep-under-a-key", "int-400-digits", "int-5000-digits", "malformed"])
def test_hostile_json(text, needle, tmp_path, capsys):
    folder = _write(tmp_path, text)
    _refused(capsys, folder, _implement(folder), str(folder / "design.json"), needle)


def test_non_utf8_file(tmp_path, capsys):
    (tmp_path / "design.json").write_bytes(b'{"problem": "\xff"}')
    _refused(capsys, tmp_path, _implement(tmp_path), "malformed JSON", "not UTF-8")


def test_depth_limit_is_exact(tmp_path):
    def nested(depth: int) -> dict:  # GOOD is depth 3 at "gain"; "info" adds the rest
        inner: object = 1
        for _ in range(depth - 1):
            inner = [inner]
        return _with(info={"x": inner})

    _write(tmp_path, nested(MAX_JSON_DEPTH - 1))
    assert json_depth((tmp_path / "design.json").read_text()) == MAX_JSON_DEPTH
    assert Design.read(tmp_path).info["x"]
    _write(tmp_path, nested(MAX_JSON_DEPTH))
    with pytest.raises(ValueError, match=f"nested {MAX_JSON_DEPTH + 1} deep"):
        Design.read(tmp_path)


def test_depth_ignores_brackets_in_strings():
    assert json_depth('{"a": "[[[{{{", "b": "\\"[[", "c": [[]]}') == 3
    assert json_depth("3") == 0 and json_depth("") == 0


def test_size_limit(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(json_input, "MAX_JSON_BYTES", 2048)
    folder = _write(tmp_path, _with(info={"pad": "x" * 4096}))
    _refused(capsys, folder, _implement(folder), "has more than 2048 bytes")


def test_special_files_are_refused_without_blocking(tmp_path, capsys):
    _refused(capsys, tmp_path, _implement(Path("/dev/zero")), "/dev/zero",
             "not a regular file")
    fifo = tmp_path / "design.json"
    os.mkfifo(fifo)
    result: list = []
    reader = threading.Thread(target=lambda: result.append(main(_implement(fifo))),
                              daemon=True)
    reader.start()
    reader.join(20)
    if reader.is_alive():  # release a reader that blocked on the FIFO, then fail
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail("reading a FIFO as design.json blocked")
    err = capsys.readouterr().err
    assert result == [2] and "not a regular file" in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design.json"]


def test_missing_and_directory(tmp_path, capsys):
    _refused(capsys, tmp_path, _implement(tmp_path), "design.json: the design file does "
             "not exist")
    (tmp_path / "design.json").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        read_json_file(tmp_path / "design.json", "design file")


@pytest.mark.parametrize("command", ["implement", "certify"])
def test_a_rate_too_low_for_the_problem_names_the_option(command, tmp_path, capsys):
    folder = _write(tmp_path, GOOD)
    argv = (["implement", str(folder), "--no-sweep"] if command == "implement"
            else ["certify", str(folder), "--loop", "sampled", "--quiet"])
    err = _refused(capsys, folder, [*argv, "--rate", "1e-300"], "`--rate` 1e-300 Hz is too "
                   "low", "`--rate` 1e-10 or more")
    assert "`A`" not in err


def test_a_good_design_still_reads(tmp_path):
    d = Design.read(_write(tmp_path, _with(objective__rolloff={"frequency": 50.0, "order": 2})))
    assert d.objective["band"] == [0.1, 100.0] and d.solver == {"status": "ok"}
