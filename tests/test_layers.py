"""The library does not depend on the application: nothing under cloth_env/ imports agents."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imported(tree: ast.AST):
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            yield from ((n.lineno, a.name) for a in n.names)
        elif isinstance(n, ast.ImportFrom) and n.level == 0:
            yield n.lineno, n.module or ""


def test_cloth_env_imports_nothing_from_agents():
    bad = [f"{f.relative_to(ROOT)}:{line} imports {name}"
           for f in sorted((ROOT / "cloth_env").rglob("*.py"))
           for line, name in _imported(ast.parse(f.read_text())) if name.split(".")[0] == "agents"]
    assert not bad, bad
