"""pose.json's reader (metrology.pose.pose_file.read_pose): every field range-checked, units honoured (SPEC
§3)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pose_docs import pose_document, write_pose

from metrology.pose.pose_file import check_pose_values, read_pose
from metrology.reading.io import InputError


def refused(tmp_path, document, *fragments):
    """read_pose's one-line message for a bad document; it names the file and each fragment."""
    path = write_pose(tmp_path, document)
    with pytest.raises(InputError) as err:
        read_pose(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, message
    return message


def test_a_valid_pose_reads_back_in_mm_and_degrees(tmp_path):
    record = read_pose(write_pose(tmp_path, pose_document(d_a_mm=0.09, theta_deg=0.05, direction_deg=30.0)))
    assert record.d_a_mm == 0.09 and record.theta_deg == 0.05 and record.direction_deg == 30.0
    assert record.d_b_mm == pytest.approx(0.09 + 40 * math.sin(math.radians(0.05)), abs=1e-6)
    assert np.hypot(*record.offset_mm) == pytest.approx(0.09, abs=1e-6)
    assert np.asarray(record.covariance).shape == (4, 4)
    assert record.mating_plane_datum == "front_face" and record.warnings == ()
    assert len(record.sha256) == 64


def test_honest_rounding_is_accepted_over_many_poses(tmp_path):
    # The consistency tolerances must not refuse what the writer's 6-decimal rounding gives.
    rng = np.random.default_rng(3)
    for _ in range(200):
        document = pose_document(
            d_a_mm=rng.uniform(0, 0.2),
            theta_deg=rng.uniform(0, 0.2),
            direction_deg=rng.uniform(0, 360),
            tilt_direction_deg=rng.uniform(0, 360),
            lever_mm=rng.uniform(10, 80),
        )
        read_pose(write_pose(tmp_path, document))


def test_pose_units_m_are_converted(tmp_path):
    mm = pose_document(d_a_mm=0.1, theta_deg=0.05)
    metres = json.loads(json.dumps(mm))
    metres["units"]["length"] = "m"
    for key in ("d_a_mm", "lever_mm", "d_b_mm"):
        metres[key] = mm[key] / 1000.0
    metres["offset_mm"] = [v / 1000.0 for v in mm["offset_mm"]]
    metres["sigma"]["d_a_mm"] /= 1000.0
    metres["sigma"]["d_b_mm"] /= 1000.0
    metres["mating_plane"]["sigma_axial_mm"] /= 1000.0
    scale = np.array([1e-3, 1e-3, 1.0, 1.0])
    metres["covariance"] = (np.asarray(mm["covariance"]) * np.outer(scale, scale)).tolist()
    a, b = read_pose(write_pose(tmp_path, mm, "mm.json")), read_pose(write_pose(tmp_path, metres, "m.json"))
    for key in (
        "d_a_mm",
        "lever_mm",
        "d_b_mm",
        "sigma_d_a_mm",
        "sigma_d_b_mm",
        "mating_plane_sigma_axial_mm",
    ):
        assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-9), key
    np.testing.assert_allclose(b.offset_mm, a.offset_mm, rtol=1e-9)
    np.testing.assert_allclose(b.covariance, a.covariance, rtol=1e-9)
    assert b.lever_mm == pytest.approx(40.0)  # planned in mm, not as 0.04 mm


def test_pose_units_in_and_rad_are_converted(tmp_path):
    document = pose_document(d_a_mm=0.127, theta_deg=0.08, direction_deg=45.0)
    document["units"] = {"length": "in", "angle": "rad"}
    for key in ("d_a_mm", "lever_mm", "d_b_mm"):
        document[key] /= 25.4
    document["offset_mm"] = [v / 25.4 for v in document["offset_mm"]]
    document["sigma"] = {
        k: v / 25.4 if k.endswith("_mm") else math.radians(v) for k, v in document["sigma"].items()
    }
    document["mating_plane"]["sigma_axial_mm"] /= 25.4
    document["theta_deg"] = math.radians(0.08)
    document["direction_deg"] = math.radians(45.0)
    document["covariance"] = (
        np.asarray(document["covariance"]) * np.outer(*[[1 / 25.4] * 2 + [1, 1]] * 2)
    ).tolist()
    record = read_pose(write_pose(tmp_path, document))
    assert record.d_a_mm == pytest.approx(0.127, abs=1e-9)
    assert record.theta_deg == pytest.approx(0.08, rel=1e-9) and record.direction_deg == pytest.approx(45.0)


@pytest.mark.parametrize(
    "units, field",
    [
        ({"length": "furlong", "angle": "deg"}, "units.length"),
        ({"length": "mm", "angle": "grad"}, "units.angle"),
        ({"length": "mm"}, "units.angle"),
        ("mm", "units"),
    ],
)
def test_unknown_units_are_refused(tmp_path, units, field):
    refused(tmp_path, dict(pose_document(), units=units), f"field '{field}'")


