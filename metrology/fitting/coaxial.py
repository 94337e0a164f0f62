"""The Gauss–Newton kernel of every least-squares cylinder here, and its covariance.

One shared axis and one radius per coaxial step (ISO 10360-6 Gaussian criterion). The residual of a point
``p`` is the signed geometric distance ``‖(p − c) × a‖ − r_k`` to the step ``k`` it belongs to. The model is
linearised around the current estimate with a minimal local parametrisation — two shifts of the axis point
⟂ the axis, two tilts of the direction, one radius per step — solved by Gauss–Newton with a
Levenberg–Marquardt safeguard and an analytic Jacobian, and re-linearised every iteration. Plain numpy:
one (m, 4 + K) Jacobian per iteration, no SciPy solver overhead. The covariance (:func:`honest_covariance`)
covers correlated residuals (a real part's form) as well as white noise.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from metrology.fitting.geometry import Cylinder, frame_coordinates, perpendicular_basis

N_AXIS_PARAMETERS = 4  # two shifts ⟂ the axis, two tilts


@dataclass(frozen=True)
class CoaxialSolution:
    """A least-squares solution with one shared axis and one radius per step.

    Attributes
    ----------
    point : (3,) float, mm
        Axis point at the axial middle of the points (where the covariance is expressed).
    direction : (3,) float
        Unit axis direction.
    radii : (K,) float, mm
        Radius of each step.
    basis : (2, 3) float
        ``perpendicular_basis(direction)``: the frame of the shifts and tilts.
    covariance : (4 + K, 4 + K) float, or None while deferred (:func:`with_covariance`)
        Of (shift along basis[0], basis[1] in mm; tilt toward basis[0], basis[1] in rad; radii in mm).
        From :func:`fit_coaxial` to full accuracy (``tolerance_mm`` 0): :func:`honest_covariance`, the
        upper envelope of the white-noise ``s²(JᵀJ)⁻¹`` (``s² = RSS / (m − 4 − K)``) and the block-robust
        sandwich covariance (the white one alone where too few surface blocks hold points); fitted to a
        tolerance: the white-noise one only (the fit only places the cylinder). Infinite where ``JᵀJ`` is
        singular. A joint form step (:mod:`metrology.fitting.form`) puts its own block here, the form's
        confounding with the axis included.
    residuals : (m,) float, mm
        Signed residual of each point to its step.
    axial : (m,) float, mm
        Axial coordinate of each point relative to ``point``.
    iterations : int
        Gauss–Newton iterations used.
    converged : bool
        False when ``max_iterations`` ran out before the last step fell below the tolerance.
    linearisation : Linearisation or None
        The final linearisation, kept only while the covariance is deferred (see :func:`with_covariance`).
    """

    point: np.ndarray
    direction: np.ndarray
    radii: np.ndarray
    basis: np.ndarray
    covariance: np.ndarray
    residuals: np.ndarray
    axial: np.ndarray
    iterations: int
    converged: bool = True
    linearisation: Linearisation | None = dataclasses.field(default=None, repr=False)

    @property
    def rss(self) -> float:
        """Residual sum of squares, mm²."""
        return float(self.residuals @ self.residuals)

    def cylinder(self, step: int = 0) -> Cylinder:
        """The cylinder of step ``step`` (shared axis, that step's radius)."""
        return Cylinder(self.point, self.direction, float(self.radii[step]))


@dataclass(frozen=True)
class Linearisation:
    """The model linearised at one estimate (:func:`fit_coaxial`, :mod:`metrology.fitting.radius_profile`).

    ``point`` is the estimate's axis point slid to the axial middle of the points; ``residuals`` (m,) mm,
    ``jacobian`` (m, 4 + K), ``axial`` (m,) mm relative to ``point``, ``basis`` (2, 3).
    """

    point: np.ndarray
    residuals: np.ndarray
    jacobian: np.ndarray
    axial: np.ndarray
    basis: np.ndarray

    @property
    def rss(self) -> float:
        """Residual sum of squares, mm² (einsum: no threaded BLAS call, which stalls on a busy machine)."""
        return float(np.einsum("i,i->", self.residuals, self.residuals))


def linearise(points, step_of, point, direction, radii, radius_columns=None) -> Linearisation:
    """Linearise at an estimate, first sliding its point to the axial middle (mid-range) of ``points``.

    One pass over the points does both: sliding the point along the axis changes neither the residuals
    nor the radial directions, only the axial coordinates, by a constant. ``radius_columns`` (m, K): the
    Jacobian's radius columns (:func:`_radius_columns`), which depend on the steps alone, where a caller
    linearising the same points again has them; None: written here.
    """
    at = _residuals_at(points, step_of, point, direction, radii)
    n_steps = radii.shape[0]
    # Column-major: each column below is written in one contiguous pass.
    jacobian = np.empty((points.shape[0], N_AXIS_PARAMETERS + n_steps), order="F")
    # d/dr_k = −1 for step k.
    if radius_columns is not None:
        jacobian[:, N_AXIS_PARAMETERS:] = radius_columns
    elif n_steps == 1:
        jacobian[:, N_AXIS_PARAMETERS] = -1.0
    else:
        _radius_columns(step_of, out=jacobian[:, N_AXIS_PARAMETERS:])
    return at.linearised(jacobian)


def residuals_at(points, step_of, point, direction, radii) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point (3,) slid to the axial middle, residuals (m,) mm, axial coordinates (m,) mm from it) at an
    estimate: :func:`linearise`'s, bit for bit, without its Jacobian."""
    at = _residuals_at(points, step_of, point, direction, radii)
    return at.point, at.residuals, at.coordinates[:, 0].copy()


