"""Refinement of one detected cylinder: trimmed least squares over every point near it, jointly with the
coaxial steps found beside it (:func:`refine`), on the fit's :class:`WorkCloud`.

What the trimming's rounds (the fit's peak) are not given to hold: a centred copy of every point (each use
centres only the rows it takes, :meth:`WorkCloud.centred`), the normals (let go once the last candidate set
that reads them is chosen, :meth:`WorkCloud.let_normals_go`), and the seed fit's linearisation (only its
cylinder, σ and axial length go on, where it is not itself the answer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.geometry import Cylinder, canonical_direction, normals_radial, point_blocks
from metrology.fitting.steps import find_coaxial_steps
from metrology.fitting.trimming import TrimmedFit, trimmed_fit
from metrology.reading.handed import HandedCloud
from metrology.reading.io import MIN_POINTS, InputError

_BAND_THRESHOLDS = 4.0  # refinement looks at points within this many detection thresholds
#: ... and at least this share of the radius: the band must hold a part's form (the gate accepts up to
#: 0.5 % of the radius, metrology.fitting.quality.FORM_TO_RADIUS_REFUSE) and RANSAC's start error beside it.
_FORM_BAND_TO_RADIUS = 0.006
_RECENTRE_ROUNDS = 2  # most times the refinement band is centred again on the refined cylinder
_SEED_FIT_POINTS = 60000  # the fit that only seeds the search for coaxial steps runs on about this many


@dataclass
class WorkCloud:
    """The points a fit works on: finite, each use centred on ``centre`` (a part 1e6 mm from the origin
    would lose digits in every product of the fit: neighbourhood covariances, expanded distances).

    points : (w, 3) float, mm, as given or a row subset of them (``fit._within``; None: the inliers
    taken), centred only as each use takes its rows (:meth:`centred`: no centred copy of every point
    beside them); normals : (w, 3) or None (also once let go); viewpoint : (3,) or None, relative to
    ``centre``; kept : (w,) int, indices among ``n_points`` (None: all); handed : the HandedCloud the
    points and normals were read into, or None (a Cloud or an array the caller keeps).
    """

    points: np.ndarray | None
    normals: np.ndarray | None
    viewpoint: np.ndarray | None
    kept: np.ndarray | None
    n_points: int
    centre: np.ndarray
    source: str
    sha256: str
    handed: HandedCloud | None = None

    def centred(self, index) -> np.ndarray:
        """The rows ``index`` (int array) of ``points`` relative to ``centre``: the bits of a centred
        copy's rows, made for those rows only."""
        rows = self.points.take(index, axis=0)
        rows -= self.centre
        return rows

    def centred_column(self, axis: int) -> np.ndarray:
        """Coordinate ``axis`` of every point relative to ``centre[axis]``, (w,) mm."""
        return self.points[:, axis] - self.centre[axis]

    def let_normals_go(self) -> None:
        """Drop the normals, and the handed cloud's hold on them: no use of them is left."""
        self.normals = None
        if self.handed is not None:
            self.handed.let_normals_go()


@dataclass(frozen=True)
class _Seed:
    """What the seed fit hands on: its cylinder, σ (mm) and axial length (mm); ``fit`` itself only where
    it saw every point of the band (then it may be the answer)."""

    cylinder: Cylinder
    sigma_robust: float
    length_mm: float
    fit: TrimmedFit | None


def refine(
    work: WorkCloud,
    sample,
    detected: Cylinder,
    threshold_mm: float,
    cos_tolerance: float,
    *,
    convex,
    angle_tolerance_deg: float,
    k_sigma: float,
    fit_steps: bool,
) -> tuple[TrimmedFit, np.ndarray]:
    """(TrimmedFit, candidate indices into ``work.points``): trimmed least squares near the ``detected``
    cylinder, jointly with the coaxial steps found beside it (on the detection ``sample``, of convexity
    ``convex``) when ``fit_steps``. ``work``'s normals are let go once no candidate set is left to read
    them; InputError when fewer than ``MIN_POINTS`` lie near the cylinder."""
    seed, near = _seed(work, detected, threshold_mm, cos_tolerance, k_sigma)
    joint = (
        _fit_with_steps(work, sample, seed, convex, threshold_mm, angle_tolerance_deg, k_sigma)
        if fit_steps
        else None
    )
    work.let_normals_go()
    if joint is not None:
        return joint
    if seed.fit is not None:
        return seed.fit.with_covariance(), near  # it already saw every point
    # The seed fit is exactly the warm start trimmed_fit would compute (a strided share of the band,
    # converged): start from it instead of computing it a second time.
    return trimmed_fit(
        work.centred(near),
        seed.cylinder,
        initial_threshold_mm=k_sigma * seed.sigma_robust,
        k_sigma=k_sigma,
        warm_start_points=None,
    ), near