@pytest.mark.parametrize("theta_deg", [359.9, 180.0, 720.0, 90.0, -0.1])
def test_wrapped_tilt_is_refused_not_planned_safe(tmp_path, theta_deg):
    refused(tmp_path, dict(pose_document(), theta_deg=theta_deg), "field 'theta_deg'", "[0, 90)")


@pytest.mark.parametrize(
    "path, value, field, words",
    [
        (("d_a_mm",), -0.01, "d_a_mm", "≥ 0"),
        (("lever_mm",), 0.0, "lever_mm", "positive"),
        (("d_b_mm",), float("inf"), "d_b_mm", "finite"),
        (("direction_deg",), float("nan"), "direction_deg", "finite"),
        (("d_a_mm",), "0.1", "d_a_mm", "finite number"),
        (("d_a_mm",), True, "d_a_mm", "finite number"),
        (("sigma", "d_a_mm"), float("nan"), "sigma.d_a_mm", "finite"),
        (("sigma", "theta_deg"), -0.001, "sigma.theta_deg", "≥ 0"),
        (("sigma", "d_b_mm"), -1.0, "sigma.d_b_mm", "≥ 0"),
        (("mating_plane", "sigma_axial_mm"), -0.1, "sigma_axial_mm", "≥ 0"),
        (("offset_mm",), [0.1], "offset_mm", "list of 2"),
        (("tilt",), [0.0, float("nan")], "tilt[1]", "finite"),
    ],
)
def test_out_of_range_fields_are_refused_by_name(tmp_path, path, value, field, words):
    document = pose_document()
    container = document
    for key in path[:-1]:
        container = container[key]
    container[path[-1]] = value
    refused(tmp_path, document, field, words)


def test_nan_sigma_is_refused(tmp_path):
    document = pose_document()
    document["sigma"]["d_b_mm"] = float("nan")
    refused(tmp_path, document, "field 'sigma.d_b_mm'", "finite")


def test_inconsistent_d_b_is_refused(tmp_path):
    document = pose_document(d_a_mm=0.05, theta_deg=0.05)
    document["d_b_mm"] = round(document["d_b_mm"] - 0.01, 6)  # an edited worst case
    refused(tmp_path, document, "field 'd_b_mm'", "d_a + lever·sin θ")
    document["d_b_mm"] = round(document["d_b_mm"] + 0.01 + 5e-6, 6)  # 5 µm: beyond rounding
    refused(tmp_path, document, "field 'd_b_mm'")


def test_offset_tilt_and_direction_must_agree_with_d_a_and_theta(tmp_path):
    document = pose_document(d_a_mm=0.1, theta_deg=0.05, direction_deg=30.0)
    refused(tmp_path, dict(document, offset_mm=[0.0, 0.2]), "field 'offset_mm'", "d_a_mm")
    refused(tmp_path, dict(document, tilt=[0.01, 0.0]), "field 'tilt'", "sin θ")
    refused(tmp_path, dict(document, direction_deg=120.0), "field 'direction_deg'", "direction")


def test_direction_is_wrapped_to_0_360(tmp_path):
    document = dict(pose_document(direction_deg=30.0), direction_deg=390.0)
    assert read_pose(write_pose(tmp_path, document)).direction_deg == pytest.approx(30.0)
    assert check_pose_values({"direction_deg": -90.0})["direction_deg"] == 270.0


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda c: c[0].__setitem__(1, 1e-6), "not symmetric"),
        (lambda c: c[0].__setitem__(0, -4e-6), "not positive semi-definite"),
        (lambda c: c[2].__setitem__(3, float("nan")), "covariance[2][3]"),
        (lambda c: c.pop(), "4 rows"),
        (lambda c: c[1].append(0.0), "covariance[1]"),
    ],
)
def test_covariance_must_be_finite_symmetric_and_positive_semidefinite(tmp_path, mutate, words):
    document = pose_document()
    mutate(document["covariance"])
    refused(tmp_path, document, "covariance", words)


def test_not_credible_pose_is_refused(tmp_path):
    message = refused(
        tmp_path,
        pose_document(credible=False, warnings=["arc 40° too short"]),
        "pose was not measured credibly",
        "arc 40° too short",
    )
    assert "field" not in message
    refused(tmp_path, dict(pose_document(), quality={"credible": "yes", "warnings": []}), "quality.credible")


def test_warnings_of_a_credible_pose_are_kept(tmp_path):
    record = read_pose(write_pose(tmp_path, pose_document(warnings=["form error 30 µm"])))
    assert record.warnings == ("form error 30 µm",)


@pytest.mark.parametrize(
    "key",
    [
        "offset_mm",
        "tilt",
        "covariance",
        "mating_plane",
        "quality",
        "sigma",
        "units",
        "direction_deg",
        "lever_mm",
        "inner",
    ],
)
def test_missing_fields_are_refused_by_name(tmp_path, key):
    document = pose_document()
    del document[key]
    refused(tmp_path, document, f"field '{key}'", "missing")


def test_mating_plane_datum_and_normal_are_checked(tmp_path):
    document = pose_document()
    document["mating_plane"]["datum"] = "guess"
    refused(tmp_path, document, "mating_plane.datum")
    document = pose_document()
    document["mating_plane"]["normal"] = [0.0, 0.0, 2.0]
    refused(tmp_path, document, "mating_plane.normal", "unit vector")


