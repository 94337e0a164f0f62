"""The station (issue 22, items 2 and 3's station half): ``[scanner]``, its Type B terms, ``oring calibrate``
and ``--station FILE``, and pose.json's ``uncertainty_budget``, on a station with a triangulation
scanner's view-dependent bias (tests/station_scans.py)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib
from station_scans import StationSpec, trials, work_spec, write_station_pair

from metrology.foundation.files import InputError
from metrology.foundation.profile import DeviceProfile, load_profile
from metrology.foundation.scanner import ScannerSpec
from metrology.measure import measure_pair
from metrology.pose.station_file import parse_station
from metrology.station import calibrate_station

REPO = Path(__file__).resolve().parents[1]
CERTIFICATE = REPO / "samples" / "master_certificate.toml"
ARC_DEG = 200.0
POINTS = 20_000  # a part, as the bench (fewer leave the fit's own scatter at microns)
QUANTITIES = ("d_a_mm", "theta_deg", "d_b_mm", "inner_radius_mm", "outer_radius_mm")


def ideal_parts():
    """The shipped profile with ideal parts (form_prior_mm 0): the station's terms alone are on trial."""
    return dataclasses.replace(load_profile(), form_prior_mm=0.0)


@pytest.fixture(scope="module")
def station_run(tmp_path_factory):
    """4 master scans calibrated at 200°, then 5 work pieces measured with and without the station file."""
    folder = tmp_path_factory.mktemp("station")
    station, rows = trials(
        folder, ARC_DEG, 4, range(5), ideal_parts(), str(CERTIFICATE), measure_pair, calibrate_station, POINTS
    )
    return {"folder": folder, "station": station, "rows": rows}


def _rms(values) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


# --- [scanner] -----------------------------------------------------------------------------------------
def test_the_shipped_profile_states_a_line_scanners_class_and_a_user_may_declare_it_ideal():
    scanner = load_profile().scanner
    assert scanner.probing_form_mpe_mm > 0 and scanner.probing_size_mpe_mm > 0 and not scanner.ideal
    assert (
        scanner.part_temperature_c == 20.0 and scanner.outer_expansion_per_k > scanner.inner_expansion_per_k
    )
    data = tomllib.loads((REPO / "metrology" / "profiles" / "default.toml").read_text())
    data["scanner"] = {"probing_form_mpe_mm": 0, "probing_size_mpe_mm": 0}
    ideal = DeviceProfile.from_mapping(data, "mine.toml").scanner
    assert ideal.ideal and ideal.part_temperature_c == 20.0  # the rest keep their defaults


@pytest.mark.parametrize(
    "table, message",
    [
        ({"noise_mm": -0.01}, "key 'scanner.noise_mm': must not be negative"),
        ({"probing_form_mpe_mm": True}, "key 'scanner.probing_form_mpe_mm': expected a finite number"),
        ({"part_temperature_c": 400.0}, "key 'scanner.part_temperature_c': must lie in"),
        ({"colour": 1.0}, "key 'scanner.colour': unknown key"),
        ("fast", "key 'scanner': expected a table"),
    ],
)
def test_a_bad_scanner_table_is_one_line_naming_the_file_and_key(table, message):
    data = tomllib.loads((REPO / "metrology" / "profiles" / "default.toml").read_text())
    data["scanner"] = table
    with pytest.raises(InputError) as error:
        DeviceProfile.from_mapping(data, "mine.toml")
    assert str(error.value).startswith("mine.toml: " + message) and "\n" not in str(error.value)


# --- uncalibrated: the specification as Type B terms, the budget ---------------------------------------
def test_uncalibrated_work_pieces_lie_within_3_sigma_of_the_specification(station_run):
    rows = [row for row in station_run["rows"] if not row.calibrated]
    for row in rows:
        for key in QUANTITIES:
            assert abs(row.errors[key]) <= 3.0 * row.sigmas[key], (key, row.errors[key], row.sigmas[key])
    # The station's bias is real: the offset is off by microns, more than the points alone would say.
    assert max(abs(row.errors["d_a_mm"]) for row in rows) > 0.002


