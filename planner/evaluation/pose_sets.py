"""The greedy policy and ``plan()`` on a set of poses, every path verified by the checker.

:func:`verify_greedy` rolls the trained network out from each pose (batched) and :func:`verify_planned`
gives what :func:`planner.planning.paper.plan` delivers; both judge each path by
:func:`planner.checking.paper.check_path`, not by the policy's own claims, into a :class:`PoseSetResult`
that the evaluation's sections (:mod:`planner.evaluation.evaluate`) read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.checking.paper import check_path
from planner.model.damage import DamageModel
from planner.model.paper import tilt_term_mm
from planner.paths.paper import StartPose, rollout
from planner.planning.paper import plan
from planner.policy.rollout import greedy_rollout


@dataclass(frozen=True)
class PoseSetResult:
    """Greedy policy on a set of poses, each path checked by ``check_path``.

    Attributes
    ----------
    d_a_mm, theta_deg : (n,) float
        The poses (mm, deg).
    safe : (n,) bool
        ``check_path(...).safe`` of each greedy path.
    within_d_bmax : (n,) bool
        ``check_path(...).within_d_bmax``: seated with every contact step within ``d_bmax``.
    peak_contact_d_b_mm : (n,) float, mm
        Peak engaged deviation (NaN where the path never engaged).
    floor_mm : (n,) float, mm
        The tilt floor ``lever·sin θ`` under any path's d_b.
    n_moves : (n,) int
        Path lengths.
    p_damage : (n,) float
        The damage model's probability for each path (strength only: the poses are exact here).
    engaged_lateral_mm : (n, 2) float, mm
        Smallest and largest planned offset over each path's engaged states (NaN if never engaged).
    """

    d_a_mm: np.ndarray
    theta_deg: np.ndarray
    safe: np.ndarray
    within_d_bmax: np.ndarray
    peak_contact_d_b_mm: np.ndarray
    floor_mm: np.ndarray
    n_moves: np.ndarray
    p_damage: np.ndarray
    engaged_lateral_mm: np.ndarray

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.safe))


def verify_greedy(policy, profile, d_a_mm, theta_deg) -> PoseSetResult:
    """Roll the greedy policy out from each pose (batched) and check every path.

    Parameters
    ----------
    policy : Policy
    profile : DeviceProfile
    d_a_mm, theta_deg : (n,) float, mm and deg
    """
    d_a = np.asarray(d_a_mm, dtype=float)
    theta = np.asarray(theta_deg, dtype=float)
    batch = greedy_rollout(policy.net, profile, d_a, theta)
    damage = DamageModel.from_profile(profile)
    safe = np.zeros(d_a.size, dtype=bool)
    within = np.zeros(d_a.size, dtype=bool)
    peak = np.full(d_a.size, np.nan)
    p_damage = np.zeros(d_a.size)
    engaged = np.full((d_a.size, 2), np.nan)
    for i in range(d_a.size):
        path = rollout(
            batch.action_sequence(i), StartPose(float(d_a[i]), float(theta[i])), profile, planner=policy.name
        )
        verdict = check_path(path, profile, damage=damage)
        safe[i], within[i] = verdict.safe, verdict.within_d_bmax
        peak[i] = np.nan if verdict.max_contact_d_b_mm is None else verdict.max_contact_d_b_mm
        p_damage[i] = verdict.p_damage
        engaged[i] = _engaged_extremes(path)
    return PoseSetResult(
        d_a_mm=d_a,
        theta_deg=theta,
        safe=safe,
        within_d_bmax=within,
        peak_contact_d_b_mm=peak,
        floor_mm=np.asarray(tilt_term_mm(theta, profile), dtype=float),
        n_moves=batch.n_moves.copy(),
        p_damage=p_damage,
        engaged_lateral_mm=engaged,
    )


def _engaged_extremes(path) -> tuple[float, float]:
    """(min, max) planned offset (mm) over a path's engaged states; NaN, NaN if none is engaged."""
    lateral = [s.lateral_mm for s in path.states if s.stage != "approach"]
    return (min(lateral), max(lateral)) if lateral else (np.nan, np.nan)


def verify_planned(policy, profile, d_a_mm, theta_deg, *, seed: int = 0) -> PoseSetResult:
    """What :func:`planner.planning.paper.plan` delivers on each pose, every path checked by ``check_path``.

    ``plan`` keeps the lowest-peak safe candidate and the greedy path is one of its candidates,
    so wherever the (batched) greedy path is already safe and within one lateral step of the
    floor, ``plan`` is too; ``plan`` itself runs on the other poses. The success and near-floor
    rates are therefore exactly ``plan``'s; on greedy-kept poses the peak, length and P(damage)
    are the greedy path's (an upper bound on ``plan``'s peak).
    """
    greedy = verify_greedy(policy, profile, d_a_mm, theta_deg)
    safe, peak = greedy.safe.copy(), greedy.peak_contact_d_b_mm.copy()
    n_moves, p_damage = greedy.n_moves.copy(), greedy.p_damage.copy()
    engaged, within = greedy.engaged_lateral_mm.copy(), greedy.within_d_bmax.copy()
    near = safe & (peak <= greedy.floor_mm + profile.lateral_step_mm + 1e-9)
    for i in np.flatnonzero(~near):
        result = plan(
            float(greedy.d_a_mm[i]), float(greedy.theta_deg[i]), profile=profile, policy=policy, seed=seed
        )
        verdict = check_path(result.path, profile)  # the checker, not the planner's own claim
        safe[i], within[i] = verdict.safe, verdict.within_d_bmax
        peak[i] = np.nan if verdict.max_contact_d_b_mm is None else verdict.max_contact_d_b_mm
        n_moves[i], p_damage[i] = verdict.n_steps, verdict.p_damage
        engaged[i] = _engaged_extremes(result.path)
    return PoseSetResult(
        d_a_mm=greedy.d_a_mm,
        theta_deg=greedy.theta_deg,
        safe=safe,
        within_d_bmax=within,
        peak_contact_d_b_mm=peak,
        floor_mm=greedy.floor_mm,
        n_moves=n_moves,
        p_damage=p_damage,
        engaged_lateral_mm=engaged,
    )
