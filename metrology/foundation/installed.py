"""The installed ``oring`` package's version, which every written document records.

:func:`package_version` gives :func:`importlib.metadata.version`'s answer without importing it where the
search is a plain one (a folder's ``oring-*.dist-info``, as a wheel and an editable install leave, an
``oring.egg-info`` folder, as a setuptools build leaves in the source tree, or no install at all): that
import costs every command far more than the search itself.
"""

from __future__ import annotations

import os
import re
import sys
from importlib.machinery import PathFinder

__all__ = ["package_version"]


def package_version() -> str:
    """The installed ``oring`` package's version, which every written document records.

    ``"0.0.0+unknown"`` when the code runs from a checkout that was never installed. The answer is
    :func:`importlib.metadata.version`'s, whose import costs every command far more than the search:
    where its search is a plain one (:func:`_plain_dist_info_version`) the same search is made here.
    """
    found = _plain_dist_info_version("oring")
    if found is not None:
        return found or "0.0.0+unknown"
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("oring") or "0.0.0+unknown"  # None where its METADATA states no version
    except PackageNotFoundError:
        return "0.0.0+unknown"


def _plain_dist_info_version(name: str) -> str | None:
    """``importlib.metadata.version(name)`` where its search is a plain one: the ``Version`` of the first
    ``name-*.dist-info`` or ``name*.egg-info`` folder's METADATA (or PKG-INFO) along ``sys.path`` (each
    path entry a folder or absent, the path finder the only finder of distributions); "" where no entry
    holds any (not installed). None: not plain (an egg, an .egg-info file, a zip on the path, another
    finder, a METADATA without one plain ``Version`` line), left to importlib.metadata."""
    if any(hasattr(f, "find_distributions") for f in sys.meta_path if f is not PathFinder):
        return None
    for entry in sys.path:
        if not isinstance(entry, str):
            return None
        root = entry or "."
        if not os.path.isdir(root):
            if os.path.exists(root):
                return None  # a zip (or some other file) on the path: importlib.metadata reads those
            continue
        if os.path.basename(root).lower().endswith(".egg"):
            return None  # an egg's EGG-INFO
        try:
            children = os.listdir(root)
        except OSError:  # a folder that cannot be listed holds nothing for importlib.metadata either
            continue
        for child in children:
            low = child.lower()
            if not low.endswith((".dist-info", ".egg-info")):
                continue
            if re.sub(r"[-_.]+", "_", low.rpartition(".")[0].partition("-")[0]) != name:
                continue
            # The first candidate is importlib.metadata's answer; in a folder the listing's order decides.
            # A setuptools build leaves an .egg-info folder in the source tree, which it reads alike.
            info = os.path.join(root, child)
            return _metadata_version(info) if os.path.isdir(info) else None
    return ""


def _metadata_version(info: str) -> str | None:
    """The ``Version`` header of the ``info`` folder's METADATA (else, where that is missing or empty, its
    PKG-INFO: importlib.metadata's order) as the email parser reads it, or None where neither file can
    be read or the header is absent or folded over lines."""
    text = ""
    for name in ("METADATA", "PKG-INFO"):
        try:
            with open(os.path.join(info, name), encoding="utf-8") as metadata:
                text = metadata.read()
        except FileNotFoundError:
            continue
        except (OSError, UnicodeDecodeError):
            return None
        if text:
            break
    lines = text.split("\n")
    for at, line in enumerate(lines):
        if not line.strip():
            return None  # the headers end
        if ":" not in line and line[:1] not in (" ", "\t"):
            return None  # not a header: the email parser's headers end there (importlib.metadata's)
        if line.partition(":")[0].lower() == "version":
            folded = at + 1 < len(lines) and lines[at + 1][:1] in (" ", "\t")
            return None if folded else line.partition(":")[2].lstrip(" \t").rstrip("\r")
    return None
