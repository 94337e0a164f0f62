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
from metrology.fitting.geometry import Cylinder, canonical_direction, normals_radial, point_blocks
from metrology.fitting.least_squares import fit_least_squares
from metrology.fitting.noise import estimate_noise, facet_sigma, quantisation_sigma, robust_sigma
from metrology.fitting.quality import assess_fit
from metrology.fitting.result import CylinderFit, RefusedFitError, build_fit
from metrology.fitting.scene import OtherPartError, other_cylinders, require_one_part
from metrology.fitting.steps import find_coaxial_steps
from metrology.fitting.trimming import trimmed_fit
from metrology.fitting.unit_mixups import absurd_radius_warning, units_hint, with_declared_units
from metrology.fitting.unseen_form import unseen_form_covariance
from metrology.foundation.options import SCAN_DEFAULTS
from metrology.reading.io import Cloud, HandedCloud, InputError, cloud_arrays, usable_rows

MIN_POINTS = 50  # fewer points than this cannot give a trustworthy 5-parameter fit
_BAND_THRESHOLDS = 4.0  # refinement looks at points within this many detection thresholds
#: ... and at least this share of the radius: the band must hold a part's form (the gate accepts up to
#: 0.5 % of the radius, metrology.fitting.quality.FORM_TO_RADIUS_REFUSE) and RANSAC's start error beside it.
_FORM_BAND_TO_RADIUS = 0.006
_NOISE_TO_THRESHOLD = (
    4.0  # automatic inlier threshold = this many local noise σ (keeps 99.99 % of a Gaussian)
)
_THRESHOLD_ROUNDS = 3  # most re-detections while the automatic threshold settles
_RECENTRE_ROUNDS = 2  # most times the refinement band is centred again on the refined cylinder
_SEED_FIT_POINTS = 60000  # the fit that only seeds the search for coaxial steps runs on about this many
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
    quality = assess_fit(
        fit,
        cloud_arrays(cloud_or_points)[0],
        nominal_radius_mm=nominal_radius_mm,
        radius_tolerance_mm=None if nominal_radius_mm is None else radius_tolerance_mm,
    )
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
    sample = detection_sample(
        work.points, work.normals, work.viewpoint, max_points=MAX_DETECTION_POINTS, rng=rng
    )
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
        work = _within(work, detection.region_mm, _band_mm(inlier_threshold_mm, detection.cylinder.radius))
    trim = dict(angle_tolerance_deg=angle_tolerance_deg, k_sigma=k_sigma, fit_steps=fit_steps)
    cos_tolerance = math.cos(math.radians(angle_tolerance_deg))
    try:
        result, candidate_index = _refine(
            work, sample, detection.cylinder, convex, inlier_threshold_mm, cos_tolerance, **trim
        )
    except ValueError as error:
        raise InputError(f"{work.source}: least-squares refinement failed ({error})") from None
    # A mesh's flat facets sag below the surface: the data's resolution, which the noise estimate misses.
    facets_mm = facet_sigma(getattr(cloud_or_points, "facet_mm", None), float(result.solution.radii[0]))
    inlier_rows = candidate_index[result.inlier_index]
    inlier_points = work.points[inlier_rows]
    work = _inliers_taken(work, cloud_or_points)
    fit = _report(result, work, inlier_points, inlier_rows, convex, max(noise.sigma_mm, facets_mm), form)
    if nominal_radius_mm is not None:  # without a window, any other cylinder (a housing wall) is fair game
        _require_one_part(fit, sample, result.solution, work, threshold_mm=inlier_threshold_mm, **window)
    return fit


def _measured_noise(sample, work: _WorkCloud, noise_mm: float | None, rng):
    """The cloud's NoiseEstimate: from the detection sample (or ``noise_mm``, the caller's), at least
    the rounding of its coordinates."""
    noise = sample.noise or estimate_noise(sample.points, rng=rng, viewpoint_mm=work.viewpoint)
    if noise_mm is not None:  # measured by the caller, view by view: the union's neighbourhoods may straddle
        noise = dataclasses.replace(noise, sigma_mm=float(noise_mm))
    # Depth in steps (a consumer RGB-D camera's) leaves flat terraces: the rounding is the noise floor.
    return dataclasses.replace(noise, sigma_mm=max(noise.sigma_mm, quantisation_sigma(work.points)))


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


@dataclass(frozen=True)
class _WorkCloud:
    """The points a fit works on: finite, centred on ``centre`` (a part 1e6 mm from the origin would lose
    digits in every product of the fit: neighbourhood covariances, expanded distances).

    points : (w, 3) float, mm, relative to ``centre`` (None: the inliers taken); normals : (w, 3) or None;
    viewpoint : (3,) or None, relative to ``centre``; kept : (w,) int, indices among ``n_points`` (None: all).
    """

    points: np.ndarray | None
    normals: np.ndarray | None
    viewpoint: np.ndarray | None
    kept: np.ndarray | None
    n_points: int
    centre: np.ndarray
    source: str
    sha256: str


