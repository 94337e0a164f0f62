"""The device's numbers live in one place: the profile (SPEC §6) and Table 1 ship once, and drive
everything."""

from __future__ import annotations

import ast
import fnmatch
import json
import os
import re

import pytest
import tomllib
from cli_runner import run_oring
from conftest import REPO
from source_defaults import numeric_defaults

from metrology.foundation.profile import SHIPPED_PROFILES, DeviceProfile, load_profile
from metrology.synthetic.simulate import make_scans
from planner.evaluation.table1 import TABLE1_CSV, table1_poses

#: The paper's Table 1 (number, d_a mm, θ deg), typed from the paper's text, not copied from our CSV.
PAPER_TABLE1 = (
    (1, 0.149, 0.1),
    (2, 0.09, 0.05),
    (3, 0.055, 0.07),
    (4, 0.068, 0.06),
    (5, 0.022, 0.02),
    (6, 0.041, 0.03),
    (7, 0.017, 0.01),
    (8, 0.033, 0.02),
    (9, 0.095, 0.07),
    (10, 0.087, 0.06),
    (11, 0.133, 0.1),
    (12, 0.047, 0.05),
    (13, 0.045, 0.05),
    (14, 0.018, 0.01),
    (15, 0.035, 0.02),
    (16, 0.056, 0.06),
    (17, 0.048, 0.05),
    (18, 0.038, 0.03),
    (19, 0.067, 0.07),
    (20, 0.045, 0.05),
)
#: Files that may hold the table: the shipped CSV, and this test (the paper's values, to compare with).
TABLE1_HOMES = {os.path.join("planner", "data", TABLE1_CSV), os.path.join("tests", "test_device_numbers.py")}
#: The keys whose numbers metrology takes from the profile; none may be re-typed as a default.
METROLOGY_KEYS = ("inner_radius_mm", "outer_radius_mm", "lever_mm")


def _repo_files(suffixes: tuple[str, ...]):
    for folder, subfolders, names in os.walk(REPO):
        subfolders[:] = [
            d
            for d in subfolders
            if not d.startswith((".", "__"))
            and not d.endswith(".egg-info")
            and d not in ("build", "dist", "out")
        ]
        for name in names:
            if name.endswith(suffixes):
                path = os.path.join(folder, name)
                yield os.path.relpath(path, REPO), path


def test_table1_is_the_papers_table():
    assert table1_poses() == PAPER_TABLE1


def test_no_other_file_holds_table1():
    # A file holds the table when it pairs five or more of its (d_a, θ) rows, however they are written.
    patterns = [
        re.compile(rf"(?<![\d.]){re.escape(str(d_a))}0*[\s,|);\t]+\(?{re.escape(str(theta))}0*(?![\d])")
        for _, d_a, theta in PAPER_TABLE1
    ]
    holders = {}
    for relative, path in _repo_files((".py", ".csv", ".json", ".toml", ".txt", ".cfg", ".sh")):
        if relative in TABLE1_HOMES or os.path.getsize(path) > 2_000_000:
            continue
        with open(path, encoding="utf-8", errors="replace") as handle:
            text = handle.read()
        found = sum(1 for pattern in patterns if pattern.search(text))
        if found >= 5:
            holders[relative] = found
    assert holders == {}, (
        f"Table 1 is typed again in {holders}: read it with planner.evaluation.table1.table1_poses"
    )
    # The check can see a copy: the shipped CSV itself holds all 20 rows.
    shipped = (REPO / "planner" / "data" / TABLE1_CSV).read_text(encoding="utf-8")
    assert sum(1 for pattern in patterns if pattern.search(shipped)) == 20


def test_a_users_table_is_read_and_a_bad_one_refused(tmp_path):
    mine = tmp_path / "mine.csv"
    mine.write_text("number,d_a_mm,theta_deg\n1,0.1,0.02\n")
    assert table1_poses(mine) == ((1, 0.1, 0.02),)
    bad = tmp_path / "bad.csv"
    bad.write_text("number,offset\n1,0.1\n")
    with pytest.raises(Exception, match=r"^.*bad\.csv: not a number,d_a_mm,theta_deg table") as err:
        table1_poses(bad)
    assert type(err.value).__name__ == "InputError" and "\n" not in str(err.value)


def test_the_package_ships_the_profiles_and_table1():
    with open(REPO / "pyproject.toml", "rb") as handle:
        package_data = tomllib.load(handle)["tool"]["setuptools"]["package-data"]
    shipped = [("metrology.profiles", name) for name in SHIPPED_PROFILES.values()]
    shipped.append(("planner.data", TABLE1_CSV))
    for package, name in shipped:
        assert (REPO.joinpath(*package.split(".")) / name).is_file(), name
        assert any(fnmatch.fnmatch(name, pattern) for pattern in package_data.get(package, ())), (
            package,
            name,
        )


def test_no_module_retypes_the_profiles_radii_or_lever_as_a_default():
    retyped = []
    for relative, path in _repo_files((".py",)):
        if relative.split(os.sep)[0] not in ("metrology", "planner", "cli.py"):
            continue
        with open(path, encoding="utf-8") as handle:
            tree = ast.parse(handle.read(), filename=relative)
        retyped += [
            f"{relative}:{line} {name}" for name, line in numeric_defaults(tree) if name in METROLOGY_KEYS
        ]
    assert retyped == [], (
        "device numbers re-typed (take them from metrology.foundation.profile): " + ", ".join(retyped)
    )


def test_synthetic_scans_default_to_the_shipped_device():
    profile = load_profile()
    truth = make_scans(points_per_part=200, seed=1).truth
    assert truth["lever_mm"] == profile.lever_mm
    assert (truth["geometry"]["inner_radius_mm"], truth["geometry"]["outer_radius_mm"]) == (
        profile.inner_radius_mm,
        profile.outer_radius_mm,
    )


def _oring(*args):
    return run_oring(*args)


def test_a_users_profile_sets_the_radii_and_lever_of_samples_make_and_scan_fit(tmp_path):
    small = dict(load_profile().to_dict(), inner_radius_mm=29.8, outer_radius_mm=30.0, lever_mm=30.0)
    DeviceProfile(**small)  # a valid profile
    toml = tmp_path / "small.toml"
    toml.write_text("".join(f"{key} = {json.dumps(value)}\n" for key, value in small.items()))
    made = _oring(
        "samples", "make", "-o", tmp_path / "scans", "--points", 20_000, "--profile", toml, "--seed", 2
    )
    assert made.returncode == 0, made.stderr
    truth = json.loads((tmp_path / "scans" / "truth.json").read_text())
    assert (truth["geometry"]["inner_radius_mm"], truth["geometry"]["outer_radius_mm"]) == (29.8, 30.0)
    assert truth["lever_mm"] == 30.0

    scans = (tmp_path / "scans" / "inner.ply", tmp_path / "scans" / "outer.ply")
    fitted = _oring("scan", "fit", *scans, "--profile", toml)
    assert fitted.returncode == 0, fitted.stderr
    pose = json.loads(fitted.stdout)
    assert pose["lever_mm"] == 30.0
    assert pose["outer"]["radius_mm"] == pytest.approx(30.0, abs=0.01)
    assert pose["d_b_mm"] == pytest.approx(truth["d_b_mm"], abs=0.005)
    # The shipped profile's 40 mm window finds no such bore: the radii came from the user's file.
    refused = _oring("scan", "fit", *scans)
    assert refused.returncode == 3, refused.stderr
