"""`oring assemble` and its record (SPEC §9), as the QA engineer filing it relies on it: what is in
record.json, against the files it names, the simulator's truth and ISO 14253-1; all three outcomes."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import math
import platform
import subprocess
from pathlib import Path

import pytest
from conftest import REPO
from record_runs import (  # noqa: F401
    IDENTIFICATION,
    NOGO_OPTIONS,
    assemble,
    nogo_run,
    oring,
    refused_run,
    safe_run,
    tilted_pair,
)

TOP_KEYS = [
    "schema",
    "identification",
    "inputs",
    "software",
    "outcome",
    "characteristics",
    "pose",
    "path",
    "warnings",
    "commands",
]
CHARACTERISTIC_KEYS = [
    "name",
    "symbol",
    "feature",
    "datum",
    "nominal_mm",
    "tolerance_mm",
    "measured_mm",
    "U_mm",
    "k",
    "decision",
    "method",
]


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def by_name(record: dict, fragment: str) -> dict:
    found = [c for c in record["characteristics"] if fragment in c["name"]]
    assert len(found) == 1, [c["name"] for c in record["characteristics"]]
    return found[0]


def test_safe_record_on_the_sample_pair(safe_run):
    assert safe_run.returncode == 0, safe_run.stderr[-2000:]
    names = sorted(p.name for p in safe_run.folder.iterdir())
    assert names == ["moves.csv", "path.json", "pose.json", "record.html", "record.json"]
    record = safe_run.record
    assert list(record) == TOP_KEYS and record["schema"] == "oring.record/1"
    assert record["outcome"] == {"result": "SAFE", "exit_code": 0, "reasons": record["outcome"]["reasons"]}
    assert any("-> SAFE" in line for line in record["outcome"]["reasons"])
    assert all(line in safe_run.stderr for line in record["outcome"]["reasons"])  # the same lines as stderr
    assert (safe_run.folder / "record.html").stat().st_size < 3 * 1024**2


def test_identification_is_as_given_with_the_time_in_utc(safe_run):
    options = dict(zip(IDENTIFICATION[::2], IDENTIFICATION[1::2]))
    ident = safe_run.record["identification"]
    assert ident == {
        "serial": options["--serial"],
        "inner_id": options["--inner-id"],
        "outer_id": options["--outer-id"],
        "operator": options["--operator"],
        "station": options["--station"],
        "scanner": options["--scanner"],
        "timestamp": "2026-12-17T08:30:00Z",
    }


def test_inputs_and_software_name_what_produced_the_record(safe_run):
    record = safe_run.record
    for role, path in (("inner", safe_run.inner), ("outer", safe_run.outer)):
        entry = record["inputs"][role]
        assert entry["sha256"] == sha256(path) and entry["size_bytes"] == path.stat().st_size
        assert entry["points"] == 20000 and entry["units"] == "mm"
    assert record["inputs"]["profile"]["sha256"] == sha256(REPO / "samples/tolerances.toml")
    software = record["software"]
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    assert software["git_commit"] == (head.stdout.strip() if head.returncode == 0 else None)
    assert software["python"] == platform.python_version()
    assert set(software["libraries"]) >= {"numpy", "scipy", "open3d", "matplotlib", "jinja2"}
    assert software["policy"] == {
        "name": "ddqn_vector.safetensors",
        "sha256": sha256(REPO / "planner/weights/ddqn_vector.safetensors"),
    }


def test_pose_and_path_headlines_are_those_of_the_files_beside_the_record(safe_run):
    record, folder = safe_run.record, safe_run.folder
    pose, path = (
        json.loads((folder / "pose.json").read_text()),
        json.loads((folder / "path.json").read_text()),
    )
    assert record["pose"]["sha256"] == sha256(folder / "pose.json")
    assert record["path"]["sha256"] == sha256(folder / "path.json")
    assert (record["pose"]["d_a_mm"], record["pose"]["theta_deg"], record["pose"]["d_b_mm"]) == (
        pose["d_a_mm"],
        pose["theta_deg"],
        pose["d_b_mm"],
    )
    assert record["path"]["p_damage"] == path["summary"]["p_damage"]
    assert record["path"]["p_damage_direct"] == path["direct"]["p_damage"]
    assert record["path"]["max_contact_d_b_mm"] == path["summary"]["max_contact_d_b_mm"]
    assert record["path"]["moves"] == len(path["steps"]) - 1 == path["summary"]["n_steps"]


def test_the_moves_are_those_oring_plan_writes_for_the_same_pose(safe_run, tmp_path):
    proc = oring(
        "plan",
        "--from-scan",
        safe_run.folder / "pose.json",
        "-o",
        tmp_path / "path.json",
        "--csv",
        tmp_path / "moves.csv",
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "moves.csv").read_bytes() == (safe_run.folder / "moves.csv").read_bytes()


def test_characteristics_carry_u_and_lie_within_it_of_the_truth(safe_run):
    record = safe_run.record
    truth = json.loads((REPO / "samples/nominal/truth.json").read_text())
    for c in record["characteristics"]:
        keys = (
            CHARACTERISTIC_KEYS
            if "measured_mm" in c
            else [k.replace("_mm", "_deg") for k in CHARACTERISTIC_KEYS]
        )
        assert list(c) == keys, c["name"]
        assert c["k"] == 2 and c["U_mm" if "U_mm" in c else "U_deg"] >= 0.0

    # 3σ = 1.5 U: the measurement's own coverage claim, against the simulator's truth.
    def within(c, true_value, unit="mm"):
        assert abs(c[f"measured_{unit}"] - true_value) <= 1.5 * c[f"U_{unit}"] + 1e-6, (c["name"], true_value)

    within(by_name(record, "inner part step 1 diameter"), 2 * truth["inner"]["radius_mm"])
    within(by_name(record, "inner part step 2 diameter"), 2 * truth["inner"]["step2_radius_mm"])
    geometry = truth["geometry"]
    within(by_name(record, "outer part step 1 diameter"), 2 * geometry["outer_radius_mm"])
    within(
        by_name(record, "outer part step 2 diameter"),
        2 * (geometry["outer_radius_mm"] - geometry["step_drop_mm"]),
    )
    within(by_name(record, "offset at the mating plane"), truth["d_a_mm"])
    within(by_name(record, "tilt between"), truth["theta_deg"], "deg")
    within(by_name(record, "perpendicularity"), 0.0)  # the simulated face is square to the bore
    for role in ("inner", "outer"):  # perfect simulated cylinders: the zone holds 0 within its U
        zone = by_name(record, f"{role} part cylindricity")
        assert zone["measured_mm"] - zone["U_mm"] <= 0.0, zone
    frame = truth["frame"]
    tilt = [sum(a * b for a, b in zip(truth["inner"]["axis_direction"], frame[row])) for row in (0, 1)]
    ends = [
        math.hypot(truth["offset_mm"][0] + z * tilt[0], truth["offset_mm"][1] + z * tilt[1])
        for z in (0.0, -truth["lever_mm"])
    ]
    within(by_name(record, "coaxiality"), 2 * max(ends))


def test_decisions_follow_iso_14253_on_the_sample_tolerances(safe_run):
    expected = {
        "inner part step 1 diameter": "conforms",
        "inner part step 2 diameter": "no tolerance",
        "coaxiality": "conforms",
        "peak contact deviation": "conforms",
    }
    for fragment, decision in expected.items():
        assert by_name(safe_run.record, fragment)["decision"] == decision, fragment
    # d_b before correction (0.124 mm against d_bmax 0.1 mm on this pair) is what the path removes: a process
    # figure stated with the pose, not a characteristic that "does not conform" on a SAFE record.
    names = [c["name"] for c in safe_run.record["characteristics"]]
    assert not any("before correction" in name for name in names), names
    assert safe_run.record["pose"]["d_b_mm"] > 0.1
    assert "does not conform" not in {c["decision"] for c in safe_run.record["characteristics"]}
    for c in safe_run.record["characteristics"]:
        unit = "mm" if "measured_mm" in c else "deg"
        m, u, tolerance = c[f"measured_{unit}"], c[f"U_{unit}"], c[f"tolerance_{unit}"]
        if tolerance is None:
            assert c["decision"] == "no tolerance"
            continue
        base = c[f"nominal_{unit}"] or 0.0
        low = -math.inf if tolerance[0] is None else base + tolerance[0]
        high = base + tolerance[1]
        inside, outside = low <= m - u and m + u <= high, m + u < low or m - u > high
        assert c["decision"] == ("conforms" if inside else "does not conform" if outside else "undecided"), c


def test_decide_at_the_edges_of_the_zone():
    from planner.record.characteristics import decide

    assert decide(0.9, 0.1, None, 1.0) == "conforms"  # m + U on the limit: still inside
    assert decide(0.95, 0.1, None, 1.0) == "undecided"
    assert decide(1.05, 0.1, None, 1.0) == "undecided"
    assert decide(1.11, 0.1, None, 1.0) == "does not conform"
    assert decide(79.59, 0.005, 79.58, 79.62) == "conforms"
    assert decide(79.583, 0.005, 79.58, 79.62) == "undecided"
    assert decide(79.574, 0.005, 79.58, 79.62) == "does not conform"
    assert decide(5.0, 0.1, None, None) == "no tolerance"


def test_nogo_record_names_the_tilt(nogo_run):
    assert nogo_run.returncode == 4, nogo_run.stderr[-2000:]
    names = sorted(p.name for p in nogo_run.folder.iterdir())
    assert names == ["pose.json", "record.html", "record.json"]  # the earlier moves.csv is gone
    outcome = nogo_run.record["outcome"]
    assert outcome["result"] == "NO-GO" and outcome["exit_code"] == 4
    assert "tilt" in outcome["reasons"][-1] and "exceeds d_bmax" in outcome["reasons"][-1]
    assert outcome["reasons"][-1] in nogo_run.stderr
    assert nogo_run.record["path"] is None
    assert by_name(nogo_run.record, "tilt between")["decision"] == "does not conform"


def test_refused_record_names_the_file_and_the_refusal(refused_run):
    assert refused_run.returncode == 3, refused_run.stderr[-2000:]
    assert "Traceback" not in refused_run.stderr
    assert sorted(p.name for p in refused_run.folder.iterdir()) == ["record.html", "record.json"]
    record = refused_run.record
    assert record["outcome"]["result"] == "REFUSED" and record["outcome"]["exit_code"] == 3
    reason = record["outcome"]["reasons"][-1]
    # The metrology's own refusal, word for word as on stderr, naming the file.
    assert reason.startswith(f"error: {refused_run.inner}: ") and reason in refused_run.stderr
    assert record["characteristics"] == [] and record["pose"] is None and record["path"] is None
    assert record["inputs"]["inner"]["sha256"] == sha256(refused_run.inner)
    assert record["inputs"]["inner"]["points"] == 3000 and record["inputs"]["outer"]["points"] == 4000


def test_a_folder_that_cannot_be_written_is_refused_before_any_work(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    proc = oring(
        "assemble",
        REPO / "samples/nominal/inner.ply",
        REPO / "samples/nominal/outer.ply",
        "-o",
        blocker / "record",
    )
    assert proc.returncode == 3 and "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and str(blocker) in lines[0], proc.stderr
    assert "inliers" not in proc.stderr  # no fit ran


def test_record_bytes_repeat_with_a_timestamp_and_the_time_is_now_without(nogo_run):
    from planner.record import Identification
    from planner.record import assemble as assemble_in_process
    from planner.record.document import utc_timestamp

    # The Python front door, run again into the CLI run's folder with the same inputs, options and timestamp.
    record_bytes, page_bytes = (
        (nogo_run.folder / name).read_bytes() for name in ("record.json", "record.html")
    )
    options = dict(zip(NOGO_OPTIONS[::2], NOGO_OPTIONS[1::2]))
    again = assemble_in_process(
        str(nogo_run.inner),
        str(nogo_run.outer),
        str(nogo_run.folder),
        identification=Identification(serial=options["--serial"], timestamp=options["--timestamp"]),
        force=True,  # the folder holds the CLI run's record: replaced only when asked
    )
    assert again.exit_code == 4 and again.record == nogo_run.record
    assert (nogo_run.folder / "record.json").read_bytes() == record_bytes
    assert (nogo_run.folder / "record.html").read_bytes() == page_bytes
    before = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
    stamp = dt.datetime.fromisoformat(utc_timestamp(None).replace("Z", "+00:00"))
    assert before <= stamp <= dt.datetime.now(dt.timezone.utc)
    assert utc_timestamp("2026-12-17 09:30") == "2026-12-17T09:30:00Z"  # no offset: UTC
    with pytest.raises(ValueError, match="ISO 8601"):
        utc_timestamp("17/12/2026")


def test_a_bad_timestamp_is_a_usage_error(tmp_path):
    proc = oring("assemble", "a.ply", "b.ply", "-o", tmp_path, "--timestamp", "yesterday")
    assert proc.returncode == 2 and "--timestamp" in proc.stderr
    assert not (tmp_path / "record.json").exists()


def test_profile_tolerances_are_read_and_checked(tmp_path):
    from metrology.foundation.files import InputError
    from metrology.foundation.profile import load_profile

    shipped = (REPO / "metrology/profiles/default.toml").read_text()
    assert load_profile().tolerances is None
    assert load_profile(REPO / "samples/tolerances.toml").to_dict() == load_profile().to_dict()

    def profile_with(table: str):
        path = tmp_path / "profile.toml"
        path.write_text(shipped + "\n[tolerances]\n" + table + "\n")
        return load_profile(path)

    given = profile_with("inner_diameter_mm = [-0.03, 0]\ncoaxiality_mm = 0.1")
    assert given.tolerances.inner_diameter_mm == (-0.03, 0.0) and given.tolerances.coaxiality_mm == 0.1
    assert given.tolerances.cylindricity_mm is None
    for table, key in (
        ("inner_diameter_mm = [0.02, -0.02]", "inner_diameter_mm"),
        ("outer_diameter_mm = 0.02", "outer_diameter_mm"),
        ("cylindricity_mm = -0.01", "cylindricity_mm"),
        ("coaxiality_mm = nan", "coaxiality_mm"),
        ("flatness_mm = 0.01", "flatness_mm"),
    ):
        with pytest.raises(InputError, match=f"key 'tolerances.{key}'"):
            profile_with(table)


def test_a_record_never_overwrites_its_own_input(tmp_path):
    pose = tmp_path / "pose.json"
    pose.write_text("{}")
    proc = oring("assemble", pose, REPO / "samples/nominal/outer.ply", "-o", tmp_path)
    assert proc.returncode == 3 and "would overwrite the input" in proc.stderr
    assert pose.read_text() == "{}" and not (tmp_path / "record.json").exists()


def test_cylindricity_is_the_minimum_zone_where_the_pose_carries_it():
    from planner.record.characteristics import cylindricity

    part = {
        "inliers": 4000,
        "arc_deg": 360.0,
        "form_error_mm": 0.12,
        "cylindricity_mm": 0.031,
        "form": {
            "harmonic_amplitudes_mm": {str(k): 0.0 for k in range(2, 7)},
            "cylindricity_method": "MZCY",
            "filter": "harmonics 2-6",
        },
    }
    zone = cylindricity(part, "inner", 0.05, noise_mm=0.02)
    # K = 12 form terms, σ_f = 0.02·√(12/4000): U = 2σ_f(√(2 ln 12) + √2) = 0.0080 mm; conforms, 0.039 ≤ 0.05.
    assert zone["measured_mm"] == 0.031 and zone["U_mm"] == pytest.approx(0.0080, abs=1e-4)
    assert zone["decision"] == "conforms" and "MZCY" in zone["method"] and "0.1200" in zone["method"]
    peak_to_valley = cylindricity({**part, "cylindricity_mm": None}, "inner", 0.05, noise_mm=0.02)
    # Without it: the LS peak-to-valley, whose U is the noise's own peak-to-valley 2σ√(2 ln n) = 0.163 mm.
    assert peak_to_valley["measured_mm"] == 0.12 and peak_to_valley["U_mm"] == pytest.approx(0.163, abs=1e-3)
    assert peak_to_valley["decision"] == "undecided" and "peak-to-valley" in peak_to_valley["method"]


def test_the_record_carries_the_uncertainty_budget_and_its_page_the_table(safe_run):
    pose = json.loads((safe_run.folder / "pose.json").read_text())
    summary = safe_run.record["pose"]
    assert summary["uncertainty_budget"] == pose["uncertainty_budget"]
    assert summary["station_calibrated"] is False  # no --station-file: the scanner's specification
    for key in ("d_a_mm", "theta_deg", "d_b_mm"):
        assert summary["uncertainty_budget"][key]["combined"] == summary["sigma"][key]
    page = (safe_run.folder / "record.html").read_text()
    table = page[page.index('id="uncertainty-budget"') :]
    table = table[: table.index("</table>")]
    for row in ("scanner", "temperature", "datum", "combined"):
        assert f"<td>{row}</td>" in table
    assert 'data-field="pose.uncertainty_budget.d_a_mm.combined"' in table


def test_the_perpendicularity_is_of_the_face_the_datum_fitted(safe_run):
    # One front face: the record's perpendicularity is measured on the very face points that fixed the
    # mating plane in pose.json beside it (not on a second selection by another rule).
    pose = json.loads((safe_run.folder / "pose.json").read_text())
    assert pose["mating_plane"]["reference"] == "front_face"
    feature = by_name(safe_run.record, "perpendicularity")["feature"]
    assert f"{pose['mating_plane']['points']} points" in feature, feature


def test_a_mating_plane_in_front_of_the_mouth_is_said_to_be_there(tmp_path):
    pair = [REPO / "samples/nominal/inner.ply", REPO / "samples/nominal/outer.ply"]
    for shift, where in (("-45", "in front of the bore's mouth"), ("45", "into the bore, past its far end")):
        proc = oring("scan", "fit", *pair, "--mating-plane-mm", shift, "-o", tmp_path / "pose.json")
        assert proc.returncode == 3 and "Traceback" not in proc.stderr
        assert where in proc.stderr and f"--mating-plane-mm {shift}" in proc.stderr, proc.stderr
        assert "beyond the bore" not in proc.stderr


def test_non_ascii_file_names_print_no_glyph_warnings(tmp_path):
    import shutil
    import warnings

    inner, outer = tmp_path / "内筒_ø.ply", tmp_path / "外筒.ply"
    shutil.copy(REPO / "samples/nominal/inner.ply", inner)
    shutil.copy(REPO / "samples/nominal/outer.ply", outer)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = oring("scan", "fit", inner, outer, "-o", tmp_path / "pose.json", "--plot", tmp_path / "fit.png")
        record = oring("assemble", inner, outer, "-o", tmp_path / "record")
    assert fit.returncode == 0 and record.returncode == 0, fit.stderr + record.stderr
    assert "Glyph" not in fit.stderr + record.stderr
    assert not [w for w in caught if "Glyph" in str(w.message)]
    assert "内筒_ø.ply" in (tmp_path / "record" / "record.html").read_text()  # the name kept, as text


def test_a_tiny_uncertainty_prints_with_its_own_digits_on_the_page(safe_run):
    # A 1M-point clean pair's σ(d_a) is ~0.01 µm: the page's pose table and budget must not print it as
    # zero (± 0.0000 mm, 0.00 µm), the characteristics table's rule (two significant digits).
    import copy
    import re

    from planner.record.page import render_page

    record = copy.deepcopy(safe_run.record)
    tiny = 1e-5  # σ(d_a) ~ 10 nm
    for key in record["pose"]["sigma"]:
        record["pose"]["sigma"][key] *= tiny
    for quantity in record["pose"]["uncertainty_budget"].values():
        for name in quantity:
            quantity[name] *= tiny
    for characteristic in record["characteristics"]:
        for key in ("U_mm", "U_deg"):
            if characteristic.get(key):
                characteristic[key] *= tiny
    page = render_page(record, residual_maps=[], pose_figure=None, path_figure=None)
    pose_table = page[page.index("<h2>Pose</h2>") :]
    pose_table = pose_table[: pose_table.index("</table>")]
    u_shown = re.findall(r'± <span class="num" data-field="([\w.]+)"[^>]*>([0-9.]+)<', pose_table)
    assert len(u_shown) == 3 and all(float(text) > 0 for _, text in u_shown), u_shown
    budget = re.findall(r'data-field="pose\.uncertainty_budget\.([\w.]+)" data-scale="1000">([0-9.]+)<', page)
    nonzero = [(name, text) for name, text in budget if lookup_budget(record, name) > 0]
    assert nonzero and all(float(text) > 0 for _, text in nonzero), nonzero


def test_the_pose_table_states_the_u_d_a_and_theta_are_decided_with(safe_run):
    # One U of d_a on the page: near zero d_a is a folded quantity whose U (Monte Carlo over the
    # covariance, the characteristic's) is not 2σ(d_a); the pose table must not print a second one.
    page = (safe_run.folder / "record.html").read_text()
    pose_table = page[page.index("<h2>Pose</h2>") :]
    pose_table = pose_table[: pose_table.index("</table>")]
    for symbol, key in (("d_a", "U_mm"), ("θ", "U_deg")):
        index = next(k for k, c in enumerate(safe_run.record["characteristics"]) if c["symbol"] == symbol)
        assert f'data-field="characteristics.{index}.{key}"' in pose_table, symbol
    assert 'data-field="pose.sigma.d_a_mm"' not in pose_table


def lookup_budget(record: dict, dotted: str) -> float:
    quantity, name = dotted.split(".")
    return record["pose"]["uncertainty_budget"][quantity][name]


def test_each_warning_of_the_pose_is_said_once_on_stderr(tmp_path):
    # A 150° view: the pose carries warnings, which the scan, the plan and the record each know of.
    run = assemble(
        REPO / "samples/partial_arc/inner.ply", REPO / "samples/partial_arc/outer.ply", tmp_path / "r"
    )
    assert run.returncode in (0, 4), run.stderr[-2000:]
    warnings = run.record["warnings"]
    assert warnings, "the 150° sample is expected to carry warnings"
    said = [line for line in run.stderr.splitlines() if line.startswith("warning: ")]
    for warning in warnings:
        assert sum(warning in line for line in said) == 1, (warning, said)
