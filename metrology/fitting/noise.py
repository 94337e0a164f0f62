"""The cloud's own noise, from local neighbourhoods, and the robust σ (MAD) of a fit's residuals.

The noise a fit is judged against (RANSAC's inlier threshold, the quality gate) is measured on the cloud
itself, so a 20 µm laser scan and a millimetre-noise stereo frame both work without a data sheet.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.neighbours import nearest_neighbours
from metrology.reading.normals import NORMAL_NEIGHBOURS

_NOISE_QUANTILE = 0.1  # _noise_sigma: quantile of the per-neighbourhood σ that measures the noise
_NOISE_QUERIES_PER_POINT = 0.05  # estimate_noise: neighbourhoods measured per point (at least 500)
#: _noise_sigma: incidence cosines are floored here when a neighbourhood's σ is referred to its beam (a
#: neighbourhood seen at 84° or more measures the beam's noise no better than one seen at 84°).
_MIN_INCIDENCE_COS = 0.1


@dataclass(frozen=True)
class NoiseEstimate:
    """Noise level and point spacing measured on a cloud itself (no scanner data sheet needed).

    Attributes
    ----------
    sigma_mm : float, mm
        Noise along the surface normal, from the per-neighbourhood σ of the residuals about a local
        surface (a quadric, :func:`estimate_noise`; a plane, :func:`noise_from_covariances`):
        :func:`_noise_sigma`. Clutter, edges, merged scans' registration and the line-like
        neighbourhoods of sparse scan lines only ever inflate a neighbourhood's σ, so a low quantile
        (10 %) measures the noise, and the χ factor makes it unbiased on a clean surface. Where the
        sensor's position is known, the noise may also be the beam's (a laser's, a depth camera's):
        then a neighbourhood's normal noise is ``σ_beam·cos(incidence)`` and the grazing ones would
        fill the low quantile, so the larger of the two readings is taken — the normal noise read
        directly, or ``σ_beam`` (the same quantile of each σ over its cosine) times the cosines' RMS.
    spacing_mm : float, mm
        Median nearest-neighbour distance.
    """

    sigma_mm: float
    spacing_mm: float


@functools.lru_cache(maxsize=64)
def chi_square_quantile(probability: float, dof: int) -> float:
    """Quantile of the χ² distribution with ``dof`` degrees of freedom (pure Python, ~1e-12 relative).

    Wilson–Hilferty's normal approximation, then Newton steps on the regularised lower incomplete gamma
    function (its series). Avoids importing scipy.stats, which is slow to import (docs/metrology.md, "Speed
    notes"): the command line's start-up matters.
    """
    from statistics import NormalDist

    half = 0.5 * dof
    z = NormalDist().inv_cdf(probability)
    cube = 1.0 - 2.0 / (9.0 * dof) + z * math.sqrt(2.0 / (9.0 * dof))
    x = dof * cube**3 if cube > 0 else dof * 1e-3
    for _ in range(100):  # Newton on log x (robust in the lower tail); a handful suffice from Wilson–Hilferty
        t = 0.5 * x
        term = total = 1.0 / half  # P(a, t) = t^a e^-t / Γ(a) · Σ t^n / (a (a+1) … (a+n))
        n = 0
        while term > 1e-17 * total:
            n += 1
            term *= t / (half + n)
            total += term
        log_prefactor = half * math.log(t) - t - math.lgamma(half)
        cdf = math.exp(log_prefactor) * total
        density_times_x = math.exp(log_prefactor)  # x · d/dx P(a, x/2) = t^a e^-t / Γ(a)
        step = max(min((cdf - probability) / density_times_x, 1.0), -1.0)
        x *= math.exp(-step)
        if abs(step) < 1e-14:
            break
    return x


def estimate_noise(
    points,
    *,
    rng: np.random.Generator,
    neighbours: int = 20,
    queries: int | None = None,
    viewpoint_mm=None,
) -> NoiseEstimate:
    """Noise level and spacing of a cloud from local quadric fits on ``queries`` random neighbourhoods.

    Each neighbourhood is fitted with a quadric surface in its own PCA frame (height over the plane as a
    second-order polynomial), so a curved surface's sag — tens of µm on a sparse scan of a 40 mm cylinder,
    more than the noise of a good scanner — stays out of the residuals; their ``Σ d²`` has ``k − 6``
    degrees of freedom. :func:`_noise_sigma` turns them into the noise.

    Parameters
    ----------
    points : (s, 3) float, mm
        The cloud (usually the detection sample), at least ``neighbours`` points.
    rng : numpy.random.Generator
        Chooses the query points (same seed → same estimate).
    neighbours : int
        Neighbourhood size k, at least 8 (small: the quadric holds the surface inside, yet enough points
        beyond the quadric's six coefficients).
    queries : int or None
        Neighbourhoods measured. None: 5 % of the points, between 500 and 2000 (the 10 % quantile of 500
        is good to a few %, and the threshold it sets is checked against the detected surface's own
        residuals anyway).
    viewpoint_mm : (3,) float or None, mm
        The sensor's position (the frame of ``points``), where known: each neighbourhood's incidence
        then tells the beam's noise from the normal's (:func:`_noise_sigma`).

    Returns
    -------
    NoiseEstimate
        ``spacing_mm`` the median nearest-neighbour distance of the queried points.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] < neighbours:
        raise ValueError(f"points: {points.shape[0]} points cannot give {neighbours}-point neighbourhoods")
    if queries is None:
        queries = int(np.clip(_NOISE_QUERIES_PER_POINT * points.shape[0], 500, 2000))
    origin = points.mean(axis=0)  # precision: covariances of mm-sized patches far from the origin
    centred = points - origin
    chosen = rng.choice(points.shape[0], min(queries, points.shape[0]), replace=False)
    # The grid search gives a KD-tree's answers without importing scipy.spatial (~0.2 s of a fresh run).
    distances, index = nearest_neighbours(centred, centred[chosen], neighbours)
    patches = centred[index]
    patches -= patches.mean(axis=1, keepdims=True)
    scatter, normals = _quadric_scatter(patches)
    cosines = None
    if viewpoint_mm is not None:
        beams = np.asarray(viewpoint_mm, dtype=np.float64) - points[chosen]
        cosines = np.einsum("ij,ij->i", normals, beams) / np.maximum(np.linalg.norm(beams, axis=1), 1e-300)
    return NoiseEstimate(
        sigma_mm=_noise_sigma(scatter, neighbours, _QUADRIC_TERMS, cosines),
        spacing_mm=float(np.median(distances[:, 1])),
    )


_QUADRIC_TERMS = 6  # 1, u, v, u², uv, v²: the coefficients of a neighbourhood's height over its plane


def _quadric_scatter(patches) -> tuple[np.ndarray, np.ndarray]:
    """Residual ``Σ d²`` (mm², (m,)) of each centred neighbourhood (m, k, 3) about its least-squares quadric,
    and the neighbourhood's plane normal ((m, 3), either sign).

    The quadric is the height over the neighbourhood's PCA plane, ``w = c₀ + c₁u + c₂v + c₃u² + c₄uv +
    c₅v²``, fitted on scaled coordinates (a well-conditioned system at any patch size).
    """
    # Batched matrix products, not einsum (whose loops over these short axes run several times slower).
    _, frames = np.linalg.eigh(patches.transpose(0, 2, 1) @ patches)
    local = patches @ frames  # columns: w (smallest spread), then v, u
    w, v, u = local[..., 0], local[..., 1], local[..., 2]
    scale = np.maximum(np.sqrt(np.mean(u**2 + v**2, axis=1, keepdims=True)), 1e-300)
    u, v = u / scale, v / scale
    design = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)
    normal = design.transpose(0, 2, 1) @ design + 1e-12 * np.eye(_QUADRIC_TERMS)
    coefficients = np.linalg.solve(normal, np.einsum("nki,nk->ni", design, w)[..., None])[..., 0]
    residuals = w - np.einsum("nki,ni->nk", design, coefficients)
    return np.einsum("nk,nk->n", residuals, residuals), frames[:, :, 0]


