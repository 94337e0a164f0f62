"""pose.json (``oring.pose/1``, SPEC §3): the writer and the reader, one schema beside the other.

:func:`pose_document` writes a :class:`metrology.pose.relative.RelativePose` and its fits (rounded, keys in
a stable order: same inputs, same bytes); :func:`read_pose` reads one back for the planner, each field
checked against its range (:func:`check_pose_values`, shared with the typed pose) and the others.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.cylindricity import FILTER, METHOD
from metrology.fitting.form_terms import FormTerms, form_terms
from metrology.fitting.result import CylinderFit
from metrology.foundation.files import InputError, json_text, read_input, strip_bom
from metrology.foundation.numbers import (
    DEG_DECIMALS,
    MM_DECIMALS,
    UNIT_DECIMALS,
    is_number,
    rounded,
    rounded_list,
    uncertainty,
)
from metrology.foundation.profile import tilt_term_mm
from metrology.pose.budget import budget_disagreement
from metrology.pose.form_field import FormFieldRecord, fit_form_field_document, read_form_field
from metrology.pose.relative import RelativePose, sigma_disagreement
from metrology.reading.io import UNITS_TO_MM

POSE_SCHEMA = "oring.pose/1"


def pose_document(pose: RelativePose, *, version: str, settings: dict | None = None) -> dict:
    """The ``oring.pose/1`` document (SPEC §3) for a pose and the two fits it came from (``pose.inner_fit``,
    ``pose.outer_fit``: oriented along the insertion direction by
    :func:`metrology.pose.relative.relative_pose`).

    Numbers are rounded (1 nm, 1e-9 for unit vectors, 1e-7°) so equal inputs give equal bytes.
    """
    inner, outer = pose.inner_fit, pose.outer_fit
    mm = lambda x: rounded(x, MM_DECIMALS)
    doc = {
        "schema": POSE_SCHEMA,
        "oring_version": version,
        "units": {"length": "mm", "angle": "deg"},
        "inner": fit_document(inner),
        "outer": fit_document(outer),
        "mating_plane_point_mm": rounded_list(pose.mating_plane_point_mm, MM_DECIMALS),
        "mating_plane": {
            "datum": pose.mating_plane.datum,
            "reference": pose.mating_plane.reference,
            "offset_mm": mm(pose.mating_plane.offset_mm),
            "point_mm": rounded_list(pose.mating_plane_point_mm, MM_DECIMALS),
            "normal": rounded_list(_oriented_normal(pose), UNIT_DECIMALS),
            "sigma_axial_mm": uncertainty(pose.mating_plane.sigma_axial_mm),
            "points": int(pose.mating_plane.n_points),
        },
        "d_a_mm": mm(pose.d_a_mm),
        "theta_deg": rounded(pose.theta_deg, DEG_DECIMALS),
        "lever_mm": mm(pose.lever_mm),
        "d_b_mm": mm(pose.d_b_mm),
        "offset_mm": rounded_list(pose.offset_mm, MM_DECIMALS),
        "direction_deg": rounded(pose.direction_deg, 4),
        "tilt": rounded_list(pose.tilt, UNIT_DECIMALS),
        "sigma": {
            "d_a_mm": uncertainty(pose.sigma_d_a_mm),
            "theta_deg": uncertainty(pose.sigma_theta_deg),
            "d_b_mm": uncertainty(pose.sigma_d_b_mm),
        },
        "covariance": [[uncertainty(value) for value in row] for row in _symmetric(pose.covariance)],
        "assembly_frame": {
            "origin_mm": rounded_list(pose.mating_plane_point_mm, MM_DECIMALS),
            "x": rounded_list(pose.frame[0], UNIT_DECIMALS),
            "y": rounded_list(pose.frame[1], UNIT_DECIMALS),
            "z": rounded_list(pose.frame[2], UNIT_DECIMALS),
        },
    }
    for name, fit in (("inner", inner), ("outer", outer)):  # each part's surface, for the planner
        doc[name]["form"]["field"] = fit_form_field_document(fit, pose.frame, pose.mating_plane_point_mm)
    doc["quality"] = {"credible": True, "warnings": list(pose.warnings)}
    if settings is not None:
        doc["settings"] = settings
    return doc


def fit_document(fit: CylinderFit) -> dict:
    """The pose.json per-part object (SPEC §3), also ``oring scan cylinder --json``.

    Plain floats rounded to fixed decimals (6 for mm and degrees, 9 for unit vectors; standard errors
    at 4 significant digits), keys in a fixed order, so the same fit always serialises to the same bytes.
    """
    return {
        "source": fit.source,
        "sha256": fit.sha256,
        "points": int(fit.n_points),
        "inliers": fit.n_inliers,
        "axis_point_mm": rounded_list(fit.cylinder.point, MM_DECIMALS),
        "axis_direction": rounded_list(fit.cylinder.direction, UNIT_DECIMALS),
        "radius_mm": rounded(fit.cylinder.radius, MM_DECIMALS),
        "rms_residual_mm": rounded(fit.rms_residual_mm, MM_DECIMALS),
        "form_error_mm": rounded(fit.form_error_mm, MM_DECIMALS),
        "cylindricity_mm": rounded(fit.cylindricity_mm, MM_DECIMALS)
        if math.isfinite(fit.cylindricity_mm)
        else None,
        "form": form_document(
            fit.form if fit.form is not None else form_terms(None), fit.form_fitted_jointly
        ),
        "arc_deg": rounded(fit.arc_deg, MM_DECIMALS),
        "axial_range_mm": rounded_list(fit.axial_range_mm, MM_DECIMALS),
        "convex": fit.convex,
        **({"method": fit.method} if fit.method != "robust" else {}),  # the default association goes unsaid
        "sigma": {
            "angle_deg": uncertainty(fit.sigma_angle_deg),
            "position_mm": uncertainty(fit.sigma_position_mm),
            "radius_mm": uncertainty(fit.sigma_radius_mm),
        },
        # The share of sigma that allows for form the scan cannot tell from an offset (already in sigma).
        "sigma_unseen_form": {
            "form_prior_mm": rounded(fit.form_prior_mm, MM_DECIMALS),
            **(
                {
                    "angle_deg": uncertainty(unseen.angle_deg),
                    "position_mm": uncertainty(unseen.position_mm),
                    "radius_mm": uncertainty(unseen.radius_mm),
                }
                if (unseen := fit.unseen_form_sigma) is not None
                else {}
            ),
        },
        "steps": [
            {
                "radius_mm": rounded(step.radius_mm, MM_DECIMALS),
                "axial_range_mm": rounded_list(step.axial_range_mm, MM_DECIMALS),
                "inliers": int(step.inliers),
                "rms_residual_mm": rounded(step.rms_residual_mm, MM_DECIMALS),
                "sigma_radius_mm": uncertainty(step.sigma_radius_mm),
            }
            for step in fit.steps
        ],
    }


def _symmetric(matrix) -> np.ndarray:
    """``matrix`` made exactly symmetric, so its mirrored entries round to the same digits."""
    matrix = np.asarray(matrix, dtype=np.float64)
    return 0.5 * (matrix + matrix.T)


def _oriented_normal(pose: RelativePose) -> np.ndarray:
    """The datum's normal, pointing along the insertion direction like the outer axis."""
    normal = np.asarray(pose.mating_plane.normal, dtype=np.float64)
    return normal if float(normal @ pose.frame[2]) >= 0 else -normal


