"""Detection of a cylinder in a scan: the oriented sample, RANSAC in a radius window, and where it misses.

The sample (:func:`detection_sample`) is a seeded thinning of the cloud with oriented normals (the file's,
else estimated by :mod:`metrology.reading.normals`, whose neighbourhoods also measure the noise).
:func:`detect_cylinder` removes dominant planes, runs RANSAC (:mod:`metrology.fitting.ransac`) for the
role's convexity within the radius window, and where that misses tries object by object (Euclidean
clusters) and, with a told radius, a search over axis directions (:mod:`metrology.fitting.detect_axis`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.clusters import euclidean_clusters
from metrology.fitting.detect_axis import SEARCH_POINTS, search_axis
from metrology.fitting.geometry import Cylinder, angles_around_axis, angular_coverage_deg
from metrology.fitting.noise import NoiseEstimate, noise_from_covariances
from metrology.fitting.planes import remove_dominant_planes
from metrology.fitting.ransac import (
    POLISHING_POINTS,
    SCORING_POINTS,
    SCREENING_POINTS,
    best_polished,
    draw_leaders,
    role_scores,
)
from metrology.fitting.scoring import scoring_dtype
from metrology.fitting.unit_mixups import units_hint
from metrology.foundation.files import InputError
from metrology.reading.normals import normals_and_covariances

ROLES = {"inner": True, "outer": False}  # role → required convexity (True: convex spigot)


@dataclass(frozen=True)
class OrientedSample:
    """The points detection works on: a thinned copy of the cloud with oriented unit normals.

    Attributes
    ----------
    points : (s, 3) float, mm
    normals : (s, 3) float
        Unit normals, oriented toward the sensor (file normals as given, estimated ones flipped toward
        the viewpoint or the origin).
    noise : NoiseEstimate or None
        The noise measured on the same neighbourhoods that gave the estimated normals
        (:func:`noise_from_covariances`); None for file normals (then :func:`estimate_noise` measures it).
    """

    points: np.ndarray
    normals: np.ndarray
    noise: NoiseEstimate | None = None


@dataclass(frozen=True)
class Detection:
    """The best RANSAC candidate after polishing.

    Attributes
    ----------
    cylinder : Cylinder
        Detected cylinder (accurate to a fraction of the threshold).
    convex : bool or None
        Majority convexity of its inliers (None when the normals cannot tell: a split vote).
    region_mm : (2, 3) float or None, mm
        Where the part was found when it was found within one object of a scene (the lower and upper
        corners of that object's points): refinement keeps to it. None: anywhere.
    """

    cylinder: Cylinder
    convex: bool | None
    region_mm: np.ndarray | None = None


def detection_sample(
    points, normals, viewpoint, *, max_points: int, rng: np.random.Generator, centre=None
) -> OrientedSample:
    """The oriented sample detection runs on: at most ``max_points`` points with normals.

    Larger clouds are thinned by a seeded random selection. A voxel grid would even out the density,
    but it also promotes sparse clutter (every stray point keeps a voxel of its own while the dense
    surface is merged), which lowers the inlier ratio RANSAC lives on; random thinning keeps it.
    Normals come from the cloud when it has them, else from :func:`estimate_normals` on the sample,
    whose neighbourhoods also measure the noise (``noise``). ``centre`` (3,) mm: the sample's points
    are given relative to it (the chosen rows centred, not the whole cloud; ``viewpoint`` already is).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] > max_points:
        chosen = np.sort(rng.choice(points.shape[0], max_points, replace=False))
        points = points.take(chosen, axis=0)  # by index: a few times faster than fancy indexing
        normals = None if normals is None else np.asarray(normals).take(chosen, axis=0)
    if centre is not None:
        points = points - centre
    if normals is not None:
        return OrientedSample(points=points, normals=np.asarray(normals, dtype=np.float64))
    normals, covariances = normals_and_covariances(points, viewpoint)
    # With the sensor known, the noise may be the beam's: each neighbourhood's incidence tells it.
    noise = noise_from_covariances(
        normals, covariances, points=None if viewpoint is None else points, viewpoint_mm=viewpoint
    )
    return OrientedSample(points=points, normals=normals, noise=noise)


