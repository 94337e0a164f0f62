"""What every format parser shares: the raw cloud it returns, the length units, the coordinate bound.

A parser turns a file's bytes into a :class:`RawCloud` in the file's own units, refusing what it
cannot parse with an :class:`~metrology.foundation.files.InputError`; :func:`metrology.reading.io.read_cloud`
then cleans, scales and validates it. The few helpers here are the ones more than one parser needs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from metrology.foundation.files import InputError

__all__ = ["RawCloud", "UNITS_TO_MM", "MAX_COORDINATE_MM", "check_magnitude", "as_float64", "header_count"]

#: Scale factor from each accepted input unit to millimetres.
UNITS_TO_MM: dict[str, float] = {"mm": 1.0, "m": 1000.0, "in": 25.4}

#: Largest coordinate magnitude accepted, mm (1000 km). No fixture is that far from its scanner's
#: origin, so anything beyond is a corrupt file or wrong units; the bound also keeps every sum of
#: squares the fit takes far from float64 overflow.
MAX_COORDINATE_MM = 1e9


@dataclass(frozen=True)
class RawCloud:
    """What a format parser returns: arrays in the file's own units, before any cleaning.

    points : (n, 3) float, file units; may hold NaN rows.
    normals : (n, 3) float or None.
    viewpoint : (3,) float or None, file units.
    declared_units : {"mm", "m", "in"} or None, the unit the file declares.
    viewpoints : (n, 3) float or None, file units: each point's own sensor position (merged scans).
    facet : float or None, file units: a mesh's typical facet width (its triangles' shortest edge).
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    viewpoint: np.ndarray | None = None
    declared_units: str | None = None
    viewpoints: np.ndarray | None = None
    facet: float | None = None


def check_magnitude(values: np.ndarray, source: str, file_units: str | None, what: str) -> None:
    """Refuse finite values whose magnitude in mm exceeds :data:`MAX_COORDINATE_MM`.

    values : (k, 3) float, file units, all finite. ``file_units`` None (not known yet) checks
    them as mm, the smallest unit, so no value that any unit would accept is refused.
    """
    if values.size == 0:
        return
    # The largest |value| without an (n, 3) temporary of the absolute values.
    largest = max(float(values.max()), -float(values.min()))
    if largest * UNITS_TO_MM[file_units or "mm"] > MAX_COORDINATE_MM:
        unit = f" {file_units}" if file_units else ""
        raise InputError(
            f"{source}: {what} {largest:.6g}{unit} is beyond ±{MAX_COORDINATE_MM:.0e} mm: "
            f"not a physical scan (corrupt file or wrong units?)"
        )


def as_float64(values: np.ndarray) -> np.ndarray:
    """``values`` as float64; a signalling NaN in a float32 file becomes a plain NaN, silently
    (it is dropped as non-finite later; NumPy would otherwise warn on stderr)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(values, dtype=np.float64)


def header_count(word: str) -> int | None:
    """A header's element or point count: ASCII digits only (no sign, no ``_``), else None.

    At most 18 digits, so the value always fits an int64 offset and the conversion never meets
    Python's limit on long digit strings.
    """
    return int(word) if re.fullmatch(r"[0-9]{1,18}", word) else None
