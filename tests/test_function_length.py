"""No function over 100 lines in agents/ and cloth_env/ (issue 45): counted with ``ast``, from a
function's ``def`` line to its last line, docstring and nested functions included.

``python tests/test_function_length.py [DIR ...] [--max N]`` lists the long ones of any directory
(e.g. ``tests``, not held to the limit)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ("agents", "cloth_env")
MAX_LINES = 100


def long_functions(folders=CHECKED, max_lines: int = MAX_LINES) -> list[tuple[str, str, int]]:
    """``(file:line, qualified name, lines)`` of every function or method longer than ``max_lines``."""
    out = []
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            stack = [(tree, "")]
            while stack:
                node, prefix = stack.pop()
                for child in ast.iter_child_nodes(node):
                    name = f"{prefix}{getattr(child, 'name', '')}"
                    if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        start = min([child.lineno, *(d.lineno for d in child.decorator_list)])
                        lines = child.end_lineno - start + 1
                        if lines > max_lines:
                            out.append((f"{path.relative_to(ROOT)}:{child.lineno}", name, lines))
                        stack.append((child, f"{name}."))
                    elif isinstance(child, ast.ClassDef):
                        stack.append((child, f"{name}."))
    return sorted(out)


def test_no_function_over_100_lines():
    found = long_functions()
    assert not found, "functions over 100 lines (split them):\n" + "\n".join(f"{w} {n}: {k}" for w, n, k in found)


if __name__ == "__main__":
    args = sys.argv[1:]
    limit = MAX_LINES
    if "--max" in args:
        i = args.index("--max")
        limit = int(args[i + 1])
        del args[i:i + 2]
    for where, name, lines in long_functions(args or CHECKED, limit):
        print(f"{lines:5d}  {where}  {name}")
