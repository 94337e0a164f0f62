"""Fit one cylinder to one scan: usable rows → detect (RANSAC on oriented points) → refine (trimmed least
squares with the form field) → the quality gate.

Public API: :func:`fit_cylinder` (the gate's verdict included) and :func:`fit_cylinder_unchecked`; the
result is :class:`metrology.fitting.result.CylinderFit`, built by :func:`metrology.fitting.result.build_fit`
(its pose.json ``inner``/``outer`` object of SPEC §3 is :func:`metrology.pose.pose_file.fit_document`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.cylindricity import filtered_cylindricity
from metrology.fitting.detect import ROLES, detect_cylinder, detection_sample
from metrology.fitting.form import solve_with_form
from metrology.fitting.form_terms import form_terms
from metrology.fitting.geometry import Cylinder, frame_coordinates, normals_radial, perpendicular_basis
from metrology.fitting.least_squares import fit_least_squares
from metrology.fitting.noise import estimate_noise, facet_sigma, quantisation_sigma, robust_sigma
from metrology.fitting.quality import assess_fit, read_band_mm
from metrology.fitting.refinement import WorkCloud, band_mm, refine
from metrology.fitting.result import CylinderFit, RefusedFitError, build_fit
from metrology.fitting.scene import OtherPartError, other_cylinders, require_one_part
from metrology.fitting.unit_mixups import absurd_radius_warning, units_hint, with_declared_units
from metrology.fitting.unseen_form import unseen_form_covariance
from metrology.foundation.options import SCAN_DEFAULTS
from metrology.reading.handed import HandedCloud
from metrology.reading.io import Cloud, InputError, cloud_arrays, usable_rows

MIN_POINTS = 50  # fewer points than this cannot give a trustworthy 5-parameter fit
_NOISE_TO_THRESHOLD = (
    4.0  # automatic inlier threshold = this many local noise σ (keeps 99.99 % of a Gaussian)
)
_THRESHOLD_ROUNDS = 3  # most re-detections while the automatic threshold settles
#: Detection works on a seeded random selection of at most this many points (normals, noise, RANSAC, the
#: search for steps); refinement always uses every point. Fewer lose a stepped part's short coaxial steps.
MAX_DETECTION_POINTS = 30000


def fit_cylinder(
    cloud_or_points,
    *,
    nominal_radius_mm: float | None = None,
    radius_tolerance_mm: float = SCAN_DEFAULTS.radius_tolerance_mm,
    method: str = "robust",
    form_prior_mm: float = 0.0,
    reference_radii_mm: tuple[float, ...] = (),
    **options,
) -> CylinderFit:
    """Fit the cylinder of one scanned part (SPEC §3), then pass it through the quality gate.

    Takes the parameters of :func:`fit_cylinder_unchecked`. A fit the gate finds not credible (residuals
    far above the cloud's noise, too few inliers, too short an arc or band, a radius out of its window, a
    cone or sphere) is refused with an :class:`InputError` naming the source and the reasons; a weak one
    carries them in ``warnings``. ``method="ls"`` is the plain least-squares association of every finite
    point instead (:func:`metrology.fitting.least_squares.fit_least_squares`: no detection, window,
    trimming or gate; the other options are not used).

    Without ``nominal_radius_mm``, a radius that is one of ``reference_radii_mm`` (the device's parts, mm:
    the front doors pass the profile's) in another length unit is warned of, with the ``--units`` to try.

    Examples
    --------
    A band of a 40 mm bore, 5 µm of noise, far from the origin:

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> angle, z = rng.uniform(0, 2 * np.pi, 5000), rng.uniform(0, 30, 5000)
    >>> r = 40.0 + rng.normal(0, 0.005, 5000)
    >>> points = np.column_stack([r * np.cos(angle), r * np.sin(angle), z]) + [1500.0, 0.0, 0.0]
    >>> fit = fit_cylinder(points, nominal_radius_mm=40.0)
    >>> round(fit.cylinder.radius, 3), np.round(np.abs(fit.cylinder.direction), 3).tolist()
    (40.0, [0.0, 0.0, 1.0])
    >>> bool(fit.sigma_radius_mm < 0.001), fit.warnings
    (True, ())
    """
    if method == "ls":
        return fit_least_squares(cloud_or_points, form_prior_mm=form_prior_mm)
    if method != "robust":
        raise InputError(f"method: expected 'robust' or 'ls', got {method!r}")
    try:
        fit, other_part = (
            fit_cylinder_unchecked(
                cloud_or_points,
                nominal_radius_mm=nominal_radius_mm,
                radius_tolerance_mm=radius_tolerance_mm,
                form_prior_mm=form_prior_mm,
                **options,
            ),
            None,
        )
    except OtherPartError as error:
        fit, other_part = error.fit, error
    except InputError as error:  # the detection's hint of a unit mix-up, for a file that declares its unit
        declared = with_declared_units(str(error), getattr(cloud_or_points, "declared_units", None))
        if declared == str(error):
            raise
        raise InputError(declared) from None
    try:
        quality = assess_fit(
            fit,
            _gate_points(cloud_or_points, fit),
            nominal_radius_mm=nominal_radius_mm,
            radius_tolerance_mm=None if nominal_radius_mm is None else radius_tolerance_mm,
        )
    finally:  # the gate's points go whatever it decides
        if isinstance(cloud_or_points, HandedCloud):
            cloud_or_points.let_near_points_go()
    # The radius the cloud gives, set against the part's size: given, else the device's (the caller's).
    references = (nominal_radius_mm,) if nominal_radius_mm is not None else tuple(reference_radii_mm)
    if not quality.credible:
        declared = getattr(cloud_or_points, "declared_units", None)
        hint = "".join(units_hint(fit.cylinder.radius, reference, declared) for reference in references[:1])
        # Both words where both apply: a sphere's bands look like rival cylinders, two parts like a barrel.
        also = f"; and {other_part.problem}" if other_part is not None else ""
        raise RefusedFitError(
            f"{fit.source}: not a credible cylinder (r {fit.cylinder.radius:.2f} mm): "
            + "; ".join(quality.refusals)
            + hint
            + also,
            fit,
            quality.second_surfaces + other_cylinders(other_part),
        )
    if other_part is not None:
        raise RefusedFitError(str(other_part), fit, other_cylinders(other_part))
    absurd = None if nominal_radius_mm is not None else absurd_radius_warning(fit.cylinder.radius, references)
    return dataclasses.replace(fit, warnings=quality.warnings + ((absurd,) if absurd else ()))


def fit_cylinder_unchecked(
    cloud_or_points,
    *,
    nominal_radius_mm: float | None = None,
    role: str | None = None,
    radius_tolerance_mm: float = SCAN_DEFAULTS.radius_tolerance_mm,
    seed: int = 0,
    inlier_threshold_mm: float | None = None,
    angle_tolerance_deg: float = 20.0,
    k_sigma: float = 3.0,
    fit_steps: bool = True,
    remove_planes: bool = True,
    noise_mm: float | None = None,
    **form,
) -> CylinderFit:
    """Fit the cylinder of one scanned part (SPEC §3), without the quality gate.

    Parameters
    ----------
    cloud_or_points : Cloud or (n, 3) float array, mm
        The scan; a Cloud's normals and viewpoint are used when present.
    nominal_radius_mm : float or None, mm
        Expected radius of the nominal (first) step; None: the cylinder with most inliers.
    role : {"inner", "outer"} or None
        "inner": convex spigot, "outer": concave bore. With oriented normals (from the file, or a
        viewpoint) only points of that convexity count and a contradiction is an error; without, the role
        acts through the radius window alone.
    radius_tolerance_mm : float, mm
        Half-width of the radius window around the nominal.
    seed : int
        Seed of every random choice (same input + seed → identical result).
    inlier_threshold_mm : float or None, mm
        RANSAC inlier distance; also the starting trimming band (then k·σ takes over). None: measured on
        the cloud, ``4 σ_local`` (:func:`metrology.fitting.noise.noise_from_covariances`, or
        :func:`metrology.fitting.noise.estimate_noise` when the cloud has normals), so a 20 µm metrology
        scan and a millimetre-noise stereo scan both work untuned; an explicit value wins.
    angle_tolerance_deg : float, degrees
        RANSAC normal agreement.
    k_sigma : float
        Trimming at k·σ_robust.
    fit_steps : bool
        Look for other coaxial steps and fit them jointly with the nominal one.
    remove_planes : bool
        Remove dominant planes (fixture, table) before detection.
    noise_mm : float or None, mm
        The cloud's noise where the caller measured it (several views: each view's own, combined,
        :mod:`metrology.views`); None: measured here, on the detection sample.
    **form
        ``form_prior_mm`` (mm, default 0: an ideal part) and ``form_test`` (default True), passed to
        :func:`metrology.fitting.form.solve_with_form`: the form a part may carry unseen, the profile's.

    Returns
    -------
    CylinderFit

    Raises
    ------
    InputError
        One line starting with the source: too few points, no cylinder near the nominal radius, or the
        role's convexity contradicted.
    """
    _check_options(
        role,
        nominal_radius_mm,
        radius_tolerance_mm=radius_tolerance_mm,
        inlier_threshold_mm=inlier_threshold_mm,
        k_sigma=k_sigma,
        angle_tolerance_deg=angle_tolerance_deg,
    )
    work = _working_cloud(cloud_or_points)
    # Convexity needs oriented normals: normals from the file, or a viewpoint to turn estimated ones
    # toward. Without either (merged views, a part frame with the origin inside the part) estimated
    # normals face an arbitrary side, so no convexity vote is taken (SPEC §3).
    oriented = work.normals is not None or work.viewpoint is not None
    rng = np.random.default_rng(seed)
    sample = _detection_sample(work, rng)
    noise = _measured_noise(sample, work, noise_mm, rng)
    window = dict(
        nominal_radius_mm=nominal_radius_mm,
        radius_tolerance_mm=radius_tolerance_mm,
        role=role if oriented else None,
        angle_tolerance_deg=angle_tolerance_deg,
        rng=rng,
    )
    detection, inlier_threshold_mm = _detection(
        sample, work.source, noise, window, inlier_threshold_mm, remove_planes
    )
    convex = detection.convex if oriented else None
    if detection.region_mm is not None:
        work = _within(work, detection.region_mm, band_mm(inlier_threshold_mm, detection.cylinder.radius))
    trim = dict(convex=convex, angle_tolerance_deg=angle_tolerance_deg, k_sigma=k_sigma, fit_steps=fit_steps)
    cos_tolerance = math.cos(math.radians(angle_tolerance_deg))
    try:
        result, candidate_index = refine(
            work, sample, detection.cylinder, inlier_threshold_mm, cos_tolerance, **trim
        )
    except ValueError as error:
        raise InputError(f"{work.source}: least-squares refinement failed ({error})") from None
    # A mesh's flat facets sag below the surface: the data's resolution, which the noise estimate misses.
    facets_mm = facet_sigma(getattr(cloud_or_points, "facet_mm", None), float(result.solution.radii[0]))
    inlier_rows = candidate_index[result.inlier_index]
    inlier_points = work.centred(inlier_rows)
    # Read only through the inlier rows from here: let go before the form's joint step (the fit's peak).
    del candidate_index
    result = dataclasses.replace(result, inlier_index=None)
    noise_mm = max(noise.sigma_mm, facets_mm)
    work = _inliers_taken(work, inlier_rows, result.solution.cylinder(0), noise_mm)
    fit = _report(result, work, inlier_points, inlier_rows, convex, noise_mm, form)
    if nominal_radius_mm is not None:  # without a window, any other cylinder (a housing wall) is fair game
        _require_one_part(fit, sample, result.solution, work, threshold_mm=inlier_threshold_mm, **window)
    return fit


def _detection_sample(work: WorkCloud, rng):
    """The detection's OrientedSample of ``work`` (:func:`metrology.fitting.detect.detection_sample`): its
    chosen rows alone centred."""
    points, normals, viewpoint = work.points, work.normals, work.viewpoint
    return detection_sample(
        points, normals, viewpoint, max_points=MAX_DETECTION_POINTS, rng=rng, centre=work.centre
    )


def _measured_noise(sample, work: WorkCloud, noise_mm: float | None, rng):
    """The cloud's NoiseEstimate: from the detection sample (or ``noise_mm``, the caller's), at least
    the rounding of its coordinates."""
    noise = sample.noise or estimate_noise(sample.points, rng=rng, viewpoint_mm=work.viewpoint)
    if noise_mm is not None:  # measured by the caller, view by view: the union's neighbourhoods may straddle
        noise = dataclasses.replace(noise, sigma_mm=float(noise_mm))
    # Depth in steps (a consumer RGB-D camera's) leaves flat terraces: the rounding is the noise floor.
    floor = max(quantisation_sigma(work.centred_column(j)[:, None]) for j in range(3))
    return dataclasses.replace(noise, sigma_mm=max(noise.sigma_mm, floor))


def _detection(sample, source: str, noise, window: dict, inlier_threshold_mm, remove_planes: bool):
    """(Detection, inlier threshold mm) on the detection sample: at ``inlier_threshold_mm``, or where None
    at the threshold measured on the cloud (:func:`_detect_at_measured_threshold`). ``window``: the
    nominal radius, its tolerance, the role, the angle tolerance and the rng of the detection."""
    detect = functools.partial(detect_cylinder, sample, source=source, remove_planes=remove_planes, **window)
    if inlier_threshold_mm is not None:
        return detect(threshold_mm=inlier_threshold_mm), inlier_threshold_mm
    cos_tolerance = math.cos(math.radians(window["angle_tolerance_deg"]))
    return _detect_at_measured_threshold(detect, sample, noise, cos_tolerance)


def _require_one_part(fit: CylinderFit, sample, solution, work, **window) -> None:
    """``require_one_part`` of ``solution`` in its window; the OtherPartError carries ``fit`` for the gate."""
    try:
        require_one_part(
            sample, solution.cylinder(0), solution.radii, source=work.source, origin_mm=work.centre, **window
        )
    except OtherPartError as other_part:
        other_part.fit = fit
        raise


#: The points a fit that lets its cloud's points go keeps for its gate lie within this many times the
#: gate's band (:func:`metrology.fitting.quality.read_band_mm`) of the refined cylinder: the joint form
#: step, which comes between, moves the surface by far less than the band.
_NEAR_BAND_MARGIN = 2.0
_NEAR_CHUNK = 1 << 16  # rows per block of the pass that picks them: its temporaries stay small


@dataclass(frozen=True)
class NearPoints:
    """What a fit keeps of a cloud whose points it lets go, for its quality gate: the points (in their
    order) within ``half_width_mm`` of the ``refined`` cylinder (world frame), and the farthest any point
    of the cloud lies from its axis point (``reach_mm``), which bounds how far the final cylinder's
    surface can have moved at any point."""

    points: np.ndarray
    refined: Cylinder
    half_width_mm: float
    reach_mm: float

    def hold(self, fit: CylinderFit) -> bool:
        """Whether these points are every point of the cloud the gate reads about ``fit``: its widest band
        plus the most the surface moved (axis, direction over the reach, radius) within ``half_width_mm``,
        and each inlier's axial position stated by the fit."""
        band_mm = read_band_mm(float(fit.cylinder.radius), float(fit.noise_sigma_mm))
        axial = fit.inlier_axial_mm
        if band_mm is None or axial is None or len(axial) != fit.n_inliers:
            return False
        before, after = self.refined, fit.cylinder
        offset = np.asarray(before.point, float) - np.asarray(after.point, float)
        direction = np.asarray(after.direction, float)
        apart_mm = float(np.linalg.norm(offset - (offset @ direction) * direction))  # a0 to the final axis
        turn = min(np.linalg.norm(before.direction - direction), np.linalg.norm(before.direction + direction))
        moved_mm = apart_mm + (self.reach_mm + apart_mm) * float(turn) + abs(after.radius - before.radius)
        return band_mm + moved_mm + 1e-9 * self.half_width_mm < self.half_width_mm


