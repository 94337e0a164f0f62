"""Real scenes measured, not refused (issue 23, item 3): the one-part rule refuses only a second surface
that is there, quantised depth is judged against its steps, exact geometry fits, and every refusal names
what would change it. The real frames are the shared data's (README reference values); the rest is made
here, with its truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cli_runner import run_oring
from conftest import REPO
from table_plane import dominant_plane_normal

from metrology.fitting.fit import fit_cylinder
from metrology.reading.io import InputError, read_cloud, write_ply

SHARED_DATA = REPO.parent / "shared" / "data"
MUG = SHARED_DATA / "table_scene_mug_stereo_textured.pcd"
LEARN43 = SHARED_DATA / "mosd_learn43.pcd"
LEARN43_TABLE_NORMAL = np.array([0.0054, -0.8286, -0.5599])  # the data README's


def _shared(path: Path):
    if not path.exists():
        pytest.skip(f"{path} is absent")
    return read_cloud(path, units="m")


def _table_normal(points: np.ndarray) -> np.ndarray:
    """The dominant plane's normal (the table fills most of a tabletop frame)."""
    return dominant_plane_normal(points, band_mm=3.0)


def _tilt_deg(direction, normal) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(np.asarray(direction) @ normal)))))


def _quantised(cloud, step_mm: float, path: Path) -> Path:
    """The cloud with its depth (z, the camera frame's) rounded to ``step_mm``, as a consumer RGB-D camera
    reports it."""
    points = np.array(cloud.points)
    points[:, 2] = np.round(points[:, 2] / step_mm) * step_mm
    write_ply(path, points, viewpoint=cloud.viewpoint, comments=("units mm",))
    return path


@pytest.fixture(scope="module")
def mug():
    cloud = _shared(MUG)
    return cloud, _table_normal(cloud.points)


def test_the_mug_is_measured_when_told_its_radius_within_3_mm(mug):
    cloud, table = mug
    # Before: "the cloud holds more than one part: ... a second one, r 42.365 mm" — the table's strip.
    fit = fit_cylinder(cloud, nominal_radius_mm=40.0, radius_tolerance_mm=3.0)
    assert abs(fit.cylinder.radius - 40.0) <= 2.5, fit.cylinder.radius
    assert _tilt_deg(fit.cylinder.direction, table) <= 2.0


def test_a_quantised_mug_is_measured_against_its_depth_steps(mug, tmp_path):
    cloud, table = mug
    stepped = read_cloud(_quantised(cloud, 1.0, tmp_path / "mug_1mm.ply"))
    fit = fit_cylinder(stepped, nominal_radius_mm=40.0, radius_tolerance_mm=3.0)
    assert fit.noise_sigma_mm >= 1.0 / math.sqrt(12.0) - 1e-9  # a step q is a noise of at least q/√12
    assert abs(fit.cylinder.radius - 40.0) <= 2.5 and _tilt_deg(fit.cylinder.direction, table) <= 2.0


def test_a_quantised_kinect_frame_keeps_its_standing_can(tmp_path):
    cloud = _shared(LEARN43)
    stepped = read_cloud(_quantised(cloud, 1.0, tmp_path / "learn43_1mm.ply"))
    fit = fit_cylinder(stepped, nominal_radius_mm=57.0, radius_tolerance_mm=3.0)
    assert (
        abs(fit.cylinder.radius - 57.0) < 3.0
        and _tilt_deg(fit.cylinder.direction, LEARN43_TABLE_NORMAL) < 3.0
    )


