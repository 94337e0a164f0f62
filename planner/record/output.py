"""Writing a record's files into its folder together: every file staged first, then all renamed.

A record is several files (pose.json, path.json, moves.csv, record.json, record.html). Each is written
to a temporary name in the folder and fsync'ed; only when all of them are on disk are they renamed over
the old ones (record.json and record.html last), and files of an earlier record that this one does not
have (a moves.csv beside a NO-GO) are removed first — so a failure while writing leaves the earlier
record whole, and a reader never finds moves of another assembly beside this one's verdict.
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager

from metrology.foundation.files import (
    InputError,
    check_output,
    check_output_folder,
    current_umask,
    discard_files,
    fsync_folder,
    stage_file,
)

#: Every file a record may hold, in the order they are renamed into place (the record itself last).
RECORD_FILES = ("pose.json", "path.json", "moves.csv", "record.json", "record.html")


def check_record_folder(out_dir: str, inputs=()) -> None:
    """Refuse, before any work, a folder the record could not be written into (exit 3, naming it).

    The folder is created (with its parents) if missing, and a file is written into it and removed. A
    record file that is one of the ``inputs`` (a scan, the profile) would be overwritten by its own result:
    refused too.
    """
    inputs = {os.path.realpath(path): path for path in inputs if path}
    for name in RECORD_FILES:
        target = os.path.join(out_dir, name)
        if os.path.realpath(target) in inputs:
            raise InputError(
                f"-o {out_dir}: the record's {name} would overwrite the input "
                f"{inputs[os.path.realpath(target)]}"
            )
    check_output_folder(out_dir, "-o")
    try:  # made now, and tried with a file: a folder the record cannot go into is found before any work
        os.makedirs(out_dir, exist_ok=True)
        discard_files([stage_file(out_dir, "probe", b"", 0o600)])
    except OSError as err:
        raise InputError(f"-o {out_dir}: cannot write into the folder ({err.strerror or err})") from None
    for name in RECORD_FILES:
        target = os.path.join(out_dir, name)
        if os.path.lexists(target):
            if os.path.islink(target) or not os.path.isfile(target):
                raise InputError(f"-o {target}: is not a regular file (a record replaces its files)")
            check_output(target, "-o")


@contextmanager
def held_record_folder(out_dir: str, *, inputs=(), force: bool = False) -> Iterator[None]:
    """The record's folder, checked (:func:`check_record_folder`) and held for one writer until the block
    ends: a second ``assemble`` into it meanwhile is refused, and so is a folder that already holds a
    record unless ``force`` (a filed record is never replaced unasked).

    The hold is an advisory lock on the folder itself, released by the system when the writer exits,
    however it ends: a killed writer leaves no lock behind.
    """
    check_record_folder(out_dir, inputs)
    descriptor = os.open(out_dir, os.O_RDONLY)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"-o {out_dir}: another oring assemble is writing a record there") from None
        filed = os.path.join(out_dir, "record.json")
        if not force and os.path.lexists(filed):
            raise InputError(
                f"-o {out_dir}: already holds a record{_filed_serial(filed)}; give --force to replace it, "
                "or another folder"
            )
        yield
    finally:
        os.close(descriptor)


def _filed_serial(path: str) -> str:
    """`` (serial S, OUTCOME)`` of a filed record.json, or nothing where it cannot be read."""
    try:
        with open(path, encoding="utf-8") as handle:
            record = json.load(handle)
        serial = record["identification"]["serial"]
        return f" (serial {serial}, {record['outcome']['result']})"
    except (OSError, ValueError, KeyError, TypeError):
        return ""


def write_record_files(out_dir: str, files: dict[str, bytes]) -> list[str]:
    """Write ``{name: bytes}`` into ``out_dir`` (created if missing) as one record; return the paths written.

    Raises
    ------
    InputError
        A file could not be staged (nothing of the earlier record has been touched then).
    """
    unknown = set(files) - set(RECORD_FILES)
    if unknown:
        raise ValueError(f"files: not record files: {sorted(unknown)}")
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as err:
        raise InputError(f"-o {out_dir}: cannot create the folder ({err.strerror or err})") from None
    mode = 0o666 & ~current_umask()
    staged: dict[str, str] = {}
    try:
        for name in RECORD_FILES:
            if name in files:
                staged[name] = stage_file(out_dir, name, files[name], mode)
    except OSError as err:
        discard_files(staged.values())
        raise InputError(f"{os.path.join(out_dir, name)}: cannot write ({err.strerror or err})") from None
    for name in RECORD_FILES:  # an earlier record's file this one lacks goes first
        stale = os.path.join(out_dir, name)
        if name not in files and os.path.lexists(stale):
            os.unlink(stale)
    written = []
    for name in RECORD_FILES:
        if name in staged:
            target = os.path.join(out_dir, name)
            os.replace(staged[name], target)
            written.append(target)
    fsync_folder(out_dir)
    return written