def test_the_budget_names_each_contribution_and_sums_to_sigma_and_covariance(station_run, tmp_path):
    inner, outer, _ = write_station_pair(work_spec(ARC_DEG, 0, points_per_part=POINTS), 0, tmp_path, "w")
    document = measure_pair(str(inner), str(outer), profile=ideal_parts()).document
    budget = document["uncertainty_budget"]
    assert set(budget) == set(QUANTITIES)
    assert (
        document["station"]["calibrated"] is False and document["station"]["scanner"]["probing_form_mpe_mm"]
    )
    for key in ("d_a_mm", "theta_deg", "d_b_mm"):
        row = budget[key]
        assert {"scanner", "temperature", "datum", "combined"} <= set(row)
        parts = [value for name, value in row.items() if name != "combined"]
        assert row["combined"] == pytest.approx(math.sqrt(sum(v * v for v in parts)), rel=2e-3)
        assert row["combined"] == pytest.approx(document["sigma"][key], rel=2e-3)
        # A 200° view of a line scanner: its form is a real share, though both parts see the same law of the
        # sensor, which moves their axes much alike (the tilt least of all).
        assert row["scanner"] > 0.2 * row["combined"]
    for role in ("inner", "outer"):
        row = budget[f"{role}_radius_mm"]
        assert row["combined"] == pytest.approx(document[role]["sigma"]["radius_mm"], rel=2e-3)
        size = load_profile().scanner.probing_size_mpe_mm / (2 * math.sqrt(3))
        assert row["scanner"] >= size * (1 - 2e-3)  # the size MPE, rectangular, at least


def test_an_ideal_scanner_adds_nothing_and_a_warm_part_is_reported_at_20_degrees(tmp_path):
    inner, outer, _ = write_station_pair(
        StationSpec(arc_deg=ARC_DEG, points_per_part=POINTS).without_bias(), 5, tmp_path, "w"
    )
    base = ideal_parts()
    ideal = dataclasses.replace(base, scanner=ScannerSpec(probing_form_mpe_mm=0.0, probing_size_mpe_mm=0.0))
    cold = measure_pair(str(inner), str(outer), profile=ideal)
    assert cold.document["uncertainty_budget"]["d_a_mm"]["scanner"] == 0.0
    assert "scanner declared ideal" in "\n".join(cold.summary())  # not "the specification enters σ"
    warm_scanner = dataclasses.replace(ideal.scanner, part_temperature_c=30.0)
    warm = measure_pair(str(inner), str(outer), profile=dataclasses.replace(ideal, scanner=warm_scanner))
    for role in ("inner", "outer"):
        scale = 1.0 - warm_scanner.expansion_per_k(role) * 10.0
        radius = getattr(cold, f"{role}_fit").cylinder.radius
        assert getattr(warm, f"{role}_fit").cylinder.radius == pytest.approx(radius * scale, abs=1e-9)
        budget = warm.document["uncertainty_budget"][f"{role}_radius_mm"]["temperature"]
        assert budget > cold.document["uncertainty_budget"][f"{role}_radius_mm"]["temperature"]


# --- calibrated (ISO 15530-3) ------------------------------------------------------------------------------
def test_calibrated_work_pieces_are_within_5_microns_with_sigma_no_more_than_3x_the_error(station_run):
    rows = [row for row in station_run["rows"] if row.calibrated]
    lengths = ("d_a_mm", "d_b_mm", "inner_radius_mm", "outer_radius_mm")
    for key in lengths:
        assert _rms([row.errors[key] for row in rows]) <= 0.005, key
    # σ no more than 3× the RMS error, over the lengths together (a handful of pieces per quantity would
    # judge σ on an RMS of four draws).
    error = _rms([row.errors[key] for row in rows for key in lengths])
    sigma = _rms([row.sigmas[key] for row in rows for key in lengths])
    assert sigma <= 3.0 * error, (sigma, error)
    # Within 3σ as SPEC §3 counts it (≥ 95 %: here at most one of the 25 figures), none beyond 4σ.
    z = [abs(row.errors[key]) / row.sigmas[key] for row in rows for key in QUANTITIES]
    assert sum(value > 3.0 for value in z) <= 1 and max(z) <= 4.0, z
    assert not any(row.warnings for row in rows)  # seen as the master was, measured as the master was
    # One estimator for the masters and the work pieces: the masters repeat to their points' own level (a
    # test of the form, firing on the station's beam pattern in one scan and not the next, scattered the
    # spigot's radius by 4 µm and σ(d_a) to 7 µm), and the station adds nothing their points explain.
    calibration = station_run["station"].calibration
    for role in ("inner", "outer"):
        assert calibration.reproducibility_radius_mm[role] <= 0.002, role
    assert _rms([row.sigmas["d_a_mm"] for row in rows]) <= 0.004
    # The calibration removes what the specification only bounds.
    uncalibrated = [row for row in station_run["rows"] if not row.calibrated]
    assert _rms([r.errors["outer_radius_mm"] for r in rows]) < _rms(
        [r.errors["outer_radius_mm"] for r in uncalibrated]
    )