#: Angle units a pose.json may declare, as factors to degrees
#: (lengths: :data:`metrology.reading.io.UNITS_TO_MM`).
POSE_ANGLE_TO_DEG = {"deg": 1.0, "rad": 180.0 / math.pi}
#: Mating-plane datums a pose.json may name (SPEC §3).
POSE_DATUMS = ("front_face", "bore_edge", "user")
#: Slack of the consistency checks between a pose's own fields. Lengths are written at 6 decimals
#: (0.5e-6 mm each), so e.g. ``d_b − (d_a + lever·sin θ)`` of an honest file stays within ~1e-6 mm;
#: an edited or corrupted field is off by far more.
POSE_LENGTH_TOLERANCE_MM = 3e-6
#: The same for dimensionless tilt components (written at 9 decimals) against ``sin θ``.
POSE_SIN_TOLERANCE = 1e-6
#: Relative slack of the covariance's symmetry and positive semi-definiteness: its rounding to
#: :data:`metrology.foundation.numbers.SIGMA_DIGITS` significant digits.
POSE_COVARIANCE_TOLERANCE = 1e-3
#: Names of the covariance's rows and columns, in order.
POSE_COVARIANCE_LAYOUT = ("offset_x_mm", "offset_y_mm", "tilt_x", "tilt_y")


