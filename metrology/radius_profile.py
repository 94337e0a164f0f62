"""A surface of revolution whose radius changes along the axis: the quality gate's test for a cone or sphere.

``r(t) = r0 + k·t + q·t²`` about a free axis, fitted with trimming next to the cylinder: a cone (``q = 0``),
a sphere or a barrel (curved) that explains the points far better than the cylinder, with a radius change
beyond what a part's form can be, is not a cylinder (:mod:`metrology.quality`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import Cylinder, frame_coordinates, perpendicular_basis
from .refine import apply_step, linearise, robust_sigma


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


def fit_radius_profile(points, initial: Cylinder, *, threshold_mm: float, k_sigma: float = 3.0,
                       rounds: int = 8) -> ProfileFit:
    """Fit ``r(t) = r0 + k·t + q·t²`` to the points near a cylinder: does a changing radius explain them better?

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
            cylinder_rms = float(np.sqrt(np.mean(state.residuals ** 2)))
        jacobian = np.column_stack([state.jacobian, -t, -t * t])
        normal = jacobian.T @ jacobian
        try:
            delta = -np.linalg.solve(normal, jacobian.T @ residuals)
            inverse = np.linalg.inv(normal)
        except np.linalg.LinAlgError:
            break
        point, direction, radii = apply_step(state.point, direction, np.array([radius]), state.basis, delta[:5])
        radius, shape = float(radii[0]), shape + delta[5:]
        profile_residuals, axial_all = _profile_residuals(points, point, direction, radius, shape)
        keep = np.abs(profile_residuals) < k_sigma * robust_sigma(profile_residuals[keep])
        residuals, axial = profile_residuals[keep], axial_all[keep]
        variance = float(residuals @ residuals) / max(residuals.size - 7, 1)
        standard = np.sqrt(np.maximum(np.diag(inverse)[5:] * variance, 1e-300))
    rms = float(np.sqrt(np.mean(residuals ** 2))) if residuals.size else float("nan")
    low, high = (float(axial.min()), float(axial.max())) if axial.size else (0.0, 0.0)
    span = np.linspace(low, high, 101)
    profile = shape[0] * span + shape[1] * span * span
    return ProfileFit(taper=float(shape[0]), curvature=float(shape[1]),
                      significance=float(np.max(np.abs(shape) / standard)), change_mm=float(np.ptp(profile)),
                      rms_mm=rms, cylinder_rms_mm=cylinder_rms, length_mm=high - low)


def _profile_residuals(points, point, direction, radius, shape):
    """Residuals (n,) to ``r0 + k·t + q·t²`` and the axial coordinates (n,) from ``point``."""
    basis = perpendicular_basis(direction)
    coordinates = frame_coordinates(points, point, np.stack([direction, basis[0], basis[1]]))
    axial = coordinates[:, 0]
    distance = np.sqrt(coordinates[:, 1] ** 2 + coordinates[:, 2] ** 2)
    return distance - (radius + shape[0] * axial + shape[1] * axial * axial), axial