def _clean_camera_cylinder(n=30_000, noise_mm=0.02, seed=0):
    """A 40 mm cylinder 600 mm before a camera at the origin (the side it sees), axis tilted 30°: points,
    true axis point and direction."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(-math.pi / 2 - 1.2, -math.pi / 2 + 1.2, n)
    height = rng.uniform(-45.0, 45.0, n)
    radius = 40.0 + rng.normal(0.0, noise_mm, n)
    local = np.column_stack([radius * np.cos(angle), height, radius * np.sin(angle)])
    tilt = math.radians(30.0)
    rotation = np.array(
        [[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]]
    )
    centre = np.array([0.0, 0.0, 600.0])
    return local @ rotation.T + centre, centre, rotation @ np.array([0.0, 1.0, 0.0])


def test_depth_quantised_in_1_mm_steps_is_measured_within_its_sigma(tmp_path):
    points, centre, axis = _clean_camera_cylinder()
    points[:, 2] = np.round(points[:, 2])  # a consumer depth camera's 1 mm steps
    path = tmp_path / "stepped.ply"
    write_ply(path, points, viewpoint=np.zeros(3), comments=("units mm",))
    proc = run_oring("scan", "cylinder", path, "--radius-mm", "40", "--json")
    # Before: "residual RMS 136 µm is 1359× the scan's own noise 0.1 µm" (the terraces taken for a surface).
    assert proc.returncode == 0, proc.stderr
    part = json.loads(proc.stdout)
    assert abs(part["radius_mm"] - 40.0) <= 3 * part["sigma"]["radius_mm"]
    offset = np.asarray(part["axis_point_mm"]) - centre
    miss = np.linalg.norm(offset - (offset @ axis) * axis)
    assert miss <= 3 * part["sigma"]["position_mm"] + 1e-3


def test_exact_geometry_fits_with_and_without_normals_and_as_a_faceted_mesh(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    rng = np.random.default_rng(0)
    angle, z = rng.uniform(0.0, 2 * math.pi, 20_000), rng.uniform(0.0, 30.0, 20_000)
    points = np.column_stack([40.0 * np.cos(angle), 40.0 * np.sin(angle), z]) + [300.0, -20.0, 50.0]
    normals = np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    bare, oriented = tmp_path / "exact.xyz", tmp_path / "exact.ply"
    np.savetxt(bare, points, fmt="%.17g")
    write_ply(oriented, points, normals)
    for path in (bare, oriented):  # before: "no cylinder near the nominal radius 40 mm (none found ...)"
        fit = fit_cylinder(read_cloud(path), nominal_radius_mm=40.0)
        assert abs(fit.cylinder.radius - 40.0) < 1e-6 and fit.n_inliers == 20_000
    mesh = tmp_path / "c256.stl"
    trimesh.creation.cylinder(radius=40.0, height=30.0, sections=256).export(mesh)
    fit = fit_cylinder(read_cloud(mesh), nominal_radius_mm=40.0)  # before: "9.0× the scan's own noise"
    sag = 40.0 * (1 - math.cos(math.pi / 256))  # 3.0 µm
    assert 40.0 - sag <= fit.cylinder.radius <= 40.0
    assert fit.noise_sigma_mm == pytest.approx(math.sqrt(4 / 45) * sag, rel=0.05)  # the facets' own RMS
    assert fit.rms_residual_mm <= 1.5 * fit.noise_sigma_mm


def test_a_radius_window_refusal_names_the_option_that_widens_it(mug):
    cloud, _ = mug
    with pytest.raises(InputError, match=r"drifted out of its window 40 ± 1 mm.*--radius-tolerance-mm"):
        fit_cylinder(cloud, nominal_radius_mm=40.0, radius_tolerance_mm=1.0)


def test_an_e57_whose_declared_unit_is_wrong_says_to_fix_the_file_not_to_try_units(tmp_path):
    pye57 = pytest.importorskip("pye57")
    rng = np.random.default_rng(0)
    angle, z = rng.uniform(0, 2 * math.pi, 4000), rng.uniform(0, 30, 4000)
    radius = 39.8 + rng.normal(0, 0.01, 4000)
    mm_values = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), z])  # mm, stored as "m"
    path = tmp_path / "mm.e57"
    with pye57.E57(str(path), mode="w") as writer:
        writer.write_scan_raw(
            {"cartesianX": mm_values[:, 0], "cartesianY": mm_values[:, 1], "cartesianZ": mm_values[:, 2]}
        )
    proc = run_oring("scan", "cylinder", path, "--radius-mm", "39.8")
    assert proc.returncode == 3 and "fix the file" in proc.stderr and "try --units" not in proc.stderr


@pytest.fixture(scope="module")
def thinned_pair(tmp_path_factory):
    """The shipped pair, every 8th point (with its normal and the viewpoint): --method ls's multi-start
    search on 2,500 points instead of 20,000."""
    folder = tmp_path_factory.mktemp("thinned")
    paths = []
    for role in ("inner", "outer"):
        cloud = read_cloud(REPO / f"samples/nominal/{role}.ply")
        path = folder / f"{role}.ply"
        write_ply(
            path, cloud.points[::8], cloud.normals[::8], viewpoint=cloud.viewpoint, comments=("units mm",)
        )
        paths.append(path)
    return paths


def test_method_ls_warns_where_every_points_association_is_no_cylinder(thinned_pair):
    outer = thinned_pair[1]  # the bore with its faces, steps and housing wall
    proc = run_oring("scan", "cylinder", outer, "--method", "ls")
    assert proc.returncode == 0 and "--method robust trims them" in proc.stderr, proc.stderr
    clean = run_oring("scan", "cylinder", outer)
    assert clean.returncode == 0 and "least-squares association of every point" not in clean.stderr


@pytest.mark.parametrize("options", [["--method", "ls"], ["--outer-radius-mm", "35"]])
def test_swapped_is_said_only_on_evidence(options, thinned_pair):
    proc = run_oring("scan", "fit", *thinned_pair, *options, "-o", "-")
    assert proc.returncode == 3 and "swapped" not in proc.stderr, proc.stderr
    assert "cannot go in" in proc.stderr
    truly = run_oring("scan", "fit", *thinned_pair[::-1], "-o", "-")
    assert truly.returncode == 3 and "swapped" in truly.stderr
