"""One cylinder along its whole length: the circle of each axial slice, and where it jumps.

A second surface beside a part — another part's bore a little wider and a little off the axis, a
misaligned counterbore — can lie within a fit's inlier band on a partial arc. The form-aware fit then
takes it for the part's form (a taper, a barrel, an oval: each within what a part may carry) and its axis
bridges both surfaces. The radius-only step test (:func:`metrology.fitting.radius_profile.fit_radius_step`)
misses it there, because the offset turns the second level into a slope. Sliced along the axis, each slice's
circle (centre in the plane ⟂ the axis, radius) moves smoothly along one part — a tilt, a taper, a barrel, the
same oval in every slice — and jumps where a second surface begins. Each slice's circle is linear least
squares on the points' radial distances (``d ≈ r + x cos θ + y sin θ``, trimmed at 3 MAD); the slices' circles
are compared, by generalised least squares over their covariances, with a smooth model (each of x, y, r
quadratic along the axis) and the same model plus a jump at the best split. Plain numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.fitting.geometry import Cylinder, frame_coordinates
from metrology.fitting.noise import MAD_TO_SIGMA

#: Axial slices of the test, the fewest points in one, and the fewest slices on either side of a jump.
N_SLICES = 12
MIN_SLICE_POINTS = 30
MIN_SIDE_SLICES = 2
_TRIM_ROUNDS = 3  # rounds of the slices' circles, each trimming at 3 MAD of the last one's residuals


@dataclass(frozen=True)
class SliceJump:
    """The best jump of the slices' circles along the axis.

    Attributes
    ----------
    split_mm : float, mm
        Axial position of the jump, from the fitted axis point.
    radius_jump_mm, centre_jump_mm : float, mm
        The jump of the radius (signed) and of the centre (its length).
    smooth_chi_square, jump_chi_square : float
        Weighted misfit of the slices' circles to the smooth model and to it with the jump.
    slices : int
        Slices compared.
    runs_mm : ((float, float), (float, float)), mm
        The axial span of the slices before and after the jump.
    """

    split_mm: float
    radius_jump_mm: float
    centre_jump_mm: float
    smooth_chi_square: float
    jump_chi_square: float
    slices: int
    runs_mm: tuple = ((0.0, 0.0), (0.0, 0.0))

    @property
    def shorter_side_mm(self) -> float:
        """Axial length of the shorter side of the jump, mm."""
        return min(high - low for low, high in self.runs_mm)

    @property
    def size_mm(self) -> float:
        """The larger of the radius and centre jumps, mm."""
        return max(abs(self.radius_jump_mm), self.centre_jump_mm)

    @property
    def factor(self) -> float:
        """How many times better the jump explains the slices than the smooth model alone."""
        return self.smooth_chi_square / max(self.jump_chi_square, float(3 * self.slices))


def slice_circles(points, cylinder: Cylinder, n_slices: int = N_SLICES):
    """Each axial slice's circle about ``cylinder``'s axis: (x, y, r) (k, 3) mm, covariances (k, 3, 3),
    axial middles (k,) mm and axial ends (k, 2) mm; None when there are too few points for ``n_slices``
    slices or a slice's circle is singular.

    points : (n, 3) float, mm — a band around the fitted surface. The slices hold equally many points
    (the last ``n mod k`` along the axis are left out), so all are solved at once.
    """
    points = np.asarray(points, dtype=np.float64)
    per_slice = points.shape[0] // n_slices
    if per_slice < MIN_SLICE_POINTS:
        return None
    basis = cylinder.basis()
    coordinates = frame_coordinates(points, cylinder.point, np.stack([cylinder.direction, *basis]))
    order = np.argsort(coordinates[:, 0], kind="stable")[: n_slices * per_slice]
    axial, along_u, along_v = (coordinates[order, j].reshape(n_slices, per_slice) for j in range(3))
    distance = np.maximum(np.hypot(along_u, along_v), 1e-300)
    design = np.stack(
        [along_u / distance, along_v / distance, np.ones_like(distance)], axis=-1
    )  # (k, m, 3): x, y, r
    keep = np.ones(distance.shape, dtype=bool)
    for _ in range(_TRIM_ROUNDS):
        # Batched (3 × m)(m × 3) products: tiny matrices, no threads; einsum's generic loop is slower here.
        weighted = np.swapaxes(design * keep[..., None], 1, 2)
        try:
            circles = np.linalg.solve(weighted @ design, weighted @ distance[..., None])
        except np.linalg.LinAlgError:
            return None
        residuals = distance - (design @ circles)[..., 0]
        circles = circles[..., 0]
        sigma = MAD_TO_SIGMA * _row_medians(np.abs(residuals - _row_medians(residuals, keep)[:, None]), keep)
        if not np.all(sigma > 0):
            break
        keep = np.abs(residuals) < 3.0 * sigma[:, None]
        if np.any(keep.sum(axis=1) < MIN_SLICE_POINTS):
            return None
    variance = np.sum(residuals * residuals * keep, axis=1) / keep.sum(axis=1)
    covariances = variance[:, None, None] * np.linalg.inv(
        np.swapaxes(design * keep[..., None], 1, 2) @ design
    )
    return (
        circles,
        covariances,
        np.median(axial, axis=1),
        np.stack([axial.min(axis=1), axial.max(axis=1)], axis=1),
    )


def _row_medians(values, keep) -> np.ndarray:
    """The median (k,) of each row of ``values`` (k, m) over its entries where ``keep`` (k, m) is True."""
    ordered = np.sort(np.where(keep, values, np.inf), axis=1)
    count = keep.sum(axis=1)
    rows = np.arange(values.shape[0])
    return 0.5 * (ordered[rows, (count - 1) // 2] + ordered[rows, count // 2])


def slice_jump(points, cylinder: Cylinder, n_slices: int = N_SLICES) -> SliceJump | None:
    """The best jump of the slices' circles (:func:`slice_circles`) against a smooth model, or None with too
    few points or a singular fit.

    Examples
    --------
    An ideal band has no jump to speak of (µm, at the noise's level):

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> angle, z = rng.uniform(0, np.pi, 6000), rng.uniform(0, 30, 6000)
    >>> r = 40.0 + rng.normal(0, 0.01, 6000)
    >>> band = np.column_stack([r * np.cos(angle), r * np.sin(angle), z])
    >>> jump = slice_jump(band, Cylinder([0.0, 0.0, 15.0], [0.0, 0.0, 1.0], 40.0))
    >>> bool(jump.size_mm < 0.01 and jump.factor < 3)
    True
    """
    sliced = slice_circles(points, cylinder, n_slices)
    if sliced is None:
        return None
    circles, covariances, middles, ends = sliced
    k = middles.size
    try:
        weights = np.linalg.inv(covariances)
    except np.linalg.LinAlgError:
        return None
    t = (middles - middles.mean()) / max(float(np.ptp(middles)) / 2.0, 1e-12)
    identity = np.eye(3)
    smooth = np.stack([np.hstack([identity, identity * t[i], identity * t[i] ** 2]) for i in range(k)])

    def misfit(design):  # generalised least squares of the circles on a (k, 3, m) design
        weighted = np.einsum("kij,kjn->kin", weights, design)
        normal = np.einsum("kim,kin->mn", design, weighted)
        right = np.einsum("kin,ki->n", weighted, circles)
        solution = np.linalg.solve(normal, right)
        residuals = circles - np.einsum("kim,m->ki", design, solution)
        return float(np.einsum("ki,kij,kj->", residuals, weights, residuals)), solution

    try:
        smooth_chi, _ = misfit(smooth)
        best = None
        for split in range(MIN_SIDE_SLICES, k - MIN_SIDE_SLICES + 1):
            after = (np.arange(k) >= split).astype(np.float64)
            design = np.concatenate([smooth, identity[None] * after[:, None, None]], axis=2)
            chi, solution = misfit(design)
            if best is None or chi < best[0]:
                best = (chi, split, solution[9:])
    except np.linalg.LinAlgError:
        return None
    chi, split, jump = best
    return SliceJump(
        split_mm=float(0.5 * (middles[split - 1] + middles[split])),
        radius_jump_mm=float(jump[2]),
        centre_jump_mm=float(np.hypot(jump[0], jump[1])),
        smooth_chi_square=smooth_chi,
        jump_chi_square=chi,
        slices=k,
        runs_mm=((float(ends[0, 0]), float(ends[split - 1, 1])), (float(ends[split, 0]), float(ends[-1, 1]))),
    )