def _hand_points_back(work: WorkCloud, inlier_rows, refined_centred: Cylinder, noise_mm: float) -> None:
    """Where ``work`` was handed a cloud that does not keep its points, let them go
    (:meth:`metrology.reading.handed.HandedCloud.let_points_go`), keeping its inliers' share and the
    :class:`NearPoints` its gate reads; where the gate's band is not known yet (its σ is the residual RMS),
    keep them all."""
    if work.handed is None or work.handed.keeps_points:
        return
    band_mm = read_band_mm(float(refined_centred.radius), noise_mm)
    if band_mm is None:
        return
    points = work.handed.points
    refined = dataclasses.replace(refined_centred, point=np.asarray(refined_centred.point) + work.centre)
    half_width_mm = _NEAR_BAND_MARGIN * band_mm
    radius_mm = float(refined.radius)
    # Within half_width_mm of the surface: the squared distance from the axis between these two.
    low2 = (radius_mm - half_width_mm) ** 2 if radius_mm > half_width_mm else -1.0
    high2 = (radius_mm + half_width_mm) ** 2
    frame = np.vstack([refined.direction, perpendicular_basis(refined.direction)])
    near, reach2 = [], 0.0
    for start in range(0, points.shape[0], _NEAR_CHUNK):
        along, across_u, across_v = frame_coordinates(
            points[start : start + _NEAR_CHUNK], refined.point, frame
        ).T
        radial2 = across_u * across_u
        radial2 += across_v * across_v
        near.append(start + np.flatnonzero((radial2 > low2) & (radial2 < high2)))
        along *= along
        along += radial2
        reach2 = max(reach2, float(along.max()))
    reach_mm = math.sqrt(reach2)
    rows = np.concatenate(near)
    kept = NearPoints(points.take(rows, axis=0), refined, half_width_mm, reach_mm)
    work.handed.let_points_go(inlier_rows if work.kept is None else work.kept[inlier_rows], kept)


