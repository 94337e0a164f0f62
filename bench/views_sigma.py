"""Views against σ (docs/metrology.md §11): what several views of a part buy, and what one scene gives.

Two independent generators (neither is ``metrology.synthetic``):

* ``independent``: a full-band pair of ``tests/independent_scans.py`` (noise along the normal), each part
  cut into two opposite 150° views with their sensors (``tests/independent_views.py``); the scene is one
  sensor's view of both parts (back faces culled at 75°);
* ``laser``: ``tests/laser_views.py``, a station's laser (noise along the beam, density falling as the
  cosine of incidence, 2 % strays, O-rings, faces): each part's full band is four 90° windows, each from
  its sensor, merged into one file without a viewpoint; it is cut into two opposite 150° views, each with
  its sensor; the scene is one sensor in front of the mouth, off to one side.

Each part is measured as a station would scan it: one 150° view, two opposite 150° views
(``--inner-view`` / ``--outer-view``), the same two views as the two scans of one E57 file (each scan's
pose and sensor origin, pye57), and the full band. For each case: the median σ(d_b) over the seeds, the
median |error| of d_b, the largest |error|/σ, and the median and largest ratio of σ(d_b) to the same pair's
full band's. Then the one scene (both parts in one file, its viewpoint): the same figures, and the largest
|scene − cropped files| / σ(cropped) of d_a, θ and d_b (the two files cropped from the scene by part).
Run: ``python bench/views_sigma.py [--generator independent|laser] [--seeds N]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import independent_scans as gen  # noqa: E402
import independent_views as iv  # noqa: E402
import laser_views as lv  # noqa: E402

from metrology.measure import measure_pair  # noqa: E402

KEYS = ("d_a_mm", "theta_deg", "d_b_mm")


def write_e57(path: Path, views) -> Path:
    """The views as the scans of one E57 file (identity rotations, each translated to its sensor)."""
    import pye57

    with pye57.E57(str(path), mode="w") as writer:
        for view in views:
            local_m = 1e-3 * (view.points_mm - view.viewpoint_mm)
            writer.write_scan_raw(
                {"cartesianX": local_m[:, 0], "cartesianY": local_m[:, 1], "cartesianZ": local_m[:, 2]},
                rotation=np.array([1.0, 0.0, 0.0, 0.0]),
                translation=1e-3 * view.viewpoint_mm,
            )
    return path


def _view_cases(views, full, folder: Path) -> dict[str, dict]:
    """measure_pair's arguments of each views case: ``views`` role → [view, view], ``full`` role → path."""
    files = {
        role: [iv.write_view(folder / f"{role}{k}.ply", view) for k, view in enumerate(views[role])]
        for role in views
    }
    e57 = {role: write_e57(folder / f"{role}.e57", views[role]) for role in views}
    return {
        "one view of 150°": dict(inner_path=str(files["inner"][0]), outer_path=str(files["outer"][0])),
        "two opposite 150° views": dict(
            inner_path=str(files["inner"][0]),
            outer_path=str(files["outer"][0]),
            inner_views=[str(files["inner"][1])],
            outer_views=[str(files["outer"][1])],
        ),
        "E57, the two views as two scans": dict(inner_path=str(e57["inner"]), outer_path=str(e57["outer"])),
        "full band (360°)": dict(inner_path=str(full["inner"]), outer_path=str(full["outer"])),
    }


def independent_seed(seed: int, points: int, folder: Path):
    """(truth, view cases, scene file, cropped files) of one seed of the independent generator."""
    # Near the origin: E57 keeps each scan's points in single precision about its sensor.
    spec = gen.ScanSpec(arc_deg=360.0, points_per_part=points, noise_mm=0.02, frame="inside_outer")
    pair = gen.make_pair(spec, seed)
    views = {role: iv.views(pair, role) for role in ("inner", "outer")}
    full = dict(zip(("inner", "outer"), gen.write_pair(pair, folder, "full")))
    scene = iv.scene(pair, sensor_azimuth_deg=70.0)
    scene_files = {
        "scene": iv.write_view(folder / "scene.ply", scene),
        "inner": iv.write_view(folder / "scene_inner.ply", scene.part("inner")),
        "outer": iv.write_view(folder / "scene_outer.ply", scene.part("outer")),
    }
    return pair.truth, _view_cases(views, full, folder), scene_files