def detect_cylinder(
    sample: OrientedSample,
    *,
    source: str,
    nominal_radius_mm: float | None,
    radius_tolerance_mm: float,
    role: str | None,
    threshold_mm: float,
    angle_tolerance_deg: float,
    rng: np.random.Generator,
    confidence: float = 0.999,
    min_iterations: int = 256,
    max_iterations: int = 20000,
    min_arc_deg: float = 60.0,
    remove_planes: bool = True,
    explain_miss: bool = True,
    search_axes: bool = True,
    search_clusters: bool = True,
) -> Detection:
    """Find the cylinder of ``role`` near ``nominal_radius_mm`` (or the one with most inliers).

    Parameters
    ----------
    sample : OrientedSample
        Oriented detection sample.
    source : str
        Name of the cloud, for error messages.
    nominal_radius_mm : float or None, mm
        Centre of the radius window; None: any radius up to the sample's diagonal.
    radius_tolerance_mm : float, mm
        Half-width of the radius window.
    role : {"inner", "outer"} or None
        Inner part = convex spigot, outer part = concave bore; only points of that convexity count.
    threshold_mm : float, mm
        Inlier distance.
    angle_tolerance_deg : float, degrees
        Inlier normal agreement.
    rng : numpy.random.Generator
        Source of every random choice (same seed → same detection).
    confidence : float
        Stop drawing pairs once a better candidate would have been found with this probability.
    explain_miss : bool
        On a miss, search once more at any radius to say what is there instead (False: a plain miss).
    search_axes : bool
        With a nominal radius, a miss of the oriented-pair search (poor normals: sparse, narrow, thin or
        small) is followed by the axis-direction search
        (:func:`metrology.fitting.detect_axis.search_axis`) on the whole sample.
    search_clusters : bool
        With a nominal radius, a miss of both searches on what the planes left is followed by a search
        within each object apart from the others (:func:`metrology.fitting.clusters.euclidean_clusters`):
        a part that is a few per cent of a table scene.

    Raises
    ------
    InputError
        "<source>: no cylinder near the nominal radius …" or "<source>: looks like a concave bore, …".
    """
    if role is not None and role not in ROLES:
        raise ValueError(f"role: expected 'inner', 'outer' or None, got {role!r}")
    wanted_convex = None if role is None else ROLES[role]
    search = dict(confidence=confidence, min_iterations=min_iterations, max_iterations=max_iterations)
    cos_tolerance = math.cos(math.radians(angle_tolerance_deg))
    whole = sample
    if remove_planes:
        sample = remove_dominant_planes(
            sample, threshold_mm=threshold_mm, cos_angle_tolerance=cos_tolerance, rng=rng
        )
    # The search looks past the planes first (a table scene), then at everything (a narrow strip of a
    # thin part can pass for a plane and be removed with one).
    common = dict(
        source=source,
        nominal_radius_mm=nominal_radius_mm,
        radius_tolerance_mm=radius_tolerance_mm,
        threshold_mm=threshold_mm,
        angle_tolerance_deg=angle_tolerance_deg,
        rng=rng,
    )
    fallback = None
    if nominal_radius_mm is not None and (search_axes or search_clusters):
        by_object = dict(common, role=role, min_arc_deg=min_arc_deg)
        fallback = _fallback_of(sample, whole, search_axes, search_clusters, by_object)
    n_sample = sample.points.shape[0]
    if n_sample < 50:
        return _too_few_points(fallback, n_sample, whole.points.shape[0], source)
    found = _pair_search(sample, common, search, cos_tolerance, wanted_convex, min_arc_deg)
    if found is not None:
        return found
    return _after_miss(
        fallback,
        explain_miss
        and functools.partial(
            _miss, sample, wanted_convex=wanted_convex, min_arc_deg=min_arc_deg, **common, **search
        ),
        source,
    )


def _pair_search(sample, common: dict, search: dict, cos_tolerance, wanted_convex, min_arc_deg):
    """The oriented-pair RANSAC's Detection on ``sample``, or None on a miss (no candidate, fewer inliers
    than 1 % of the sample, or an arc shorter than ``min_arc_deg``). ``common``: source, the radius
    window, threshold and rng of :func:`detect_cylinder`; ``search``: its iteration limits."""
    n_sample = sample.points.shape[0]
    # Centre the coordinates: the expanded distance formula of the scoring loses digits far from 0.
    origin = sample.points.mean(axis=0)
    points = sample.points - origin
    best, best_mask, best_radial = _ransac(
        points,
        sample.normals,
        source=common["source"],
        window=_radius_window(points, common["nominal_radius_mm"], common["radius_tolerance_mm"]),
        threshold_mm=common["threshold_mm"],
        cos_tolerance=cos_tolerance,
        wanted_convex=wanted_convex,
        rng=common["rng"],
        **search,
    )
    best_count = 0 if best_mask is None else int(np.count_nonzero(best_mask))
    arc = angular_coverage_deg(angles_around_axis(points[best_mask], best)) if best is not None else 0.0
    if best is None or best_count < max(20, 0.01 * n_sample) or arc < min_arc_deg:
        return None
    cylinder = Cylinder(best.point + origin, best.direction, best.radius)
    return Detection(cylinder=cylinder, convex=_convexity_vote(best_radial[best_mask]))


