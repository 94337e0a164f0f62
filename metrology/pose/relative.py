"""Relative pose of the inner and outer cylinders (SPEC §2–3; paper Eqs. 4–5).

Given the two fitted axes, this module fixes the conventions a process engineer reads the numbers in:

* both axis directions point along the **insertion direction**, from the inner part toward the outer part;
* the **mating plane** is perpendicular to the outer axis, through the physical datum of
  :mod:`metrology.pose.datum` (the outer part's front face, else the bore's front edge), optionally shifted by
  ``mating_plane_offset_mm``;
* the **assembly frame** has its origin where the outer axis meets the mating plane, ``z`` along the outer
  axis, ``x`` the scanner X axis projected on the mating plane (scanner Y when X is within 10° of the
  axis) and ``y = z × x``.

Then ``d_a`` is the distance between the two axes in the mating plane (Eq. 4), ``θ`` the angle between
them, and ``d_b = d_a + d·sin θ`` (Eq. 5) with ``d`` the lever. Standard errors and the 4×4 covariance of
(offset x, offset y, tilt x, tilt y) are propagated to first order from each fit's axis covariance and the
datum's axial uncertainty (three independent measurements).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from metrology.fitting.result import CylinderFit
from metrology.foundation.options import SCAN_DEFAULTS
from metrology.foundation.profile import tilt_term_mm
from metrology.pose.datum import MatingPlane, bore_edge_plane

# Scanner X is replaced by scanner Y as the frame's x reference when it lies this close to the axis.
_X_REFERENCE_MIN_ANGLE_DEG = 10.0
# Central-difference step for the (linear-to-first-order) map from axis parameters to offset and tilt.
_FD_STEP = 1e-6


@dataclass(frozen=True)
class RelativePose:
    """Relative pose of the inner part with respect to the outer part.

    Attributes
    ----------
    d_a_mm : float
        Offset between the axes in the mating plane (Eq. 4), mm.
    theta_deg : float
        Angle between the axes, degrees.
    lever_mm : float
        The lever ``d`` of Eq. 5, mm.
    d_b_mm : float
        Worst deviation ``d_a + d·sin θ`` (Eq. 5), mm.
    offset_mm : (2,) float
        Inner axis minus outer axis in the mating plane, in the assembly frame's (x, y), mm.
    direction_deg : float
        Direction of ``offset_mm`` in the assembly frame, degrees in [0, 360).
    tilt : (2,) float
        Inner axis direction's components along the assembly frame's (x, y) (``|tilt| = sin θ``).
    mating_plane_point_mm : (3,) float
        Origin of the assembly frame (outer axis ∩ mating plane), scanner frame, mm.
    frame : (3, 3) float
        Rows are the assembly frame's x, y, z unit vectors in the scanner frame.
    inner_direction, outer_direction : (3,) float
        The fitted axis directions, oriented along the insertion direction.
    sigma_d_a_mm, sigma_theta_deg, sigma_d_b_mm : float
        First-order standard errors propagated from both fits' axis covariances and the datum's.
    covariance : (4, 4) float
        Covariance of (offset x mm, offset y mm, tilt x, tilt y) in the assembly frame.
    mating_plane : MatingPlane
        The datum the offset is measured at.
    inner_fit, outer_fit : CylinderFit or None
        The two fits, oriented along the insertion direction (:func:`oriented_pair`, the one place a part
        is oriented): pose.json's ``inner`` and ``outer`` are these.
    warnings : tuple of str
        What makes this pose weaker than its figures suggest (filled by the quality gate).
    """

    d_a_mm: float
    theta_deg: float
    lever_mm: float
    d_b_mm: float
    offset_mm: np.ndarray
    direction_deg: float
    tilt: np.ndarray
    mating_plane_point_mm: np.ndarray
    frame: np.ndarray
    inner_direction: np.ndarray
    outer_direction: np.ndarray
    sigma_d_a_mm: float
    sigma_theta_deg: float
    sigma_d_b_mm: float
    covariance: np.ndarray
    mating_plane: MatingPlane
    inner_fit: CylinderFit | None = None
    outer_fit: CylinderFit | None = None
    warnings: tuple = ()


def orient_along(fit: CylinderFit, sign: float) -> CylinderFit:
    """Return ``fit`` with its axis direction multiplied by ``sign`` (±1), every dependent field consistent.

    Flipping the direction negates axial coordinates (so each axial range is reversed and negated) and the
    two tilt parameters of the axis covariance (a tilt ``t`` toward ``basis[k]`` of ``-a`` is ``-t``).
    """
    if sign > 0:
        return fit
    flip = np.diag([1.0, 1.0, -1.0, -1.0])
    cylinder = dataclasses.replace(fit.cylinder, direction=-np.asarray(fit.cylinder.direction))
    lo, hi = fit.axial_range_mm
    steps = tuple(
        dataclasses.replace(step, axial_range_mm=np.array([-step.axial_range_mm[1], -step.axial_range_mm[0]]))
        for step in fit.steps
    )
    parts = getattr(fit, "covariance_parts", None)
    own = {}
    if parts:  # its covariance's parts too (each (4 + K, 4 + K): the tilts' rows and columns)
        flipped = lambda matrix: _tilts_flipped(np.asarray(matrix, dtype=np.float64))  # noqa: E731
        own = {"covariance_parts": {name: flipped(matrix) for name, matrix in parts.items()}}
    return dataclasses.replace(
        fit,
        cylinder=cylinder,
        axial_range_mm=np.array([-hi, -lo]),
        axis_covariance=flip @ np.asarray(fit.axis_covariance) @ flip,
        steps=steps,
        inlier_axial_mm=None if fit.inlier_axial_mm is None else -np.asarray(fit.inlier_axial_mm),
        **own,
    )


def _tilts_flipped(matrix: np.ndarray) -> np.ndarray:
    """A covariance in a fit's parameters (shifts, tilts, radii) with both tilts' signs changed."""
    signs = np.ones(matrix.shape[0])
    signs[2:4] = -1.0
    return matrix * np.outer(signs, signs)


def assembly_frame(outer_direction: np.ndarray) -> np.ndarray:
    """Assembly frame rows (x, y, z), scanner coordinates, for an outer axis direction ``z`` (SPEC §2)."""
    z = outer_direction / np.linalg.norm(outer_direction)
    reference = np.array([1.0, 0.0, 0.0])
    if abs(float(reference @ z)) > math.cos(math.radians(_X_REFERENCE_MIN_ANGLE_DEG)):
        reference = np.array([0.0, 1.0, 0.0])
    x = reference - (reference @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def _offset_and_tilt(
    inner_point: np.ndarray,
    inner_direction: np.ndarray,
    outer_point: np.ndarray,
    outer_direction: np.ndarray,
    plane_axial_mm: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Offset (2,) and tilt (2,) in the assembly frame, with the frame (3, 3) and the plane origin (3,).

    ``plane_axial_mm`` is the mating plane's axial coordinate along the outer axis from ``outer_point``.
    """
    frame = assembly_frame(outer_direction)
    z = frame[2]
    origin = outer_point + plane_axial_mm * z
    inner_direction = inner_direction / np.linalg.norm(inner_direction)
    # Where the inner axis crosses the mating plane: (c_i + t·a_i − origin)·z = 0.
    t = float((origin - inner_point) @ z) / float(inner_direction @ z)
    crossing = inner_point + t * inner_direction
    offset = frame[:2] @ (crossing - origin)
    tilt = frame[:2] @ inner_direction
    return offset, tilt, frame, origin