@dataclass(frozen=True)
class _Residuals:
    """The model at one estimate before its Jacobian: a trial step's, which the damping may refuse.

    ``point`` slid to the axial middle, ``basis`` (2, 3); ``coordinates`` (m, 3) mm (axial relative to
    ``point``, along u, along v); ``inverse`` (m,) −1/distance (−0 on the axis); ``residuals`` (m,) mm.
    """

    point: np.ndarray
    basis: np.ndarray
    coordinates: np.ndarray
    inverse: np.ndarray
    residuals: np.ndarray

    @property
    def rss(self) -> float:
        """Residual sum of squares, mm² (the bits of :attr:`Linearisation.rss`)."""
        return float(np.einsum("i,i->", self.residuals, self.residuals))

    def linearised(self, jacobian) -> Linearisation:
        """The Linearisation, its Jacobian's axis columns written into ``jacobian`` (m, 4 + K), whose
        radius columns are already there (they depend on the steps alone: a fit's earlier Jacobian,
        let go, is the buffer). The axial coordinates are kept alone: the radial ones go with the rest."""
        axial, along_u, along_v = (self.coordinates[:, j] for j in range(3))
        # d‖q‖/d(shift along u) = −ê·u ; d‖q‖/d(tilt toward u) = −z·(ê·u).
        np.multiply(along_u, self.inverse, out=jacobian[:, 0])
        np.multiply(along_v, self.inverse, out=jacobian[:, 1])
        np.multiply(axial, jacobian[:, 0], out=jacobian[:, 2])
        np.multiply(axial, jacobian[:, 1], out=jacobian[:, 3])
        return Linearisation(self.point, self.residuals, jacobian, axial.copy(), self.basis)


def _residuals_at(points, step_of, point, direction, radii) -> _Residuals:
    """The residuals at an estimate, its point slid to the axial middle (:func:`linearise`'s first part)."""
    basis = perpendicular_basis(direction)
    # One thin product gives the axial coordinate and both radial components: with u, v ⟂ a,
    # (p − c)·u is already the radial component along u, and the distance is their norm.
    coordinates = frame_coordinates(points, point, np.stack([direction, basis[0], basis[1]]))
    axial, along_u, along_v = coordinates[:, 0], coordinates[:, 1], coordinates[:, 2]
    middle = 0.5 * (axial.min() + axial.max())
    axial -= middle
    point = point + middle * direction
    # hypot is 5× slower; no overflow at mm scales. In place: one temporary, the same bits.
    distance = along_u * along_u
    distance += along_v * along_v
    np.sqrt(distance, out=distance)
    # −1/d in one pass: the bits of −(1/d). A point on the axis has no radial direction; its Jacobian row
    # is (−)zero rather than NaN.
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.divide(-1.0, distance)
    if not distance.min() > 0:  # rare: a point on the axis (or a NaN)
        inverse[~(distance > 0)] = -0.0
    residuals = distance
    residuals -= radii[0] if radii.shape[0] == 1 else radii.take(step_of)
    return _Residuals(point, basis, coordinates, inverse, residuals)


