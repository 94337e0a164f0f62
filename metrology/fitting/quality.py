"""The quality gate: is a fitted cylinder a credible measurement, and how weak is it? (SPEC §3)

A least-squares fit always returns numbers; on a cloud that holds no cylinder of the asked radius, a
cone, a sphere or a sparse cloud that RANSAC misread, they are confidently wrong. Each check below
compares the fit with evidence the fit itself did not produce (the cloud's own noise, the radius window,
the inliers' spread along and around the axis) and either refuses the fit (:class:`FitQuality` with
``refusals``: exit 3 with the reason) or keeps it with ``warnings`` (pose.json ``quality.warnings``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.form import FORM_LIMIT_TO_RADIUS
from metrology.fitting.radius_profile import RadiusStep, fit_radius_profile, fit_radius_step
from metrology.fitting.result import CylinderFit
from metrology.fitting.slices import SliceJump, slice_jump

#: Residual RMS over the cloud's own (local, neighbourhood) noise beyond which the points do not lie on
#: the fitted cylinder. Real sensors' noise is spatially correlated, so a true cylinder's RMS exceeds the
#: local noise: PCL's stereo mug fits at 4.9× (docs/metrology.md, real-data table), while cylinders
#: "found" through the clutter of a Kinect table scene sit at 5.8–6.8×.
RMS_TO_NOISE_REFUSE = 5.5
RMS_TO_NOISE_WARN = 2.5
#: Residual RMS over the radius beyond which no part is round enough to be called a cylinder.
RMS_TO_RADIUS_REFUSE = 0.05
#: The gate's noise floor, as a share of the radius: the data's resolution, below which no noise is
#: measured (a CAD mesh of 720 sections about a 40 mm radius is faceted by 0.38 µm, RMS 0.11 µm; its
#: neighbourhoods are flat facets, whose measured noise is zero).
NOISE_FLOOR_TO_RADIUS = 2.5e-6
#: A form (cylindricity of the filtered surface, or a radius change along the axis) beyond this share of
#: the radius (0.2 mm at 40 mm, the device's clearance) is no cylinder's form error: a cone, a sphere,
#: clutter. Within it, taper, barrel, ovality and lobing are measured and reported (SPEC §3).
FORM_TO_RADIUS_REFUSE = FORM_LIMIT_TO_RADIUS
MIN_CREDIBLE_INLIERS = 100  # fewer inliers cannot pin 5 parameters against clutter
WEAK_INLIERS = 500
MIN_CREDIBLE_ARC_DEG = 60.0
WEAK_ARC_DEG = 120.0
#: Told the part's nominal radius, a fit is held to its radius window (and σ allows for the form a narrow
#: arc cannot see: metrology.fitting.unseen_form), so sparser and narrower views are measured, their σ
#: saying how little they pin down (bench/narrow_arcs.py: 30° of a 400 mm radius, 60-point clouds).
MIN_CREDIBLE_INLIERS_TOLD_RADIUS = 30
#: A warning says so when the allowance for unseen form is more than this many times the points' own σ.
UNSEEN_FORM_DOMINATES = 2.0
MIN_CREDIBLE_ARC_DEG_TOLD_RADIUS = 20.0
MIN_LENGTH_TO_RADIUS = 0.1  # a band shorter than this is a ring: its axis direction is not measured
WEAK_LENGTH_TO_RADIUS = 0.3
#: An empty stretch along the axis wider than this many radii between two runs of inliers, each holding
#: at least ``_SPLIT_RUN_SHARE`` of them, is two objects on one axis, not one part: an O-ring groove or a
#: shoulder is a few mm; a 1 mm-quantised Kinect frame's can and the clutter beyond it lie 72 mm apart.
AXIAL_GAP_TO_RADIUS_REFUSE = 1.0
_SPLIT_RUN_SHARE = 0.1
#: A surface of revolution whose radius changes along the axis (``r0 + k·t + q·t²``: a cone, a sphere,
#: a barrel) fitted to the points near the cylinder that lowers the RMS by this factor, with a radius
#: change of this many noise σ across its length, means the surface is not a cylinder. Measured
#: (docs/metrology.md): cones of 0.3°–3° half-angle and a sphere at 20 µm noise give factors of 3 and
#: more; PCL's stereo mug 1.0, the real tube scan 1.3 (kept, with a warning), our synthetic device 1.0–1.1.
PROFILE_RMS_FACTOR_REFUSE = 2.0
PROFILE_RMS_FACTOR_WARN = 1.2
PROFILE_CHANGE_TO_NOISE = 5.0
#: The profile is fitted only when the trimmed fit's RMS exceeds the noise by this factor (or its
#: residuals trend): cones of 0.3°–3° and the sphere reach 3.1–5.6× (their trimmed residuals carry the
#: taper), a clean cylinder about 1×.
PROFILE_SCREEN_RMS_TO_NOISE = 1.5
#: Two coaxial surfaces: a two-level step along the axis (best split) whose RMS is below the smooth
#: quadratic's by this factor, with a height of ``PROFILE_CHANGE_TO_NOISE`` σ, is no taper or barrel of one
#: part but a second surface at another radius ahead of the first (the bore seen ahead of the spigot).
#: Measured (docs/metrology.md, "Two coaxial surfaces"): such scenes give 2.3–10; tapers, barrels, cones,
#: the sphere, the real tube and Kinect frames 0.01–1.7.
STEP_RMS_FACTOR_REFUSE = 1.8
#: ... provided the two levels are flat: a shared slope changing the radius by more than this share of the
#: step across the band is a cone (its ends cut by the band), not two cylinders.
STEP_LINEAR_SHARE = 0.5
#: A step that fits this many times better than the quadratic is two surfaces whatever the slope beside it:
#: on a partial arc, a fit bridging two surfaces tilts its axis, which reads as a slope (measured: factor 14
#: on a 200° band of two surfaces 0.2 mm apart; cones leaving the band 0.7–2.1, `bench/radius_step.py`).
STEP_UNMISTAKABLE_FACTOR = 5.0
#: ... and each level a surface: at least this share of its side's band points within 3 σ of it (the
#: scenes' 0.66–0.88; strays filling the band beyond a bore's end put a few per cent there).
STEP_SURFACE_SHARE = 0.5
_PROFILE_BAND_TO_RADIUS = (
    0.02  # the cone is fitted to points within 2 % of the radius (or 10 σ) of the cylinder
)
_PROFILE_POINTS = 5_000  # an evenly strided share of the band beyond this many: a ratio of RMS needs no more
#: A jump of the slices' circles (metrology.fitting.slices) that explains them this many times better than
#: their smooth change is a second surface. Measured (docs/metrology.md, "A second surface off the axis"):
#: such scenes 15–45, ideal and formed bands below 2.
SLICE_JUMP_FACTOR = 5.0
#: ... run where the fit shows form beyond this share of the noise σ (its filtered-surface zone): a second
#: surface the fit bridged is form to it (bench/second_surface.py's scenes that jump: 19 µm and more at
#: 20 µm noise), an ideal band of 10k points leaves 2–6 µm.
SLICE_SCREEN_TO_NOISE = 0.5
_STEP_POINTS = 20_000  # the step test's bins' medians are as sharp as their points are many
#: A quadratic trend of the residuals along the axis (a barrel, a bent part) of this many noise σ,
#: significant at this many standard errors, is reported as a warning.
TREND_TO_NOISE_WARN = 2.0
TREND_SIGNIFICANCE = 6.0
TREND_FLOOR_TO_RADIUS = 1e-4  # form errors below 1e-4 of the radius (4 µm at r 40) are no trend


@dataclass(frozen=True)
class FitQuality:
    """The gate's verdict on one fit.

    Attributes
    ----------
    credible : bool
        No refusal.
    refusals : tuple of str
        Why the fit is not a credible cylinder (each a short clause).
    warnings : tuple of str
        Why it is weaker than its standard errors alone suggest.
    trend_mm : float, mm
        Largest change of the residuals' fitted (quadratic) axial trend across the inliers.
    second_surfaces : tuple of Cylinder
        The coaxial surfaces a refused fit spans (each step of a two-surface refusal), for a figure.
    """

    credible: bool
    refusals: tuple[str, ...]
    warnings: tuple[str, ...]
    trend_mm: float
    second_surfaces: tuple = ()


def assess_fit(
    fit: CylinderFit,
    points=None,
    *,
    nominal_radius_mm: float | None = None,
    radius_tolerance_mm: float | None = None,
) -> FitQuality:
    """Judge ``fit`` against the cloud's noise, its radius window and the shape of its inliers.

    Parameters
    ----------
    fit : CylinderFit
    points : (n, 3) float or None, mm
        The cloud the fit saw (the frame of ``fit.cylinder``), for the cone test; None skips it. Its points
        within :func:`read_band_mm` of ``fit.cylinder`` alone (in their order) are judged the same, where
        the fit states each inlier's ``inlier_axial_mm``.
    nominal_radius_mm, radius_tolerance_mm : float or None, mm
        The radius window the fit was asked for; a fit that drifted out of it is refused.

    Returns
    -------
    FitQuality
    """
    refusals: list[str] = []
    warnings: list[str] = []
    radius = float(fit.cylinder.radius)
    rms = float(fit.steps[0].rms_residual_mm) if fit.steps else float(fit.rms_residual_mm)
    noise = float(fit.noise_sigma_mm)
    if math.isfinite(noise):
        noise = max(noise, NOISE_FLOOR_TO_RADIUS * radius)
    form_limit = FORM_TO_RADIUS_REFUSE * radius
    if radius_tolerance_mm is not None:
        form_limit = min(form_limit, radius_tolerance_mm)
    # A part's form (a smooth field within the form limit) is measured, not held against the fit: the
    # residuals are judged about it. A "form" beyond the limit is no part's: the plain residuals count.
    deformed = float(fit.deformed_rms_mm)
    if math.isfinite(deformed) and float(fit.cylindricity_mm) <= form_limit:
        rms = min(rms, deformed)
    _residual_clauses(rms, noise, radius, refusals, warnings)
    _support_clauses(fit, nominal_radius_mm is not None, refusals, warnings)
    _window_clause(radius, nominal_radius_mm, radius_tolerance_mm, refusals)
    if points is not None:
        _axial_gap_clause(fit, points, refusals)
    sigma = noise if math.isfinite(noise) and noise > 0 else rms
    trend, significance = _axial_trend(fit)
    trending = significance > TREND_SIGNIFICANCE and trend > max(
        TREND_FLOOR_TO_RADIUS * radius, TREND_TO_NOISE_WARN * sigma
    )
    if trending:
        warnings.append(f"the residuals trend by {_um(trend)} along the axis (taper or barrel form)")
    surfaces = _shape_clauses(fit, points, sigma, rms, trending, form_limit, refusals, warnings)
    return FitQuality(
        credible=not refusals,
        refusals=tuple(refusals),
        warnings=tuple(warnings),
        trend_mm=trend,
        second_surfaces=surfaces,
    )


def _residual_clauses(rms: float, noise: float, radius: float, refusals: list, warnings: list) -> None:
    """The residual RMS against the cloud's own noise and against the radius."""
    if math.isfinite(noise) and noise > 0:
        ratio = rms / noise
        clause = f"residual RMS {_um(rms)} is {ratio:.1f}× the scan's own noise {_um(noise)}"
        if ratio > RMS_TO_NOISE_REFUSE:
            refusals.append(clause + ": the points do not lie on one cylinder")
        elif ratio > RMS_TO_NOISE_WARN:
            warnings.append(clause)
    if rms > RMS_TO_RADIUS_REFUSE * radius:
        refusals.append(
            f"residual RMS {_um(rms)} is {100 * rms / radius:.1f} % of the radius {radius:.1f} mm"
        )