def _gate_points(cloud_or_points, fit: CylinderFit):
    """The points the quality gate judges ``fit`` by: the cloud's, or where its fit let them go, the
    :class:`NearPoints` it kept (InputError where they do not hold all the gate reads)."""
    near = getattr(cloud_or_points, "near_points", None)
    if near is None:
        return cloud_arrays(cloud_or_points)[0]
    if not near.hold(fit):
        raise InputError(
            f"{fit.source}: the fit moved its cylinder beyond the points kept near it for the quality gate: "
            "measure it with its points kept (--plot)"
        )
    return near.points


def _inliers_taken(work: WorkCloud, inlier_rows, refined: Cylinder, noise_mm: float) -> WorkCloud:
    """``work`` once its inliers (``inlier_rows`` of its points, of the ``refined`` cylinder, centred) are
    taken: no points or normals (a HandedCloud's let go, its points where it keeps none:
    :func:`_hand_points_back`) at the peak next."""
    _hand_points_back(work, inlier_rows, refined, noise_mm)
    work.let_normals_go()
    return dataclasses.replace(work, points=None)


def _check_options(role, nominal_radius_mm, **positive) -> None:
    """InputError unless ``role`` is known and every option that must be a positive number is one."""
    if role is not None and role not in ROLES:
        raise InputError(f"role: expected 'inner', 'outer' or None, got {role!r}")
    for name, value in positive.items():
        if value is None and name == "inlier_threshold_mm":
            continue
        if not (
            isinstance(value, (int, float, np.integer, np.floating)) and np.isfinite(value) and value > 0
        ):
            raise InputError(f"{name}: expected a positive number, got {value!r}")
    if nominal_radius_mm is not None and not (np.isfinite(nominal_radius_mm) and nominal_radius_mm > 0):
        raise InputError(f"nominal_radius_mm: expected a positive radius, got {nominal_radius_mm!r}")


