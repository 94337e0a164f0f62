"""The parts' tolerances an assembly record decides against: the device profile's ``[tolerances]`` table.

Diameters as [lower, upper] deviations (mm) from 2 × the nominal radius, zone widths (mm) for the
geometric tolerances; each validated on reading, every error one line naming the key
(:class:`metrology.foundation.files.InputError`). :mod:`metrology.foundation.profile` holds them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

from metrology.foundation.files import InputError
from metrology.foundation.numbers import is_number

#: The optional ``[tolerances]`` table (SPEC §6): diameters as [lower, upper] deviations (mm) from
#: 2 × the nominal radius; zone widths (mm) for the geometric tolerances.
DIAMETER_TOLERANCE_KEYS = ("inner_diameter_mm", "outer_diameter_mm")
ZONE_TOLERANCE_KEYS = ("cylindricity_mm", "coaxiality_mm", "face_perpendicularity_mm")
#: The profile field that holds :class:`PartTolerances`; it is not one of the device's numbers, so
#: :meth:`metrology.foundation.profile.DeviceProfile.to_dict` leaves it out.
TOLERANCES_KEY = "tolerances"


@dataclass(frozen=True)
class PartTolerances:
    """The parts' tolerances an assembly record decides against (the profile's ``[tolerances]``).

    Attributes
    ----------
    inner_diameter_mm, outer_diameter_mm : (2,) float or None, mm
        Lower and upper deviation of the first step's diameter from ``2 × inner/outer_radius_mm``.
    cylindricity_mm, coaxiality_mm, face_perpendicularity_mm : float or None, mm
        Width of each tolerance zone (coaxiality: the zone's diameter around datum A).
    None is "no tolerance given".
    """

    inner_diameter_mm: tuple[float, float] | None = None
    outer_diameter_mm: tuple[float, float] | None = None
    cylindricity_mm: float | None = None
    coaxiality_mm: float | None = None
    face_perpendicularity_mm: float | None = None

    def to_dict(self) -> dict:
        """``{key: value}`` of the tolerances given (lists for the diameters), JSON-ready."""
        return {
            field.name: list(value) if isinstance(value, tuple) else value
            for field in dataclasses.fields(self)
            for value in (getattr(self, field.name),)
            if value is not None
        }

    @classmethod
    def from_mapping(cls, data: Any, source: str = "profile") -> "PartTolerances":
        """Validated tolerances of the TOML table; errors read ``"<source>: key 'tolerances.<key>': ..."``."""

        def fail(key: str, message: str) -> None:
            raise InputError(f"{source}: key '{TOLERANCES_KEY}.{key}': {message}")

        if not isinstance(data, Mapping):
            raise InputError(
                f"{source}: key '{TOLERANCES_KEY}': expected a table, got {type(data).__name__} {data!r}"
            )
        known = DIAMETER_TOLERANCE_KEYS + ZONE_TOLERANCE_KEYS
        values: dict[str, Any] = {}
        for key, value in data.items():
            if key not in known:
                fail(key, f"unknown key (expected one of {', '.join(known)})")
            if key in DIAMETER_TOLERANCE_KEYS:
                if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(map(is_number, value))):
                    fail(key, f"expected [lower, upper] deviations in mm, got {value!r}")
                lower, upper = float(value[0]), float(value[1])
                if not (math.isfinite(lower) and math.isfinite(upper)):
                    fail(key, f"must be finite, got {list(value)!r}")
                if lower >= upper:
                    fail(key, f"the lower deviation must be below the upper one, got {list(value)!r}")
                values[key] = (lower, upper)
            else:
                if not is_number(value):
                    fail(key, f"expected a number (a zone width in mm), got {type(value).__name__} {value!r}")
                if not (math.isfinite(value) and value > 0.0):
                    fail(key, f"must be a positive, finite zone width, got {value}")
                values[key] = float(value)
        return cls(**values)