def _noise_sigma(scatter, neighbours: int, terms: int = 3, cosines=None) -> float:
    """Noise σ (mm) from the residual scatter ``Σ d²`` (mm²) of k-point neighbourhoods about a fitted
    surface of ``terms`` coefficients (a plane: 3, a quadric: 6), and their incidence cosines where the
    sensor is known (see :class:`NoiseEstimate`).

    Each neighbourhood's ``σᵢ = sqrt(Σ d² / (k − terms))``; the normal noise is their 10th percentile over
    that of pure Gaussian noise (a χ with k − terms degrees of freedom). With ``cosines``, the beam's
    noise is the same quantile of ``σᵢ / |cos|`` (cosines floored at ``_MIN_INCIDENCE_COS``); along the
    normal it reads ``σ_beam · RMS(cos)``, the RMS the fit's residuals have. Noise along the normal makes
    the second reading the smaller (its head-on neighbourhoods fill the quantile), noise along the beam the
    first: the larger is the noise.
    """
    dof = neighbours - terms
    sigma = np.sqrt(np.maximum(np.asarray(scatter, dtype=np.float64), 0.0) / dof)
    gaussian_quantile = math.sqrt(chi_square_quantile(_NOISE_QUANTILE, dof) / dof)
    along_normal = float(np.quantile(sigma, _NOISE_QUANTILE) / gaussian_quantile)
    if cosines is None:
        return along_normal
    cosines = np.abs(np.asarray(cosines, dtype=np.float64))
    beam = float(np.quantile(sigma / np.maximum(cosines, _MIN_INCIDENCE_COS), _NOISE_QUANTILE))
    return max(along_normal, beam / gaussian_quantile * float(np.sqrt(np.mean(cosines**2))))


