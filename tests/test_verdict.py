"""The verdict (SPEC §4): P(damage) over strength and measurement uncertainty, the safe rule, exit 4's
causes."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from cli_runner import run_oring as run
from conftest import REPO
from pose_docs import pose_document, write_pose
from scipy.stats import norm

from metrology.foundation.profile import load_profile
from planner.checking.paper import check_path, infeasibility
from planner.checking.verdict import PoseUncertainty, path_p_damage
from planner.model.damage import DamageModel
from planner.model.paper import ACTIONS, OBSERVATION_LAYOUT
from planner.model.reasons import (
    SCAN_TOO_UNCERTAIN,
    TILT_AND_HALF_STEP_BEYOND_D_BMAX,
    TILT_BEYOND_MAX_P_DAMAGE,
)
from planner.paths.paper import StartPose, rollout
from planner.planning.baselines import DirectPlanner, plan_path

PROFILE = load_profile()
DAMAGE = DamageModel.from_profile(PROFILE)
S0, S1, MU, SIGMA_S = 2.0, 23.0, 4.6, 0.32


def gauss_expectation(function, sigma, n=40_001):
    """E[f(e)], e ~ N(0, σ²), by the trapezoid rule over ±9σ (an independent 1-D integral)."""
    e = np.linspace(-9 * sigma, 9 * sigma, n)
    return float(np.trapezoid(function(e) * norm.pdf(e, scale=sigma), e))


# ------------------------------------------------------------------------------------- the integral
def test_p_damage_mc_matches_exact_integral():
    # Direct insertion at d_a = 0.08 mm ≫ σ: the model is linear, P = Φ((s(d_b) − μ)/√(σ_s² + (s1·σ)²)).
    sigma = 0.01
    path = plan_path(DirectPlanner(), StartPose(0.08, 0.0), PROFILE)
    check = check_path(path, PROFILE, uncertainty=PoseUncertainty.from_sigmas(sigma, 0.0, 0.0))
    exact = norm.cdf((S0 + S1 * 0.08 - MU) / math.hypot(SIGMA_S, S1 * sigma))
    assert check.p_damage_stderr < 0.02 * exact  # precise enough for the comparison to mean something
    assert abs(check.p_damage - exact) < 4 * check.p_damage_stderr + 1e-12, (check.p_damage, exact)
    assert check.p_damage > 1.5 * check.p_damage_strength_only  # the scan's σ matters here


def test_p_damage_mc_matches_1d_quadrature_across_the_fold():
    # Engaged offsets on both sides of the axis: |y + e| folds, so the true peak is max(y_max + e, −y_min −
    # e).
    sigma, tilt = 0.01, 40 * math.sin(math.radians(0.1))
    lateral = np.array([-0.004, 0.006, 0.001])
    draws = PoseUncertainty.from_sigmas(sigma, 0.0, 0.1).errors()
    estimate = path_p_damage(lateral, tilt, 40.0, DAMAGE, draws)
    reach = lambda e: np.maximum(lateral.max() + e, -(lateral.min() + e))
    exact = gauss_expectation(lambda e: norm.cdf((S0 + S1 * (reach(e) + tilt) - MU) / SIGMA_S), sigma)
    assert abs(estimate.p_damage - exact) < 4 * estimate.stderr + 1e-12, (estimate, exact)


def test_p_damage_mc_matches_quadrature_over_the_tilt_error():
    sigma_theta_deg, theta = 0.01, 0.1
    draws = PoseUncertainty.from_sigmas(0.0, sigma_theta_deg, theta).errors()
    estimate = path_p_damage([0.002], 40 * math.sin(math.radians(theta)), 40.0, DAMAGE, draws)
    exact = gauss_expectation(
        lambda e: norm.cdf((S0 + S1 * (0.002 + 40 * np.abs(np.sin(np.radians(theta + e)))) - MU) / SIGMA_S),
        sigma_theta_deg,
    )
    assert abs(estimate.p_damage - exact) < 4 * estimate.stderr + 1e-7, (estimate, exact)


def test_zero_uncertainty_gives_the_strength_only_probability_exactly():
    path = plan_path(DirectPlanner(), StartPose(0.05, 0.05), PROFILE)
    check = check_path(path, PROFILE, uncertainty=PoseUncertainty.none())
    assert (
        check.p_damage
        == check.p_damage_strength_only
        == DAMAGE.p_damage(0.05 + 40 * math.sin(math.radians(0.05)))
    )
    assert check.p_damage_stderr == 0.0


def test_pose_covariance_is_rotated_into_the_deviation_plane():
    # Offset along +y (u = y): an error in y is along the offset; a tilt along x, its error in x along t.
    covariance = np.diag([1e-6, 4e-6, 9e-10, 1e-10])
    local = np.asarray(PoseUncertainty.from_pose_covariance(covariance, 90.0, [1e-3, 0.0]).covariance)
    np.testing.assert_allclose(np.diag(local), [4e-6, 1e-6, 9e-10, 1e-10], atol=1e-18)
    assert PoseUncertainty.from_pose_covariance(covariance, 90.0, [1e-3, 0.0]).sigma_d_b_mm(
        40.0
    ) == pytest.approx(math.sqrt(4e-6 + 1600 * 9e-10))


def test_a_verdict_is_reproducible():
    uncertainty = PoseUncertainty.from_sigmas(0.01, 0.005, 0.1)
    path = plan_path(DirectPlanner(), StartPose(0.03, 0.1), PROFILE)
    assert check_path(path, PROFILE, uncertainty=uncertainty) == check_path(
        path, PROFILE, uncertainty=uncertainty
    )


# ------------------------------------------------------------------------------------ the safe rule
def test_safe_needs_p_damage_within_max_p_damage():
    # Within d_bmax (0.084 mm) but P(damage) 1.8 % > 1 %: not safe by default, safe by the paper's rule.
    path = plan_path(DirectPlanner(), StartPose(0.0, 0.12), PROFILE)
    check = check_path(path, PROFILE)
    assert check.within_d_bmax and not check.safe and check.p_damage > PROFILE.max_p_damage
    assert check_path(path, load_profile("paper")).safe


def test_measurement_uncertainty_can_make_a_safe_path_unsafe():
    path = plan_path(DirectPlanner(), StartPose(0.0, 0.09), PROFILE)
    assert check_path(path, PROFILE).safe
    assert not check_path(path, PROFILE, uncertainty=PoseUncertainty.from_sigmas(0.02, 0.0, 0.09)).safe


def test_infeasibility_says_what_actually_blocks():
    cause, message = infeasibility(0.0, 0.137, PROFILE)  # d·sin θ = 0.0956 mm < d_bmax
    assert cause == TILT_AND_HALF_STEP_BEYOND_D_BMAX
    assert "0.0956 mm plus half a lateral step" in message and "alone" not in message
    cause, message = infeasibility(0.0, 0.12, PROFILE)
    assert cause == TILT_BEYOND_MAX_P_DAMAGE and "max_p_damage 1%" in message
    assert infeasibility(0.0, 0.12, load_profile("paper")) is None


@pytest.fixture(scope="module")
def policy():
    from planner.policy.policy_file import load_policy

    return load_policy(profile=PROFILE, contact_model="paper")


def test_candidates_are_ranked_by_p_damage_first(policy, monkeypatch):
    import planner.planning.paper as policy_module

    index = {move: i for i, move in enumerate(ACTIONS)}
    start = StartPose(0.005, 0.05)
    # A: swings ±0.005 mm about the axis in contact (lowest peak). B: one step out to 0.015 mm and stays.
    swing = [index[(0, 1)]] * 20 + [index[(-1, 1)], index[(1, 1)]] * 10
    stay_out = [index[(1, 1)]] + [index[(0, 1)]] * 39
    a, b = rollout(swing, start, PROFILE, planner="test"), rollout(stay_out, start, PROFILE, planner="test")
    uncertainty = PoseUncertainty.from_sigmas(0.05, 0.0, 0.05)
    check_a, check_b = (check_path(p, PROFILE, uncertainty=uncertainty) for p in (a, b))
    assert check_a.max_contact_d_b_mm < check_b.max_contact_d_b_mm and check_b.p_damage < check_a.p_damage
    monkeypatch.setattr(policy_module, "_candidate_paths", lambda *args: iter([(0, a), (1, b)]))
    result = policy_module.plan(0.005, 0.05, profile=PROFILE, policy=policy, uncertainty=uncertainty)
    assert result.path.actions == b.actions
    result = policy_module.plan(
        0.005, 0.05, profile=PROFILE, policy=policy
    )  # exact pose: the lower peak wins — A's, its ±0.005 mm swings taken out (needless: the same peak)
    assert result.check.max_contact_d_b_mm == check_a.max_contact_d_b_mm
    assert result.document["summary"]["reversals"] == {"lateral": 0} and result.path.n_steps <= a.n_steps


def test_plan_names_the_scan_as_the_cause_when_sigma_blocks(policy):
    from planner.planning.paper import plan

    result = plan(
        0.149, 0.1, profile=PROFILE, policy=policy, uncertainty=PoseUncertainty.from_sigmas(0.04, 0.0, 0.1)
    )
    assert not result.safe and result.cause == SCAN_TOO_UNCERTAIN
    assert result.reason.startswith("σ(d_b) 0.040 mm is too uncertain to call any path safe: rescan")
    summary = result.document["summary"]
    assert summary["within_d_bmax"] is True and summary["p_damage"] > PROFILE.max_p_damage
    assert summary["p_damage_strength_only"] < PROFILE.max_p_damage


def test_the_api_refuses_a_wrapped_tilt_too(policy):
    from metrology.reading.io import InputError
    from planner.planning.paper import plan

    for theta in (359.9, 180.0, 90.0):
        with pytest.raises(InputError, match="^theta_deg: must lie in \\[0, 90\\)"):
            plan(0.15, theta, profile=PROFILE, policy=policy)
        with pytest.raises(InputError, match="theta_deg"):
            StartPose(0.15, theta)


def test_shipped_policy_is_valid_for_the_new_profile_keys(policy):
    from planner.policy.policy_file import load_policy, policy_from_training

    assert load_policy(profile=load_profile("paper")).sha256 == policy.sha256
    assert (
        load_policy(profile=dataclasses.replace(PROFILE, max_p_damage=0.2), contact_model="paper").sha256
        == policy.sha256
    )

    pytest.importorskip("torch")
    from planner.policy.dqn import TrainConfig
    from planner.policy.network import QNetwork

    class Result:  # what policy_from_training reads of a TrainResult
        online, config, env_steps = QNetwork(len(OBSERVATION_LAYOUT), len(ACTIONS)), TrainConfig(), 1

    metadata = policy_from_training(Result, PROFILE).metadata
    assert (
        metadata["profile"]["contact_model"] == PROFILE.contact_model
        and metadata["profile"]["max_p_damage"] == 0.01
    )


# ---------------------------------------------------------------------------------- the command line
@pytest.mark.parametrize("theta", ["359.9", "180", "720", "nan"])
def test_wrapped_tilt_flag_is_refused_with_exit_2(theta):
    proc = run("plan", "--d-a-mm", 0.15, "--theta-deg", theta)
    assert proc.returncode == 2 and "--theta-deg" in proc.stderr and "SAFE" not in proc.stderr


def test_bad_sigma_flags_exit_2_naming_the_option():
    proc = run("plan", "--d-a-mm", 0.1, "--theta-deg", 0.05, "--sigma-d-a-mm", -0.001)
    assert proc.returncode == 2 and "--sigma-d-a-mm" in proc.stderr
    proc = run("plan", "--from-scan", "x.json", "--sigma-theta-deg", 0.001)
    assert proc.returncode == 2 and "exclude" in proc.stderr


def test_wrapped_tilt_in_pose_json_exits_3_naming_the_field(tmp_path):
    path = write_pose(tmp_path, dict(pose_document(), theta_deg=359.9))
    proc = run("plan", "--from-scan", path)
    assert proc.returncode == 3 and "theta_deg" in proc.stderr and "SAFE" not in proc.stderr
    assert "Traceback" not in proc.stderr


def test_large_sigma_makes_plan_exit_4_with_rescan(tmp_path):
    proc = run("plan", "--d-a-mm", 0.149, "--theta-deg", 0.1, "--sigma-d-a-mm", 0.04)
    assert proc.returncode == 4, proc.stderr
    assert "no safe path: σ(d_b) 0.040 mm is too uncertain to call any path safe: rescan" in proc.stderr
    assert "-> SAFE" not in proc.stderr and "P(damage)" in proc.stderr
    path = write_pose(tmp_path, pose_document(sigma_offset_mm=0.04))  # the scan's own covariance
    proc = run("plan", "--from-scan", path, "-o", tmp_path / "path.json")
    assert proc.returncode == 4 and "rescan" in proc.stderr


def test_plan_from_a_scan_integrates_its_covariance_and_records_it(tmp_path):
    document = pose_document(sigma_offset_mm=0.002, sigma_tilt=1e-5)
    expected_sigma = PoseUncertainty.from_pose_covariance(
        document["covariance"], document["direction_deg"], document["tilt"]
    ).sigma_d_b_mm(40.0)
    path = write_pose(tmp_path, document)
    proc = run("plan", "--from-scan", path, "-o", tmp_path / "path.json")
    assert proc.returncode == 0, proc.stderr
    assert "-> SAFE" in proc.stderr and "P(damage)" in proc.stderr
    document = json.loads((tmp_path / "path.json").read_text())
    pose, summary = document["pose"], document["summary"]
    assert pose["source"] == str(path) and len(pose["sha256"]) == 64
    assert pose["sigma"]["d_a_mm"] == 0.002 and np.asarray(pose["covariance"]).shape == (4, 4)
    assert pose["measurement_uncertainty"]["source"] == "pose.json covariance"
    assert pose["measurement_uncertainty"]["sigma_d_b_mm"] == pytest.approx(expected_sigma, abs=1e-6)
    assert 0.0015 < expected_sigma < 0.0025
    assert summary["safe"] and summary["within_d_bmax"]
    assert summary["p_damage_strength_only"] < summary["p_damage"] <= 0.01
    assert set(document["direct"]) >= {"within_d_bmax", "p_damage", "p_damage_strength_only", "safe"}


def test_profile_paper_uses_d_bmax_only():
    default = run("plan", "--d-a-mm", 0.0, "--theta-deg", 0.12)
    assert default.returncode == 4 and "max_p_damage 1%" in default.stderr
    paper = run("plan", "--d-a-mm", 0.0, "--theta-deg", 0.12, "--profile", "paper")
    assert paper.returncode == 0 and "-> SAFE" in paper.stderr and "P(damage) 1.7" in paper.stderr


def test_tilt_message_says_the_half_step_blocks():
    proc = run("plan", "--d-a-mm", 0.0, "--theta-deg", 0.137, "--profile", "paper")
    assert proc.returncode == 4
    assert "plus half a lateral step" in proc.stderr and "tilt alone" not in proc.stderr


# ------------------------------------------------------------------------------------------- evaluate
def test_sigma_figure_shows_where_a_rescan_pays(policy, tmp_path):
    from planner.evaluation.measurement_noise import sigma_figure

    uncertainty = PoseUncertainty.from_pose_covariance(pose_document()["covariance"], 30.0, [-1e-3, -4e-4])
    lines = sigma_figure(policy, PROFILE, (1, 0.149, 0.1), uncertainty, tmp_path, seed=0)
    assert (tmp_path / "p_damage_vs_sigma_table1_pose1.png").read_bytes()[:4] == b"\x89PNG"
    row = next(line for line in lines if line.startswith("| P(damage) planned"))
    values = [float(v) for v in row.strip("|").split("|")[1:]]
    assert values[0] < 0.01 < values[-1] and all(np.diff(values) > 0)  # a worse scan never helps
    assert any("rescan there" in line for line in lines)


@pytest.mark.parametrize(
    "field, sigma",
    [("d_b_mm", 1.0), ("d_a_mm", 0.02), ("theta_deg", 0.01)],
)
def test_a_sigma_the_covariance_does_not_state_is_refused_not_planned(tmp_path, field, sigma):
    # issue 22: a σ raised by hand beside the covariance the planner uses must not plan SAFE unchanged.
    document = pose_document(d_a_mm=0.03, theta_deg=0.02, sigma_offset_mm=0.001)
    assert run("plan", "--from-scan", write_pose(tmp_path, document, "agreed.json")).returncode == 0
    document["sigma"][field] = sigma
    proc = run("plan", "--from-scan", write_pose(tmp_path, document))
    assert proc.returncode == 3, proc.stderr
    assert f"field 'sigma.{field}'" in proc.stderr and "disagrees with its covariance" in proc.stderr


@pytest.mark.parametrize("row", ["d_a_mm", "outer_radius_mm"])
def test_a_budget_that_restates_another_sigma_is_refused(tmp_path, row):
    # The page shows the budget; the planner decides from σ and the covariance: both must say one σ.
    document = json.loads((REPO / "samples/pose.json").read_text())
    assert run("plan", "--from-scan", write_pose(tmp_path, document, "agreed.json")).returncode == 0
    document["uncertainty_budget"][row]["combined"] *= 0.5
    proc = run("plan", "--from-scan", write_pose(tmp_path, document))
    assert proc.returncode == 3, proc.stderr
    assert f"field 'uncertainty_budget.{row}.combined'" in proc.stderr and "disagrees" in proc.stderr