def test_the_station_adds_of_its_spread_only_what_the_masters_points_do_not_explain(station_run):
    calibration = station_run["station"].calibration
    n = calibration.scans
    # An earlier file states no points share: all of u_p² (1 + 1/n) is added, as it was.
    text = "\n".join(
        line for line in station_run["station"].text.splitlines() if not line.startswith("points_")
    )
    earlier = parse_station(text.encode(), "earlier.toml")
    assert np.allclose(earlier.points_pose, 0.0) and earlier.points_radius_mm == {"inner": 0.0, "outer": 0.0}
    u_cal = calibration.certificate_u["inner_radius_mm"] ** 2
    spread = calibration.reproducibility_radius_mm["inner"] ** 2
    assert earlier.radius_variance("inner") == pytest.approx(spread * (1 + 1 / n) + u_cal)
    beyond = max(spread - calibration.points_radius_mm["inner"] ** 2, 0.0)
    assert calibration.radius_variance("inner") == pytest.approx(beyond + spread / n + u_cal)
    # The pose's: never less than the bias estimate's and the certificate's, never more than all of u_p².
    added, full = calibration.pose_covariance(), earlier.pose_covariance()
    floor = calibration.reproducibility_pose / n
    round_off = 1e-5 * float(np.abs(full).max())  # the file's 4 digits, a rank-deficient spread of 4 scans
    assert np.linalg.eigvalsh(added - floor).min() >= -round_off
    assert np.linalg.eigvalsh(full - added).min() >= -round_off
    assert calibration.form_prior_mm == 0.0


def test_a_work_piece_measured_under_another_form_prior_is_warned_about(station_run, tmp_path):
    inner, outer, _ = write_station_pair(work_spec(ARC_DEG, 2, points_per_part=POINTS), 2, tmp_path, "w")
    profile = dataclasses.replace(ideal_parts(), form_prior_mm=0.01)
    m = measure_pair(str(inner), str(outer), profile=profile, station=station_run["station"].calibration)
    assert sum("form prior of 0.01 mm, the station's masters with 0 mm" in w for w in m.pose.warnings) == 2


def test_a_formed_work_piece_declared_ideal_is_refused_on_the_calibrated_station(station_run, tmp_path):
    from independent_form import Form

    calibration = station_run["station"].calibration
    mean_mm, spread_mm = calibration.cylindricity_mm["outer"]
    assert 0.0 < mean_mm < 0.01 and spread_mm > 0.0  # the station's own pattern on the master's bore
    # A 20 µm oval measured as an ideal part, as the masters were, read d_a 10 µm off with σ 2.5 µm.
    spec = work_spec(ARC_DEG, 1, points_per_part=POINTS, outer_form=Form(oval_mm=0.02, phase_deg=30.0))
    inner, outer, _ = write_station_pair(spec, 1, tmp_path, "oval")
    with pytest.raises(InputError) as error:
        measure_pair(str(inner), str(outer), profile=ideal_parts(), station=calibration)
    message = str(error.value)
    assert message.startswith(str(outer)) and "outer part: cylindricity" in message and "\n" not in message
    assert "form_prior_mm" in message


def test_a_master_certified_off_axis_is_warned_about(station_run, tmp_path):
    # The certificate states magnitudes: a residual offset's direction is taken along the scans' mean.
    certificate = tmp_path / "off_axis.toml"
    certificate.write_text(CERTIFICATE.read_text().replace("d_a_mm = 0.0\n", "d_a_mm = 0.01\n", 1))
    folder = station_run["folder"]
    pairs = [(folder / f"master{k}_inner.ply", folder / f"master{k}_outer.ply") for k in range(4)]
    lines = []
    calibrate_station(pairs, str(certificate), profile=ideal_parts(), progress=lines.append)
    assert sum("are magnitudes" in line and "off_axis.toml" in line for line in lines) == 1


def test_a_part_whose_surface_is_as_quiet_as_stated_is_not_called_noisy():
    # The shipped scene: each part's cloud holds O-rings and faces, whose neighbourhoods read far more
    # "noise" than the band's residuals carry (RMS 16 µm): the scanner's 20 µm is not contradicted.
    m = measure_pair(str(REPO / "samples/scene/scene.ply"), None)
    assert m.inner_fit.rms_residual_mm < 0.03  # the band itself is quiet
    assert not any("noise_mm" in warning for warning in m.pose.warnings), m.pose.warnings


