"""The form-aware verdict end to end: a scan's pose.json with its parts' form, through plan_pose, to
path.json.

The shipped sample's pose with the bore's measured form replaced by a hand-built one; the figures path.json
reports are held to a brute-force evaluation of the gap around 3600 angles at each engaged state, written
out here from the pose's own numbers.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from conftest import REPO

from metrology.pose.relative import scalar_sigmas
from planner.planning.front import plan_pose
from planner.record.document import path_summary

SAMPLE = json.loads((REPO / "samples" / "pose.json").read_text())


def posed(d_a_mm, theta_deg, direction_deg, tilt_deg, bore=None, spigot=None):
    """The sample pose moved to another offset and tilt, each part's form field set to ``{k: (amp, phase°)}``
    (None: the part ideal, seen all round)."""
    document = copy.deepcopy(SAMPLE)
    theta = math.radians(theta_deg)
    document["offset_mm"] = [
        d_a_mm * math.cos(math.radians(direction_deg)),
        d_a_mm * math.sin(math.radians(direction_deg)),
    ]
    document["tilt"] = [
        math.sin(theta) * math.cos(math.radians(tilt_deg)),
        math.sin(theta) * math.sin(math.radians(tilt_deg)),
    ]
    document["d_a_mm"], document["theta_deg"], document["direction_deg"] = (
        d_a_mm,
        theta_deg,
        direction_deg % 360,
    )
    document["d_b_mm"] = d_a_mm + document["lever_mm"] * math.sin(theta)
    # σ stated as the covariance propagates it along the new offset and tilt (the reader checks they agree).
    sigmas = scalar_sigmas(
        np.asarray(document["covariance"]),
        np.asarray(document["offset_mm"]),
        np.asarray(document["tilt"]),
        document["lever_mm"],
        theta,
    )
    document["sigma"] = {"d_a_mm": sigmas[0], "theta_deg": math.degrees(sigmas[1]), "d_b_mm": sigmas[2]}
    del document["uncertainty_budget"]  # the sample's; the reader refuses one restating another σ
    for part, terms in (("outer", bore), ("inner", spigot)):
        field = document[part]["form"]["field"]
        field.update(cos_mm=[0.0] * 5, sin_mm=[0.0] * 5, axial_mm=0.0, axial_squared_mm=0.0)
        for k, (amplitude, phase_deg) in (terms or {}).items():
            i = field["orders"].index(k)
            field["cos_mm"][i] = amplitude * math.cos(k * math.radians(phase_deg))
            field["sin_mm"][i] = amplitude * math.sin(k * math.radians(phase_deg))
    return document


def brute_force_peak(document, path_document, bore, spigot, planes=(0.0, -40.0)):
    """max over engaged states, planes and 3600 angles of (o + z_k τ + Δ)·u + f_in − f_out."""
    phi = np.arange(3600) * 2 * math.pi / 3600
    f = lambda terms: sum(a * np.cos(k * (phi - math.radians(p))) for k, (a, p) in (terms or {}).items())  # noqa: E731
    o, t = np.array(document["offset_mm"]), np.array(document["tilt"])
    best = -np.inf
    for step in path_document["steps"]:
        if step["stage"] == "approach":
            continue
        for z in planes:
            v = o + z * t + np.array(step["correction_mm"])
            best = max(best, float(np.max(v[0] * np.cos(phi) + v[1] * np.sin(phi) + f(spigot) - f(bore))))
    return best


@pytest.fixture(scope="module")
def lobed_plans():
    """A 30 µm three-lobed bore at a pose the axes alone call safe, planned with and without the form."""
    bore = {3: (0.03, 10.0)}
    formed = posed(0.1, 0.19, 30.0, 120.0, bore=bore)
    axes = copy.deepcopy(formed)
    for part in ("inner", "outer"):
        del axes[part]["form"]["field"]
    return formed, bore, plan_pose(formed), plan_pose(axes)


def test_path_json_reports_the_peak_the_rings_meet_on_the_measured_surfaces(lobed_plans):
    formed, bore, with_form, _ = lobed_plans
    summary = with_form.document["summary"]
    expected = brute_force_peak(formed, with_form.document, bore, None)
    assert summary["max_contact_d_b_with_form_mm"] == pytest.approx(expected, abs=2e-6)
    assert summary["max_contact_d_b_with_form_sigma_mm"] > 0
    axes_peak = max(max(s["contact_d_b_mm"]) for s in with_form.document["steps"] if s["stage"] != "approach")
    assert summary["max_contact_d_b_mm"] == pytest.approx(axes_peak, abs=1e-6)  # the axes' figure, beside it
    assert "with the form" in with_form.summary[0]
    assert (
        with_form.document["direct"]["max_contact_d_b_with_form_mm"]
        > with_form.document["direct"]["max_contact_d_b_mm"]
    )


def test_the_measured_form_turns_an_axes_safe_pose_no_go(lobed_plans):
    _, _, with_form, axes_only = lobed_plans
    assert axes_only.safe and "max_contact_d_b_with_form_mm" not in axes_only.document["summary"]
    assert not with_form.safe
    assert with_form.document["summary"]["p_damage"] > with_form.profile.max_p_damage
    assert "with the measured form" in with_form.reason


def test_planning_with_the_form_lowers_the_peak_the_rings_meet():
    """An oval bore: the form-centred candidate moves the rings off its narrow diameter, and the plan's
    form-aware peak is no higher than the axes plan's path judged with the form."""
    bore = {2: (0.03, 60.0)}
    formed = posed(0.08, 0.12, 200.0, 300.0, bore=bore)
    axes = copy.deepcopy(formed)
    for part in ("inner", "outer"):
        del axes[part]["form"]["field"]
    with_form, axes_only = plan_pose(formed), plan_pose(axes)
    axes_path_with_form = brute_force_peak(formed, axes_only.document, bore, None)
    assert with_form.document["summary"]["max_contact_d_b_with_form_mm"] <= axes_path_with_form + 2e-6


def test_the_record_shows_the_form_aware_peak_beside_the_axes_one(lobed_plans):
    document = lobed_plans[2].document
    summary = path_summary(document, "0" * 64, False)
    assert summary["max_contact_d_b_with_form_mm"] == document["summary"]["max_contact_d_b_with_form_mm"]
    assert summary["max_contact_d_b_mm"] == document["summary"]["max_contact_d_b_mm"]
    assert path_summary(lobed_plans[3].document, "0" * 64, False)["max_contact_d_b_with_form_mm"] is None


def test_the_plot_of_a_formed_scan_adds_the_polar_panel(lobed_plans):
    """``oring plan --plot`` of a pose with form: a third panel, drawn from the pose's form."""
    from io import BytesIO

    from matplotlib import image

    with_form, axes_only = lobed_plans[2], lobed_plans[3]
    wide = image.imread(BytesIO(with_form.figure("png")))
    narrow = image.imread(BytesIO(axes_only.figure("png")))
    assert wide.shape[0] == narrow.shape[0] and wide.shape[1] > 1.4 * narrow.shape[1]
