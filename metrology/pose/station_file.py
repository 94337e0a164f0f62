"""The station file (``oring.station/1``): a station's calibration on a certified master pair (ISO 15530-3).

ISO 15530-3's substitution method measures a calibrated master like the work piece, on the same station,
the same way, and takes what the master's measurements are off its certificate as the station's bias. A
work piece measured the same way then has the bias taken off and the uncertainty

    u² = u_p² + u_b² + u_cal² + u_w²

with ``u_p`` the reproducibility (the standard deviation over the master's scans), ``u_b = u_p/√n`` the
bias estimate's own uncertainty, ``u_cal`` the certificate's standard uncertainty (``U/2``) and ``u_w`` the
work piece's own terms (its points, its unseen form, its temperature: the rest of the budget). The master
scans' spread holds their points' own scatter, which a work piece's budget states for itself (its
``points`` term, from its own cloud): the station adds of ``u_p²`` only what is beyond the masters' own
points covariance (``u_p² − u_points²``, its negative part dropped), so the noise is not counted twice.
The bias is that of one estimator: the file keeps the form prior the masters were measured with
(:mod:`metrology.station`), and a work piece measured under another is warned about. The bias
holds only for the view it was measured in — a triangulation scanner's bias depends on the incidence — so
the file keeps each part's view (arc, its middle's azimuth and the sensor's position, assembly frame), and
a work piece seen otherwise is warned about.

:func:`parse_station` reads a file (every field checked, one line naming the file and the key);
:func:`station_text` writes one (TOML, fixed key order and digits: the same calibration gives the same
bytes); :meth:`StationCalibration.correct` takes the bias off a pose and adds the station's covariance.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from dataclasses import dataclass

import numpy as np
import tomllib

from metrology.foundation.files import InputError, read_input, strip_bom
from metrology.pose.relative import RelativePose, offset_direction_deg, scalar_sigmas
from metrology.pose.scanner_terms import View

STATION_SCHEMA = "oring.station/1"
#: A work piece's view differs from the calibrated one beyond any of these (its bias may then differ).
VIEW_ARC_TOLERANCE_DEG = 15.0
VIEW_CENTRE_TOLERANCE_DEG = 10.0
VIEW_SENSOR_TOLERANCE_MM = 10.0
#: From this arc up a band is seen all round: its arc has no middle to compare.
FULL_BAND_ARC_DEG = 350.0
#: Fewest master scans a station file may hold: a standard deviation of fewer is known to no better than
#: ±50 % (ISO 15530-3 asks for 20 measurements; `oring calibrate` says so below that).
MIN_STATION_SCANS = 4
#: A part declared ideal whose cylindricity exceeds the masters' mean by this many of their standard
#: deviations shows form they did not (ideal work pieces on the station bench: at most 2.6).
FORM_BEYOND_MASTERS_SD = 4.0
#: The least spread that judgement takes (mm): a standard deviation of 4 or 5 scans may be a third of its own.
FORM_SPREAD_FLOOR_MM = 0.001
#: ISO 15530-3's number of measurements of the master.
ISO_MASTER_SCANS = 20
#: Pose quantities of the station file, in the covariance's order.
POSE_LAYOUT = ("offset_x_mm", "offset_y_mm", "tilt_x", "tilt_y")
ROLES = ("inner", "outer")


@dataclass(frozen=True)
class StationCalibration:
    """A station's calibration (see the module's notes). Vectors in the assembly frame.

    Attributes
    ----------
    bias_pose : (4,) float
        Measured − certified (offset x, y mm; tilt x, y) of the master pair.
    bias_radius_mm : dict role → float, mm
        Measured − certified radius of each master part (at 20 °C).
    reproducibility_pose : (4, 4) float
        Covariance of (offset, tilt) over the master scans (``u_p²``).
    reproducibility_radius_mm : dict role → float, mm
        Standard deviation of each radius over the master scans.
    points_pose : (4, 4) float
        The masters' own points' covariance of (offset, tilt), their mean over the scans (``u_points²``;
        zeros in a file that states none: all of ``u_p²`` is then added).
    points_radius_mm : dict role → float, mm
        The masters' own points' standard uncertainty of each radius (RMS over the scans).
    certificate_u : dict
        The certificate's standard uncertainties (``U/2``): ``d_a_mm``, ``theta_deg``, ``inner_radius_mm``,
        ``outer_radius_mm``.
    scans : int
        Master scan pairs measured, n.
    form_prior_mm : float or None, mm
        The form prior the masters were measured with (None: a file that does not state it).
    cylindricity_mm : dict role → (mean, standard deviation) mm, or None
        The masters' cylindricity over the scans: the station's own pattern on an ideal part (None: a file
        that does not state it).
    views : dict role → View
    temperature_c : float
    date : str
    certificate, certificate_sha256, source : str
        The certificate's name and digest; the station file's own name (for messages).
    sha256 : str
        The station file's digest (pose.json cites it).
    """

    bias_pose: np.ndarray
    bias_radius_mm: dict
    reproducibility_pose: np.ndarray
    reproducibility_radius_mm: dict
    certificate_u: dict
    scans: int
    views: dict
    temperature_c: float
    date: str
    certificate: str
    certificate_sha256: str
    source: str = "station.toml"
    sha256: str = ""
    points_pose: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((4, 4)))
    points_radius_mm: dict = dataclasses.field(default_factory=lambda: dict.fromkeys(ROLES, 0.0))
    form_prior_mm: float | None = None
    cylindricity_mm: dict | None = None

    def pose_covariance(self) -> np.ndarray:
        """The (4, 4) covariance the station adds to a work piece's pose: ``u_p² − u_points²`` (its positive
        part: the work piece states its own points), ``u_b² = u_p²/n`` and ``u_cal²``."""
        u_tilt = math.sin(math.radians(self.certificate_u["theta_deg"]))
        certificate = np.diag([self.certificate_u["d_a_mm"] ** 2] * 2 + [u_tilt**2] * 2)
        beyond_points = _positive_part(self.reproducibility_pose - self.points_pose)
        return beyond_points + self.reproducibility_pose / self.scans + certificate

    def radius_variance(self, role: str) -> float:
        """The variance (mm²) the station adds to a work piece's radius of ``role`` (as the pose's)."""
        spread = self.reproducibility_radius_mm[role] ** 2
        beyond_points = max(spread - self.points_radius_mm[role] ** 2, 0.0)
        return beyond_points + spread / self.scans + self.certificate_u[f"{role}_radius_mm"] ** 2

    def estimator_warnings(self, form_priors_mm: dict) -> tuple[str, ...]:
        """A warning for each part measured under another form prior than the masters (``{role: mm}``)."""
        if self.form_prior_mm is None:
            return ()
        return tuple(
            f"{role}: measured with a form prior of {prior:g} mm, the station's masters with "
            f"{self.form_prior_mm:g} mm: the bias in {self.source} holds for the estimator it was "
            "measured with"
            for role in ROLES
            if not math.isclose(prior := float(form_priors_mm[role]), self.form_prior_mm, abs_tol=1e-9)
        )

    def correct(self, pose: RelativePose) -> RelativePose:
        """``pose`` with the bias taken off its offset and tilt and the station's covariance added."""
        offset = np.asarray(pose.offset_mm, float) - self.bias_pose[:2]
        tilt = np.asarray(pose.tilt, float) - self.bias_pose[2:]
        covariance = np.asarray(pose.covariance, float) + self.pose_covariance()
        d_a = float(np.linalg.norm(offset))
        sin_theta = min(float(np.linalg.norm(tilt)), 1.0)
        theta = math.asin(sin_theta)
        sigma_d_a, sigma_theta, sigma_d_b = scalar_sigmas(covariance, offset, tilt, pose.lever_mm, theta)
        return dataclasses.replace(
            pose,
            d_a_mm=d_a,
            theta_deg=math.degrees(theta),
            d_b_mm=d_a + pose.lever_mm * sin_theta,
            offset_mm=offset,
            direction_deg=offset_direction_deg(offset),
            tilt=tilt,
            sigma_d_a_mm=sigma_d_a,
            sigma_theta_deg=math.degrees(sigma_theta),
            sigma_d_b_mm=sigma_d_b,
            covariance=0.5 * (covariance + covariance.T),
        )

    def view_warnings(self, views: dict) -> tuple[str, ...]:
        """A warning for each part whose ``views[role]`` is not the calibrated one."""
        return tuple(
            f"{role}: seen otherwise than at calibration ({why}): the station's bias in {self.source} "
            "may not hold"
            for role in ROLES
            if (why := _view_difference(views[role], self.views[role]))
        )

    def form_beyond_masters(self, role: str, cylindricity_mm: float) -> str:
        """Why a part declared ideal, measured as the masters were, shows form they did not (empty: it
        does not): its cylindricity beyond the masters' mean by :data:`FORM_BEYOND_MASTERS_SD` of their
        spread (at least :data:`FORM_SPREAD_FLOOR_MM`: 4 or 5 scans know a spread loosely)."""
        if self.cylindricity_mm is None:
            return ""
        mean_mm, spread_mm = self.cylindricity_mm[role]
        if cylindricity_mm <= mean_mm + FORM_BEYOND_MASTERS_SD * max(spread_mm, FORM_SPREAD_FLOOR_MM):
            return ""
        return (
            f"cylindricity {cylindricity_mm:.4f} mm, beyond the station's masters' {mean_mm:.4f} ± "
            f"{spread_mm:.4f} mm ({self.source}): the part carries form the profile declares it has not "
            "(form_prior_mm 0), which a one-sided view takes for an offset, and the station's bias holds for "
            "an ideal part; state its form ([tolerances] cylindricity_mm or form_prior_mm) and calibrate "
            "the station with it"
        )

    def document(self) -> dict:
        """pose.json's ``station`` object for a calibrated measurement."""
        return {
            "calibrated": True,
            "file": self.source,
            "sha256": self.sha256,
            "date": self.date,
            "scans": self.scans,
            "certificate": self.certificate,
            "bias": {
                "offset_mm": [_mm(v) for v in self.bias_pose[:2]],
                "tilt": [_unit(v) for v in self.bias_pose[2:]],
                **{f"{role}_radius_mm": _mm(self.bias_radius_mm[role]) for role in ROLES},
            },
        }


