"""The mating plane: the physical datum where the offset ``d_a`` is measured (SPEC §2).

The plane is perpendicular to the outer (bore) axis. Where it lies along that axis is taken from the
part itself, in this order:

1. ``front_face`` — the annular face around the bore mouth, fitted as a plane by trimmed least squares
   in the axis frame; accepted only when its normal is within 1° of the bore axis;
2. ``bore_edge`` — the front end of the dense, contiguous run of bore inliers along the axis. Never the
   minimum of the inliers: stray points that happen to lie on the bore's cylinder extended past the bore
   (a fixture ring, a clamp, uniform clutter) would drag that by tens of millimetres;
3. either of them shifted by the user's ``--mating-plane-mm`` (reported as ``user``).

A face is the part's front only when nothing of the part lies ahead of it: a wider, coaxial bore in front
of a face makes that face a shoulder inside the part (nominal radii naming a deeper step put the fitted
bore behind one). The search then climbs to the wider bore and looks for its front, and the plane says
which shoulders it passed (:attr:`MatingPlane.shoulders_passed`).

Each comes with its axial standard error, which the pose propagates into ``d_a`` (a plane misplaced by
``δ`` moves ``d_a`` by ``δ·|relative tilt|``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.geometry import (
    BRIDGED_GAP_TO_RADIUS,
    Cylinder,
    angular_coverage_deg,
    dense_axial_run,
    frame_coordinates,
    perpendicular_basis,
    point_blocks,
)
from metrology.fitting.noise import robust_sigma

FACE_MAX_TILT_DEG = 1.0  # a plane tilted more than this from ⟂ the bore axis is not the front face
_FACE_MIN_POINTS = 30
_FACE_MIN_ARC_DEG = 30.0  # a face seen over less than this is a fragment (a stray cluster, a clamp)
# A bore edge stands a chamfer's width behind the face it replaces, and where the chamfer ends is
# known only to the bin resolution: its axial σ is at least this.
_EDGE_MIN_SIGMA_MM = 0.5
_TRIM_ROUNDS = 4
#: A stepped bore has a few steps; more wider bores than this ahead of the fitted one is not one part.
_MAX_STEPS_AHEAD = 4
#: A wider bore ahead is a cylinder: its points' radii gather in one bin this many noise σ wide, holding at
#: least this many times the mean count of the other bins (uniform strays spread over all of them).
_SHELL_BIN_NOISE = 8.0
_SHELL_CONCENTRATION = 8.0


@dataclass(frozen=True)
class MatingPlane:
    """Where the mating plane crosses the outer axis, and how well that is known.

    Attributes
    ----------
    datum : {"front_face", "bore_edge", "user"}
        What fixed it ("user": the physical datum ``reference`` shifted by ``offset_mm``).
    reference : {"front_face", "bore_edge"}
        The physical datum found on the part.
    axial_mm : float, mm
        Position along the outer axis (oriented along insertion) from the outer fit's axis point.
    sigma_axial_mm : float, mm
        Standard error of ``axial_mm``.
    normal : (3,) float
        The fitted face's unit normal (front face), else the axis direction.
    offset_mm : float, mm
        The user's axial shift (0 unless ``datum == "user"``).
    n_points : int
        Points that fixed it (face points, or bore inliers of the dense run).
    tilt_covariance : (2, 2) float or None, rad²
        Front face only: covariance of the face normal's tilt components along
        ``perpendicular_basis(axis)`` (``basis @ normal``), from the plane fit alone (the record's
        perpendicularity adds the axis direction's); None for a bore edge.
    face_diameter_mm : float, mm
        Front face only: the outer diameter of its points around the axis (their 99.5 % radius, twice);
        NaN for a bore edge.
    shoulders_passed : tuple of (float, float)
        ``(radius mm, axial mm)`` of each bore step the search passed on its way to the part's front: the
        fitted step's radius and the shoulder at its front, then the next wider step's, … (empty when the
        fitted bore is the part's first step).
    """

    datum: str
    reference: str
    axial_mm: float
    sigma_axial_mm: float
    normal: np.ndarray
    offset_mm: float
    n_points: int
    tilt_covariance: np.ndarray | None = None
    face_diameter_mm: float = math.nan
    shoulders_passed: tuple = ()


def locate_mating_plane(
    points, outer: Cylinder, bore_inlier_mask, *, noise_mm: float, offset_mm: float = 0.0
) -> MatingPlane:
    """Find the mating plane on a scan of the outer part.

    Parameters
    ----------
    points : (n, 3) float, mm
        The outer part's cloud (every point, not only the bore's inliers: the face is not on the bore).
    outer : Cylinder
        The fitted bore, its direction oriented along the insertion direction (the mouth faces −axis).
    bore_inlier_mask : (n,) bool
        The bore fit's inliers (of its nominal step).
    noise_mm : float, mm
        The scan's noise (1σ), which sets the face's slab width.
    offset_mm : float, mm
        The user's axial shift of the plane (``--mating-plane-mm``).

    Returns
    -------
    MatingPlane
    """
    points = np.asarray(points, dtype=np.float64)
    axis = np.asarray(outer.direction, dtype=np.float64)
    basis = perpendicular_basis(axis)
    band_mm = max(4.0 * noise_mm, 1e-6)
    rows = np.stack([axis, basis[0], basis[1]])
    coordinates, radial, inliers = _bore_and_beyond(
        points, outer.point, rows, outer.radius - band_mm, np.asarray(bore_inlier_mask, bool)
    )
    axial = coordinates[:, 0]
    on_bore = inliers & (np.abs(radial - outer.radius) < band_mm)
    if np.count_nonzero(on_bore) < _FACE_MIN_POINTS:
        on_bore = inliers
    radius_mm, passed = float(outer.radius), []
    for _ in range(_MAX_STEPS_AHEAD + 1):
        edge_mm, _, edge_points, bin_mm = dense_axial_run(
            axial[on_bore], bridge_gap_mm=BRIDGED_GAP_TO_RADIUS * radius_mm
        )
        face = _front_face(axial, radial, coordinates[:, 1:], radius_mm, edge_mm, noise_mm, bin_mm)
        front_mm = edge_mm if face is None else face[0]
        wider_mm = _wider_bore_ahead(axial, radial, coordinates[:, 1:], radius_mm, front_mm, noise_mm)
        if wider_mm is None:
            break
        passed.append((radius_mm, float(front_mm)))
        radius_mm, on_bore = wider_mm, np.abs(radial - wider_mm) < band_mm
    else:
        raise ValueError(
            f"more than {_MAX_STEPS_AHEAD} wider bores lie ahead of the fitted bore: not one stepped part"
        )
    tilt_covariance, diameter_mm = None, math.nan
    if face is not None:
        axial_mm, sigma_mm, gradient, n_points, tilt_covariance, diameter_mm = face
        normal = axis - gradient[0] * basis[0] - gradient[1] * basis[1]
        reference, normal = "front_face", normal / np.linalg.norm(normal)
    else:
        axial_mm, reference, normal, n_points = edge_mm, "bore_edge", axis, edge_points
        sigma_mm = max(_EDGE_MIN_SIGMA_MM, bin_mm / math.sqrt(12.0))
    if not math.isfinite(offset_mm):
        raise ValueError(f"mating plane offset must be finite, got {offset_mm}")
    return MatingPlane(
        datum="user" if offset_mm != 0.0 else reference,
        reference=reference,
        axial_mm=float(axial_mm + offset_mm),
        sigma_axial_mm=float(sigma_mm),
        normal=normal,
        offset_mm=float(offset_mm),
        n_points=int(n_points),
        tilt_covariance=tilt_covariance,
        face_diameter_mm=float(diameter_mm),
        shoulders_passed=tuple(passed),
    )


def _bore_and_beyond(points, origin, rows, least_radial_mm: float, bore_inliers):
    """(coordinates (w, 3) mm along ``rows`` from ``origin``, column-major; radial distance (w,) mm; bore
    inlier (w,) bool) of the points the search reads, in their order: those farther than
    ``least_radial_mm`` from the axis (the bore's band, and the faces and wider bores outside it) and
    the bore's inliers. Block by block, each block's coordinates twice (to choose, then to keep): the bits
    of one pass, and the whole cloud's are never held."""
    blocks = list(point_blocks(points.shape[0]))
    chosen, radial = [np.zeros(0, dtype=np.intp)], [np.zeros(0)]  # none: no points
    for block in blocks:
        block_coordinates = frame_coordinates(points[block], origin, rows)
        across_u, across_v = block_coordinates[:, 1], block_coordinates[:, 2]
        # √(u² + v²): np.hypot's value but for a last bit now and then, at a third of its cost on a
        # million points. The radii are compared with the band, and feed the face's diameter (a
        # percentile) and a wider bore's median: a last bit there is far below what either is printed to.
        distance = across_u * across_u
        distance += across_v * across_v
        np.sqrt(distance, out=distance)
        chosen.append(np.flatnonzero((distance > least_radial_mm) | bore_inliers[block]))
        radial.append(distance.take(chosen[-1]))
    del chosen[0]
    coordinates = np.empty((sum(index.size for index in chosen), 3), order="F")
    start = 0
    for block, index in zip(blocks, chosen):
        block_coordinates = frame_coordinates(points[block], origin, rows)
        coordinates[start : start + index.size] = block_coordinates.take(index, axis=0)
        start += index.size
    inliers = np.concatenate([np.zeros(0, bool)] + [bore_inliers[b].take(i) for b, i in zip(blocks, chosen)])
    return coordinates, np.concatenate(radial), inliers


def _wider_bore_ahead(
    axial, radial, transverse, radius_mm: float, front_mm: float, noise_mm: float
) -> float | None:
    """The radius (mm) of a wider coaxial bore just ahead of ``front_mm`` (toward the mouth), or None.

    Ahead of a part's true front there is none of the part: only strays, a fixture on the bore's own
    radius, or the inner part, which is narrower. Candidates lie in the axial window a face's reach ahead
    of the front (clear of the face and its chamfer) and between the bore's radius plus a margin and
    1.5× it; they are a bore when their radii gather in one narrow bin, seen over at least 30° of arc.
    """
    margin = max(4.0 * noise_mm, 0.002 * radius_mm)
    reach = max(5.0, 0.1 * radius_mm)
    clear = 3.0 * margin + math.tan(math.radians(FACE_MAX_TILT_DEG)) * 1.5 * radius_mm
    candidate = (
        (axial < front_mm - clear)
        & (axial > front_mm - clear - reach)
        & (radial > radius_mm + margin)
        & (radial < 1.5 * radius_mm)
    )
    if np.count_nonzero(candidate) < _FACE_MIN_POINTS:
        return None
    width = max(_SHELL_BIN_NOISE * noise_mm, 1e-3)
    values = radial[candidate]
    counts = np.bincount(((values - values.min()) / width).astype(np.int64))
    peak = int(np.argmax(counts))
    others = (counts.sum() - counts[peak]) / max(counts.size - 1, 1)
    if counts[peak] < _FACE_MIN_POINTS or counts[peak] < _SHELL_CONCENTRATION * max(others, 1.0):
        return None
    low = values.min() + (peak - 1) * width
    shell = (values >= low) & (values < low + 3 * width)
    uv = transverse[candidate][shell]
    if angular_coverage_deg(np.mod(np.degrees(np.arctan2(uv[:, 1], uv[:, 0])), 360.0)) < _FACE_MIN_ARC_DEG:
        return None
    return float(np.median(values[shell]))


def bore_edge_plane(
    front_edge_mm: float, direction, *, offset_mm: float = 0.0, n_points: int = 0
) -> MatingPlane:
    """The fallback datum: the plane through a bore's front edge (``CylinderFit.axial_range_mm[0]`` of an
    oriented fit, the front end of its dense run of inliers), for callers without the outer cloud."""
    return MatingPlane(
        datum="user" if offset_mm != 0.0 else "bore_edge",
        reference="bore_edge",
        axial_mm=float(front_edge_mm + offset_mm),
        sigma_axial_mm=_EDGE_MIN_SIGMA_MM,
        normal=np.asarray(direction, dtype=np.float64),
        offset_mm=float(offset_mm),
        n_points=int(n_points),
    )


def _front_face(axial, radial, transverse, radius_mm: float, edge_mm: float, noise_mm: float, bin_mm: float):
    """(axial mm at the axis, σ mm, gradient (2,), points, gradient covariance (2, 2), diameter mm) of the
    bore's front face, or None.

    Candidates: points outside the bore (radius beyond the bore's plus a margin, up to 1.5× it) near its
    front edge (up to a few mm ahead of it, for the chamfer). The face is the densest thin axial slab of
    them; a plane ``t = t0 + g·(u, v)`` in the axis frame is fitted to it by trimmed least squares, so
    ``t0`` is directly where the plane crosses the axis.
    """
    margin = max(4.0 * noise_mm, 0.002 * radius_mm)
    reach = max(5.0, 0.1 * radius_mm, 2.0 * bin_mm)
    candidate = np.flatnonzero(
        (radial > radius_mm + margin)
        & (radial < 1.5 * radius_mm)
        & (axial > edge_mm - reach)
        & (axial < edge_mm + bin_mm + margin)
    )
    if candidate.size < _FACE_MIN_POINTS:
        return None
    # Rows are gathered by index (``take``), a few times faster than by mask for the same values.
    t = axial.take(candidate)
    # The plane's design (1, u, v), written column by column: the (u, v) columns are read from it.
    design = np.empty((candidate.size, 3))
    design[:, 0] = 1.0
    design[:, 1], design[:, 2] = transverse[:, 0].take(candidate), transverse[:, 1].take(candidate)
    slab = max(3.0 * noise_mm, 1e-6)
    # The face tilts by less than 1°, so across its radial reach it spans at most this much axially.
    spread = math.tan(math.radians(FACE_MAX_TILT_DEG)) * 1.5 * radius_mm
    width = slab + spread
    bins = np.floor((t - t.min()) / width).astype(np.int64)
    counts = np.bincount(bins)
    del bins  # (c,) arrays go as soon as read: the outer cloud's coordinates are held beside them
    smoothed = counts + np.concatenate([counts[1:], [0]])
    peak = int(np.argmax(smoothed))
    keep = (t >= t.min() + peak * width) & (t < t.min() + (peak + 2) * width)
    plane = _trimmed_plane(design, t, np.flatnonzero(keep))
    if plane is None:
        return None
    coefficients, residuals, kept = plane
    gradient = coefficients[1:]
    if math.degrees(math.atan(float(np.linalg.norm(gradient)))) > FACE_MAX_TILT_DEG:
        return None
    fit_design = design.take(kept, axis=0)
    angles = np.mod(np.degrees(np.arctan2(fit_design[:, 2], fit_design[:, 1])), 360.0)
    if angular_coverage_deg(angles) < _FACE_MIN_ARC_DEG:
        return None
    rms = math.sqrt(float(np.mean(residuals.take(kept) ** 2)))
    covariance = rms**2 * np.linalg.inv(fit_design.T @ fit_design)
    diameter_mm = 2.0 * float(np.percentile(radial.take(candidate.take(kept)), 99.5))
    return (
        float(coefficients[0]),
        math.sqrt(float(covariance[0, 0])),
        gradient,
        kept.size,
        covariance[1:, 1:].copy(),
        diameter_mm,
    )


def _trimmed_plane(design, t, kept):
    """(coefficients (3,), residuals of every row, rows kept) of the plane ``t ≈ design @ c`` fitted by
    least squares trimmed at 3 σ_robust for ``_TRIM_ROUNDS`` rounds from the rows ``kept``; None when
    fewer than ``_FACE_MIN_POINTS`` rows are kept."""
    for trim_round in range(_TRIM_ROUNDS):
        if kept.size < _FACE_MIN_POINTS:
            return None
        residuals = None  # the last round's goes before this round's rows are gathered
        rows, values = design.take(kept, axis=0), t.take(kept)
        if trim_round < _TRIM_ROUNDS - 1:
            # The rounds before the last only choose the rows: the normal equations (well conditioned in
            # the axis frame, a fifth of an SVD's cost) give the SVD's plane to its last digits, so a row
            # is chosen otherwise only where its residual lies within those digits of the cut.
            coefficients = np.linalg.solve(rows.T @ rows, rows.T @ values)
        else:
            coefficients, *_ = np.linalg.lstsq(rows, values, rcond=None)
        rows = values = None
        residuals = t - design @ coefficients
        sigma = max(robust_sigma(residuals.take(kept)), 1e-9)
        kept = np.flatnonzero(np.abs(residuals) < 3.0 * sigma)
    if kept.size < _FACE_MIN_POINTS:
        return None
    return coefficients, residuals, kept
