"""The evaluation's progress lines: on stderr, each marked ``[evaluate]`` (stdout carries nothing)."""

from __future__ import annotations

import sys


def log(message: str) -> None:
    """Print ``message`` on stderr as one ``[evaluate]`` progress line, at once."""
    print(f"[evaluate] {message}", file=sys.stderr, flush=True)