def _radius_columns(step_of, out) -> np.ndarray:
    """``out`` (m, K) filled with the Jacobian's radius columns: d/dr_k = −1 on step k, +0 elsewhere."""
    for k in range(out.shape[1]):  # 0 − [on step k], column by column (a scatter is ~10× slower)
        np.subtract(0.0, step_of == k, out=out[:, k])
    return out


def block_normal(jacobian, columns, residuals) -> tuple[np.ndarray, np.ndarray]:
    """The normal equations ``(AᵀA, Aᵀr)`` of ``A = [J, −F]`` (the kernel's Jacobian ``jacobian`` beside
    further ``columns`` F of a joint model, the form's), by blocks: ``A`` (m × 17 for a step and its form)
    is never formed. Matrix products (BLAS; the command runs it on one thread): ~4× ``einsum``'s speed."""
    cross = -(jacobian.T @ columns)
    normal = np.block([[jacobian.T @ jacobian, cross], [cross.T, columns.T @ columns]])
    return normal, np.concatenate([jacobian.T @ residuals, -(columns.T @ residuals)])


def apply_step(point, direction, radii, basis, delta):
    """Move the estimate by the local parameters ``delta`` (4 + K,)."""
    new_point = point + delta[0] * basis[0] + delta[1] * basis[1]
    new_direction = direction + delta[2] * basis[0] + delta[3] * basis[1]
    new_direction /= np.linalg.norm(new_direction)
    return new_point, new_direction, radii + delta[N_AXIS_PARAMETERS:]


def _step_size(delta, scale: float) -> float:
    """Largest length (mm) the step ``delta`` (4 + K,) moves: shifts, radii, and tilts times ``scale``."""
    return max(
        np.abs(delta[[0, 1]]).max(),
        np.abs(delta[N_AXIS_PARAMETERS:]).max(),
        np.abs(delta[[2, 3]]).max() * scale,
    )


def _negligible(delta, scale: float, tolerance_mm: float, standard_errors) -> bool:
    """Whether the step ``delta`` (4 + K,) ends the iterations: it moves no length by more than 1e-9 of
    the radius ``scale`` (40 pm at 40 mm) or ``tolerance_mm``, or it is below 1e-3 of every parameter's
    standard error (a change nobody can measure)."""
    return bool(
        _step_size(delta, scale) < max(1e-9 * scale, tolerance_mm)
        or np.all(np.abs(delta) <= 1e-3 * standard_errors)
    )