def _working_cloud(cloud_or_points) -> WorkCloud:
    """The finite points (and normals) of the input, centred; InputError when fewer than ``MIN_POINTS``."""
    rows = usable_rows(cloud_or_points)
    if rows.kept.size < MIN_POINTS:
        raise InputError(
            f"{rows.source}: only {rows.kept.size} usable points, a cylinder fit needs {MIN_POINTS}"
        )
    # A Cloud's mean is the one its reader took (same array, same bits); a bare array's is taken here.
    centre = cloud_or_points.centroid if isinstance(cloud_or_points, Cloud) else rows.points.mean(axis=0)
    return WorkCloud(
        points=rows.points,
        normals=rows.normals,
        viewpoint=None if rows.viewpoint is None else np.asarray(rows.viewpoint, dtype=np.float64) - centre,
        kept=None if rows.kept.size == rows.n_points else rows.kept,  # every row, in order: no index kept
        n_points=rows.n_points,
        centre=centre,
        source=rows.source,
        sha256=rows.sha256,
        handed=cloud_or_points if isinstance(cloud_or_points, HandedCloud) else None,
    )


def _detect_at_measured_threshold(detect, sample, noise, cos_tolerance):
    """(Detection, threshold mm) with the inlier threshold measured on the cloud, not assumed.

    Local noise is a good first guess on dense scans, but clutter in a sparse cloud inflates it (a stray
    point in a neighbourhood); the spread of the detected cylinder's own residuals then tells the real
    noise, and detection reruns at that scale until the two agree within 2×.
    """
    threshold_mm = _automatic_threshold(noise)
    detection = detect(threshold_mm=threshold_mm)
    for _ in range(_THRESHOLD_ROUNDS):
        measured = _NOISE_TO_THRESHOLD * _sample_residual_sigma(
            detection.cylinder, sample, threshold_mm, cos_tolerance
        )
        # Exact geometry (an analytic cloud) leaves residuals of 0: the data's resolution is the floor.
        measured = max(measured, _resolution_threshold(noise))
        if not measured < 0.5 * threshold_mm:
            break
        threshold_mm = measured
        detection = detect(threshold_mm=threshold_mm)
    return detection, threshold_mm