class PoseFieldError(InputError):
    """One pose value is out of its range or missing; ``field`` names it (e.g. ``"theta_deg"``).

    An :class:`metrology.foundation.files.InputError` (exit 3) whose ``problem`` is the message without the
    file and field, so the command line can name its own option instead (exit 2).
    """

    def __init__(self, where: str | None, field: str, problem: str) -> None:
        super().__init__(f"{where}: field '{field}': {problem}" if where else f"{field}: {problem}")
        self.field, self.problem = field, problem


_FieldError = PoseFieldError


def check_pose_values(values: dict, *, where: str | None = None) -> dict:
    """Range-check the planner's pose numbers (SPEC §3), wherever they come from; return them clean.

    The one check shared by pose.json and the command line's ``--d-a-mm``/``--theta-deg`` flags:
    a tilt of 359.9° or 180° is a wrapped or flipped axis, not a small one, and is refused.

    Parameters
    ----------
    values : dict
        Any of ``d_a_mm``, ``lever_mm``, ``d_b_mm``, ``sigma_d_a_mm``, ``sigma_d_b_mm`` (mm),
        ``theta_deg``, ``sigma_theta_deg``, ``direction_deg`` (deg); mm and degrees already.
    where : str, optional
        The file the values came from, for the messages.

    Returns
    -------
    dict
        The same keys as floats; ``direction_deg`` wrapped to [0, 360).

    Raises
    ------
    PoseFieldError
        (an ``InputError``) naming the field: not a finite number, a negative length or σ, a zero
        lever, or ``θ`` outside ``[0, 90)``.
    """
    clean = {}
    for field, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _FieldError(where, field, f"expected a number, got {type(value).__name__} {value!r}")
        value = _finite_or_nan(value)
        if not math.isfinite(value):
            raise _FieldError(where, field, f"must be finite, got {value}")
        if field.endswith("_mm") and value < 0.0:
            raise _FieldError(where, field, f"must be ≥ 0, got {value}")
        if field == "lever_mm" and value == 0.0:
            raise _FieldError(where, field, "must be positive, got 0")
        if field == "theta_deg" and not 0.0 <= value < 90.0:
            raise _FieldError(
                where, field, f"must lie in [0, 90) degrees (the angle between two axes), got {value}"
            )
        if field == "sigma_theta_deg" and value < 0.0:
            raise _FieldError(where, field, f"must be ≥ 0, got {value}")
        clean[field] = value % 360.0 if field == "direction_deg" else value
    return clean