def _support_clauses(fit: CylinderFit, told: bool, refusals: list, warnings: list) -> None:
    """The inliers, the visible arc, the unseen form's share of σ and the axial length (``told``: a
    nominal radius was given)."""
    radius = float(fit.cylinder.radius)
    fewest = MIN_CREDIBLE_INLIERS_TOLD_RADIUS if told else MIN_CREDIBLE_INLIERS
    narrowest = MIN_CREDIBLE_ARC_DEG_TOLD_RADIUS if told else MIN_CREDIBLE_ARC_DEG
    untold = "" if told else f" without a nominal radius; {MIN_CREDIBLE_INLIERS_TOLD_RADIUS} with one"
    if fit.n_inliers < fewest:
        refusals.append(f"only {fit.n_inliers} inliers (at least {fewest} are needed{untold})")
    elif fit.n_inliers < WEAK_INLIERS:
        warnings.append(f"only {fit.n_inliers} inliers")
    if fit.arc_deg < narrowest:
        untold = (
            "" if told else f" without a nominal radius; {MIN_CREDIBLE_ARC_DEG_TOLD_RADIUS:.0f}° with one"
        )
        refusals.append(f"visible arc {fit.arc_deg:.0f}° (at least {narrowest:.0f}° are needed{untold})")
    elif fit.arc_deg < WEAK_ARC_DEG:
        warnings.append(f"visible arc only {fit.arc_deg:.0f}°")
    unseen = fit.unseen_form_sigma
    if unseen is not None and unseen.position_mm > UNSEEN_FORM_DOMINATES * math.sqrt(
        max(fit.sigma_position_mm**2 - unseen.position_mm**2, 0.0)
    ):
        warnings.append(
            f"σ is mostly form the {fit.arc_deg:.0f}° arc cannot tell from an offset "
            f"(form_prior_mm {fit.form_prior_mm:g}): axis position ± {_um(fit.sigma_position_mm)}; "
            "a wider view would pin it"
        )
    length = float(fit.axial_range_mm[1] - fit.axial_range_mm[0])
    if length < MIN_LENGTH_TO_RADIUS * radius:
        refusals.append(
            f"inliers span only {length:.2f} mm along the axis (radius {radius:.1f} mm): "
            "a ring, whose axis direction is not measured"
        )
    elif length < WEAK_LENGTH_TO_RADIUS * radius:
        warnings.append(f"inliers span only {length:.1f} mm along the axis")


