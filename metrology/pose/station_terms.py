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
from metrology.foundation.scanner import ScannerSpec
from metrology.pose.budget import fit_parts, pose_budget, pose_shares, summed
from metrology.pose.scanner_terms import (
    at_reference_temperature,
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
    if station is None:
        parts["scanner"] = scanner_covariance(fit, points, viewpoint, scanner, role)
    else:
        fit = _radius_shifted(fit, -station.bias_radius_mm[role])
        parts["station"] = _nominal_radius_only(station.radius_variance(role), len(fit.steps))
    parts["temperature"] = temperature_covariance(fit, role, scanner)
    return _with_covariance(fit, parts), parts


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
        with_station_terms(fit, scan.cloud.points, scan_sensors(scan), role, scanner, station)
        for fit, scan, role in zip(fits, scans, ("inner", "outer"))
    ]
    fits, parts = tuple(fit for fit, _ in terms), tuple(part for _, part in terms)
    clouds = tuple(scan.cloud for scan in scans)
    pose, budget, document = station_budget(pose_of(*fits), fits, parts, clouds, scanner, station)
    return fits, pose, (budget, document)


def station_summary(document: dict) -> list[str]:
    """The summary's line on the station, from pose.json's ``station`` (none without one)."""
    station = document.get("station")
    if not station:
        return []
    if station.get("calibrated"):
        return [f"  station: calibrated ({station['file']}, {station['scans']} master scans)"]
    return ["  station: uncalibrated (the [scanner] specification enters σ)"]


def sensors_of(cloud, view_sensors=(), view_of_point=None):
    """Where a cloud was seen from: each point's sensor — its own (an E57 file's scans), else that of the
    view it came from (``view_sensors[view_of_point]``, where a part joins several views that each state
    one) — else the cloud's one viewpoint (None: not known)."""
    if cloud.viewpoints is not None:
        return cloud.viewpoints
    if len(view_sensors) > 1 and view_of_point is not None and all(v is not None for v in view_sensors):
        return np.asarray(view_sensors, dtype=np.float64)[np.asarray(view_of_point)]
    return cloud.viewpoint


def station_budget(pose, fits, parts, clouds, scanner, station: StationCalibration | None = None):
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

    Returns
    -------
    (RelativePose, dict, dict)
    """
    views = {
        role: part_view(fit, cloud.points, cloud.viewpoint, pose.frame, pose.mating_plane_point_mm)
        for role, fit, cloud in zip(("inner", "outer"), fits, clouds)
    }
    pose_parts = {}
    if station is not None:
        pose = station.correct(pose)
        pose = dataclasses.replace(pose, warnings=pose.warnings + station.view_warnings(views))
        pose_parts["station"] = station.pose_covariance()
    shares = pose_shares(*fits, *parts, pose, pose_parts)
    document = (
        station.document() if station is not None else {"calibrated": False, "scanner": scanner.to_dict()}
    )
    document["views"] = {role: view.to_dict() for role, view in views.items()}
    return pose, pose_budget(pose, shares, *parts), document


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