@dataclass(frozen=True)
class PoseRecord:
    """A pose.json as the planner uses it: validated, in mm and degrees (SPEC §3).

    Attributes
    ----------
    source : str
        The file it was read from.
    sha256 : str
        Digest of the file's bytes.
    d_a_mm, theta_deg, lever_mm, d_b_mm : float
        Offset at the mating plane (mm), tilt (deg, in [0, 90)), lever (mm), ``d_a + lever·sin θ`` (mm).
    direction_deg : float
        Direction of the offset in the assembly frame, deg in [0, 360).
    offset_mm : (2,) tuple of float, mm
        Inner axis minus outer axis in the mating plane, assembly frame (x, y); ``|offset| = d_a``.
    tilt : (2,) tuple of float
        Assembly-frame (x, y) of the inner axis direction; ``|tilt| = sin θ``.
    sigma_d_a_mm, sigma_theta_deg, sigma_d_b_mm : float
        Standard errors (mm, deg, mm), ≥ 0.
    covariance : (4, 4) tuple of tuple of float
        Of (offset x mm, offset y mm, tilt x, tilt y): symmetric, positive semi-definite.
    mating_plane_datum : str
        ``"front_face" | "bore_edge" | "user"``.
    mating_plane_point_mm : (3,) tuple of float, mm
        The datum's point, scanner frame.
    mating_plane_normal : (3,) tuple of float
        Its unit normal.
    mating_plane_sigma_axial_mm : float, mm
        The datum's axial standard error.
    warnings : tuple of str
        ``quality.warnings``: the geometry is usable but weak here.
    inner_form, outer_form : FormFieldRecord or None
        Each part's measured form (``form.field``, :mod:`metrology.pose.form_field`); None where the
        document carries none.
    """

    source: str
    sha256: str
    d_a_mm: float
    theta_deg: float
    lever_mm: float
    d_b_mm: float
    direction_deg: float
    offset_mm: tuple[float, float]
    tilt: tuple[float, float]
    sigma_d_a_mm: float
    sigma_theta_deg: float
    sigma_d_b_mm: float
    covariance: tuple[tuple[float, ...], ...]
    mating_plane_datum: str
    mating_plane_point_mm: tuple[float, float, float]
    mating_plane_normal: tuple[float, float, float]
    mating_plane_sigma_axial_mm: float
    warnings: tuple[str, ...]
    inner_form: FormFieldRecord | None = None
    outer_form: FormFieldRecord | None = None


def read_pose(path) -> PoseRecord:
    """Read and validate a pose.json (``oring.pose/1``) for the planner: :func:`pose_record` of its bytes.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    PoseRecord

    Raises
    ------
    metrology.foundation.files.InputError
        As :func:`pose_record`, or the file unreadable.
    """
    return parse_pose(read_input(path, "pose.json"), str(path))


def parse_pose(raw: bytes, where: str) -> PoseRecord:
    """:func:`pose_record` of a pose.json's bytes (UTF-8, a byte-order mark allowed), named ``where``."""
    try:
        document = json.loads(strip_bom(raw, where).decode("utf-8"))
    except (ValueError, RecursionError) as err:  # bad UTF-8, bad JSON, a 5000-digit integer, deep nesting
        raise InputError(f"{where}: not valid JSON ({str(err)[:200]})") from None
    return pose_record(document, where, sha256=hashlib.sha256(raw).hexdigest())


