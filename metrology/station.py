"""Calibrate the station on a certified master pair (ISO 15530-3): the Python API behind ``oring calibrate``.

A master pair — a spigot and a bore of the work pieces' size, mounted coaxial, their diameters (and the
mount's residual offset and tilt) certified — is scanned repeatedly on the station, the way work pieces
are. Each scan pair is measured through the front door (:func:`metrology.measure_pair`); then

* the **bias**: the mean over the scans of the offset and tilt vectors (assembly frame) less the
  certified ones, and of each radius (at 20 °C) less the certified diameter / 2 (at 20 °C, from the
  certificate's temperature with the profile's expansion coefficients). The certificate states magnitudes
  (``d_a``, ``θ``): their vectors are taken along the measured mean's direction;
* the **reproducibility** ``u_p``: the standard deviation over the scans (their covariance for the pose);
* the bias estimate's own uncertainty ``u_b = u_p/√n`` and the certificate's ``u_cal = U/2`` (k = 2);
* the **view**: each part's arc, its middle's azimuth and the sensor's position in the assembly frame,
  averaged over the scans: a work piece seen otherwise is warned about;
* the temperature and the date (given, else the profile's part temperature and the newest scan file's
  modification date, UTC), so the same inputs give the same bytes.

:func:`calibrate_station` returns the station file's text; :func:`metrology.pose.station_file.parse_station`
reads it back.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import math
import os
from dataclasses import dataclass
from typing import Callable

import numpy as np
import tomllib

from metrology.foundation.files import InputError, package_version, read_input, strip_bom
from metrology.foundation.numbers import MM_DECIMALS, UNIT_DECIMALS, rounded, uncertainty
from metrology.foundation.profile import DeviceProfile, default_profile
from metrology.measure import PairMeasurement, form_prior_of, measure_pair
from metrology.pose.budget import UNSPLIT_FIT_PART, fit_parts, pose_shares
from metrology.pose.scanner_terms import REFERENCE_TEMPERATURE_C, View
from metrology.pose.station_file import (
    ISO_MASTER_SCANS,
    MIN_STATION_SCANS,
    STATION_SCHEMA,
    StationCalibration,
    parse_station,
    station_text,
)

#: The certificate's keys (SPEC §3), in ``[master]`` and, expanded (k = 2), in ``[master.U]``.
CERTIFICATE_KEYS = ("d_a_mm", "theta_deg", "inner_diameter_mm", "outer_diameter_mm", "temperature_c")
#: Fewest master scan pairs (ISO 15530-3 asks for 20 measurements; the station file's floor).
MIN_MASTER_SCANS = MIN_STATION_SCANS


@dataclass(frozen=True)
class Certificate:
    """A master pair's certificate: ``values`` and expanded uncertainties ``U`` (k = 2) by key, its digest."""

    values: dict
    expanded: dict
    source: str
    sha256: str


def read_certificate(path) -> Certificate:
    """Read and check a master certificate (TOML ``[master]``, ``[master.U]``); one-line errors name
    the key."""
    raw = read_input(path, "master certificate (TOML)")
    source = str(path)
    try:
        data = tomllib.loads(strip_bom(raw, source).decode("utf-8"))
    except (ValueError, RecursionError) as err:
        raise InputError(f"{source}: not a valid TOML file: {str(err)[:200]}") from None
    master = data.get("master")
    if not isinstance(master, dict):
        raise InputError(f"{source}: key 'master': missing table")
    expanded = master.get("U")
    if not isinstance(expanded, dict):
        raise InputError(f"{source}: key 'master.U': missing table (expanded uncertainties, k = 2)")
    values = {key: _certified(master, key, f"master.{key}", source) for key in CERTIFICATE_KEYS}
    uncertainties = {
        key: _certified(expanded, key, f"master.U.{key}", source, low=0.0)
        for key in CERTIFICATE_KEYS
        if key != "temperature_c" or key in expanded
    }
    for key in ("d_a_mm", "theta_deg"):
        if values[key] < 0:
            raise InputError(
                f"{source}: key 'master.{key}': a magnitude cannot be negative, got {values[key]}"
            )
    for key in ("inner_diameter_mm", "outer_diameter_mm"):
        if values[key] <= 0:
            raise InputError(f"{source}: key 'master.{key}': must be positive, got {values[key]}")
    if values["outer_diameter_mm"] <= values["inner_diameter_mm"]:
        raise InputError(f"{source}: key 'master.outer_diameter_mm': must exceed the inner diameter")
    return Certificate(values, uncertainties, source, hashlib.sha256(raw).hexdigest())