def _within(work: WorkCloud, region_mm, margin_mm: float) -> WorkCloud:
    """``work`` cut to the box ``region_mm`` (2, 3) grown by ``margin_mm``: the object a part was found in."""
    low, high = region_mm[0] - margin_mm, region_mm[1] + margin_mm
    inside = np.ones(work.points.shape[0], dtype=bool)
    for axis in range(3):  # coordinate by coordinate, centred: no (w, 3) temporaries
        coordinate = work.centred_column(axis)
        inside &= (coordinate >= low[axis]) & (coordinate <= high[axis])
    return dataclasses.replace(
        work,
        points=work.points[inside],
        kept=np.flatnonzero(inside) if work.kept is None else work.kept[inside],
        normals=None if work.normals is None else work.normals[inside],
    )


def _automatic_threshold(noise) -> float:
    """RANSAC inlier distance from the cloud's noise (a NoiseEstimate): ``_NOISE_TO_THRESHOLD · σ_local``, mm.

    A noise-free cloud would give 0; the floor of 1 % of the point spacing keeps RANSAC's distance test
    meaningful there.
    """
    return max(_NOISE_TO_THRESHOLD * noise.sigma_mm, _resolution_threshold(noise))


def _resolution_threshold(noise) -> float:  # the smallest inlier distance, mm: 1 % of the point spacing
    return max(0.01 * noise.spacing_mm, 1e-9)