def offset_direction_deg(offset) -> float:
    """The offset's direction in the mating plane: degrees from the assembly frame's x toward y, [0, 360)."""
    return math.degrees(math.atan2(offset[1], offset[0])) % 360.0


def relative_pose(
    inner: CylinderFit,
    outer: CylinderFit,
    *,
    lever_mm: float,
    mating_plane: MatingPlane | Callable[[CylinderFit], MatingPlane] | None = None,
    mating_plane_offset_mm: float = SCAN_DEFAULTS.mating_plane_mm,
) -> RelativePose:
    """Relative pose of two fitted cylinders (SPEC §3: Eqs. 4–5, frames, propagated errors).

    Parameters
    ----------
    inner, outer : CylinderFit
        Fits of the inner part's spigot and the outer part's bore, in the same (scanner) frame, with
        either sign of direction: they are oriented here, once (:func:`oriented_pair`), and the pose
        keeps the oriented fits (``inner_fit``, ``outer_fit``).
    lever_mm : float
        The lever ``d`` of Eq. 5, mm (> 0).
    mating_plane : MatingPlane, callable or None
        The datum located on the outer cloud (:func:`metrology.pose.datum.locate_mating_plane`, along the
        oriented outer axis from ``outer.cylinder.point``), or a function of the oriented outer fit that
        locates it; None: the bore's front edge, the front end of the outer fit's dense run of inliers,
        shifted by ``mating_plane_offset_mm``.
    mating_plane_offset_mm : float
        Axial shift of the mating plane along the insertion direction, mm (only with ``mating_plane=None``;
        a located plane carries its own shift).

    Returns
    -------
    RelativePose
    """
    if not (math.isfinite(lever_mm) and lever_mm > 0):
        raise ValueError(f"lever_mm must be a positive finite length, got {lever_mm}")
    if not math.isfinite(mating_plane_offset_mm):
        raise ValueError(f"mating_plane_offset_mm must be finite, got {mating_plane_offset_mm}")
    inner, outer = oriented_pair(inner, outer)
    if mating_plane is None:
        mating_plane = bore_edge_plane(
            float(outer.axial_range_mm[0]), outer.cylinder.direction, offset_mm=mating_plane_offset_mm
        )
    elif callable(mating_plane):
        mating_plane = mating_plane(outer)

    c_i, a_i = np.asarray(inner.cylinder.point, float), np.asarray(inner.cylinder.direction, float)
    c_o, a_o = np.asarray(outer.cylinder.point, float), np.asarray(outer.cylinder.direction, float)
    plane_axial = mating_plane.axial_mm

    offset, tilt, frame, origin = _offset_and_tilt(c_i, a_i, c_o, a_o, plane_axial)
    d_a = float(np.linalg.norm(offset))
    sin_theta = float(np.linalg.norm(np.cross(a_i, a_o)))
    theta = math.atan2(sin_theta, float(a_i @ a_o))
    d_b = d_a + float(tilt_term_mm(math.degrees(theta), lever_mm))

    covariance = _covariance(inner, outer, plane_axial, mating_plane.sigma_axial_mm)
    sigma_d_a, sigma_theta, sigma_d_b = scalar_sigmas(covariance, offset, tilt, lever_mm, theta)
    return RelativePose(
        d_a_mm=d_a,
        theta_deg=math.degrees(theta),
        lever_mm=float(lever_mm),
        d_b_mm=d_b,
        offset_mm=offset,
        direction_deg=offset_direction_deg(offset),
        tilt=tilt,
        mating_plane_point_mm=origin,
        frame=frame,
        inner_direction=a_i,
        outer_direction=a_o,
        sigma_d_a_mm=sigma_d_a,
        sigma_theta_deg=math.degrees(sigma_theta),
        sigma_d_b_mm=sigma_d_b,
        covariance=covariance,
        mating_plane=mating_plane,
        inner_fit=inner,
        outer_fit=outer,
    )


