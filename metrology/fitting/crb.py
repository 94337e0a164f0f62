"""Cramér–Rao bound (CRB) of the cylinder fit: the best precision any unbiased fit can reach.

The fit (``metrology.fitting.fit``) estimates five local parameters of a cylinder around the truth: two shifts
of the axis point ⟂ the axis at the axial middle of the points, two tilts of the direction, and the
radius. With each point displaced from the true surface along its normal by independent Gaussian noise
of standard deviation σ, the geometric residual ``‖(p−c)×a‖ − r`` of a point at the true parameters is
exactly that displacement, so the log-likelihood is ``−Σ rᵢ²/(2σ²)`` and the Fisher information is
``JᵀJ/σ²`` with ``J`` the Jacobian of the residuals with respect to the five parameters. Its inverse,
``σ²(JᵀJ)⁻¹``, is the bound: the covariance no unbiased estimator can beat for that point layout.
Least squares on the geometric residual is the maximum-likelihood estimator for this noise and attains
the bound up to terms of order σ/r (≈ 5·10⁻⁴ for 20 µm on a 40 mm bore).

Parameter basis (same as the fit's covariance, SPEC §3 and ``docs/design.md``), with ``e0, e1`` two unit
vectors ⟂ the axis ``a`` and ``c`` the axis point at the axial middle:

    index 0, 1 : shift of ``c`` along ``e0``, ``e1``                                   (mm)
    index 2, 3 : tilt of ``a`` toward ``e0``, ``e1``: ``a' ∝ a + t0·e0 + t1·e1``        (rad)
    index 4    : radius                                                                 (mm)

For a point at axial coordinate ``z`` (along ``a`` from ``c``) whose unit radial direction is ``n``,
the residual's derivatives are ``−n·e0, −n·e1, −z·n·e0, −z·n·e1, −1``.

Closed forms (``docs/metrology.md`` derives them): for n points uniform over an arc of opening α and a
length L (``e0`` toward the middle of the arc),

    var(shift0) = σ² / (n (C − s²)),  var(shift1) = σ² / (n S),
    var(tilt0)  = σ² / (n C L²/12),   var(tilt1)  = σ² / (n S L²/12),
    var(radius) = σ² C / (n (C − s²)),

with ``s = sin(α/2)/(α/2)``, ``C = ½ + sin α/(2α)``, ``S = ½ − sin α/(2α)``. A full circle (α = 2π) gives
``var(shift) = 2σ²/n``, ``var(tilt) = 2σ²/(n L²/12)`` = ``24σ²/(n L²)`` and ``var(radius) = σ²/n``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from metrology.fitting.geometry import perpendicular_basis
from metrology.foundation.files import InputError

#: Names of the five local parameters, in covariance order.
PARAMETER_NAMES = ("shift0_mm", "shift1_mm", "tilt0_rad", "tilt1_rad", "radius_mm")

# An eigenvalue of JᵀJ below this fraction of the largest means a parameter the layout cannot see
# (e.g. all points on one ring: the tilts are unobservable).
_RANK_TOLERANCE = 1e-12


class CylinderLike(Protocol):
    """Anything with a cylinder's axis point (3,) mm, unit direction (3,) and radius, mm."""

    point: np.ndarray
    direction: np.ndarray
    radius: float


@dataclass(frozen=True)
class CrbResult:
    """The Cramér–Rao bound of a cylinder fit.

    Attributes
    ----------
    covariance : (5, 5) float
        Lower bound on the covariance of (shift0 mm, shift1 mm, tilt0 rad, tilt1 rad, radius mm),
        see the module docstring for the basis.
    basis : (2, 3) float or None
        ``e0, e1``: unit vectors ⟂ the axis that the shifts and tilts are measured along. ``None`` for
        the closed forms, where ``e0`` points to the middle of the arc and ``e1 = a × e0``.
    reference_point_mm : (3,) float or None
        The axis point at the axial middle of the points, where the shifts are measured, mm.
        ``None`` for the closed forms (the middle of the length L).
    n_points : int
        Number of points the bound is for.
    noise_sigma_mm : float
        Standard deviation of the noise normal to the surface, mm.
    """

    covariance: np.ndarray
    basis: np.ndarray | None
    reference_point_mm: np.ndarray | None
    n_points: int
    noise_sigma_mm: float

    def __post_init__(self):
        # Frozen all the way down: read-only copies, so a caller cannot edit a bound it was handed.
        for name in ("covariance", "basis", "reference_point_mm"):
            value = getattr(self, name)
            if value is not None:
                array = np.array(value, dtype=float)
                array.flags.writeable = False
                object.__setattr__(self, name, array)

    @property
    def sigma_angle_deg(self) -> float:
        """Axis-direction standard error: sqrt of the mean of the two tilt variances, degrees."""
        return math.degrees(math.sqrt(0.5 * (self.covariance[2, 2] + self.covariance[3, 3])))

    @property
    def sigma_position_mm(self) -> float:
        """Axis-position standard error at the axial middle: sqrt of the mean of the two shift
        variances, mm."""
        return math.sqrt(0.5 * (self.covariance[0, 0] + self.covariance[1, 1]))

    @property
    def sigma_radius_mm(self) -> float:
        """Radius standard error, mm."""
        return math.sqrt(self.covariance[4, 4])

    @property
    def axis_covariance(self) -> np.ndarray:
        """(4, 4) bound on (shift0 mm, shift1 mm, tilt0 rad, tilt1 rad), the block ``CylinderFit`` reports."""
        return self.covariance[:4, :4].copy()