def _positive_part(matrix: np.ndarray) -> np.ndarray:
    """A symmetric matrix with its negative eigenvalues dropped (the nearest covariance)."""
    values, vectors = np.linalg.eigh(0.5 * (matrix + matrix.T))
    return (vectors * np.maximum(values, 0.0)) @ vectors.T


def _view_difference(view: View, calibrated: View) -> str:
    """Why ``view`` is not ``calibrated`` (empty: it is the same, within the tolerances)."""
    if abs(view.arc_deg - calibrated.arc_deg) > VIEW_ARC_TOLERANCE_DEG:
        return f"arc {view.arc_deg:.0f}°, calibrated {calibrated.arc_deg:.0f}°"
    turn = abs((view.arc_centre_deg - calibrated.arc_centre_deg + 180.0) % 360.0 - 180.0)
    full_band = min(view.arc_deg, calibrated.arc_deg) >= FULL_BAND_ARC_DEG
    if turn > VIEW_CENTRE_TOLERANCE_DEG and not full_band:
        return f"arc centred at {view.arc_centre_deg:.0f}°, calibrated at {calibrated.arc_centre_deg:.0f}°"
    if view.sensor_mm is not None and calibrated.sensor_mm is not None:
        moved = float(np.linalg.norm(np.subtract(view.sensor_mm, calibrated.sensor_mm)))
        if moved > VIEW_SENSOR_TOLERANCE_MM:
            return f"sensor {moved:.0f} mm from its calibrated position"
    return ""


