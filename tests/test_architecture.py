"""The layer contract of docs/architecture.md, checked by import-linter.

``lint-imports`` reads ``[tool.importlinter]`` in pyproject.toml.  The second test shows
that the contract can fail: a copy of the packages in which the model imports a
command must be reported as BROKEN.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fsf_opt", "verification", "problems")


def _lint(cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("lint-imports")
    if exe is None:  # pragma: no cover - import-linter is a test dependency
        pytest.fail("lint-imports not found: install the test extras (pip install -e '.[test]')")
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    return subprocess.run([exe, "--no-cache", "--config", str(cwd / "pyproject.toml")],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_layers_are_kept():
    res = _lint(ROOT, ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout


def test_a_lower_layer_importing_a_command_breaks_the_contract(tmp_path):
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, tmp_path / pkg,
                        ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    victim = tmp_path / "fsf_opt" / "model" / "structure.py"
    victim.write_text(victim.read_text() + "\n\ndef _bad():\n"
                      "    from fsf_opt.commands import cli  # noqa: F401\n")
    res = _lint(tmp_path, tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "BROKEN" in res.stdout
    assert "fsf_opt.model.structure -> fsf_opt.commands.cli" in res.stdout


MAX_MODULE_LINES = 420
MAX_FUNCTION_LINES = 80  # of code: the docstring does not count


def _sizes():
    import ast

    for pkg in ("fsf_opt", "verification"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            src = path.read_text()
            yield path, src.count("\n"), ast.parse(src)


def test_modules_and_functions_stay_small():
    """docs/architecture.md: modules under about 400 lines, functions under about 80."""
    import ast

    big, long = [], []
    for path, lines, tree in _sizes():
        name = str(path.relative_to(ROOT))
        if lines > MAX_MODULE_LINES:
            big.append(f"{name} ({lines} lines)")
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                body = node.body
                if body and isinstance(body[0], ast.Expr) and isinstance(
                        getattr(body[0], "value", None), ast.Constant) and isinstance(
                        body[0].value.value, str):
                    n -= body[0].end_lineno - body[0].lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{name}:{node.lineno} {node.name} ({n} lines)")
    assert not big, f"modules over {MAX_MODULE_LINES} lines: {big}"
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines of code: {long}"
