"""The size of our functions, checked: every function of ours within MAX_FUNCTION_LINES lines of code."""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

from conftest import REPO

#: Our code: the two packages and the command line.
SOURCES = sorted([*REPO.glob("metrology/**/*.py"), *REPO.glob("planner/**/*.py"), REPO / "cli.py"])
#: Lines of code a function may have: its lines that hold a token, less its own docstring's (blank and
#: comment-only lines do not count; a nested function's lines count in the one around it too).
MAX_FUNCTION_LINES = 60

#: Functions still over the limit, ``"path:qualname": lines of code`` now: each may only shrink, and leaves
#: the list once it is within the limit (the test fails on a listed function that grew or that fits).
FUNCTION_PENDING: dict[str, int] = {}

_NOT_CODE = {
    tokenize.COMMENT,
    tokenize.NL,
    tokenize.NEWLINE,
    tokenize.INDENT,
    tokenize.DEDENT,
    tokenize.ENDMARKER,
}


def _code_lines(source: str) -> set[int]:
    """The line numbers of ``source`` that hold a token of code (a string's every line included)."""
    lines: set[int] = set()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type not in _NOT_CODE:
            lines.update(range(token.start[0], token.end[0] + 1))
    return lines


def _docstring_lines(node: ast.AST) -> range:
    """The lines of ``node``'s own docstring (an empty range when it has none)."""
    body = getattr(node, "body", [])
    first = body[0] if body else None
    if (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    ):
        return range(first.lineno, first.end_lineno + 1)
    return range(0)


def function_lengths(path: Path, root: Path = REPO) -> dict[str, int]:
    """``{"path:qualname": lines of code}`` of every function and method in ``path`` (the longest of
    several definitions under one name)."""
    source = path.read_text()
    code = _code_lines(source)
    lengths: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    span = set(range(child.lineno, child.end_lineno + 1)) - set(_docstring_lines(child))
                    key = f"{path.relative_to(root)}:{name}"
                    lengths[key] = max(lengths.get(key, 0), len(span & code))
                visit(child, f"{name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return lengths


def test_the_counting_skips_blank_comment_and_docstring_lines(tmp_path):
    module = tmp_path / "m.py"
    module.write_text(
        "class A:\n"
        "    def f(self, x):\n"
        '        """A docstring\n'
        '        over two lines."""\n'
        "\n"
        "        # a comment\n"
        "        y = (x +\n"
        "             1)\n"
        "        def g():\n"
        "            return 2\n"
        "        return y\n"
    )
    assert function_lengths(module, tmp_path) == {"m.py:A.f": 6, "m.py:A.f.g": 2}


def test_every_function_is_within_the_limit_or_pending_and_shrinking():
    lengths = {key: n for path in SOURCES for key, n in function_lengths(path).items()}
    new = {key: n for key, n in lengths.items() if n > MAX_FUNCTION_LINES and key not in FUNCTION_PENDING}
    assert not new, f"functions over {MAX_FUNCTION_LINES} lines of code: {new}"
    gone = sorted(key for key in FUNCTION_PENDING if key not in lengths)
    assert not gone, f"FUNCTION_PENDING names functions that are no longer there: {gone}"
    fits = sorted(key for key, n in lengths.items() if key in FUNCTION_PENDING and n <= MAX_FUNCTION_LINES)
    assert not fits, f"within the limit now: take them out of FUNCTION_PENDING: {fits}"
    grew = {
        key: (FUNCTION_PENDING[key], lengths[key])
        for key in FUNCTION_PENDING
        if lengths.get(key, 0) > FUNCTION_PENDING[key]
    }
    assert not grew, f"pending functions that grew (listed, now): {grew}"