def _axial_gap_clause(fit: CylinderFit, points, refusals: list) -> None:
    """Two runs of inliers far apart along the axis: two objects that share a line, not one part."""
    axial = fit.inlier_axial_mm  # the fit's own (from ``cylinder.point``), else taken from the points
    if axial is None or len(axial) != fit.n_inliers:
        rows = np.flatnonzero(np.asarray(fit.inlier_mask, dtype=bool))
        inliers = np.asarray(points, dtype=np.float64).take(rows, axis=0)
        axial = (inliers - fit.cylinder.point) @ fit.cylinder.direction
    if len(axial) < 2:
        return
    axial = np.sort(np.asarray(axial, dtype=np.float64))
    gaps = np.diff(axial)
    widest = int(np.argmax(gaps))
    radius = float(fit.cylinder.radius)
    smaller_run = min(widest + 1, len(axial) - widest - 1)
    if gaps[widest] > AXIAL_GAP_TO_RADIUS_REFUSE * radius and smaller_run >= _SPLIT_RUN_SHARE * len(axial):
        refusals.append(
            f"the inliers lie in two runs {gaps[widest]:.1f} mm apart along the axis (wider than the radius "
            f"{radius:.1f} mm): two objects on one line, not one part; crop the scan to the part"
        )


def _window_clause(radius: float, nominal_radius_mm, radius_tolerance_mm, refusals: list) -> None:
    """A radius that drifted out of its window."""
    if nominal_radius_mm is not None and radius_tolerance_mm is not None:
        if abs(radius - nominal_radius_mm) > radius_tolerance_mm:
            refusals.append(
                f"radius {radius:.3f} mm drifted out of its window {nominal_radius_mm:g} ± "
                f"{radius_tolerance_mm:g} mm (a wider --radius-tolerance-mm, or the part's own nominal "
                "radius — --inner-radius-mm / --outer-radius-mm, --radius-mm for one cylinder, or the "
                "profile's — would change that)"
            )


