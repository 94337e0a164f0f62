"""The refinement's cheaper passes give the bits of the plain ones: the MAD σ beside two np.median calls, the
normals' test block by block beside one pass, a stepped Jacobian's radius columns, a deferred covariance."""

from __future__ import annotations

import numpy as np
import pytest

from metrology.fitting.coaxial import linearise
from metrology.fitting.geometry import BLOCK_POINTS, Cylinder, angles_around_axis, normals_radial
from metrology.fitting.noise import MAD_TO_SIGMA, robust_sigma
from metrology.fitting.trimming import trimmed_fit


def _plain_robust_sigma(residuals) -> float:
    """robust_sigma as two np.median calls (its strided share beyond 400k values included)."""
    residuals = np.asarray(residuals, dtype=np.float64)
    if residuals.size > 400_000:
        residuals = residuals[:: residuals.size // 200_000]
    return float(MAD_TO_SIGMA * np.median(np.abs(residuals - np.median(residuals))))


@pytest.mark.parametrize("size", [19_999, 20_000, 20_001, 64_000, 250_001, 450_000])
@pytest.mark.parametrize("kind", ["normal", "sorted", "ties", "skewed", "half_zero", "periodic"])
def test_robust_sigma_is_the_two_medians_bit_for_bit(size, kind):
    rng = np.random.default_rng(size)
    values = {
        "normal": lambda: rng.normal(0.0, 0.01, size),
        "sorted": lambda: np.sort(rng.normal(0.0, 0.01, size)),  # a strided sample of ordered values
        "ties": lambda: np.round(rng.normal(0.0, 3.0, size)),
        "skewed": lambda: rng.exponential(0.01, size) - 0.002,
        "half_zero": lambda: np.concatenate([np.zeros(size // 2), rng.normal(0.0, 1.0, size - size // 2)]),
        "periodic": lambda: np.where(np.arange(size) % 1000 < 500, 1.0, -1.0) * rng.random(size),
    }[kind]()
    assert robust_sigma(values) == _plain_robust_sigma(values)


def test_robust_sigma_of_residuals_with_a_nan_is_nan_as_np_median_says():
    values = np.random.default_rng(1).normal(0.0, 0.01, 100_000)
    values[12_345] = np.nan
    assert np.isnan(robust_sigma(values)) and np.isnan(_plain_robust_sigma(values))


def test_normals_radial_block_by_block_is_one_pass():
    rng = np.random.default_rng(2)
    n = 2 * BLOCK_POINTS + 123
    angle, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 30, n)
    points = np.column_stack([40 * np.cos(angle), 40 * np.sin(angle), z]) + rng.normal(0, 0.01, (n, 3))
    normals = np.column_stack([np.cos(angle), np.sin(angle), np.zeros(n)]) + rng.normal(0, 0.3, (n, 3))
    cylinder = Cylinder([0.1, -0.2, 0.0], [0.01, 0.0, 1.0], 40.0)
    whole = normals_radial(points, normals, cylinder, 0.94)
    # The same test on pieces of other sizes (each one block): the bits do not depend on the blocks.
    pieces = np.concatenate(
        [normals_radial(points[s:e], normals[s:e], cylinder, 0.94) for s, e in [(0, 1000), (1000, n)]]
    )
    offsets = points - cylinder.point
    radial = offsets - np.outer(offsets @ cylinder.direction, cylinder.direction)
    plain = np.abs(np.einsum("ij,ij->i", normals, radial)) > 0.94 * np.linalg.norm(radial, axis=1)
    assert 0.2 * n < np.count_nonzero(whole) < 0.99 * n  # some normals tilted beyond the tolerance
    assert np.array_equal(whole, pieces) and np.array_equal(whole, plain)


def _stepped_points(n=6000, seed=3):
    """A two-step spigot (r 40 mm for z > 0, r 35 mm below), 10 µm of noise, with each point's step."""
    rng = np.random.default_rng(seed)
    angle, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(-20, 20, n)
    step_of = (z < 0).astype(np.int64)
    radius = np.where(step_of == 0, 40.0, 35.0) + rng.normal(0, 0.01, n)
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle), z]), step_of


def test_a_stepped_jacobians_radius_columns_are_minus_one_on_its_step_and_plus_zero_elsewhere():
    points, step_of = _stepped_points()
    radii = np.array([40.0, 35.0])
    state = linearise(points, step_of, np.zeros(3), np.array([0.0, 0.0, 1.0]), radii)
    columns = state.jacobian[:, 4:]
    expected = np.where(step_of[:, None] == np.arange(2)[None, :], -1.0, 0.0)
    assert np.array_equal(columns, expected) and not np.any(np.signbit(columns[expected == 0.0]))
    given = linearise(points, step_of, np.zeros(3), np.array([0.0, 0.0, 1.0]), radii, radius_columns=expected)
    assert np.array_equal(given.jacobian, state.jacobian) and np.array_equal(given.residuals, state.residuals)


def test_a_deferred_covariance_is_the_one_worked_out_at_once():
    points, _ = _stepped_points()
    start = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 40.0)
    options = dict(initial_threshold_mm=0.1, initial_radii=[40.0, 35.0])
    deferred = trimmed_fit(points, start, covariance=False, **options)
    assert deferred.solution.covariance is None
    at_once = trimmed_fit(points, start, **options)
    assert np.array_equal(deferred.with_covariance().solution.covariance, at_once.solution.covariance)
    assert np.all(np.isfinite(at_once.solution.covariance)) and at_once.with_covariance() is at_once
    # Each point sits on the step it was drawn on: the nearer radius, step by step.
    assert np.array_equal(at_once.step_of, (points[at_once.inlier_index, 2] < 0).astype(np.int64))


def test_angles_around_the_axis_are_np_mods_bit_for_bit():
    rng = np.random.default_rng(4)
    points = rng.normal(0.0, 10.0, (5000, 3))
    points[:10, 1] = 0.0  # on the +u half-line: 0°
    points[10:20, 1], points[10:20, 0] = -0.0, -3.0  # on the −u half-line with a −0 component: 180°
    points[20:30, :2] = -0.0  # on the axis itself
    cylinder = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 5.0)
    radial = points[:, :2] @ cylinder.basis()[:, :2].T
    plain = np.mod(np.degrees(np.arctan2(radial[:, 1], radial[:, 0])), 360.0)
    angles = angles_around_axis(points, cylinder)
    assert np.array_equal(angles, plain) and np.array_equal(np.signbit(angles), np.signbit(plain))
    assert np.all((angles >= 0.0) & (angles < 360.0))
