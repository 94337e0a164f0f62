"""The plain least-squares (Gaussian) cylinder association of ISO 10360-6, over every finite point.

This is the association coordinate-metrology software is validated on: no RANSAC, no radius window, no
trimming. It minimises ``Σ (‖(p − c) × a‖ − r)²`` over all five cylinder parameters and must find the
global minimum from its own start, also on the sparse sets a CMM probes (a few rings of a few points) and
on partial arcs. The search therefore starts from many axis directions spread over the hemisphere: for each,
the algebraic (Kåsa) circle fit of the points projected on the plane ⟂ that direction gives a centre and a
radius; the best-scoring starts (geometric sum of squares) are then polished by Levenberg–Marquardt on the
geometric distance, and the lowest sum of squares wins. Coordinates are centred and scaled before fitting,
so a part 1e5 mm from the origin fits as well as one at it. The final linearisation goes through
:func:`metrology.fitting.coaxial.fit_coaxial`, whose covariance gives the standard errors.

A set that does not determine a cylinder is refused (:class:`metrology.foundation.files.InputError`, one line
naming the source): fewer than :data:`MIN_LS_POINTS` points, points that coincide, lie on a line or on a plane
(a plane section is a circle, which leaves the axis tilt free, an ellipse, which two mirror-image cylinders
fit equally, or straight lines), a radius that runs away past 1000 times the points' extent (flatter than any
cylinder), or a rank-deficient Jacobian at the minimum.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from metrology.fitting.coaxial import fit_coaxial
from metrology.fitting.geometry import (
    Cylinder,
    canonical_direction,
    perpendicular_basis,
)
from metrology.fitting.noise import estimate_noise
from metrology.fitting.result import CylinderFit, build_fit
from metrology.fitting.unseen_form import unseen_form_covariance
from metrology.foundation.files import InputError
from metrology.reading.io import usable_rows

__all__ = ["MIN_LS_POINTS", "fit_least_squares", "least_squares_cylinder"]

#: Fewest points of a least-squares cylinder: five parameters, and one degree of freedom for σ.
MIN_LS_POINTS = 6
#: Axis directions tried as starts, spread evenly (Fibonacci lattice) over the hemisphere: about 6° apart.
START_DIRECTIONS = 600
#: Starts (the best-scoring directions, and the three principal axes of the points) polished to a minimum.
POLISHED_STARTS = 12
#: The screening of the start directions, and their polishing, look at an evenly strided share of at most
#: this many points; the best :data:`FINAL_STARTS` minima are then polished on every point.
SCREENING_POINTS = 2000
FINAL_STARTS = 3
#: Singular values of the column-scaled Jacobian below this share of the largest mean a parameter the
#: points do not fix.
RANK_TOLERANCE = 1e-9
#: Extent of the points below this share of their largest extent is flat (a line or a plane).
FLATNESS = 1e-9
#: A radius beyond this many times the points' RMS extent is no cylinder the points determine (a plane's
#: limit: the arc would span under 0.1°); a start that runs past it is abandoned there.
RUNAWAY_RADIUS = 1e3
#: Levenberg–Marquardt iterations of a start's screening polish, and of the final polish of the best few.
SCREENING_ITERATIONS = 60
MAX_ITERATIONS = 1000


def fit_least_squares(cloud_or_points, *, form_prior_mm: float = 0.0) -> CylinderFit:
    """The ISO 10360-6 least-squares cylinder of every finite point, as a
    :class:`metrology.fitting.result.CylinderFit`.

    Parameters
    ----------
    cloud_or_points : Cloud or (n, 3) float array, mm
        The points; a Cloud's normals (or viewpoint) only decide ``convex``, never the fit.
    form_prior_mm : float, mm
        Form a part may carry unseen, allowed for in the covariance (never in the fit):
        :mod:`metrology.fitting.unseen_form`; 0: an ideal part (the front doors pass the profile's).

    Returns
    -------
    CylinderFit
        Every finite point an inlier; ``method`` ``"ls"``; σ from the covariance of the least-squares
        solution (:func:`metrology.fitting.coaxial.fit_coaxial`); ``convex`` from oriented normals
        where the cloud has them (file normals or a viewpoint), else None.

    Raises
    ------
    InputError
        Fewer than :data:`MIN_LS_POINTS` finite points, or points that do not determine a cylinder.
    """
    rows = usable_rows(cloud_or_points)
    points, normals, viewpoint, source, sha256, kept = (
        rows.points,
        rows.normals,
        rows.viewpoint,
        rows.source,
        rows.sha256,
        rows.kept,
    )
    centre = points.mean(axis=0) if kept.size else np.zeros(3)
    centred = points - centre
    cylinder_centred = least_squares_cylinder(centred, source=source)
    try:
        solution = fit_coaxial(centred, cylinder_centred)
    except ValueError as error:
        raise InputError(f"{source}: least-squares association failed ({error})") from None
    covariance = solution.covariance
    if not np.all(np.isfinite(covariance)):
        raise InputError(f"{source}: the points do not determine a cylinder (singular covariance)")
    convex = _convexity(
        centred,
        normals,
        None if viewpoint is None else np.asarray(viewpoint, np.float64) - centre,
        solution,
    )
    prior = float(form_prior_mm)
    unseen = unseen_form_covariance(
        centred, np.zeros(kept.size, dtype=np.int64), solution, form_prior_mm=prior
    )
    mask = np.zeros(rows.n_points, dtype=bool)
    mask[kept] = True
    fit = build_fit(
        solution,
        centred,
        np.zeros(kept.size, dtype=np.int64),
        centre=centre,
        inlier_mask=mask,
        unseen=unseen,
        source=source,
        sha256=sha256,
        convex=convex,
        noise_sigma_mm=None,
        form_prior_mm=prior,
        method="ls",
        # Every point is part of the association (no strays by its definition), and a CMM's few rings
        # have no dense run to find: the axial range is the points' own.
        dense_run=False,
    )
    warning = _not_a_cylinders_association(centred, fit.rms_residual_mm)
    return fit if warning is None else dataclasses.replace(fit, warnings=(*fit.warnings, warning))


#: Fewest points for the cloud's own noise to judge the association by (a CMM's few rings have none).
NOISE_JUDGED_POINTS = 500
#: The association's RMS over the cloud's noise beyond which it is said not to be a cylinder's (the robust
#: fit's gate refuses at the same ratio).
LS_RMS_TO_NOISE_WARN = 5.5


def _not_a_cylinders_association(centred: np.ndarray, rms_mm: float) -> str | None:
    """A warning where every point's association is far from a cylinder's: its residual RMS well above the
    cloud's own noise (faces, O-rings, strays associated with it), else None."""
    if centred.shape[0] < NOISE_JUDGED_POINTS:
        return None
    noise = estimate_noise(centred, rng=np.random.default_rng(0)).sigma_mm
    if not noise > 0.0 or rms_mm <= LS_RMS_TO_NOISE_WARN * noise:
        return None
    return (
        f"the least-squares association of every point has residual RMS {1000 * rms_mm:.1f} µm, "
        f"{rms_mm / noise:.0f}× the scan's own noise {1000 * noise:.1f} µm: the points are not one cylinder "
        "(faces, grooves, strays or clutter associated with it); --method robust trims them"
    )


def least_squares_cylinder(points, *, source: str = "points") -> Cylinder:
    """The global least-squares cylinder of ``points`` (no covariance): the multi-start search itself.

    Parameters
    ----------
    points : (n, 3) float, mm
        Finite points, best already centred (the search centres and scales them again anyway).
    source : str
        Named in the refusals.

    Returns
    -------
    Cylinder
        Axis point (the foot of the points' centroid on the axis), canonical unit direction, radius (mm).
    """
    points = np.asarray(points, dtype=np.float64)
    _check_determinable(points, source)
    offset = points.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((points - offset) ** 2, axis=1))))
    normalised = (points - offset) / scale
    # Every start is polished on an evenly strided share of the points (the basins of a dense set are
    # those of its share); the few best minima are then polished on every point, and the lowest wins.
    screening = normalised[:: max(1, normalised.shape[0] // SCREENING_POINTS)]
    minima = []
    for direction in _start_directions(screening):
        start = _circle_start(screening, direction)
        # A start crawling along a flat valley (toward a plane's infinite radius) is cut short here; the
        # best few go on to full convergence below.
        polished = (
            None
            if start is None
            else _levenberg_marquardt(screening, *start, max_iterations=SCREENING_ITERATIONS)
        )
        if polished is not None:
            minima.append(polished)
    minima.sort(key=lambda minimum: minimum[3])
    minima = [_levenberg_marquardt(normalised, *minimum[:3]) for minimum in minima[:FINAL_STARTS]]
    minima = sorted((minimum for minimum in minima if minimum is not None), key=lambda minimum: minimum[3])
    if not minima:
        raise InputError(f"{source}: the points do not determine a cylinder (no start converged)")
    best = minima[0]
    point, direction, radius, _ = best
    if radius > RUNAWAY_RADIUS:
        raise InputError(
            f"{source}: the points do not determine a cylinder: the least-squares radius runs "
            f"away (the points are flatter than any cylinder)"
        )
    _check_rank(normalised, point, direction, radius, source)
    return Cylinder(offset + scale * point, canonical_direction(direction), scale * radius)


def _check_determinable(points: np.ndarray, source: str) -> None:
    """InputError when ``points`` (n, 3) are too few, coincide, or lie on a line or a plane."""
    if points.shape[0] < MIN_LS_POINTS:
        raise InputError(
            f"{source}: only {points.shape[0]} finite points; a least-squares cylinder has 5 "
            f"parameters and needs at least {MIN_LS_POINTS}"
        )
    centred = points - points.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    if not singular[0] > 0:
        raise InputError(f"{source}: all {points.shape[0]} points coincide: they do not determine a cylinder")
    if singular[1] < FLATNESS * singular[0]:
        raise InputError(f"{source}: the points lie on a line: they do not determine a cylinder")
    if singular[2] < FLATNESS * singular[0]:
        raise InputError(
            f"{source}: the points lie on a plane: they do not determine a cylinder (a plane "
            f"section leaves the axis tilt free, or fits two mirror-image cylinders)"
        )


def _fibonacci_hemisphere(count: int) -> np.ndarray:
    """``count`` unit vectors (count, 3) spread evenly over the hemisphere z ≥ 0 (a Fibonacci lattice)."""
    index = np.arange(count) + 0.5
    z = 1.0 - index / count
    azimuth = math.pi * (3.0 - math.sqrt(5.0)) * index
    ring = np.sqrt(1.0 - z * z)
    return np.column_stack([ring * np.cos(azimuth), ring * np.sin(azimuth), z])


def _start_directions(points: np.ndarray) -> list[np.ndarray]:
    """The axis directions the search polishes: the principal axes of ``points`` (n, 3) and the lattice
    directions whose projected circle fits the points best (geometric sum of squares on a strided share)."""
    screening = points[:: max(1, points.shape[0] // SCREENING_POINTS)]
    lattice = _fibonacci_hemisphere(START_DIRECTIONS)
    order = np.argsort(_circle_scores(screening, lattice), kind="stable")
    principal = np.linalg.eigh(points.T @ points)[1].T
    chosen = list(principal)
    for index in order:
        if len(chosen) >= POLISHED_STARTS + 3:
            break
        # Neighbours of a chosen direction would polish to the same minimum: keep the starts apart.
        if all(abs(float(lattice[index] @ other)) < math.cos(math.radians(10.0)) for other in chosen[3:]):
            chosen.append(lattice[index])
    return chosen


def _circle_scores(points: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Geometric sum of squares (k,) of the Kåsa circle of ``points`` (m, 3) projected along each of
    ``directions`` (k, 3), all at once (inf where the projected points fix no circle)."""
    helper = np.where(np.abs(directions[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    first = np.cross(directions, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    second = np.cross(directions, first)
    u, v = points @ first.T, points @ second.T  # (m, k)
    target = u * u + v * v
    count = float(points.shape[0])
    normal = np.empty((directions.shape[0], 3, 3))
    normal[:, 0, 0], normal[:, 0, 1], normal[:, 0, 2] = (u * u).sum(0), (u * v).sum(0), u.sum(0)
    normal[:, 1, 1], normal[:, 1, 2], normal[:, 2, 2] = (v * v).sum(0), v.sum(0), count
    normal[:, 1, 0], normal[:, 2, 0], normal[:, 2, 1] = normal[:, 0, 1], normal[:, 0, 2], normal[:, 1, 2]
    right = np.stack([(u * target).sum(0), (v * target).sum(0), target.sum(0)], axis=1)
    scores = np.full(directions.shape[0], np.inf)
    solvable = np.abs(np.linalg.det(normal)) > 1e-12 * np.abs(normal).max(axis=(1, 2)) ** 3
    solution = np.linalg.solve(normal[solvable], right[solvable][:, :, None])[:, :, 0]
    centre_u, centre_v = 0.5 * solution[:, 0], 0.5 * solution[:, 1]
    squared = solution[:, 2] + centre_u**2 + centre_v**2
    radius = np.sqrt(np.maximum(squared, 0.0))
    residuals = np.hypot(u[:, solvable] - centre_u, v[:, solvable] - centre_v) - radius
    scores[solvable] = np.where(squared > 0, np.einsum("ij,ij->j", residuals, residuals), np.inf)
    return scores


def _kasa_circle(u: np.ndarray, v: np.ndarray):
    """Algebraic (Kåsa) circle (centre_u, centre_v, radius) of the 2-D points (u, v), or None if singular."""
    design = np.column_stack([u, v, np.ones_like(u)])
    target = u * u + v * v
    solution, _, rank, _ = np.linalg.lstsq(design, target, rcond=None)
    if rank < 3:
        return None
    centre_u, centre_v = 0.5 * solution[0], 0.5 * solution[1]
    squared = solution[2] + centre_u**2 + centre_v**2
    if not squared > 0:
        return None
    return centre_u, centre_v, math.sqrt(squared)


def _circle_start(points: np.ndarray, direction: np.ndarray):
    """(axis point (3,), direction (3,), radius) of the Kåsa circle along ``direction``, or None."""
    basis = perpendicular_basis(direction)
    circle = _kasa_circle(points @ basis[0], points @ basis[1])
    if circle is None:
        return None
    centre_u, centre_v, radius = circle
    return centre_u * basis[0] + centre_v * basis[1], np.asarray(direction, np.float64), radius


def _linearise(points, point, direction, radius):
    """(residuals (n,), Jacobian (n, 5), basis (2, 3), point slid to the centroid's foot on the axis).

    The local parameters are two shifts of the axis point ⟂ the axis, two tilts of the direction about
    that point and the radius; sliding the point to the centroid's foot keeps shifts and tilts apart.
    """
    basis = perpendicular_basis(direction)
    relative = points - point
    axial = relative @ direction
    point = point + axial.mean() * direction
    axial = axial - axial.mean()
    along_u, along_v = relative @ basis[0], relative @ basis[1]
    distance = np.hypot(along_u, along_v)
    inverse = np.divide(1.0, distance, out=np.zeros_like(distance), where=distance > 0)
    jacobian = np.empty((points.shape[0], 5))
    jacobian[:, 0] = -along_u * inverse
    jacobian[:, 1] = -along_v * inverse
    jacobian[:, 2] = axial * jacobian[:, 0]
    jacobian[:, 3] = axial * jacobian[:, 1]
    jacobian[:, 4] = -1.0
    return distance - radius, jacobian, basis, point


def _levenberg_marquardt(points, point, direction, radius, *, max_iterations: int = MAX_ITERATIONS):
    """(point, direction, radius, RSS) at the least-squares minimum reached from the start, or None.

    Lengths are in the normalised units of the caller (the points' RMS distance from their centroid is 1):
    iterations stop when a step moves nothing by more than 1e-13 of that, or no step lowers the sum.
    """
    residuals, jacobian, basis, point = _linearise(points, point, direction, radius)
    rss = float(residuals @ residuals)
    damping = 1e-3
    for _ in range(max_iterations):
        normal = jacobian.T @ jacobian
        gradient = jacobian.T @ residuals
        diagonal = np.maximum(np.diag(normal), 1e-300)
        improved = False
        while damping < 1e12:
            try:
                delta = -np.linalg.solve(normal + damping * np.diag(diagonal), gradient)
            except np.linalg.LinAlgError:
                damping *= 10.0
                continue
            trial_direction = direction + delta[2] * basis[0] + delta[3] * basis[1]
            trial_direction /= np.linalg.norm(trial_direction)
            trial_point = point + delta[0] * basis[0] + delta[1] * basis[1]
            trial_radius = radius + delta[4]
            if not (np.isfinite(trial_radius) and trial_radius > 0):
                damping *= 10.0
                continue
            trial = _linearise(points, trial_point, trial_direction, trial_radius)
            trial_rss = float(trial[0] @ trial[0])
            if trial_rss <= rss:
                improved = True
                break
            damping *= 10.0
        if not improved:
            break
        step = float(np.max(np.abs(delta)) * max(1.0, radius))
        residuals, jacobian, basis, point = trial
        direction, radius = trial_direction, trial_radius
        converged = step < 1e-13 or rss - trial_rss <= 1e-28
        rss = trial_rss
        damping = max(damping * 0.1, 1e-12)
        if converged or radius > RUNAWAY_RADIUS:
            break
    if not (np.isfinite(rss) and np.all(np.isfinite(point))):
        return None
    return point, direction, radius, rss


def _check_rank(points, point, direction, radius, source: str) -> None:
    """InputError when the Jacobian at the minimum leaves a parameter (or a combination) unfixed."""
    _, jacobian, _, _ = _linearise(points, point, direction, radius)
    norms = np.linalg.norm(jacobian, axis=0)
    if np.any(norms == 0):
        raise InputError(f"{source}: the points do not determine a cylinder (rank-deficient Jacobian)")
    singular = np.linalg.svd(jacobian / norms, compute_uv=False)
    if singular[-1] < RANK_TOLERANCE * singular[0]:
        raise InputError(
            f"{source}: the points do not determine a cylinder (rank-deficient Jacobian: "
            f"condition {singular[0] / max(singular[-1], 1e-300):.1e})"
        )


def _convexity(points, normals, viewpoint, solution) -> bool | None:
    """True (convex spigot) / False (concave bore) from oriented evidence, None without or when split.

    Normals point out of the surface toward the sensor: on a spigot they agree with the outward radial
    direction, on a bore they oppose it. Without file normals the direction toward the viewpoint stands in.
    """
    if normals is None and viewpoint is None:
        return None
    cylinder = solution.cylinder()
    relative = points - cylinder.point
    radial = relative - np.outer(relative @ cylinder.direction, cylinder.direction)
    facing = normals if normals is not None else viewpoint - points
    agreement = np.einsum("ij,ij->i", facing, radial)
    share_outward = float(np.mean(agreement > 0))
    if share_outward >= 0.9:
        return True
    if share_outward <= 0.1:
        return False
    return None
