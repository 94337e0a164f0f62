"""Each part's fit with the station's terms, and the pose's budget (SPEC §3, "Uncertainty").

:func:`with_station_terms` is what the measurement runs on each fit before the pose: the radius scaled to
20 °C, the covariance parts of :mod:`metrology.pose.budget` gathered (the fit's own, the scanner's Type B
term or, with a station calibration, the station's radius share and its radius bias taken off, the
temperature's), and the fit's covariance and σ made their sum, so that every figure downstream (the pose's
covariance, σ of ``d_a``, ``θ``, ``d_b``, the radii's σ) holds every contribution. :func:`station_budget`
then applies a station calibration to the pose and writes the budget.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from metrology.fitting.geometry import SigmaParts
from metrology.fitting.result import CylinderFit
from metrology.foundation.files import InputError
from metrology.foundation.numbers import uncertainty
from metrology.foundation.scanner import ScannerSpec
from metrology.pose.budget import (
    CONTRIBUTIONS,
    correlated_share,
    fit_parts,
    pose_budget,
    pose_shares,
    summed,
    with_added_covariance,
)
from metrology.pose.scanner_terms import (
    FULL_BAND_ARC_DEG,
    View,
    at_reference_temperature,
    inlier_points,
    pair_scanner_moves,
    part_view,
    scanner_covariance,
    temperature_covariance,
)
from metrology.pose.station_file import StationCalibration


def with_station_terms(
    fit: CylinderFit,
    points,
    viewpoint,
    role: str,
    scanner: ScannerSpec,
    station: StationCalibration | None = None,
) -> tuple[CylinderFit, dict[str, np.ndarray]]:
    """``fit`` at 20 °C with every contribution in its covariance, and those contributions by name.

    Parameters
    ----------
    fit : CylinderFit
        The part's fit as the fitting made it (its covariance: its own parts only).
    points : (n, 3) float, mm
        The cloud it was fitted to.
    viewpoint : (3,) or (n, 3) float or None, mm
        The cloud's sensor position, or each point's.
    role : {"inner", "outer"}
    scanner : ScannerSpec
        The profile's ``[scanner]``: the part's temperature and expansion, and, without a station, the
        scanner's MPEs.
    station : StationCalibration or None
        A station calibration: its radius bias is taken off and its radius share added in the
        scanner's place (its pose share enters at the pose: :meth:`StationCalibration.correct`).

    Returns
    -------
    (CylinderFit, dict name → (4 + K, 4 + K) float)
    """
    parts = fit_parts(fit)
    fit = at_reference_temperature(fit, role, scanner)
    fit = _noise_checked(fit, scanner)
    if station is None:
        parts["scanner"] = scanner_covariance(fit, points, viewpoint, scanner, role)
    else:
        why = station.form_beyond_masters(role, fit.cylindricity_mm) if not fit.form_prior_mm > 0 else ""
        if why:  # measured as an ideal part, as the masters were, it would be confidently wrong
            raise InputError(f"{fit.source}: {role} part: {why}")
        fit = _radius_shifted(fit, -station.bias_radius_mm[role])
        parts["station"] = _nominal_radius_only(station.radius_variance(role), len(fit.steps))
    parts["temperature"] = temperature_covariance(fit, role, scanner)
    return _with_covariance(fit, parts), parts


#: A cloud noisier than this many times the scanner's specified ``noise_mm`` is not what ``[scanner]`` states.
NOISE_TO_SPECIFIED = 3.0


def _noise_checked(fit: CylinderFit, scanner: ScannerSpec) -> CylinderFit:
    """``fit`` with a warning where its cloud's own noise is beyond :data:`NOISE_TO_SPECIFIED` × the
    scanner's ``noise_mm`` (0: not stated): the specification's terms are then for another scanner.

    The noise is at most the inliers' residual RMS about the fit: a cloud's own estimate over every point
    (faces, O-rings, edges beside the band) can read more than the surface carries.
    """
    noise_mm = float(getattr(fit, "noise_sigma_mm", 0.0) or 0.0)
    if math.isfinite(fit.rms_residual_mm):
        noise_mm = min(noise_mm, float(fit.rms_residual_mm))
    if not (scanner.noise_mm > 0.0 and noise_mm > NOISE_TO_SPECIFIED * scanner.noise_mm):
        return fit
    warning = (
        f"the cloud's noise ({1000 * noise_mm:.0f} µm) is over {NOISE_TO_SPECIFIED:g}× the scanner's "
        f"specified noise_mm ({1000 * scanner.noise_mm:.0f} µm): not the scanner [scanner] states (another "
        "scanner, a dirty window, vibration), whose MPEs σ holds"
    )
    return dataclasses.replace(fit, warnings=(*fit.warnings, warning))


def _nominal_radius_only(variance_mm2: float, n_steps: int) -> np.ndarray:
    """A covariance (4 + K, 4 + K) on the nominal step's radius alone (where the station was calibrated)."""
    covariance = np.zeros((4 + n_steps, 4 + n_steps))
    covariance[4, 4] = variance_mm2
    return covariance


