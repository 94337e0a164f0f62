"""E57 files, read through the optional package pye57 (imported only when an E57 is read)."""

from __future__ import annotations

import numpy as np

from ..files import InputError
from .raw import RawCloud

__all__ = ["read_e57"]


def read_e57(source: str) -> RawCloud:
    """Read every scan of an E57 file, in its world frame, through pye57 (which opens ``source``).

    Returns the points of all scans stacked, declared in metres as the E57 standard fixes.
    """
    try:
        import pye57
    except ImportError:
        raise InputError(
            f"{source}: reading E57 needs the optional package pye57 (pip install pye57)"
        ) from None
    try:
        reader = pye57.E57(source)
        blocks = []
        for index in range(reader.scan_count):
            scan = reader.read_scan(index, transform=True, ignore_missing_fields=True)
            blocks.append(np.column_stack([scan["cartesianX"], scan["cartesianY"], scan["cartesianZ"]]))
    except Exception as error:
        raise InputError(f"{source}: not a readable E57 file ({type(error).__name__})") from None
    if not blocks:
        raise InputError(f"{source}: E57 file has no scans")
    return RawCloud(points=np.concatenate(blocks), declared_units="m")  # the E57 standard fixes metres