def _fallback_of(sample, whole, search_axes: bool, search_clusters: bool, by_object: dict):
    """The searches a miss falls back on (:func:`_fallback_detection`), over what the planes left and the
    whole sample, and object by object within what the planes left."""
    return functools.partial(
        _fallback_detection,
        (sample, whole) if sample is not whole else (whole,),
        search_axes,
        sample if search_clusters and sample is not whole else None,
        by_object,
    )


def _convexity_vote(normal_radial) -> bool | None:
    """Majority convexity of the inliers from their normals' radial components: True (convex) or False
    when at least 80 % agree; None for a split vote (the normals were not oriented)."""
    count = normal_radial.size
    votes_convex = int(np.count_nonzero(normal_radial > 0))
    votes_concave = count - votes_convex
    return True if votes_convex >= 0.8 * count else False if votes_concave >= 0.8 * count else None


def _too_few_points(fallback, n_sample: int, n_whole: int, source: str) -> Detection:
    """The fallback's detection where too few points are left beside the planes, else the InputError."""
    if (found := fallback() if fallback else None) is not None:
        return found
    on_planes = n_whole - n_sample
    raise InputError(
        f"{source}: only {n_sample} points left for cylinder detection (need at least 50)"
        + (f": {on_planes} of the {n_whole} sample points lie on planes" if on_planes else "")
    )


def _radius_window(points, nominal_radius_mm, radius_tolerance_mm) -> tuple[float, float]:
    """The radii (mm) a candidate may have: the nominal's window, else 1 % of the sample's diagonal
    up to it."""
    if nominal_radius_mm is None:
        diagonal = float(np.linalg.norm(np.ptp(points, axis=0)))
        return 0.01 * diagonal, diagonal
    return nominal_radius_mm - radius_tolerance_mm, nominal_radius_mm + radius_tolerance_mm


def _ransac(
    points,
    normals,
    *,
    source,
    window,
    threshold_mm,
    cos_tolerance,
    wanted_convex,
    rng,
    confidence,
    min_iterations,
    max_iterations,
):
    """(Cylinder or None, inlier mask, normals' radial components) of the best polished RANSAC candidate
    on the centred sample ``points``; InputError where the other convexity clearly wins (parts swapped)."""
    n_sample = points.shape[0]
    dtype = scoring_dtype(threshold_mm, float(np.linalg.norm(np.ptp(points, axis=0))))
    # Two scoring sets: every candidate is screened on a small one, the leaders rescored on a larger one.
    scoring = rng.choice(n_sample, min(SCORING_POINTS, n_sample), replace=False)
    score = functools.partial(
        role_scores,
        threshold_mm=threshold_mm,
        cos_tolerance=cos_tolerance,
        wanted_convex=wanted_convex,
        dtype=dtype,
    )
    leaders, best_right, best_wrong = draw_leaders(
        points,
        normals,
        scoring[:SCREENING_POINTS],
        window,
        score,
        rng,
        confidence=confidence,
        min_iterations=min_iterations,
        max_iterations=max_iterations,
    )
    n_screening = min(SCREENING_POINTS, scoring.size)
    if wanted_convex is not None and best_wrong > 2 * best_right and best_wrong >= 0.02 * n_screening:
        found = "convex spigot" if not wanted_convex else "concave bore"
        expected = "convex spigot" if wanted_convex else "concave bore"
        raise InputError(f"{source}: looks like a {found}, not a {expected} — inner and outer swapped?")
    polishing = np.sort(rng.choice(n_sample, min(POLISHING_POINTS, n_sample), replace=False))
    best, best_mask, best_radial = best_polished(
        leaders,
        points,
        normals,
        scoring,
        polishing,
        window,
        score,
        threshold_mm,
        cos_tolerance,
        wanted_convex,
    )
    return best, best_mask, best_radial


