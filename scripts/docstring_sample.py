"""A seeded sample of the public functions and classes that have a docstring, to read against their code.

    python scripts/docstring_sample.py [N] [SEED]      (default 20, 26)

The population: every public (no leading ``_``) function, method and class with a docstring in
``metrology/``, ``planner/`` and ``cli.py``, named ``path:qualname`` and sorted; the sample is
``random.Random(SEED).sample(population, N)``. Each is printed with its docstring and its line, so a
reader can judge it against the code (docs/design.md, "Docstrings against the code").
"""

from __future__ import annotations

import ast
import random
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def documented_defs(root: Path = ROOT) -> list[tuple[str, int, str]]:
    """``(path:qualname, line, docstring)`` of every public documented def and class, sorted by name."""
    files = sorted([*root.glob("metrology/**/*.py"), *root.glob("planner/**/*.py"), root / "cli.py"])
    found = []

    def visit(node, prefix: str, path: Path) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                if child.name.startswith("_"):
                    continue
                name = f"{prefix}{child.name}"
                doc = ast.get_docstring(child)
                if doc:
                    found.append((f"{path.relative_to(root)}:{name}", child.lineno, doc))
                if isinstance(child, ast.ClassDef):
                    visit(child, f"{name}.", path)

    for path in files:
        visit(ast.parse(path.read_text()), "", path)
    return sorted(found)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 26
    population = documented_defs()
    print(f"{len(population)} documented public defs; sample of {n}, random.Random({seed})")
    for name, line, doc in random.Random(seed).sample(population, n):
        path, _, qualname = name.partition(":")
        print(f"\n=== {path}:{line} {qualname}\n{doc}")


if __name__ == "__main__":
    main()