def noise_from_covariances(
    normals, covariances, neighbours: int = NORMAL_NEIGHBOURS, *, points=None, viewpoint_mm=None
) -> NoiseEstimate:
    """The :class:`NoiseEstimate` of the neighbourhoods that gave the normals, without another search.

    Parameters
    ----------
    normals : (s, 3) float
        Unit normals, the smallest-eigenvalue eigenvectors of ``covariances`` (either sign).
    covariances : (s, 3, 3) float, mm²
        Covariance (normalised by k) of each point's ``neighbours`` nearest points, itself included.
    neighbours : int
        k of those neighbourhoods.
    points : (s, 3) float or None, mm
        The points the neighbourhoods are centred on, and ...
    viewpoint_mm : (3,) float or None, mm
        ... the sensor's position (both or neither): the incidence of each neighbourhood.

    Returns
    -------
    NoiseEstimate
        ``sigma_mm`` as :func:`estimate_noise` over every neighbourhood, of a plane's residuals
        (``nᵀCn·k`` is the smallest scatter eigenvalue, so no eigen-solve is needed); ``spacing_mm``
        the median nearest-neighbour distance that a uniform (Poisson) sampling of the same density
        would have, from the in-plane spread ``T = trace − nᵀCn`` of the neighbourhoods: the k nearest
        fill a disc of area k/ρ with ``T = k / (2πρ)``, and the median nearest-neighbour distance is
        ``sqrt(ln 2 / (πρ))``. On a regular grid it reads about half the grid pitch; it only sets a
        floor far below the noise.
    """
    normals = np.asarray(normals, dtype=np.float64)
    covariances = np.asarray(covariances, dtype=np.float64)
    smallest = np.einsum("ni,nij,nj->n", normals, covariances, normals)
    in_plane = np.maximum(np.trace(covariances, axis1=1, axis2=2) - smallest, 0.0)
    spacing = math.sqrt(2.0 * math.log(2.0) * float(np.median(in_plane)) / neighbours)
    cosines = None
    if points is not None and viewpoint_mm is not None:
        beams = np.asarray(viewpoint_mm, dtype=np.float64) - np.asarray(points, dtype=np.float64)
        cosines = np.einsum("ij,ij->i", normals, beams) / np.maximum(np.linalg.norm(beams, axis=1), 1e-300)
    return NoiseEstimate(
        sigma_mm=_noise_sigma(neighbours * smallest, neighbours, cosines=cosines), spacing_mm=spacing
    )


MAD_TO_SIGMA = 1.4826  # σ of a Gaussian = 1.4826 · median absolute deviation
_ROBUST_SIGMA_POINTS = 200_000  # robust_sigma: MAD of an evenly strided share beyond this many


