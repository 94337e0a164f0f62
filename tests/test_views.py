"""Several views of a part, and one scene holding both parts (SPEC §3 "Several views, one scene"), on scans
of the independent generator (:mod:`independent_views`: a full band cut into views, a scene seen from one
sensor position), never the simulator's."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import independent_scans as gen
import independent_views as iv
import laser_views as lv
import numpy as np
import pytest
from cli_runner import run_oring
from conftest import REPO

SEED = 1


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def views_of_a_pair(tmp_path_factory):
    """A full-band pair's files, and each part cut into two opposite 150° views with their sensors."""
    folder = tmp_path_factory.mktemp("views")
    pair = gen.make_pair(gen.ScanSpec(arc_deg=360.0, points_per_part=24_000, noise_mm=0.02), SEED)
    full = gen.write_pair(pair, folder, "full")
    files = {
        role: [iv.write_view(folder / f"{role}_{k}.ply", view) for k, view in enumerate(iv.views(pair, role))]
        for role in ("inner", "outer")
    }
    return pair, full, files, folder


def scan_fit(*args) -> dict:
    proc = run_oring("scan", "fit", *args, "-o", "-")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def test_two_opposite_views_measure_what_one_cannot(views_of_a_pair):
    pair, full, files, _ = views_of_a_pair
    truth = pair.truth
    whole = scan_fit(*full)
    one = scan_fit(files["inner"][0], files["outer"][0])
    two = scan_fit(
        files["inner"][0],
        files["outer"][0],
        "--inner-view",
        files["inner"][1],
        "--outer-view",
        files["outer"][1],
    )
    sigma = lambda pose: pose["sigma"]["d_b_mm"]
    # SPEC §3: two opposite 150° views give σ within 1.5× of a full band's, the error within 3σ.
    assert sigma(two) <= 1.5 * sigma(whole), (sigma(two), sigma(whole))
    assert sigma(one) > 3.0 * sigma(two)  # one view cannot tell the form from an offset
    for pose in (whole, one, two):
        assert abs(pose["d_b_mm"] - truth.d_b_mm) <= 3.0 * sigma(pose) + 1e-4, pose["d_b_mm"]
        assert abs(pose["d_a_mm"] - truth.d_a_mm) <= 3.0 * pose["sigma"]["d_a_mm"] + 1e-4
    assert two["inner"]["arc_deg"] > 300 and one["inner"]["arc_deg"] < 180


def test_every_view_is_listed_with_its_file_viewpoint_and_noise(views_of_a_pair, tmp_path):
    pair, _, files, _ = views_of_a_pair
    pose = scan_fit(files["inner"][0], files["outer"][0], "--outer-view", files["outer"][1])
    assert "views" not in pose["inner"]  # one file: the part's own source and sha256 say it
    listed = pose["outer"]["views"]
    assert [view["source"] for view in listed] == [str(path) for path in files["outer"]]
    assert [view["sha256"] for view in listed] == [sha256(path) for path in files["outer"]]
    sensors = [view.viewpoint_mm for view in iv.views(pair, "outer")]
    for view, sensor in zip(listed, sensors):
        assert np.allclose(view["viewpoint_mm"], sensor, atol=1e-6)
        # Each view's own noise, measured on it alone (the generator's 20 µm, along the normal).
        assert 0.7 * 0.02 <= view["noise_sigma_mm"] <= 1.5 * 0.02
    assert pose["outer"]["points"] == sum(view["points"] for view in listed)
    record = tmp_path / "record"
    proc = run_oring(
        "assemble", files["inner"][0], files["outer"][0], "--outer-view", files["outer"][1], "-o", record
    )
    assert proc.returncode in (0, 4), proc.stderr[-2000:]
    document = json.loads((record / "record.json").read_text())
    entry = document["inputs"]["outer"]
    assert entry["sha256"] == sha256(files["outer"][0]) and entry["points"] == listed[0]["points"]
    assert [v["sha256"] for v in entry["views"]] == [sha256(files["outer"][1])]
    page = (record / "record.html").read_text()
    assert sha256(files["outer"][1]) in page and "--outer-view" in " ".join(document["commands"])