def test_a_cloud_noisier_than_the_scanner_states_is_warned_about(tmp_path):
    inner, outer, _ = write_station_pair(work_spec(270.0, 3, points_per_part=8000), 3, tmp_path, "noisy")
    quiet = ideal_parts()  # the station's 20 µm clouds against a scanner stated at 5 µm, then at 20 µm
    stated = dataclasses.replace(quiet, scanner=dataclasses.replace(quiet.scanner, noise_mm=0.005))
    noisy = measure_pair(str(inner), str(outer), profile=stated).pose.warnings
    assert sum("specified noise_mm (5 µm)" in warning for warning in noisy) == 2, noisy
    assert not any("noise_mm" in w for w in measure_pair(str(inner), str(outer), profile=quiet).pose.warnings)
    cylinder = _oring("scan", "cylinder", outer, "--role", "outer", "--json")
    document = json.loads(cylinder.stdout)  # scan cylinder's σ holds the specification as scan fit's does
    budget = document["uncertainty_budget"]["radius_mm"]
    assert budget["scanner"] > 0
    assert budget["combined"] == pytest.approx(document["sigma"]["radius_mm"], rel=2e-3)


def test_the_view_is_the_arc_its_points_cover_densely_not_one_strays_reach():
    from metrology.pose.station_terms import seen_azimuths

    rng = np.random.default_rng(4)
    arc = np.radians(rng.uniform(-100.0, 100.0, 15_000) + 40.0)  # 200° centred at 40°
    strays = rng.uniform(0.0, 2.0 * math.pi, 12)  # a few strays inside the band, anywhere round the axis
    arc_deg, middle_rad = seen_azimuths(np.concatenate([arc, strays]))
    assert arc_deg == pytest.approx(200.0, abs=3.0)
    assert math.degrees(middle_rad) == pytest.approx(40.0, abs=2.0)
    assert seen_azimuths(rng.uniform(0.0, 2.0 * math.pi, 20_000))[0] == 360.0


def test_the_station_file_reads_back_what_was_calibrated(station_run):
    station = station_run["station"]
    calibration = station.calibration
    assert calibration.scans == 4 and calibration.date == "2026-01-01"
    assert calibration.views["inner"].arc_deg == pytest.approx(ARC_DEG, abs=5)
    assert calibration.views["outer"].sensor_mm is not None
    # The bore's bias: the grazing beam pushes its wall outward, the scale by 4 µm more.
    assert 0.004 < calibration.bias_radius_mm["outer"] < 0.0125
    # A covariance (4 scans give it rank 3 at most; written at 4 digits, its zero eigenvalue is round-off).
    spread = calibration.reproducibility_pose
    assert np.linalg.eigvalsh(spread).min() >= -1e-3 * np.abs(spread).max()
    assert np.linalg.eigvalsh(calibration.pose_covariance()).min() > 0  # the certificate's term on top


def test_a_work_piece_seen_otherwise_is_warned_about(station_run, tmp_path):
    inner, outer, _ = write_station_pair(work_spec(300.0, 1, points_per_part=POINTS), 1, tmp_path, "wide")
    m = measure_pair(
        str(inner), str(outer), profile=ideal_parts(), station=station_run["station"].calibration
    )
    assert any("seen otherwise than at calibration (arc 3" in warning for warning in m.pose.warnings)
    assert m.document["station"]["calibrated"] is True and m.document["station"]["scans"] == 4


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace('schema = "oring.station/1"', 'schema = "x"'), "key 'schema'"),
        (lambda t: t.replace("scans = 4", "scans = 3"), "key 'scans'"),
        (
            lambda t: t.replace("[bias]\n", "[bias]\nnothing = 1\n").replace(
                "offset_mm = [", "offset = [", 1
            ),
            "key 'offset_mm'",
        ),
        (lambda t: t.replace("[view.outer]", "[view.other]"), "key 'outer'"),
        (lambda t: t.replace("outer_cylindricity_mm = [", "outer_cylindricity_mm = [-1, "), "form"),
    ],
)
def test_a_bad_station_file_is_one_line_naming_the_key(station_run, edit, message):
    with pytest.raises(InputError) as error:
        parse_station(edit(station_run["station"].text).encode(), "station.toml")
    assert str(error.value).startswith("station.toml") and message in str(error.value)


