"""A command's folder holds one consistent set (fsf_opt._io.write_set, stale_names): the
files of an earlier run that a new set makes stale go in the same replacement, a failed
replacement restores them, only fsf-opt's own artefact names are ever removed, and the
"wrote" line names every file written and removed."""

from __future__ import annotations

import json
import os

import pytest

from fsf_opt import _io
from fsf_opt._errors import InputError
from fsf_opt._io import ARTEFACTS, stale_names, write_set
from fsf_opt.commands.bench import write_bench
from fsf_opt.commands.cli import main

CERTIFICATE = ARTEFACTS["certify"]
CONTROLLER = ARTEFACTS["implement"]


def _fill(folder, names, text="old"):
    folder.mkdir(parents=True, exist_ok=True)
    for n in names:
        (folder / n).write_text(text)


def test_a_new_design_removes_the_old_certificate_and_controller(tmp_path):
    _fill(tmp_path, ("design.json", *CERTIFICATE, *CONTROLLER, "notes.txt",
                     "certificate.json.orig"))
    files = {"design.json": b"{}"}
    done = write_set(tmp_path, files, stale=stale_names(tmp_path, "design", files))
    assert sorted(os.listdir(tmp_path)) == ["certificate.json.orig", "design.json",
                                            "notes.txt"]
    assert {p.name for p in done.removed} == set(CERTIFICATE + CONTROLLER)
    line = done.wrote_line()
    assert str(tmp_path / "design.json") in line
    assert all(n in line.split("removed stale")[1] for n in CERTIFICATE + CONTROLLER)


def test_a_controller_without_its_plot_removes_the_old_plot(tmp_path):
    _fill(tmp_path, CONTROLLER)
    assert stale_names(tmp_path, "implement", {"controller.h": "", "controller.json": ""}) \
        == ["responses.png"]
    assert stale_names(tmp_path, "implement", dict.fromkeys(CONTROLLER, "")) == []


def test_a_folder_without_an_old_set_removes_nothing(tmp_path):
    files = {"design.json": b"{}"}
    done = write_set(tmp_path / "new", files, stale=stale_names(tmp_path / "new", "design",
                                                                files))
    assert done.removed == [] and "removed" not in done.wrote_line()


def test_only_regular_files_of_known_names_are_removed(tmp_path):
    (tmp_path / "poles.png").mkdir()                      # a folder of that name stays
    (tmp_path / "user.txt").write_text("mine")
    os.symlink(tmp_path / "user.txt", tmp_path / "certificate.md")   # a link stays
    done = write_set(tmp_path, {"design.json": b"{}"},
                     stale=["poles.png", "certificate.md", "user.txt", "../x.png"])
    assert done.removed == []
    assert (tmp_path / "poles.png").is_dir() and (tmp_path / "certificate.md").is_symlink()
    assert (tmp_path / "user.txt").read_text() == "mine"


def test_a_failed_replacement_keeps_the_old_set_with_its_stale_files(tmp_path, monkeypatch):
    _fill(tmp_path, ("design.json", *CERTIFICATE))
    real_unlink = type(tmp_path).unlink

    def failing_unlink(self, missing_ok=False):
        if self.name == "poles.png":
            raise PermissionError(13, "Permission denied")
        return real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(type(tmp_path), "unlink", failing_unlink)
    with pytest.raises(InputError, match="cannot write"):
        write_set(tmp_path, {"design.json": b"new"}, stale=list(CERTIFICATE))
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == sorted(("design.json", *CERTIFICATE))
    assert all((tmp_path / n).read_text() == "old" for n in ("design.json", *CERTIFICATE))


def _bench_files(plots: list[str]) -> dict:
    rows = [{"problem": p, "responses_png": p} for p in plots]
    return {"bench.md": "# b\n", "bench.csv": "a\n", "bench.png": b"png",
            "bench.json": json.dumps({"rows": rows}), **{p: b"png" for p in plots}}


def test_a_new_bench_removes_the_response_plots_of_the_old_one(tmp_path):
    write_bench(tmp_path, _bench_files(["responses_a.png", "responses_b.png"]))
    (tmp_path / "responses_mine.png").write_bytes(b"user")   # not listed by a bench
    done = write_bench(tmp_path, _bench_files(["responses_a.png"]))
    assert [p.name for p in done.removed] == ["responses_b.png"]
    assert sorted(os.listdir(tmp_path)) == ["bench.csv", "bench.json", "bench.md",
                                            "bench.png", "responses_a.png",
                                            "responses_mine.png"]
    line = done.wrote_line()
    assert all(str(tmp_path / n) in line for n in _bench_files(["responses_a.png"]))
    assert "responses_b.png" in line.split("removed stale")[1]


@pytest.mark.parametrize("manifest", ["[" * 50_000, '{"rows": [{"responses_png": "../x.png"}]}',
                                      '{"rows": 3}', "\xff"], ids=["deep", "path", "type",
                                                                   "bytes"])
def test_a_bad_old_manifest_removes_nothing(tmp_path, manifest):
    _fill(tmp_path, ("responses_a.png",))
    (tmp_path / "bench.json").write_text(manifest)
    assert stale_names(tmp_path, "bench", {"bench.json": b""}) == []


def test_an_unknown_command_or_a_too_large_manifest_removes_nothing(tmp_path, monkeypatch):
    write_bench(tmp_path, _bench_files(["responses_a.png"]))
    assert stale_names(tmp_path, "certify", {}) == []
    monkeypatch.setattr(_io, "MAX_MANIFEST_BYTES", 10)
    assert stale_names(tmp_path, "bench", {}) == []


def test_design_into_a_folder_with_an_old_certificate(tmp_path, capsys):
    _fill(tmp_path, CERTIFICATE)
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(tmp_path),
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert sorted(os.listdir(tmp_path)) == ["design.json"]
    wrote = [line for line in out.splitlines() if "wrote" in line]
    assert len(wrote) == 1 and str(tmp_path / "design.json") in wrote[0]
    assert all(n in wrote[0] for n in CERTIFICATE)