def _validated_cylinder(cylinder: CylinderLike) -> tuple[np.ndarray, np.ndarray, float]:
    try:
        point = np.asarray(cylinder.point, dtype=float).reshape(3)
        direction = np.asarray(cylinder.direction, dtype=float).reshape(3)
        radius = float(cylinder.radius)
    except (AttributeError, TypeError, ValueError) as err:
        raise InputError(f"cylinder: needs point (3,), direction (3,) and radius ({err})") from None
    norm = float(np.linalg.norm(direction))
    if not (
        np.all(np.isfinite(point)) and np.isfinite(norm) and norm > 0 and np.isfinite(radius) and radius > 0
    ):
        raise InputError(
            "cylinder: point, direction and radius must be finite, direction non-zero, radius > 0"
        )
    return point, direction / norm, radius


def residual_jacobian(
    points_on_surface: np.ndarray, cylinder: CylinderLike, *, basis: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jacobian of the geometric residuals with respect to the five local parameters, at ``cylinder``.

    Parameters
    ----------
    points_on_surface : (n, 3) float, mm
        The measured points (on or near the surface of ``cylinder``).
    cylinder : Cylinder-like
        The parameters to linearize at (the truth, for the bound), mm.
    basis : (2, 3) float, optional
        Unit vectors ⟂ the axis for the shifts and tilts (e.g. a ``CylinderFit.basis``, to compare
        covariances entry by entry); default ``geometry.perpendicular_basis`` (the fit's).

    Returns
    -------
    jacobian : (n, 5) float
        Columns in the order of :data:`PARAMETER_NAMES`; units mm/mm, mm/mm, mm/rad, mm/rad, mm/mm.
    basis : (2, 3) float
        The basis used.
    reference_point : (3,) float, mm
        The axis point at the axial middle of the points (midpoint of their axial extent).
    """
    points = np.asarray(points_on_surface, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"points_on_surface: expected shape (n, 3), got {points.shape}")
    if points.shape[0] < len(PARAMETER_NAMES):
        raise InputError(f"points_on_surface: {points.shape[0]} points, need at least {len(PARAMETER_NAMES)}")
    if not np.all(np.isfinite(points)):
        raise InputError("points_on_surface: contains non-finite coordinates")
    point, direction, _ = _validated_cylinder(cylinder)
    if basis is None:
        basis = perpendicular_basis(direction)
    else:
        basis = np.asarray(basis, dtype=float)
        if (
            basis.shape != (2, 3)
            or not np.allclose(basis @ basis.T, np.eye(2), atol=1e-9)
            or not np.allclose(basis @ direction, 0.0, atol=1e-9)
        ):
            raise InputError("basis: expected two orthonormal vectors (2, 3) perpendicular to the axis")

    axial = (points - point) @ direction
    # The shifts are defined at the axial middle (like CylinderFit.point); moving the reference along
    # the axis changes the position bound, so it must match the fit's.
    reference_point = point + 0.5 * (axial.min() + axial.max()) * direction
    offsets = points - reference_point
    z = offsets @ direction
    radial = offsets - np.outer(z, direction)
    rho = np.linalg.norm(radial, axis=1)
    if np.any(rho <= 0):
        raise InputError("points_on_surface: a point lies on the axis (radial direction undefined)")
    normal_0 = (radial @ basis[0]) / rho
    normal_1 = (radial @ basis[1]) / rho
    jacobian = np.column_stack([-normal_0, -normal_1, -z * normal_0, -z * normal_1, -np.ones_like(z)])
    return jacobian, basis, reference_point


def _inverse_information(information: np.ndarray, what: str) -> np.ndarray:
    eigenvalues = np.linalg.eigvalsh(information)
    if eigenvalues[0] <= _RANK_TOLERANCE * eigenvalues[-1]:
        rank = int(np.sum(eigenvalues > _RANK_TOLERANCE * eigenvalues[-1]))
        raise InputError(
            f"{what}: the point layout does not determine the 5 cylinder parameters (rank {rank})"
        )
    covariance = np.linalg.inv(information)
    return 0.5 * (covariance + covariance.T)  # exact symmetry, so same input → same bytes


def _validated_sigma(noise_sigma_mm: float) -> float:
    sigma = float(noise_sigma_mm)
    if not (np.isfinite(sigma) and sigma > 0):
        raise InputError(f"noise_sigma_mm: must be finite and > 0, got {noise_sigma_mm!r}")
    return sigma


def cramer_rao_bound(
    points_on_surface: np.ndarray,
    cylinder: CylinderLike,
    noise_sigma_mm: float,
    *,
    basis: np.ndarray | None = None,
) -> CrbResult:
    """Cramér–Rao bound ``σ²(JᵀJ)⁻¹`` of a cylinder fit for the actual point layout.

    Parameters
    ----------
    points_on_surface : (n, 3) float, mm
        The points the fit uses (its inliers), on or near the surface; outliers do not belong here.
    cylinder : Cylinder-like
        The TRUE cylinder (``point``, unit ``direction``, ``radius``; mm).
    noise_sigma_mm : float
        Standard deviation of the measurement noise normal to the surface, mm.
    basis : (2, 3) float, optional
        Unit vectors ⟂ the axis for the shifts and tilts; default ``geometry.perpendicular_basis``
        (the fit's).
        The three ``sigma_*`` do not depend on it.

    Returns
    -------
    CrbResult

    Raises
    ------
    InputError
        Bad shapes, non-finite values, ``noise_sigma_mm ≤ 0``, or a layout that cannot determine all
        five parameters (e.g. a single ring of points).
    """
    sigma = _validated_sigma(noise_sigma_mm)
    jacobian, basis, reference_point = residual_jacobian(points_on_surface, cylinder, basis=basis)
    covariance = sigma**2 * _inverse_information(jacobian.T @ jacobian, "points_on_surface")
    return CrbResult(
        covariance=covariance,
        basis=basis,
        reference_point_mm=reference_point,
        n_points=int(jacobian.shape[0]),
        noise_sigma_mm=sigma,
    )


def closed_form_arc(n_points: int, length_mm: float, arc_deg: float, noise_sigma_mm: float) -> CrbResult:
    """Closed-form bound for ``n_points`` uniform over an arc of ``arc_deg`` and an axial length
    ``length_mm``.

    Parameters
    ----------
    n_points : int
        Number of points, ≥ 5.
    length_mm : float
        Axial length L covered by the points, mm, > 0.
    arc_deg : float
        Angular opening α of the arc, degrees, in (0, 360].
    noise_sigma_mm : float
        Noise normal to the surface, mm.

    Returns
    -------
    CrbResult
        ``basis`` and ``reference_point_mm`` are ``None``: ``e0`` points to the middle of the arc, the
        reference is the middle of L. Expectation over the uniform layout, so a random sample's bound
        differs from it by O(1/√n).
    """
    sigma = _validated_sigma(noise_sigma_mm)
    if int(n_points) != n_points or n_points < len(PARAMETER_NAMES):
        raise InputError(f"n_points: must be an integer ≥ {len(PARAMETER_NAMES)}, got {n_points!r}")
    if not (np.isfinite(length_mm) and length_mm > 0):
        raise InputError(f"length_mm: must be finite and > 0, got {length_mm!r}")
    if not (np.isfinite(arc_deg) and 0 < arc_deg <= 360):
        raise InputError(f"arc_deg: must be in (0, 360], got {arc_deg!r}")
    alpha = math.radians(arc_deg)
    mean_cos = math.sin(alpha / 2) / (alpha / 2)  # E[cos φ] over φ ∈ [−α/2, α/2]
    mean_cos2 = 0.5 + math.sin(alpha) / (2 * alpha)  # E[cos² φ]
    mean_sin2 = 0.5 - math.sin(alpha) / (2 * alpha)  # E[sin² φ]
    mean_z2 = length_mm**2 / 12.0  # E[z²] over z ∈ [−L/2, L/2]
    # Per-point Fisher information / (1/σ²); E[z] = 0 and E[sin φ] = E[sin φ cos φ] = 0 decouple
    # everything except the (shift0, radius) pair, which a partial arc correlates through E[cos φ].
    information = np.zeros((5, 5))
    information[0, 0] = mean_cos2
    information[1, 1] = mean_sin2
    information[2, 2] = mean_cos2 * mean_z2
    information[3, 3] = mean_sin2 * mean_z2
    information[4, 4] = 1.0
    information[0, 4] = information[4, 0] = mean_cos
    covariance = sigma**2 / n_points * _inverse_information(information, "arc_deg")
    return CrbResult(
        covariance=covariance,
        basis=None,
        reference_point_mm=None,
        n_points=int(n_points),
        noise_sigma_mm=sigma,
    )


def closed_form_full_circle(n_points: int, length_mm: float, noise_sigma_mm: float) -> CrbResult:
    """Closed-form bound for ``n_points`` uniform over the whole circumference and a length ``length_mm``.

    ``var(shift) = 2σ²/n``, ``var(tilt) = 2σ²/(n L²/12)``, ``var(radius) = σ²/n``, all uncorrelated.
    Parameters as :func:`closed_form_arc`.
    """
    return closed_form_arc(n_points, length_mm, 360.0, noise_sigma_mm)


def sample_cylinder_surface(
    cylinder: CylinderLike,
    n_points: int,
    *,
    length_mm: float,
    arc_deg: float = 360.0,
    arc_middle_deg: float = 0.0,
    noise_sigma_mm: float = 0.0,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Points uniform over a patch of a cylinder, displaced along the normal by Gaussian noise.

    The layout the closed forms describe: angle uniform over the arc, axial coordinate uniform over
    ``length_mm`` centred on ``cylinder.point``.

    Parameters
    ----------
    cylinder : Cylinder-like
        The true cylinder; ``point`` becomes the axial middle of the patch, mm.
    n_points : int
        Number of points.
    length_mm : float
        Axial length of the patch, mm.
    arc_deg : float
        Angular opening of the patch, degrees, in (0, 360].
    arc_middle_deg : float
        Angle of the middle of the arc, measured from ``perpendicular_basis(direction)[0]`` toward
        ``[1]``, degrees.
    noise_sigma_mm : float
        Standard deviation of the noise along the outward normal, mm (0: exactly on the surface).
    rng : numpy.random.Generator
        The only source of randomness (same generator state → same points).

    Returns
    -------
    points : (n, 3) float, mm
    normals : (n, 3) float
        Unit outward normals of the true surface at each point.
    """
    if int(n_points) != n_points or n_points < 1:
        raise InputError(f"n_points: must be a positive integer, got {n_points!r}")
    if not (np.isfinite(arc_deg) and 0 < arc_deg <= 360):
        raise InputError(f"arc_deg: must be in (0, 360], got {arc_deg!r}")
    if not (np.isfinite(length_mm) and length_mm > 0):
        raise InputError(f"length_mm: must be finite and > 0, got {length_mm!r}")
    if not (np.isfinite(noise_sigma_mm) and noise_sigma_mm >= 0):
        raise InputError(f"noise_sigma_mm: must be finite and ≥ 0, got {noise_sigma_mm!r}")
    point, direction, radius = _validated_cylinder(cylinder)
    basis = perpendicular_basis(direction)
    n_points = int(n_points)
    angle = np.radians(arc_middle_deg) + np.radians(arc_deg) * (rng.random(n_points) - 0.5)
    axial = length_mm * (rng.random(n_points) - 0.5)
    normals = np.outer(np.cos(angle), basis[0]) + np.outer(np.sin(angle), basis[1])
    distance = radius + noise_sigma_mm * rng.standard_normal(n_points)
    points = point + np.outer(axial, direction) + distance[:, None] * normals
    return points, normals


def local_parameters(
    estimate: CylinderLike, truth: CylinderLike, *, basis: np.ndarray | None = None
) -> np.ndarray:
    """An estimated cylinder expressed in the bound's five local parameters around ``truth``.

    Parameters
    ----------
    estimate : Cylinder-like
        A fitted cylinder (any axis point, either direction sign), mm.
    truth : Cylinder-like
        The true cylinder; its ``point`` is the reference (the axial middle of the points), mm.
    basis : (2, 3) float, optional
        Unit vectors ⟂ the true axis; default ``geometry.perpendicular_basis``.

    Returns
    -------
    (5,) float
        (shift0 mm, shift1 mm, tilt0 rad, tilt1 rad, radius error mm): the estimated axis meets the
        plane ⟂ the true axis through ``truth.point`` at ``truth.point + shift0·e0 + shift1·e1``; its
        direction is ∝ ``a + tilt0·e0 + tilt1·e1``. So the axis angle error is ``atan(‖tilt‖)`` and
        the position error at the axial middle is ``‖shift‖``.

    Raises
    ------
    InputError
        When the estimated axis is perpendicular to the true one (no intersection with that plane).
    """
    est_point, est_direction, est_radius = _validated_cylinder(estimate)
    true_point, true_direction, true_radius = _validated_cylinder(truth)
    basis = perpendicular_basis(true_direction) if basis is None else np.asarray(basis, dtype=float)
    along = float(est_direction @ true_direction)
    if abs(along) < 1e-9:
        raise InputError("estimate: axis perpendicular to the true axis")
    crossing = est_point - ((est_point - true_point) @ true_direction / along) * est_direction
    shift = basis @ (crossing - true_point)
    tilt = (basis @ est_direction) / along  # dividing by a·a0 also removes the direction's sign
    return np.array([shift[0], shift[1], tilt[0], tilt[1], est_radius - true_radius])