def _radius_shifted(fit: CylinderFit, shift_mm: float) -> CylinderFit:
    """``fit`` with its nominal step's radius moved by ``shift_mm`` (the station's bias was measured
    there)."""
    cylinder = dataclasses.replace(fit.cylinder, radius=fit.cylinder.radius + shift_mm)
    first = dataclasses.replace(fit.steps[0], radius_mm=fit.steps[0].radius_mm + shift_mm)
    return dataclasses.replace(fit, cylinder=cylinder, steps=(first, *fit.steps[1:]))


def _with_covariance(fit: CylinderFit, parts: dict) -> CylinderFit:
    """``fit`` whose axis covariance, σ, steps' radius σ and covariance parts are ``parts`` and their sum."""
    total = summed(parts)
    sigma = SigmaParts.of(total)
    steps = tuple(
        dataclasses.replace(step, sigma_radius_mm=math.sqrt(max(float(total[4 + k, 4 + k]), 0.0)))
        for k, step in enumerate(fit.steps)
    )
    # The fit's own record of its parts, where it keeps one, holds every part too (they sum to its
    # covariance).
    own = {"covariance_parts": dict(parts)} if hasattr(fit, "covariance_parts") else {}
    return dataclasses.replace(
        fit,
        axis_covariance=0.5 * (total[:4, :4] + total[:4, :4].T),
        sigma_angle_deg=sigma.angle_deg,
        sigma_position_mm=sigma.position_mm,
        sigma_radius_mm=sigma.radius_mm,
        steps=steps,
        **own,
    )


def cylinder_with_scanner_terms(fit: CylinderFit, scan, role: str | None, scanner: ScannerSpec):
    """One cylinder (``oring scan cylinder``) with the scanner's specification and the temperature in its
    σ, as :func:`with_station_terms` gives ``scan fit``'s parts (the command takes no station file, SPEC §7).

    A part of no stated role is taken by its convexity, a spigot where convex, else a bore (seen across
    its axis where no sensor is known; the larger expansion coefficient, the housing's).

    Returns
    -------
    (CylinderFit, dict)
        The fit at 20 °C, and the radius's budget: each contribution's standard uncertainty (mm) and the
        combined one, as pose.json's ``uncertainty_budget`` rows.
    """
    role = role if role in ("inner", "outer") else ("inner" if fit.convex else "outer")
    fit, parts = with_station_terms(fit, points_of(scan.cloud), scan_sensors(scan), role, scanner)
    variances = {name: max(float(parts[name][4, 4]), 0.0) for name in CONTRIBUTIONS if name in parts}
    budget = {name: uncertainty(math.sqrt(value)) for name, value in variances.items()}
    budget["combined"] = uncertainty(math.sqrt(sum(variances.values())))
    return fit, {"radius_mm": budget}


def scan_sensors(scan):
    """Each point's sensor of a part's scan (``metrology.views.PartScan``: its cloud, its views with their
    viewpoints, the view of each point): :func:`sensors_of`."""
    return sensors_of(scan.cloud, [view.viewpoint_mm for view in scan.views], scan.view_of_point)