def robust_sigma(residuals) -> float:
    """σ of residuals from their median absolute deviation (MAD): robust to a minority of outliers, mm.

    Beyond ``_ROBUST_SIGMA_POINTS`` residuals an evenly strided share is used: the MAD of 200k points is
    already good to 0.2 %, and two medians of a million values would cost more than a Gauss–Newton step.
    """
    residuals = np.asarray(residuals, dtype=np.float64)
    if residuals.size > 2 * _ROBUST_SIGMA_POINTS:
        residuals = residuals[:: residuals.size // _ROBUST_SIGMA_POINTS]
    deviations = np.abs(residuals - _bracketed_median(residuals))
    return float(MAD_TO_SIGMA * _bracketed_median(deviations))


_BRACKET_MIN_POINTS = 20_000  # _bracketed_median: np.median itself below this many values
_BRACKET_SAMPLE = 4096  # ... and the strided sample that brackets the middle above it


def _bracketed_median(values: np.ndarray):
    """``np.median(values)`` (1-D float), bit for bit, without partitioning every value.

    A strided sample's quantiles a few of its rank errors either side of the middle bracket the median;
    three comparisons count and gather the values between them, and only those are partitioned. The
    middle one or two values are the same order statistics either way, averaged by the same
    ``np.mean``; a bracket that misses (or a NaN, which the counts then leave out) takes ``np.median``.
    """
    size = values.size
    if size < _BRACKET_MIN_POINTS:
        return np.median(values)
    sample = np.sort(values[:: size // _BRACKET_SAMPLE])
    half_width = 2 * int(math.sqrt(sample.size)) + 1  # ±4 standard errors of the sample median's rank
    low = sample[max(sample.size // 2 - half_width, 0)]
    high = sample[min(sample.size // 2 + half_width, sample.size - 1)]
    below = int(np.count_nonzero(values < low))
    above = int(np.count_nonzero(values > high))
    first, last = (size - 1) // 2 - below, size // 2 - below  # the middle ranks among those inside
    if first < 0 or last >= size - below - above:
        return np.median(values)
    inside = values[(values >= low) & (values <= high)]
    if inside.size != size - below - above:
        return np.median(values)  # a NaN is none of below, above or inside
    middle = np.partition(inside, [first, last])
    return np.mean(middle[first : last + 1])


#: A coordinate is quantised when at most this share of its values are distinct ...
_QUANTISED_DISTINCT_SHARE = 0.5
#: ... and this share of them lie on one lattice of step q (within 1e-6 q).
_QUANTISED_ON_LATTICE = 0.99


def quantisation_sigma(points) -> float:
    """The noise floor of quantised coordinates, ``q/√12`` (mm): 0 where no coordinate is quantised.

    A consumer depth camera reports depth in steps (1 mm, say): its points sit on terraces whose local
    neighbourhoods are flat, so the neighbourhood noise says nothing of the surface between the steps,
    while the rounding itself is a uniform error of standard deviation q/√12 (GUM F.2.2.1). A coordinate is
    quantised when few of its values are distinct and nearly all lie on one lattice; q is the commonest
    step between its distinct values. The largest floor of the three coordinates is returned.

    Parameters
    ----------
    points : (n, 3) float, mm
        The cloud in its sensor's frame (the frame the file gives).
    """
    points = np.asarray(points, dtype=np.float64)
    floor = 0.0
    for column in points.T:
        most = _QUANTISED_DISTINCT_SHARE * column.size
        # More than that many distinct values in part of the column are more in all of it, and so are as
        # many distinct single-precision roundings of them (rounding merges values, never parts them): a
        # scan's noisy column shows it in a little over half its values, for under a third of a full sort.
        head = column[: int(most) + 1 + column.size // 20].astype(np.float32)
        if head.size < column.size and np.count_nonzero(_first_of_equals(np.sort(head))) > most:
            continue
        ordered = np.sort(column)
        new = _first_of_equals(ordered)
        n_distinct = int(np.count_nonzero(new))
        if n_distinct < 3 or n_distinct > most:
            continue
        distinct = ordered[new]  # np.unique(column) of a finite column (a Cloud holds no NaN)
        steps = np.diff(distinct)
        step = float(np.median(steps))
        if not step > 0.0:
            continue
        phase = (column - distinct[0]) / step
        on_lattice = np.abs(phase - np.round(phase)) <= 1e-6
        if np.mean(on_lattice) >= _QUANTISED_ON_LATTICE:
            floor = max(floor, step / math.sqrt(12.0))
    return floor


def _first_of_equals(ordered: np.ndarray) -> np.ndarray:
    """Mask (n,) of the sorted values that differ from the one before: the first of each run of equals."""
    new = np.empty(ordered.size, dtype=bool)
    new[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=new[1:])
    return new


def facet_sigma(facet_mm: float | None, radius_mm: float) -> float:
    """The noise floor of a mesh's flat facets on a cylinder of ``radius_mm`` (mm): 0 without facets.

    A chord of width w sags ``s = w²/(8r)`` below its arc; about its mean, the sag profile
    ``s(1 − (2x/w)²)`` has RMS ``s·√(4/45) ≈ 0.30 s`` — what a noise-free faceted mesh leaves in the
    residuals (a 256-facet 40 mm cylinder: s = 3.0 µm, RMS 0.9 µm), and what its flat neighbourhoods'
    measured noise (zero) cannot see.
    """
    if facet_mm is None or not facet_mm > 0.0 or not radius_mm > 0.0:
        return 0.0
    return math.sqrt(4.0 / 45.0) * facet_mm**2 / (8.0 * radius_mm)