def fit_coaxial(
    points,
    initial: Cylinder,
    *,
    step_of=None,
    initial_radii=None,
    max_iterations: int = 50,
    tolerance_mm: float = 0.0,
    covariance: bool = True,
) -> CoaxialSolution:
    """Least-squares fit of a shared axis and one radius per step, started from ``initial``.

    Parameters
    ----------
    points : (m, 3) float, mm
        The points to fit (already trimmed); m > 4 + K.
    initial : Cylinder
        Starting axis (and radius of step 0).
    step_of : (m,) int or None
        Step index of each point (0 … K−1); None: all points on one step.
    initial_radii : (K,) float or None, mm
        Starting radius of each step; None: ``[initial.radius]``.
    max_iterations : int
        Gauss–Newton iteration limit (trimming rounds, which restart from the last estimate, pass a
        small one: the set changes anyway, and the last round finishes the convergence).
    tolerance_mm : float, mm
        Also converged once a step moves the axis, the radii and the tilts (times the radius) by less
        than this: a caller that needs the cylinder only to a known accuracy (RANSAC polishing, to a
        fraction of its inlier threshold) saves the iterations that would only confirm it. 0: converge
        to the statistical limit.
    covariance : bool
        False: the covariance is left for later (``covariance`` None, the final linearisation kept for
        :func:`with_covariance`): trimming rounds whose estimate the next round replaces need none.

    Returns
    -------
    CoaxialSolution
        Linearised (covariance, residuals) at the converged estimate with its point at the axial middle.
    """
    points = np.asarray(points, dtype=np.float64)
    step_of = np.zeros(points.shape[0], dtype=np.int64) if step_of is None else np.asarray(step_of, np.int64)
    radii = np.array([initial.radius] if initial_radii is None else initial_radii, dtype=np.float64)
    n_parameters = N_AXIS_PARAMETERS + radii.shape[0]
    if points.shape[0] <= n_parameters:
        raise ValueError(f"points: {points.shape[0]} points cannot fix {n_parameters} parameters")
    direction = initial.direction.copy()
    # Tilts (rad) are compared with lengths through the radius in the convergence test.
    scale = max(float(radii.max()), 1e-12)
    damping = 0.0
    iterations = 0
    converged = False
    # Several steps: their radius columns are the same at every estimate, written once.
    columns = None
    if radii.shape[0] > 1:
        columns = _radius_columns(step_of, np.empty((points.shape[0], radii.shape[0]), order="F"))
    current = linearise(points, step_of, initial.point, direction, radii, radius_columns=columns)
    del columns  # in the Jacobian now, which every later linearisation's is written into
    at = functools.partial(_residuals_at, points, step_of)
    rss = current.rss
    dof = points.shape[0] - n_parameters
    for iterations in range(1, max_iterations + 1):
        normal = current.jacobian.T @ current.jacobian
        gradient = current.jacobian.T @ current.residuals
        standard_errors = _standard_errors(normal, rss, dof)
        step = _damped_step(
            at, current, direction, radii, normal, gradient, rss, damping, scale, tolerance_mm
        )
        delta, damping = step[0], step[1]
        if step[2] is None:
            # Either the step is negligible (below the tolerance) or no step lowers the sum of squares:
            # at the minimum.
            converged = True
            break
        current, direction, radii = step[2], step[3], step[4]
        improvement = rss - step[5]
        rss = step[5]
        damping *= 0.1
        if _negligible(delta, scale, tolerance_mm, standard_errors) or improvement <= 1e-12 * max(
            rss, 1e-300
        ):
            converged = True
            break
    return _solution_at(current, direction, radii, (iterations, converged), dof, tolerance_mm, covariance)


def _solution_at(current, direction, radii, progress, dof: int, tolerance_mm: float, covariance: bool):
    """The CoaxialSolution of :func:`fit_coaxial` at its last linearisation ``current``; ``progress``:
    (iterations, converged)."""
    solution = CoaxialSolution(
        point=current.point,
        direction=direction,
        radii=radii,
        basis=current.basis,
        covariance=None,
        residuals=current.residuals,
        axial=current.axial,
        iterations=progress[0],
        converged=progress[1],
        linearisation=current,
    )
    if not covariance:
        return solution
    if tolerance_mm != 0.0:  # a fit to a tolerance (RANSAC polishing) only places the cylinder
        white = _white_covariance(current.jacobian, current.residuals, dof)
        return dataclasses.replace(solution, covariance=white, linearisation=None)
    return with_covariance(solution)


def with_covariance(solution: CoaxialSolution) -> CoaxialSolution:
    """``solution`` with its covariance (:func:`honest_covariance`, from its final linearisation) where
    :func:`fit_coaxial` left it for later; the solution itself where it has one."""
    if solution.covariance is not None:
        return solution
    current = solution.linearisation
    dof = current.jacobian.shape[0] - current.jacobian.shape[1]
    covariance = honest_covariance(current.jacobian, current.residuals, current.axial, dof)
    return dataclasses.replace(solution, covariance=covariance, linearisation=None)


