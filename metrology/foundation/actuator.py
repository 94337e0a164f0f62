"""The correction stage's execution errors: the device profile's ``[actuator]`` table (SPEC §5, §6).

Read with the profile (:func:`metrology.foundation.profile.load_profile`, its one home); what the errors do to
P(damage) is the planner's (``planner.checking.execution``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from metrology.foundation.files import InputError
from metrology.foundation.numbers import is_number

#: The table's keys, each a length in mm, ≥ 0, left out 0.
ACTUATOR_KEYS = ("step_error_mm", "backlash_mm", "repeatability_mm")


@dataclass(frozen=True)
class ActuatorErrors:
    """The correction stage's execution errors, mm; all 0 (the default): an exact stage.

    Attributes
    ----------
    step_error_mm : float, mm
        1σ of each lateral step's error (independent steps: the errors add up along a path).
    backlash_mm : float, mm
        Travel lost on a reversal of an axis: after it the axis lags its command by this much.
    repeatability_mm : float, mm
        1σ of where a move lands, drawn afresh at each move of an axis (ISO 230-2's sense).
    """

    step_error_mm: float = 0.0
    backlash_mm: float = 0.0
    repeatability_mm: float = 0.0

    @property
    def is_exact(self) -> bool:
        """No execution error at all: P(damage) over strength and measurement only."""
        return not (self.step_error_mm or self.backlash_mm or self.repeatability_mm)

    def to_dict(self) -> dict[str, float]:
        """``{key: mm}`` in :data:`ACTUATOR_KEYS` order, JSON-ready."""
        return {key: getattr(self, key) for key in ACTUATOR_KEYS}

    @classmethod
    def from_mapping(cls, data: Any, where: str = "actuator") -> "ActuatorErrors":
        """Validated from the TOML table; errors read ``"<where>.<key>': ..."``, ``where`` being
        ``"<file>: key 'actuator"``."""
        if not isinstance(data, Mapping):
            raise InputError(f"{where}': expected a table, got {type(data).__name__} {data!r}")
        for key, value in data.items():
            if key not in ACTUATOR_KEYS:
                raise InputError(f"{where}.{key}': unknown key (expected one of {', '.join(ACTUATOR_KEYS)})")
            if not is_number(value) or not math.isfinite(float(value)) or float(value) < 0.0:
                raise InputError(f"{where}.{key}': expected a finite number ≥ 0 (mm), got {value!r}")
        return cls(**{key: float(value) for key, value in data.items()})
