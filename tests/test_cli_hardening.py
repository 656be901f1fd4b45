"""Issue 10, input and failure paths: one-line messages, exit 2, nothing written.

Every bad input below must give exit status 2 and a single line on stderr that
names the field or option as the user wrote it, with no traceback, and leave the
output directory untouched.  Output locations are checked before any computation
(the compute step is replaced by a function that fails the test if it runs).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fsf_opt._io import check_output_dir, write_artefacts
from fsf_opt.commands.cli import main
from problems import shipped_problems

ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith("fsf-opt: error:"), err
    for n in needles:
        assert n in err, (n, err)
    return err


def _variant(tmp_path: Path, name: str, old: str, new: str, fname: str = "p.toml") -> str:
    text = shipped_problems()[name].read_text()
    assert re.search(old, text, flags=re.M), old
    path = tmp_path / fname
    path.write_text(re.sub(old, new, text, count=1, flags=re.M))
    return str(path)


def _never(*args, **kwargs):
    raise AssertionError("the computation started before the output was checked")


@pytest.fixture(scope="module")
def design_dir(tmp_path_factory) -> Path:
    """A two_dof lqr design with its certificate report."""
    out = tmp_path_factory.mktemp("design")
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(out), "--quiet"]) == 0
    assert main(["certify", str(out), "--quiet"]) == 0
    return out


def _bad_outputs(tmp_path: Path) -> dict[str, str]:
    afile = tmp_path / "afile"
    afile.write_text("x")
    loop = tmp_path / "loop"
    os.symlink(loop, loop)
    return {"a file": str(afile), "under a file": str(afile / "sub"),
            "unwritable": "/proc/fsf-opt-out", "long name": str(tmp_path / ("n" * 300)),
            "symlink loop": str(loop / "sub")}


# ------------------------------------------------------------------ output directories
@pytest.mark.parametrize("command", ["design", "certify", "figure2", "bench", "scale"])
def test_bad_output_directory_is_refused_before_computing(command, tmp_path, capsys,
                                                          monkeypatch, design_dir):
    import fsf_opt.commands.bench
    import fsf_opt.commands.design
    import fsf_opt.commands.scale
    import fsf_opt.thesis.figure2
    import verification.design

    for mod, attr in ((fsf_opt.commands.design, "make_design"),
                      (verification.design, "certify_design"),
                      (fsf_opt.thesis.figure2, "plot_figure2"),
                      (fsf_opt.commands.bench, "run_rows"),
                      (fsf_opt.commands.scale, "scale_point")):
        monkeypatch.setattr(mod, attr, _never)
    argv = {"design": ["design", "two_dof", "--method", "lqr"],
            "certify": ["certify", str(design_dir / "design.json")],
            "figure2": ["figure2"], "bench": ["bench", "two_dof"],
            "scale": ["bench", "--scale", "pad_chain", "--sizes", "3"]}[command]
    for what, out in _bad_outputs(tmp_path).items():
        assert main([*argv, "--out", out, "--quiet"]) == 2, what
        _one_line_error(capsys, "`--out`")


def test_check_output_dir_messages(tmp_path):
    from fsf_opt._errors import InputError

    bad = _bad_outputs(tmp_path)
    for what, needle in (("a file", "is a file"), ("under a file", "as a parent"),
                         ("unwritable", "cannot write"), ("long name", "300 characters"),
                         ("symlink loop", "symlink loop")):
        with pytest.raises(InputError, match=needle):
            check_output_dir(bad[what])
    assert check_output_dir(tmp_path / "new" / "dir") == tmp_path / "new" / "dir"
    assert not (tmp_path / "new").exists()  # checking writes nothing


# ------------------------------------------------------------------ artefact sets, umask
def test_artefact_set_is_replaced_together(tmp_path, monkeypatch):
    write_artefacts(tmp_path, {"a.txt": "old a", "b.txt": "old b"})
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2 and str(dst).endswith("b.txt"):
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(Exception, match="No space left"):
        write_artefacts(tmp_path, {"a.txt": "new a", "b.txt": "new b", "c.txt": "new c"})
    monkeypatch.undo()
    assert (tmp_path / "a.txt").read_text() == "old a"
    assert (tmp_path / "b.txt").read_text() == "old b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_files_respect_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        paths = write_artefacts(tmp_path / "o", {"x.json": "{}"})
    finally:
        os.umask(old)
    assert paths["x.json"].stat().st_mode & 0o777 == 0o640
    os.umask(0o022)
    try:
        assert main(["figure2", "--out", str(tmp_path / "f"), "--quiet"]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "f" / "figure2.png").stat().st_mode & 0o777 == 0o644


def test_huge_gain_is_refused_and_the_old_report_stays(design_dir, tmp_path, capsys):
    before = {f: (design_dir / f).read_bytes()
              for f in ("certificate.json", "certificate.md", "poles.png")}
    d = json.loads((design_dir / "design.json").read_text())
    d["gain"][0][0] = 1e300
    bad = tmp_path / "design.json"
    bad.write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["certify", str(bad), "--out", str(design_dir), "--quiet"]) == 2
    _one_line_error(capsys, "`gain`", "1e+12")
    assert {f: (design_dir / f).read_bytes() for f in before} == before


# ------------------------------------------------------------------ problem files
@pytest.mark.parametrize("name, old, new, needle", [
    ("two_dof", r"^sections = 9", "sections = 100000", "`realisation.sections`"),
    ("cantilever_beam", r'^actuators = \["y\{mid\}"\]', 'actuators = ["y{middle}"]',
     "{middle}"),
    ("cantilever_beam", r'^actuators = \["y\{mid\}"\]', "actuators = []",
     "`structure.actuators`"),
    ("abe_beam", r"^E = 10.8e6", "E = 0", "`structure.E`"),
    ("abe_beam", r"^length = 70.75", "length = -1", "`structure.length`"),
    ("abe_beam", r"^elements = 10", "elements = 0", "`structure.elements`"),
    ("abe_beam", r'^actuators = \["y5"\]', 'actuators = ["y99"]', "`structure.actuators`"),
    ("two_dof", r"^n = 2", "n = 1", "`sensors.orders`"),
    ("two_dof", r"^n = 2", "n = 1000", "`fractional.n`"),
    ("two_dof", r"^retained_modes = 2", "retained_modes = 50", "`baseline.retained_modes`"),
    ("pad_chain", r"^masses = 0.5", "masses = [0.5, 0.5]", "`structure.masses`"),
    ("two_dof_viscoelastic", r'^b = "1/2"', 'b = "1/3"', "`structure.b`"),
    ("two_dof", r'^orders = \["3/2", "1", "1/2", "0"\]', 'orders = ["4/3", "1", "1/2", "0"]',
     "`baseline.orders`"),
    ("two_dof", r'^candidates = \["w1", "w2"\]', 'candidates = ["w1", "w1"]',
     "`sensors.candidates`"),
])
def test_bad_problem_fields_are_named(name, old, new, needle, tmp_path, capsys):
    path = _variant(tmp_path, name, old, new)
    assert main(["design", path, "--method", "lqr", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()


def test_problem_paths(tmp_path, capsys, monkeypatch):
    assert main(["design", str(tmp_path), "--method", "lqr"]) == 2
    _one_line_error(capsys, "is a directory")
    assert main(["design", "/dev/null", "--method", "lqr"]) == 2
    _one_line_error(capsys, "not a regular file")
    path = Path(_variant(tmp_path, "two_dof", r"^R = 100.0", "R = 100.0", "perm.toml"))
    real = Path.read_bytes

    def denied(self):
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    assert main(["design", str(path), "--method", "lqr"]) == 2
    _one_line_error(capsys, "Permission denied", "perm.toml")


def test_toml_with_a_byte_order_mark_is_read(tmp_path):
    from fsf_opt.model.problem import load_problem

    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + shipped_problems()["two_dof"].read_bytes())
    assert load_problem(str(path)).n == 2


# ------------------------------------------------------------------ design files
@pytest.mark.parametrize("change, needle", [
    ({"base_order": "1/3"}, "`base_order` 1/3 is not the base order 1/2"),
    ({"base_order": "1/3", "channels": [{"dof": "w1", "order": "1/2"},
                                        {"dof": "w1", "order": "1"}]},
     "`channels[0].order` 1/2 is off the base grid {0, 1/3, ..., 2 - 1/3} of `base_order` 1/3"),
    ({"base_order": "1/4"}, "`base_order` 1/4 is not the base order 1/2"),
    ({"channels": [{"dof": "w1", "order": "1/3"}, {"dof": "w1", "order": "1"}]},
     "`channels[0].order` 1/3"),
])
def test_inconsistent_design_orders(change, needle, design_dir, tmp_path, capsys):
    d = dict(json.loads((design_dir / "design.json").read_text()), **change)
    if "channels" in change:
        d["gain"] = [[0.1, 0.1], [0.0, 0.0]]
    (tmp_path / "design.json").write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["certify", str(tmp_path), "--quiet"]) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "certificate.json").exists()


# ------------------------------------------------------------------ options
@pytest.mark.parametrize("argv, needle", [
    (["certify", "DESIGN", "--robust", "5", "--seed", "-1"], "`--seed`"),
    (["certify", "DESIGN", "--robust", "5", "--samples", "100000000"], "[1, 100000]"),
    (["certify", "DESIGN", "--robust", "150"], "`--robust`"),
    (["design", "two_dof", "--min-margin", "-1"], "`--min-margin`"),
    (["design", "two_dof", "--min-margin", "nan"], "`--min-margin`"),
    (["design", "two_dof", "--budget", "0"], "`--budget`"),
    (["design", "two_dof", "--scheduler", "bogus"], "`--scheduler`"),
    (["bench", "--scale", "--sizes", "100000"], "`--sizes` 100000"),
    (["bench", "--scale", "--sizes", "-3"], "`--sizes` -3"),
    (["bench", "--scale", "--sizes", ""], "`--sizes`"),
    (["bench", "--scheduler", "tcp://127.0.0.1:9"], "Dask scheduler"),
])
def test_bad_options(argv, needle, design_dir, tmp_path, capsys, monkeypatch):
    import fsf_opt.commands.bench
    import fsf_opt.commands.scale
    import verification.design

    monkeypatch.setattr(fsf_opt.commands.bench, "run_rows", _never)
    monkeypatch.setattr(fsf_opt.commands.scale, "scale_point", _never)
    monkeypatch.setattr(verification.design, "certify_design", _never)
    argv = [str(design_dir) if a == "DESIGN" else a for a in argv]
    out = tmp_path / "o"
    assert main([*argv, "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys, needle)
    assert not out.exists()


def test_quiet_on_every_command(design_dir, tmp_path, capsys):
    for argv in (["problems"], ["figure2", "--out", str(tmp_path)],
                 ["certify", str(design_dir), "--out", str(tmp_path)]):
        capsys.readouterr()
        assert main([*argv, "--quiet"]) == 0
        assert capsys.readouterr().err == ""
    assert build_help_lists_quiet()


def build_help_lists_quiet() -> bool:
    from fsf_opt.commands.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return all("--quiet" in p.format_help() for p in sub.choices.values())


def test_family_default_output_folder_uses_an_underscore(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["design", "pad_chain:3", "--method", "lqr", "--quiet"]) == 0
    assert (tmp_path / "out" / "pad_chain_3-lqr" / "design.json").is_file()
    assert not list((tmp_path / "out").glob("*:*"))


def test_bench_sends_its_sweeps_to_the_scheduler(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")

    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        assert main(["bench", "two_dof", "--scheduler", cluster.scheduler_address,
                     "--out", str(tmp_path), "--quiet"]) == 0
        prefixes = set(cluster.scheduler.task_prefixes)
    assert any("subset_task" in p for p in prefixes), prefixes
    assert (tmp_path / "bench.json").is_file()


# ------------------------------------------------------------------ SIGINT
def test_first_sigint_stops_design_and_keeps_the_old_result(tmp_path):
    old = tmp_path / "design.json"
    old.write_text('{"earlier": "result"}\n')
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "fsf_opt", "design", "abe_beam", "--method",
                             "nlp", "--out", str(tmp_path)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # import, calibration, then inside the NLP
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    try:  # a stop takes ~1 s unloaded; the bound only catches a hang
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("fsf-opt: interr")
    assert old.read_text() == '{"earlier": "result"}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["design.json"]
