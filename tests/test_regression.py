"""Metrology regression on synthetic scans with known truth.

The simulator casts rays at CAD-like meshes of both parts (grooves, O-rings, chamfers, faces, outer wall),
with noise along the beam, incidence dropout and mixed pixels; the pipeline must recover the truth.
Targets at 20 µm noise: d_a and d_b within 5 µm, θ within 0.005°; tolerances grow with the noise.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED_DATA, ideal_parts_profile
from table_plane import dominant_plane_normal

from metrology.measure import measure_pair
from metrology.synthetic.simulate import make_scans, write_pair

CASES = [
    # noise mm, arc deg, stray fraction, units, fixture plane
    pytest.param(0.005, 360.0, 0.0, "mm", False, id="5um-full"),
    pytest.param(0.02, 360.0, 0.0, "m", False, id="20um-full-metres"),
    pytest.param(0.02, 120.0, 0.0, "mm", False, id="20um-120deg"),
    pytest.param(0.02, 360.0, 0.25, "mm", True, id="20um-25pct-stray-fixture"),
    pytest.param(0.02, 180.0, 0.10, "m", True, id="20um-180deg-10pct-metres"),
    pytest.param(0.05, 360.0, 0.10, "mm", False, id="50um-full-10pct"),
]


@pytest.mark.parametrize("noise_mm,arc_deg,stray,units,fixture", CASES)
def test_pose_recovered_within_tolerance(tmp_path, noise_mm, arc_deg, stray, units, fixture):
    pair = make_scans(
        d_a_mm=0.12,
        theta_deg=0.07,
        offset_direction_deg=-65.0,
        noise_mm=noise_mm,
        arc_deg=arc_deg,
        outlier_fraction=stray,
        fixture_plane=fixture,
        units=units,
        points_per_part=25_000,
        seed=int(1000 * noise_mm + arc_deg + 100 * stray),
    )
    paths = write_pair(pair, tmp_path)
    truth = pair.truth
    # The simulator's parts are ideal, declared so (the allowance for unseen form: test_unseen_form.py).
    m = measure_pair(str(paths.inner), str(paths.outer), units=units, seed=0, profile=ideal_parts_profile())
    scale = max(1.0, noise_mm / 0.02)
    assert abs(m.pose.d_a_mm - truth["d_a_mm"]) < 0.005 * scale
    assert abs(m.pose.d_b_mm - truth["d_b_mm"]) < 0.005 * scale
    assert abs(m.pose.theta_deg - truth["theta_deg"]) < 0.005 * scale
    assert abs(m.inner_fit.cylinder.radius - truth["inner"]["radius_mm"]) < 0.005 * scale
    assert abs(m.outer_fit.cylinder.radius - truth["outer"]["radius_mm"]) < 0.005 * scale
    # The reported standard errors are in proportion to the actual errors (not zero, not wildly off).
    assert 0 < m.pose.sigma_d_a_mm < 0.005 * scale


@pytest.mark.skipif(
    not (SHARED_DATA / "table_scene_mug_stereo_textured.pcd").exists(), reason="../shared/data is absent"
)
def test_finds_the_mug_in_a_real_stereo_scan():
    """PCL's mug-on-a-table scan: told only 'radius about 40 mm, metres', the fit must find the mug's body
    among the table plane (which dominates) and the clutter: a ~4 cm cylinder standing on the table."""
    from metrology.fitting.fit import fit_cylinder
    from metrology.reading.io import read_cloud

    cloud = read_cloud(str(SHARED_DATA / "table_scene_mug_stereo_textured.pcd"), units="m")
    fit = fit_cylinder(cloud, nominal_radius_mm=40.0, radius_tolerance_mm=10.0, seed=0)
    assert 30.0 < fit.cylinder.radius < 50.0
    assert fit.n_inliers > 1000 and fit.rms_residual_mm < 3.0
    # Independent check: the mug stands on the table, so its axis is parallel to the table's normal.
    # The table is the dominant plane: the smallest principal direction of the points near the median depth
    # row band is noisy, so fit it robustly with a few RANSAC trials of our own.
    points = cloud.points
    best_normal = dominant_plane_normal(points, band_mm=5.0)
    cos_angle = abs(float(fit.cylinder.direction @ best_normal))
    assert cos_angle > np.cos(np.radians(10.0)), np.degrees(np.arccos(cos_angle))