def _after_miss(fallback, miss, source) -> Detection:
    """After the pair search missed: the axis search's detection (``fallback``, or None to skip it), else
    ``miss()``'s Detection, else its error raised (``miss`` False: a plain "no cylinder found")."""
    if (found := fallback() if fallback else None) is not None:
        return found
    outcome = miss() if miss else InputError(f"{source}: no cylinder found")
    if isinstance(outcome, Detection):
        return outcome
    try:
        raise outcome
    finally:
        # The error's traceback holds this frame: without this, the frame would hold the error, a cycle
        # that keeps every caller's arrays (a whole fit's working cloud) alive until the garbage collector.
        del outcome


def _fallback_detection(samples, search_axes: bool, objects_sample, by_object: dict) -> Detection | None:
    """After the pair search missed: the axis search on ``samples`` (when ``search_axes``), else the search
    object by object in ``objects_sample`` (what the planes left; None skips it), else None."""
    found = None
    if search_axes:
        found = _axis_search_detection(
            samples,
            by_object["nominal_radius_mm"],
            by_object["radius_tolerance_mm"],
            by_object["threshold_mm"],
            by_object["rng"],
        )
    if found is None and objects_sample is not None:
        found = _object_by_object_detection(objects_sample, by_object)
    return found


#: Objects searched one by one after a miss: at most this many, the largest first, of at least this
#: many points.
_MAX_OBJECTS = 12
_MIN_OBJECT_POINTS = 50


def _object_by_object_detection(sample: OrientedSample, by_object: dict) -> Detection | None:
    """The first detection within one of ``sample``'s objects (Euclidean clusters, largest first), with
    that object's region, or None."""
    for index in euclidean_clusters(sample.points, min_points=_MIN_OBJECT_POINTS)[:_MAX_OBJECTS]:
        one = OrientedSample(points=sample.points[index], normals=sample.normals[index])
        try:
            found = detect_cylinder(
                one, **by_object, remove_planes=False, explain_miss=False, search_clusters=False
            )
        except InputError:
            continue
        return dataclasses.replace(
            found, region_mm=np.stack([one.points.min(axis=0), one.points.max(axis=0)])
        )
    return None


def _axis_search_detection(
    samples, nominal_radius_mm, radius_tolerance_mm, threshold_mm, rng
) -> Detection | None:
    """Detection by the axis-direction search on the first of ``samples`` where it finds something of
    weight, or None."""
    for sample in samples:
        if sample.points.shape[0] < 6:
            continue
        found = search_axis(
            sample.points,
            nominal_radius_mm=nominal_radius_mm,
            radius_tolerance_mm=radius_tolerance_mm,
            threshold_mm=threshold_mm,
            rng=rng,
        )
        if found is not None and found.inliers >= max(20, 0.01 * min(sample.points.shape[0], SEARCH_POINTS)):
            return Detection(cylinder=found.cylinder, convex=None)  # normals too poor to vote
    return None


def _miss(
    sample,
    source,
    nominal_radius_mm,
    radius_tolerance_mm,
    threshold_mm,
    angle_tolerance_deg,
    rng,
    wanted_convex=None,
    **search,
):
    """After a search that found nothing in its window: the best cylinder of any radius and convexity, as
    the Detection when it lies in the window after all (the wider search drew other pairs) with no
    contrary convexity, else the error saying what is there instead (with a --units hint when that is the
    nominal one in m or in)."""
    if nominal_radius_mm is None:
        return InputError(f"{source}: no cylinder found")
    try:
        anything = detect_cylinder(
            sample,
            source=source,
            nominal_radius_mm=None,
            radius_tolerance_mm=radius_tolerance_mm,
            role=None,
            threshold_mm=threshold_mm,
            angle_tolerance_deg=angle_tolerance_deg,
            rng=rng,
            remove_planes=False,
            **search,
        )
    except InputError:
        # What the search saw, not a claim about the scene: in clutter a real cylinder can be missed.
        return InputError(
            f"{source}: no cylinder near the nominal radius {nominal_radius_mm:g} mm (none found at "
            f"any radius among the {sample.points.shape[0]} sample points left beside the planes; in "
            "a cluttered scene, crop the cloud around the part)"
        )
    radius = anything.cylinder.radius
    agrees = wanted_convex is None or anything.convex is None or anything.convex == wanted_convex
    if abs(radius - nominal_radius_mm) <= radius_tolerance_mm and agrees:
        return anything
    return InputError(
        f"{source}: no cylinder near the nominal radius {nominal_radius_mm:g} mm (best found: "
        f"{radius:.4g} mm{units_hint(radius, nominal_radius_mm)})"
    )
