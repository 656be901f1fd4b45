"""The layer contracts of docs/architecture.md, checked by import-linter, and the rule
that no room imports another room's private modules.

``lint-imports`` reads ``[tool.importlinter]`` in pyproject.toml.  The second test shows
that the contracts can fail: a copy of the packages in which the model imports a
command, and a room of verification imports one above it, must be reported as BROKEN.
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
    room = tmp_path / "verification" / "eigen" / "_eigen.py"  # a room importing one above it
    room.write_text(room.read_text() + "\n\ndef _bad():\n"
                    "    from verification.design import certify_design  # noqa: F401\n")
    res = _lint(tmp_path, tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "BROKEN" in res.stdout
    assert "fsf_opt.model.structure -> fsf_opt.commands.cli" in res.stdout
    assert "verification.eigen._eigen -> verification.design" in res.stdout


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


# The rooms whose private modules and names stay inside them (docs/architecture.md):
# a subpackage of fsf_opt or verification is a room; the top-level modules of a package
# form one more.  The base modules ``fsf_opt._*`` may be imported by everyone.
BASE = "fsf_opt"


def _room(module: str) -> str:
    parts = module.split(".")
    if len(parts) > 1 and (ROOT / parts[0] / parts[1] / "__init__.py").is_file():
        return ".".join(parts[:2])
    return parts[0]


def _imported(module: str, is_package: bool, tree) -> list[tuple[int, str]]:
    """``(line, dotted name)`` of every name imported by ``module``, relative imports
    resolved."""
    import ast

    here = module.split(".") if is_package else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1] + ([node.module] if node.module else [])
                source = ".".join(base)
            else:
                source = node.module
            out += [(node.lineno, f"{source}.{a.name}") for a in node.names]
    return out


def _private_imports(module: str, is_package: bool, src: str) -> list[str]:
    """Imports by ``module`` of a private module or name of another room."""
    import ast

    bad = []
    for line, name in _imported(module, is_package, ast.parse(src)):
        parts = name.split(".")
        if parts[0] not in PACKAGES:
            continue
        private = [i for i, p in enumerate(parts) if p.startswith("_") and not p.startswith("__")]
        if not private:
            continue
        owner = ".".join(parts[:private[0]])
        if owner == BASE or module == owner or module.startswith(owner + "."):
            continue
        if _room(module) == _room(owner):
            continue
        bad.append(f"{module}:{line} imports {name}")
    return bad


def test_no_room_imports_a_private_module_of_another():
    """What another room uses is public in its package's ``__init__`` (or a public module)."""
    bad = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            is_package = rel.name == "__init__"
            module = ".".join(rel.parent.parts if is_package else rel.parts)
            bad += _private_imports(module, is_package, path.read_text())
    assert not bad, "private imports across rooms:\n" + "\n".join(bad)


def test_a_private_import_across_rooms_is_reported():
    src = ("from verification.box._robust_box import prove_box\n"
           "from fsf_opt.realised import performance\n"
           "from fsf_opt._errors import InputError\n")
    assert _private_imports("fsf_opt.commands.x", False, src) == [
        "fsf_opt.commands.x:1 imports verification.box._robust_box.prove_box"]
    inside = "from ._box_bound import _U\nfrom .._certificate import Certificate\n"
    assert _private_imports("verification.box._x", False, inside) == []
    assert _private_imports("verification.design._x", False, "from ..box._box_bound import U\n") \
        == ["verification.design._x:1 imports verification.box._box_bound.U"]


def test_the_code_is_ruff_clean():
    """``ruff check`` (the rules of ``[tool.ruff]`` in pyproject.toml) on every package and
    the tests, so that the suite CI runs is also the lint."""
    exe = shutil.which("ruff")
    if exe is None:  # pragma: no cover - ruff is a test dependency
        pytest.fail("ruff not found: install the test extras (pip install -e '.[test]')")
    res = subprocess.run([exe, "check", "--no-cache", *PACKAGES, "tests", "scripts"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