def _sample_residual_sigma(cylinder: Cylinder, sample, threshold_mm: float, cos_tolerance: float) -> float:
    """MAD σ (mm) of the residuals of the sample points within ``threshold_mm`` of ``cylinder`` whose normal
    is radial: the noise of the detected surface itself, robust to the grooves and clutter inside the band."""
    residuals = cylinder.radial_residuals(sample.points)
    on_surface = (np.abs(residuals) < threshold_mm) & normals_radial(
        sample.points, sample.normals, cylinder, cos_tolerance
    )
    if np.count_nonzero(on_surface) < MIN_POINTS:
        return math.inf  # too few to judge: keep the threshold
    return robust_sigma(residuals[on_surface])


def _report(result, work: WorkCloud, inlier_points, rows, convex, noise_mm, form: dict) -> CylinderFit:
    """The CylinderFit of a trimmed (joint) fit whose inliers are ``inlier_points``: the work's points at
    ``rows``, centred."""
    formed = solve_with_form(inlier_points, result.step_of, result.solution, **form)
    mask = np.zeros(work.n_points, dtype=bool)
    # rows and kept both ascend, so the residuals already follow the mask's order.
    mask[rows if work.kept is None else work.kept[rows]] = True
    unseen = unseen_form_covariance(
        inlier_points,
        result.step_of,
        formed.solution,
        form_prior_mm=formed.prior_amplitude_mm,
        fitted_jointly=formed.joint,
    )
    if formed.prior_covariance is not None:  # the prior's share of the joint posterior: form unseen too
        unseen = unseen + formed.prior_covariance
    return build_fit(
        formed.solution,
        inlier_points,
        result.step_of,
        centre=work.centre,
        inlier_mask=mask,
        unseen=unseen,
        source=work.source,
        sha256=work.sha256,
        convex=convex,
        noise_sigma_mm=noise_mm,
        form_prior_mm=formed.prior_amplitude_mm,
        method="robust",
        dense_run=True,
        cylindricity_mm=filtered_cylindricity(formed.field, formed.sample),
        form=form_terms(formed.field),
        deformed_rms_mm=formed.deformed_rms_mm,
        form_fitted_jointly=formed.joint,
        form_field=formed.field,
    )