def pose_record(document, where: str, *, sha256: str | None = None) -> PoseRecord:
    """Validate a pose document (``oring.pose/1``, as :func:`pose_document` makes it) for the planner.

    Every field the planner uses is checked against its physical range (:func:`check_pose_values`)
    and against the others: ``d_b = d_a + lever·sin θ``, ``|offset| = d_a``, ``|tilt| = sin θ``,
    ``direction_deg`` = the offset's direction, the covariance symmetric and positive semi-definite, the
    σ fields and the budget's combined σ what it propagates to, the mating plane's normal a unit vector.
    ``units`` is honoured: lengths in m or in and angles in rad are converted to mm and degrees.

    Parameters
    ----------
    document : dict
        The parsed JSON.
    where : str
        Its name in messages (the file).
    sha256 : str, optional
        Digest of the file's bytes; default that of :func:`metrology.foundation.files.json_text` of
        ``document`` (the bytes ``oring scan fit`` writes for it).

    Raises
    ------
    metrology.foundation.files.InputError
        One line, ``"<where>: field '<field>': <problem>"`` (or ``"<where>: ..."``): not a JSON object,
        unknown schema or units, a field missing, mistyped, out of range or inconsistent, or
        ``quality.credible`` false ("pose was not measured credibly").
    """
    if not isinstance(document, dict):
        raise InputError(f"{where}: not a pose document (a JSON object is expected)")
    if document.get("schema") != POSE_SCHEMA:
        raise InputError(f"{where}: unknown schema {document.get('schema')!r} (expected {POSE_SCHEMA!r})")
    if sha256 is None:
        sha256 = hashlib.sha256(json_text(document).encode()).hexdigest()
    fields = _PoseFields(document, where)
    mm, deg = _unit_factors(fields)
    for part in ("inner", "outer"):
        fields.table(part)
    warnings = _credible_warnings(fields)
    pose = _pose_scalars(fields, mm, deg)
    offset = fields.vector(document, "offset_mm", 2) * mm
    tilt = fields.vector(document, "tilt", 2)
    covariance = _pose_covariance(fields, mm)

    plane = fields.table("mating_plane")
    datum = fields.text(plane, "mating_plane.datum")
    if datum not in POSE_DATUMS:
        raise _FieldError(
            where, "mating_plane.datum", f"expected one of {', '.join(POSE_DATUMS)}, got {datum!r}"
        )
    point = fields.vector(plane, "mating_plane.point_mm", 3) * mm
    normal = fields.vector(plane, "mating_plane.normal", 3)
    if abs(float(np.linalg.norm(normal)) - 1.0) > POSE_SIN_TOLERANCE:
        raise _FieldError(
            where, "mating_plane.normal", f"must be a unit vector, has length {np.linalg.norm(normal):.9g}"
        )
    sigma_axial = check_pose_values(
        {"sigma_axial_mm": fields.number(plane, "mating_plane.sigma_axial_mm") * mm}, where=where
    )["sigma_axial_mm"]
    _check_pose_consistency(pose, offset, tilt, where, tolerance_mm=POSE_LENGTH_TOLERANCE_MM * mm)
    # The planner decides from the covariance: a σ beside it (or a budget) that says otherwise is refused.
    bad = sigma_disagreement(pose, offset, tilt, covariance, POSE_LENGTH_TOLERANCE_MM * mm)
    if bad := bad or budget_disagreement(document):
        raise _FieldError(where, *bad)
    return PoseRecord(
        source=where,
        sha256=sha256,
        **pose,
        offset_mm=(float(offset[0]), float(offset[1])),
        tilt=(float(tilt[0]), float(tilt[1])),
        covariance=tuple(tuple(float(v) for v in row) for row in covariance),
        mating_plane_datum=datum,
        mating_plane_point_mm=tuple(float(v) for v in point),
        mating_plane_normal=tuple(float(v) for v in normal),
        mating_plane_sigma_axial_mm=sigma_axial,
        warnings=tuple(warnings),
        inner_form=read_form_field(document["inner"], where, "inner"),
        outer_form=read_form_field(document["outer"], where, "outer"),
    )


def _pose_scalars(fields: "_PoseFields", mm: float, deg: float) -> dict[str, float]:
    """The pose's numbers (d_a, θ, lever, d_b, direction, their σ) in mm and °, range-checked."""
    document, sigma = fields.document, fields.table("sigma")
    scalars = {
        "d_a_mm": fields.number(document, "d_a_mm") * mm,
        "theta_deg": fields.number(document, "theta_deg") * deg,
        "lever_mm": fields.number(document, "lever_mm") * mm,
        "d_b_mm": fields.number(document, "d_b_mm") * mm,
        "direction_deg": fields.number(document, "direction_deg") * deg,
        "sigma_d_a_mm": fields.number(sigma, "sigma.d_a_mm") * mm,
        "sigma_theta_deg": fields.number(sigma, "sigma.theta_deg") * deg,
        "sigma_d_b_mm": fields.number(sigma, "sigma.d_b_mm") * mm,
    }
    try:
        return check_pose_values(scalars, where=fields.where)
    except PoseFieldError as err:  # name the file's field: sigma.d_a_mm, not sigma_d_a_mm
        raise _FieldError(fields.where, err.field.replace("sigma_", "sigma.", 1), err.problem) from None


