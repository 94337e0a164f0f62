"""RANSAC on oriented points: candidates from pairs, scored many at a time, the best polished.

A pair of oriented points defines a candidate: the axis direction is ``n1 × n2`` and the axis passes
where the two normal lines meet in the plane ⟂ the axis; the radius is the distance from there to the
points. Candidates are scored, many at a time, on a random subsample by the points that agree with
them in distance (``|residual| < threshold``) and in normal (``|n·ê| > cos(angle tolerance)``), split by
convexity (oriented normals pointing away from the axis = convex spigot, toward it = concave bore).
The best few are polished by least squares on their inliers and rescored on the whole sample
(:func:`metrology.fitting.detect.detect_cylinder` runs the search).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.coaxial import fit_coaxial
from metrology.fitting.geometry import Cylinder
from metrology.fitting.scoring import thin_product

_BATCH = 256  # candidates scored together: (scoring points × batch) matrices stay a few MB
SCREENING_POINTS = 1000  # points every candidate is first scored on (cheap; ranks the leaders)
SCORING_POINTS = 3000  # points the leaders are rescored on before polishing
_LEADERS = 16  # candidates kept from the screening for rescoring
_POLISHED_CANDIDATES = 2  # best rescored candidates polished and counted on the whole sample
POLISHING_POINTS = 2500  # points the polishing least squares runs on (detection needs ~threshold accuracy)
_POLISH_TOLERANCE = 0.01  # polishing stops once a Gauss–Newton step is below this share of the threshold


def pair_candidates(p1, n1, p2, n2, *, min_sin_angle: float = math.sin(math.radians(5.0))):
    """Cylinder candidates from pairs of oriented points.

    Parameters
    ----------
    p1, n1, p2, n2 : (k, 3) float
        Points (mm) and unit normals of the pairs.
    min_sin_angle : float
        Pairs with nearly parallel normals define no axis and are rejected.

    Returns
    -------
    centres : (k, 3) float, mm
        Axis points (the first point moved along its normal onto the axis).
    directions : (k, 3) float
        Unit axis directions ``n1 × n2``.
    radii : (k,) float, mm
    valid : (k,) bool
        False for near-parallel normals or when the two points disagree on the radius by > 10 %.
    """
    cross = np.cross(n1, n2)
    sin_angle = np.linalg.norm(cross, axis=1)
    valid = sin_angle > min_sin_angle
    directions = cross / np.where(valid, sin_angle, 1.0)[:, None]
    # The normal lines p1 + t·n1 and p2 + s·n2 both lie ⟂ the axis; where they meet (in projection)
    # is the axis. With c = n1·n2 and d = p2 − p1: t = (n1·d − c·n2·d) / (1 − c²), s = c·t − n2·d.
    gap = p2 - p1
    cos_angle = np.einsum("ij,ij->i", n1, n2)
    n1_gap = np.einsum("ij,ij->i", n1, gap)
    n2_gap = np.einsum("ij,ij->i", n2, gap)
    t = (n1_gap - cos_angle * n2_gap) / np.where(valid, 1.0 - cos_angle**2, 1.0)
    s = cos_angle * t - n2_gap
    centres = p1 + t[:, None] * n1
    radii = 0.5 * (np.abs(t) + np.abs(s))
    valid &= np.abs(np.abs(t) - np.abs(s)) <= 0.1 * np.maximum(radii, 1e-300)
    valid &= radii > 0
    return centres, directions, radii, valid


def score_candidates(
    points,
    normals,
    centres,
    directions,
    radii,
    *,
    threshold_mm: float,
    cos_angle_tolerance: float,
    dtype=np.float64,
):
    """Inlier counts of many candidates at once, split by convexity.

    Parameters
    ----------
    points, normals : (m, 3) float
        Scoring points (mm, centred near the origin for precision) and unit normals.
    centres, directions, radii : (k, 3), (k, 3), (k,)
        Candidates (mm, unit, mm).
    threshold_mm : float, mm
        Inlier distance from the surface.
    cos_angle_tolerance : float
        Inliers' normals are radial within this: ``|n·ê| > cos``.
    dtype : numpy float type
        Precision of the (m, k) passes (:func:`scoring_dtype`).

    Returns
    -------
    convex_counts, concave_counts : (k,) int
        Points within ``threshold_mm`` whose normal is radial within the tolerance, pointing away from
        (convex) or toward (concave) the axis.
    """
    m, k = points.shape[0], radii.shape[0]
    # Every (m, k) quantity is one thin product of augmented rows, so the passes over the (m, k)
    # matrices are few: [p, |p|², 1]·[−2c, 1, |c|²] = |p − c|²; [p, 1]·[a, −c·a] = (p − c)·a;
    # [n, n·p]·[−c, 1] = n·(p − c). Squared distances are compared with squared band edges, and the
    # normal test |n·ê| > cos is (n·ρ)² > cos²·|ρ|² with ρ the unnormalised radial vector: no sqrt, no divide.
    ones = np.ones(m)
    point_rows = np.column_stack([points, np.einsum("ij,ij->i", points, points), ones])
    squared_columns = np.column_stack([-2.0 * centres, np.ones(k), np.einsum("ij,ij->i", centres, centres)])
    axial_columns = np.column_stack([directions, -np.einsum("ij,ij->i", centres, directions)])
    normal_rows = np.column_stack([normals, np.einsum("ij,ij->i", normals, points)])
    offset_columns = np.column_stack([-centres, np.ones(k)])
    axial = thin_product(np.column_stack([points, ones]), axial_columns, dtype)
    squared = thin_product(point_rows, squared_columns, dtype)
    squared -= axial * axial  # squared distance from the axis
    normal_radial = thin_product(normal_rows, offset_columns, dtype)
    normal_radial -= axial * thin_product(normals, directions, dtype)  # n·ρ
    low = (np.maximum(radii - threshold_mm, 0.0) ** 2).astype(dtype)
    high = ((radii + threshold_mm) ** 2).astype(dtype)
    close = (squared > low) & (squared < high)
    close &= normal_radial * normal_radial > dtype(cos_angle_tolerance**2) * squared
    total = np.count_nonzero(close, axis=0)
    convex = np.count_nonzero(close & (normal_radial > 0), axis=0)
    return convex, total - convex


def role_scores(
    points, normals, centres, directions, radii, threshold_mm, cos_tolerance, wanted_convex, dtype
):
    """(scores, wrong): inlier counts (k,) of the wanted convexity, and of the other one (zeros for
    no role)."""
    convex_counts, concave_counts = score_candidates(
        points,
        normals,
        centres,
        directions,
        radii,
        threshold_mm=threshold_mm,
        cos_angle_tolerance=cos_tolerance,
        dtype=dtype,
    )
    if wanted_convex is None:
        return convex_counts + concave_counts, np.zeros_like(convex_counts)
    return (convex_counts, concave_counts) if wanted_convex else (concave_counts, convex_counts)


def _inliers_of(cylinder: Cylinder, points, normals, threshold_mm, cos_angle_tolerance, convex):
    """Boolean mask of the sample points agreeing with ``cylinder`` (distance, normal, convexity)."""
    offsets = points - cylinder.point
    axial = offsets @ cylinder.direction
    radial = offsets - axial[:, None] * cylinder.direction
    distance = np.linalg.norm(radial, axis=1)
    normal_radial = np.einsum("ij,ij->i", normals, radial) / np.maximum(distance, 1e-300)
    mask = (np.abs(distance - cylinder.radius) < threshold_mm) & (np.abs(normal_radial) > cos_angle_tolerance)
    if convex is not None:
        mask &= (normal_radial > 0) == convex
    return mask, normal_radial


def _polish(cylinder, points, normals, threshold_mm, cos_angle_tolerance, convex):
    """Least squares on the candidate's sample inliers, once re-selected: a RANSAC local optimisation.

    Detection only has to land within a fraction of the threshold (refinement re-selects from a band
    of several thresholds), so a few Gauss–Newton steps per selection are plenty, and a step below
    ``_POLISH_TOLERANCE`` of the threshold ends them.
    """
    for _ in range(2):
        mask, _ = _inliers_of(cylinder, points, normals, threshold_mm, cos_angle_tolerance, convex)
        if np.count_nonzero(mask) < 20:
            return None
        try:
            cylinder = fit_coaxial(
                points[mask], cylinder, max_iterations=4, tolerance_mm=_POLISH_TOLERANCE * threshold_mm
            ).cylinder()
        except ValueError:
            return None
    return cylinder


@dataclass(frozen=True)
class _Leaders:
    """The best candidates of the screening: centres (k, 3), directions (k, 3), radii (k,), mm."""

    centres: np.ndarray
    directions: np.ndarray
    radii: np.ndarray


def draw_leaders(
    points, normals, screening, window, score, rng, *, confidence, min_iterations, max_iterations
):
    """(_Leaders or None, best score, best wrong-convexity score) of the candidate pairs drawn.

    Pairs are drawn in batches and screened on ``points[screening]``; only the ``_LEADERS`` best are kept
    (memory stays flat over thousands of batches). Drawing stops once a better candidate would have been
    found with probability ``confidence`` (P(a pair from the best inlier set) = w², w its inlier ratio).
    """
    screening_points, screening_normals = points[screening], normals[screening]
    n_screening = screening_points.shape[0]
    radius_low, radius_high = window
    kept_centres, kept_directions, kept_radii, kept_scores = [], [], [], []
    best_right, best_wrong = 0, 0
    drawn, needed = 0, min_iterations
    n_sample = points.shape[0]
    while drawn < min(needed, max_iterations):
        pairs = rng.integers(0, n_sample, size=(_BATCH, 2))
        drawn += _BATCH
        centres, directions, radii, valid = pair_candidates(
            points[pairs[:, 0]], normals[pairs[:, 0]], points[pairs[:, 1]], normals[pairs[:, 1]]
        )
        valid &= (radii >= radius_low) & (radii <= radius_high)
        if not np.any(valid):
            if best_right == 0:
                # Nothing in the radius window yet: a small object among clutter (a mug on a table) may
                # need thousands of pairs before one lands on it, so keep drawing up to the limit.
                needed = max_iterations
            continue
        centres, directions, radii = centres[valid], directions[valid], radii[valid]
        scores, wrong = score(screening_points, screening_normals, centres, directions, radii)
        best_right, best_wrong = max(best_right, int(scores.max())), max(best_wrong, int(wrong.max()))
        kept_centres.append(centres), kept_directions.append(directions)
        kept_radii.append(radii), kept_scores.append(scores)
        scores_all = np.concatenate(kept_scores)
        top = np.argsort(-scores_all, kind="stable")[:_LEADERS]
        kept_centres = [np.concatenate(kept_centres)[top]]
        kept_directions = [np.concatenate(kept_directions)[top]]
        kept_radii = [np.concatenate(kept_radii)[top]]
        kept_scores = [scores_all[top]]
        ratio = best_right / n_screening
        if ratio > 0:
            p_good = min(ratio * ratio, 1.0 - 1e-12)
            needed = max(min_iterations, int(math.ceil(math.log(1.0 - confidence) / math.log(1.0 - p_good))))
        else:
            needed = max_iterations
    leaders = _Leaders(kept_centres[0], kept_directions[0], kept_radii[0]) if kept_scores else None
    return leaders, best_right, best_wrong


def best_polished(
    leaders, points, normals, scoring, polishing, window, score, threshold_mm, cos_tolerance, wanted_convex
):
    """(Cylinder or None, inlier mask, normals' radial components) of the best polished leader.

    The leaders are rescored on the larger ``points[scoring]`` (the screening's ranking is noisy near the
    top); the best ``_POLISHED_CANDIDATES`` are polished by least squares on ``points[polishing]`` and
    counted on every point.
    """
    best, best_count, best_mask, best_radial = None, 0, None, None
    if leaders is None:
        return best, best_mask, best_radial
    rescored, _ = score(points[scoring], normals[scoring], leaders.centres, leaders.directions, leaders.radii)
    order = np.argsort(-rescored, kind="stable")[:_POLISHED_CANDIDATES]
    for centre, direction, radius in zip(
        leaders.centres[order], leaders.directions[order], leaders.radii[order]
    ):
        polished = _polish(
            Cylinder(centre, direction, radius),
            points[polishing],
            normals[polishing],
            threshold_mm,
            cos_tolerance,
            wanted_convex,
        )
        if polished is None or not window[0] <= polished.radius <= window[1]:
            continue
        mask, normal_radial = _inliers_of(
            polished, points, normals, threshold_mm, cos_tolerance, wanted_convex
        )
        count = int(np.count_nonzero(mask))
        if count > best_count:
            best, best_count, best_mask, best_radial = polished, count, mask, normal_radial
    return best, best_mask, best_radial