def _mm(value: float) -> float:
    return round(float(value), 6) + 0.0


def _unit(value: float) -> float:
    return round(float(value), 9) + 0.0


def _number(table: dict, key: str, where: str, *, low: float | None = None) -> float:
    value = table.get(key) if isinstance(table, dict) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: key '{key}': expected a finite number, got {value!r}")
    if low is not None and value < low:
        raise InputError(f"{where}: key '{key}': must not be below {low:g}, got {value!r}")
    return float(value)


def _vector(table: dict, key: str, where: str, length: int) -> np.ndarray:
    value = table.get(key) if isinstance(table, dict) else None
    if not (isinstance(value, list) and len(value) == length):
        raise InputError(f"{where}: key '{key}': expected {length} numbers, got {value!r}")
    return np.array([_number({key: v}, key, where) for v in value])


def _table(data: dict, key: str, where: str) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise InputError(f"{where}: key '{key}': missing table")
    return value


def _view(table: dict, where: str) -> View:
    sensor = table.get("sensor_mm")
    return View(
        arc_deg=_number(table, "arc_deg", where, low=0.0),
        arc_centre_deg=_number(table, "arc_centre_deg", where) % 360.0,
        sensor_mm=None if sensor is None else tuple(_vector(table, "sensor_mm", where, 3)),
    )


