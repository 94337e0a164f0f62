"""The path checker rejects every kind of doctored path; the path document is stable."""

import dataclasses
import json

import pytest

from planner.baselines import DirectPlanner, OraclePlanner, plan_path
from planner.check import (OFFSET_BEYOND_CAPTURE, TILT_BEYOND_D_BMAX, NoSafePathError, check_path,
                           infeasibility_reason, require_feasible)
from planner.damage import DamageModel
from planner.env import ACTIONS
from planner.document import moves_csv, path_document
from planner.path import PathState, StartPose, rollout
from planner.profile import load_profile

PROFILE = load_profile()
POSE = StartPose(d_a_mm=0.09, theta_deg=0.05, direction_deg=30.0)


@pytest.fixture(scope="module")
def oracle_path():
    return plan_path(OraclePlanner(), POSE, PROFILE)


def with_state(path, index, **changes):
    states = list(path.states)
    states[index] = dataclasses.replace(states[index], **changes)
    return dataclasses.replace(path, states=tuple(states))


def test_planned_paths_pass_and_direct_is_judged_unsafe(oracle_path):
    check = check_path(oracle_path, PROFILE)
    assert check.valid and check.reached and check.safe and check.errors == ()
    assert check.max_contact_d_b_mm <= PROFILE.d_bmax_mm
    direct = check_path(plan_path(DirectPlanner(), StartPose(0.149, 0.1), PROFILE), PROFILE)
    assert direct.valid and direct.reached and not direct.safe
    assert direct.max_contact_d_b_mm == pytest.approx(0.149 + 40.0 * 0.0017453283658983088)
    assert direct.p_damage > 0.99


def test_rejects_a_two_step_move(oracle_path):
    # The first lateral correction, made twice as large: a move of −2 steps.
    i = 1 + next(n for n, a in enumerate(oracle_path.actions) if ACTIONS[a][0] == -1)
    doctored = with_state(oracle_path, i, lateral_mm=oracle_path.states[i].lateral_mm - 0.01)
    check = check_path(doctored, PROFILE)
    assert not check.valid and not check.safe
    assert any(e.startswith(f"move {i}: lateral change -0.020000") for e in check.errors), check.errors


def test_rejects_a_wrong_d_b(oracle_path):
    check = check_path(with_state(oracle_path, 30, d_b_mm=oracle_path.states[30].d_b_mm - 0.02), PROFILE)
    assert not check.valid and any(e.startswith("state 30: d_b") for e in check.errors)


def test_rejects_a_wrong_stage(oracle_path):
    check = check_path(with_state(oracle_path, 25, stage="approach"), PROFILE)
    assert not check.valid and any(e.startswith("state 25: stage") for e in check.errors)


def test_rejects_a_wrong_start_and_a_deep_plunge(oracle_path):
    assert not check_path(dataclasses.replace(oracle_path, d_a_mm=0.1), PROFILE).valid
    states = list(oracle_path.states)
    plunge = with_state(oracle_path, 3, depth_mm=states[3].depth_mm + 1.0)
    assert any("depth change" in e for e in check_path(plunge, PROFILE).errors)


def test_rejects_moves_after_the_seat_and_out_of_range_states():
    seated_then_more = rollout([ACTIONS.index((0, 1))] * 40 + [ACTIONS.index((-1, 0))], StartPose(0.0, 0.0), PROFILE)
    assert any("after the seat" in e for e in check_path(seated_then_more, PROFILE).errors)
    escaped = rollout([ACTIONS.index((1, 0))] * 3, StartPose(0.19, 0.0), PROFILE)
    check = check_path(escaped, PROFILE)
    assert not check.valid and not check.reached and any("capture range" in e for e in check.errors)


def test_a_claimed_unsafe_path_cannot_pass_as_safe():
    # The states' d_b fields are ignored for the verdict: it is recomputed from lateral offsets.
    direct = plan_path(DirectPlanner(), StartPose(0.149, 0.1), PROFILE)
    lied = dataclasses.replace(direct, states=tuple(dataclasses.replace(s, d_b_mm=0.0) for s in direct.states))
    check = check_path(lied, PROFILE)
    assert not check.safe and check.max_contact_d_b_mm > 0.2


def test_infeasible_poses_have_reasons():
    assert infeasibility_reason(0.21, 0.0, PROFILE) == OFFSET_BEYOND_CAPTURE
    assert infeasibility_reason(0.05, 0.2, PROFILE) == TILT_BEYOND_D_BMAX
    assert infeasibility_reason(0.2, PROFILE.max_feasible_tilt_deg, PROFILE) is None
    with pytest.raises(NoSafePathError) as err:
        require_feasible(0.3, 0.0, PROFILE)
    assert err.value.reason == OFFSET_BEYOND_CAPTURE


def test_path_document_is_complete_and_byte_stable(oracle_path):
    damage = DamageModel.from_profile(PROFILE)
    direct = check_path(plan_path(DirectPlanner(), POSE, PROFILE), PROFILE)

    def document():
        check = check_path(oracle_path, PROFILE, damage=damage)
        doc = path_document(oracle_path, check, damage, {"name": "oracle", "algorithm": "exact search", "sha256": None},
                            direct, PROFILE, {"d_a_mm": POSE.d_a_mm, "theta_deg": POSE.theta_deg,
                                              "direction_deg": POSE.direction_deg}, version="test")
        return json.dumps(doc, allow_nan=False, sort_keys=False)

    text = document()
    assert text == document()
    doc = json.loads(text)
    assert doc["schema"] == "oring.path/1"
    assert set(doc["summary"]) == {"reached", "n_steps", "max_contact_d_b_mm", "max_stress_mpa", "within_d_bmax",
                                   "p_damage", "p_damage_strength_only", "safe"}
    assert set(doc["direct"]) == {"max_contact_d_b_mm", "within_d_bmax", "p_damage", "p_damage_strength_only", "safe"}
    assert doc["steps"][0] == {"lateral_mm": 0.09, "depth_mm": 0.0, "d_b_mm": round(0.09 + 40 * 0.000872664515, 6),
                               "stage": "approach"}
    assert len(doc["machine_mm"]) == len(doc["steps"]) - 1 == doc["summary"]["n_steps"]
    # Machine moves sum to the state change, along the offset direction (30°).
    total_dx = sum(m[0] for m in doc["machine_mm"])
    total_dy = sum(m[1] for m in doc["machine_mm"])
    lateral_change = doc["steps"][-1]["lateral_mm"] - doc["steps"][0]["lateral_mm"]
    assert total_dx == pytest.approx(lateral_change * 0.8660254, abs=1e-5)
    assert total_dy == pytest.approx(lateral_change * 0.5, abs=1e-5)
    assert sum(m[2] for m in doc["machine_mm"]) == pytest.approx(PROFILE.insertion_mm)
    assert doc["summary"]["safe"] is True and doc["direct"]["safe"] is False  # 0.09 + 0.035 mm > d_bmax


def test_a_path_read_back_at_6_decimals_still_checks(oracle_path):
    rounded = dataclasses.replace(oracle_path, states=tuple(
        PathState(round(s.lateral_mm, 6), round(s.depth_mm, 6), round(s.d_b_mm, 6), s.stage) for s in oracle_path.states))
    assert check_path(rounded, PROFILE).safe


def test_moves_csv_has_one_row_per_move(oracle_path):
    lines = moves_csv(oracle_path).splitlines()
    assert lines[0] == "step,dx_mm,dy_mm,dz_mm"
    assert len(lines) == oracle_path.n_steps + 1
    assert lines[1].startswith("1,") and lines[-1].startswith(f"{oracle_path.n_steps},")
