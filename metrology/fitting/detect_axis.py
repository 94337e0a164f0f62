"""Detection by axis-direction search: for cylinders whose normals cannot be trusted.

Oriented-point pairs need good normals, and normals estimated on sparse points (50–500), on narrow arcs
of a large radius (30° of 400 mm is nearly flat within a neighbourhood), on long thin parts (a 5 mm
radius is a few neighbours across) or on a 2 mm bore are poor. The axis direction can instead be
searched: projected along the right direction the points fall on a circle. Every direction of a
hemisphere grid (and the points' principal directions, which catch long parts and narrow arcs finely)
gets a trimmed algebraic circle fit of the projected points, all directions at once; the directions whose
circle lies in the radius window with the smallest spread are finished by least squares
(:func:`metrology.fitting.coaxial.fit_coaxial`) and the one with most inliers wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.coaxial import fit_coaxial
from metrology.fitting.geometry import Cylinder, angles_around_axis, angular_coverage_deg
from metrology.fitting.noise import robust_sigma

SEARCH_POINTS = 1000  # the search runs on at most this many points (seeded selection)
_DIRECTIONS = 1000  # hemisphere grid (spacing ≈ 4.5°; least squares finishes from there)
_COARSE_POINTS = 500  # of those, the grid's circle fits use this many (they only rank directions)
_DIRECTION_BATCH = 250  # directions fitted together: (points × batch) matrices stay a few MB
_FINISHED = 8  # best grid directions finished by least squares, besides the principal ones
_TRIM_ROUNDS = 2
_TRIM_SIGMAS = 3.0
_INLIER_SIGMAS = 4.0  # inliers within this many robust σ of the finished cylinder (and the threshold)
MIN_SEARCH_ARC_DEG = 10.0  # narrower arcs do not fix a cylinder even with its radius known


@dataclass(frozen=True)
class AxisSearchResult:
    """The best cylinder of the search.

    Attributes
    ----------
    cylinder : Cylinder
        Axis and radius (mm), in the frame of the given points.
    inliers : int
        Points within the inlier distance of it.
    arc_deg : float, degrees
        Angular coverage of the inliers.
    """

    cylinder: Cylinder
    inliers: int
    arc_deg: float


def hemisphere_directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the upper hemisphere (a Fibonacci lattice), z ≥ 0."""
    index = np.arange(n) + 0.5
    z = 1.0 - index / n
    azimuth = index * math.pi * (3.0 - math.sqrt(5.0))
    ring = np.sqrt(1.0 - z * z)
    return np.column_stack([ring * np.cos(azimuth), ring * np.sin(azimuth), z])