def _standard_errors(normal, rss: float, dof: int) -> np.ndarray:
    """Standard error of each parameter at this estimate (zeros where ``normal`` is singular): a step far
    below it changes nothing anyone can measure, and Gauss–Newton's next step would be smaller still."""
    try:
        return np.sqrt(np.maximum(np.diag(np.linalg.inv(normal)), 0.0) * max(rss, 1e-300) / dof)
    except np.linalg.LinAlgError:
        return np.zeros(normal.shape[0])


def _damped_step(at, current, direction, radii, normal, gradient, rss, damping, scale, tolerance_mm):
    """(delta, damping, trial Linearisation, its direction, its radii, its sum of squares) of the first
    Levenberg–Marquardt step from ``current`` that does not raise the sum of squares (the damping raised
    tenfold per refusal, at most 12 tries); the trial (and its sum) is None where none does, or where the
    first step is below the tolerance. ``at(point, direction, radii)``: the residuals of the fit's points
    there (:func:`_residuals_at`); an accepted trial is linearised into ``current``'s Jacobian (``current``
    is let go then), a refused one never is."""
    for attempt in range(12):
        damped = normal + damping * np.diag(np.diag(normal))
        try:
            delta = -np.linalg.solve(damped, gradient)
        except np.linalg.LinAlgError:
            delta = -np.linalg.lstsq(damped, gradient, rcond=None)[0]
        if attempt == 0 and damping < 1e-3 and _step_size(delta, scale) < tolerance_mm:
            # The (nearly undamped) Gauss–Newton step from here is already below the caller's
            # tolerance: the current estimate is the answer, and its linearisation is at hand, so the
            # pass over the points that would only confirm it is saved. (Only with a tolerance: a
            # full-accuracy fit takes that last step, so its result does not depend on this shortcut.)
            return delta, damping, None, direction, radii, None
        trial_point, trial_direction, trial_radii = apply_step(
            current.point, direction, radii, current.basis, delta
        )
        trial = None  # a refused trial's arrays go before the next one's come
        trial = at(trial_point, trial_direction, trial_radii)
        trial_rss = trial.rss  # a pass over the points: worked out once, handed on
        if trial_rss <= rss * (1 + 1e-12):
            return delta, damping, trial.linearised(current.jacobian), trial_direction, trial_radii, trial_rss
        damping = max(damping * 10.0, 1e-6)
    return delta, damping, None, direction, radii, None


_AXIAL_BLOCKS = 8  # blocks along the axis for the cluster-robust covariance
_ANGULAR_BLOCKS = 12  # and around it (30° sectors)
N_SURFACE_BLOCKS = _AXIAL_BLOCKS * _ANGULAR_BLOCKS  # the blocks of :func:`surface_blocks`


def _white_covariance(jacobian, residuals, dof: int) -> np.ndarray:
    """``s²(JᵀJ)⁻¹``, ``s² = RSS/dof``: the covariance for independent residuals (inf where singular)."""
    try:
        return float(residuals @ residuals) / dof * np.linalg.inv(jacobian.T @ jacobian)
    except np.linalg.LinAlgError:
        return np.full((jacobian.shape[1], jacobian.shape[1]), np.inf)


def surface_blocks(jacobian, axial) -> np.ndarray:
    """The surface block of each point (m,) int, 0 … ``N_SURFACE_BLOCKS`` − 1: its axial bin
    (of ``axial`` (m,) mm) times its angular sector, the angle read from the Jacobian's first two columns
    (−(radial direction)·basis): the blocks of :func:`honest_covariance`'s sandwich."""
    angle = np.arctan2(jacobian[:, 1], jacobian[:, 0]) + np.pi
    span = max(float(np.ptp(axial)), 1e-12)
    axial_block = np.minimum(
        ((axial - axial.min()) / span * _AXIAL_BLOCKS).astype(np.int64), _AXIAL_BLOCKS - 1
    )
    angular_block = np.minimum((angle / (2 * np.pi) * _ANGULAR_BLOCKS).astype(np.int64), _ANGULAR_BLOCKS - 1)
    return axial_block * _ANGULAR_BLOCKS + angular_block