def oriented_pair(inner: CylinderFit, outer: CylinderFit) -> tuple[CylinderFit, CylinderFit]:
    """Both fits with directions along the insertion direction (outer centre ahead of inner centre)."""
    ahead = np.asarray(outer.cylinder.point, float) - np.asarray(inner.cylinder.point, float)
    if float(np.linalg.norm(ahead)) == 0.0:
        raise ValueError("the inner and outer axis points coincide: the insertion direction is undefined")
    sign_of = lambda fit: 1.0 if float(ahead @ np.asarray(fit.cylinder.direction, float)) >= 0 else -1.0
    return orient_along(inner, sign_of(inner)), orient_along(outer, sign_of(outer))


def _perturbed_axis(fit: CylinderFit, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis (point, direction) after the fit's 4 axis parameters move by ``delta`` (mm, mm, rad, rad)."""
    basis = np.asarray(fit.basis, float)
    point = np.asarray(fit.cylinder.point, float) + delta[0] * basis[0] + delta[1] * basis[1]
    direction = np.asarray(fit.cylinder.direction, float) + delta[2] * basis[0] + delta[3] * basis[1]
    return point, direction / np.linalg.norm(direction)


def pose_jacobian(inner: CylinderFit, outer: CylinderFit, plane_axial: float) -> np.ndarray:
    """∂(offset x, offset y, tilt x, tilt y)/∂(inner's 4 axis parameters, outer's 4, the plane's axial
    position), (4, 9): the map every covariance of the pose is propagated through (both fits oriented).

    The map is smooth, so it is linearised by central differences.
    """

    def vector(params: np.ndarray) -> np.ndarray:
        c_i, a_i = _perturbed_axis(inner, params[:4])
        c_o, a_o = _perturbed_axis(outer, params[4:8])
        off, tlt, _, _ = _offset_and_tilt(c_i, a_i, c_o, a_o, plane_axial + params[8])
        return np.concatenate([off, tlt])

    jacobian = np.empty((4, 9))
    for k in range(9):
        step = np.zeros(9)
        step[k] = _FD_STEP
        jacobian[:, k] = (vector(step) - vector(-step)) / (2 * _FD_STEP)
    return jacobian


def _covariance(
    inner: CylinderFit, outer: CylinderFit, plane_axial: float, sigma_axial_mm: float
) -> np.ndarray:
    """Covariance (4, 4) of (offset x, offset y, tilt x, tilt y) from the 8 axis parameters and the datum."""
    jacobian = pose_jacobian(inner, outer, plane_axial)
    param_cov = np.zeros((9, 9))
    param_cov[:4, :4] = np.asarray(inner.axis_covariance, float)
    param_cov[4:8, 4:8] = np.asarray(outer.axis_covariance, float)
    param_cov[8, 8] = float(sigma_axial_mm) ** 2
    covariance = jacobian @ param_cov @ jacobian.T
    return 0.5 * (covariance + covariance.T)


def scalar_gradients(
    cov: np.ndarray, offset: np.ndarray, tilt: np.ndarray, lever_mm: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-order gradients (4,) of d_a (mm), sin θ and d_b (mm) in (offset x, offset y, tilt x, tilt y).

    The norms are linearised along the vectors' own directions. Near zero offset or tilt, where the
    norm's direction is undefined, along the largest principal axis of ``cov``'s block.
    """

    def unit_or_principal(vec: np.ndarray, block: np.ndarray) -> np.ndarray:
        norm = float(np.linalg.norm(vec))
        scale = math.sqrt(max(float(np.trace(block)), 0.0))
        if norm > 1e-3 * scale and norm > 0:
            return vec / norm
        return np.linalg.eigh(block)[1][:, -1]

    grad_d_a = np.concatenate([unit_or_principal(offset, cov[:2, :2]), [0.0, 0.0]])
    grad_sin = np.concatenate([[0.0, 0.0], unit_or_principal(tilt, cov[2:, 2:])])  # |tilt| = sin θ
    return grad_d_a, grad_sin, grad_d_a + lever_mm * grad_sin


def scalar_sigmas(
    cov: np.ndarray, offset: np.ndarray, tilt: np.ndarray, lever_mm: float, theta: float
) -> tuple[float, float, float]:
    """First-order standard errors of (d_a mm, θ rad, d_b mm) from the (4, 4) covariance
    (:func:`scalar_gradients`)."""
    grad_d_a, grad_sin, grad_d_b = scalar_gradients(cov, offset, tilt, lever_mm)
    var = lambda g: max(float(g @ cov @ g), 0.0)
    sigma_theta = math.sqrt(var(grad_sin)) / max(math.cos(theta), 1e-12)
    return math.sqrt(var(grad_d_a)), sigma_theta, math.sqrt(var(grad_d_b))


#: Relative slack of a pose's ``sigma`` against its covariance's: both at 4 significant digits, they agree
#: to about 1e-3 unless one was edited.
SIGMA_AGREEMENT = 0.02


def sigma_disagreement(
    pose: dict, offset, tilt, covariance, length_slack_mm: float, relative: float = SIGMA_AGREEMENT
) -> tuple[str, str] | None:
    """The first of a pose's stated σ (d_a, θ, d_b) that is not what its covariance propagates to.

    Parameters
    ----------
    pose : dict
        ``theta_deg``, ``lever_mm`` and ``sigma_d_a_mm``, ``sigma_theta_deg``, ``sigma_d_b_mm`` (mm, deg).
    offset, tilt : (2,) float
        The offset (mm) and tilt vectors; ``covariance`` (4, 4) of both (mm², unitless).
    length_slack_mm : float
        Absolute slack of a length σ (the file's rounding); θ's is 1e-6°.
    relative : float
        Relative slack of each σ.

    Returns
    -------
    (field, problem) or None
        The pose.json field (``"sigma.d_a_mm"``, ``"sigma.theta_deg"``, ``"sigma.d_b_mm"``) and what is
        wrong with it, in words. σ(d_a), σ(d_b) are linearised along the
        offset and the tilt, as :func:`relative_pose` writes them; near a zero vector the principal
        direction is accepted too (the file's rounding may move the vector across that switch).
    """
    offset, tilt = np.asarray(offset, float), np.asarray(tilt, float)
    covariance = np.asarray(covariance, float)
    theta = math.radians(pose["theta_deg"])
    expected = [scalar_sigmas(covariance, offset, tilt, pose["lever_mm"], theta)]
    # scalar_sigmas switches to the principal direction below 1e-3 of the vector's σ.
    switched = [
        np.zeros(2) if float(np.linalg.norm(v)) <= 2e-3 * math.sqrt(max(float(np.trace(b)), 0.0)) + r else v
        for v, b, r in ((offset, covariance[:2, :2], length_slack_mm), (tilt, covariance[2:, 2:], 1e-9))
    ]
    expected.append(scalar_sigmas(covariance, *switched, pose["lever_mm"], theta))
    slack = {"d_a_mm": length_slack_mm, "theta_deg": 1e-6, "d_b_mm": length_slack_mm}
    for index, name in enumerate(("d_a_mm", "theta_deg", "d_b_mm")):
        stated = pose[f"sigma_{name}"]
        values = [math.degrees(e[index]) if name == "theta_deg" else e[index] for e in expected]
        if all(abs(stated - value) > relative * value + slack[name] for value in values):
            return f"sigma.{name}", f"{stated:g} disagrees with its covariance's {values[0]:.4g}"
    return None
