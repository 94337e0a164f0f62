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

#: _noise_sigma: neighbourhoods whose plane-fit variance exceeds the median's by more than pure Gaussian
#: noise's 99th percentile does (edges, clutter, mixed pixels) are left out of the mean.
_NOISE_CUT_PROBABILITY = 0.99
_NOISE_QUERIES_PER_POINT = 0.05  # estimate_noise: neighbourhoods measured per point (at least 500)


@dataclass(frozen=True)
class NoiseEstimate:
    """Noise level and point spacing measured on a cloud itself (no scanner data sheet needed).

    Attributes
    ----------
    sigma_mm : float, mm
        Noise along the surface normal: the RMS of the per-neighbourhood σ (the residuals about a local
        quadric, :func:`estimate_noise`, or a local plane, :func:`noise_from_covariances`), over the
        neighbourhoods that hold one clean surface (:func:`_noise_sigma`). The RMS, because the fit's
        residuals have it: on a one-sided laser view the noise is along the beam and its normal part
        ``σ·cos(incidence)`` varies across the view (a low quantile reads the grazing points' share).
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
    points, *, rng: np.random.Generator, neighbours: int = 20, queries: int | None = None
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
        Neighbourhoods measured. None: 5 % of the points, between 500 and 2000 (a truncated mean of 500
        is good to a few %, and the threshold it sets is checked against the detected surface's own
        residuals anyway).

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
    return NoiseEstimate(
        sigma_mm=_noise_sigma(_quadric_scatter(patches), neighbours, _QUADRIC_TERMS),
        spacing_mm=float(np.median(distances[:, 1])),
    )


_QUADRIC_TERMS = 6  # 1, u, v, u², uv, v²: the coefficients of a neighbourhood's height over its plane


def _quadric_scatter(patches) -> np.ndarray:
    """Residual ``Σ d²`` (mm²) of each centred neighbourhood (m, k, 3) about its least-squares quadric.

    The quadric is the height over the neighbourhood's PCA plane, ``w = c₀ + c₁u + c₂v + c₃u² + c₄uv +
    c₅v²``, fitted on scaled coordinates (a well-conditioned system at any patch size).
    """
    _, frames = np.linalg.eigh(np.einsum("nki,nkj->nij", patches, patches))
    local = np.einsum("nki,nij->nkj", patches, frames)  # columns: w (smallest spread), then v, u
    w, v, u = local[..., 0], local[..., 1], local[..., 2]
    scale = np.maximum(np.sqrt(np.mean(u**2 + v**2, axis=1, keepdims=True)), 1e-300)
    u, v = u / scale, v / scale
    design = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)
    normal = np.einsum("nki,nkj->nij", design, design) + 1e-12 * np.eye(_QUADRIC_TERMS)
    coefficients = np.linalg.solve(normal, np.einsum("nki,nk->ni", design, w)[..., None])[..., 0]
    residuals = w - np.einsum("nki,ni->nk", design, coefficients)
    return np.einsum("nk,nk->n", residuals, residuals)


def _noise_sigma(smallest_scatter, neighbours: int, terms: int = 3) -> float:
    """Noise σ (mm) from the residual scatter ``Σ d²`` (mm²) of k-point neighbourhoods about a fitted
    surface of ``terms`` coefficients (a plane: 3, a quadric: 6).

    The RMS of the per-neighbourhood σ over the neighbourhoods that hold one surface: each variance
    ``v = Σ d² / (k − terms)``; those above ``c · median(v)`` — ``c`` the ratio of the 99th percentile
    of a χ² with k − terms degrees of freedom to its median — are edges, clutter or mixed pixels
    and left out; the mean of the rest, divided by the same truncated mean of pure Gaussian noise (so it
    is unbiased on a clean surface), is σ². A mean, not a low quantile: a one-sided laser view's noise is
    along the beam, its normal part ``σ·cos(incidence)`` varies over the view, and the fit's residuals
    have its RMS, which a low quantile (the grazing points') reads several times too small.
    """
    dof = neighbours - terms
    variance = np.maximum(np.asarray(smallest_scatter, dtype=np.float64), 0.0) / dof
    median_chi2 = chi_square_quantile(0.5, dof)
    cut_chi2 = chi_square_quantile(_NOISE_CUT_PROBABILITY, dof)
    median = float(np.median(variance))
    if not median > 0.0:  # most neighbourhoods exactly flat (exact geometry, quantised terraces): the
        return 0.0  # floors of the data's resolution stand in (quantisation_sigma, facet_sigma, spacing)
    kept = variance[variance <= median * cut_chi2 / median_chi2]
    return float(math.sqrt(np.mean(kept) / _truncated_chi2_mean(dof, cut_chi2)))


def _truncated_chi2_mean(dof: int, cut_chi2: float) -> float:
    """``E[X / dof | X ≤ cut]`` for X a χ² with ``dof`` degrees of freedom: ``P(dof/2 + 1, t) / P(dof/2, t)``,
    ``t = cut / 2``, with ``P(a + 1, t) = P(a, t) − tᵃ e⁻ᵗ / Γ(a + 1)``."""
    half, t = 0.5 * dof, 0.5 * cut_chi2
    lower = _regularised_lower_gamma(half, t)
    upper_term = math.exp(half * math.log(t) - t - math.lgamma(half + 1.0))
    return (lower - upper_term) / lower


def _regularised_lower_gamma(a: float, t: float) -> float:
    """``P(a, t)`` by its series ``tᵃ e⁻ᵗ / Γ(a) · Σ tⁿ / (a (a+1) … (a+n))``."""
    term = total = 1.0 / a
    n = 0
    while term > 1e-17 * total:
        n += 1
        term *= t / (a + n)
        total += term
    return math.exp(a * math.log(t) - t - math.lgamma(a)) * total


def noise_from_covariances(normals, covariances, neighbours: int = NORMAL_NEIGHBOURS) -> NoiseEstimate:
    """The :class:`NoiseEstimate` of the neighbourhoods that gave the normals, without another search.

    Parameters
    ----------
    normals : (s, 3) float
        Unit normals, the smallest-eigenvalue eigenvectors of ``covariances`` (either sign).
    covariances : (s, 3, 3) float, mm²
        Covariance (normalised by k) of each point's ``neighbours`` nearest points, itself included.
    neighbours : int
        k of those neighbourhoods.

    Returns
    -------
    NoiseEstimate
        ``sigma_mm`` as :func:`estimate_noise` over every neighbourhood (``nᵀCn·k`` is the smallest
        scatter eigenvalue, so no eigen-solve is needed); ``spacing_mm`` the median nearest-neighbour
        distance that a uniform (Poisson) sampling of the same density would have, from the in-plane
        spread ``T = trace − nᵀCn`` of the neighbourhoods: the k nearest fill a disc of area k/ρ with
        ``T = k / (2πρ)``, and the median nearest-neighbour distance is ``sqrt(ln 2 / (πρ))``. On a
        regular grid it reads about half the grid pitch; it only sets a floor far below the noise.
    """
    normals = np.asarray(normals, dtype=np.float64)
    covariances = np.asarray(covariances, dtype=np.float64)
    smallest = np.einsum("ni,nij,nj->n", normals, covariances, normals)
    in_plane = np.maximum(np.trace(covariances, axis1=1, axis2=2) - smallest, 0.0)
    spacing = math.sqrt(2.0 * math.log(2.0) * float(np.median(in_plane)) / neighbours)
    return NoiseEstimate(sigma_mm=_noise_sigma(neighbours * smallest, neighbours), spacing_mm=spacing)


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
    return float(MAD_TO_SIGMA * np.median(np.abs(residuals - np.median(residuals))))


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
        distinct = np.unique(column)
        if distinct.size < 3 or distinct.size > _QUANTISED_DISTINCT_SHARE * column.size:
            continue
        steps = np.diff(distinct)
        step = float(np.median(steps))
        if not step > 0.0:
            continue
        phase = (column - distinct[0]) / step
        on_lattice = np.abs(phase - np.round(phase)) <= 1e-6
        if np.mean(on_lattice) >= _QUANTISED_ON_LATTICE:
            floor = max(floor, step / math.sqrt(12.0))
    return floor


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