class _LaserTruth:
    def __init__(self, pair):
        self.d_a_mm, self.theta_deg, self.d_b_mm = pair.d_a_mm, pair.theta_deg, pair.d_b_mm


def laser_seed(seed: int, points: int, folder: Path):
    """(truth, view cases, scene file, cropped files) of one seed of the station's laser generator."""
    del points  # the laser generator's density is fixed: ~30k (spigot) and ~40k (bore) points a band
    pair = lv.make_pair(seed)
    # One 360° band a part (four 90° windows, each from its sensor, merged), then cut into two opposite
    # 150° views with their sensors: the same points the full band holds, less its two 30° gaps.
    bands = {role: lv.full_band(pair, role, seed=seed) for role in ("inner", "outer")}
    views = {role: lv.cut(pair, role, bands[role]) for role in bands}
    full = {role: lv.write(folder / f"full_{role}.ply", bands[role], with_viewpoint=False) for role in bands}
    scene = lv.scene(pair, seed=seed)
    scene_files = {"scene": lv.write(folder / "scene.ply", scene)}
    for role, mask in (("inner", scene.inner_mask), ("outer", ~scene.inner_mask)):
        part = lv.Scan(scene.points_mm[mask], scene.viewpoint_mm, mask)
        scene_files[role] = lv.write(folder / f"scene_{role}.ply", part)
    return _LaserTruth(pair), _view_cases(views, full, folder), scene_files


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generator", choices=("independent", "laser"), default="independent")
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--points", type=int, default=24_000, help="points a part (independent generator)")
    args = parser.parse_args()
    make_seed = independent_seed if args.generator == "independent" else laser_seed
    rows: dict[str, list[tuple[float, float]]] = {}
    scene_rows: list[tuple[float, float, float]] = []
    for seed in range(args.seeds):
        with tempfile.TemporaryDirectory() as tmp:
            truth, cases, scene_files = make_seed(seed, args.points, Path(tmp))
            for name, kwargs in cases.items():
                pose = measure_pair(**kwargs).pose
                rows.setdefault(name, []).append((pose.sigma_d_b_mm, pose.d_b_mm - truth.d_b_mm))
            one = measure_pair(str(scene_files["scene"]), None).document
            two = measure_pair(str(scene_files["inner"]), str(scene_files["outer"])).document
            apart = max(abs(one[key] - two[key]) / two["sigma"][key] for key in KEYS)
            scene_rows.append((one["sigma"]["d_b_mm"], one["d_b_mm"] - truth.d_b_mm, apart))
        print(f"seed {seed} done", file=sys.stderr)
    full = np.array([sigma for sigma, _ in rows["full band (360°)"]])
    print(
        "| views of each part | σ(d_b) median (µm) | \\|error\\| median (µm) | max \\|error\\|/σ | σ / full "
        "band's: median, max |"
    )
    print("|---|---|---|---|---|")
    for name, values in rows.items():
        sigma = np.array([s for s, _ in values])
        error = np.abs(np.array([e for _, e in values]))
        print(
            f"| {name} | {1000 * np.median(sigma):.2f} | {1000 * np.median(error):.2f} | "
            f"{np.max(error / sigma):.2f} | {np.median(sigma / full):.2f}, {np.max(sigma / full):.2f} |"
        )
    sigma, error, apart = (np.array(column) for column in zip(*scene_rows))
    print(
        f"| one scene (both parts, one sensor) | {1000 * np.median(sigma):.2f} | "
        f"{1000 * np.median(np.abs(error)):.2f} | {np.max(np.abs(error) / sigma):.2f} | "
        f"max \\|scene − cropped\\|/σ(cropped) of d_a, θ, d_b: {np.max(apart):.2f} |"
    )


if __name__ == "__main__":
    main()