def _unit_factors(fields: "_PoseFields") -> tuple[float, float]:
    """``(mm, deg)``: the factors of the document's declared length and angle units."""
    units = fields.table("units")
    length_unit, angle_unit = fields.text(units, "units.length"), fields.text(units, "units.angle")
    if length_unit not in UNITS_TO_MM:
        raise _FieldError(
            fields.where,
            "units.length",
            f"unknown unit {length_unit!r} (expected one of {', '.join(UNITS_TO_MM)})",
        )
    if angle_unit not in POSE_ANGLE_TO_DEG:
        raise _FieldError(
            fields.where,
            "units.angle",
            f"unknown unit {angle_unit!r} (expected one of {', '.join(POSE_ANGLE_TO_DEG)})",
        )
    return UNITS_TO_MM[length_unit], POSE_ANGLE_TO_DEG[angle_unit]


def _credible_warnings(fields: "_PoseFields") -> list[str]:
    """``quality.warnings`` of a credible pose; a pose not measured credibly is refused with its reasons."""
    quality = fields.table("quality")
    credible = quality.get("credible")
    if not isinstance(credible, bool):
        raise _FieldError(fields.where, "quality.credible", f"expected true or false, got {_short(credible)}")
    warnings = quality.get("warnings")
    if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
        raise _FieldError(
            fields.where, "quality.warnings", f"expected a list of strings, got {_short(warnings)}"
        )
    if not credible:
        reasons = " ".join("; ".join(warnings).split())  # one line, whatever the warnings hold
        raise InputError(f"{fields.where}: pose was not measured credibly: {reasons or 'no reason given'}")
    return warnings


class _PoseFields:
    """Typed access to a pose document's fields; every failure names the file and the field."""

    def __init__(self, document: dict, where: str) -> None:
        self.document, self.where = document, where

    def table(self, key: str) -> dict:
        value = self.document.get(key)
        if value is None:
            raise _FieldError(self.where, key, "missing")
        if not isinstance(value, dict):
            raise _FieldError(self.where, key, f"expected an object, got {type(value).__name__}")
        return value

    def _get(self, container: dict, name: str):
        value = container.get(name.rsplit(".", 1)[-1])
        if value is None:
            raise _FieldError(self.where, name, "missing")
        return value

    def text(self, container: dict, name: str) -> str:
        value = self._get(container, name)
        if not isinstance(value, str):
            raise _FieldError(self.where, name, f"expected a string, got {_short(value)}")
        return value

    def number(self, container: dict, name: str) -> float:
        value = self._get(container, name)
        if not is_number(value) or not math.isfinite(_finite_or_nan(value)):
            raise _FieldError(self.where, name, f"must be a finite number, got {_short(value)}")
        return float(value)

    def vector(self, container: dict, name: str, length: int) -> np.ndarray:
        return self.vector_of(self._get(container, name), name, length)

    def vector_of(self, value, name: str, length: int) -> np.ndarray:
        if not isinstance(value, list) or len(value) != length:
            raise _FieldError(self.where, name, f"expected a list of {length} numbers, got {_short(value)}")
        for i, item in enumerate(value):
            if not is_number(item) or not math.isfinite(_finite_or_nan(item)):
                raise _FieldError(self.where, f"{name}[{i}]", f"must be a finite number, got {_short(item)}")
        return np.array(value, dtype=np.float64)