def honest_covariance(
    jacobian, residuals, axial, dof: int, prior_precision=None, *, normal=None, further_scores=None
) -> np.ndarray:
    """Covariance (p, p) that covers correlated residuals as well as white noise.

    The white-noise covariance ``s²(JᵀJ)⁻¹`` assumes independent residuals; a real part's form error
    (lobing, waviness, a chamfer edge kept by the trimming) makes neighbouring residuals alike, and then
    it is too small. The cluster-robust ("sandwich") covariance ``(JᵀJ)⁻¹ (Σ_g s_g s_gᵀ) (JᵀJ)⁻¹`` with
    ``s_g = J_gᵀ r_g`` summed over blocks of the surface (axial bins × angular sectors) is the analytic
    form of a block bootstrap: it sees any correlation within a block. The larger of the two, direction
    by direction, is returned, so a clean scan keeps its white-noise figure.

    ``prior_precision`` (p,), in the residuals' units (noise variance over each parameter's prior
    variance; 0 for a parameter without a prior), makes it the points' share of a regularised (MAP)
    estimate's covariance: the bread is ``(JᵀJ + Λ)⁻¹``, the white form ``s²·bread·JᵀJ·bread``. The
    prior's own share, ``s²·bread·Λ·bread``, is the caller's (the two sum to the posterior ``s²·bread``).

    ``jacobian`` is (m, p), or a pair ``(J, F)`` standing for ``[J, −F]`` (the kernel's columns and a joint
    model's, the form's: :func:`block_normal`), which is then never formed. A caller that holds F in
    pieces passes J alone with ``normal``, the (p, p) ``AᵀA`` of ``A = [J, −F]``, and ``further_scores``
    (n_blocks, q), the sums over each block of :func:`surface_blocks` of −F's columns times the residuals.
    """
    blocks = jacobian if isinstance(jacobian, tuple) else (jacobian,)
    columns = [part[:, k] for part in blocks for k in range(part.shape[1])]
    if normal is None:
        normal = jacobian.T @ jacobian if len(blocks) == 1 else block_normal(*blocks, residuals)[0]
    n_parameters = normal.shape[0]
    regularised = normal if prior_precision is None else normal + np.diag(prior_precision)
    try:
        bread = np.linalg.inv(regularised)
    except np.linalg.LinAlgError:
        return np.full((n_parameters, n_parameters), np.inf)
    white = (
        float(residuals @ residuals) / dof * (bread if prior_precision is None else bread @ normal @ bread)
    )
    block = surface_blocks(blocks[0], axial)
    n_blocks = N_SURFACE_BLOCKS
    n_first = blocks[0].shape[1]  # the second block's columns enter negated: [J, −F]
    negated = np.negative(residuals)  # (−f)·r is f·(−r), bit for bit: one negation, not one per column
    scores = np.stack(
        [
            np.bincount(block, weights=column * (negated if k >= n_first else residuals), minlength=n_blocks)
            for k, column in enumerate(columns)
        ],
        axis=1,
    )
    if further_scores is not None:
        scores = np.concatenate([scores, further_scores], axis=1)
    occupied = int(np.count_nonzero(np.bincount(block, minlength=n_blocks)))
    if occupied < 2 * n_parameters:
        return white  # too few blocks for the robust form to be estimated
    sandwich = occupied / (occupied - 1) * bread @ (scores.T @ scores) @ bread
    return _upper_envelope(white, sandwich)


def _upper_envelope(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """A covariance at least as large as both (PSD order): ``first`` whitened, then eigenvalues max(1, ·)."""
    values, vectors = np.linalg.eigh(first)
    if np.any(values <= 0):
        return second if np.trace(second) > np.trace(first) else first
    root = vectors * np.sqrt(values)
    inverse_root = vectors / np.sqrt(values)
    ratio_values, ratio_vectors = np.linalg.eigh(inverse_root.T @ second @ inverse_root)
    inflated = (ratio_vectors * np.maximum(ratio_values, 1.0)) @ ratio_vectors.T
    envelope = root @ inflated @ root.T
    return 0.5 * (envelope + envelope.T)