def _certified(table: dict, key: str, name: str, source: str, *, low: float | None = None) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{source}: key '{name}': expected a finite number, got {value!r}")
    if low is not None and value < low:
        raise InputError(f"{source}: key '{name}': must not be negative, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class StationResult:
    """``oring calibrate``'s result: the station file's ``text``, it read back, and each master
    measurement."""

    text: str
    calibration: StationCalibration
    measurements: tuple


def calibrate_station(
    pairs,
    certificate_path,
    *,
    profile: DeviceProfile | None = None,
    temperature_c: float | None = None,
    date: str | None = None,
    progress: Callable[[str], None] | None = None,
    output_name: str = "station.toml",
    **measure_options,
) -> StationResult:
    """Measure the master scan pairs and write the station's calibration (see the module's notes).

    Parameters
    ----------
    pairs : sequence of (inner_path, outer_path)
        The master's scan pairs, at least :data:`MIN_MASTER_SCANS`.
    certificate_path : str
        The master's certificate (``samples/master_certificate.toml`` documents the format).
    profile : DeviceProfile or None
        The device; its ``[scanner]`` expansion coefficients bring the radii to 20 °C.
    temperature_c : float or None
        The master's temperature when scanned (None: the profile's ``part_temperature_c``).
    date : str or None
        The calibration's date, ``YYYY-MM-DD`` (None: the newest scan file's modification date, UTC).
    progress : callable or None
        Called with a line per scan pair.
    output_name : str
        The station file's name, as work pieces' pose.json will cite it.
    **measure_options
        Passed to :func:`metrology.measure_pair` (units, nominal radii, seed, ...).

    Raises
    ------
    InputError
        Too few scans, an unreadable or invalid scan or certificate, a bad date.
    """
    pairs = [tuple(pair) for pair in pairs]
    if len(pairs) < MIN_MASTER_SCANS:
        raise InputError(
            f"{pairs[0][0] if pairs else 'calibrate'}: {len(pairs)} master scan pair(s): a calibration "
            f"needs at least {MIN_MASTER_SCANS} (ISO 15530-3 asks for 20 measurements)"
        )
    certificate = read_certificate(certificate_path)
    profile = default_profile() if profile is None else profile
    scanner = profile.scanner
    if temperature_c is not None:
        scanner = dataclasses.replace(scanner, part_temperature_c=float(temperature_c))
        profile = dataclasses.replace(profile, scanner=scanner)
    date = _calibration_date(date, [path for pair in pairs for path in pair])
    for line in _calibration_warnings(len(pairs), certificate) if progress is not None else ():
        progress(line)
    measurements = []
    for k, (inner, outer) in enumerate(pairs):
        if progress is not None:
            progress(f"master scan {k + 1}/{len(pairs)}: {inner}, {outer}")
        # The same estimator as the work pieces' under --station: no test of the master's form, whose
        # points show the station's own pattern (metrology.fitting.form.solve_with_form).
        measurements.append(measure_pair(inner, outer, profile=profile, form_test=False, **measure_options))
    sections = _sections(measurements, certificate, profile, date)
    text = station_text(sections)
    return StationResult(text, parse_station(text.encode(), output_name), tuple(measurements))


def _calibration_warnings(n_scans: int, certificate: Certificate) -> list[str]:
    """What the calibration cannot know well: too few scans for ``u_p``, and a master that is not coaxial
    (its certificate's ``d_a`` or ``θ`` beyond its own U), whose residual's direction is not certified."""
    lines = []
    if n_scans < ISO_MASTER_SCANS:
        lines.append(
            f"warning: {n_scans} master scan pairs: ISO 15530-3 asks for {ISO_MASTER_SCANS}; the "
            f"reproducibility of {n_scans} is known to about ±{100 / math.sqrt(2 * (n_scans - 1)):.0f} %"
        )
    values, expanded = certificate.values, certificate.expanded
    if any(values[key] > expanded[key] for key in ("d_a_mm", "theta_deg")):
        lines.append(
            f"warning: {certificate.source}: the master's d_a {values['d_a_mm']:g} mm and θ "
            f"{values['theta_deg']:g}° are magnitudes: their directions are taken along the scans' mean, so "
            "a bias across them is not seen (a coaxial master, d_a and θ within their U, has none to take)"
        )
    return lines


def _calibration_date(date: str | None, paths) -> str:
    """``date`` checked as ``YYYY-MM-DD``, else the newest of ``paths``' modification dates (UTC)."""
    if date is not None:
        try:
            return datetime.date.fromisoformat(date).isoformat()
        except ValueError:
            raise InputError(f"date: expected YYYY-MM-DD, got {date!r}") from None
    newest = max(os.stat(path).st_mtime for path in paths)
    return datetime.datetime.fromtimestamp(newest, datetime.timezone.utc).date().isoformat()


def _certified_radius_mm(certificate: Certificate, role: str, alpha_per_k: float) -> float:
    """The certified radius at 20 °C: diameter / 2 at the certificate's temperature, expansion taken off."""
    diameter = certificate.values[f"{role}_diameter_mm"]
    shift_k = certificate.values["temperature_c"] - REFERENCE_TEMPERATURE_C
    return 0.5 * diameter * (1.0 - alpha_per_k * shift_k)


def _along(mean: np.ndarray, magnitude: float) -> np.ndarray:
    """A vector of ``magnitude`` along ``mean`` (zero where ``mean`` has no direction)."""
    norm = float(np.linalg.norm(mean))
    return mean * (magnitude / norm) if norm > 0 else np.zeros_like(mean)


@dataclass(frozen=True)
class _Estimates:
    """What the master scans say: the bias (pose (4,), radii by role), the spread (covariance (4, 4), radii's
    standard deviations), over n scans, and the part of the spread their own points explain (the mean of
    their points covariance, the RMS of their radii's points σ)."""

    bias_pose: np.ndarray
    bias_radius_mm: dict
    spread_pose: np.ndarray
    spread_radius_mm: dict
    n: int
    points_pose: np.ndarray
    points_radius_mm: dict


def _estimates(measurements: list[PairMeasurement], certificate: Certificate, profile) -> _Estimates:
    """The bias and the reproducibility of the master's measurements against its certificate."""
    pose = np.array([np.concatenate([m.pose.offset_mm, m.pose.tilt]) for m in measurements])
    radii = {
        role: np.array([getattr(m, f"{role}_fit").cylinder.radius for m in measurements])
        for role in ("inner", "outer")
    }
    mean = pose.mean(axis=0)
    certified = np.concatenate(
        [
            _along(mean[:2], certificate.values["d_a_mm"]),
            _along(mean[2:], math.sin(math.radians(certificate.values["theta_deg"]))),
        ]
    )
    expansion = profile.scanner.expansion_per_k
    spread = np.atleast_2d(np.cov(pose.T, ddof=1))
    return _Estimates(
        bias_pose=mean - certified,
        bias_radius_mm={
            role: float(values.mean() - _certified_radius_mm(certificate, role, expansion(role)))
            for role, values in radii.items()
        },
        spread_pose=0.5 * (spread + spread.T),
        spread_radius_mm={role: float(values.std(ddof=1)) for role, values in radii.items()},
        n=len(measurements),
        points_pose=np.mean([_points_share(m) for m in measurements], axis=0),
        points_radius_mm={
            role: math.sqrt(float(np.mean([_points_parts(m, role)[4, 4] for m in measurements])))
            for role in ("inner", "outer")
        },
    )


def _points_parts(measurement: PairMeasurement, role: str) -> np.ndarray:
    """The points' part of one master fit's covariance (4 + K, 4 + K): the fit's statistical share."""
    parts = fit_parts(getattr(measurement, f"{role}_fit"))
    return parts.get("points", parts.get(UNSPLIT_FIT_PART))


def _points_share(measurement: PairMeasurement) -> np.ndarray:
    """The points' share (4, 4) of one master measurement's pose covariance (its own scatter)."""
    fits = (measurement.inner_fit, measurement.outer_fit)
    parts = [{"points": _points_parts(measurement, role)} for role in ("inner", "outer")]
    return pose_shares(*fits, *parts, measurement.pose)["points"]


def _mm(values) -> list:
    return [rounded(v, MM_DECIMALS) for v in np.atleast_1d(values)]


def _u(values) -> list:
    return [uncertainty(v) for v in np.atleast_1d(values)]


def _value_sections(e: _Estimates, certificate: Certificate) -> list:
    """The bias, its uncertainty, the reproducibility and the certificate's (station_text's sections)."""
    root_n = math.sqrt(e.n)
    spread = np.sqrt(np.diag(e.spread_pose))
    u_cert = {key: 0.5 * value for key, value in certificate.expanded.items()}
    radii = lambda table: {f"{role}_radius_mm": table(role) for role in ("inner", "outer")}  # noqa: E731
    return [
        (
            "bias",
            "measured − certified: the station's systematic error, taken off work pieces",
            {
                "offset_mm": _mm(e.bias_pose[:2]),
                "tilt": [rounded(v, UNIT_DECIMALS) for v in e.bias_pose[2:]],
                **radii(lambda role: _mm(e.bias_radius_mm[role])[0]),
            },
        ),
        (
            "bias_u",
            "the bias estimate's standard uncertainty, u_b = u_p / √n",
            {
                "offset_mm": _u(spread[:2] / root_n),
                "tilt": _u(spread[2:] / root_n),
                **radii(lambda role: uncertainty(e.spread_radius_mm[role] / root_n)),
            },
        ),
        (
            "reproducibility",
            "u_p: the standard deviation over the master scans; pose_covariance of (offset x, y, tilt x,\n"
            "y); points_*: the share of it the masters' own points explain (a work piece states its own)",
            {
                "offset_mm": _u(spread[:2]),
                "tilt": _u(spread[2:]),
                **radii(lambda role: uncertainty(e.spread_radius_mm[role])),
                "pose_covariance": [_u(row) for row in e.spread_pose],
                "points_inner_radius_mm": uncertainty(e.points_radius_mm["inner"]),
                "points_outer_radius_mm": uncertainty(e.points_radius_mm["outer"]),
                "points_pose_covariance": [_u(row) for row in e.points_pose],
            },
        ),
        (
            "certificate_u",
            "u_cal: the certificate's standard uncertainties, U / 2 (radii: U(diameter) / 4)",
            {
                "d_a_mm": uncertainty(u_cert["d_a_mm"]),
                "theta_deg": uncertainty(u_cert["theta_deg"]),
                **radii(lambda role: uncertainty(0.5 * u_cert[f"{role}_diameter_mm"])),
            },
        ),
    ]


#: The station file's opening comment.
STATION_HEADER = (
    "oring station calibration (ISO 15530-3, the substitution method), written by `oring calibrate`.\n"
    "Assembly frame (SPEC §2); lengths mm, angles degrees; radii at 20 °C. `--station FILE` takes the\n"
    "bias off a work piece's pose and radii and adds (u_p² − u_points²)⁺ + u_p²/n + u_cal² to its variances."
)


def _sections(measurements: list[PairMeasurement], certificate: Certificate, profile, date: str) -> list:
    """The station file's sections (see :func:`metrology.pose.station_file.station_text`)."""
    form_prior_mm = form_prior_of(profile)
    identity = {
        "schema": STATION_SCHEMA,
        "oring_version": package_version(),
        "date": date,
        "temperature_c": profile.scanner.part_temperature_c,
        "scans": len(measurements),
        "form_prior_mm": form_prior_mm,
        "certificate": os.path.basename(certificate.source),
        "certificate_sha256": certificate.sha256,
    }
    views = [
        (
            f"view.{role}",
            f"how the master's {role} part was seen (mean over the scans)" if role == "inner" else "",
            _mean_view([_view_of(m.document["station"]["views"][role]) for m in measurements]).to_dict(),
        )
        for role in ("inner", "outer")
    ]
    estimates = _estimates(measurements, certificate, profile)
    form = (
        "form",
        "the masters' cylindricity (mean, standard deviation over the scans): the station's own pattern on\n"
        "an ideal part; a work piece declared ideal beyond it is refused",
        {f"{role}_cylindricity_mm": _cylindricity(measurements, role) for role in ("inner", "outer")},
    )
    return [(None, STATION_HEADER, identity), *_value_sections(estimates, certificate), form, *views]


def _cylindricity(measurements: list[PairMeasurement], role: str) -> list:
    """The masters' cylindricity of ``role``: [mean, standard deviation] over the scans, mm."""
    values = np.array([getattr(m, f"{role}_fit").cylindricity_mm for m in measurements])
    return [rounded(values.mean(), MM_DECIMALS), uncertainty(values.std(ddof=1))]


def _view_of(document: dict) -> View:
    """A part's :class:`View` from pose.json's ``station.views`` object."""
    sensor = document.get("sensor_mm")
    return View(document["arc_deg"], document["arc_centre_deg"], None if sensor is None else tuple(sensor))


def _mean_view(views: list[View]) -> View:
    """The views' mean: arc, the arc centre's circular mean, the sensor's mean position (where all
    have one)."""
    centres = np.radians([view.arc_centre_deg for view in views])
    centre = math.atan2(float(np.sin(centres).mean()), float(np.cos(centres).mean()))
    sensors = [view.sensor_mm for view in views]
    sensor = None if any(s is None for s in sensors) else tuple(np.mean(np.array(sensors), axis=0).tolist())
    return View(float(np.mean([view.arc_deg for view in views])), math.degrees(centre) % 360.0, sensor)
