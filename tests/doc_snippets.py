"""Snippets of the Markdown documentation, for the tests that keep it true.

Used by ``tests/test_readme.py`` (the README) and ``tests/test_docs.py`` (``docs/*.md``):

- :func:`blocks` -- the fenced code blocks of a page;
- :func:`cli_examples` -- the ``$ fsf-opt ...`` examples and the output lines they show;
- :func:`matches` / :func:`run_cli` -- run an example in-process and compare its stdout
  with the shown lines (``...`` = any text within a line; a line of only ``...`` = any
  number of lines; timing lines such as ``(0.29 s)`` are left out on both sides);
- :func:`command_lines` -- every ``fsf-opt`` / ``python -m fsf_opt`` invocation written on
  a page, in code spans or code blocks, for the parser checks;
- :func:`options` -- every ``--option`` named in a text.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from fsf_opt.commands.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))

_BLOCK = re.compile(r"^```([\w-]*)[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)
_SPAN = re.compile(r"`([^`]+)`")
_TIMING = re.compile(r"^\s*\(\d+(?:\.\d+)?\s*s\)\s*$")
_OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")
_PROGRAMS = ("fsf-opt ", "python -m fsf_opt ")
ELIDE = "..."


def blocks(text: str) -> list[tuple[str, str]]:
    """``(info string, body)`` of every fenced code block."""
    return [(m.group(1), m.group(2)) for m in _BLOCK.finditer(text)]


def prose(text: str) -> str:
    """``text`` without its fenced code blocks."""
    return _BLOCK.sub("", text)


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


def example_cases(path: Path, pytest) -> list:
    """``pytest.param(command, shown)`` of every ``$ fsf-opt`` example of ``path``."""
    return [pytest.param(cmd, shown, id=f"{path.name}:{cmd[len('fsf-opt '):][:50]}")
            for cmd, shown in cli_examples(path.read_text())]


def check_example(command: str, shown: list[str], tmp_path: Path, capsys, where: str) -> None:
    """Run one example with ``/tmp/`` redirected to ``tmp_path``; assert the shown lines."""
    tmp = f"{tmp_path}/"
    command = command.replace("/tmp/", tmp)
    shown = [s.replace("/tmp/", tmp) for s in shown]
    actual, _rc = run_cli(command, capsys)
    assert matches(shown, actual), (
        f"{where}: the example does not match the output of `{command}`\n--- shown\n"
        + "\n".join(shown) + "\n--- actual\n" + "\n".join(actual))


def _snippets(text: str) -> list[str]:
    """Code spans of the prose and lines of the code blocks that are not synopses."""
    spans = [" ".join(m.group(1).split()) for m in _SPAN.finditer(prose(text))]
    lines = [line.strip().removeprefix("$ ") for info, body in blocks(text) if info != "text"
             for line in body.splitlines()]
    return spans + lines


def command_lines(text: str) -> list[str]:
    """Every ``fsf-opt ...`` or ``python -m fsf_opt ...`` invocation on a page (pieces of
    ``&&`` chains and ``|`` pipes; the program name normalised to ``fsf-opt``)."""
    out = []
    for snippet in _snippets(text):
        for piece in re.split(r" && | \| ", snippet):
            piece = piece.strip().removeprefix("/usr/bin/time ").removeprefix("time ")
            for prog in _PROGRAMS:
                if piece.startswith(prog):
                    out.append("fsf-opt " + piece[len(prog):])
    return out


def argv_variants(command: str) -> list[list[str]]:
    """argv lists of ``command`` (without the program): a token ``a|b|c`` gives one
    variant per alternative (the other such tokens at their first alternative)."""
    tokens = shlex.split(command)[1:]
    base = [t.split("|")[0] for t in tokens]
    variants = [base]
    for i, t in enumerate(tokens):
        for alt in t.split("|")[1:]:
            variants.append([*base[:i], alt, *base[i + 1:]])
    return variants


def options(text: str) -> set[str]:
    """Every ``--option`` named in ``text``."""
    return set(_OPTION.findall(text))


def sections(text: str, level: str = "## ") -> dict[str, str]:
    """``{heading: body}`` of the sections at ``level`` (``"## "``), in order."""
    out: dict[str, str] = {}
    head = None
    for line in text.splitlines(keepends=True):
        if line.startswith(level):
            head = line[len(level):].strip()
            out[head] = ""
        elif head is not None:
            out[head] += line
    return out
