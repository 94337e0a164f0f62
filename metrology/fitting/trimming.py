"""Trimmed least squares: a coaxial fit whose inliers are re-selected at k·σ about the part's form field.

Trimming re-selects inliers at ``k·σ`` (σ from the MAD, about the form field of
:mod:`metrology.fitting.form`) until the inlier set is stable, so grooves, O-rings, end faces and stray
points drop out without biasing the fit (trimming a Gaussian at 3σ removes 0.27 % of it), while an oval or
lobed part's crests stay inliers. Each round solves with :func:`metrology.fitting.coaxial.fit_coaxial`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from metrology.fitting.coaxial import N_AXIS_PARAMETERS, CoaxialSolution, fit_coaxial, with_covariance
from metrology.fitting.form import FIELD_POINTS, SurfaceCoordinates, fit_form_field
from metrology.fitting.geometry import Cylinder, frame_coordinates, perpendicular_basis
from metrology.fitting.noise import robust_sigma

#: The narrowest trimming band, as a share of the radius: float round-off of the residuals of exact
#: geometry (1e-13 mm at 40 mm) lies far inside it, any scanner's noise far outside (4e-8 mm at 40 mm).
ROUND_OFF_TO_RADIUS = 1e-9


@dataclass(frozen=True)
class TrimmedFit:
    """A coaxial least-squares fit with its trimmed inlier set.

    Attributes
    ----------
    solution : CoaxialSolution
        The fit on the inliers (its covariance None while deferred: :meth:`with_covariance`).
    inlier_index : (m,) int or None
        Indices (into the ``points`` given to :func:`trimmed_fit`) of the inliers, ascending (None once a
        caller has taken its inliers by them and let it go).
    step_of : (m,) int
        Step of each inlier.
    sigma_robust : float, mm
        MAD σ of the final inlier residuals about their form field (the noise; the form is not in it).
    rounds : int
        Trimming rounds until the inlier set was stable.
    fields : tuple of (metrology.fitting.form.FormField or None)
        Each step's form field at the last selection (None: too few points for one).
    """

    solution: CoaxialSolution
    inlier_index: np.ndarray
    step_of: np.ndarray
    sigma_robust: float
    rounds: int
    fields: tuple = ()

    def with_covariance(self) -> TrimmedFit:
        """This fit with its solution's covariance, where :func:`trimmed_fit` (``covariance=False``) left
        it for later (:func:`metrology.fitting.coaxial.with_covariance`); the fit itself where it has one."""
        if self.solution.covariance is not None:
            return self
        return dataclasses.replace(self, solution=with_covariance(self.solution))


@dataclass(frozen=True)
class _Surface:
    """Where the points lie on the surface, worked out only for the points asked for: the trimming needs
    it for the field's strided share and the thin shell near the threshold, not for every point.

    coordinates : (m, 3) float, mm (axial, along u, along v); distance : (m,) float, mm (from the axis).
    """

    coordinates: np.ndarray
    distance: np.ndarray

    def take(self, index) -> SurfaceCoordinates:
        """The :class:`metrology.fitting.form.SurfaceCoordinates` of the points ``index``: the same bits
        as computing cos and sin for every point and taking those (a point on the axis has 0 and 0)."""
        distance = self.distance[index]
        inverse = np.divide(1.0, distance, out=np.zeros_like(distance), where=distance > 0)
        axial, along_u, along_v = (self.coordinates[:, j][index] for j in range(3))
        return SurfaceCoordinates(along_u * inverse, along_v * inverse, axial)


def _residuals_to_steps(points, point, direction, radii):
    """Residual of each point to its nearest step (m,), that step's index (m,) and where the point lies
    on the surface (a :class:`_Surface`, whose ``take`` gives
    :class:`metrology.fitting.form.SurfaceCoordinates`)."""
    basis = perpendicular_basis(direction)
    coordinates = frame_coordinates(points, point, np.stack([direction, basis[0], basis[1]]))
    distance = coordinates[:, 1] * coordinates[:, 1]  # in place: one temporary, the bits of u² + v²
    distance += coordinates[:, 2] * coordinates[:, 2]
    np.sqrt(distance, out=distance)
    where = _Surface(coordinates, distance)
    residuals = distance - radii[0]
    step_of = np.zeros(points.shape[0], dtype=np.int64)
    if radii.shape[0] > 1:
        # Step by step, a later step only where strictly nearer: argmin's choice (the first of equals),
        # without the (m, K) arrays of every residual and its size.
        magnitude = np.abs(residuals)
        for k in range(1, radii.shape[0]):
            to_step = distance - radii[k]
            nearer = np.abs(to_step)
            closer = nearer < magnitude
            step_of[closer] = k
            np.copyto(residuals, to_step, where=closer)
            np.copyto(magnitude, nearer, where=closer)
    return residuals, step_of, where


#: A fitted "form" whose own peak-to-valley over its points exceeds this share of the radius (twice what
#: the quality gate accepts as a part's form) is the clutter of a wide band, not form: trimming then
#: goes on the cylinder's residuals alone, as for an ideal part.
FIELD_LIMIT_TO_RADIUS = 0.01


def _form_fields(residuals, step_of, where: _Surface, fitted, radii) -> tuple:
    """The form field of each step (tuple, None where too few points or no credible form) fitted to the
    ``fitted`` (mask) points."""
    fields = []
    # A fixed evenly strided share of the points (whatever the selection): the field then changes only
    # as much as the selection does, and the trimming settles instead of trading boundary points.
    share = np.zeros(residuals.size, dtype=bool)
    share[:: max(1, residuals.size // FIELD_POINTS)] = True
    for k in range(radii.shape[0]):
        chosen = np.flatnonzero((step_of == k) & fitted & share)
        field = fit_form_field(residuals[chosen], where.take(chosen)) if chosen.size else None
        if field is not None:
            # Fields are fitted to the residuals of a solved cylinder, which carry none of its own terms:
            # the whole field is the form seen (on a partial arc its form terms alone are not).
            # Beyond the limit: clutter, not form. Not significant (a field fitted to pure noise explains
            # Σ f² ≈ p·σ², p its coefficients): no form to keep, trimmed on the cylinder alone, exactly as
            # an ideal part (a sparse scan's noise is not modelled away).
            form = field.evaluate(where.take(chosen))
            n_coefficients = field.coefficients.size
            noise_share = field.sigma_mm**2 * (n_coefficients + 6.0 * np.sqrt(2.0 * n_coefficients))
            if np.ptp(form) > FIELD_LIMIT_TO_RADIUS * radii[k] or float(form @ form) < noise_share:
                field = None
        fields.append(field)
    return tuple(fields)


def _within_field(residuals, step_of, where: _Surface, fields, thresholds) -> np.ndarray:
    """Mask (m,) of the points within their step's threshold of its form field.

    Every column of a field is at most 1 in size, so a field is nowhere larger than the sum of its
    coefficients' sizes: only the points whose residual lies within that bound of the threshold need
    the field evaluated (on an ideal part, a thin shell of them).
    """
    magnitude = np.abs(residuals)
    keep = magnitude < (thresholds[0] if thresholds.size == 1 else thresholds.take(step_of))
    for k, field in enumerate(fields):
        if field is None:
            continue
        bound = float(np.sum(np.abs(field.coefficients)))
        on_step = step_of == k
        unsure = np.flatnonzero(
            on_step & (magnitude > thresholds[k] - bound) & (magnitude < thresholds[k] + bound)
        )
        keep[unsure] = np.abs(residuals[unsure] - field.evaluate(where.take(unsure))) < thresholds[k]
    return keep


def _noise_sigmas(residuals, step_of, fields, inliers) -> np.ndarray:
    """σ (K,) mm of each step: its form field's, else the MAD σ of its ``inliers``' residuals (0: none)."""
    sigmas = np.zeros(len(fields))
    for k, field in enumerate(fields):
        if field is not None:
            sigmas[k] = field.sigma_mm
            continue
        on_step = inliers if len(fields) == 1 else inliers & (step_of == k)  # one step: every point's
        chosen = np.flatnonzero(on_step)
        if chosen.size:
            sigmas[k] = robust_sigma(residuals.take(chosen))
    return sigmas


@dataclass(frozen=True)
class _Trimming:
    """What every round of :func:`trimmed_fit` selects from and solves on.

    points : (n, 3) float, mm; k_sigma : float; windows : (K, 2) float or None, mm (each step's axial
    window); window_axial : (n,) float or None, mm (the points' axial coordinates in the initial frame).
    """

    points: np.ndarray
    k_sigma: float
    windows: np.ndarray | None
    window_axial: np.ndarray | None

    def select(self, point, direction, radii, thresholds, fitted, use_fields=True, inliers=None):
        """The new inlier mask and steps, with fields fitted to the ``fitted`` points; ``thresholds`` None:
        k·σ about the field (without one, of the current ``inliers``' residuals)."""
        residuals, step_of, where = _residuals_to_steps(self.points, point, direction, radii)
        fields = (
            _form_fields(residuals, step_of, where, fitted, radii) if use_fields else (None,) * radii.shape[0]
        )
        if thresholds is None:
            thresholds = self.k_sigma * _noise_sigmas(residuals, step_of, fields, inliers)
        # Exact geometry (an analytic cloud) has residuals of round-off only, and σ 0: a band of 0 would
        # trim every point. The floor is far below any scanner's noise.
        thresholds = np.maximum(thresholds, ROUND_OFF_TO_RADIUS * np.abs(radii))
        keep = _within_field(residuals, step_of, where, fields, thresholds)
        if self.windows is not None:
            windows, axial = self.windows, self.window_axial
            keep &= (axial >= windows[:, 0].take(step_of)) & (axial <= windows[:, 1].take(step_of))
        return keep, step_of, fields

    def solve(self, keep, step_all, point, direction, radii, iterations: int):
        """(CoaxialSolution, its covariance deferred, and the step of each inlier) of the ``keep`` points,
        from the current estimate."""
        index = np.flatnonzero(keep)  # take by index: ~4× a mask's gather of (m, 3) rows, the same copy
        if index.size <= N_AXIS_PARAMETERS + radii.shape[0] + 1:
            raise ValueError(f"points: only {index.size} inliers left while trimming")
        step_of = step_all.take(index)
        return fit_coaxial(
            self.points.take(index, axis=0),
            Cylinder(point, direction, radii[0]),
            step_of=step_of,
            initial_radii=radii,
            max_iterations=iterations,
            covariance=False,  # the caller's last solution only: with_covariance
        ), step_of

    def rounds(self, start, initial_threshold_mm, max_rounds, stable_fraction, round_iterations):
        """(inlier mask, solution on exactly those inliers, their steps, fields, rounds) of the trimming
        from the estimate ``start`` (point, direction, radii); see :func:`trimmed_fit`."""
        point, direction, radii = start
        keep, step_all, fields = self.select(
            point, direction, radii, np.full(radii.shape, initial_threshold_mm), None, use_fields=False
        )
        rounds = 0
        use_fields = True
        for rounds in range(1, max_rounds + 1):
            # The last round's estimate is in (point, direction, radii): its arrays (its linearisation,
            # kept for a covariance it will not need) go before this round's solve allocates its own.
            solution = step_of = None
            solution, step_of = self.solve(keep, step_all, point, direction, radii, round_iterations)
            point, direction, radii = solution.point, solution.direction, solution.radii
            # σ per step (a step seen at a grazing angle may be noisier than the nominal one), of the
            # residuals about the form field: the noise, not the form. The first field is fitted (robustly)
            # to every point given: the crests of a lobed part lie beyond the detection threshold that made
            # the first selection, and a field fitted only to the points within it could not reach them.
            fitted = np.ones(self.points.shape[0], dtype=bool) if rounds == 1 else keep
            new_keep, new_step_all, fields = self.select(
                point, direction, radii, None, fitted, use_fields, keep
            )
            if rounds == 1:
                use_fields = any(field is not None for field in fields)  # none: an ideal part fits no more
            changed = int(np.count_nonzero(new_keep != keep))
            keep, step_all = new_keep, new_step_all
            # Stable: no change, or a few boundary points (≤ 0.01 %) that cannot move the fit.
            if changed <= stable_fraction * np.count_nonzero(keep) and solution.converged:
                break
        if changed or not solution.converged:
            # The last selection differs from the fitted one: fit exactly the set that is reported, to
            # convergence.
            solution = step_of = None
            solution, step_of = self.solve(keep, step_all, point, direction, radii, 50)
        return keep, solution, step_of, fields, rounds


def trimmed_fit(
    points,
    initial: Cylinder,
    *,
    initial_threshold_mm: float,
    initial_radii=None,
    axial_windows=None,
    k_sigma: float = 3.0,
    max_rounds: int = 20,
    stable_fraction: float = 1e-4,
    warm_start_points: int | None = 60000,
    round_iterations: int = 3,
    covariance: bool = True,
) -> TrimmedFit:
    """Fit with iterative trimming: inliers are the points within ``k·σ_robust`` of their step's form field.

    The residuals are first rid of the part's smooth form (:func:`metrology.fitting.form.fit_form_field`, a
    robust fit of harmonics around the axis and a quadratic along it): what is far from that field is stray
    and trimmed, while an oval or lobed part's crests stay inliers, so the cylinder fitted to the inliers is
    the least-squares association of the real surface (its symmetric axis, its mean radius).

    Parameters
    ----------
    points : (n, 3) float, mm
        Every point near the cylinder (a band a few thresholds wide); inliers are re-selected from all.
    initial : Cylinder
        Starting axis and radius of step 0.
    initial_threshold_mm : float, mm
        First inlier selection, before σ is known (the detection threshold).
    initial_radii : (K,) float or None, mm
        Radii of the coaxial steps (step 0 first); None: one step.
    axial_windows : (K, 2) float or None, mm
        Axial interval of each step along ``initial.direction`` from ``initial.point``; a point counts
        for a step only inside its window (None: everywhere). Keeps a step from claiming points of
        another surface at the same radius elsewhere along the axis.
    k_sigma : float
        Trimming multiple of σ.
    max_rounds : int
        Limit on trimming rounds.
    stable_fraction : float
        The inlier set counts as stable when fewer than this share of it changes in a round.
    warm_start_points : int or None
        With more than twice this many points, trimming first converges on an evenly strided subset of
        about this size, so the rounds on every point start at the answer and take one or two steps.
        None: no warm start (the caller's ``initial`` already is such an answer).
    round_iterations : int
        Gauss–Newton iterations per trimming round. Each round restarts from the last estimate, so
        iterations accumulate over the rounds; trimming stops only once the set is stable *and* the
        last solve converged, so a small cap costs no accuracy, only the full passes wasted on polishing
        an estimate the next selection changes anyway.
    covariance : bool
        False: the solution's covariance is left for later (None, its final linearisation kept), for
        :meth:`TrimmedFit.with_covariance` by a caller that may use the fit only as a start.
    """
    points = np.asarray(points, dtype=np.float64)
    if warm_start_points is not None and points.shape[0] > 2 * warm_start_points:
        # Converged first on an evenly strided subset: the rounds on every point start at its answer.
        warm = trimmed_fit(
            points[:: points.shape[0] // warm_start_points],
            initial,
            initial_threshold_mm=initial_threshold_mm,
            initial_radii=initial_radii,
            axial_windows=axial_windows,
            k_sigma=k_sigma,
            max_rounds=max_rounds,
            stable_fraction=stable_fraction,
            covariance=False,  # only a start: its covariance is never read
        )
        initial, initial_radii = warm.solution.cylinder(), warm.solution.radii
        initial_threshold_mm = k_sigma * warm.sigma_robust
        del warm  # its arrays (its linearisation, kept for a covariance never read) go before the rounds
    radii = np.array([initial.radius] if initial_radii is None else initial_radii, dtype=np.float64)
    point, direction = initial.point, initial.direction
    windows = None if axial_windows is None else np.asarray(axial_windows, dtype=np.float64)
    # Axial windows are defined once, in the initial frame; the axis barely moves during trimming.
    trimming = _Trimming(
        points, k_sigma, windows, None if windows is None else initial.axial_coordinates(points)
    )
    start = (point, direction, radii)
    keep, solution, step_of, fields, rounds = trimming.rounds(
        start, initial_threshold_mm, max_rounds, stable_fraction, round_iterations
    )
    field = fields[0] if fields else None
    sigma = field.sigma_mm if field is not None else robust_sigma(solution.residuals[step_of == 0])
    fit = TrimmedFit(
        solution=solution,
        inlier_index=np.flatnonzero(keep),
        step_of=step_of,
        sigma_robust=sigma,
        rounds=rounds,
        fields=fields,
    )
    # The rounds left the covariance for the one solution that is kept.
    return fit.with_covariance() if covariance else fit