def measured_with_station(fits, scans, scanner, station, pose_of):
    """Both fits with their station terms, their pose, and pose.json's (budget, station object).

    Parameters
    ----------
    fits : (CylinderFit, CylinderFit)
        The inner and outer fits as the fitting made them.
    scans : (PartScan, PartScan)
        What they were fitted to (``.cloud``, the views' sensors).
    scanner, station
        As :func:`with_station_terms`.
    pose_of : callable
        ``pose_of(inner_fit, outer_fit)`` → RelativePose (the measurement's datum and lever).

    Returns
    -------
    ((CylinderFit, CylinderFit), RelativePose, (dict, dict))
    """
    terms = [
        with_station_terms(fit, points_of(scan.cloud), scan_sensors(scan), role, scanner, station)
        for fit, scan, role in zip(fits, scans, ("inner", "outer"))
    ]
    fits, parts = tuple(fit for fit, _ in terms), tuple(part for _, part in terms)
    clouds = tuple(scan.cloud for scan in scans)
    pose, shared = pose_of(*fits), None
    if station is None:  # one sensor saw both parts: its patterns' moves of them are correlated
        reference = (pose.frame[2], pose.mating_plane_point_mm)
        points, sensors = [points_of(scan.cloud) for scan in scans], [scan_sensors(scan) for scan in scans]
        moves = pair_scanner_moves(fits, points, sensors, scanner, reference)
        shared = correlated_share(*fits, moves, (parts[0]["scanner"], parts[1]["scanner"]), pose)
        pose = with_added_covariance(pose, shared)
    pose, budget, document = station_budget(pose, fits, parts, clouds, scanner, station, shared)
    return fits, pose, (budget, document)


def station_summary(document: dict) -> list[str]:
    """The summary's line on the station, from pose.json's ``station`` (none without one)."""
    station = document.get("station")
    if not station:
        return []
    if station.get("calibrated"):
        return [f"  station: calibrated ({station['file']}, {station['scans']} master scans)"]
    scanner = station.get("scanner") or {}
    if scanner.get("probing_form_mpe_mm") == 0.0 and scanner.get("probing_size_mpe_mm") == 0.0:
        return ["  station: uncalibrated, scanner declared ideal ([scanner] MPEs 0: no scanner term in σ)"]
    return ["  station: uncalibrated (the [scanner] specification enters σ)"]


def points_of(cloud):
    """A cloud's points, or where its fit let them go (:class:`metrology.reading.handed.HandedCloud`), the
    share of its inliers it kept: all that the scanner terms and the view read of them."""
    return cloud.points if cloud.points is not None else cloud.inlier_share


def sensors_of(cloud, view_sensors=(), view_of_point=None):
    """Where a cloud was seen from: each point's sensor — its own (an E57 file's scans), else that of the
    view it came from (``view_sensors[view_of_point]``, where a part joins several views that each state
    one) — else the cloud's one viewpoint (None: not known)."""
    if cloud.viewpoints is not None:
        return cloud.viewpoints
    if len(view_sensors) > 1 and view_of_point is not None and all(v is not None for v in view_sensors):
        return np.asarray(view_sensors, dtype=np.float64)[np.asarray(view_of_point)]
    return cloud.viewpoint


def station_budget(
    pose, fits, parts, clouds, scanner, station: StationCalibration | None = None, shared=None
):
    """The pose with the station applied, its ``uncertainty_budget`` and pose.json's ``station`` object.

    Parameters
    ----------
    pose : RelativePose
        The pose of ``fits`` (their covariance holding every part, :func:`with_station_terms`).
    fits, parts, clouds : (inner, outer) of CylinderFit, dict name → (4 + K, 4 + K), Cloud
    scanner : ScannerSpec
        The profile's ``[scanner]`` (stated in ``station`` when uncalibrated).
    station : StationCalibration or None
        Its bias is taken off the pose and its pose share added; a view unlike the calibrated one warned.
    shared : (4, 4) float or None
        The scanner's share of the pose beyond each part's own (its patterns' correlation across the parts,
        :func:`metrology.pose.budget.correlated_share`), in ``pose``'s covariance already.

    Returns
    -------
    (RelativePose, dict, dict)
    """
    views = {
        role: seen_view(fit, points_of(cloud), cloud.viewpoint, pose.frame, pose.mating_plane_point_mm)
        for role, fit, cloud in zip(("inner", "outer"), fits, clouds)
    }
    pose_parts = {} if shared is None else {"scanner": shared}
    if station is not None:
        pose = station.correct(pose)
        priors = {role: fit.form_prior_mm for role, fit in zip(("inner", "outer"), fits)}
        warnings = station.view_warnings(views) + station.estimator_warnings(priors)
        pose = dataclasses.replace(pose, warnings=pose.warnings + warnings)
        pose_parts["station"] = station.pose_covariance()
    shares = pose_shares(*fits, *parts, pose, pose_parts)
    document = (
        station.document() if station is not None else {"calibrated": False, "scanner": scanner.to_dict()}
    )
    document["views"] = {role: view.to_dict() for role, view in views.items()}
    return pose, pose_budget(pose, shares, *parts), document


