"""The shipped policy and ``plan``: verified by check_path, deterministic, clear errors."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from metrology.io import InputError
from metrology.profile import load_profile
from planner.check import NoSafePathError, check_path
from planner.env import ACTIONS
from planner.evaluate import table1_poses, verify_planned
from planner.planning import plan
from planner.policy_file import DEFAULT_WEIGHTS, default_weights_path, load_policy
from planner.straighten import straightened

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def profile():
    return load_profile()


@pytest.fixture(scope="module")
def policy(profile):
    return load_policy(profile=profile)


def test_shipped_file_is_small_and_loads_with_weights_only():
    path = default_weights_path()
    assert path.name == DEFAULT_WEIGHTS
    assert path.stat().st_size < 300_000
    blob = torch.load(path, map_location="cpu", weights_only=True)
    assert blob["metadata"]["format"] == "oring.policy/1"
    assert blob["metadata"]["algorithm"] == "ddqn" and blob["metadata"]["dueling"] is True


def test_table1_poses_all_planned_safe_near_the_tilt_floor(policy, profile):
    for number, d_a, theta in table1_poses():
        result = plan(d_a, theta, profile=profile, policy=policy)
        verdict = check_path(result.path, profile)  # the checker, not the policy's claims
        assert verdict.safe and verdict.reached, (number, result.reason)
        floor = profile.lever_mm * np.sin(np.radians(theta))
        # Close to the best any path can do (the tilt can't be corrected): within one actuator step.
        assert verdict.max_contact_d_b_mm <= floor + profile.lateral_step_mm + 1e-9, number
        assert result.document["summary"]["safe"] is True


def test_plan_on_random_poses_is_safe_and_near_the_floor(policy, profile):
    rng = np.random.default_rng(2024)
    # Table 1's measured ranges (the distribution results are reported on), then the whole
    # feasible set up to the tilt limit: target 99.9 % on both (docs/policy.md has 10,000 poses).
    for d_a_max, theta_max in ((0.15, 0.1), (profile.capture_range_mm, profile.max_feasible_tilt_deg)):
        d_a, theta = rng.uniform(0.0, d_a_max, 500), rng.uniform(0.0, theta_max, 500)
        planned = verify_planned(policy, profile, d_a, theta)  # every path judged by check_path
        ok = planned.safe & (planned.peak_contact_d_b_mm <= planned.floor_mm + profile.lateral_step_mm + 1e-9)
        assert ok.mean() >= 0.998, (d_a_max, ok.mean())  # ≤ 1 miss in 500


def test_path_length_matches_the_oracle(policy, profile):
    from planner.baselines import OraclePlanner

    rng = np.random.default_rng(7)
    d_a, theta = rng.uniform(0.0, 0.15, 40), rng.uniform(0.0, 0.1, 40)
    planned = [plan(float(a), float(t), profile=profile, policy=policy).check.n_steps for a, t in zip(d_a, theta)]
    oracle = [len(OraclePlanner().plan_actions(float(a), float(t), profile)) for a, t in zip(d_a, theta)]
    assert np.median(planned) <= 1.05 * np.median(oracle)


def test_same_pose_same_seed_same_document_bytes(policy, profile):
    first = plan(0.123, 0.04, 30.0, profile=profile, policy=policy, seed=7)
    again = plan(0.123, 0.04, 30.0, profile=profile, policy=policy, seed=7)
    dump = lambda doc: json.dumps(doc, sort_keys=True, allow_nan=False).encode()
    assert dump(first.document) == dump(again.document)
    assert first.document["schema"] == "oring.path/1"
    assert first.document["policy"]["sha256"] == policy.sha256


def test_plan_output_passes_the_checker_and_beats_direct(policy, profile):
    result = plan(0.149, 0.1, profile=profile, policy=policy)
    assert check_path(result.path, profile).safe
    assert result.safe
    direct = result.document["direct"]
    assert direct["safe"] is False  # 0.149 + 0.0698 mm > d_bmax without correction
    assert result.document["summary"]["p_damage"] < direct["p_damage"]


def test_infeasible_poses_raise_before_planning(policy, profile):
    with pytest.raises(NoSafePathError, match="capture"):
        plan(profile.capture_range_mm + 0.05, 0.01, profile=profile, policy=policy)
    with pytest.raises(NoSafePathError, match="tilt"):
        plan(0.0, 0.2, profile=profile, policy=policy)  # 40·sin 0.2° = 0.14 mm > d_bmax
    with pytest.raises(InputError, match="^d_a_mm"):
        plan(float("nan"), 0.01, profile=profile, policy=policy)


def test_plan_reads_a_weights_file_only_for_a_feasible_pose(profile, tmp_path):
    missing = tmp_path / "missing.pt"
    with pytest.raises(NoSafePathError, match="capture"):  # exit 4 at once: no weights are read
        plan(profile.capture_range_mm + 0.05, 0.01, profile=profile, policy=missing)
    with pytest.raises(InputError, match="missing.pt: no such file"):
        plan(0.05, 0.01, profile=profile, policy=missing)


def test_plan_returns_the_direct_insertion_it_compares_against(policy, profile):
    result = plan(0.149, 0.1, profile=profile, policy=policy)
    assert set(result.direct.actions) == {ACTIONS.index((0, 1))} and result.direct.n_steps == profile.n_axial_moves
    assert result.direct.states[0].lateral_mm == result.path.states[0].lateral_mm == 0.149
    direct = check_path(result.direct, profile)
    assert result.document["direct"]["max_contact_d_b_mm"] == pytest.approx(direct.max_contact_d_b_mm, abs=1e-6)
    assert result.document["direct"]["within_d_bmax"] is direct.within_d_bmax is False


def test_corrupted_and_wrong_format_files_are_input_errors(tmp_path, profile):
    original = default_weights_path().read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(original[: len(original) // 2])
    with pytest.raises(InputError, match="^.*truncated.pt"):
        load_policy(truncated)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a policy at all")
    with pytest.raises(InputError, match="garbage.pt"):
        load_policy(garbage)
    with pytest.raises(InputError, match="missing.pt"):
        load_policy(tmp_path / "missing.pt")
    blob = torch.load(default_weights_path(), map_location="cpu", weights_only=True)
    wrong = dict(blob, metadata=dict(blob["metadata"], format="other/9"))
    torch.save(wrong, tmp_path / "wrong.pt")
    with pytest.raises(InputError, match="wrong.pt: format"):
        load_policy(tmp_path / "wrong.pt")
    # Tensors altered after saving: the content sha256 catches it.
    tampered = {k: v.clone() for k, v in blob["state_dict"].items()}
    first = next(iter(tampered))
    tampered[first] += 1.0
    torch.save(dict(blob, state_dict=tampered), tmp_path / "tampered.pt")
    with pytest.raises(InputError, match="tampered.pt: .*corrupted"):
        load_policy(tmp_path / "tampered.pt")


def test_profile_mismatch_says_retrain(policy, profile):
    other = dataclasses.replace(profile, lateral_step_mm=0.02)
    with pytest.raises(InputError, match=r"trained for profile .*lateral_step_mm.*≠.*retrain with `oring train --profile"):
        load_policy(profile=other)
    with pytest.raises(InputError, match="retrain"):
        plan(0.05, 0.02, profile=other, policy=policy)
    # Damage-model numbers don't change the environment: the policy stays valid.
    assert load_policy(profile=dataclasses.replace(profile, strength_mean_mpa=5.0)).sha256 == policy.sha256


def test_straightening_keeps_the_contact_stage_and_removes_approach_wander(profile):
    from planner.path import StartPose, rollout

    index = {move: i for i, move in enumerate(ACTIONS)}
    out, back, push = index[(+1, 1)], index[(-1, 1)], index[(0, 1)]
    # Wander out 3 steps and back 5 in the approach, one lateral-only move, then a correction in contact.
    wandering = [out] * 3 + [index[(-1, 0)]] + [back] * 5 + [push] * 11 + [back] + [push] * 20
    start = StartPose(0.03, 0.05)
    before, after = rollout(wandering, start, profile), rollout(straightened(wandering, profile), start, profile)
    check_before, check_after = check_path(before, profile), check_path(after, profile)
    assert check_before.safe and check_after.safe
    assert check_after.max_contact_d_b_mm == check_before.max_contact_d_b_mm
    engaged = lambda path: [(s.lateral_mm, s.depth_mm) for s in path.states if s.stage != "approach"]
    assert engaged(after) == engaged(before)                      # the contact stage is untouched
    lateral = lambda actions: sum(abs(ACTIONS[a][0]) for a in actions)
    assert lateral(wandering) == 10 and lateral(after.actions) == 4  # net −3 in the approach + the contact move
    assert len(after.actions) == len(wandering) - 1                  # the lateral-only move is gone
    approach = [s.lateral_mm for s in after.states if s.stage == "approach"]
    assert all(-1e-12 <= y <= 0.03 + 1e-12 for y in approach)        # straight toward the axis, no overshoot