def _pose_covariance(fields: _PoseFields, mm: float) -> np.ndarray:
    """The 4×4 covariance in mm (offset) and unitless (tilt), checked symmetric and PSD."""
    rows = fields._get(fields.document, "covariance")
    if not isinstance(rows, list) or len(rows) != 4:
        raise _FieldError(
            fields.where, "covariance", f"expected 4 rows of 4 numbers ({', '.join(POSE_COVARIANCE_LAYOUT)})"
        )
    matrix = np.stack([fields.vector_of(row, f"covariance[{i}]", 4) for i, row in enumerate(rows)])
    scale = np.array([mm, mm, 1.0, 1.0])
    with np.errstate(over="ignore", invalid="ignore"):
        matrix = matrix * np.outer(scale, scale)
        if not np.all(np.isfinite(matrix)) or np.abs(matrix).max() > 1e150:
            raise _FieldError(
                fields.where, "covariance", "holds values too large to be a measurement's variances"
            )
    tolerance = POSE_COVARIANCE_TOLERANCE * max(float(np.abs(np.diag(matrix)).max()), 1e-300)
    if np.abs(matrix - matrix.T).max() > tolerance:
        raise _FieldError(fields.where, "covariance", "is not symmetric")
    lowest = float(np.linalg.eigvalsh(0.5 * (matrix + matrix.T)).min())
    if lowest < -tolerance:
        raise _FieldError(
            fields.where, "covariance", f"is not positive semi-definite (eigenvalue {lowest:.3g})"
        )
    return 0.5 * (matrix + matrix.T)


def _finite_or_nan(value) -> float:
    """``float(value)``, or NaN for an integer too large for a float (JSON allows 1e400 as an int)."""
    try:
        return float(value)
    except OverflowError:
        return math.nan


def _short(value) -> str:
    """``repr(value)``, cut to one readable line."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_pose_consistency(
    pose: dict, offset: np.ndarray, tilt: np.ndarray, where: str, *, tolerance_mm: float
) -> None:
    """Refuse a pose whose fields disagree with one another (an edited or corrupted file).

    ``tolerance_mm`` is the rounding slack of the file's own length unit, in mm (6 decimals of a metre
    are 1000× coarser than 6 decimals of a millimetre).
    """
    sin_theta = math.sin(math.radians(pose["theta_deg"]))
    expected_d_b = pose["d_a_mm"] + float(tilt_term_mm(pose["theta_deg"], pose["lever_mm"]))
    if abs(pose["d_b_mm"] - expected_d_b) > tolerance_mm:
        raise _FieldError(
            where, "d_b_mm", f"{pose['d_b_mm']} mm disagrees with d_a + lever·sin θ = {expected_d_b:.6f} mm"
        )
    offset_norm = float(np.linalg.norm(offset))
    if abs(offset_norm - pose["d_a_mm"]) > tolerance_mm:
        raise _FieldError(
            where, "offset_mm", f"has length {offset_norm:.6f} mm, but d_a_mm is {pose['d_a_mm']} mm"
        )
    tilt_norm = float(np.linalg.norm(tilt))
    if abs(tilt_norm - sin_theta) > POSE_SIN_TOLERANCE:
        raise _FieldError(where, "tilt", f"has length {tilt_norm:.9f}, but sin θ is {sin_theta:.9f}")
    if offset_norm > 0.0:
        # The direction of a short offset is uncertain in its rounding: allow what 3e-6 mm turns it by.
        allowed_deg = max(1e-3, math.degrees(tolerance_mm / offset_norm))
        actual = math.degrees(math.atan2(offset[1], offset[0])) % 360.0
        turn = abs((pose["direction_deg"] - actual + 180.0) % 360.0 - 180.0)
        if turn > allowed_deg:
            raise _FieldError(
                where,
                "direction_deg",
                f"{pose['direction_deg']}° disagrees with offset_mm's direction {actual:.4f}°",
            )


def form_document(terms: FormTerms, fitted_jointly: bool) -> dict:
    """The pose.json ``form`` object of a part: its dominant form terms, and how they and the cylindricity
    were obtained (plain floats at the fixed decimals of :mod:`metrology.foundation.numbers`)."""
    return {
        "taper_mm_per_mm": rounded(terms.taper_mm_per_mm, UNIT_DECIMALS),
        "barrel_mm": rounded(terms.barrel_mm, MM_DECIMALS),
        "harmonic_amplitudes_mm": {
            str(int(k)): rounded(a, MM_DECIMALS)
            for k, a in zip(terms.harmonic_orders, terms.harmonic_amplitudes_mm)
        },
        "method": terms.method,
        "fitted_jointly": bool(fitted_jointly),
        "cylindricity_method": METHOD,
        "filter": FILTER,
    }
