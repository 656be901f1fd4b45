"""The CLI's start and its last line of defence.

- ``--help``, ``--version`` and ``problems`` import no numerical library (measured as the
  modules a fresh interpreter loads, never as a time), nor does the path from a
  malformed problem file to its one-line error import a solver;
- argument errors are one line naming the option, with the usage only under ``--help``;
- an exception no command turned into a message is one line: exit 2 when it came from
  reading the user's input, 1 (with a hint to report it) otherwise; ``--debug`` prints
  the traceback;
- ASCII-only streams print a non-ASCII path escaped, without a traceback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import fsf_opt.commands.cli as cli
from fsf_opt.commands.cli import main

ROOT = Path(__file__).resolve().parents[1]
#: Libraries that only a command's own work may import.
HEAVY = ("numpy", "scipy", "casadi", "cvxpy", "dask", "distributed", "matplotlib", "control",
         "clarabel", "threadpoolctl")
#: Libraries that even a malformed problem file must not wait for.
SOLVERS = ("casadi", "cvxpy", "dask", "distributed", "matplotlib", "control", "clarabel",
           "scipy.signal", "scipy.optimize")


def _env(**extra: str) -> dict[str, str]:
    path = str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")
    return dict(os.environ, PYTHONPATH=path, **extra)


def _imported(*argv: str) -> tuple[set[str], subprocess.CompletedProcess]:
    """The modules ``python -m fsf_opt ARGV`` imports (``-X importtime``), and the run."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "fsf_opt", *argv],
                          env=_env(), capture_output=True, text=True, timeout=60)
    names = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()
             if line.startswith("import time:")}
    assert "fsf_opt.commands.cli" in names, proc.stderr[-2000:]  # the log is complete
    return names, proc


def _loaded(names: set[str], libraries) -> list[str]:
    return sorted(n for n in names for lib in libraries if n == lib or n.startswith(lib + "."))


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["problems"], ["design", "--help"],
                                  ["implement", "--help"]])
def test_the_quick_commands_import_no_numerical_library(argv):
    names, proc = _imported(*argv)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert _loaded(names, HEAVY) == []


