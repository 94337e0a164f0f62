"""A surface of revolution whose radius changes along the axis: the quality gate's test for a cone or sphere.

``r(t) = r0 + k·t + q·t²`` about a free axis, fitted with trimming next to the cylinder: a cone (``q = 0``),
a sphere or a barrel (curved) that explains the points far better than the cylinder, with a radius change
beyond what a part's form can be, is not a cylinder (:mod:`metrology.fitting.quality`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.fitting.coaxial import apply_step, linearise
from metrology.fitting.geometry import Cylinder, frame_coordinates, perpendicular_basis
from metrology.fitting.noise import robust_sigma


@dataclass(frozen=True)
class ProfileFit:
    """A trimmed least-squares surface of revolution ``r(t) = r0 + k·t + q·t²`` about a free axis.

    The cylinder with a radius that changes along the axis: ``q = 0`` is a cone, a sphere or a barrel
    is curved. It is fitted next to a cylinder to test it.

    Attributes
    ----------
    taper : float
        ``k``, radius change per mm at the middle of the points (tan of a cone's half-angle).
    curvature : float, 1/mm
        ``q``.
    significance : float
        Largest ``|coefficient| / standard error`` of ``k`` and ``q``.
    change_mm : float, mm
        Largest change of ``k·t + q·t²`` across the inliers' axial span.
    rms_mm : float, mm
        RMS residual of the profile on its trimmed inliers.
    cylinder_rms_mm : float, mm
        RMS residual of the starting cylinder on its first inliers.
    length_mm : float, mm
        Axial span of the profile's inliers.
    """

    taper: float
    curvature: float
    significance: float
    change_mm: float
    rms_mm: float
    cylinder_rms_mm: float
    length_mm: float


def fit_radius_profile(
    points, initial: Cylinder, *, threshold_mm: float, k_sigma: float = 3.0, rounds: int = 8
) -> ProfileFit:
    """Fit ``r(t) = r0 + k·t + q·t²`` to the points near a cylinder: does a changing radius explain
    them better?

    Residual ``‖(p − c) × a‖ − (r0 + k·t + q·t²)`` with ``t`` the axial coordinate from the points' axial
    middle; Gauss–Newton with trimming at ``k_sigma``·σ (MAD), started from the cylinder (``k = q = 0``)
    and the points within ``threshold_mm`` of it.

    Parameters
    ----------
    points : (n, 3) float, mm
        Points in a band around ``initial`` (wide enough to hold a cone's ends).
    initial : Cylinder
    threshold_mm : float, mm
        First inlier selection.
    """
    points = np.asarray(points, dtype=np.float64)
    point, direction, radius = initial.point, initial.direction, float(initial.radius)
    shape = np.zeros(2)  # k, q
    keep = np.abs(initial.radial_residuals(points)) < threshold_mm
    step_of = np.zeros(points.shape[0], dtype=np.int64)
    cylinder_rms = float("nan")
    standard = np.full(2, np.inf)
    residuals, axial = np.zeros(0), np.zeros(1)
    for _ in range(rounds):
        if np.count_nonzero(keep) <= 16:
            break
        state = linearise(points[keep], step_of[keep], point, direction, np.array([radius]))
        t = state.axial
        residuals = state.residuals - shape[0] * t - shape[1] * t * t
        if not np.isfinite(cylinder_rms):
            cylinder_rms = float(np.sqrt(np.mean(state.residuals**2)))
        jacobian = np.column_stack([state.jacobian, -t, -t * t])
        normal = jacobian.T @ jacobian
        try:
            delta = -np.linalg.solve(normal, jacobian.T @ residuals)
            inverse = np.linalg.inv(normal)
        except np.linalg.LinAlgError:
            break
        point, direction, radii = apply_step(
            state.point, direction, np.array([radius]), state.basis, delta[:5]
        )
        radius, shape = float(radii[0]), shape + delta[5:]
        profile_residuals, axial_all = _profile_residuals(points, point, direction, radius, shape)
        keep = np.abs(profile_residuals) < k_sigma * robust_sigma(profile_residuals[keep])
        residuals, axial = profile_residuals[keep], axial_all[keep]
        variance = float(residuals @ residuals) / max(residuals.size - 7, 1)
        standard = np.sqrt(np.maximum(np.diag(inverse)[5:] * variance, 1e-300))
    rms = float(np.sqrt(np.mean(residuals**2))) if residuals.size else float("nan")
    low, high = (float(axial.min()), float(axial.max())) if axial.size else (0.0, 0.0)
    span = np.linspace(low, high, 101)
    profile = shape[0] * span + shape[1] * span * span
    return ProfileFit(
        taper=float(shape[0]),
        curvature=float(shape[1]),
        significance=float(np.max(np.abs(shape) / standard)),
        change_mm=float(np.ptp(profile)),
        rms_mm=rms,
        cylinder_rms_mm=cylinder_rms,
        length_mm=high - low,
    )


def _profile_residuals(points, point, direction, radius, shape):
    """Residuals (n,) to ``r0 + k·t + q·t²`` and the axial coordinates (n,) from ``point``."""
    basis = perpendicular_basis(direction)
    coordinates = frame_coordinates(points, point, np.stack([direction, basis[0], basis[1]]))
    axial = coordinates[:, 0]
    distance = np.sqrt(coordinates[:, 1] ** 2 + coordinates[:, 2] ** 2)
    return distance - (radius + shape[0] * axial + shape[1] * axial * axial), axial


@dataclass(frozen=True)
class RadiusStep:
    """The radius profile along a fixed axis as two levels (an abrupt step) against a smooth quadratic.

    Two coaxial surfaces at adjacent axial runs (a second part: the bore seen ahead of the spigot) put a
    step in the profile that a quadratic (the part's taper or barrel) cannot follow; a taper or barrel is
    followed by the quadratic and only staircased by the step. Both are fitted to the profile's medians in
    axial bins of equal count, so the noise averages out and what is left is the shape.

    Attributes
    ----------
    split_mm : float, mm
        Axial coordinate of the step (from the axis's point).
    radii_mm : (float, float), mm
        Radius below and above the split (mean of the bins' medians).
    runs_mm : ((float, float), (float, float)), mm
        Axial span of each side of the split (its points' 1st to 99th percentile).
    counts : (int, int)
        Points of each level (within 3 σ of its radius).
    shares : (float, float)
        Each level's points over its side's (a surface holds most of its side; strays spread through the
        band put a few per cent near any level).
    rms_mm : float, mm
        RMS of the bins' medians about the step model (the worst bin left out: one may straddle the step).
    smooth_rms_mm : float, mm
        The same about the quadratic ``r0 + k·t + q·t²``.
    bin_sigma_mm : float, mm
        Standard error of one bin's median from the noise (the floor either RMS can reach).
    linear_change_mm : float, mm
        Change of the step model's shared linear term across the bins' span (a cone read as a step is
        mostly slope; two coaxial cylinders are flat on either side).
    """

    split_mm: float
    radii_mm: tuple[float, float]
    runs_mm: tuple[tuple[float, float], tuple[float, float]]
    counts: tuple[int, int]
    shares: tuple[float, float]
    rms_mm: float
    smooth_rms_mm: float
    bin_sigma_mm: float
    linear_change_mm: float

    @property
    def height_mm(self) -> float:
        """Radius change across the step, mm (≥ 0)."""
        return abs(self.radii_mm[1] - self.radii_mm[0])

    @property
    def factor(self) -> float:
        """How many times better the step explains the profile than the quadratic (floored at the
        bins' noise)."""
        return self.smooth_rms_mm / max(self.rms_mm, self.bin_sigma_mm, 1e-12)


#: Axial bins of the step test, and the fewest points in one.
_STEP_BINS = 40
_STEP_BIN_POINTS = 25


def fit_radius_step(points, axis: Cylinder, *, min_share: float = 0.1) -> RadiusStep | None:
    """Fit the radius along ``axis`` as two levels split at the best axial position, and as a quadratic.

    Parameters
    ----------
    points : (n, 3) float, mm
        Points in a band around the fitted cylinder.
    axis : Cylinder
        The fitted axis (its radius unused): both models are judged about it.
    min_share : float
        Smallest share of the bins on either side of a split.

    Returns
    -------
    RadiusStep or None
        None with too few points for ten bins.
    """
    distance = axis.radial_distances(points)
    axial = axis.axial_coordinates(points)
    n_bins = min(_STEP_BINS, distance.size // _STEP_BIN_POINTS)
    if n_bins < 10:
        return None
    order = np.argsort(axial, kind="stable")
    bins = np.array_split(order, n_bins)
    medians, centres, offsets = _bin_medians_and_centres(distance[order], axial[order], n_bins)
    spread = robust_sigma(offsets)
    bin_sigma = 1.2533 * spread / np.sqrt(distance.size / n_bins)  # standard error of a median
    first = max(1, int(round(min_share * n_bins)))
    t = (centres - centres.mean()) / max(np.ptp(centres) / 2, 1e-12)
    # Both models share a linear term: on a partial arc an axis tilt reads as a linear radius change.
    # Every split's step model at once: the design of split s is [bin < s, bin ≥ s, t].
    splits = np.arange(first, n_bins - first + 1)
    below = np.arange(n_bins)[None, :] < splits[:, None]
    step_designs = np.stack([below, ~below, np.broadcast_to(t, below.shape)], axis=-1).astype(np.float64)
    step_rms, step_coefficients = _robust_fits(step_designs, medians)
    best = int(np.argmin(step_rms))
    split, coefficients = int(splits[best]), step_coefficients[best]
    step_rms = float(step_rms[best])
    smooth = float(_robust_fits(np.column_stack([np.ones_like(t), t, t * t])[None], medians)[0][0])
    levels = (float(coefficients[0]), float(coefficients[1]))
    sides = (np.concatenate(bins[:split]), np.concatenate(bins[split:]))
    on = [side[np.abs(distance[side] - level) < 3.0 * spread] for side, level in zip(sides, levels)]
    # Each side's axial run: its points' 1st to 99th percentile (a few strays do not stretch it).
    runs = tuple(
        (float(np.percentile(axial[side], 1.0)), float(np.percentile(axial[side], 99.0))) for side in sides
    )
    return RadiusStep(
        split_mm=float(0.5 * (axial[bins[split - 1][-1]] + axial[bins[split][0]])),
        radii_mm=levels,
        runs_mm=runs,
        counts=(int(on[0].size), int(on[1].size)),
        shares=(on[0].size / sides[0].size, on[1].size / sides[1].size),
        rms_mm=step_rms,
        smooth_rms_mm=smooth,
        bin_sigma_mm=float(bin_sigma),
        linear_change_mm=2.0 * abs(float(coefficients[2])),
    )


#: Share of the bins a model is judged on: the rest (a part's own chamfers, grooves and edges, a bin
#: straddling the step) are no evidence either way.
_STEP_KEPT_BINS = 0.75


def _bin_medians_and_centres(sorted_distance, sorted_axial, n_bins: int):
    """Median distance (n_bins,), mean axial position (n_bins,) of each of ``np.array_split``'s bins of the
    points sorted along the axis, and each point's distance less its bin's median (in that order).

    ``array_split`` makes the first ``size % n_bins`` bins one point longer than the rest: each block of
    equal bins is one reshaped array, so the medians take two calls, not one per bin.
    """
    size = sorted_distance.size
    short, longer = divmod(size, n_bins)
    edge = longer * (short + 1)
    medians, centres = [], []
    for start, stop, length in ((0, edge, short + 1), (edge, size, short)):
        if stop > start:
            medians.append(np.median(sorted_distance[start:stop].reshape(-1, length), axis=1))
            centres.append(np.mean(sorted_axial[start:stop].reshape(-1, length), axis=1))
    medians, centres = np.concatenate(medians), np.concatenate(centres)
    lengths = np.where(np.arange(n_bins) < longer, short + 1, short)
    return medians, centres, sorted_distance - np.repeat(medians, lengths)


def _robust_fits(designs, values) -> tuple[np.ndarray, np.ndarray]:
    """(RMS (s,), coefficients (s, p)) of least-squares fits of each design (s, n, p) to the best-fitting
    ``_STEP_KEPT_BINS`` of ``values`` (n,), refitted on them: twice trimmed, then fitted once more.

    All designs at once, by QR of the designs with their dropped rows zeroed (a zero row leaves a
    least-squares solution unchanged); a design left rank-deficient by its kept rows is solved alone by
    ``lstsq`` (its minimum-norm solution).
    """
    designs = np.asarray(designs, dtype=np.float64)
    kept = np.ones(designs.shape[:2], dtype=bool)
    for _ in range(2):
        coefficients = _kept_least_squares(designs, values, kept)
        residuals = np.abs(values - np.einsum("snp,sp->sn", designs, coefficients))
        kept = residuals <= np.quantile(residuals, _STEP_KEPT_BINS, axis=1)[:, None]
    coefficients = _kept_least_squares(designs, values, kept)
    residuals = values - np.einsum("snp,sp->sn", designs, coefficients)
    rms = np.sqrt(np.sum(np.where(kept, residuals**2, 0.0), axis=1) / np.count_nonzero(kept, axis=1))
    return rms, coefficients


def _kept_least_squares(designs, values, kept) -> np.ndarray:
    """Least-squares coefficients (s, p) of each design (s, n, p) on its ``kept`` (s, n) rows of
    ``values``."""
    masked = designs * kept[:, :, None]
    q, r = np.linalg.qr(masked)
    diagonal = np.abs(np.diagonal(r, axis1=1, axis2=2))
    full_rank = diagonal.min(axis=1) > 1e-10 * np.maximum(diagonal.max(axis=1), 1e-300)
    coefficients = np.empty(designs.shape[::2])
    right = np.einsum("snp,sn->sp", q, values * kept)
    if np.any(full_rank):
        coefficients[full_rank] = np.linalg.solve(r[full_rank], right[full_rank][:, :, None])[:, :, 0]
    for index in np.flatnonzero(~full_rank):
        coefficients[index] = np.linalg.lstsq(designs[index][kept[index]], values[kept[index]], rcond=None)[0]
    return coefficients