def _oring(*args, cwd=REPO):
    return subprocess.run(
        [sys.executable, "-c", "import cli; cli.main()", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )


def test_calibrate_and_scan_fit_station_on_the_command_line(station_run, tmp_path):
    folder = station_run["folder"]
    scans = [folder / f"master{k}_{role}.ply" for k in range(4) for role in ("inner", "outer")]
    profile = tmp_path / "ideal_parts.toml"  # the fixture's profile, as a file
    shipped = (REPO / "metrology" / "profiles" / "default.toml").read_text()
    profile.write_text(re.sub(r"(?m)^form_prior_mm = .*$", "form_prior_mm = 0.0", shipped))
    station = tmp_path / "station.toml"
    done = _oring(
        "calibrate",
        "--certificate",
        CERTIFICATE,
        "-o",
        station,
        *scans,
        "--date",
        "2026-01-01",
        "--profile",
        profile,
    )
    assert done.returncode == 0, done.stderr
    assert "ISO 15530-3 asks for 20" in done.stderr
    # The command wraps the front door: the same scans, profile and date, the same bytes.
    assert station.read_text() == station_run["station"].text
    pose = tmp_path / "pose.json"
    work = [folder / "work0_inner.ply", folder / "work0_outer.ply"]
    done = _oring("scan", "fit", *work, "--station", station, "-o", pose)
    assert done.returncode == 0, done.stderr
    document = json.loads(pose.read_text())
    assert document["station"]["calibrated"] is True and "station" in document["uncertainty_budget"]["d_a_mm"]
    odd = _oring("calibrate", "--certificate", CERTIFICATE, "-o", tmp_path / "s.toml", *scans[:3])
    assert odd.returncode == 2 and "pairs of scans" in odd.stderr
    few = _oring("calibrate", "--certificate", CERTIFICATE, "-o", tmp_path / "s.toml", *scans[:6])
    assert few.returncode == 3 and "at least 4" in few.stderr and not (tmp_path / "s.toml").exists()
    bad = _oring("scan", "fit", *work, "--station", CERTIFICATE)
    assert bad.returncode == 3 and "key 'schema'" in bad.stderr and "Traceback" not in bad.stderr


def test_the_shipped_example_station_file_reads():
    station = parse_station((REPO / "samples" / "station_example.toml").read_bytes(), "station_example.toml")
    assert station.scans == 5 and station.certificate == "master_certificate.toml"
    assert station.views["inner"].sensor_mm is not None and 195 <= station.views["outer"].arc_deg <= 210


@pytest.fixture(scope="module")
def bands():
    """A 40 mm bore's band over 150°, 270° and 360° (5 µm noise, 6,000 points), each fitted, and a sensor."""
    from metrology.fitting.fit import fit_cylinder

    rng = np.random.default_rng(4)
    out = {}
    for arc in (150.0, 270.0, 360.0):
        phi = np.radians(arc) * (rng.random(6000) - 0.5)
        z = rng.uniform(0.0, 30.0, 6000)
        r = 40.0 + rng.normal(0.0, 0.005, 6000)
        points = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
        out[arc] = (points, fit_cylinder(points, nominal_radius_mm=40.0))
    return out, np.array([-20.0, 0.0, -100.0])  # across the axis from the visible wall, before the mouth


def test_the_form_term_grows_as_the_view_narrows_and_a_full_band_keeps_the_size_alone(bands):
    from metrology.pose.scanner_terms import scanner_covariance

    fits, sensor = bands
    scanner = load_profile().scanner
    position = {}
    for arc, (points, fit) in fits.items():
        covariance = scanner_covariance(fit, points, sensor, scanner, "outer")
        position[arc] = math.sqrt(0.5 * (covariance[0, 0] + covariance[1, 1]))
        assert covariance[4, 4] >= (scanner.probing_size_mpe_mm / (2 * math.sqrt(3))) ** 2 * (1 - 1e-9)
    assert position[150.0] > position[270.0] > 10 * position[360.0]
    assert position[150.0] > 0.002  # microns of offset a 25 µm form MPE can hide on a narrow view
    points, fit = fits[150.0]
    each = np.tile(sensor, (len(points), 1))  # per-point sensors, all the same: the same term
    np.testing.assert_allclose(
        scanner_covariance(fit, points, each, scanner, "outer"),
        scanner_covariance(fit, points, sensor, scanner, "outer"),
        rtol=1e-9,
        atol=1e-18,
    )
    ideal = ScannerSpec(probing_form_mpe_mm=0.0, probing_size_mpe_mm=0.0)
    assert not scanner_covariance(fit, points, sensor, ideal, "outer").any()
