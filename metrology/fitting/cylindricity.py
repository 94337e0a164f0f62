"""Cylindricity: the minimum-zone (ISO 12180-1, MZCY) radial width of a part's filtered surface.

The smallest radial separation of two coaxial cylinders enclosing the surface. Near a fitted cylinder
the radial deviation of a surface point at angle θ and axial position t from a moved axis is, to first
order, ``e − (x·cos θ + y·sin θ + t·(p·cos θ + q·sin θ)) − c``: the zone is the smallest
``max − min`` of that over the four axis terms (x, y, p, q; the common radius c cancels). This is a
Chebyshev (minimax) problem, convex and piecewise linear in four unknowns; it is solved here by its
log-sum-exp smoothing, ``(1/β)·log Σ exp(β·z_i)`` for the max (and the same for −min), minimised by
damped Newton while β grows until the smoothing's bias ``2·log(m)/β`` is below the tolerance, and the
zone is then the exact ``max − min`` at the axis found (an upper bound of the minimum within that bias).

The surface is the *filtered* one (SPEC §3): noise removed, here by evaluating the part's fitted form
field (:mod:`metrology.fitting.form`: harmonics 2–6 around the axis, a quadratic along it) at the inliers. The
cylindricity of the raw points would be mostly noise (≈ 8σ at 60k points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METHOD = "minimum zone (ISO 12180-1 MZCY), linearised about the least-squares axis"
FILTER = "least-squares form field: harmonics 2-6 UPR around the axis, quadratic along it"
_ZONE_POINTS = 1_000  # the filtered surface is smooth: an evenly strided share of this many samples it
_SMALLEST_EXPONENT = -708.0  # e^x is subnormal below it


@dataclass(frozen=True)
class MinimumZone:
    """A minimum-zone solution.

    Attributes
    ----------
    width_mm : float, mm
        Radial width of the zone (the cylindricity).
    axis_terms : (4,) float
        The axis move (x mm, y mm, p, q) that gives it (see the module docstring).
    """

    width_mm: float
    axis_terms: np.ndarray


def axis_design(cos, sin, axial) -> np.ndarray:
    """The four linearised axis columns (m, 4) at angles (cos, sin (m,)) and axial positions (m,) mm."""
    return np.column_stack([cos, sin, axial * cos, axial * sin])


def minimum_zone(deviations, design, *, tolerance_mm: float | None = None) -> MinimumZone:
    """Minimum over ``y`` (4,) of ``max(d − G y) − min(d − G y)`` (``d`` (m,) mm, ``G`` (m, 4)).

    Parameters
    ----------
    deviations : (m,) float, mm
        Radial deviations of the surface from the fitted cylinder.
    design : (m, 4) float
        :func:`axis_design` at the same points.
    tolerance_mm : float or None, mm
        The smoothing's bias at the last β (the zone is within this of the minimum); None: 1e-4 of the
        deviations' range, at least 10 nm.
    """
    deviations = np.asarray(deviations, dtype=np.float64)
    design = np.asarray(design, dtype=np.float64)
    m = deviations.size
    y = np.zeros(design.shape[1])
    width = float(np.ptp(deviations)) if m else 0.0
    if m < 2 or width == 0.0:
        return MinimumZone(width, y)
    # Columns scaled to unit RMS: Newton's system stays well conditioned whatever the units of t.
    scale = np.sqrt(np.maximum(np.mean(design * design, axis=0), 1e-300))
    columns = design / scale
    if tolerance_mm is None:
        tolerance_mm = max(1e-3 * width, 1e-5)
    beta = 4.0 * np.log(m) / width
    beta_final = 2.0 * np.log(m) / tolerance_mm
    while True:
        y = _newton(deviations, columns, y, beta)
        if beta >= beta_final:
            break
        beta = min(beta * 8.0, beta_final)
    z = deviations - columns @ y
    return MinimumZone(float(z.max() - z.min()), y / scale)


def _smoothed_value(deviations, columns, y, beta):
    """The smoothed zone at ``y``, and the softmax weights (2, m) of the max (row 0) and the −min (row 1)
    that its gradient and Hessian take (:func:`_smoothed_derivatives`): a rejected trial step needs only
    the value."""
    weights = np.empty((2, deviations.size))
    np.multiply(deviations - columns @ y, beta, out=weights[0])
    np.negative(weights[0], out=weights[1])
    top = weights.max(axis=1)
    weights -= top[:, None]  # in place: this runs some sixty times a zone, on every sample
    # Below e^−708 a weight is subnormal, nothing beside the largest (1), and its exp takes the slow
    # path: at the last β nearly every sample is there. Those weights are set to zero instead.
    normal = weights > _SMALLEST_EXPONENT
    np.exp(weights, out=weights, where=normal)
    weights[~normal] = 0.0
    total = weights.sum(axis=1)
    weights /= total[:, None]
    return float(np.sum(top + np.log(total))) / beta, weights


def _smoothed_derivatives(columns, weights, beta):
    """Gradient (4,) and Hessian (4, 4) of the smoothed zone from its softmax weights (2, m)."""
    means = weights @ columns  # d(value)/dy = −Gᵀp₊ + Gᵀp₋
    gradient = means[1] - means[0]
    spread = (columns * (weights[0] + weights[1])[:, None]).T @ columns
    hessian = beta * (spread - np.outer(means[0], means[0]) - np.outer(means[1], means[1]))
    return gradient, hessian


def _newton(deviations, columns, y, beta, iterations: int = 50):
    """Damped Newton on the smoothed zone at one β (backtracking on the value)."""
    value, weights = _smoothed_value(deviations, columns, y, beta)
    gradient, hessian = _smoothed_derivatives(columns, weights, beta)
    for _ in range(iterations):
        try:
            step = -np.linalg.solve(hessian + 1e-12 * np.trace(hessian) * np.eye(y.size), gradient)
        except np.linalg.LinAlgError:
            break
        decrement = float(-gradient @ step)
        if decrement < 0.1 / beta:  # within a tenth of the smoothing scale: done at this β
            break
        length = 1.0
        while length > 1e-8:
            trial = y + length * step
            trial_value, trial_weights = _smoothed_value(deviations, columns, trial, beta)
            if trial_value <= value - 0.25 * length * decrement:
                break
            length *= 0.5
        else:
            break
        y, value = trial, trial_value
        gradient, hessian = _smoothed_derivatives(columns, trial_weights, beta)
    return y


def filtered_cylindricity(field, where) -> float:
    """Minimum-zone cylindricity (mm) of the filtered surface: ``field``
    (:class:`metrology.fitting.form.FormField`) evaluated at the inliers ``where``
    (:class:`metrology.fitting.form.SurfaceCoordinates`)."""
    if field is None or where.cos.size == 0:
        return 0.0
    if where.cos.size > _ZONE_POINTS:
        where = where.take(np.arange(0, where.cos.size, where.cos.size // _ZONE_POINTS))
    deviations = field.evaluate(where)
    return minimum_zone(deviations, axis_design(where.cos, where.sin, where.axial)).width_mm
