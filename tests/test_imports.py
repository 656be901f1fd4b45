"""Every ``from fsf_opt... import name`` in the packages names something that exists.

Many imports are lazy (inside functions, to keep ``import fsf_opt`` and the CLI fast),
so a moved or renamed name would only fail on the code path that needs it.  This test
resolves each such import statically, module-level and function-level alike.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fsf_opt", "verification", "problems")


def _imports():
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            for node in ast.walk(tree):
                if not isinstance(node, ast.ImportFrom):
                    continue
                if node.level:  # relative: resolve against the importing package
                    package = module.split(".")[:-1]
                    base = package[: len(package) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] not in PACKAGES:
                    continue
                for alias in node.names:
                    if alias.name != "*":
                        yield f"{path.relative_to(ROOT)}:{node.lineno}", target, alias.name


CASES = list(_imports())


def test_found_the_imports():
    assert len(CASES) > 200


@pytest.mark.parametrize("where,target,name", CASES, ids=[c[0] for c in CASES])
def test_imported_name_exists(where, target, name):
    mod = importlib.import_module(target)
    if hasattr(mod, name):
        return
    importlib.import_module(f"{target}.{name}")  # a submodule