def _inliers_taken(work: _WorkCloud, cloud_or_points) -> _WorkCloud:
    """``work`` once its inliers are taken: no points or normals (a HandedCloud's let go) at the peak next."""
    if isinstance(cloud_or_points, HandedCloud):
        cloud_or_points.let_normals_go()
    return dataclasses.replace(work, points=None, normals=None)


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


def _working_cloud(cloud_or_points) -> _WorkCloud:
    """The finite points (and normals) of the input, centred; InputError when fewer than ``MIN_POINTS``."""
    rows = usable_rows(cloud_or_points)
    if rows.kept.size < MIN_POINTS:
        raise InputError(
            f"{rows.source}: only {rows.kept.size} usable points, a cylinder fit needs {MIN_POINTS}"
        )
    # A Cloud's mean is the one its reader took (same array, same bits); a bare array's is taken here.
    centre = cloud_or_points.centroid if isinstance(cloud_or_points, Cloud) else rows.points.mean(axis=0)
    return _WorkCloud(
        points=rows.points - centre,
        normals=rows.normals,
        viewpoint=None if rows.viewpoint is None else np.asarray(rows.viewpoint, dtype=np.float64) - centre,
        kept=None if rows.kept.size == rows.n_points else rows.kept,  # every row, in order: no index kept
        n_points=rows.n_points,
        centre=centre,
        source=rows.source,
        sha256=rows.sha256,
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


def _refine(
    work: _WorkCloud,
    sample,
    detected: Cylinder,
    convex,
    threshold_mm,
    cos_tolerance,
    *,
    angle_tolerance_deg,
    k_sigma,
    fit_steps,
):
    """(TrimmedFit, candidate indices into ``work.points``): trimmed least squares near the ``detected``
    cylinder, jointly with the coaxial steps found beside it when ``fit_steps``."""
    start = Cylinder(detected.point, canonical_direction(detected.direction), detected.radius)
    band = _band_mm(threshold_mm, start.radius)
    near = _points_near(work, start, band, cos_tolerance)
    # This fit seeds the search for steps (on the detection sample) and the final fit, so an evenly
    # strided share of the band gives its axis well enough; every point is fitted once, at the end.
    stride = max(1, near.size // _SEED_FIT_POINTS)
    sampled = work.points.take(near[::stride], axis=0)
    # Its covariance is worked out only where it is the answer (every point in it, no steps).
    seed_fit = trimmed_fit(
        sampled, start, initial_threshold_mm=threshold_mm, k_sigma=k_sigma, covariance=False
    )
    for _ in range(_RECENTRE_ROUNDS):
        # RANSAC's cylinder through a lobed part can sit a good part of the band off the surface's
        # least-squares one; the band is then centred again on the refined cylinder, so it holds every crest.
        refined = seed_fit.solution.cylinder()
        if np.max(np.abs(refined.radial_residuals(sampled) - start.radial_residuals(sampled))) < 0.25 * band:
            break
        start = refined
        near = _points_near(work, start, band, cos_tolerance)
        stride = max(1, near.size // _SEED_FIT_POINTS)
        sampled = work.points.take(near[::stride], axis=0)
        threshold = k_sigma * seed_fit.sigma_robust
        seed_fit = trimmed_fit(
            sampled, start, initial_threshold_mm=threshold, k_sigma=k_sigma, covariance=False
        )
    joint = (
        _fit_with_steps(
            work.points, work.normals, sample, seed_fit, convex, threshold_mm, angle_tolerance_deg, k_sigma
        )
        if fit_steps
        else None
    )
    if joint is not None:
        return joint
    if stride == 1:
        return seed_fit.with_covariance(), near  # it already saw every point
    # The seed fit is exactly the warm start trimmed_fit would compute (a strided share of the band,
    # converged): start from it instead of computing it a second time.
    return trimmed_fit(
        work.points.take(near, axis=0),
        seed_fit.solution.cylinder(),
        initial_threshold_mm=k_sigma * seed_fit.sigma_robust,
        k_sigma=k_sigma,
        warm_start_points=None,
    ), near


def _within(work: _WorkCloud, region_mm, margin_mm: float) -> _WorkCloud:
    """``work`` cut to the box ``region_mm`` (2, 3) grown by ``margin_mm``: the object a part was found in."""
    low, high = region_mm[0] - margin_mm, region_mm[1] + margin_mm
    inside = np.all((work.points >= low) & (work.points <= high), axis=1)
    return dataclasses.replace(
        work,
        points=work.points[inside],
        kept=np.flatnonzero(inside) if work.kept is None else work.kept[inside],
        normals=None if work.normals is None else work.normals[inside],
    )


def _points_near(work: _WorkCloud, cylinder: Cylinder, band_mm: float, cos_tolerance: float) -> np.ndarray:
    """Indices into ``work.points`` of the points within ``band_mm`` of ``cylinder`` (radial normals only,
    where the cloud has normals); InputError when fewer than ``MIN_POINTS``."""
    near = _near_any_step(
        work.points, work.normals, cylinder, [cylinder.radius], None, band_mm, cos_tolerance
    )
    if near.size < MIN_POINTS:
        raise InputError(
            f"{work.source}: only {near.size} points near the detected cylinder, need {MIN_POINTS}"
        )
    return near


def _band_mm(threshold_mm: float, radius_mm: float) -> float:
    """Half-width (mm) of the band around a detected cylinder whose points refinement considers."""
    return max(_BAND_THRESHOLDS * threshold_mm, _FORM_BAND_TO_RADIUS * radius_mm)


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


def _fit_with_steps(points, normals, sample, main, convex, threshold_mm, angle_tolerance_deg, k_sigma):
    """Joint fit (TrimmedFit, candidate indices into ``points``) of the nominal step and the coaxial steps
    found beside it, or None when there are none (or they do not hold up): the caller fits one step."""
    axis = main.solution.cylinder()
    main_axial = main.solution.axial
    main_length = float(main_axial.max() - main_axial.min())
    cos_tolerance = math.cos(math.radians(angle_tolerance_deg))
    sample_inliers = np.count_nonzero(np.abs(axis.radial_residuals(sample.points)) < threshold_mm)
    steps = find_coaxial_steps(
        sample.points,
        sample.normals,
        axis,
        convex=convex,
        threshold_mm=threshold_mm,
        cos_angle_tolerance=cos_tolerance,
        min_support=max(30, int(0.03 * sample_inliers)),
        min_length_mm=max(20.0 * threshold_mm, 0.05 * main_length),
    )
    # Radii within the refinement band of the nominal one are its own form (an oval's crests and troughs
    # read as two radii), modelled by its form field, not coaxial steps.
    steps = tuple(
        step for step in steps if abs(step.radius_mm - axis.radius) > _band_mm(threshold_mm, axis.radius)
    )
    if not steps:
        return None  # the common case: no pass over every point needed
    band = _band_mm(threshold_mm, axis.radius)
    margin = 0.05 * main_length
    # A step must be real: enough inliers and a residual spread like the nominal step's. One that is not
    # (an O-ring crown long enough to pass as a step) is dropped and the others are fitted again.
    for _ in range(2):
        if not steps:
            return None
        radii = np.array([axis.radius] + [step.radius_mm for step in steps])
        windows = np.array(
            [[-np.inf, np.inf]]
            + [[s.axial_window_mm[0] - margin, s.axial_window_mm[1] + margin] for s in steps]
        )
        candidate_index = _near_any_step(points, normals, axis, radii, windows, band, cos_tolerance)
        try:
            joint = trimmed_fit(
                points.take(candidate_index, axis=0),
                axis,
                initial_threshold_mm=threshold_mm,
                initial_radii=radii,
                axial_windows=windows,
                k_sigma=k_sigma,
                covariance=False,  # a joint fit whose steps do not hold up is not kept
            )
        except ValueError:
            return None
        rms = [
            math.sqrt(np.mean(joint.solution.residuals[joint.step_of == k] ** 2))
            if np.any(joint.step_of == k)
            else math.inf
            for k in range(radii.size)
        ]
        counts = np.bincount(joint.step_of, minlength=radii.size)
        real = [counts[k] >= 50 and rms[k] <= 2.0 * rms[0] for k in range(1, radii.size)]
        if all(real):
            return joint.with_covariance(), candidate_index
        steps = tuple(step for step, keep in zip(steps, real) if keep)
    return None


def _near_any_step(points, normals, axis: Cylinder, radii, windows, band: float, cos_tolerance):
    """Indices of the points within ``band`` of the nominal step (radius ``radii[0]``) anywhere, or of
    another step inside its axial window (``windows[k]``, along ``axis`` from its point), with a radial
    normal where known."""
    parts = [np.zeros(0, dtype=np.intp)]  # none: no points
    for block in point_blocks(points.shape[0]):  # the same bits as one pass, its temporaries cached
        distance = axis.radial_distances(points[block])
        close = np.abs(distance - radii[0]) < band
        axial = axis.axial_coordinates(points[block]) if len(radii) > 1 else None
        for k in range(1, len(radii)):
            window = (axial >= windows[k, 0]) & (axial <= windows[k, 1])
            close |= (np.abs(distance - radii[k]) < band) & window
        index = np.flatnonzero(close)
        if normals is not None:
            # With a normal for every point, edge points of chamfers and shoulders (within k·σ of the
            # radius but tilted) are dropped before trimming: at a partial arc's end they would tilt the axis.
            chosen = (points[block].take(index, axis=0), normals[block].take(index, axis=0))
            index = index[normals_radial(*chosen, axis, cos_tolerance)]
        parts.append(index + block.start)
    return np.concatenate(parts)


def _report(result, work: _WorkCloud, inlier_points, rows, convex, noise_mm, form: dict) -> CylinderFit:
    """The CylinderFit of a trimmed (joint) fit whose inliers are ``inlier_points``: ``points[rows]``."""
    formed = solve_with_form(inlier_points, result.step_of, result.solution, **form)
    mask = np.zeros(work.n_points, dtype=bool)
    # kept, candidate_index and inlier_index all ascend, so the residuals already follow the mask's order.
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
