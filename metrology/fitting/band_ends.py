"""What lies beside a band: a face's, a chamfer's or an O-ring's points inside the trimming band at a run's
end, and the cylinder estimated without them (:func:`metrology.fitting.form.solve_with_form`'s core).
Plain numpy."""

from __future__ import annotations

import dataclasses

import numpy as np

from metrology.fitting.coaxial import fit_coaxial, residuals_at
from metrology.fitting.noise import robust_sigma

#: Beside the band: where a face, a chamfer or an O-ring's flank crosses the cylinder inside the
#: trimming's band, at a run's end (the band's ends, the edges of its gaps), its points are one-sided:
#: residuals off the smooth surface at the ends of the lever, which tilt the axis and read as form. Each
#: step's inliers are binned along the axis (whole bins from its first point to its last, at most
#: _END_BINS, each at least _END_BIN_MM wide and holding _END_MIN_PER_BIN points on average), and from
#: each end of every run of bins inward, a bin whose mean residual about the cylinder and its smooth form
#: is off by _END_SIGNIFICANCE standard errors and _END_MIN_SHIFT of the noise is beside the band, up to
#: the first bin that is not. The rule reads the residuals, never the density (a ray-cast scan's density
#: falls with the incidence, its residuals do not), and never takes more than _END_MAX_SHARE of a run
#: from either end.
_END_BINS = 200
_END_BIN_MM = 0.05
_END_MIN_PER_BIN = 40
_END_SIGNIFICANCE = 4.0
_END_MIN_SHIFT = 0.2
_END_MAX_SHARE = 0.1


def beside_the_band(axial, residuals, step_of) -> np.ndarray:
    """(m,) bool: the inliers beside each step's band, at a run's end (see ``_END_BINS``).

    Parameters
    ----------
    axial : (m,) float, mm
        Each inlier's axial position.
    residuals : (m,) float, mm
        Its residual about the cylinder and the part's smooth form.
    step_of : (m,) int
        Its step.
    """
    beside = np.zeros(axial.size, dtype=bool)
    for k in np.flatnonzero(np.bincount(step_of)):  # the steps present (np.unique's, without its sort)
        on_step = np.flatnonzero(step_of == k)
        values, off = axial.take(on_step), residuals.take(on_step)
        span = float(np.ptp(values))
        if on_step.size < 4 * _END_MIN_PER_BIN or not span > 0:
            continue
        # Whole bins from the first point to the last: no end's bin holds a sliver of the band.
        n_bins = max(int(span / max(_END_BIN_MM, span * _END_MIN_PER_BIN / on_step.size)), 1)
        n_bins = min(n_bins, _END_BINS)
        index = np.minimum(((values - values.min()) * (n_bins / span)).astype(np.int64), n_bins - 1)
        counts = np.bincount(index, minlength=n_bins)
        means = np.bincount(index, weights=off, minlength=n_bins) / np.maximum(counts, 1)
        sigma = robust_sigma(off)
        limit = np.maximum(_END_SIGNIFICANCE * sigma / np.sqrt(np.maximum(counts, 1)), _END_MIN_SHIFT * sigma)
        off_band = np.abs(means - np.median(means[counts > 0])) > limit
        beside[on_step] = _run_ends(counts > 0, off_band)[index]
    return beside


def _run_ends(occupied, off_band) -> np.ndarray:
    """(n,) bool: the ``off_band`` bins met walking in from either end of each run of ``occupied`` bins."""
    marked = np.zeros(occupied.size, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], occupied.astype(np.int8), [0]])))
    for start, stop in zip(edges[::2], edges[1::2]):  # a run is bins start … stop − 1
        most = int(_END_MAX_SHARE * (stop - start))
        for order in (range(start, stop), range(stop - 1, start - 1, -1)):
            for taken, b in enumerate(order):
                if taken >= most or not off_band[b]:
                    break
                marked[b] = True
    return marked


def refit_on_core(points, step_of, solution, core):
    """(core mask, the cylinder refitted on the ``core`` inliers alone): every inlier and ``solution`` where
    nothing is left out, or too much (fewer points than parameters, or a refit that fails)."""
    if core.all() or np.count_nonzero(core) <= 4 + int(np.asarray(solution.radii).size):
        return np.ones(core.size, bool), solution
    try:
        refit = fit_coaxial(
            points[core], solution.cylinder(0), step_of=step_of[core], initial_radii=solution.radii
        )
    except ValueError:
        return np.ones(core.size, bool), solution
    return core, refit


def on_every_inlier(points, step_of, solution):
    """``solution`` (estimated on the core) with its residuals and axial positions on every inlier, as the
    fit reports them; its point stays where its covariance is expressed."""
    point, residuals, axial = residuals_at(
        points, step_of, solution.point, solution.direction, solution.radii
    )
    axial += float((point - solution.point) @ solution.direction)
    return dataclasses.replace(solution, residuals=residuals, axial=axial)