def test_building_the_parser_imports_no_numerical_library():
    code = ("import sys, json; from fsf_opt.commands.cli import build_parser; build_parser(); "
            "print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                         text=True, timeout=60, check=True).stdout
    assert _loaded(set(json.loads(out)), HEAVY) == []


@pytest.mark.parametrize("text", ["title = 3\n[structure\n",
                                  'title = "t"\n[structure]\nkind = "truss"\n'])
def test_a_malformed_problem_file_is_rejected_before_any_solver_is_imported(tmp_path, text):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    names, proc = _imported("design", str(bad), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("import time:")]
    assert len(lines) == 1 and lines[0].startswith("fsf-opt: error: bad.toml"), lines
    assert _loaded(names, SOLVERS) == []
    assert not (tmp_path / "o").exists()


def test_problems_lists_the_titles(capsys):
    from problems import shipped_problems

    assert main(["problems"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == list(shipped_problems())
    two_dof = next(line for line in out if line.startswith("two_dof "))
    assert two_dof.split(None, 1)[1] == "2-DOF spring-mass system, undamped (thesis Example 1)"


def test_problems_reports_a_broken_shipped_file(tmp_path, monkeypatch, capsys):
    import problems

    files = {"broken": tmp_path / "broken.toml", "numeric_title": tmp_path / "n.toml",
             "untitled": tmp_path / "untitled.toml"}
    files["broken"].write_text("title = \n")
    files["numeric_title"].write_text("title = 3\n")
    files["untitled"].write_text("[structure]\n")
    monkeypatch.setattr(problems, "shipped_problems", lambda: files)
    assert main(["problems"]) == 0
    out = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines())
    assert out["broken"].startswith("(cannot be read: broken.toml: malformed TOML")
    assert out["numeric_title"] == "(cannot be read: n.toml: `title` must be a string; got 3)"
    assert out["untitled"] == "untitled"


def test_the_parser_lists_the_same_discretisations_as_the_discretiser():
    from fsf_opt.commands.implement import METHODS
    from fsf_opt.realised import discrete

    assert METHODS == discrete.METHODS


# ------------------------------------------------------------------ argument errors
@pytest.mark.parametrize("argv, prog, needle", [
    (["design", "two_dof", "--sections", "abc"], "fsf-opt design",
     "argument --sections: invalid int value: 'abc'"),
    (["design", "two_dof", "--band", "-1,100"], "fsf-opt design",
     "argument --band: expected one argument; a value that begins with '-' is written "
     "--band=VALUE"),
    (["design", "two_dof", "--robust", "abc"], "fsf-opt design",
     "argument --robust: PCT must be a number; got 'abc'"),
    (["implement", "d", "--rate", "abc"], "fsf-opt implement",
     "argument --rate: invalid float value: 'abc'"),
    (["implement", "d", "--rate", "10", "--delay", "3"], "fsf-opt implement",
     "unrecognized arguments: 3"),
    (["certify", "d", "--samples", "x"], "fsf-opt certify",
     "argument --samples: invalid int value: 'x'"),
    (["design"], "fsf-opt design", "the following arguments are required: problem"),
    (["bogus"], "fsf-opt", "argument COMMAND: invalid choice: 'bogus'"),
    (["--bogus"], "fsf-opt", "unrecognized arguments: --bogus"),
])
def test_an_argument_error_is_one_line(argv, prog, needle, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err
    assert err.startswith(f"{prog}: error: {needle}") and err.count("\n") == 1, err
    assert err.endswith(f" (see {prog} --help)\n") and "usage" not in err, err


def test_help_shows_the_usage_and_the_debug_option(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: fsf-opt") and "--debug" in out
    assert main(["design", "--help"]) == 0
    assert "--debug" in capsys.readouterr().out


# ------------------------------------------------------------------ the generic guard
def _raising(exc: BaseException):
    def command(*args, **kwargs):
        raise exc
    return command


@pytest.mark.parametrize("where", [[], ["--debug"]])
def test_an_internal_failure_is_one_line_with_status_1(where, monkeypatch, capsys):
    monkeypatch.setattr(cli, "_cmd_problems", _raising(ZeroDivisionError("float division")))
    assert main([*where, "problems"]) == 1
    err = capsys.readouterr().err
    last = "fsf-opt: error: ZeroDivisionError: float division (internal error; rerun with " \
           "--debug for the traceback and report it)\n"
    if where:  # the traceback first, then the same line
        assert err.startswith("Traceback") and err.endswith(last) and "in command" in err
    else:
        assert err == last


def test_debug_after_the_command_prints_the_traceback_of_a_known_error(capsys, tmp_path):
    assert main(["design", str(tmp_path / "missing.toml"), "--debug", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback") and "ProblemFileError" in err
    assert err.splitlines()[-1].startswith("fsf-opt: error: problem file")


def test_an_unexpected_error_while_reading_the_problem_is_bad_input(monkeypatch, capsys,
                                                                    tmp_path):
    import fsf_opt.model.problem as problem

    monkeypatch.setattr(problem, "problem_from_dict",
                        _raising(OverflowError("int too large to convert to float")))
    out = tmp_path / "o"
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(out), "--quiet"]) == 2
    assert capsys.readouterr().err == ("fsf-opt: error: cannot read 'two_dof': OverflowError: "
                                       "int too large to convert to float\n")
    assert not out.exists()


def test_the_same_error_in_a_computation_is_internal(monkeypatch, capsys, tmp_path):
    import fsf_opt.commands.design as design

    monkeypatch.setattr(design, "make_design", _raising(ValueError("bad shape")))
    out = tmp_path / "o"
    assert main(["design", "two_dof", "--method", "lqr", "--out", str(out), "--quiet"]) == 1
    assert capsys.readouterr().err.startswith("fsf-opt: error: ValueError: bad shape (internal")
    assert not out.exists()


def test_out_of_memory_is_bad_input(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_cmd_problems", _raising(MemoryError()))
    assert main(["problems"]) == 2
    assert capsys.readouterr().err == ("fsf-opt: error: out of memory (MemoryError): the input "
                                       "is too large for this machine\n")


def test_a_design_file_of_the_wrong_shape_is_one_line(tmp_path, capsys):
    design = {"problem": "two_dof", "method": "lqr", "gain": [[1.0]], "objective": [1],
              "channels": [{"dof": "w1", "order": "0"}]}
    path = tmp_path / "design.json"
    path.write_text(json.dumps(design))
    assert main(["certify", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("fsf-opt: error:") and ("design.json" in err or "objective" in err)
    assert not (tmp_path / "o").exists()


def test_a_design_file_nested_too_deep_is_one_line(tmp_path, capsys):
    path = tmp_path / "design.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    assert main(["certify", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "design.json" in err, err
    assert not (tmp_path / "o").exists()


def test_a_huge_integer_in_a_problem_file_is_one_line(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_text('[structure]\nkind = "matrices"\nM = [[1.0]]\nD = [[1.0]]\n'
                    f"K = [[1{'0' * 400}]]\n")
    assert main(["design", str(path), "--method", "lqr", "--out", str(tmp_path / "o"),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "big.toml" in err, err
    assert not (tmp_path / "o").exists()


def test_a_long_message_stays_one_short_line(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_cmd_problems", _raising(RuntimeError("x\n" * 1000)))
    assert main(["problems"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < 400


# ------------------------------------------------------------------ ASCII-only streams
def test_an_ascii_only_terminal_prints_a_non_ascii_path_escaped(tmp_path):
    missing = tmp_path / "\u00fc" / "missing.toml"
    proc = subprocess.run([sys.executable, "-m", "fsf_opt", "design", str(missing), "--out",
                           str(tmp_path / "o")], env=_env(PYTHONIOENCODING="ascii", LC_ALL="C"),
                          capture_output=True, text=True, encoding="ascii", timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "\\xfc" in proc.stderr and proc.stderr.startswith("fsf-opt: error: problem file")