def _shape_clauses(
    fit: CylinderFit, points, sigma, rms, trending, form_limit, refusals: list, warnings: list
):
    """A second surface (a step, a jump along the axis), a cone or a sphere, where the points are given;
    the coaxial surfaces a two-surface refusal spans (each step's cylinder), else ()."""
    # A second coaxial surface beside the fitted one leaves no mark on a fit that kept only one of them
    # (the other lies beyond its inlier band): the step test looks at the band around it every time.
    band = None if points is None else step_band(np.asarray(points, dtype=np.float64), fit)
    step = None if band is None else two_surface_step(band, fit, sigma)
    surfaces = ()
    if step is not None:
        refusals.append(two_surfaces_clause(step))
        surfaces = tuple(dataclasses.replace(fit.cylinder, radius=float(r)) for r in step.radii_mm)
    elif (
        band is not None and _shows_form(fit, sigma) and (jump := surface_jump(band, fit, sigma)) is not None
    ):
        refusals.append(
            f"the cloud holds more than one part: the surface jumps at axial {jump.split_mm:.1f} mm "
            f"(radius {1000 * jump.radius_jump_mm:+.0f} µm, centre {_um(jump.centre_jump_mm)} off), "
            "two surfaces along the axis, not one cylinder: crop the scan to one part"
        )
    # A cone or sphere leaves its mark on the trimmed fit: residuals well above the noise, or a trend.
    # A fit with neither needs no second model (a clean part costs no extra pass).
    if step is None and points is not None and (trending or rms > PROFILE_SCREEN_RMS_TO_NOISE * sigma):
        profile = _profile_test(np.asarray(points, dtype=np.float64), fit, sigma)
        if profile is not None:
            clause = (
                f"a radius changing along the axis by {_um(profile.change_mm)} ("
                + (
                    "a cone"
                    if abs(profile.curvature * profile.length_mm**2) < 0.25 * profile.change_mm
                    else "a sphere or barrel"
                )
                + f") fits {profile.cylinder_rms_mm / profile.rms_mm:.1f}× better than the cylinder"
            )
            factor = profile.cylinder_rms_mm / profile.rms_mm
            # A change within the form limit is the part's taper or barrel: measured (the form terms),
            # not refused.
            if factor > PROFILE_RMS_FACTOR_REFUSE and profile.change_mm > form_limit:
                refusals.append(clause + ": not a cylinder")
            elif factor > PROFILE_RMS_FACTOR_WARN and profile.change_mm > form_limit:
                warnings.append(clause)
    return surfaces


