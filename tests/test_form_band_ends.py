"""Nothing beside the band in the estimate (issue 22, item 1): a face's, a chamfer's or an O-ring's points
inside the trimming band at a run's end are left out; a band whose density varies along it loses nothing."""

from __future__ import annotations

import numpy as np

from metrology.fitting.band_ends import beside_the_band
from metrology.fitting.fit import fit_cylinder

NOISE_MM = 0.02


def _band(rng, n, density_ramp: bool):
    """Axial positions over 24 mm (uniform, or falling tenfold along the band as a ray-cast scan's does)
    and pure-noise residuals."""
    if density_ramp:
        axial = 24.0 * (1.0 - np.sqrt(1.0 - 0.99 * rng.random(n)))  # density ∝ 1 − 0.99·s/24-ish
    else:
        axial = rng.uniform(0.0, 24.0, n)
    return axial, rng.normal(0.0, NOISE_MM, n)


def test_a_band_of_noise_alone_loses_nothing_whatever_its_density():
    rng = np.random.default_rng(1)
    for ramp in (False, True):
        axial, residuals = _band(rng, 20_000, ramp)
        steps = np.zeros(axial.size, dtype=int)
        assert np.count_nonzero(beside_the_band(axial, residuals, steps)) < 0.002 * axial.size


def test_one_sided_points_at_a_runs_end_and_a_gaps_edge_are_beside_the_band():
    rng = np.random.default_rng(2)
    axial, residuals = _band(rng, 20_000, density_ramp=False)
    keep = np.abs(axial - 12.0) > 0.8  # a groove: two runs
    axial, residuals = axial[keep], residuals[keep]
    # An O-ring's flank at the groove's edge and a chamfer at the band's end: 60 µm proud, 0.1 mm wide.
    flank = rng.uniform(12.7, 12.8, 300)
    chamfer = rng.uniform(23.9, 24.0, 300)
    axial = np.concatenate([axial, flank, chamfer])
    residuals = np.concatenate([residuals, 0.06 + rng.normal(0, NOISE_MM, 600)])
    beside = beside_the_band(axial, residuals, np.zeros(axial.size, dtype=int))
    assert beside[-600:].mean() > 0.9  # the flank's and the chamfer's points
    assert beside[:-600].mean() < 0.01  # hardly any of the band's own
    assert not beside[(axial > 2.0) & (axial < 11.0)].any()  # never the inside of a run


def _spigot(ring_points: int):
    """A 120° view of a 39.8 mm spigot whose two O-rings stand 0.3 mm proud (their caps' flanks run into
    the trimming band beside each groove); the band's own points the same whatever ``ring_points``."""
    rng = np.random.default_rng(0)
    z = rng.uniform(-25.0, -0.6, 20_000)
    z = z[(np.abs(z + 8.0) > 0.79) & (np.abs(z + 17.0) > 0.79)]
    radius = 39.8 + rng.normal(0.0, NOISE_MM, z.size)
    psi = rng.uniform(-np.radians(41.4), np.radians(41.4), ring_points)
    z = np.concatenate([z, np.where(np.arange(ring_points) % 2, -8.0, -17.0) + 1.2 * np.sin(psi)])
    radius = np.concatenate([radius, 38.9 + 1.2 * np.cos(psi) + rng.normal(0.0, NOISE_MM, ring_points)])
    phi = np.radians(120.0) * (rng.random(z.size) - 0.5)
    return np.column_stack([radius * np.cos(phi), radius * np.sin(phi), z])


def test_o_ring_flanks_in_the_band_add_no_form_to_an_ideal_spigot():
    bare = fit_cylinder(_spigot(0), nominal_radius_mm=39.8, form_prior_mm=0.02)
    ringed = fit_cylinder(_spigot(6000), nominal_radius_mm=39.8, form_prior_mm=0.02)
    assert abs(ringed.cylinder.radius - 39.8) < 3.0 * ringed.sigma_radius_mm
    # With the flanks' points in the estimate this noise realisation reads 9.2 µm (5.9 µm without them,
    # 4.9 µm with no rings at all).
    assert ringed.cylindricity_mm < 1.5 * bare.cylindricity_mm + 0.001
