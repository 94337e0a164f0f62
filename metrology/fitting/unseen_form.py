"""The form a partial arc cannot see: the Type B share of the cylinder's covariance beyond the joint fit.

On a partial arc a part's low form terms (an oval, three lobes, a taper) look like an axis offset, a tilt
or a radius change: the least-squares cylinder of an oval part seen over 120° sits tens of µm off its
symmetric axis, while the residuals, about that biased cylinder, stay as small as the scanner's noise.
The low terms are estimated with the axis under the drawing's prior on the part's form
(:func:`metrology.fitting.form.solve_with_form`, a posterior mode): their share is in the joint fit's
posterior. What remains is the higher harmonics' (and, for a cylinder fitted alone — the least-squares
association, or a joint step that failed — every term's): a Type B evaluation (GUM 4.3) with the same
prior, :func:`metrology.fitting.form.form_prior_variances` of the form's amplitude (half the drawing's
``cylindricity_mm`` zone, else the profile's ``form_prior_mm``), spread over the terms.

A form ``F c`` in the residuals moves the least-squares cylinder by ``−B c`` with ``B = (JᵀJ)⁻¹ JᵀF`` (J
the cylinder's Jacobian, F the form columns at the points), so the cylinder's covariance gains
``B Q Bᵀ``, Q the covariance of c, less the part of it that only reflects where the points happen to lie
(which the residuals already carry: :meth:`FormSensitivity.systematic_covariance`). On a full band the
form columns are orthogonal to the cylinder's and B vanishes: nothing is added. Plain numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.fitting.coaxial import linearise
from metrology.fitting.form import (
    FORM_HARMONICS,
    JOINT_HARMONICS,
    SurfaceCoordinates,
    axial_scale,
    field_design,
    form_prior_variances,
)

#: The form terms of the Type B term: every harmonic of the form field, then taper and barrel.
N_UNSEEN_COLUMNS = 2 * len(FORM_HARMONICS) + 2
#: Columns of the above that the joint fit's low terms are (harmonics ``JOINT_HARMONICS``, taper, barrel),
#: in the joint fit's own order.
JOINT_COLUMNS = tuple(2 * FORM_HARMONICS.index(k) + j for k in JOINT_HARMONICS for j in (0, 1)) + (
    N_UNSEEN_COLUMNS - 2,
    N_UNSEEN_COLUMNS - 1,
)
#: How many times the sampling's own share of ``B Q Bᵀ`` is taken off it (its estimate from one sampling
#: scatters by about its size: a margin of 3 leaves a full band's term at zero, a partial arc's untouched).
RANDOM_PART_MARGIN = 3.0
_SENSITIVITY_POINTS = 20_000  # B is a ratio of sums over the surface: an evenly strided share suffices


@dataclass(frozen=True)
class FormSensitivity:
    """How a form in the residuals moves the least-squares cylinder, on an evenly strided share of the points.

    Attributes
    ----------
    sensitivity : (p, K · N_UNSEEN_COLUMNS) float
        ``B = (JᵀJ)⁻¹ JᵀF``: the parameters' move (shifts, tilts in rad, radii: the covariance's order) per
        mm of each form term.
    bread : (p, p) float
        ``(JᵀJ)⁻¹``.
    jacobian, form : (s, p), (s, K · N_UNSEEN_COLUMNS) float
        J and F on the share.
    residuals : (s,) float, mm
        The cylinder's residuals on the share.
    """

    sensitivity: np.ndarray
    bread: np.ndarray
    jacobian: np.ndarray
    form: np.ndarray
    residuals: np.ndarray

    def posterior_moment(self, variances, unseen, known) -> np.ndarray:
        """E[c cᵀ] (u, u) of the ``unseen`` columns' coefficients, their prior ``variances`` (u,) combined
        with what the points say of them beside the cylinder and the ``known`` columns (estimated already).

        The points' information on them, ``I = Fᵤᵀ(1 − H)Fᵤ/s²`` with H the hat matrix of ``[J, F_known]``,
        and their reduced score ``g = Fᵤᵀ(1 − H)r/s²`` give the posterior precision ``P⁻¹ + I``, its mean
        ``(P⁻¹ + I)⁻¹ g``: where the view bounds a term the points rule, where it cannot the prior does (on a
        partial arc the terms are nearly collinear with the axis, I is small along them).
        """
        basis, _ = np.linalg.qr(np.concatenate([self.jacobian, self.form[:, known]], axis=1))
        columns = self.form[:, unseen]
        orthogonal = columns - basis @ (basis.T @ columns)
        residuals = self.residuals - basis @ (basis.T @ self.residuals)
        noise_variance = float(residuals @ residuals) / max(residuals.size - basis.shape[1], 1)
        information = orthogonal.T @ orthogonal / noise_variance
        score = orthogonal.T @ residuals / noise_variance
        precision = np.diag(1.0 / np.asarray(variances, float)) + information
        covariance = np.linalg.inv(precision)
        mean = covariance @ score
        return 0.5 * (covariance + covariance.T) + np.outer(mean, mean)

    def systematic_covariance(self, terms) -> np.ndarray:
        """``B Q Bᵀ`` less what the sampling alone gives it, for form terms of covariance Q.

        A random sampling of even a full band leaves ``JᵀF`` a small random part: a real form then moves
        the cylinder by about its own size over √(points), like noise, and the residuals, which hold the
        form, already carry that into the covariance. Only the systematic part (the arc's) is unseen.
        The random part's expectation on these points, ``R = (JᵀJ)⁻¹ Σ_j J_j J_jᵀ (F_jᵀ Q F_j) (JᵀJ)⁻¹``,
        is taken off :data:`RANDOM_PART_MARGIN` times (a systematic part that the sampling could give is
        not told from it) and the result projected onto the positive semi-definite matrices.
        """
        total = self.sensitivity @ terms @ self.sensitivity.T
        weights = np.einsum("ij,ij->i", self.form @ terms, self.form)
        random_part = (
            self.bread @ np.einsum("ij,ik->jk", self.jacobian * weights[:, None], self.jacobian) @ self.bread
        )
        systematic = total - RANDOM_PART_MARGIN * random_part
        # Projected in units of each parameter's own total (shifts in mm and tilts in rad would otherwise
        # weigh by the choice of unit).
        scale = np.sqrt(np.maximum(np.diag(total), 1e-300))
        values, vectors = np.linalg.eigh(0.5 * (systematic + systematic.T) / np.outer(scale, scale))
        # Below 1e-6 of the total is round-off of a zero (a full band's), which would print as digits.
        values = np.where(values > 1e-6, values, 0.0)
        return ((vectors * values) @ vectors.T) * np.outer(scale, scale)


def form_sensitivity(points, step_of, solution) -> FormSensitivity | None:
    """The :class:`FormSensitivity` of ``solution`` on ``points`` (None: J is singular there).

    Parameters
    ----------
    points : (m, 3) float, mm
        The inliers of every step.
    step_of : (m,) int
        Step of each (every step's form is modelled, each with its own terms).
    solution : metrology.fitting.coaxial.CoaxialSolution
        The cylinder; B is in its parameters (shifts, tilts, radii: see its covariance).
    """
    points = np.asarray(points, dtype=np.float64)
    step_of = np.asarray(step_of)
    stride = max(1, points.shape[0] // _SENSITIVITY_POINTS)
    if stride > 1:
        points, step_of = points[::stride], step_of[::stride]
    state = linearise(points, step_of, solution.point, solution.direction, solution.radii)
    jacobian = state.jacobian  # column-major: its products over the points below run on contiguous columns
    # Every step carries its own form (each its own columns, on its own axial scale). The Jacobian's
    # shift columns are −(the radial direction)·basis: each point's angle, for free.
    n_steps = int(np.asarray(solution.radii).size)
    form = np.zeros((points.shape[0], N_UNSEEN_COLUMNS * n_steps), order="F")
    for k in range(n_steps):
        on_step = step_of == k
        if np.count_nonzero(on_step) < 2:
            continue
        where = SurfaceCoordinates(-jacobian[on_step, 0], -jacobian[on_step, 1], state.axial[on_step])
        middle, half = axial_scale(where.axial)
        s = np.clip((where.axial - middle) / half, -1.0, 1.0)
        columns = slice(k * N_UNSEEN_COLUMNS, (k + 1) * N_UNSEEN_COLUMNS)
        form[on_step, columns] = field_design(where, s, float(np.mean(s * s)), cylinder_terms=False)
    try:
        bread = np.linalg.inv(np.einsum("ij,ik->jk", jacobian, jacobian))
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(bread)):
        return None
    return FormSensitivity(
        bread @ np.einsum("ij,ik->jk", jacobian, form), bread, jacobian, form, np.asarray(state.residuals)
    )


def unseen_form_covariance(
    points, step_of, solution, *, form_prior_mm: float, fitted_jointly: bool = False
) -> np.ndarray:
    """The covariance (p, p) the part's unseen form adds to ``solution``'s (zero for ``form_prior_mm`` 0).

    Parameters
    ----------
    points, step_of, solution
        As :func:`form_sensitivity`.
    form_prior_mm : float, mm
        The amplitude of form a part may carry (:func:`metrology.fitting.form.form_prior_variances`).
    fitted_jointly : bool
        The low terms were estimated with the axis under that prior (their share is in the joint fit's
        posterior): only the higher harmonics are added, with what the points say of them
        (:meth:`FormSensitivity.posterior_moment`).
    """
    n_parameters = 4 + int(np.asarray(solution.radii).size)
    if not form_prior_mm > 0.0:
        return np.zeros((n_parameters, n_parameters))
    sensitivity = form_sensitivity(points, step_of, solution)
    if sensitivity is None:  # J singular: the cylinder's own covariance is unbounded already
        return np.zeros((n_parameters, n_parameters))
    steps = sensitivity.form.shape[1] // N_UNSEEN_COLUMNS
    variances = np.tile(form_prior_variances(form_prior_mm), steps)
    if not fitted_jointly:
        return sensitivity.systematic_covariance(np.diag(variances))
    low = np.zeros(N_UNSEEN_COLUMNS, bool)
    low[list(JOINT_COLUMNS)] = True
    known = np.tile(low, steps)
    terms = np.zeros((variances.size, variances.size))
    terms[np.ix_(~known, ~known)] = sensitivity.posterior_moment(variances[~known], ~known, known)
    return sensitivity.systematic_covariance(terms)
