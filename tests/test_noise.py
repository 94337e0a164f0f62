"""The cloud's own noise (metrology.fitting.noise) against a generator whose noise is known: a station's
laser views (:mod:`laser_views`, noise along the beam or along the normal), head-on and grazing."""

from __future__ import annotations

import math

import laser_views as lv
import numpy as np
import pytest

from metrology.fitting.noise import estimate_noise, noise_from_covariances, quantisation_sigma
from metrology.reading.normals import normals_and_covariances


@pytest.fixture(scope="module")
def pair():
    return lv.make_pair(5, density_per_mm2=3.0)


def both_estimates(view) -> tuple[float, float]:
    """The view's noise as the views' reader measures it (quadrics, k = 20) and as the fit's detection
    sample does (the covariances of the normals' 8-point planes), each told the view's sensor."""
    centre = view.points_mm.mean(axis=0)
    centred, sensor = view.points_mm - centre, view.viewpoint_mm - centre
    quadric = estimate_noise(centred, rng=np.random.default_rng(0), viewpoint_mm=sensor).sigma_mm
    normals, covariances = normals_and_covariances(centred, sensor)
    planes = noise_from_covariances(normals, covariances, points=centred, viewpoint_mm=sensor)
    return quadric, planes.sigma_mm


@pytest.mark.parametrize(
    "where",
    [
        dict(),  # level with the spigots, 260 mm off: head-on in the middle, grazing at the window's ends
        dict(range_mm=60.0, axial_mm=40.0),  # close and ahead of the leading face: grazing everywhere
    ],
    ids=["head-on", "grazing"],
)
@pytest.mark.parametrize("arc_deg", [150.0, 200.0])
def test_noise_along_the_beam_is_read_at_the_rms_the_residuals_have(pair, where, arc_deg):
    # Area-uniform points (a grazing band as dense as a head-on one) and 20 µm along each beam: the normal
    # part σ·cos(incidence) spans 3.5 µm to 20 µm over one view; its RMS is what the fit's residuals show.
    view = lv.views(pair, "inner", seed=5, sampling="area", arc_deg=arc_deg, strays=0.02, **where)[0]
    for estimate in both_estimates(view):
        assert estimate == pytest.approx(view.normal_noise_mm, rel=0.15), (estimate, view.normal_noise_mm)


def test_noise_along_the_normal_is_read_as_it_is(pair):
    view = lv.views(pair, "inner", seed=6, noise_along="normal", noise_mm=0.01, strays=0.05)[0]
    for estimate in both_estimates(view):
        assert estimate == pytest.approx(0.01, rel=0.15)


def test_a_sparse_scan_of_a_curved_surface_is_not_read_as_noisy():
    # 1 point per mm² on a 40 mm cylinder with 5 µm of noise: a 20-point plane would sag ~20 µm.
    rng = np.random.default_rng(3)
    phi, z = rng.uniform(0.0, 2.6, 8000), rng.uniform(0.0, 100.0, 8000)
    radius = 40.0 + rng.normal(0.0, 0.005, phi.size)
    points = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), z])
    assert estimate_noise(points, rng=rng).sigma_mm == pytest.approx(0.005, rel=0.15)


def test_clutter_and_edges_stay_out_of_the_noise():
    # A plane of 20 µm noise with strays through its box, and a second plane at 90° meeting it (an edge).
    rng = np.random.default_rng(4)
    xy = rng.uniform(0.0, 60.0, (12_000, 2))
    plane = np.column_stack([xy, rng.normal(0.0, 0.02, xy.shape[0])])
    wall = np.column_stack([xy[:4000, 0], rng.normal(0.0, 0.02, 4000), 0.5 * xy[:4000, 1]])
    strays = rng.uniform([0.0, 0.0, -30.0], [60.0, 60.0, 30.0], (2_000, 3))  # 1 in 10 neighbourhoods
    estimate = estimate_noise(np.concatenate([plane, wall, strays]), rng=rng).sigma_mm
    assert estimate == pytest.approx(0.02, rel=0.12)


def test_exact_geometry_reads_no_noise():
    rng = np.random.default_rng(5)
    phi, z = rng.uniform(0.0, 2 * math.pi, 5000), rng.uniform(0.0, 50.0, 5000)
    points = np.column_stack([40.0 * np.cos(phi), 40.0 * np.sin(phi), z])
    estimate = estimate_noise(points, rng=rng)
    assert estimate.sigma_mm < 1e-4 * estimate.spacing_mm


def test_quantised_depth_reads_its_step_whichever_part_of_the_column_repeats():
    """The rounding floor q/√12 of the one quantised coordinate; none for noisy ones, including a column
    whose first values are all distinct while the rest repeat (its distinct share decides, not its start)."""
    rng = np.random.default_rng(3)
    n = 4000
    noisy = rng.normal(0.0, 5.0, n)
    depth = np.round(rng.uniform(100.0, 140.0, n) / 0.5) * 0.5 - 0.25  # 0.5 mm steps, each repeated
    assert quantisation_sigma(np.column_stack([noisy, noisy[::-1], depth])) == pytest.approx(
        0.5 / math.sqrt(12)
    )
    assert quantisation_sigma(np.column_stack([noisy, noisy, noisy])) == 0.0
    # Distinct for the first 60 % of the rows, then one value: more than half distinct, no lattice.
    head_distinct = np.concatenate([noisy[: int(0.6 * n)], np.full(n - int(0.6 * n), 7.0)])
    assert quantisation_sigma(np.column_stack([noisy, noisy, head_distinct])) == 0.0
    # Repeated first, distinct at the end: the same lattice still holds for 99 % of the rows.
    late = depth.copy()
    late[-5:] += rng.uniform(0.01, 0.2, 5)
    assert quantisation_sigma(np.column_stack([noisy, noisy, late])) == pytest.approx(0.5 / math.sqrt(12))
