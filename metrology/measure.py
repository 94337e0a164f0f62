"""Measure a part pair end to end: read both scans, fit each cylinder in its role, compute the pose.

This is the Python API behind ``oring scan fit``: files → clouds → cylinder fits → relative pose →
pose.json's document (:attr:`PairMeasurement.document`, the very dict the command writes).
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from metrology.fitting.fit import CylinderFit, fit_cylinder
from metrology.fitting.least_squares import MIN_LS_POINTS
from metrology.foundation.files import package_version
from metrology.foundation.numbers import plus_minus, sigma_text
from metrology.foundation.options import SCAN_DEFAULTS
from metrology.foundation.profile import DeviceProfile, default_profile
from metrology.one_scene import SceneParts, oriented_normals, split_scene
from metrology.pair_checks import (
    pose_warnings,
    require_a_credible_pair,
    require_facing_parts,
)
from metrology.pose.datum import locate_mating_plane
from metrology.pose.pose_file import fit_document, pose_document
from metrology.pose.relative import RelativePose, relative_pose
from metrology.pose.station_file import StationCalibration, as_station
from metrology.pose.station_terms import (
    cylinder_with_scanner_terms,
    measured_with_station,
    station_summary,
    with_budget,
)
from metrology.reading.io import MIN_POINTS, Cloud, InputError, cloud_note
from metrology.views import PartScan, View, one_view, read_part

#: Clouds at least this large get progress lines: their fit takes about a second or more.
PROGRESS_POINTS = 500_000
#: The scan's option defaults (their one statement: metrology.foundation.options.ScanOptions).
_DEFAULTS = SCAN_DEFAULTS


@dataclass(frozen=True)
class PairMeasurement:
    """Both clouds, both fits, their relative pose (directions along the insertion direction) and pose.json.

    Attributes
    ----------
    inner_cloud, outer_cloud : Cloud
        The scans as read (mm), without their normals (``normals`` None: the fit, their one reader, let
        them go; ``inner_scan.oriented`` says whether the scan had them, read or estimated). Measured with
        ``keep_points`` False, ``inner_cloud`` is a :class:`metrology.reading.handed.HandedCloud` whose
        robust fit let its points go (``points`` None) once it had chosen its inliers, and which keeps only
        its inliers' ``inlier_share`` (20 000 to 40 000 evenly strided inliers, the scanner terms' share)
        beside its other fields (``n_points``, source, sha256, units, counts, viewpoint, per-point
        viewpoints); with ``--method ls``, or a scan whose noise is not measured (the gate's band is not
        known before the fit), it keeps them all. ``outer_cloud`` keeps its points (its datum reads the
        face).
    inner_fit, outer_fit : CylinderFit
        Each part's cylinder.
    pose : RelativePose
        ``d_a``, ``θ``, ``d_b`` and their covariance.
    document : dict
        pose.json (``oring.pose/1``): everything above as ``oring scan fit`` writes it, with the
        settings it was measured with.
    """

    inner_cloud: Cloud
    outer_cloud: Cloud
    inner_fit: CylinderFit
    outer_fit: CylinderFit
    pose: RelativePose
    document: dict
    inner_scan: PartScan | None = None
    outer_scan: PartScan | None = None
    scene: Scene | None = None

    def oriented_fits(self) -> tuple[CylinderFit, CylinderFit]:
        """Both fits with their axes along the insertion direction, as pose.json states them (its
        ``axial_range_mm`` are along these axes): what a figure of the pose draws. ``inner_fit`` and
        ``outer_fit`` are these already (a part is oriented once, by the pose)."""
        return self.inner_fit, self.outer_fit

    def summary(self) -> tuple[str, ...]:
        """The human summary ``oring scan fit`` prints on stderr: each fit, the datum, the pose, notes,
        warnings."""
        lines = [
            f"  {name}: r = {plus_minus(fit.cylinder.radius, fit.sigma_radius_mm)} mm, "
            f"{int(fit.inlier_mask.sum())}/{fit.n_points} inliers, RMS {1000 * fit.rms_residual_mm:.1f} µm, "
            f"arc {fit.arc_deg:.0f}°"
            for name, fit in (("inner", self.inner_fit), ("outer", self.outer_fit))
        ]
        p, plane = self.pose, self.pose.mating_plane
        shifted = (
            f" ({plane.reference.replace('_', ' ')} {plane.offset_mm:+g} mm)" if plane.datum == "user" else ""
        )
        lines.append(
            f"  mating plane: {plane.datum.replace('_', ' ')}{shifted}, "
            f"axial σ {sigma_text(1000 * plane.sigma_axial_mm)} µm"
        )
        lines.append(
            f"  d_a = {plus_minus(p.d_a_mm, p.sigma_d_a_mm)} mm"
            f"   θ = {plus_minus(p.theta_deg, p.sigma_theta_deg)}°"
            f"   d_b = {plus_minus(p.d_b_mm, p.sigma_d_b_mm)} mm (lever {p.lever_mm:g} mm)"
        )
        lines += station_summary(self.document)
        for cloud, scan in ((self.inner_cloud, self.inner_scan), (self.outer_cloud, self.outer_scan)):
            lines += list(scan.notes()) if scan is not None else [n for n in (cloud_note(cloud),) if n]
        lines += [f"warning: {warning}" for warning in p.warnings]
        return tuple(lines)


def measure_pair(
    inner_path: str,
    outer_path: str | None,
    *,
    units: str | None = None,
    profile: DeviceProfile | None = None,
    inner_radius_mm: float | None = None,
    outer_radius_mm: float | None = None,
    radius_tolerance_mm: float = _DEFAULTS.radius_tolerance_mm,
    lever_mm: float | None = None,
    mating_plane_offset_mm: float = _DEFAULTS.mating_plane_mm,
    viewpoint_mm=None,
    seed: int = _DEFAULTS.seed,
    progress: Callable[[str], None] | None = None,
    method: str = _DEFAULTS.method,
    inner_views=(),
    outer_views=(),
    station: StationCalibration | str | None = None,
    form_test: bool | None = None,
    keep_points: bool = True,
) -> PairMeasurement:
    """Read, fit and relate an inner-part scan and an outer-part scan.

    Parameters
    ----------
    inner_path, outer_path : str, str or None
        Scans of the inner part (convex spigot) and the outer part (concave bore), same scanner frame;
        ``outer_path`` None: ``inner_path`` is one scene holding both (:mod:`metrology.one_scene`), with
        normals or a viewpoint, each part's points fitted on their own.
    units : {"mm", "m", "in"} or None
        Length unit of both files; None: each file's declared unit (PLY ``comment units``), else mm.
    profile : DeviceProfile or None
        The device (SPEC §6) whose nominal radii and lever are used where the arguments below are
        None; None: the shipped profile.
    inner_radius_mm, outer_radius_mm : float or None
        Nominal radii of the first steps, mm (None: the profile's).
    radius_tolerance_mm : float
        Half-width of the radius window around each nominal, mm.
    lever_mm : float or None
        The lever ``d`` of Eq. 5, mm (None: the profile's).
    mating_plane_offset_mm : float
        Axial shift of the mating plane from the physical datum (front face, else bore edge), mm.
    viewpoint_mm : (3,) float or None, mm
        Sensor position for both scans (``--viewpoint``): orients estimated normals, so convexity
        (spigot or bore) becomes evidence. None: the files' own viewpoint or normals, if any.
    seed : int
        Seed of the RANSAC detection (same seed → same result).
    progress : callable or None
        Called with a line before and after fitting a cloud of at least ``PROGRESS_POINTS`` points
        (the command line prints it on stderr).
    method : {"robust", "ls"}
        The association of each cylinder (SPEC §3): the robust pipeline, or the plain least squares of
        every finite point (from 6 points up).
    inner_views, outer_views : sequence of str
        Further views of each part (``--inner-view`` / ``--outer-view``), in the frame of its first file:
        the fit is over the union, each view with its own viewpoint and noise (:mod:`metrology.views`).
    station : StationCalibration, str or None
        A station calibration (``oring calibrate``; a path is read); None: the ``[scanner]`` specification.
    form_test : bool or None
        Whether a part declared ideal is tested for form its points show
        (:func:`metrology.fitting.form.solve_with_form`). None: unless a station calibration is given, as
        its masters were measured (:mod:`metrology.station`: the station's own pattern, which the test
        would take for form in some scans and not in others, is the bias the calibration takes off).
    keep_points : bool
        Whether the measurement keeps the inner part's points (a figure of its residuals, a record,
        draws them). False: its fit lets them go once it has chosen its inliers (before its joint form
        step, its peak), and ``inner_cloud`` keeps its inliers' share alone (:class:`PairMeasurement`);
        the pose is the same.

    Raises
    ------
    InputError
        A file is unreadable or invalid, no cylinder is found, or the parts are given the wrong way round.

    Examples
    --------
    The shipped nominal pair (run from the repository's root):

    >>> m = measure_pair("samples/nominal/inner.ply", "samples/nominal/outer.ply")
    >>> m.document["schema"], m.document["mating_plane"]["datum"]
    ('oring.pose/1', 'front_face')
    >>> round(m.pose.d_a_mm, 2), round(m.inner_fit.cylinder.radius, 1)
    (0.09, 39.8)
    """
    station = as_station(station)  # read first: a bad file is refused before minutes of fitting
    profile = default_profile() if profile is None else profile
    inner_radius_mm = profile.inner_radius_mm if inner_radius_mm is None else inner_radius_mm
    outer_radius_mm = profile.outer_radius_mm if outer_radius_mm is None else outer_radius_mm
    lever_mm = profile.lever_mm if lever_mm is None else lever_mm
    form = (form_prior_of(profile), station is None if form_test is None else bool(form_test))
    reading = dict(units=units, viewpoint_mm=viewpoint_mm, method=method, seed=seed)
    radii_mm = (inner_radius_mm, outer_radius_mm)
    paths = ((inner_path, *inner_views), (outer_path, *outer_views))
    scene, sources, read = _pair_sources(*paths, reading, profile, radii_mm, radius_tolerance_mm)
    (inner_scan, inner_fit), (outer_scan, outer_fit) = _both_parts(
        ((sources[0], inner_radius_mm, "inner"), (sources[1], outer_radius_mm, "outer")),
        read,
        keep_points,
        lambda scan, cloud, nominal_mm, role: _fit_part(
            scan, cloud, nominal_mm, role, radius_tolerance_mm, method, seed, progress, form
        ),
    )
    scans = (inner_scan, outer_scan)
    require_a_credible_pair(inner_fit, outer_fit, radii_mm, radius_tolerance_mm)
    pose_of = lambda i, o: _pose_of_pair(i, o, outer_scan.cloud, lever_mm, mating_plane_offset_mm)  # noqa: E731
    (inner_fit, outer_fit), pose, station_fields = measured_with_station(
        (inner_fit, outer_fit), scans, profile.scanner, station, pose_of
    )
    require_facing_parts(pose, inner_fit, outer_fit, profile.fixture_max_tilt_deg)
    settings = {
        "units": _units_setting(inner_scan.cloud, outer_scan.cloud),
        "lever_mm": lever_mm,
        "inner_radius_mm": inner_radius_mm,
        "outer_radius_mm": outer_radius_mm,
        "radius_tolerance_mm": radius_tolerance_mm,
        "mating_plane_offset_mm": mating_plane_offset_mm,
        "form_prior_mm": form[0],
        "seed": seed,
    }
    document = _pair_document(pose, settings, reading, station_fields, scans, scene)
    clouds = (inner_scan.cloud, outer_scan.cloud)
    return PairMeasurement(*clouds, pose.inner_fit, pose.outer_fit, pose, document, *scans, scene)


def _pair_sources(inner_paths, outer_paths, reading: dict, profile, radii_mm, radius_tolerance_mm):
    """(Scene or None, each part's source, ``read(source)`` → PartScan) of a pair given as two parts'
    files (``inner_paths``, ``outer_paths``: each part's file, then its further views) or as one scene
    holding both (``outer_paths[0]`` None: ``inner_paths[0]`` is the scene, and no views may be given).
    ``reading``: units, viewpoint_mm, method, seed of :func:`measure_pair`."""
    if outer_paths[0] is not None:
        for inner_file in inner_paths:
            for outer_file in outer_paths:
                _require_two_files(inner_file, outer_file)
        return None, (list(inner_paths), list(outer_paths)), lambda paths: _read_views(paths, **reading)
    if len(inner_paths) > 1 or len(outer_paths) > 1:
        raise InputError(
            f"{inner_paths[0]}: --inner-view / --outer-view add views to a part's own file: give INNER and "
            "OUTER, or one scene without views"
        )
    scene, inner_scan, outer_scan = _scene_parts(
        inner_paths[0], reading, profile, radii_mm, radius_tolerance_mm
    )
    return scene, (inner_scan, outer_scan), lambda scan: scan


def _pair_document(pose, settings: dict, reading: dict, station_fields, scans, scene) -> dict:
    """pose.json's document of a measured pair: the pose, the ``settings`` it was measured with (and the
    method and viewpoint where not the defaults), the station's budget, each part's views, the scene."""
    settings = dict(settings)
    if reading["method"] != "robust":
        settings["method"] = reading["method"]
    if reading["viewpoint_mm"] is not None:
        settings["viewpoint_mm"] = [float(value) for value in reading["viewpoint_mm"]]
    document = pose_document(pose, version=package_version(), settings=settings)
    document = with_budget(document, *station_fields)
    for role, scan in zip(("inner", "outer"), scans):
        if len(scan.views) > 1:  # each view's file and sha256 (one file: the part's own source says it)
            document[role]["views"] = [view.document() for view in scan.views]
    if scene is not None:
        document["scene"] = scene.document()
    return document


@dataclass(frozen=True)
class Scene:
    """One scene holding both parts, and how it was divided (:mod:`metrology.one_scene`).

    Attributes
    ----------
    cloud : Cloud
        The scene as read.
    parts : SceneParts
        Which points went to the spigot and which to the bore.
    """

    cloud: Cloud
    parts: SceneParts

    def document(self) -> dict:
        """pose.json's ``scene``: the file, and how many of its points went to each part."""
        return {
            "source": self.cloud.source,
            "sha256": self.cloud.sha256,
            "points": self.cloud.n_points,
            "inner_points": int(self.parts.inner_mask.sum()),
            "outer_points": int(self.parts.outer_mask.sum()),
        }


def _scene_parts(path, reading: dict, profile, radii_mm, tolerance):
    """(Scene, inner, outer PartScan) of one file holding both parts, each read as its cropped file would be
    (no normals where one viewpoint orients them); ``radii_mm``: nominal radii; ``reading``: _pair_sources'"""
    whole = _read_views([path], **reading)
    inner_radius_mm, outer_radius_mm = radii_mm
    drop_mm = profile.geometry_mm()["step_drop_mm"]
    parts = split_scene(
        whole.cloud,
        inner_radii_mm=(inner_radius_mm, inner_radius_mm - drop_mm),
        outer_radii_mm=(outer_radius_mm, outer_radius_mm - drop_mm),
        radius_tolerance_mm=tolerance,
    )
    normals = oriented_normals(whole.cloud) if whole.cloud.viewpoint is None else whole.cloud.normals
    scans = []
    for mask in (parts.inner_mask, parts.outer_mask):
        cloud = Cloud(
            points=whole.cloud.points[mask],
            normals=None if normals is None else normals[mask],
            viewpoint=whole.cloud.viewpoint,
            source=whole.cloud.source,
            sha256=whole.cloud.sha256,
            file_units=whole.cloud.file_units,
            declared_units=whole.cloud.declared_units,
        )
        view = View(cloud.source, cloud.sha256, cloud.n_points, cloud.viewpoint, float("nan"))
        scans.append(PartScan(cloud, (view,), one_view(cloud.n_points)))
    scans[0] = dataclasses.replace(scans[0], file_notes=(*whole.notes(), parts.note(whole.cloud.source)))
    return Scene(whole.cloud, parts), scans[0], scans[1]


def form_prior_of(profile: DeviceProfile) -> float:
    """The prior on a part's form, as the amplitude (mm) of form it may carry: half the drawing's
    ``[tolerances] cylindricity_mm`` zone where the profile has one (a conforming part's form lies inside
    that zone), else its ``form_prior_mm``."""
    tolerances = profile.tolerances
    if tolerances is not None and tolerances.cylindricity_mm is not None:
        return 0.5 * float(tolerances.cylindricity_mm)
    return float(profile.form_prior_mm)


def _require_two_files(inner_path: str, outer_path: str) -> None:
    """Refuse one scan given as both parts (the same file, through any path or link): one part is no pair."""
    try:
        same = os.path.samefile(inner_path, outer_path)
    except OSError:  # a file that is not there is the reader's to name
        same = False
    if same:
        raise InputError(
            f"{outer_path}: the same scan as {inner_path}: give the inner part's scan, then the outer part's"
        )


def _both_parts(parts, read, keep_points: bool, fit) -> list[tuple[PartScan, CylinderFit]]:
    """``[(scan, fit)]`` of the ``(source, nominal_mm, role)`` parts (``read(source)``: the scan;
    ``fit(scan, cloud, nominal_mm, role)``), one after the other: the first read and fitted, then the
    second. Each scan is kept without its normals, and its fit is handed the cloud with them, to let go
    once read (:meth:`metrology.views.PartScan.handed`: the fit is their one reader, and its peak comes
    after). A failure is raised as reading both, then fitting both would meet it first. ``keep_points``
    False: the first part's fit lets its points go too (:meth:`metrology.views.PartScan.handed`); the
    second keeps them (the datum reads its face).

    Not side by side (two fits hold both working sets), and the second part is not read beside the first
    fit either: that gives the read's time back only where a core is free, and holds the second cloud and
    its read's arrays beside the first fit's peak, which is what SPEC §8 bounds."""
    (first_source, first_nominal_mm, first_role), (second_source, second_nominal_mm, second_role) = parts
    first_scan, first_cloud = read(first_source).handed(keep_points=keep_points)
    try:
        first_fit = fit(first_scan, first_cloud, first_nominal_mm, first_role)
    except Exception:  # not Ctrl-C: that leaves at once
        read(second_source)  # its failure, if any, is the one to raise (read both, then fit both)
        raise
    del first_cloud  # its normals are gone; the scan holds its points (or their share)
    second_scan, second_cloud = read(second_source).handed()
    return [
        (first_scan, first_fit),
        (second_scan, fit(second_scan, second_cloud, second_nominal_mm, second_role)),
    ]


def _read_views(paths, units: str | None, viewpoint_mm, method: str, seed: int) -> PartScan:
    """A part's files (its first, then its other views) joined, ``viewpoint_mm`` (when given) the sensor
    position of those that declare none."""
    return read_part(
        paths,
        units=units,
        viewpoint_mm=viewpoint_mm,
        seed=seed,
        min_points=MIN_LS_POINTS if method == "ls" else MIN_POINTS,
    )


def _fit_part(
    scan: PartScan,
    cloud: Cloud,
    nominal_mm: float,
    role: str,
    radius_tolerance_mm: float,
    method: str,
    seed: int,
    progress: Callable[[str], None] | None,
    form: tuple[float, bool],
) -> CylinderFit:
    """One part's cylinder in its role (``cloud``: the union of the ``scan``'s views, with its normals),
    with progress lines for a large cloud."""
    started = time.perf_counter()
    loud = progress is not None and cloud.n_points >= PROGRESS_POINTS
    if loud:
        progress(f"fitting {cloud.source} ({cloud.n_points:,} points, {role} part)…")
    fit = fit_cylinder(
        cloud,
        nominal_radius_mm=nominal_mm,
        role=role,
        radius_tolerance_mm=radius_tolerance_mm,
        seed=seed,
        method=method,
        form_prior_mm=form[0],
        form_test=form[1],
        **_view_noise(scan, method),
    )
    if loud:
        progress(f"fitted {cloud.source} in {time.perf_counter() - started:.1f} s")
    return fit


def _pose_of_pair(
    inner_fit: CylinderFit,
    outer_fit: CylinderFit,
    outer_cloud: Cloud,
    lever_mm: float,
    mating_plane_offset_mm: float,
) -> RelativePose:
    """The relative pose at the outer part's datum (shifted by ``mating_plane_offset_mm``), with its
    warnings."""

    def plane_of(oriented_outer: CylinderFit):
        return locate_mating_plane(
            outer_cloud.points,
            oriented_outer.cylinder,
            outer_fit.inlier_mask,
            noise_mm=outer_fit.steps[0].rms_residual_mm,
            offset_mm=mating_plane_offset_mm,
        )

    try:
        # The one place a part is oriented: the pose keeps the oriented fits.
        pose = relative_pose(inner_fit, outer_fit, lever_mm=lever_mm, mating_plane=plane_of)
    except ValueError as err:
        raise InputError(f"{inner_fit.source}: {err}") from None
    bore_length_mm = float(np.ptp(outer_fit.axial_range_mm))
    if abs(mating_plane_offset_mm) > bore_length_mm:
        # The bore's axis runs along the insertion direction, its mouth facing −axis: a negative shift moves
        # the plane out of the mouth toward the spigot, a positive one into the bore.
        where = (
            f"{-mating_plane_offset_mm:g} mm in front of the bore's mouth (toward the inner part)"
            if mating_plane_offset_mm < 0
            else f"{mating_plane_offset_mm:g} mm into the bore, past its far end"
        )
        raise InputError(
            f"{outer_fit.source}: --mating-plane-mm {mating_plane_offset_mm:g} "
            f"puts the mating plane {where}, "
            f"farther from the datum than the bore is long ({bore_length_mm:.2f} mm): "
            f"give a shift of at most {bore_length_mm:.2f} mm either way"
        )
    return dataclasses.replace(pose, warnings=pose_warnings(inner_fit, outer_fit, pose))


def _units_setting(inner_cloud: Cloud, outer_cloud: Cloud) -> str | dict[str, str]:
    """The unit the scans were read in: one name when both agree, else each part's."""
    if inner_cloud.file_units == outer_cloud.file_units:
        return inner_cloud.file_units
    return {"inner": inner_cloud.file_units, "outer": outer_cloud.file_units}


@dataclass(frozen=True)
class CylinderMeasurement:
    """One cloud and its cylinder: what ``oring scan cylinder`` reports.

    Attributes
    ----------
    cloud : Cloud
        The scan as read (mm).
    fit : CylinderFit
    document : dict
        The fit as pose.json's ``inner``/``outer`` object (:func:`metrology.pose.pose_file.fit_document`).
    """

    cloud: Cloud
    fit: CylinderFit
    document: dict
    notes: tuple[str, ...] = ()

    def summary(self) -> tuple[str, ...]:
        """The human summary: the cylinder, what the reader dropped, the quality gate's warnings."""
        fit, c = self.fit, self.fit.cylinder
        lines = [
            f"{self.cloud.source}: radius {plus_minus(c.radius, fit.sigma_radius_mm)} mm, axis through "
            f"({c.point[0]:.3f}, {c.point[1]:.3f}, {c.point[2]:.3f}) mm along "
            f"({c.direction[0]:.5f}, {c.direction[1]:.5f}, {c.direction[2]:.5f}), "
            f"{int(fit.inlier_mask.sum())}/{fit.n_points} inliers, RMS {1000 * fit.rms_residual_mm:.1f} µm, "
            f"arc {fit.arc_deg:.0f}°, length {fit.axial_range_mm[1] - fit.axial_range_mm[0]:.2f} mm"
        ]
        note = cloud_note(self.cloud)
        lines += [note] if note else []
        lines += list(self.notes)
        lines += [f"warning: {self.cloud.source}: {warning}" for warning in fit.warnings]
        return tuple(lines)


def measure_cylinder(
    path: str,
    *,
    units: str | None = None,
    profile: DeviceProfile | None = None,
    radius_mm: float | None = None,
    radius_tolerance_mm: float = _DEFAULTS.radius_tolerance_mm,
    role: str | None = None,
    viewpoint_mm=None,
    method: str = _DEFAULTS.method,
    seed: int = _DEFAULTS.seed,
    views=(),
) -> CylinderMeasurement:
    """Read one scan and fit one cylinder to it: the Python API behind ``oring scan cylinder``.

    Parameters
    ----------
    path : str
        The scan.
    units, viewpoint_mm, method, seed
        As for :func:`measure_pair`.
    profile : DeviceProfile or None
        With ``role`` and no ``radius_mm``: the nominal radius is the profile's for that role; its
        form amplitude (:func:`form_prior_of`) is the prior on the part's form, and its radii tell a unit
        mix-up (None: the shipped profile's, and no nominal radius from it).
    radius_mm : float or None, mm
        Nominal radius; None: the profile's for ``role`` (when a profile is given), else the cylinder
        with most inliers.
    radius_tolerance_mm : float, mm
        Half-width of the radius window (the same as :func:`measure_pair`'s).
    role : {"inner", "outer"} or None
        Convex spigot or concave bore.
    views : sequence of str
        Further views of the part (``--view``), in the frame of ``path`` (as :func:`measure_pair`'s).

    Raises
    ------
    InputError
        The file is unreadable or invalid, or no credible cylinder is found.
    """
    device = default_profile() if profile is None else profile
    radii = {"inner": device.inner_radius_mm, "outer": device.outer_radius_mm}
    if radius_mm is None and profile is not None and role is not None:
        radius_mm = radii[role]
    scan = _read_views([path, *views], units, viewpoint_mm, method, seed)
    cloud = scan.cloud
    fit = fit_cylinder(
        cloud,
        nominal_radius_mm=radius_mm,
        role=role,
        radius_tolerance_mm=radius_tolerance_mm,
        seed=seed,
        method=method,
        form_prior_mm=form_prior_of(device),
        # The device's parts (the role's, or both), for the unit mix-up warning of an untold radius.
        reference_radii_mm=(radii[role],) if role in radii else tuple(radii.values()),
        **_view_noise(scan, method),
    )
    notes = ()
    if method == "ls" and (radius_mm is not None or role is not None):
        notes = ("note: --method ls associates every finite point: --radius-mm and --role are not used",)
    # The scanner's specification and the temperature in σ, as scan fit's (no station file: SPEC §7).
    fit, budget = cylinder_with_scanner_terms(fit, scan, role, device.scanner)
    document = {**fit_document(fit), "uncertainty_budget": budget}
    if len(scan.views) > 1:
        document["views"] = [view.document() for view in scan.views]
        notes += scan.notes()
    return CylinderMeasurement(cloud, fit, document, notes)


def _view_noise(scan: PartScan, method: str) -> dict:
    """``noise_mm`` for the robust fit of a part seen in several views (each view's own noise, combined);
    nothing for one view, whose noise the fit measures itself, or for ``--method ls``."""
    noise = scan.noise_sigma_mm
    return {} if noise is None or method != "robust" else {"noise_mm": noise}
