"""The README's examples run as shown (issue 10).

- every ```python block is executed;
- every CLI example (a code block whose first line is ``$ fsf-opt ...``) is run through
  :func:`fsf_opt.commands.cli.main` and its stdout compared, line by line, with the lines
  the README shows.  In a shown line ``...`` stands for any text; a line that is only
  ``...`` stands for any number of lines.  Timing lines such as ``(0.29 s)`` are left out
  of the comparison on both sides.  ``/tmp/`` paths are redirected to a fresh directory.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from fsf_opt.commands.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"
_BLOCK = re.compile(r"^```([\w-]*)[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)
_TIMING = re.compile(r"^\s*\(\d+(?:\.\d+)?\s*s\)\s*$")
ELIDE = "..."


def blocks(text: str) -> list[tuple[str, str]]:
    """``(info string, body)`` of every fenced code block."""
    return [(m.group(1), m.group(2)) for m in _BLOCK.finditer(text)]


def cli_examples(text: str) -> list[tuple[str, list[str]]]:
    """``(command line, shown output lines)`` of every ``$ fsf-opt`` block."""
    out = []
    for _info, body in blocks(text):
        lines = body.splitlines()
        if lines and lines[0].startswith("$ fsf-opt "):
            out.append((lines[0][2:], lines[1:]))
    return out


def line_pattern(shown: str) -> str:
    """Regex for one shown line: literal text, ``...`` = any text within the line."""
    return ".*".join(re.escape(part) for part in shown.rstrip().split(ELIDE))


def matches(shown: list[str], actual: list[str]) -> bool:
    """Whether the shown lines (with elisions) describe the actual lines exactly."""
    shown = [s for s in shown if not _TIMING.match(s)]
    actual = [a.rstrip() for a in actual if not _TIMING.match(a)]
    pattern = "".join(r"(?:[^\n]*\n)*?" if s.strip() == ELIDE else line_pattern(s) + r"\n"
                      for s in shown)
    return re.fullmatch(pattern, "".join(a + "\n" for a in actual)) is not None


def run_cli(command: str, capsys) -> tuple[list[str], int]:
    """Run ``fsf-opt A && fsf-opt B | tail -N`` in-process; stdout lines and last status."""
    chain, *filters = [part.strip() for part in command.split(" | ")]
    lines: list[str] = []
    rc = 0
    for cmd in chain.split(" && "):
        argv = shlex.split(cmd)
        assert argv[0] == "fsf-opt", cmd
        capsys.readouterr()
        rc = main(argv[1:])
        lines += capsys.readouterr().out.splitlines()
        if rc != 0:
            break
    for f in filters:
        tool, count = shlex.split(f)[0], int(shlex.split(f)[1].lstrip("-"))
        assert tool in ("tail", "head"), f"unsupported filter {f!r}"
        lines = lines[-count:] if tool == "tail" else lines[:count]
    return lines, rc


def _cases():
    return [pytest.param(cmd, shown, id=cmd[len("fsf-opt "):][:60])
            for cmd, shown in cli_examples(README.read_text())]


# ------------------------------------------------------------------ the matcher itself
def test_matcher_elides_within_and_across_lines():
    actual = ["a 1.5 b", "x", "y", "(0.29 s)", "end"]
    assert matches(["a ... b", "...", "end"], actual)
    assert matches(["a 1.5 b", "x", "y", "(0.11 s)", "end"], actual)
    assert not matches(["a 1.6 b", "...", "end"], actual)
    assert not matches(["a 1.5 b", "x"], actual)          # no silent truncation
    assert not matches(["a 1.5 b", "...", "y"], actual)


def test_readme_has_the_examples():
    cmds = [c for c, _ in cli_examples(README.read_text())]
    assert any(c.startswith("fsf-opt reproduce") for c in cmds)
    assert any(c.startswith("fsf-opt design two_dof") for c in cmds)
    assert any("certify" in c for c in cmds)
    assert sum(info == "python" for info, _ in blocks(README.read_text())) >= 1


# ------------------------------------------------------------------ the README itself
@pytest.mark.parametrize(("command", "shown"), _cases())
def test_cli_example_matches_real_output(command, shown, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    tmp = f"{tmp_path}/"
    command = command.replace("/tmp/", tmp)
    shown = [s.replace("/tmp/", tmp) for s in shown]
    actual, _rc = run_cli(command, capsys)
    assert matches(shown, actual), (
        "README example does not match the output of `" + command + "`\n--- README\n"
        + "\n".join(shown) + "\n--- actual\n" + "\n".join(actual))


def test_python_api_block_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = [body for info, body in blocks(README.read_text()) if info == "python"]
    for body in code:
        exec(compile(body, str(README), "exec"), {"__name__": "readme"})  # noqa: S102
    out = capsys.readouterr().out.splitlines()
    # the block's comments promise these verdicts
    assert [line for line in out if line in ("certified", "unstable", "inconclusive")] == [
        "certified"] * 3
