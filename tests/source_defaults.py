"""Number literals given as defaults in source code, read from its syntax tree (for the tests that keep a
default stated in one place)."""

from __future__ import annotations

import ast


def is_number_literal(node) -> bool:
    """An int or float constant (not a bool)."""
    return isinstance(node, ast.Constant) and type(node.value) in (int, float)


def numeric_defaults(tree: ast.AST):
    """(name, line) of every function parameter and annotated class field whose default is a number."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            arguments = node.args
            positional = arguments.posonlyargs + arguments.args
            pairs = list(zip(positional[len(positional) - len(arguments.defaults) :], arguments.defaults))
            pairs += [(a, d) for a, d in zip(arguments.kwonlyargs, arguments.kw_defaults) if d is not None]
            for argument, default in pairs:
                if is_number_literal(default):
                    yield argument.arg, default.lineno
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if is_number_literal(node.value):
                yield node.target.id, node.lineno
