"""Cylinder geometry shared by detection, refinement and reporting.

Everything here is plain numpy (no heavy imports), so the CLI may import it at start-up.
All lengths are in mm (or whatever consistent unit the caller uses), angles in radians unless a name
says ``_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _as_unit_vector(vector, name: str) -> np.ndarray:
    """Return ``vector`` as a finite (3,) float64 unit vector, or raise ``ValueError`` naming ``name``."""
    vector = np.asarray(vector, dtype=np.float64).reshape(-1)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {vector!r}")
    norm = float(np.linalg.norm(vector))
    if norm < 1e-12:
        raise ValueError(f"{name}: zero-length direction")
    return vector / norm


def as_points(points, name: str = "points") -> np.ndarray:
    """Validate and return ``points`` as a (n, 3) float64 array (no copy when already so)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name}: expected an (n, 3) array, got shape {points.shape}")
    return points


def frame_coordinates(points, origin, rows) -> np.ndarray:
    """Coordinates of ``points`` relative to ``origin`` along each of ``rows``: (n, k) for rows (k, 3).

    Computed as ``p·row − origin·row``: no (n, 3) temporary of ``p − origin``, the shift subtracted in
    place. The product is a matrix product (BLAS): at a million points and three rows it takes ~2 ms
    against ~20–30 ms for the same ``einsum`` (whose loop over the short axis is not vectorised). It is
    written row by row, (k, n), and handed back transposed (column-major), so each coordinate the
    callers take (``[:, j]``) is one contiguous run: element-wise work on them runs several times faster.
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=np.float64))
    coordinates = rows @ np.asarray(points, dtype=np.float64).T
    coordinates -= (rows @ np.asarray(origin, dtype=np.float64))[:, None]
    return coordinates.T


@dataclass(frozen=True)
class Cylinder:
    """An infinite circular cylinder: axis point, unit axis direction and radius.

    Attributes
    ----------
    point : (3,) float, mm
        A point on the axis.
    direction : (3,) float
        Unit axis direction (normalised on construction).
    radius : float, mm
        Radius, > 0.

    Examples
    --------
    >>> c = Cylinder(point=[0.0, 0.0, 0.0], direction=[0.0, 0.0, 2.0], radius=40.0)
    >>> c.direction.tolist()
    [0.0, 0.0, 1.0]
    >>> c.radial_residuals([[40.0, 0.0, 5.0], [0.0, -39.9, -3.0]]).round(6).tolist()
    [0.0, -0.1]
    """

    point: np.ndarray
    direction: np.ndarray
    radius: float

    def __post_init__(self):
        point = np.asarray(self.point, dtype=np.float64).reshape(-1)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ValueError(f"point: expected 3 finite numbers, got {self.point!r}")
        radius = float(self.radius)
        if not np.isfinite(radius) or radius <= 0:
            raise ValueError(f"radius: expected a finite positive number, got {self.radius!r}")
        # Frozen dataclass: normalised copies go in through object.__setattr__.
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "direction", _as_unit_vector(self.direction, "direction"))
        object.__setattr__(self, "radius", radius)

    def radial_distances(self, points) -> np.ndarray:
        """Distance of each point from the axis, ``‖(p − c) × a‖``: (n,) float, mm."""
        # The two coordinates ⟂ the axis give the distance directly (no cross product, no temporaries).
        radial = frame_coordinates(as_points(points), self.point, perpendicular_basis(self.direction))
        radial *= radial  # in place: two contiguous columns (frame_coordinates is column-major)
        squared = radial[:, 0]
        squared += radial[:, 1]
        return np.sqrt(squared)  # a new (n,) array: the (n, 2) one is not kept alive by the result

    def radial_residuals(self, points) -> np.ndarray:
        """Signed geometric residual ``‖(p − c) × a‖ − r`` of each point: (n,) float, mm (> 0 outside)."""
        residuals = self.radial_distances(points)
        residuals -= self.radius
        return residuals

    def axial_coordinates(self, points) -> np.ndarray:
        """Coordinate of each point along the axis from ``point``: (n,) float, mm."""
        return frame_coordinates(as_points(points), self.point, self.direction)[:, 0]

    def basis(self) -> np.ndarray:
        """Two unit vectors ⟂ the axis, (2, 3); see :func:`perpendicular_basis`."""
        return perpendicular_basis(self.direction)


#: Element-wise passes over more points than this go block by block: each block's temporaries stay in
#: the cache, and every point's arithmetic (its bits) is the same as in one pass.
BLOCK_POINTS = 65536


def point_blocks(n_points: int):
    """Slices of at most ``BLOCK_POINTS`` consecutive points covering ``range(n_points)``, in order."""
    return (slice(start, start + BLOCK_POINTS) for start in range(0, n_points, BLOCK_POINTS))


def normals_radial(points, normals, cylinder: Cylinder, cos_tolerance: float) -> np.ndarray:
    """Mask (n,) of the points whose normal is radial to ``cylinder`` within the tolerance.

    Column by column, without (n, 3) temporaries of the radial offsets, their squares or the products:
    the bits of ``‖radial‖`` as ``np.linalg.norm(radial, axis=1)`` sums it, ``(x² + y²) + z²``, and of
    ``n·radial`` as ``np.einsum("ij,ij->i", normals, radial)`` does, ``(n_x r_x + n_z r_z) + n_y r_y``
    (compared on the bench's clouds), at about a third of the time; block by block
    (:data:`BLOCK_POINTS`), at about half that again on a million points.
    """
    points, normals = np.asarray(points, dtype=np.float64), np.asarray(normals, dtype=np.float64)
    radial = np.empty(points.shape[0], dtype=bool)
    for block in point_blocks(points.shape[0]):
        radial[block] = _normals_radial_block(points[block], normals[block], cylinder, cos_tolerance)
    return radial


def _normals_radial_block(points, normals, cylinder: Cylinder, cos_tolerance: float) -> np.ndarray:
    """:func:`normals_radial` of one block of points."""
    offsets = points - cylinder.point
    along = offsets @ cylinder.direction
    direction = cylinder.direction.tolist()
    r_x, r_y, r_z = (offsets[:, j] - along * direction[j] for j in range(3))
    del offsets, along
    dot = normals[:, 0] * r_x
    dot += normals[:, 2] * r_z
    dot += normals[:, 1] * r_y
    np.abs(dot, out=dot)
    for radial in (r_x, r_y, r_z):
        radial *= radial
    r_x += r_y
    r_x += r_z
    distance = np.maximum(np.sqrt(r_x, out=r_x), 1e-300, out=r_x)
    distance *= cos_tolerance
    return dot > distance


def perpendicular_basis(direction) -> np.ndarray:
    """A right-handed orthonormal pair ``(u, v)`` ⟂ ``direction``, (2, 3), with ``u × v = direction``.

    Deterministic: ``u`` is the world axis least aligned with ``direction``, made perpendicular, so the
    same direction always gives the same basis (the covariance and the residual maps depend on it).
    """
    direction = _as_unit_vector(direction, "direction")
    reference = np.zeros(3)
    reference[int(np.argmin(np.abs(direction)))] = 1.0
    u = reference - (reference @ direction) * direction
    u /= np.linalg.norm(u)
    # direction × u, written out: np.cross's generality costs more than the whole basis for one pair.
    (a0, a1, a2), (b0, b1, b2) = direction.tolist(), u.tolist()
    return np.array([u.tolist(), [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]])


def angles_around_axis(points, cylinder: Cylinder, basis: np.ndarray | None = None) -> np.ndarray:
    """Angle of each point around the axis in the ``basis`` plane: (n,) float, degrees in [0, 360)."""
    basis = cylinder.basis() if basis is None else basis
    radial = frame_coordinates(as_points(points), cylinder.point, basis)
    angles = np.degrees(np.arctan2(radial[:, 1], radial[:, 0]))
    # np.mod(angles, 360) of angles in [−180, 180], at a fifth of its cost: a negative one + 360, another
    # + 0 (which makes −0 the +0 that np.mod gives).
    return np.where(angles < 0.0, angles + 360.0, angles + 0.0)


def angular_coverage_deg(angles_deg: np.ndarray) -> float:
    """Visible arc: 360° minus the largest empty angular gap, degrees.

    Angles are binned (1° bins when there are enough points, coarser for sparse sets) and a bin counts
    as seen only when it holds a small share of the points, so a few stray inliers cannot bridge a gap.
    """
    angles_deg = np.asarray(angles_deg, dtype=np.float64)
    count = angles_deg.size
    if count < 2:
        return 0.0
    n_bins = int(np.clip(count // 20, 36, 360))
    width = 360.0 / n_bins
    histogram = np.bincount(np.minimum((angles_deg / width).astype(np.int64), n_bins - 1), minlength=n_bins)
    occupied = histogram >= max(1, int(0.05 * count / n_bins))
    if occupied.all():
        return 360.0
    if not occupied.any():
        return 0.0
    # Longest circular run of empty bins: unroll twice and measure runs between occupied bins.
    positions = np.flatnonzero(np.concatenate([occupied, occupied]))
    largest_gap_bins = int(np.max(np.diff(positions)) - 1)
    return float(360.0 - largest_gap_bins * width)


def canonical_direction(direction) -> np.ndarray:
    """``direction`` or its opposite, whichever has a positive largest-magnitude component.

    A fitted axis has no intrinsic sign; fixing one makes results reproducible (SPEC's insertion-direction
    orientation is applied later, by the pose, which knows both parts).
    """
    direction = _as_unit_vector(direction, "direction")
    return direction if direction[int(np.argmax(np.abs(direction)))] >= 0 else -direction


@dataclass(frozen=True)
class SigmaParts:
    """Standard errors of a cylinder from a covariance of (shifts, tilts, radii) (see ``CylinderFit``).

    angle_deg : float, degrees; position_mm : float, mm; radius_mm : float, mm (of the nominal step).
    """

    angle_deg: float
    position_mm: float
    radius_mm: float

    @classmethod
    def of(cls, covariance) -> "SigmaParts":
        """sqrt of the mean of the two tilt variances, of the two shift variances, and the radius variance."""
        return cls(
            angle_deg=float(math.degrees(math.sqrt(0.5 * (covariance[2, 2] + covariance[3, 3])))),
            position_mm=float(math.sqrt(0.5 * (covariance[0, 0] + covariance[1, 1]))),
            radius_mm=float(math.sqrt(covariance[4, 4])),
        )


#: dense_axial_run: axial bins over a surface's inliers (a 40th of their central 90 %), at most _MAX_BINS.
_EDGE_BINS = 40
_MAX_BINS = 4000
_DENSE_SHARE = 0.15  # a bin is dense when it holds this share of a typical full bin
#: Gaps in a surface's inliers up to this share of its radius are bridged (an O-ring groove, 3.6 mm on a
#: 39.8 mm spigot); a fixture ring or clutter on the cylinder's extension lies further off.
BRIDGED_GAP_TO_RADIUS = 0.2


def dense_axial_run(axial, *, bridge_gap_mm: float = 0.0) -> tuple[float, float, int, float]:
    """(low mm, high mm, points in it, bin width mm): the dense, contiguous run of a surface's inliers.

    The axial coordinates are binned (a 40th of their central 90 %, so a few far strays cannot coarsen
    the bins); a bin is dense when it holds ``_DENSE_SHARE`` of a typical full bin (the median of the
    fuller half of the bins inside the central 90 %); dense runs at most ``bridge_gap_mm`` apart are one
    surface (an O-ring groove interrupts a spigot's inliers; clutter on the cylinder's extension lies
    further off), and the longest run is the surface. Inside its end bins the ends are the 2 % / 98 %
    quantiles of the points there, so one stray point in such a bin cannot move them.
    """
    axial = np.sort(np.asarray(axial, dtype=np.float64))
    low, high = float(axial[0]), float(axial[-1])
    central_low, central_high = np.quantile(axial, [0.05, 0.95])
    bin_mm = max(float(central_high - central_low) / _EDGE_BINS, (high - low) / _MAX_BINS, 1e-9)
    n_bins = int(min(_MAX_BINS, math.floor((high - low) / bin_mm) + 1))
    counts = np.bincount(np.minimum(((axial - low) / bin_mm).astype(np.int64), n_bins - 1), minlength=n_bins)
    central = counts[int((central_low - low) / bin_mm) : int((central_high - low) / bin_mm) + 1]
    fuller_half = np.sort(central)[central.size // 2 :]
    dense = counts >= max(2, _DENSE_SHARE * float(np.median(fuller_half)))
    padded = np.concatenate([[False], dense, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]  # run k covers bins starts[k] … ends[k] − 1
    if starts.size == 0:
        return low, high, int(axial.size), bin_mm
    bridged = (starts[1:] - ends[:-1]) * bin_mm <= bridge_gap_mm
    starts, ends = starts[np.concatenate([[True], ~bridged])], ends[np.concatenate([~bridged, [True]])]
    longest = int(np.argmax(ends - starts))
    run_low = low + starts[longest] * bin_mm
    run_high = low + ends[longest] * bin_mm
    # The values are sorted: each share is a slice (the same values, in the same order, as a mask picks).
    in_run = axial[np.searchsorted(axial, run_low, "left") : np.searchsorted(axial, run_high, "right")]
    first_bin = in_run[: np.searchsorted(in_run, run_low + bin_mm, "left")]
    last_bin = in_run[np.searchsorted(in_run, run_high - bin_mm, "right") :]
    front = float(np.quantile(first_bin, 0.02)) if first_bin.size else run_low
    back = float(np.quantile(last_bin, 0.98)) if last_bin.size else run_high
    return front, back, int(in_run.size), bin_mm