def two_surfaces_clause(step: RadiusStep) -> str:
    """The refusal of a fit that spans two coaxial surfaces (a clause of the gate's message)."""
    (low_a, high_a), (low_b, high_b) = step.runs_mm
    return (
        f"the cloud holds more than one part: two coaxial surfaces, r {step.radii_mm[0]:.3f} mm over axial "
        f"{low_a:.1f}…{high_a:.1f} mm and r {step.radii_mm[1]:.3f} mm over {low_b:.1f}…{high_b:.1f} mm "
        f"(a step of {_um(step.height_mm)} that fits {step.factor:.1f}× better than a "
        "taper or barrel): crop the scan to one part"
    )


def read_band_mm(radius_mm: float, noise_mm: float) -> float | None:
    """Half-width (mm) of the widest band about a fit's cylinder (of ``radius_mm``) whose points
    :func:`assess_fit` reads, for a fit whose ``noise_sigma_mm`` is ``noise_mm``: its profile test's band.
    None where that noise is not a positive number (the gate's σ is then the residual RMS, which only the
    fit tells)."""
    if not (math.isfinite(noise_mm) and noise_mm > 0):
        return None
    sigma_mm = max(float(noise_mm), NOISE_FLOOR_TO_RADIUS * radius_mm)
    return max(_PROFILE_BAND_TO_RADIUS * radius_mm, 10.0 * sigma_mm)