def parse_station(raw: bytes, source: str) -> StationCalibration:
    """Read a station file's bytes; every problem is an InputError ``"<source>: key '<key>': ..."``."""
    try:
        data = tomllib.loads(strip_bom(raw, source).decode("utf-8"))
    except (ValueError, RecursionError) as err:
        raise InputError(f"{source}: not a valid TOML file: {str(err)[:200]}") from None
    if data.get("schema") != STATION_SCHEMA:
        raise InputError(f"{source}: key 'schema': expected {STATION_SCHEMA!r}, got {data.get('schema')!r}")
    scans = data.get("scans")
    if isinstance(scans, bool) or not isinstance(scans, int) or scans < MIN_STATION_SCANS:
        raise InputError(
            f"{source}: key 'scans': expected a whole number of master scans ≥ {MIN_STATION_SCANS}, "
            f"got {scans!r}"
        )
    bias, spread = _table(data, "bias", source), _table(data, "reproducibility", source)
    cert = _table(data, "certificate_u", source)
    views = _table(data, "view", source)
    covariance = _covariance(spread, "pose_covariance", source)
    points = (
        _covariance(spread, "points_pose_covariance", source)
        if "points_pose_covariance" in spread
        else np.zeros((4, 4))
    )
    return StationCalibration(
        bias_pose=np.concatenate([_vector(bias, "offset_mm", source, 2), _vector(bias, "tilt", source, 2)]),
        bias_radius_mm={role: _number(bias, f"{role}_radius_mm", source) for role in ROLES},
        reproducibility_pose=covariance,
        reproducibility_radius_mm={
            role: _number(spread, f"{role}_radius_mm", source, low=0.0) for role in ROLES
        },
        certificate_u={
            key: _number(cert, key, source, low=0.0)
            for key in ("d_a_mm", "theta_deg", "inner_radius_mm", "outer_radius_mm")
        },
        scans=scans,
        views={role: _view(_table(views, role, source), f"{source}: view.{role}") for role in ROLES},
        temperature_c=_number(data, "temperature_c", source),
        date=str(data.get("date", "")),
        certificate=str(data.get("certificate", "")),
        certificate_sha256=str(data.get("certificate_sha256", "")),
        source=source,
        sha256=hashlib.sha256(raw).hexdigest(),
        points_pose=points,
        points_radius_mm={
            role: _number(spread, f"points_{role}_radius_mm", source, low=0.0)
            if f"points_{role}_radius_mm" in spread
            else 0.0
            for role in ROLES
        },
        form_prior_mm=_number(data, "form_prior_mm", source, low=0.0) if "form_prior_mm" in data else None,
        cylindricity_mm=_cylindricity(data, source),
    )


def _cylindricity(data: dict, source: str) -> dict | None:
    """``[form]``'s ``<role>_cylindricity_mm = [mean, standard deviation]`` (None: a file without it)."""
    if "form" not in data:
        return None
    form = _table(data, "form", source)
    out = {}
    for role in ROLES:
        mean_mm, spread_mm = _vector(form, f"{role}_cylindricity_mm", f"{source}: form", 2)
        if mean_mm < 0 or spread_mm < 0:
            raise InputError(f"{source}: key 'form.{role}_cylindricity_mm': must not be negative")
        out[role] = (float(mean_mm), float(spread_mm))
    return out


def _covariance(spread: dict, key: str, source: str) -> np.ndarray:
    """``reproducibility.<key>``: 4 rows of 4 numbers, symmetric and positive semi-definite."""
    rows = spread.get(key)
    if not (isinstance(rows, list) and len(rows) == 4):
        raise InputError(
            f"{source}: key 'reproducibility.{key}': expected 4 rows of 4 numbers ({', '.join(POSE_LAYOUT)})"
        )
    covariance = np.stack([_vector({"c": row}, "c", f"{source}: reproducibility.{key}", 4) for row in rows])
    if not np.allclose(covariance, covariance.T, rtol=1e-3, atol=1e-15) or np.linalg.eigvalsh(
        0.5 * (covariance + covariance.T)
    ).min() < -1e-3 * max(float(np.abs(covariance).max()), 1e-300):
        raise InputError(f"{source}: key 'reproducibility.{key}': not a covariance")
    return 0.5 * (covariance + covariance.T)


def read_station(path) -> StationCalibration:
    """:func:`parse_station` of the file at ``path`` (``--station FILE``)."""
    return parse_station(read_input(path, "station file (TOML)"), str(path))


def as_station(value) -> StationCalibration | None:
    """A station calibration given as itself, as a path (read), or None."""
    return read_station(value) if isinstance(value, (str, os.PathLike)) else value


def _toml_value(value) -> str:
    """One TOML value: a float (its shortest repr: the caller rounds), an int, a string, or a list of them."""
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value) + 0.0)


def station_text(sections: list[tuple[str | None, str, dict]]) -> str:
    """TOML text of ``(table or None, comment, {key: value})`` sections, in the order given."""
    lines = []
    for table, comment, values in sections:
        if lines:
            lines.append("")
        if comment:
            lines += [f"# {line}" for line in comment.splitlines()]
        if table:
            lines.append(f"[{table}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in values.items()]
    return "\n".join(lines) + "\n"
