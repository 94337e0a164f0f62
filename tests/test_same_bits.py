"""The shortcuts taken for speed give the very numbers of the plain computations they replace."""

import dataclasses

import numpy as np
import pytest

from metrology.fitting.geometry import Cylinder, normals_radial
from metrology.reading.io import read_cloud, write_ply


def _plain_normals_radial(points, normals, cylinder, cos_tolerance):
    offsets = points - cylinder.point
    radial = offsets - (offsets @ cylinder.direction)[:, None] * cylinder.direction
    distance = np.maximum(np.linalg.norm(radial, axis=1), 1e-300)
    return np.abs(np.einsum("ij,ij->i", normals, radial)) > cos_tolerance * distance


@pytest.mark.parametrize("n_points", [1, 7, 1000, 20_001])
def test_the_radial_normal_test_is_the_plain_one(n_points):
    rng = np.random.default_rng(n_points)
    cylinder = Cylinder(rng.normal(size=3), rng.normal(size=3), 40.0)
    points = rng.normal(scale=40.0, size=(n_points, 3))
    normals = rng.normal(size=(n_points, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    for cos_tolerance in (0.5, 0.94, 0.999):
        expected = _plain_normals_radial(points, normals, cylinder, cos_tolerance)
        assert np.array_equal(normals_radial(points, normals, cylinder, cos_tolerance), expected)


def test_a_read_clouds_mean_is_its_points_mean(tmp_path):
    rng = np.random.default_rng(4)
    path = tmp_path / "part.ply"
    write_ply(path, rng.normal(loc=(1e3, -2e3, 5e2), scale=30.0, size=(5_000, 3)))
    cloud = read_cloud(path)
    assert np.array_equal(cloud.centroid, cloud.points.mean(axis=0))
    moved = dataclasses.replace(cloud, points=cloud.points[::2] + 1.0)
    assert np.array_equal(moved.centroid, moved.points.mean(axis=0))  # its own, not the read one's