def _seed(work: WorkCloud, detected: Cylinder, threshold_mm, cos_tolerance, k_sigma):
    """(_Seed, indices into ``work.points`` of the band's points): the fit on an evenly strided share of
    the band about ``detected``, the band centred again on it while it moved far."""
    start = Cylinder(detected.point, canonical_direction(detected.direction), detected.radius)
    band = band_mm(threshold_mm, start.radius)
    near = _points_near(work, start, band, cos_tolerance)
    # This fit seeds the search for steps (on the detection sample) and the final fit, so an evenly
    # strided share of the band gives its axis well enough; every point is fitted once, at the end.
    stride = max(1, near.size // _SEED_FIT_POINTS)
    sampled = work.centred(near[::stride])
    # Its covariance is worked out only where it is the answer (every point in it, no steps).
    seed_fit = trimmed_fit(
        sampled, start, initial_threshold_mm=threshold_mm, k_sigma=k_sigma, covariance=False
    )
    for _ in range(_RECENTRE_ROUNDS):
        # RANSAC's cylinder through a lobed part can sit a good part of the band off the surface's
        # least-squares one; the band is then centred again on the refined cylinder, so it holds every crest.
        refined = seed_fit.solution.cylinder()
        if np.max(np.abs(refined.radial_residuals(sampled) - start.radial_residuals(sampled))) < 0.25 * band:
            break
        start = refined
        near = _points_near(work, start, band, cos_tolerance)
        stride = max(1, near.size // _SEED_FIT_POINTS)
        sampled = work.centred(near[::stride])
        threshold = k_sigma * seed_fit.sigma_robust
        seed_fit = trimmed_fit(
            sampled, start, initial_threshold_mm=threshold, k_sigma=k_sigma, covariance=False
        )
    axial = seed_fit.solution.axial
    length_mm = float(axial.max() - axial.min())
    return _Seed(
        seed_fit.solution.cylinder(), seed_fit.sigma_robust, length_mm, seed_fit if stride == 1 else None
    ), near


def _points_near(work: WorkCloud, cylinder: Cylinder, band: float, cos_tolerance: float) -> np.ndarray:
    """Indices into ``work.points`` of the points within ``band`` (mm) of ``cylinder`` (radial normals
    only, where the cloud has normals); InputError when fewer than ``MIN_POINTS``."""
    near = _near_steps(work, cylinder, [cylinder.radius], None, band, cos_tolerance)[0]
    if near.size < MIN_POINTS:
        raise InputError(
            f"{work.source}: only {near.size} points near the detected cylinder, need {MIN_POINTS}"
        )
    return near


def band_mm(threshold_mm: float, radius_mm: float) -> float:
    """Half-width (mm) of the band around a detected cylinder whose points refinement considers."""
    return max(_BAND_THRESHOLDS * threshold_mm, _FORM_BAND_TO_RADIUS * radius_mm)


def _fit_with_steps(work, sample, seed: _Seed, convex, threshold_mm, angle_tolerance_deg, k_sigma):
    """Joint fit (TrimmedFit, candidate indices into ``work.points``) of the nominal step and the coaxial
    steps found beside it, or None when there are none (or they do not hold up): the caller fits one step.
    The normals are let go once the first candidate set is chosen: a second, of fewer steps, is its
    subset (the same axis, the same normals' test)."""
    axis = seed.cylinder
    cos_tolerance = math.cos(math.radians(angle_tolerance_deg))
    sample_inliers = np.count_nonzero(np.abs(axis.radial_residuals(sample.points)) < threshold_mm)
    steps = find_coaxial_steps(
        sample.points,
        sample.normals,
        axis,
        convex=convex,
        threshold_mm=threshold_mm,
        cos_angle_tolerance=cos_tolerance,
        min_support=max(30, int(0.03 * sample_inliers)),
        min_length_mm=max(20.0 * threshold_mm, 0.05 * seed.length_mm),
    )
    # Radii within the refinement band of the nominal one are its own form (an oval's crests and troughs
    # read as two radii), modelled by its form field, not coaxial steps.
    band = band_mm(threshold_mm, axis.radius)
    steps = tuple(step for step in steps if abs(step.radius_mm - axis.radius) > band)
    if not steps:
        return None  # the common case: no pass over every point needed
    margin = 0.05 * seed.length_mm
    radii = np.array([axis.radius] + [step.radius_mm for step in steps])
    windows = np.array(
        [[-np.inf, np.inf]] + [[s.axial_window_mm[0] - margin, s.axial_window_mm[1] + margin] for s in steps]
    )
    candidate_index, close_to = _near_steps(work, axis, radii, windows, band, cos_tolerance)
    work.let_normals_go()
    # A step must be real: enough inliers and a residual spread like the nominal step's. One that is not
    # (an O-ring crown long enough to pass as a step) is dropped and the others are fitted again.
    for _ in range(2):
        try:
            joint = trimmed_fit(
                work.centred(candidate_index),
                axis,
                initial_threshold_mm=threshold_mm,
                initial_radii=radii,
                axial_windows=windows,
                k_sigma=k_sigma,
                covariance=False,  # a joint fit whose steps do not hold up is not kept
            )
        except ValueError:
            return None
        real = _real_steps(joint, radii.size)
        if all(real):
            return joint.with_covariance(), candidate_index
        joint = None  # not kept: let go before the next fit
        kept = [0] + [k for k in range(1, radii.size) if real[k - 1]]
        if len(kept) == 1:
            return None
        # The points near the steps kept: those of the candidates close to one of them.
        chosen = np.flatnonzero(np.any(close_to[:, kept], axis=1))
        candidate_index, close_to = candidate_index[chosen], close_to[chosen][:, kept]
        radii, windows = radii[kept], windows[kept]
    return None


def _real_steps(joint: TrimmedFit, n_steps: int) -> list[bool]:
    """Whether each step after the nominal one is real: at least 50 inliers and a residual RMS at most
    twice the nominal step's."""
    rms = [
        math.sqrt(np.mean(joint.solution.residuals[joint.step_of == k] ** 2))
        if np.any(joint.step_of == k)
        else math.inf
        for k in range(n_steps)
    ]
    counts = np.bincount(joint.step_of, minlength=n_steps)
    return [counts[k] >= 50 and rms[k] <= 2.0 * rms[0] for k in range(1, n_steps)]


def _near_steps(work: WorkCloud, axis: Cylinder, radii, windows, band: float, cos_tolerance):
    """(indices into ``work.points``, close_to (c, K) bool) of the points within ``band`` of the nominal
    step (radius ``radii[0]``) anywhere, or of another step inside its axial window (``windows[k]``,
    along ``axis`` from its point), with a radial normal where known; ``close_to[i, k]``: point ``i`` is
    near step ``k`` (inside its window)."""
    parts, close_parts = [np.zeros(0, dtype=np.intp)], [np.zeros((0, len(radii)), dtype=bool)]
    normals = work.normals
    for block in point_blocks(work.points.shape[0]):  # the same bits as one pass, its temporaries cached
        points = work.points[block] - work.centre  # this block centred: a centred copy's rows, bit for bit
        distance = axis.radial_distances(points)
        close = np.abs(distance - radii[0]) < band
        near = close[:, None]  # one step: near it is close
        if len(radii) > 1:
            axial = axis.axial_coordinates(points)
            near = np.empty((points.shape[0], len(radii)), dtype=bool)
            near[:, 0] = close
            for k in range(1, len(radii)):
                window = (axial >= windows[k, 0]) & (axial <= windows[k, 1])
                near[:, k] = (np.abs(distance - radii[k]) < band) & window
                close |= near[:, k]
        index = np.flatnonzero(close)
        if normals is not None:
            # With a normal for every point, edge points of chamfers and shoulders (within k·σ of the
            # radius but tilted) are dropped before trimming: at a partial arc's end they would tilt the axis.
            chosen = (points.take(index, axis=0), normals[block].take(index, axis=0))
            index = index[normals_radial(*chosen, axis, cos_tolerance)]
        parts.append(index + block.start)
        close_parts.append(near.take(index, axis=0))
    return np.concatenate(parts), np.concatenate(close_parts)