def _bases(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (k, 3) each, ⟂ each direction and to each other."""
    helper = np.where(np.abs(directions[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(directions, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(directions, u)


def projected_circles(points: np.ndarray, directions: np.ndarray):
    """Trimmed algebraic (Kåsa) circle fits of the points projected along each direction.

    Parameters
    ----------
    points : (n, 3) float, mm, centred near the origin
    directions : (k, 3) float, unit

    Returns
    -------
    centres : (k, 3) float, mm
        Axis points (the circle centre lifted back into 3-D, in the plane through the origin).
    radii : (k,) float, mm
    spreads : (k,) float, mm
        Robust σ of the geometric residuals of the kept points (inf where the fit failed).
    """
    u, v = _bases(directions)
    x, y = points @ u.T, points @ v.T  # (n, k)
    z = x * x + y * y
    weights = np.ones_like(x)
    for round_index in range(_TRIM_ROUNDS + 1):
        sums = [np.einsum("ik,ik->k", weights, a * b) for a, b in ((x, x), (x, y), (y, y))]
        sx, sy, sw = (np.einsum("ik,ik->k", weights, a) for a in (x, y, np.ones_like(x)))
        matrix = np.stack(
            [
                np.stack([sums[0], sums[1], sx], -1),
                np.stack([sums[1], sums[2], sy], -1),
                np.stack([sx, sy, sw], -1),
            ],
            -2,
        )
        rhs = -np.stack(
            [
                np.einsum("ik,ik->k", weights, x * z),
                np.einsum("ik,ik->k", weights, y * z),
                np.einsum("ik,ik->k", weights, z),
            ],
            -1,
        )
        ok = np.linalg.cond(matrix) < 1e14
        solution = np.zeros_like(rhs)
        solution[ok] = np.linalg.solve(matrix[ok], rhs[ok][..., None])[..., 0]
        a, b = -0.5 * solution[:, 0], -0.5 * solution[:, 1]
        radii = np.sqrt(np.maximum(a * a + b * b - solution[:, 2], 0.0))
        residuals = np.abs(np.hypot(x - a, y - b) - radii)
        spreads = 1.4826 * _kept_medians(residuals, weights > 0)
        if round_index < _TRIM_ROUNDS:
            weights = (residuals < _TRIM_SIGMAS * np.maximum(spreads, 1e-12)).astype(np.float64)
            ok &= weights.sum(axis=0) >= 6
    spreads = np.where(ok & (radii > 0), spreads, np.inf)
    return a[:, None] * u + b[:, None] * v, radii, spreads


def _kept_medians(values: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Median (k,) of each column of ``values`` (n, k) over its ``kept`` rows (inf where none is kept)."""
    counts = kept.sum(axis=0)
    ordered = np.sort(np.where(kept, values, np.inf), axis=0)
    middle = ordered[np.maximum(counts - 1, 0) // 2, np.arange(values.shape[1])]
    return np.where(counts > 0, middle, np.inf)


def search_axis(
    points,
    *,
    nominal_radius_mm: float,
    radius_tolerance_mm: float,
    threshold_mm: float,
    rng: np.random.Generator,
) -> AxisSearchResult | None:
    """The cylinder in the radius window found by searching the axis direction (module docstring).

    Parameters
    ----------
    points : (n, 3) float, mm
    nominal_radius_mm, radius_tolerance_mm : float, mm
        The radius window.
    threshold_mm : float, mm
        The fit's inlier distance (a floor: the search also measures the spread of what it finds).
    rng : numpy.random.Generator

    Returns
    -------
    AxisSearchResult or None
        None when no direction gives a circle in the window covering at least ``MIN_SEARCH_ARC_DEG``.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] > SEARCH_POINTS:
        points = points[np.sort(rng.choice(points.shape[0], SEARCH_POINTS, replace=False))]
    if points.shape[0] < 6:
        return None
    origin = points.mean(axis=0)
    centred = points - origin
    principal = np.linalg.svd(centred, full_matrices=False)[2]
    directions = np.concatenate([principal, hemisphere_directions(_DIRECTIONS)])
    centres, radii, spreads = [], [], []
    coarse = centred[:: max(1, centred.shape[0] // _COARSE_POINTS)]
    for start in range(0, directions.shape[0], _DIRECTION_BATCH):
        batch = projected_circles(coarse, directions[start : start + _DIRECTION_BATCH])
        centres.append(batch[0]), radii.append(batch[1]), spreads.append(batch[2])
    centres, radii, spreads = np.concatenate(centres), np.concatenate(radii), np.concatenate(spreads)
    in_window = np.abs(radii - nominal_radius_mm) <= radius_tolerance_mm
    score = np.where(in_window, spreads, np.inf)
    grid_best = 3 + np.argsort(score[3:], kind="stable")[:_FINISHED]
    starts = [k for k in np.concatenate([np.arange(3), grid_best]) if np.isfinite(score[k])]
    finished = [
        _finish(
            centred,
            Cylinder(centres[k], directions[k], float(radii[k])),
            nominal_radius_mm,
            radius_tolerance_mm,
            threshold_mm,
        )
        for k in starts
    ]
    finished = [found for found in finished if found is not None]
    if not finished:
        return None
    # Judged on one band for all: the sharpest candidate's (each one's own band would let a wrong axis
    # with a wide spread claim every point of a small cloud).
    band = max(threshold_mm, _INLIER_SIGMAS * min(spread for _, spread in finished))
    counted = []
    for cylinder, spread in finished:
        kept = np.abs(cylinder.radial_residuals(centred)) < band
        arc = angular_coverage_deg(angles_around_axis(centred[kept], cylinder)) if np.any(kept) else 0.0
        if arc >= MIN_SEARCH_ARC_DEG:
            counted.append((int(np.count_nonzero(kept)), -spread, arc, cylinder))
    if not counted:
        return None
    inliers, _, arc, cylinder = max(counted, key=lambda entry: entry[:2])
    return AxisSearchResult(
        Cylinder(cylinder.point + origin, cylinder.direction, cylinder.radius), inliers, arc
    )


def _finish(points, start: Cylinder, nominal_radius_mm, radius_tolerance_mm, threshold_mm):
    """(Cylinder, robust σ mm) of trimmed least squares from ``start`` (points' frame); None off the
    window."""
    cylinder = start
    for _ in range(3):
        residuals = cylinder.radial_residuals(points)
        kept = np.abs(residuals) < max(threshold_mm, _INLIER_SIGMAS * robust_sigma(residuals))
        if np.count_nonzero(kept) < 6:
            return None
        try:
            cylinder = fit_coaxial(points[kept], cylinder, max_iterations=20).cylinder()
        except ValueError:
            return None
    if abs(cylinder.radius - nominal_radius_mm) > radius_tolerance_mm:
        return None
    residuals = cylinder.radial_residuals(points)
    kept = np.abs(residuals) < max(threshold_mm, _INLIER_SIGMAS * robust_sigma(residuals))
    return cylinder, robust_sigma(residuals[kept])