def _profile_band(points: np.ndarray, fit, sigma_mm: float, max_points: int = _PROFILE_POINTS) -> np.ndarray:
    """Indices of the points near the fitted cylinder (a cone's or a second surface's ends included),
    evenly strided down to ``max_points``; ``sigma_mm`` 0 gives the band without its noise widening."""
    cylinder = fit.cylinder
    band = np.flatnonzero(
        np.abs(cylinder.radial_residuals(points))
        < max(_PROFILE_BAND_TO_RADIUS * cylinder.radius, 10.0 * sigma_mm)
    )
    if band.size > max_points:
        band = band[:: band.size // max_points]
    return band


def step_band(points: np.ndarray, fit) -> np.ndarray:
    """The points (k, 3) mm of the band around ``fit`` that the step and slice tests judge.

    points : (n, 3) float, mm (the frame of ``fit.cylinder``). Not widened with the noise: a noisy scan's
    10 σ would reach the part's own coaxial steps.
    """
    return points.take(_profile_band(points, fit, 0.0, _STEP_POINTS), axis=0)


def radius_step(band: np.ndarray, fit) -> RadiusStep | None:
    """The two-level step model of the radius along ``fit``'s axis on ``band`` (:func:`step_band`), or None
    with too few points."""
    return fit_radius_step(band, fit.cylinder) if band.shape[0] >= 50 else None


def _shows_form(fit, sigma_mm: float) -> bool:
    """Whether the fit carries form a bridged second surface would leave (a filtered-surface zone beyond
    ``SLICE_SCREEN_TO_NOISE`` noise σ, or form fitted jointly): the slice test is run only then."""
    cylindricity = float(fit.cylindricity_mm)
    return (
        not math.isfinite(cylindricity)
        or cylindricity > SLICE_SCREEN_TO_NOISE * sigma_mm
        or bool(fit.form_fitted_jointly)
    )


def surface_jump(band: np.ndarray, fit, sigma_mm: float) -> SliceJump | None:
    """The slices' circles' jump along ``fit``'s axis (:func:`metrology.fitting.slices.slice_jump`) where it
    is a second surface: a jump of ``PROFILE_CHANGE_TO_NOISE`` σ or more in radius or centre that explains
    the slices ``SLICE_JUMP_FACTOR``× better than their smooth change, each side at least
    ``MIN_LENGTH_TO_RADIUS`` radii long (a shorter one is a ring: a chamfer, a bore's mouth, a face's
    edge); else None. ``band``: :func:`step_band`."""
    # Along the part's own dense run of inliers: strays on the cylinder's extension beyond its end, a face
    # or a shoulder there are no surface of their own.
    axial = fit.cylinder.axial_coordinates(band)
    band = band[(axial >= fit.axial_range_mm[0]) & (axial <= fit.axial_range_mm[1])]
    jump = slice_jump(band, fit.cylinder)
    if jump is None or jump.size_mm < PROFILE_CHANGE_TO_NOISE * sigma_mm or jump.factor < SLICE_JUMP_FACTOR:
        return None
    radius_mm = float(fit.cylinder.radius)
    if jump.shorter_side_mm < MIN_LENGTH_TO_RADIUS * radius_mm:
        return None
    # Each side's length is its points' own (2 %–98 %), not its slices' ends: a few strays along the band
    # would stretch a shoulder's rim at the part's end into a side "radii long".
    axial = fit.cylinder.axial_coordinates(band)
    for low, high in jump.runs_mm:
        side = axial[(axial >= low) & (axial <= high)]
        if side.size < 2 or np.ptp(np.quantile(side, [0.02, 0.98])) < MIN_LENGTH_TO_RADIUS * radius_mm:
            return None
    return jump


def two_surface_step(band: np.ndarray, fit, sigma_mm: float) -> RadiusStep | None:
    """The :func:`radius_step` where it is two coaxial surfaces (a step of ``PROFILE_CHANGE_TO_NOISE`` σ or
    more, flat either side, fitting ``STEP_RMS_FACTOR_REFUSE``× better than a quadratic, each side at least
    ``MIN_LENGTH_TO_RADIUS`` radii long and ``STEP_SURFACE_SHARE`` on its level), else None. ``band``:
    :func:`step_band`."""
    step = radius_step(band, fit)
    if step is None or not math.isfinite(step.smooth_rms_mm):
        return None
    if step.height_mm < PROFILE_CHANGE_TO_NOISE * sigma_mm or step.factor < STEP_RMS_FACTOR_REFUSE:
        return None
    if step.linear_change_mm > STEP_LINEAR_SHARE * step.height_mm and step.factor < STEP_UNMISTAKABLE_FACTOR:
        return None  # mostly slope: a cone leaving the band, the gate's profile test judges it
    if min(high - low for low, high in step.runs_mm) < MIN_LENGTH_TO_RADIUS * float(fit.cylinder.radius):
        return None  # a ring (a chamfer, a bore's mouth), not a surface of its own
    if min(step.shares) < STEP_SURFACE_SHARE:
        return None  # one side is strays spread through the band (beyond the part's end), no surface
    return step


def _profile_test(points: np.ndarray, fit, sigma_mm: float):
    """The ProfileFit of the points near the cylinder, or None when its radius change is not real (below
    ``PROFILE_CHANGE_TO_NOISE`` σ, or under ``TREND_SIGNIFICANCE`` standard errors)."""
    cylinder = fit.cylinder
    band = _profile_band(points, fit, sigma_mm)
    if band.size < 50:
        return None
    profile = fit_radius_profile(
        points[band], cylinder, threshold_mm=3.0 * max(fit.rms_residual_mm, sigma_mm)
    )
    if not (
        math.isfinite(profile.rms_mm)
        and profile.rms_mm > 0
        and profile.change_mm > PROFILE_CHANGE_TO_NOISE * sigma_mm
        and profile.significance > TREND_SIGNIFICANCE
    ):
        return None
    return profile


def _axial_trend(fit) -> tuple[float, float]:
    """(largest change mm, significance in standard errors) of a quadratic in the axial position fitted
    to the nominal step's residuals.

    A cylinder's residuals have no systematic dependence on the axial position (an axis tilt shows as a
    pattern around the circumference, not as a change of radius), so a significant linear or quadratic
    trend is a radius that changes along the axis.
    """
    if fit.inlier_axial_mm is None or fit.residuals.size < 10:
        return 0.0, 0.0
    residuals = np.asarray(fit.residuals, dtype=np.float64)
    axial = np.asarray(fit.inlier_axial_mm, dtype=np.float64)
    low, high = float(axial.min()), float(axial.max())
    half = max(0.5 * (high - low), 1e-12)
    t = (axial - 0.5 * (low + high)) / half
    design = np.column_stack([np.ones_like(t), t, t * t - 1.0 / 3.0])
    normal = design.T @ design
    try:
        # 1, t and t² − 1/3 with t in [−1, 1]: the normal equations are well conditioned.
        coefficients, inverse = np.linalg.solve(normal, design.T @ residuals), np.linalg.inv(normal)
    except np.linalg.LinAlgError:  # inliers at one or two axial positions: the least-squares trend alone
        coefficients, inverse = np.linalg.lstsq(design, residuals, rcond=None)[0], None
    fitted = design[:, 1:] @ coefficients[1:]
    trend = float(fitted.max() - fitted.min())
    if inverse is None:
        return trend, 0.0
    spread = residuals - design @ coefficients
    variance = float(spread @ spread) / max(residuals.size - 3, 1)
    covariance = variance * inverse
    standard = np.sqrt(np.maximum(np.diag(covariance)[1:], 1e-300))
    significance = float(np.max(np.abs(coefficients[1:]) / standard))
    return trend, significance


def _um(length_mm: float) -> str:
    """A length for a message: µm below 1 mm, else mm."""
    return f"{1000 * length_mm:.1f} µm" if abs(length_mm) < 1.0 else f"{length_mm:.2f} mm"
