"""The device profile: the one home of every dimension and material number of the device (SPEC §6).

Both packages take the device's numbers from here: metrology its nominal radii and the lever of Eq. 5
(:func:`default_profile`), the planner everything. A profile is a TOML file with the keys of
:class:`DeviceProfile` (all required but the verdict's ``max_p_damage`` and ``contact_model``, which
default to :data:`OPTIONAL_DEFAULTS`, and ``contact_planes_mm``, which defaults to ``[0, −lever_mm]``). The
package ships two by name — ``default`` (``metrology/profiles/default.toml``) and ``paper``
(``metrology/profiles/paper.toml``: the paper's ``d_bmax``-only rule, ``max_p_damage = 1``) — and
``--profile FILE`` replaces them as a whole. Every problem with a profile is an
:class:`metrology.foundation.files.InputError` whose one line reads
``"<file>: key '<key>': <what is wrong>"``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from statistics import NormalDist
from typing import Any, Mapping

import numpy as np
import tomllib

from metrology.foundation.actuator import ActuatorErrors
from metrology.foundation.files import InputError, read_input, strip_bom
from metrology.foundation.numbers import is_number
from metrology.foundation.scanner import SCANNER_KEY, ScannerSpec
from metrology.foundation.tolerances import TOLERANCES_KEY, PartTolerances

#: Name under which the shipped profile is reported in messages and documents.
DEFAULT_PROFILE_NAME = "default.toml"
#: Profiles shipped in the package (``metrology/profiles/``), by the name ``--profile`` takes.
SHIPPED_PROFILES = {"default": DEFAULT_PROFILE_NAME, "paper": "paper.toml"}
#: The package folder that holds the shipped profiles.
PROFILES_FOLDER = "profiles"
#: Contact models a profile may name (SPEC §5): Eq. 5's worst case, the contact planes' vector
#: model, or "auto" (vector for a pose that carries ``offset_mm`` and ``tilt``, else paper).
CONTACT_MODELS = ("paper", "vector", "auto")
#: Keys a user's TOML may leave out, with the value they then take (SPEC §6): the contact model
#: defaults to "auto", as in the shipped profile.
OPTIONAL_DEFAULTS = {
    "max_p_damage": 0.01,
    "contact_model": "auto",
    "form_prior_mm": 0.02,
    "fixture_max_tilt_deg": 5.0,
}
#: Keys that are not numbers.
TEXT_KEYS = ("contact_model",)
#: Keys that are lists of numbers; left out, ``contact_planes_mm`` is ``[0, −lever_mm]`` (SPEC §5:
#: the mating plane and the lever ``d`` behind it), so it follows the lever rather than repeat it.
LIST_KEYS = ("contact_planes_mm",)

#: The optional ``[geometry]`` table: the parts' other dimensions (mm) beyond the first-step radii, what
#: the synthetic scans' meshes are built from (:class:`metrology.synthetic.device_mesh.DeviceGeometry`).
#: A profile without it takes the shipped default's. Not a planning number (:meth:`DeviceProfile.to_dict`).
GEOMETRY_KEY = "geometry"
GEOMETRY_KEYS = (
    "step_drop_mm",
    "bore_step1_depth_mm",
    "bore_depth_mm",
    "outer_wall_radius_mm",
    "outer_bottom_thickness_mm",
    "spigot2_length_mm",
    "spigot1_length_mm",
    "flange_radius_mm",
    "flange_length_mm",
    "chamfer_mm",
    "groove_width_mm",
    "oring_cross_section_mm",
    "oring_proud_mm",
)
#: The optional ``[actuator]`` table (SPEC §6): the correction stage's execution errors
#: (:class:`metrology.foundation.actuator.ActuatorErrors`; what they do to P(damage):
#: ``planner.checking.execution``).
ACTUATOR_KEY = "actuator"
#: The optional ``fe_table`` key: a finite-element table (CSV ``d_b_mm,stress_mpa``) whose least-squares line
#: replaces the stress line (SPEC §4), its path relative to the profile file; held resolved.
FE_TABLE_KEY = "fe_table"
#: The optional ``[scanner]`` table (:class:`metrology.foundation.scanner.ScannerSpec`) is not among the
#: device's planning numbers either (:meth:`DeviceProfile.to_dict`).
#: The profile fields that are tables or files, not planning numbers.
TABLE_KEYS = (TOLERANCES_KEY, GEOMETRY_KEY, ACTUATOR_KEY, FE_TABLE_KEY, SCANNER_KEY)

#: Two lengths closer than this are the same length (mm). It absorbs floating-point
#: round-off in sums of actuator steps, far below any machine's resolution.
LENGTH_TOLERANCE_MM = 1e-9


@dataclass(frozen=True)
class DeviceProfile:
    """Dimensions, actuator steps and O-ring material numbers of one device (SPEC §6).

    Attributes
    ----------
    inner_radius_mm : float, mm
        Nominal radius of the inner part's spigot (first step); the radius window of its fit.
    outer_radius_mm : float, mm
        Nominal radius of the outer part's bore (first step).
    lever_mm : float, mm
        ``d`` of Eq. 5, the lever that turns the tilt into deviation: ``d_b = d_a + d·sin θ``.
    insertion_mm : float, mm
        Axial travel from the start (depth 0) to seated.
    contact_start : float, fraction in (0, 1)
        Fraction of ``insertion_mm`` at which the O-rings engage the bore.
    capture_range_mm : float, mm
        Largest lateral offset the fixture admits; beyond it the attempt is lost.
    d_bmax_mm : float, mm
        Largest deviation ``d_b`` allowed while the O-rings are engaged.
    lateral_step_mm : float, mm
        One lateral actuator move (the minimum precision).
    axial_step_mm : float, mm
        One axial (insertion) actuator move.
    stress_at_zero_mpa : float, MPa
        O-ring contact stress at ``d_b = 0``.
    stress_at_dbmax_mpa : float, MPa
        Contact stress at ``d_b = d_bmax_mm``; by default the paper's failure threshold.
    strength_mean_mpa : float, MPa
        Mean of the O-ring's normally distributed shear strength.
    strength_std_mpa : float, MPa
        Standard deviation of that strength.
    max_p_damage : float, probability in (0, 1]
        Largest P(damage) — over the O-ring strength and the pose's measurement uncertainty — a
        path may carry and still be called safe; 1 leaves ``d_bmax`` as the only limit (the paper).
    contact_model : str
        ``"paper"`` (Eq. 5's worst case in the deviation plane), ``"vector"`` (the contact planes'
        deviations, :mod:`planner.model.contact`) or ``"auto"`` (vector for a scan's pose, else paper).
    contact_planes_mm : tuple of float, mm
        Axial positions (assembly frame, at the start) of the O-rings' contact planes on the inner
        part, at least two distinct ones; ``None`` (the default) means ``(0, −lever_mm)``.
    form_prior_mm : float, mm, ≥ 0
        Amplitude of form (ovality, lobing, taper, barrel) a part may carry, where ``[tolerances]`` gives
        no ``cylindricity_mm`` (else half that zone): the prior of the form estimated with the axis
        (:func:`metrology.fitting.form.solve_with_form`). 0 declares ideal parts (the cylinder alone).
    fixture_max_tilt_deg : float, degrees in (0, 90)
        Largest tilt between the axes a fixture can present: beyond it the two scans are not of parts
        facing each other, and ``scan fit`` refuses them (exit 3). The default 5° is about 9× the angle at
        which the spigot jams in its bore, ``2(r_o − r_i)/insertion`` = 0.57° for the shipped part.
    tolerances : PartTolerances or None
        The optional ``[tolerances]`` table: what an assembly record decides the parts against.
    scanner : ScannerSpec
        The ``[scanner]`` table: the station's scanner (ISO 10360-8 MPEs) and the parts' temperature;
        left out, :data:`SCANNER_DEFAULTS`.
    geometry : tuple of (str, float) or None
        The ``[geometry]`` table as ``(key, mm)`` pairs in :data:`GEOMETRY_KEYS` order (None: the shipped
        default's); :meth:`geometry_mm` reads it as a dict.
    actuator : ActuatorErrors
        The ``[actuator]`` table (left out: an exact stage).
    fe_table : str or None
        The ``fe_table`` file, resolved against the profile's folder (None: the stress line above).
    """

    inner_radius_mm: float
    outer_radius_mm: float
    lever_mm: float
    insertion_mm: float
    contact_start: float
    capture_range_mm: float
    d_bmax_mm: float
    lateral_step_mm: float
    axial_step_mm: float
    stress_at_zero_mpa: float
    stress_at_dbmax_mpa: float
    strength_mean_mpa: float
    strength_std_mpa: float
    max_p_damage: float = OPTIONAL_DEFAULTS["max_p_damage"]
    contact_model: str = OPTIONAL_DEFAULTS["contact_model"]
    contact_planes_mm: tuple[float, ...] | None = None
    form_prior_mm: float = OPTIONAL_DEFAULTS["form_prior_mm"]
    fixture_max_tilt_deg: float = OPTIONAL_DEFAULTS["fixture_max_tilt_deg"]
    tolerances: PartTolerances | None = None
    geometry: tuple[tuple[str, float], ...] | None = None
    actuator: ActuatorErrors = ActuatorErrors()
    fe_table: str | None = None
    scanner: ScannerSpec = ScannerSpec()

    def __post_init__(self) -> None:
        planes = _default_planes(self.lever_mm) if self.contact_planes_mm is None else self.contact_planes_mm
        _check_planes(planes, source="DeviceProfile")
        # A frozen dataclass: the derived default and a list typed by the caller become one tuple.
        object.__setattr__(self, "contact_planes_mm", tuple(float(z) for z in planes))
        _check_values(self.to_dict(), source="DeviceProfile")

    # -- derived quantities (cached: the environments ask for them at every step) ----------
    @functools.cached_property
    def z_contact_mm(self) -> float:
        """Depth at which the O-rings engage, ``contact_start · insertion_mm`` (mm)."""
        return self.contact_start * self.insertion_mm

    @functools.cached_property
    def n_axial_moves(self) -> int:
        """Axial moves from depth 0 to seated (the last one is clipped at ``insertion_mm``)."""
        return _ceil_count(self.insertion_mm / self.axial_step_mm)

    @functools.cached_property
    def n_contact_moves(self) -> int:
        """Axial moves that end engaged but not yet seated.

        These are the moves Eq. 9 penalises with ``−(d_b/k)·Z``; it equals
        ``(insertion − z_contact) / axial_step`` when both divide evenly (20 by default).
        """
        first_engaged = _ceil_count(self.z_contact_mm / self.axial_step_mm)
        return self.n_axial_moves - first_engaged

    @functools.cached_property  # asked at every step of the XY env; the profile is frozen
    def max_safe_d_b_mm(self) -> float:
        """Largest contact deviation a safe path may reach at zero measurement uncertainty (mm).

        ``d_bmax``, or less where the profile's stress line reaches the ``max_p_damage`` stress
        first: ``stress(d_b) = μ + σ·Φ⁻¹(max_p_damage)`` (0.0807 mm by default).
        """
        return _max_safe_d_b_mm(self.to_dict())

    @property
    def max_feasible_tilt_deg(self) -> float:
        """Largest tilt with a safe path, ``lever·sin θ + lateral_step/2 = max_safe_d_b_mm`` (deg).

        Half a lateral step is the residual offset the actuator cannot correct.
        """
        ratio = (self.max_safe_d_b_mm - self.lateral_step_mm / 2.0) / self.lever_mm
        return math.degrees(math.asin(max(min(ratio, 1.0), 0.0)))

    def geometry_mm(self) -> dict[str, float]:
        """The parts' other sizes ``{key: mm}`` (:data:`GEOMETRY_KEYS`): the profile's, else the default's."""
        return dict(self.geometry if self.geometry is not None else default_profile().geometry)

    def tilt_term_mm(self, theta_deg):
        """The tilt's share of the deviation with this profile's lever: :func:`tilt_term_mm` (mm)."""
        return tilt_term_mm(theta_deg, self.lever_mm)

    def to_dict(self) -> dict[str, float | str | list[float]]:
        """The device's numbers ``{key: value}`` in SPEC §6 order (TOML keys, JSON-ready, lists for lists).

        The ``[tolerances]`` table is not among them (a policy is trained for the device, not for the
        parts' tolerances): it is ``tolerances.to_dict()``.
        """
        return {
            field.name: list(value) if field.name in LIST_KEYS else value
            for field in dataclasses.fields(self)
            if field.name not in TABLE_KEYS
            for value in (getattr(self, field.name),)
        }

    @classmethod
    def from_mapping(
        cls, data: Mapping[str, Any], source: str = "profile", folder: Path | None = None
    ) -> "DeviceProfile":
        """Build a validated profile from a ``{key: number}`` mapping.

        Parameters
        ----------
        data : mapping
            The SPEC §6 keys (those of :data:`OPTIONAL_DEFAULTS` may be missing), each an int or
            float (not a bool), ``contact_model`` a string, ``contact_planes_mm`` a list of numbers
            (missing: ``[0, −lever_mm]``).
        source : str
            What the messages start with: the file name, or e.g. ``"weights.pt: profile"``.
        folder : Path, optional
            What a relative ``fe_table`` is resolved against (the profile file's folder; default the
            working directory).

        Raises
        ------
        InputError
            ``"<source>: key '<key>': ..."`` for a missing, unknown, mistyped or invalid key.
        """
        names = [field.name for field in dataclasses.fields(cls) if field.name not in TABLE_KEYS]
        tolerances = None
        if TOLERANCES_KEY in data:
            tolerances = PartTolerances.from_mapping(data[TOLERANCES_KEY], source)
        geometry = _geometry_table(data[GEOMETRY_KEY], source) if GEOMETRY_KEY in data else None
        scanner = ScannerSpec.from_mapping(data.get(SCANNER_KEY, {}), source)
        actuator = ActuatorErrors.from_mapping(data.get(ACTUATOR_KEY, {}), f"{source}: key '{ACTUATOR_KEY}")
        fe_table = _fe_table_path(data[FE_TABLE_KEY], source, folder) if FE_TABLE_KEY in data else None
        data = {key: value for key, value in data.items() if key not in TABLE_KEYS}
        for key in data:
            if key not in names:
                raise InputError(
                    f"{source}: key '{key}': unknown key (expected one of "
                    f"{', '.join(names + list(TABLE_KEYS))})"
                )
        data = {**OPTIONAL_DEFAULTS, **data}
        for key in names:
            if key not in data and key not in LIST_KEYS:
                raise InputError(f"{source}: key '{key}': missing")
            value = data.get(key)
            if key in TEXT_KEYS:
                if not isinstance(value, str):
                    raise InputError(
                        f"{source}: key '{key}': expected a string, got {type(value).__name__} {value!r}"
                    )
            elif key in LIST_KEYS:
                if value is not None and not (
                    isinstance(value, (list, tuple)) and all(map(is_number, value))
                ):
                    raise InputError(f"{source}: key '{key}': expected a list of numbers, got {value!r}")
            elif not is_number(value):
                raise InputError(
                    f"{source}: key '{key}': expected a number, got {type(value).__name__} {value!r}"
                )
        values = {key: data.get(key) if key in TEXT_KEYS + LIST_KEYS else float(data[key]) for key in names}
        # The scalar keys first: the default planes are derived from lever_mm, so a bad lever must be
        # reported as lever_mm, not as the contact_planes_mm it would spoil.
        _check_values(values, source)
        planes = values["contact_planes_mm"]
        values["contact_planes_mm"] = (
            _default_planes(values["lever_mm"]) if planes is None else [float(z) for z in planes]
        )
        _check_planes(values["contact_planes_mm"], source)
        return cls(
            **values,
            tolerances=tolerances,
            geometry=geometry,
            actuator=actuator,
            fe_table=fe_table,
            scanner=scanner,
        )


def _fe_table_path(value: Any, source: str, folder: Path | None) -> str:
    """``fe_table`` as a path string, a relative one resolved against ``folder`` (the file is read by the
    damage model, :meth:`planner.model.damage.DamageModel.from_profile`)."""
    if not isinstance(value, str) or not value.strip():
        raise InputError(
            f"{source}: key '{FE_TABLE_KEY}': expected a file name (a CSV d_b_mm,stress_mpa), got {value!r}"
        )
    path = Path(value)
    return str(path if path.is_absolute() or folder is None else folder / path)


def _geometry_table(data: Any, source: str) -> tuple[tuple[str, float], ...]:
    """The ``[geometry]`` table as ``(key, mm)`` pairs in :data:`GEOMETRY_KEYS` order: every key, each a
    positive finite number; errors read ``"<source>: key 'geometry.<key>': ..."``."""
    if not isinstance(data, Mapping):
        raise InputError(
            f"{source}: key '{GEOMETRY_KEY}': expected a table, got {type(data).__name__} {data!r}"
        )
    for key in data:
        if key not in GEOMETRY_KEYS:
            raise InputError(
                f"{source}: key '{GEOMETRY_KEY}.{key}': unknown key (expected one of "
                f"{', '.join(GEOMETRY_KEYS)})"
            )
    pairs = []
    for key in GEOMETRY_KEYS:
        value = data.get(key)
        if key not in data:
            raise InputError(f"{source}: key '{GEOMETRY_KEY}.{key}': missing")
        if not is_number(value) or not math.isfinite(float(value)) or float(value) <= 0.0:
            raise InputError(
                f"{source}: key '{GEOMETRY_KEY}.{key}': expected a positive number (mm), got {value!r}"
            )
        pairs.append((key, float(value)))
    return tuple(pairs)


def load_profile(path: str | Path | None = None) -> DeviceProfile:
    """Read and validate a device profile TOML file.

    Parameters
    ----------
    path : str or Path, optional
        The TOML file, or the name of a shipped profile (``"default"``, ``"paper"``; a file of
        that name is read as ``./default``); ``None`` reads ``default``.

    Returns
    -------
    DeviceProfile

    Raises
    ------
    InputError
        One line starting with the file name: unreadable file, invalid TOML, or a bad key.
    """
    if path is None or str(path) in SHIPPED_PROFILES:
        source = SHIPPED_PROFILES["default" if path is None else str(path)]
        raw = resources.files("metrology").joinpath(PROFILES_FOLDER).joinpath(source).read_bytes()
    else:
        source = str(path)
        raw = read_input(path, "device profile (TOML)")
    try:
        data = tomllib.loads(strip_bom(raw, source).decode("utf-8"))
    except (ValueError, RecursionError) as err:  # bad UTF-8 or TOML, a 5000-digit integer, deep nesting
        raise InputError(f"{source}: not a valid TOML file: {str(err)[:200]}") from None
    folder = None if path is None or str(path) in SHIPPED_PROFILES else Path(path).parent
    return DeviceProfile.from_mapping(data, source, folder)


@functools.cache
def default_profile() -> DeviceProfile:
    """The shipped ``default`` profile (read once; a frozen profile can be shared).

    The defaults of metrology's API (nominal radii, lever) come from here, so no device number is
    typed twice.
    """
    return load_profile()


def tilt_term_mm(theta_deg, lever_mm):
    """The tilt's share of the deviation, ``lever_mm · sin θ`` (Eq. 5), the one place it is computed.

    Parameters
    ----------
    theta_deg : float or (n,) float, degrees
        Tilt between the axes.
    lever_mm : float, mm
        The lever ``d`` of Eq. 5.

    Returns
    -------
    float or (n,) float, mm
    """
    return lever_mm * np.sin(np.radians(theta_deg))


def _default_planes(lever_mm: float) -> list[float]:
    """SPEC §5's contact planes when a profile names none: the mating plane and ``d`` behind it (mm)."""
    return [0.0, -float(lever_mm)]


def _check_planes(planes, source: str) -> None:
    """Raise InputError unless ``planes`` holds ≥ 2 finite positions, not all equal (mm)."""

    def fail(message: str) -> None:
        raise InputError(f"{source}: key 'contact_planes_mm': {message}")

    if not all(map(is_number, planes)):
        fail(f"expected a list of numbers, got {list(planes)!r}")
    if len(planes) < 2:
        fail(f"needs at least two contact planes, got {len(planes)}")
    if not all(math.isfinite(z) for z in planes):
        fail(f"must be finite, got {list(planes)!r}")
    if max(planes) == min(planes):
        fail(f"needs two distinct axial positions (the tilt acts over their span), got {list(planes)!r}")


def _ceil_count(ratio: float) -> int:
    """``ceil(ratio)``, forgiving round-off: 40.000000000001 moves are 40 moves."""
    return int(math.ceil(ratio - 1e-9))


def _max_safe_d_b_mm(values: Mapping[str, float]) -> float:
    """:attr:`DeviceProfile.max_safe_d_b_mm` from a dict of (already positive, finite) values."""
    if values["max_p_damage"] >= 1.0:
        return values["d_bmax_mm"]
    stress_limit = values["strength_mean_mpa"] + values["strength_std_mpa"] * NormalDist().inv_cdf(
        values["max_p_damage"]
    )
    slope = (values["stress_at_dbmax_mpa"] - values["stress_at_zero_mpa"]) / values["d_bmax_mm"]
    return min(values["d_bmax_mm"], (stress_limit - values["stress_at_zero_mpa"]) / slope)


def _check_values(values: Mapping[str, float], source: str) -> None:
    """Raise InputError for the first value that makes the profile unusable: the contact model, each
    number on its own, then the numbers against each other."""

    def fail(key: str, message: str) -> None:
        raise InputError(f"{source}: key '{key}': {message}")

    if values["contact_model"] not in CONTACT_MODELS:
        fail(
            "contact_model",
            f"expected one of {', '.join(map(repr, CONTACT_MODELS))}, got {values['contact_model']!r}",
        )
    numbers = {key: value for key, value in values.items() if key not in TEXT_KEYS + LIST_KEYS}
    _check_each_number(numbers, fail)
    _check_relations(numbers, fail)


def _check_each_number(values: Mapping[str, float], fail) -> None:
    """``fail(key, message)`` (which raises) for the first of the profile's numbers out of its own range:
    each finite; ``max_p_damage`` in (0, 1], ``contact_start`` in (0, 1), ``fixture_max_tilt_deg`` in
    (0, 90), ``form_prior_mm`` ≥ 0 and every other length and stress positive."""
    for key, value in values.items():
        if not math.isfinite(value):
            fail(key, f"must be finite, got {value}")
    if not 0.0 < values["max_p_damage"] <= 1.0:
        fail("max_p_damage", f"must lie in (0, 1], got {values['max_p_damage']}")
    if values["form_prior_mm"] < 0.0:
        fail("form_prior_mm", f"must not be negative (0 declares ideal parts), got {values['form_prior_mm']}")
    if not 0.0 < values["fixture_max_tilt_deg"] < 90.0:
        fail(
            "fixture_max_tilt_deg",
            f"must lie strictly between 0 and 90, got {values['fixture_max_tilt_deg']}",
        )
    positive = [key for key in values if key.endswith(("_mm", "_mpa")) and key != "form_prior_mm"]
    for key in positive:
        if values[key] <= 0.0:
            fail(key, f"must be positive, got {values[key]}")
    if not 0.0 < values["contact_start"] < 1.0:
        fail("contact_start", f"must lie strictly between 0 and 1, got {values['contact_start']}")


def _check_relations(values: Mapping[str, float], fail) -> None:
    """``fail(key, message)`` (which raises) for the first of the profile's numbers, each valid on its
    own, that contradicts another or leaves no pose a safe path."""
    if values["outer_radius_mm"] <= values["inner_radius_mm"]:
        fail(
            "outer_radius_mm",
            f"must exceed inner_radius_mm ({values['inner_radius_mm']}), got {values['outer_radius_mm']}",
        )
    if values["axial_step_mm"] > values["insertion_mm"]:
        fail(
            "axial_step_mm",
            f"must not exceed insertion_mm ({values['insertion_mm']}), got {values['axial_step_mm']}",
        )
    if values["lateral_step_mm"] > values["capture_range_mm"]:
        fail(
            "lateral_step_mm",
            f"must not exceed capture_range_mm ({values['capture_range_mm']}), "
            f"got {values['lateral_step_mm']}",
        )
    if values["d_bmax_mm"] > values["capture_range_mm"]:
        fail(
            "d_bmax_mm",
            f"must not exceed capture_range_mm ({values['capture_range_mm']}), got {values['d_bmax_mm']}",
        )
    # A pose is correctable only to within half a lateral step; if that residual alone
    # reaches d_bmax, no pose at all has a safe path.
    if values["lateral_step_mm"] / 2.0 >= values["d_bmax_mm"]:
        fail(
            "lateral_step_mm",
            f"half a step ({values['lateral_step_mm'] / 2.0}) must be below d_bmax_mm "
            f"({values['d_bmax_mm']}): no pose could be assembled safely",
        )
    if values["stress_at_dbmax_mpa"] <= values["stress_at_zero_mpa"]:
        fail(
            "stress_at_dbmax_mpa",
            f"must exceed stress_at_zero_mpa ({values['stress_at_zero_mpa']}): stress grows with deviation",
        )
    if _max_safe_d_b_mm(values) <= values["lateral_step_mm"] / 2.0:
        fail(
            "max_p_damage",
            f"{values['max_p_damage']} allows no deviation beyond half a lateral step "
            f"({values['lateral_step_mm'] / 2.0} mm): no pose could be assembled safely",
        )