#: Points a bin of the azimuth histogram holds on average where the arc is seen (its resolution follows).
_POINTS_PER_BIN = 25
#: Fewest and most bins round the axis (14.4° and 1°).
_BIN_RANGE = (25, 360)
#: A bin is seen when it holds this share of a seen bin's usual count: strays inside the band (a few in
#: thousands, anywhere round the axis) are not, a sparse edge of the view is.
_SEEN_SHARE = 0.2


def seen_azimuths(angles_rad) -> tuple[float, float]:
    """The arc (degrees) the azimuths cover densely, and its middle (radians): a histogram's seen bins.

    The arc is the seen bins' share of the turn; its middle is opposite the middle of the longest run of
    unseen bins. The inliers' extreme angles would let one stray inside the band, anywhere round the
    axis, widen the arc or move its middle (a view that differs from the calibrated one only by chance).
    """
    angles = np.mod(np.asarray(angles_rad, dtype=np.float64), 2.0 * math.pi)
    if angles.size == 0:
        return 0.0, 0.0
    bins = int(np.clip(angles.size // _POINTS_PER_BIN, *_BIN_RANGE))
    counts = np.bincount(np.minimum((angles / (2.0 * math.pi) * bins).astype(int), bins - 1), minlength=bins)
    usual = float(np.median(counts[counts > 0]))
    seen = counts >= _SEEN_SHARE * usual
    if seen.all():
        return 360.0, 0.0
    # The longest circular run of unseen bins: start the walk just after a seen bin.
    order = np.roll(np.arange(bins), -(int(np.flatnonzero(seen)[0]) + 1))
    best_start, best_length, start, length = 0, 0, 0, 0
    for position, index in enumerate(order):
        if seen[index]:
            length = 0
            continue
        start = position if length == 0 else start
        length += 1
        if length > best_length:
            best_start, best_length = start, length
    gap_middle_bins = order[best_start] + 0.5 * best_length
    middle = (gap_middle_bins / bins * 2.0 * math.pi + math.pi) % (2.0 * math.pi)
    return 360.0 * float(seen.sum()) / bins, float(middle)


def seen_view(fit: CylinderFit, points, viewpoint, frame, origin_mm) -> View:
    """How ``fit``'s part was seen, in the assembly frame (rows x, y, z of ``frame``, origin ``origin_mm``):
    the arc its inliers cover densely (:func:`seen_azimuths`), its middle, and the sensor (None: not known).
    A band the fit saw all round has no middle to compare (:func:`part_view`'s, the fit's own arc)."""
    if fit.arc_deg >= FULL_BAND_ARC_DEG:
        return part_view(fit, points, viewpoint, frame, origin_mm)
    inliers = inlier_points(fit, points)
    frame = np.asarray(frame, dtype=np.float64)
    relative = inliers - np.asarray(fit.cylinder.point, dtype=np.float64)
    arc_deg, middle_rad = seen_azimuths(np.arctan2(relative @ frame[1], relative @ frame[0]))
    sensor = None
    if viewpoint is not None and np.ndim(viewpoint) == 1:
        sensor = tuple(
            float(v) for v in frame @ (np.asarray(viewpoint, float) - np.asarray(origin_mm, float))
        )
    return View(arc_deg, math.degrees(middle_rad) % 360.0, sensor)


def with_budget(document: dict, budget: dict, station: dict) -> dict:
    """pose.json's document with ``uncertainty_budget`` and ``station`` placed before its ``quality`` (and
    ``settings``): the same keys in the same order for the same measurement."""
    tail = ("quality", "settings")
    head = {key: value for key, value in document.items() if key not in tail}
    return {
        **head,
        "uncertainty_budget": budget,
        "station": station,
        **{k: document[k] for k in tail if k in document},
    }
