"""Never an answer the geometry contradicts (issue 22, item 5), on the independent generator's scans.

* Nominal radii naming the second steps (34.8 / 35.0 mm): the fitted bore's front is a shoulder 30 mm
  inside the part. The datum must still be the part's front face (d_a right within 3σ), and the pose
  says which step the nominals named.
* Two scans whose axes are tens of degrees apart are not a spigot facing its bore: ``scan fit`` refuses
  them (exit 3), the profile's ``fixture_max_tilt_deg`` naming the limit.
* A part loaded end for end keeps its axis parallel: its steps' order (a spigot and a bore both narrow
  along the insertion) refuses it (exit 3).
"""

from __future__ import annotations

import dataclasses
import json

import independent_scans as gen
import numpy as np
import pytest
from cli_runner import run_oring

from metrology.foundation.profile import default_profile
from metrology.measure import measure_pair
from metrology.reading.io import InputError

SPEC = gen.ScanSpec(points_per_part=20_000, d_a_mm=0.09, theta_deg=0.09, stray_fraction=0.05)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    scans = gen.make_pair(SPEC, 2201)
    return scans, gen.write_pair(scans, tmp_path_factory.mktemp("second_steps"))


def test_second_steps_nominals_keep_the_front_face_and_say_so(pair):
    scans, (inner, outer) = pair
    m = measure_pair(str(inner), str(outer), inner_radius_mm=34.8, outer_radius_mm=35.0)
    truth = scans.truth
    assert m.document["mating_plane"]["datum"] == "front_face"
    # The plane is the true front face, not the shoulder 30 mm inside.
    along = np.asarray(m.pose.mating_plane_point_mm) - np.asarray(truth.mating_plane_point_mm)
    assert abs(float(along @ np.asarray(truth.outer_axis_direction))) < 0.05
    assert abs(m.pose.d_a_mm - truth.d_a_mm) < 3 * m.pose.sigma_d_a_mm + 0.002
    warnings = " ".join(m.document["quality"]["warnings"])
    assert "deeper step" in warnings and "r 35.0 mm" in warnings and "30.0 mm" in warnings


def test_first_step_nominals_pass_no_shoulder(pair):
    scans, (inner, outer) = pair
    m = measure_pair(str(inner), str(outer))
    assert m.pose.mating_plane.shoulders_passed == ()
    assert not any("deeper step" in w for w in m.document["quality"]["warnings"])
    assert abs(m.pose.d_a_mm - scans.truth.d_a_mm) < 3 * m.pose.sigma_d_a_mm + 0.002


@pytest.mark.parametrize("theta_deg", [30.0, 93.8])
def test_parts_that_do_not_face_each_other_are_refused(tmp_path, theta_deg):
    spec = gen.ScanSpec(points_per_part=10_000, d_a_mm=0.05, theta_deg=theta_deg)
    inner, outer = gen.write_pair(gen.make_pair(spec, 2202), tmp_path)
    result = run_oring("scan", "fit", inner, outer, "-o", tmp_path / "pose.json")
    assert result.returncode == 3, result.stderr
    assert "fixture_max_tilt_deg" in result.stderr and str(inner) in result.stderr
    assert not (tmp_path / "pose.json").exists()


def test_the_tilt_limit_is_the_profile_s(pair):
    _, (inner, outer) = pair
    tight = dataclasses.replace(default_profile(), fixture_max_tilt_deg=0.05)
    with pytest.raises(InputError, match="0.05° a fixture can present"):
        measure_pair(str(inner), str(outer), profile=tight)
    assert json.dumps(default_profile().to_dict()["fixture_max_tilt_deg"]) == "5.0"


def turned_end_for_end(points_mm: np.ndarray, to_world: np.ndarray, z_mid_mm: float) -> np.ndarray:
    """The part's points after a half turn about its local x axis at ``z_mid_mm``: loaded end for end."""
    local = (np.c_[points_mm, np.ones(len(points_mm))] @ np.linalg.inv(to_world).T)[:, :3]
    local = np.c_[local[:, 0], -local[:, 1], 2.0 * z_mid_mm - local[:, 2]]
    return (np.c_[local, np.ones(len(local))] @ to_world.T)[:, :3]


@pytest.mark.parametrize("part", ["inner", "outer"])
def test_a_part_turned_end_for_end_is_refused(pair, tmp_path, part):
    # The axes stay parallel (θ as measured, 0.09°), so only the steps' order tells: the spigot's flange
    # end, or the bore's bottom, toward the other part. Before: exit 0, d_a 0.09 and a SAFE record.
    scans, _ = pair
    to_world = scans.inner_to_world if part == "inner" else scans.outer_to_world
    points = getattr(scans, f"{part}_points_mm")
    z_mid_mm = -30.0 if part == "inner" else 27.5  # the spigot runs behind its end face, the bore ahead
    flipped = dataclasses.replace(
        scans, **{f"{part}_points_mm": turned_end_for_end(points, to_world, z_mid_mm)}
    )
    inner, outer = gen.write_pair(flipped, tmp_path)
    result = run_oring("scan", "fit", inner, outer, "-o", tmp_path / "pose.json")
    assert result.returncode == 3, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "turned end for end" in lines[0], result.stderr
    assert lines[0].startswith(f"error: {inner if part == 'inner' else outer}:")
    assert not (tmp_path / "pose.json").exists()