@pytest.mark.parametrize(
    "content, words",
    [
        (b"", "empty file"),
        (b"[1, 2]", "JSON object"),
        (b'{"schema": "oring.path/1"}', "unknown schema"),
        (b"\xff\xfe", "UTF-16 text"),
        (b"\xef\xbb\xbf\xff", "not valid JSON"),
    ],
)
def test_unreadable_documents_are_refused(tmp_path, content, words):
    path = tmp_path / "pose.json"
    path.write_bytes(content)
    with pytest.raises(InputError, match=words):
        read_pose(path)
    with pytest.raises(InputError, match="no such file"):
        read_pose(tmp_path / "absent.json")
    with pytest.raises(InputError, match="directory"):
        read_pose(tmp_path)


# ------------------------------------------------------------------------------------------- fuzzing
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st

JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**400), max_value=10**400)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=5), inner, max_size=4),
    max_leaves=10,
)


def _leaves(document, prefix=()):
    """Key paths of every value in a nested document (dicts and lists)."""
    items = document.items() if isinstance(document, dict) else enumerate(document)
    for key, value in items:
        yield prefix + (key,)
        if isinstance(value, (dict, list)):
            yield from _leaves(value, prefix + (key,))


LEAVES = list(_leaves(pose_document()))


def _accepted_or_refused(path):
    """read_pose either refuses with one line (InputError) or returns a pose in its physical ranges."""
    try:
        record = read_pose(path)
    except InputError as err:
        assert "\n" not in str(err) and str(err).startswith(str(path))
        return
    assert 0.0 <= record.theta_deg < 90.0 and record.d_a_mm >= 0.0 and record.lever_mm > 0.0
    assert 0.0 <= record.direction_deg < 360.0 and record.sigma_d_b_mm >= 0.0
    assert np.all(np.isfinite(record.covariance)) and np.all(np.isfinite(record.offset_mm))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from(LEAVES), JSON_VALUES), min_size=1, max_size=3))
def test_mutated_pose_documents_are_refused_or_read_correctly_never_crash(tmp_path, mutations):
    document = pose_document()
    for key_path, value in mutations:
        container = document
        try:
            for key in key_path[:-1]:
                container = container[key]
            container[key_path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation replaced the container
    path = tmp_path / "pose.json"
    path.write_text(json.dumps(document, allow_nan=True))
    _accepted_or_refused(path)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200), st.integers(min_value=0, max_value=2000))
def test_random_bytes_in_a_pose_file_are_refused_cleanly(tmp_path, noise, position):
    valid = json.dumps(pose_document()).encode()
    path = tmp_path / "pose.json"
    for content in (noise, valid[:position] + noise + valid[position + len(noise) :]):
        path.write_bytes(content)
        _accepted_or_refused(path)


def test_a_pose_written_in_metres_reads_back_as_the_same_pose_in_mm(tmp_path):
    """The committed pose with every length divided by 1000 and units "m": 6 decimals of a metre are
    coarser than 6 of a millimetre, so the consistency checks must allow the file's own rounding."""
    from conftest import REPO

    document = json.loads((REPO / "samples" / "pose.json").read_text())
    metres = json.loads(json.dumps(document))
    for key in ("d_a_mm", "d_b_mm", "lever_mm"):
        metres[key] = round(document[key] / 1000.0, 9)
    metres["offset_mm"] = [round(value / 1000.0, 9) for value in document["offset_mm"]]
    for key in ("d_a_mm", "d_b_mm"):
        metres["sigma"][key] = document["sigma"][key] / 1000.0
        row = document["uncertainty_budget"][key]
        metres["uncertainty_budget"][key] = {name: value / 1000.0 for name, value in row.items()}
    metres["mating_plane"]["point_mm"] = [value / 1000.0 for value in document["mating_plane"]["point_mm"]]
    metres["mating_plane"]["sigma_axial_mm"] = document["mating_plane"]["sigma_axial_mm"] / 1000.0
    metres["covariance"] = [
        [value / (1000.0 if i < 2 else 1.0) / (1000.0 if j < 2 else 1.0) for j, value in enumerate(row)]
        for i, row in enumerate(document["covariance"])
    ]
    metres["units"] = {"length": "m", "angle": "deg"}
    (tmp_path / "mm.json").write_text(json.dumps(document))
    (tmp_path / "m.json").write_text(json.dumps(metres))
    in_mm, in_m = read_pose(tmp_path / "mm.json"), read_pose(tmp_path / "m.json")
    assert in_m.d_a_mm == pytest.approx(in_mm.d_a_mm, abs=1e-9)
    assert in_m.d_b_mm == pytest.approx(in_mm.d_b_mm, abs=1e-9)
    assert in_m.lever_mm == pytest.approx(40.0) and in_m.theta_deg == in_mm.theta_deg
    np.testing.assert_allclose(in_m.covariance, in_mm.covariance, rtol=1e-9, atol=1e-18)
