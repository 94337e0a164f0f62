"""What a cylinder fit returns (:class:`CylinderFit`, its coaxial :class:`Step` s) and the one builder of it.

Both associations (the robust pipeline of :mod:`metrology.fitting.fit`, the plain least squares of
:mod:`metrology.fitting.least_squares`) end in :func:`build_fit`, so a fit's figures (RMS, arc, axial range,
σ) are derived from a solution one way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.coaxial import CoaxialSolution
from metrology.fitting.form import FormField
from metrology.fitting.form_terms import FormTerms
from metrology.fitting.geometry import (
    BRIDGED_GAP_TO_RADIUS,
    Cylinder,
    SigmaParts,
    angles_around_axis,
    angular_coverage_deg,
    dense_axial_run,
)
from metrology.foundation.files import InputError


@dataclass(frozen=True)
class Step:
    """One coaxial cylindrical section of a stepped part (shared axis, own radius).

    Attributes
    ----------
    radius_mm : float, mm
    axial_range_mm : (2,) float, mm
        Ends of the dense run of its inliers, from ``cylinder.point`` along ``cylinder.direction``.
    inliers : int
    rms_residual_mm : float, mm
    sigma_radius_mm : float, mm
        Standard error of its radius.
    """

    radius_mm: float
    axial_range_mm: np.ndarray
    inliers: int
    rms_residual_mm: float
    sigma_radius_mm: float


@dataclass(frozen=True, eq=False)
class CylinderFit:
    """The fitted cylinder of one scan, its inliers, quality figures and standard errors.

    Attributes
    ----------
    cylinder : Cylinder
        Axis point (at the axial middle of the inliers), unit direction, radius of the nominal step (mm).
    n_points : int
        Points of the cloud the fit was given.
    inlier_mask : (n_points,) bool
        Inliers of every step; False for dropped (non-finite) points.
    residuals : (m,) float, mm
        Signed residual of each inlier to its own step, in the order of ``inlier_mask``'s True entries.
    rms_residual_mm, form_error_mm : float, mm
        RMS and max − min of ``residuals``.
    arc_deg : float, degrees
        Angular coverage of the inliers around the axis (360 minus the largest gap).
    axial_range_mm : (2,) float, mm
        Ends of the dense, contiguous run of inliers along the axis, relative to ``cylinder.point``
        (:func:`metrology.fitting.geometry.dense_axial_run`: stray inliers on the cylinder's extension
        are left out).
    basis : (2, 3) float
        Two unit vectors ⟂ the axis, the frame of ``axis_covariance``.
    axis_covariance : (4, 4) float
        Covariance of (shift of the point along basis[0], basis[1] in mm; tilt of the direction toward
        basis[0], basis[1] in rad).
    sigma_angle_deg, sigma_position_mm, sigma_radius_mm : float
        sqrt of the mean of the two tilt variances (degrees), of the two shift variances (mm), and the
        radius standard error (mm).
    steps : tuple of Step
        Coaxial sections fitted jointly, the nominal one first.
    source, sha256 : str
        Where the points came from.
    convex : bool or None
        True for a convex spigot, False for a concave bore, None when the normals could not tell (or
        were not oriented: no file normals and no viewpoint).
    noise_sigma_mm : float, mm
        The cloud's own noise, measured on local neighbourhoods (not on the fit): what the residual RMS
        is judged against.
    inlier_axial_mm : (m,) float, mm
        Axial coordinate of each inlier from ``cylinder.point``, in the order of ``residuals``.
    warnings : tuple of str
        The quality gate's reasons why the fit is weaker than its standard errors suggest
        (:func:`metrology.fitting.quality.assess_fit`).
    method : {"robust", "ls"}
        The association (SPEC §3): the robust pipeline, or the plain least squares of every finite point
        (:func:`metrology.fitting.least_squares.fit_least_squares`).
    cylindricity_mm : float, mm
        Minimum-zone cylindricity of the nominal step's filtered surface
        (:mod:`metrology.fitting.cylindricity`).
    form : metrology.fitting.form.FormTerms or None
        The dominant terms of the nominal step's form (taper, barrel, harmonic amplitudes).
    deformed_rms_mm : float, mm
        RMS of the nominal step's residuals about its form field: the noise the form leaves.
    form_fitted_jointly : bool
        Whether the form's terms were significant and fitted jointly with the axis (their confounding
        with the axis, on a partial arc, is then in the covariance).
    form_prior_mm : float, mm
        The form a part may carry unseen that the covariance allows for
        (:mod:`metrology.fitting.unseen_form`).
    covariance_parts : dict of str to (4 + K, 4 + K) float, or None
        The covariance split by what it comes from, summing to it: ``"points"`` (the fit's statistical
        share, of the points' noise and correlated residuals) and ``"unseen_form"`` (the form prior's share:
        what the view could not bound). Parameters as ``axis_covariance``, then each step's radius.
    unseen_form_sigma : metrology.fitting.geometry.SigmaParts or None
        The share of the standard errors that allowance accounts for (already in ``axis_covariance`` and
        the σ above: these are not added again).
    form_field : metrology.fitting.form.FormField or None
        The nominal step's form field itself (coefficients, their covariance, where it was seen, the frame
        it was fitted in), so that a planner can rebuild the surface (pose.json ``form.field``).
    """

    cylinder: Cylinder
    n_points: int
    inlier_mask: np.ndarray
    residuals: np.ndarray
    rms_residual_mm: float
    form_error_mm: float
    arc_deg: float
    axial_range_mm: np.ndarray
    basis: np.ndarray
    axis_covariance: np.ndarray
    sigma_angle_deg: float
    sigma_position_mm: float
    sigma_radius_mm: float
    steps: tuple
    source: str
    sha256: str
    convex: bool | None
    noise_sigma_mm: float = float("nan")
    inlier_axial_mm: np.ndarray | None = None
    warnings: tuple = ()
    method: str = "robust"
    cylindricity_mm: float = float("nan")
    form: FormTerms | None = None
    deformed_rms_mm: float = float("nan")
    form_fitted_jointly: bool = False
    form_prior_mm: float = 0.0
    unseen_form_sigma: SigmaParts | None = None
    covariance_parts: dict | None = None
    form_field: FormField | None = None

    @property
    def n_inliers(self) -> int:
        """Number of inliers, m."""
        return int(np.count_nonzero(self.inlier_mask))


def build_fit(
    solution: CoaxialSolution,
    inlier_points,
    step_of,
    *,
    centre,
    inlier_mask,
    unseen,
    source: str,
    sha256: str,
    convex: bool | None,
    noise_sigma_mm: float | None,
    form_prior_mm: float,
    method: str,
    dense_run: bool,
    **form,
) -> CylinderFit:
    """The :class:`CylinderFit` of a coaxial least-squares ``solution`` on centred points.

    Parameters
    ----------
    solution : CoaxialSolution
        The fit, on points less ``centre``; its residuals follow ``inlier_mask``'s True entries.
    inlier_points : (m, 3) float, mm
        The inliers, less ``centre``.
    step_of : (m,) int
        Step of each inlier.
    centre : (3,) float, mm
        What the points were centred on (added back to the axis point).
    inlier_mask : (n_points,) bool
        The inliers among the cloud's points.
    unseen : (4 + K, 4 + K) float
        The unseen-form allowance (:func:`metrology.fitting.unseen_form.unseen_form_covariance`), added to
        the solution's covariance.
    noise_sigma_mm : float or None, mm
        The cloud's own noise; None: the residual RMS (the least squares measures none of its own).
    dense_run : bool
        Axial ranges from the dense run of each step's inliers (strays on the extension left out), else
        the inliers' own extent (the least squares: every point belongs to the association).
    **form
        The form's figures of :class:`CylinderFit` (``cylindricity_mm``, ``form``, ``deformed_rms_mm``,
        ``form_fitted_jointly``, ``form_field``), where the association measured them.
    """
    cylinder = solution.cylinder(0)
    residuals, axial = solution.residuals, solution.axial
    covariance = solution.covariance + unseen
    sigma = SigmaParts.of(covariance)
    bridge_mm = BRIDGED_GAP_TO_RADIUS * float(solution.radii[0])

    def axial_range(values) -> np.ndarray:
        if dense_run:
            return np.array(dense_axial_run(values, bridge_gap_mm=bridge_mm)[:2])
        return np.array([values.min(), values.max()])

    whole_range = axial_range(axial)
    # One step holds every inlier: its range is the whole's (the same values, one pass fewer).
    step_range = (lambda values: whole_range.copy()) if solution.radii.size == 1 else axial_range
    steps = _steps(solution, step_of, covariance, step_range)
    rms = float(math.sqrt(np.mean(residuals**2)))
    return CylinderFit(
        cylinder=Cylinder(cylinder.point + centre, cylinder.direction, cylinder.radius),
        n_points=int(inlier_mask.size),
        inlier_mask=inlier_mask,
        residuals=residuals,
        rms_residual_mm=rms,
        form_error_mm=float(residuals.max() - residuals.min()),
        arc_deg=angular_coverage_deg(angles_around_axis(inlier_points, cylinder)),
        axial_range_mm=whole_range,
        basis=solution.basis,
        axis_covariance=covariance[:4, :4].copy(),
        sigma_angle_deg=sigma.angle_deg,
        sigma_position_mm=sigma.position_mm,
        sigma_radius_mm=sigma.radius_mm,
        steps=steps,
        source=source,
        sha256=sha256,
        convex=convex,
        noise_sigma_mm=rms if noise_sigma_mm is None else float(noise_sigma_mm),
        inlier_axial_mm=axial,
        method=method,
        form_prior_mm=float(form_prior_mm),
        unseen_form_sigma=SigmaParts.of(unseen),
        covariance_parts={
            "points": np.array(solution.covariance, dtype=np.float64),
            "unseen_form": unseen.copy(),
        },
        **form,
    )


def _steps(solution: CoaxialSolution, step_of, covariance, axial_range) -> tuple:
    """Each coaxial step's :class:`Step` (radius, axial range by ``axial_range(axial values)``, inliers,
    RMS residual and σ of its radius from ``covariance``)."""
    steps = []
    for k in range(solution.radii.size):
        on_step = step_of == k
        steps.append(
            Step(
                radius_mm=float(solution.radii[k]),
                axial_range_mm=axial_range(solution.axial[on_step]),
                inliers=int(np.count_nonzero(on_step)),
                rms_residual_mm=float(math.sqrt(np.mean(solution.residuals[on_step] ** 2))),
                sigma_radius_mm=float(math.sqrt(covariance[4 + k, 4 + k])),
            )
        )
    return tuple(steps)


class RefusedFitError(InputError):
    """A fit the quality gate refused: an :class:`InputError` (exit 3, one line) that also carries the fit
    and the second surfaces found (``others``, Cylinders in the cloud's frame), for a figure of what was
    refused (the REFUSED record's)."""

    def __init__(self, message: str, fit, others=()) -> None:
        super().__init__(message)
        self.fit = fit
        self.others = tuple(others)