def test_scan_cylinder_takes_views_too(views_of_a_pair):
    _, _, files, _ = views_of_a_pair
    proc = run_oring("scan", "cylinder", files["inner"][0], "--view", files["inner"][1], "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    part = json.loads(proc.stdout)
    assert len(part["views"]) == 2 and part["arc_deg"] > 300
    assert part["convex"] is True and part["radius_mm"] == pytest.approx(gen.INNER_RADII_MM[0], abs=0.005)


def test_a_missing_view_is_refused_before_any_work(views_of_a_pair, tmp_path):
    _, _, files, _ = views_of_a_pair
    proc = run_oring(
        "scan", "fit", files["inner"][0], files["outer"][0], "--inner-view", tmp_path / "nope.ply"
    )
    assert proc.returncode == 3 and "nope.ply: no such file" in proc.stderr


def _two_scan_e57(path: Path, views, noise_mm):
    """An E57 file of two scans in the world frame (identity poses), each its sensor's origin: pye57."""
    pye57 = pytest.importorskip("pye57")
    rng = np.random.default_rng(7)
    with pye57.E57(str(path), mode="w") as writer:
        for view, noise in zip(views, noise_mm):
            # Extra noise on one scan, so the two scans' noise levels differ; each scan's points in its own
            # frame (identity rotation): the world less the sensor's origin.
            noisy = view.points_mm + rng.normal(scale=noise, size=view.points_mm.shape)
            points_m = 1e-3 * (noisy - view.viewpoint_mm)
            writer.write_scan_raw(
                {"cartesianX": points_m[:, 0], "cartesianY": points_m[:, 1], "cartesianZ": points_m[:, 2]},
                rotation=np.array([1.0, 0.0, 0.0, 0.0]),
                translation=1e-3 * view.viewpoint_mm,
            )
    return path


def test_an_e57_files_scans_are_views_each_with_its_own_noise(tmp_path):
    # The part near the origin: E57 stores points in single precision in each scan's frame.
    pair = gen.make_pair(
        gen.ScanSpec(arc_deg=360.0, points_per_part=16_000, noise_mm=0.005, frame="inside_inner"), SEED
    )
    path = _two_scan_e57(tmp_path / "spigot.e57", iv.views(pair, "inner"), noise_mm=(0.0, 0.03))
    proc = run_oring("scan", "cylinder", path, "--json", "--role", "inner")
    assert proc.returncode == 0, proc.stderr[-2000:]
    part = json.loads(proc.stdout)
    quiet, loud = part["views"]
    assert quiet["scan"] == 0 and loud["scan"] == 1 and quiet["source"] == loud["source"] == str(path)
    assert quiet["noise_sigma_mm"] < 0.5 * loud["noise_sigma_mm"]
    assert loud["noise_sigma_mm"] == pytest.approx(math.hypot(0.005, 0.03), rel=0.35)
    assert quiet["noise_sigma_mm"] == pytest.approx(0.005, rel=0.5)
    assert part["arc_deg"] > 300 and part["radius_mm"] == pytest.approx(gen.INNER_RADII_MM[0], abs=0.01)


@pytest.fixture(scope="module")
def a_scene(tmp_path_factory):
    """Both parts in one file from one sensor position, and the two files cropped from it."""
    folder = tmp_path_factory.mktemp("scene")
    pair = gen.make_pair(gen.ScanSpec(arc_deg=360.0, points_per_part=24_000, noise_mm=0.02), SEED + 1)
    scene = iv.scene(pair, sensor_azimuth_deg=70.0)
    paths = {
        "scene": iv.write_view(folder / "scene.ply", scene),
        "inner": iv.write_view(folder / "inner.ply", scene.part("inner")),
        "outer": iv.write_view(folder / "outer.ply", scene.part("outer")),
        "blind": iv.write_view(folder / "blind.ply", scene, with_viewpoint=False),
    }
    return pair, scene, paths, folder


def test_one_scene_gives_the_pose_of_its_two_cropped_files(a_scene, tmp_path):
    pair, scene, paths, _ = a_scene
    proc = run_oring(
        "scan", "fit", paths["scene"], "-o", tmp_path / "pose.json", "--plot", tmp_path / "p.png"
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    one = json.loads((tmp_path / "pose.json").read_text())
    two = scan_fit(paths["inner"], paths["outer"])
    for key in ("d_a_mm", "theta_deg", "d_b_mm"):
        assert abs(one[key] - two[key]) <= two["sigma"][key], key
        truth = getattr(pair.truth, key)
        assert abs(one[key] - truth) <= 3.0 * one["sigma"][key] + 1e-4, key
    # Every point went to the part it belongs to.
    # The spigot's side of the cut holds all its points and the few strays that fell on that side.
    assert int(scene.inner_mask.sum()) <= one["scene"]["inner_points"] <= 1.05 * scene.inner_mask.sum()
    assert one["scene"]["outer_points"] == int((~scene.inner_mask).sum())
    assert one["inner"]["source"] == one["outer"]["source"] == str(paths["scene"])
    assert "one scene" in proc.stderr and (tmp_path / "p.png").stat().st_size > 10_000


def test_a_scene_without_convexity_evidence_is_refused_saying_what_would_tell(a_scene):
    _, scene, paths, _ = a_scene
    proc = run_oring("scan", "fit", paths["blind"], "-o", "-")
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    assert "convexity evidence" in proc.stderr and "--viewpoint" in proc.stderr
    viewpoint = [f"{v:.6f}" for v in scene.viewpoint_mm]
    told = run_oring("scan", "fit", paths["blind"], "--viewpoint", *viewpoint, "-o", "-")
    assert told.returncode == 0, told.stderr[-2000:]


def test_a_spigot_already_in_its_bore_is_refused_naming_what_overlaps(a_scene, tmp_path):
    pair, scene, _, _ = a_scene
    # The spigot's points moved 40 mm along the bore's axis, into it: no gap is left between the parts.
    axis = np.asarray(pair.truth.outer_axis_direction)
    moved = scene.points_mm.copy()
    moved[scene.inner_mask] += 40.0 * axis
    path = iv.write_view(tmp_path / "inserted.ply", iv.View(moved, scene.viewpoint_mm, scene.inner_mask))
    proc = run_oring("scan", "fit", path, "-o", "-")
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    assert "overlap along their common axis" in proc.stderr, proc.stderr


def test_the_sample_scene_is_small_and_measures_its_truth(tmp_path):
    scene = REPO / "samples/scene/scene.ply"
    assert scene.stat().st_size <= 2_000_000
    truth = json.loads((REPO / "samples/scene/truth.json").read_text())
    proc = run_oring(
        "assemble", scene, "-o", tmp_path / "record", "--profile", REPO / "samples/tolerances.toml"
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads((tmp_path / "record" / "record.json").read_text())
    pose = json.loads((tmp_path / "record" / "pose.json").read_text())
    for key in ("d_a_mm", "theta_deg", "d_b_mm"):
        assert abs(pose[key] - truth[key]) <= 3.0 * pose["sigma"][key], key
    assert record["inputs"]["inner"]["path"] == record["inputs"]["outer"]["path"] == str(scene)
    assert record["commands"][0].startswith(f"oring assemble {scene} -o ")


def test_the_fit_figure_draws_the_axes_as_pose_json_orients_them(monkeypatch, tmp_path):
    import metrology.fitting.plot as plot

    drawn = {}

    def capture(fits, **options):
        drawn.update({title.split()[0]: fit for title, fit, _ in fits})
        return b"figure"

    monkeypatch.setattr(plot, "plot_fit_residuals", capture)
    pair = [REPO / "samples/nominal/inner.ply", REPO / "samples/nominal/outer.ply"]
    proc = run_oring("scan", "fit", *pair, "-o", tmp_path / "pose.json", "--plot", tmp_path / "fit.png")
    assert proc.returncode == 0, proc.stderr
    pose = json.loads((tmp_path / "pose.json").read_text())
    for role in ("inner", "outer"):  # the figure's axial coordinate has pose.json's sign
        assert np.allclose(drawn[role].axial_range_mm, pose[role]["axial_range_mm"], atol=1e-3)
        assert np.allclose(drawn[role].cylinder.direction, pose[role]["axis_direction"], atol=1e-5)


def test_a_radius_told_wrong_is_refused_naming_the_option_that_moves_it():
    pair = [REPO / "samples/nominal/inner.ply", REPO / "samples/nominal/outer.ply"]
    proc = run_oring("scan", "fit", *pair, "--inner-radius-mm", "30", "-o", "-")
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    assert "30 ± 1 mm" in proc.stderr and "--inner-radius-mm" in proc.stderr, proc.stderr
    assert "--inner-radius-mm" not in run_oring("scan", "fit", *pair, "-o", "-").stderr


def test_a_cjk_file_name_is_drawn_without_empty_glyph_boxes(monkeypatch):
    import matplotlib

    import metrology.fitting.plot as plot
    from metrology.measure import measure_pair

    measured = measure_pair(str(REPO / "samples/nominal/inner.ply"), str(REPO / "samples/nominal/outer.ply"))
    fits = [("inner 内筒.ply", measured.inner_fit, measured.inner_cloud.points)]
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text kept as text: the title can be read back
        svg = plot.plot_fit_residuals(fits, measured.document, path=None, fmt="svg").decode()
    assert "inner ??.ply" in svg and "内" not in svg


def test_the_refused_cloud_figure_names_no_second_surface_it_did_not_find():
    from metrology.measure import measure_pair
    from planner.record.figures import refused_cloud_svg

    measured = measure_pair(str(REPO / "samples/nominal/inner.ply"), str(REPO / "samples/nominal/outer.ply"))
    alone = refused_cloud_svg("inner", measured.inner_cloud.points, measured.inner_fit)
    assert "second surface" not in alone
    other = measured.outer_fit.cylinder
    assert "second surface" in refused_cloud_svg(
        "inner", measured.inner_cloud.points, measured.inner_fit, [other]
    )


@pytest.fixture(scope="module")
def a_laser_scene(tmp_path_factory):
    """Both parts from one laser position (:mod:`laser_views`: noise along the beam, strays), as one file
    and as the two files cropped from it; the same cloud without its viewpoint."""
    folder = tmp_path_factory.mktemp("laser_scene")
    pair = lv.make_pair(SEED, density_per_mm2=1.5)  # ~22k points: a fast fit
    scene = lv.scene(pair, seed=SEED)
    paths = {
        "scene": lv.write(folder / "scene.ply", scene),
        "blind": lv.write(folder / "blind.ply", scene, with_viewpoint=False),
    }
    for role, mask in (("inner", scene.inner_mask), ("outer", ~scene.inner_mask)):
        # Each cropped file holds its part's points and the strays on its side, as a crop box would.
        paths[role] = lv.write(
            folder / f"{role}.ply", lv.Scan(scene.points_mm[mask], scene.viewpoint_mm, mask)
        )
    return pair, scene, paths


def test_a_laser_scene_gives_the_pose_of_its_cropped_files_and_the_truth(a_laser_scene):
    from metrology.measure import measure_pair  # in-process: the document `scan fit` writes (SPEC §8)

    pair, scene, paths = a_laser_scene
    one = measure_pair(str(paths["scene"]), None).document
    two = measure_pair(str(paths["inner"]), str(paths["outer"])).document
    # The spigot's side of the cut holds all its points and the few strays that fell on that side.
    assert int(scene.inner_mask.sum()) <= one["scene"]["inner_points"] <= 1.05 * scene.inner_mask.sum()
    for key in ("d_a_mm", "theta_deg", "d_b_mm"):
        assert abs(one[key] - two[key]) <= two["sigma"][key], key
        assert abs(one[key] - getattr(pair, key)) <= 3.0 * one["sigma"][key] + 1e-4, key


def test_a_wrong_viewpoint_on_a_scene_is_refused_naming_the_viewpoint(a_laser_scene):

    pair, _, paths = a_laser_scene
    outer = pair.to_world["outer"]
    on_axis = outer[:3, :3] @ np.array([0.0, 0.0, 300.0]) + outer[:3, 3]  # behind the bore, on its axis
    beside = outer[:3, :3] @ np.array([300.0, 0.0, 20.0]) + outer[:3, 3]  # beside the housing
    for wrong in (on_axis, beside):
        proc = run_oring(
            "scan", "fit", paths["blind"], "--viewpoint", *[f"{v:.3f}" for v in wrong], "-o", "-"
        )
        assert proc.returncode == 3 and "Traceback" not in proc.stderr
        assert f"viewpoint ({wrong[0]:.1f}, {wrong[1]:.1f}, {wrong[2]:.1f}) mm" in proc.stderr, proc.stderr
        assert "--viewpoint" in proc.stderr
