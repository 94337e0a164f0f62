"""The profile's ``[scanner]`` table (SPEC §6): the station's scanner as ISO 10360-8 states it, and the parts'
temperature and expansion — the Type B inputs of σ where no station calibration is given (SPEC §3).

Every problem is an :class:`metrology.foundation.files.InputError` whose one line reads
``"<file>: key 'scanner.<key>': <what is wrong>"``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

from metrology.foundation.files import InputError
from metrology.foundation.numbers import is_number

#: The profile's table that holds :class:`ScannerSpec`.
SCANNER_KEY = "scanner"
#: ``[scanner]``'s defaults: a laser line scanner's published class (docs/metrology.md, "The station").
#: ISO 10360-8's probing errors of line scanners run from about 2 µm (the best CMM-mounted heads) to
#: 30–50 µm (arm-mounted ones); Boeckmans et al. (LMPMI 2014, KU Leuven) put the newest generation's
#: MPE_P below 10 µm. The defaults take a mid-range head on a fixed station: 25 µm for both
#: P_Form.Sph.1x25::Tr:ODS and P_Size.Sph.1x25::Tr:ODS, 20 µm of point noise (1σ). Both parts at 20 °C ± 1 K;
#: the spigot of steel (11.5e-6 /K), the housing of an aluminium alloy (23.1e-6 /K).
SCANNER_DEFAULTS = {
    "noise_mm": 0.02,
    "probing_form_mpe_mm": 0.025,
    "probing_size_mpe_mm": 0.025,
    "part_temperature_c": 20.0,
    "temperature_uncertainty_k": 1.0,
    "inner_expansion_per_k": 11.5e-6,
    "outer_expansion_per_k": 23.1e-6,
}
#: Part temperatures a profile may state (°C): a shop floor's, with room for a warm part.
SCANNER_TEMPERATURE_RANGE_C = (-40.0, 100.0)


@dataclass(frozen=True)
class ScannerSpec:
    """The station's scanner and the parts' temperature (the profile's ``[scanner]``, SPEC §6).

    Attributes
    ----------
    noise_mm : float, mm, ≥ 0
        The scanner's specified point noise (1σ along the surface normal). σ is from each cloud's own
        noise; a cloud over 3× this is warned about (:mod:`metrology.pose.station_terms`): not this scanner.
    probing_form_mpe_mm, probing_size_mpe_mm : float, mm, ≥ 0
        ISO 10360-8 maximum permissible probing form and size errors (P_Form, P_Size: ranges of the
        residuals and errors of the diameter on a test sphere). Both 0 declare an ideal scanner.
    part_temperature_c : float, °C
        The parts' temperature when scanned; lengths are reported at 20 °C (ISO 1).
    temperature_uncertainty_k : float, K, ≥ 0
        Standard uncertainty of that temperature.
    inner_expansion_per_k, outer_expansion_per_k : float, 1/K, ≥ 0
        Linear expansion coefficients of the spigot's and the housing's material.
    """

    noise_mm: float = SCANNER_DEFAULTS["noise_mm"]
    probing_form_mpe_mm: float = SCANNER_DEFAULTS["probing_form_mpe_mm"]
    probing_size_mpe_mm: float = SCANNER_DEFAULTS["probing_size_mpe_mm"]
    part_temperature_c: float = SCANNER_DEFAULTS["part_temperature_c"]
    temperature_uncertainty_k: float = SCANNER_DEFAULTS["temperature_uncertainty_k"]
    inner_expansion_per_k: float = SCANNER_DEFAULTS["inner_expansion_per_k"]
    outer_expansion_per_k: float = SCANNER_DEFAULTS["outer_expansion_per_k"]

    @property
    def ideal(self) -> bool:
        """Whether both probing MPEs are 0 (a scanner declared ideal)."""
        return self.probing_form_mpe_mm == 0.0 and self.probing_size_mpe_mm == 0.0

    def expansion_per_k(self, role: str) -> float:
        """The expansion coefficient of the ``"inner"`` or ``"outer"`` part (1/K)."""
        return self.inner_expansion_per_k if role == "inner" else self.outer_expansion_per_k

    def to_dict(self) -> dict:
        """``{key: value}`` in :data:`SCANNER_DEFAULTS` order, JSON-ready."""
        return {field.name: getattr(self, field.name) for field in dataclasses.fields(self)}

    @classmethod
    def from_mapping(cls, data: Any, source: str = "profile") -> "ScannerSpec":
        """Validated ``[scanner]`` (missing keys take :data:`SCANNER_DEFAULTS`); errors read
        ``"<source>: key 'scanner.<key>': ..."``."""

        def fail(key: str, message: str) -> None:
            raise InputError(f"{source}: key '{SCANNER_KEY}.{key}': {message}")

        if not isinstance(data, Mapping):
            raise InputError(
                f"{source}: key '{SCANNER_KEY}': expected a table, got {type(data).__name__} {data!r}"
            )
        values: dict[str, float] = {}
        for key, value in data.items():
            if key not in SCANNER_DEFAULTS:
                fail(key, f"unknown key (expected one of {', '.join(SCANNER_DEFAULTS)})")
            if not is_number(value) or not math.isfinite(float(value)):
                fail(key, f"expected a finite number, got {value!r}")
            values[key] = float(value)
        for key, value in values.items():
            if key == "part_temperature_c":
                low, high = SCANNER_TEMPERATURE_RANGE_C
                if not low <= value <= high:
                    fail(key, f"must lie in [{low:g}, {high:g}] °C, got {value:g}")
            elif value < 0.0:
                fail(key, f"must not be negative, got {value:g}")
        return cls(**values)
