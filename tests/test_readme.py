"""The README is short and true.

- the two commands at the top: the first installs and runs the main job on a shipped
  problem, the second is exactly the test command of ``.ci/run``;
- at most 150 lines;
- every CLI example (a code block whose first line is ``$ fsf-opt ...``) is run through
  :func:`fsf_opt.commands.cli.main` and its stdout compared, line by line, with the lines
  the README shows (:mod:`doc_snippets`: ``...`` stands for any text; ``/tmp/`` paths are
  redirected to a fresh directory);
- every ``python`` block is executed and prints the verdict its comment promises.

The same checks for ``docs/*.md``, and the parser checks of every command line written in
the README, are in ``tests/test_docs.py``.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from doc_snippets import (  # noqa: E402
    README,
    ROOT,
    blocks,
    check_example,
    cli_examples,
    example_cases,
    matches,
    sections,
)

MAX_LINES = 150


def _top_commands() -> list[str]:
    """The lines of the README's first code block (the two commands)."""
    return blocks(README.read_text())[0][1].strip().splitlines()


# ------------------------------------------------------------------ the matcher itself
def test_matcher_elides_within_and_across_lines():
    actual = ["a 1.5 b", "x", "y", "(0.29 s)", "end"]
    assert matches(["a ... b", "...", "end"], actual)
    assert matches(["a 1.5 b", "x", "y", "(0.11 s)", "end"], actual)
    assert not matches(["a 1.6 b", "...", "end"], actual)
    assert not matches(["a 1.5 b", "x"], actual)          # no silent truncation
    assert not matches(["a 1.5 b", "...", "y"], actual)


# ------------------------------------------------------------------ shape of the README
def test_readme_is_short():
    n = len(README.read_text().splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines; at most {MAX_LINES} (move detail to docs/)"


def test_the_two_commands_come_first():
    text = README.read_text()
    assert text.index("```bash") < text.index("\n## "), "the two commands precede every section"
    install, tests = _top_commands()
    steps = [shlex.split(s) for s in install.split(" && ")]
    assert steps[0][:5] == ["python", "-m", "pip", "install", "-e"] and steps[0][5] == ".[test]"
    assert steps[1][:3] == ["fsf-opt", "design", "two_dof"]   # a shipped problem
    out = steps[1][steps[1].index("--out") + 1]
    assert steps[2][:3] == ["fsf-opt", "certify", out]      # certifies what it designed
    assert tests == "python -m pytest -q -m \"not slow\""


def test_test_command_is_the_one_ci_runs():
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip().startswith("python -m pytest")]
    assert ci == [_top_commands()[1]], "README and .ci/run must run the same test command"


def test_readme_has_the_worked_example_and_the_trust_section():
    text = README.read_text()
    cmds = [c for c, _ in cli_examples(text)]
    assert any(c.startswith("fsf-opt design two_dof") and "certify" in c for c in cmds)
    body = sections(text)["Trust model and limits"]
    assert "docs/trust.md" in body and 2 <= len(body.strip().splitlines()) <= 12
    assert sum(info == "python" for info, _ in blocks(text)) >= 1


# ------------------------------------------------------------------ the README's examples
@pytest.mark.parametrize(("command", "shown"), example_cases(README, pytest))
def test_cli_example_matches_real_output(command, shown, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    check_example(command, shown, tmp_path, capsys, "README.md")


def test_python_block_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = [body for info, body in blocks(README.read_text()) if info == "python"]
    for body in code:
        exec(compile(body, str(README), "exec"), {"__name__": "readme"})  # noqa: S102
    out = capsys.readouterr().out.splitlines()
    promised = [line.split("# ")[-1].strip() for body in code for line in body.splitlines()
                if "print(" in line and "# " in line]
    assert promised and out == promised
