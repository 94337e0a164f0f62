"""A part's form error as a smooth field over its surface: harmonics around the axis, a profile along it.

A machined thin-walled cylinder is oval, lobed, tapered or barrelled by tens of µm. Its residuals to the
fitted cylinder are then not noise plus strays but a smooth field over the surface; trimming them at k·σ
would take the lobes' crests for strays. Here the residual ``e(θ, s)`` of each point (θ its angle around
the axis, ``s`` its axial position scaled to −1 … 1 over the points) is modelled as

    e ≈ c0 + c1 cos θ + c2 sin θ + s·(c3 cos θ + c4 sin θ)          (the cylinder's own linearised terms)
        + Σ_k (a_k cos kθ + b_k sin kθ),  k = 2 … 6                    (ovality, lobing)
        + t1·s + t2·(s² − ⟨s²⟩)                                       (taper, barrel)

fitted robustly (Tukey biweight, so strays, grooves and O-rings in the band carry no weight). What is far
from the field is stray and trimmed; the field itself is form: kept, reported, and filtered (the field
evaluated at the points is the "filtered surface" of the cylindricity). Plain numpy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from metrology.fitting.band_ends import beside_the_band, on_every_inlier, refit_on_core
from metrology.fitting.coaxial import (
    CoaxialSolution,
    apply_step,
    honest_covariance,
    linearise,
    surface_blocks,
)
from metrology.fitting.form_columns import (
    FORM_HARMONICS,
    N_CYLINDER_COLUMNS,
    JointColumns,
    SurfaceCoordinates,
    axial_scale,
    field_design,
)
from metrology.fitting.geometry import frame_coordinates
from metrology.fitting.noise import chi_square_quantile, robust_sigma

N_FORM_COLUMNS = 2 * len(FORM_HARMONICS) + 2
_TUKEY_C = 4.685  # biweight constant: 95 % efficiency on Gaussian residuals
FIELD_POINTS = 3_000  # the field is fitted on an evenly strided share of about this many points
_RIDGE = 1e-3  # on the unit-scaled normal equations (see _weighted_least_squares)
_TRIM_RIDGE = 1e-5  # the same for the trimming's field
_MIN_POINTS_PER_COLUMN = 10  # fewer points per coefficient: no field for that step (it stays zero)


@dataclass(frozen=True)
class FormField:
    """A fitted smooth field ``e(θ, s)`` (see the module docstring).

    Attributes
    ----------
    coefficients : (5 + N_FORM_COLUMNS,) float, mm
        Cylinder terms c0 … c4, then (a_k, b_k) for each of ``FORM_HARMONICS``, then t1, t2.
    axial_middle_mm, axial_half_span_mm : float, mm
        ``s = (axial − middle) / half_span``.
    mean_s_squared : float
        ``⟨s²⟩`` over the points the field was fitted on (centres the barrel column).
    sigma_mm : float, mm
        Robust σ of the residuals about the field (the noise once the form is removed).
    covered_sectors : (_SECTORS,) bool or None
        Angular sectors that held points of the fit. Elsewhere the field is not known (a partial arc's
        harmonics extrapolate wildly) and evaluates to zero: points there are judged on the cylinder
        alone. None: everywhere.
    covariance : (p, p) float or None, mm²
        Covariance of ``coefficients`` (the robust sandwich of the last re-weighted round, about the
        ridge's estimate; residuals taken as independent). None where not computed.
    frame : (3, 3) float or None
        Rows ``u``, ``v``, ``a`` in the scanner frame: the angle θ is measured from ``u`` toward ``v``
        and the axial position along ``a`` from the cylinder's axis point, as when the field was fitted
        (a later flip of the fit's direction does not change them). None where not recorded.
    """

    coefficients: np.ndarray
    axial_middle_mm: float
    axial_half_span_mm: float
    mean_s_squared: float
    sigma_mm: float
    covered_sectors: np.ndarray | None = None
    covariance: np.ndarray | None = None
    frame: np.ndarray | None = None

    def scaled_axial(self, axial) -> np.ndarray:
        """``s`` (m,), held at ±1 beyond the band (the profile is not extrapolated)."""
        return np.clip((np.asarray(axial) - self.axial_middle_mm) / self.axial_half_span_mm, -1.0, 1.0)

    def design(self, where: SurfaceCoordinates, *, cylinder_terms: bool = True) -> np.ndarray:
        """The field's columns (m, p) at ``where`` (without the cylinder terms: (m, N_FORM_COLUMNS))."""
        return field_design(
            where, self.scaled_axial(where.axial), self.mean_s_squared, cylinder_terms=cylinder_terms
        )

    def evaluate(self, where: SurfaceCoordinates, *, cylinder_terms: bool = True) -> np.ndarray:
        """The field (m,) mm at ``where``; ``cylinder_terms=False``: the form alone.

        By runs of ``_EVALUATED_ROWS`` points (the last one taking a short rest with it): the columns of a
        run, not of every point, are held at once. Each point's value is its row's product with the
        coefficients, summed as in one product over every point (the runs start at multiples of BLAS's
        row blocks, and none is a few rows long): the same bits.
        """
        coefficients = self.coefficients if cylinder_terms else self.coefficients[N_CYLINDER_COLUMNS:]
        values = np.empty(where.cos.shape[0])
        starts = list(range(0, values.size, _EVALUATED_ROWS))
        if len(starts) > 1 and values.size - starts[-1] < _EVALUATED_REST:
            starts.pop()
        for start, stop in zip(starts, [*starts[1:], values.size]):
            run = slice(start, stop)
            values[run] = self.design(where.take(run), cylinder_terms=cylinder_terms) @ coefficients
        if self.covered_sectors is not None and not self.covered_sectors.all():
            values[~self.covered_sectors[angular_sector(where)]] = 0.0
        return values


_SECTORS = 72  # 5° sectors: where a field is known
_EVALUATED_ROWS = 65_536  # a run of FormField.evaluate (a multiple of BLAS's row blocks: the same bits)
_EVALUATED_REST = 4_096  # a shorter last run joins the one before (a product of 2 or 3 rows sums otherwise)


def angular_sector(where: SurfaceCoordinates) -> np.ndarray:
    """The 5° sector (m,) int of each point's angle."""
    angle = np.arctan2(where.sin, where.cos) + np.pi
    return np.minimum((angle * (_SECTORS / (2 * np.pi))).astype(np.int64), _SECTORS - 1)


def fit_form_field(
    residuals,
    where: SurfaceCoordinates,
    *,
    initial_sigma_mm: float | None = None,
    rounds: int = 3,
    cylinder_terms: bool = True,
) -> FormField | None:
    """Robust (Tukey biweight IRLS) fit of the form field to ``residuals`` (m,) mm at ``where``.

    ``cylinder_terms=False`` holds the cylinder's own terms at zero: for the residuals of a converged
    cylinder, which carry none of them, so that on a partial arc the harmonics do not trade with them.

    Starts from least squares on the points within ``3·initial_sigma_mm`` of zero (all points when None),
    then re-weights at ``4.685·σ`` (σ from the MAD of the residuals about the field). Returns None when
    there are too few points for the field (fewer than 10 per coefficient).
    """
    residuals = np.asarray(residuals, dtype=np.float64)
    n_columns = N_CYLINDER_COLUMNS + N_FORM_COLUMNS
    if residuals.size < _MIN_POINTS_PER_COLUMN * n_columns:
        return None
    if residuals.size > 2 * FIELD_POINTS:
        chosen = np.arange(0, residuals.size, residuals.size // FIELD_POINTS)
        residuals, where = residuals[chosen], where.take(chosen)
    middle, half = axial_scale(where.axial)
    s = np.clip((where.axial - middle) / half, -1.0, 1.0)
    mean_s_squared = float(np.mean(s * s))
    design = field_design(where, s, mean_s_squared, cylinder_terms=cylinder_terms)
    weights = (
        np.ones_like(residuals)
        if initial_sigma_mm is None
        else (np.abs(residuals) < 3.0 * initial_sigma_mm).astype(np.float64)
    )
    coefficients = np.zeros(design.shape[1])
    sigma = float("nan")
    for _ in range(rounds):
        if np.count_nonzero(weights) < _MIN_POINTS_PER_COLUMN * n_columns:
            return None
        # The trimming's field (with the cylinder's terms) must follow the surface wherever it is seen:
        # no shrinkage there. The reported one is the smallest that does (see _weighted_least_squares).
        coefficients = _weighted_least_squares(
            design, residuals, weights, _TRIM_RIDGE if cylinder_terms else _RIDGE
        )
        about = residuals - design @ coefficients
        sigma = robust_sigma(about[weights > 0])
        if not sigma > 0:
            break
        u = about / (_TUKEY_C * sigma)
        weights = np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
    # A sector counts as seen when it holds a good share of a seen sector's typical weight (not a stray
    # or two that happened to lie near the field).
    sector_weights = np.bincount(angular_sector(where), weights=weights, minlength=_SECTORS)
    covered = sector_weights > 0.2 * np.median(sector_weights[sector_weights > 0])
    # The sectors beside a seen one too: an arc's end cuts its last sector anywhere (5° of extrapolation
    # is harmless; judging an end's crests on the cylinder alone would trim them).
    covered = covered | np.roll(covered, 1) | np.roll(covered, -1)
    covariance = _sandwich_covariance(design, residuals - design @ coefficients, weights, _RIDGE)
    if not cylinder_terms:
        coefficients = np.concatenate([np.zeros(N_CYLINDER_COLUMNS), coefficients])
        padded = np.zeros((coefficients.size, coefficients.size))
        padded[N_CYLINDER_COLUMNS:, N_CYLINDER_COLUMNS:] = covariance
        covariance = padded
    return FormField(
        coefficients=coefficients,
        axial_middle_mm=middle,
        axial_half_span_mm=half,
        mean_s_squared=mean_s_squared,
        sigma_mm=float(sigma),
        covered_sectors=covered,
        covariance=covariance,
    )


def _sandwich_covariance(design, about, weights, ridge: float) -> np.ndarray:
    """Covariance (p, p) of a weighted least-squares estimate: ``B⁻¹ (Σ w² r² d dᵀ) B⁻¹``, B the (ridged)
    normal matrix of :func:`_weighted_least_squares` and r the residuals about the fit (independent
    residuals assumed: the smooth part of the surface is in the field, what is left is the noise)."""
    weighted = design * weights[:, None]
    normal = np.einsum("ij,ik->jk", weighted, design)
    scale = np.sqrt(np.maximum(np.diag(normal), 1e-300))
    bread = np.linalg.inv(normal / np.outer(scale, scale) + ridge * np.eye(normal.shape[0]))
    meat = np.einsum("ij,ik->jk", weighted * (about * about)[:, None], weighted) / np.outer(scale, scale)
    covariance = (bread @ meat @ bread) / np.outer(scale, scale)
    return 0.5 * (covariance + covariance.T)


def _weighted_least_squares(design, values, weights, ridge: float = _RIDGE) -> np.ndarray:
    """argmin Σ w (v − D c)² by the normal equations, columns scaled to unit norm (D: (m, p), small p).

    A 17-column SVD (lstsq) costs a threaded LAPACK call that stalls on a busy machine; the scaled normal
    equations of a well-spread field are well conditioned. On a narrow arc the harmonics are nearly
    dependent and their split is not determined by the points; the small ridge ``_RIDGE`` then picks the
    smallest coefficients that give the field (a full band's coefficients move by about that share).
    """
    weighted = design * weights[:, None]
    normal = np.einsum("ij,ik->jk", weighted, design)  # not BLAS: a threaded call stalls on a busy machine
    scale = np.sqrt(np.maximum(np.diag(normal), 1e-300))
    normal = normal / np.outer(scale, scale) + ridge * np.eye(normal.shape[0])
    right = np.einsum("ij,i->j", weighted, values) / scale
    return np.linalg.solve(normal, right) / scale


#: A part declared ideal whose points show form beyond this level (a Wald test of the joint terms fitted
#: alone) is estimated under the larger of :data:`CONTRADICTED_IDEAL_PRIOR_MM` and the form its points show:
#: regularised, never a free fit.
JOINT_FORM_SIGNIFICANCE = 1e-3
#: The prior (amplitude, mm) of such a part: the shipped profile's form_prior_mm.
CONTRADICTED_IDEAL_PRIOR_MM = 0.02
#: The harmonics estimated jointly with the axis: all of the form field's. A partial arc confounds the
#: higher ones with an offset too: on SPEC §3's mix (docs/metrology.md §3.3) harmonics 4–6 left to a Type B
#: term slid the axis by up to 0.4 mm at 6.8σ on 150–180° arcs and read as a large oval. With every term
#: in the posterior the joint fit leaves no form unseen (:mod:`metrology.fitting.unseen_form` adds nothing).
JOINT_HARMONICS = FORM_HARMONICS
N_JOINT_COLUMNS = 2 * len(JOINT_HARMONICS) + 2
#: The harmonics' share of the prior's variance (each k's falling as 1/k); taper and barrel share the rest.
HARMONIC_SHARE = 0.8
#: A part's form is at most this share of the radius (0.2 mm at 40 mm, the device's clearance): a "form"
#: beyond it is something else (a chamfer or clutter at the band's ends, a cone, a sphere), which the
#: joint fit does not take and the quality gate refuses (metrology.fitting.quality).
FORM_LIMIT_TO_RADIUS = 0.005
#: A joint step that moves the cylinder's surface by more than this share of the radius has left the
#: linear regime (the arc cannot tell the form from the axis at all): the cylinder alone is kept.
_JOINT_MOVE_TO_RADIUS = 0.01
_JOINT_TEST_POINTS = 8_000  # beyond this many inliers the test runs first on an evenly strided half of it


def form_prior_variances(amplitude_mm: float) -> np.ndarray:
    """Prior variances (N_FORM_COLUMNS,) mm² of the form field's coefficients, form prior ``amplitude_mm``.

    The prior is on the part's whole form: a field whose expected variance over the surface is that of
    one harmonic of amplitude ``A`` (a zone of 2A), ``A²/2``, spread over the terms — each harmonic k its
    :data:`HARMONIC_SHARE` · (1/k)/Σ(1/k) (cos and sin each that variance: ``(a² + b²)/2`` averages it),
    taper and barrel the rest, scaled by their columns' mean square over a uniform band (``s``: 1/3;
    ``s² − ⟨s²⟩``: 4/45). Columns in :func:`field_design`'s order (harmonics, then taper, barrel).
    """
    total = 0.5 * float(amplitude_mm) ** 2
    weights = np.array([1.0 / k for k in FORM_HARMONICS])
    harmonics = np.repeat(HARMONIC_SHARE * total * weights / weights.sum(), 2)
    profile = 0.5 * (1.0 - HARMONIC_SHARE) * total
    return np.concatenate([harmonics, [3.0 * profile, 45.0 / 4.0 * profile]])


def joint_prior_variances(amplitude_mm: float) -> np.ndarray:
    """:func:`form_prior_variances` of the joint fit's terms (:data:`JOINT_HARMONICS`, taper, barrel)."""
    full = form_prior_variances(amplitude_mm)
    low = [2 * FORM_HARMONICS.index(k) + j for k in JOINT_HARMONICS for j in (0, 1)]
    return np.concatenate([full[low], full[-2:]])


@dataclass(frozen=True)
class FormSolution:
    """The cylinder with the part's form accounted for, and that form.

    Attributes
    ----------
    solution : metrology.fitting.coaxial.CoaxialSolution
        The cylinder: estimated jointly with the form's terms under their prior (``joint``) or
        alone; its ``residuals`` are to the cylinder (form included), its ``covariance`` the points'
        share of the posterior (the prior's is ``prior_covariance``).
    field : FormField or None
        The form field on the nominal step's inliers (None: too few of them).
    deformed_rms_mm : float, mm
        RMS of the nominal step's residuals about the form field (on ``sample``).
    joint : bool
        Whether the form's terms (harmonics 2–6, taper, barrel) were estimated with the axis.
    sample : SurfaceCoordinates
        Where an evenly strided share of the nominal step's inliers lies on the cylinder (the field's
        points; the filtered surface is evaluated there).
    prior_covariance : (4 + K, 4 + K) float or None
        The prior's share of the cylinder's posterior covariance (the form the view could not bound):
        None where the form was not estimated.
    prior_amplitude_mm : float, mm
        The form amplitude the prior was built on (0: the part declared ideal, and its points agree).
    """

    solution: object
    field: FormField | None
    deformed_rms_mm: float
    joint: bool
    sample: SurfaceCoordinates
    prior_covariance: np.ndarray | None = None
    prior_amplitude_mm: float = 0.0


def _joint_step(points, step_of, solution, iterations: int = 5, prior_variances=None):
    """The cylinder and each step's form terms (:data:`JOINT_HARMONICS`, taper, barrel) estimated jointly.

    Gauss–Newton from ``solution``. With ``prior_variances`` (N_JOINT_COLUMNS,) mm² (each step's terms
    alike) the estimate is the posterior mode (MAP): the normal equations carry the prior precision
    ``s²/q`` of each term (``s²`` the residuals' variance), so where the view bounds a term the points rule
    and where it cannot the prior does. None: a free fit (the Wald test's trial only). Returns
    (CoaxialSolution whose covariance is the points' share, coefficients, their posterior covariance,
    deformed residuals, the prior's share of the cylinder's covariance or None), or None when the steps
    leave the linear regime or the "form" is beyond any part's.
    """
    state = linearise(points, step_of, solution.point, solution.direction, solution.radii)
    columns = JointColumns(points, np.asarray(step_of), state, JOINT_HARMONICS)
    n_cylinder = state.jacobian.shape[1]
    n_form = N_JOINT_COLUMNS * int(np.asarray(solution.radii).size)
    if prior_variances is not None:
        prior_variances = np.tile(prior_variances, n_form // N_JOINT_COLUMNS)
    dof = points.shape[0] - n_cylinder - n_form
    coefficients = np.zeros(n_form)
    direction, radii = solution.direction, solution.radii
    columns.move_to(state, direction)
    for _ in range(iterations):
        products = columns.products(state.jacobian, state.residuals, coefficients, gradient=True)
        residuals = state.residuals - products.form
        precision = _prior_precision(residuals, dof, n_cylinder, n_form, prior_variances)
        normal = products.normal(state.jacobian) + np.diag(precision)
        gradient = np.concatenate([state.jacobian.T @ residuals, products.gradient])
        gradient += precision * np.concatenate([np.zeros(n_cylinder), coefficients])
        scale = np.sqrt(np.maximum(np.diag(normal), 1e-300))
        delta = -np.linalg.solve(
            normal / np.outer(scale, scale) + 1e-12 * np.eye(scale.size), gradient / scale
        )
        delta /= scale
        point, direction, radii = apply_step(state.point, direction, radii, state.basis, delta[:n_cylinder])
        coefficients = coefficients + delta[n_cylinder:]
        move = float(np.max(np.abs(state.jacobian @ delta[:n_cylinder])))
        if move > _JOINT_MOVE_TO_RADIUS * float(radii[0]):
            return None
        del state, products, residuals  # the last linearisation's arrays go before the next one's come
        state = linearise(points, step_of, point, direction, radii)
        if move < 1e-9 * float(radii[0]):
            break  # the last step moved no point by a measurable amount (the columns stand)
        columns.move_to(state, direction)
    blocks = surface_blocks(state.jacobian, state.axial)  # honest_covariance's, for the form's scores
    products = columns.products(state.jacobian, state.residuals, coefficients, blocks=blocks)
    # Two steps' fields, each within the limit.
    if np.ptp(products.form) > 2.0 * FORM_LIMIT_TO_RADIUS * float(radii[0]):
        return None
    return _joint_solution(state, solution, (direction, radii), products, coefficients, dof, prior_variances)


def _prior_precision(residuals, dof: int, n_cylinder: int, n_form: int, prior_variances) -> np.ndarray:
    """Each joint parameter's prior precision in the residuals' units, ``s²/q`` (0: the cylinder's)."""
    if prior_variances is None:
        return np.zeros(n_cylinder + n_form)
    noise_variance = float(residuals @ residuals) / max(dof, 1)
    return np.concatenate([np.zeros(n_cylinder), noise_variance / np.asarray(prior_variances, float)])


def _joint_solution(state, solution, axis, products, coefficients, dof, prior_variances):
    """The joint estimate's tuple (see :func:`_joint_step`): the points' and the prior's covariance.

    ``axis``: (direction, radii) of the estimate; ``products``: the design's at its linearisation
    ``state`` (:meth:`~metrology.fitting.form_columns.JointColumns.products`, with the blocks' scores).
    """
    direction, radii = axis
    n_cylinder = state.jacobian.shape[1]
    deformed = state.residuals - products.form
    normal = products.normal(state.jacobian)
    precision = _prior_precision(deformed, dof, n_cylinder, coefficients.size, prior_variances)
    points_share = honest_covariance(
        state.jacobian,
        deformed,
        state.axial,
        dof,
        None if prior_variances is None else precision,
        normal=normal,
        further_scores=products.scores,
    )
    prior_share = None
    if prior_variances is not None:
        noise_variance = float(deformed @ deformed) / max(dof, 1)
        bread = np.linalg.inv(normal + np.diag(precision))
        prior_share = noise_variance * (bread * precision) @ bread
        prior_share = 0.5 * (prior_share + prior_share.T)
    joint = CoaxialSolution(
        point=state.point,
        direction=direction,
        radii=radii,
        basis=state.basis,
        covariance=points_share[:n_cylinder, :n_cylinder],
        residuals=state.residuals,
        axial=state.axial,
        iterations=solution.iterations,
        converged=solution.converged,
    )
    posterior = points_share if prior_share is None else points_share + prior_share
    prior_cylinder = None if prior_share is None else prior_share[:n_cylinder, :n_cylinder]
    return joint, coefficients, posterior[n_cylinder:, n_cylinder:], deformed, prior_cylinder


def _significant(coefficients, covariance) -> bool:
    """Whether the form coefficients differ from zero beyond the ``JOINT_FORM_SIGNIFICANCE`` level."""
    try:
        wald = float(coefficients @ np.linalg.solve(covariance, coefficients))
    except np.linalg.LinAlgError:
        return False
    return bool(
        np.isfinite(wald) and wald > chi_square_quantile(1.0 - JOINT_FORM_SIGNIFICANCE, coefficients.size)
    )


def _form_shown_mm(points, step_of, solution) -> float:
    """The amplitude (mm) of the form terms (:data:`JOINT_HARMONICS`, taper, barrel) fitted freely where
    they are significant (on a share first beyond a few thousand points: one linear step from the
    converged cylinder is the joint solution to first order), else 0: ``√(2·mean((F c)²))``, the
    amplitude whose field has that variance over the points (:func:`form_prior_variances`' convention)."""
    if points.shape[0] > _JOINT_TEST_POINTS:
        chosen = np.arange(0, points.shape[0], max(1, points.shape[0] // (_JOINT_TEST_POINTS // 2)))
        trial = _joint_step(points[chosen], step_of[chosen], solution, iterations=1)
        if trial is None or not _significant(trial[1], trial[2]):
            return 0.0
    trial = _joint_step(points, step_of, solution)
    if trial is None or not _significant(trial[1], trial[2]):
        return 0.0
    form = np.asarray(trial[0].residuals) - trial[3]
    return float(np.sqrt(2.0 * np.mean(form * form)))


def _on_the_core(points, step_of, solution):
    """(core mask, the cylinder refitted on the band's core alone): the inliers beside the band
    (:func:`metrology.fitting.band_ends.beside_the_band`, judged about the cylinder and its smooth form)
    left out."""
    where = surface_coordinates(points, solution)
    residuals = np.asarray(solution.residuals)
    field = fit_form_field(residuals, where)  # the trimming's field: it follows the surface wherever seen
    smooth = residuals - field.evaluate(where) if field is not None else residuals
    return refit_on_core(points, step_of, solution, ~beside_the_band(where.axial, smooth, step_of))


def solve_with_form(points, step_of, solution, *, form_prior_mm: float = 0.0, form_test=True) -> FormSolution:
    """The cylinder of the trimmed inliers with the part's form accounted for: one posterior for both.

    On a full band the form's harmonics and profile are orthogonal to the axis and radius, so the
    cylinder alone is already the least-squares association of the real surface. On a partial arc an
    oval or lobed part's form and an axis offset cannot be told apart by the points alone: the form's
    terms (:data:`JOINT_HARMONICS`: every harmonic, 2–6; taper, barrel) are estimated with the axis under
    the drawing's prior on the part's form (:func:`form_prior_variances` of ``form_prior_mm``), the
    posterior mode. Where the view bounds a term the points rule; where it cannot the prior does, and the
    prior's share of the posterior covariance is ``prior_covariance``. A part declared ideal (0) keeps its
    cylinder alone, unless its points show form beyond doubt (:data:`JOINT_FORM_SIGNIFICANCE`): then the
    form is estimated under the larger of :data:`CONTRADICTED_IDEAL_PRIOR_MM` and the amplitude of the form
    they show (where ``form_test``).

    Parameters
    ----------
    points : (m, 3) float, mm
        The inliers (every step's).
    step_of : (m,) int
        Step of each inlier (0: the nominal step, the one whose form is modelled).
    solution : metrology.fitting.coaxial.CoaxialSolution
        The cylinder fitted to them alone.
    form_prior_mm, form_test : float (mm), bool
        The amplitude of form a part may carry (half the drawing's cylindricity zone, else the profile's
        form_prior_mm); ``form_test`` False: not tested (a calibrated station's pattern: metrology.station).
    """
    points, step_of = np.asarray(points, dtype=np.float64), np.asarray(step_of)
    every_points, every_step_of = points, step_of
    core, solution = _on_the_core(points, step_of, solution)
    points, step_of = points[core], step_of[core]
    chosen_solution, joint, prior_covariance, zone = solution, False, None, float(form_prior_mm)
    if np.count_nonzero(step_of == 0) >= _MIN_POINTS_PER_COLUMN * (N_CYLINDER_COLUMNS + N_JOINT_COLUMNS):
        if not zone > 0.0 and form_test and (shown := _form_shown_mm(points, step_of, solution)) > 0.0:
            # The declaration is contradicted: a prior narrower than the form seen would pull the axis.
            zone = max(CONTRADICTED_IDEAL_PRIOR_MM, shown)
        if zone > 0.0:
            trial = _joint_step(points, step_of, solution, prior_variances=joint_prior_variances(zone))
            if trial is not None:
                chosen_solution, joint, prior_covariance = trial[0], True, trial[4]
    if not core.all():
        chosen_solution = on_every_inlier(every_points, every_step_of, chosen_solution)
    # The form field of the cylinder chosen, fitted to its own residuals on the band's core (which carry no
    # cylinder terms: the field holds them at zero, so a partial arc's harmonics cannot trade with them).
    residuals_on_core = chosen_solution.residuals[core]
    nominal = np.flatnonzero(step_of == 0)
    nominal = nominal[:: max(1, nominal.size // FIELD_POINTS)]
    where = surface_coordinates(points[nominal], chosen_solution)
    residuals = residuals_on_core[nominal]
    field = fit_form_field(residuals, where, cylinder_terms=False)
    if field is not None:  # where its angles and axial positions are measured from, for the pose document
        frame = np.stack([*chosen_solution.basis, chosen_solution.direction])
        field = dataclasses.replace(field, frame=frame)
    deformed = residuals - field.evaluate(where) if field is not None else residuals
    return FormSolution(
        chosen_solution,
        field,
        float(np.sqrt(np.mean(deformed**2))) if deformed.size else 0.0,
        joint,
        where,
        prior_covariance,
        zone,
    )


def surface_coordinates(points, solution) -> SurfaceCoordinates:
    """Where ``points`` lie on the surface of ``solution``'s axis (the frame of its basis)."""
    coordinates = frame_coordinates(points, solution.point, np.stack([solution.direction, *solution.basis]))
    distance = np.maximum(np.hypot(coordinates[:, 1], coordinates[:, 2]), 1e-300)
    return SurfaceCoordinates(coordinates[:, 1] / distance, coordinates[:, 2] / distance, coordinates[:, 0])
