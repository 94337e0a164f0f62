"""The paper contact model's physics: one step rule, Eq. 5's deviation, Eq. 9's outcome, the observation.

Plain numpy, no Gymnasium: the checker, the verdict, the planner's rollouts and both environments
(:mod:`planner.envs.paper`) run these functions, so a path replayed, searched by the oracle or stepped in
an env gives the very same floats. The state of one episode is kept as integers where the actuator
is exact — ``lateral_index`` (lateral moves made, signed) and ``depth_index`` (axial moves made) —
plus the accumulated actuator error::

    y = d_a + lateral_index · lateral_step_mm + lateral_error_mm      (mm, signed)
    z = min(depth_index · axial_step_mm, insertion_mm)               (mm)
    t = lever_mm · sin θ                                             (mm, constant)

The stages, Eq. 9's outcome and its ``k`` are shared with the vector model (:mod:`planner.model.common`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from metrology.foundation.files import InputError
from metrology.foundation.profile import DeviceProfile
from planner.model.common import (
    DEFAULT_MAX_STEPS,
    SEAT_REACHED,
    approach_moves_left,
    check_env_options,
    check_n_envs,
    default_reward_k_mm,
    depth_mm,
    eq9_outcome,
    resolve_profile,
    stage_code,
)
from planner.model.names import ENV_ID as ENV_ID  # the id, named where the CLI reads it cheaply

#: The moves, as (lateral steps, axial steps); an action is an index into this tuple.
ACTIONS: tuple[tuple[int, int], ...] = ((-1, 0), (+1, 0), (0, +1), (-1, +1), (+1, +1))
#: Index of the plain axial move (0, +1): the direct assembly's only action.
AXIAL_ACTION = ACTIONS.index((0, +1))
_ACTION_LATERAL = np.array([move[0] for move in ACTIONS], dtype=np.int64)
_ACTION_AXIAL = np.array([move[1] for move in ACTIONS], dtype=np.int64)

#: What each observation entry is, numerator/normaliser (all lengths mm). The first four are
#: the plain state; the last three make the optimal policy a simple function of the input:
#: "fine y" resolves the offset at the actuator's 0.01 mm scale near zero (y spans ±0.2 mm,
#: where 0.005 mm — the half-step that decides "one more lateral move or not" — is 2.5 % of
#: entry 0's range); "approach moves left" is how many free corrections remain before the
#: O-rings engage; "slack" = (|y|/lateral_step − approach moves left) says whether the
#: offset can still be removed before contact (≤ 0) or must be carried into it (> 0).
OBSERVATION_LAYOUT: tuple[str, ...] = (
    "y/capture_range",
    "z/insertion",
    "tilt/d_bmax",
    "d_b/d_bmax",
    "clip(y/lateral_step, ±4)/4",
    "approach_moves_left/n_approach_moves",
    "clip(|y|/lateral_step - approach_moves_left, ±4)/4",
)
#: Clip of the fine entries, in lateral steps: a policy needs step resolution only near zero.
FINE_RANGE_STEPS = 4.0
# Bounds wide enough for every state an episode can reach: |y| ends at most one step
# (plus actuator error) past the capture range, d_b at most capture + step + d_bmax.
# Observations are clipped into them, which only ever touches terminal states or
# measurement errors of many sigmas.
OBSERVATION_LOW = np.array([-2.0, 0.0, 0.0, 0.0, -1.0, 0.0, -1.0], dtype=np.float32)
OBSERVATION_HIGH = np.array([2.0, 1.0, 2.0, 4.0, 1.0, 1.0, 1.0], dtype=np.float32)


def deviation_mm(y_mm, tilt_mm):
    """Worst deviation of Eq. 5, ``d_b = |y| + t`` (mm).

    The one place Eq. 5 lives: a tilt-aware model (the signed offset evaluated along the
    engaged length) replaces this function and nothing else.

    Parameters
    ----------
    y_mm : float or (n,) float, mm
        Signed lateral offset in the deviation plane.
    tilt_mm : float or (n,) float, mm
        Tilt term ``lever · sin θ`` (≥ 0).

    Returns
    -------
    float or (n,) float, mm
    """
    return np.abs(y_mm) + tilt_mm


def tilt_term_mm(theta_deg, profile: DeviceProfile):
    """``lever_mm · sin θ`` (mm) for θ in degrees; scalar or (n,) array."""
    return profile.tilt_term_mm(theta_deg)


def lateral_mm(d_a_mm, lateral_index, lateral_error_mm, profile: DeviceProfile):
    """Signed lateral offset ``y`` (mm) after ``lateral_index`` net moves; scalar or (n,)."""
    return d_a_mm + lateral_index * profile.lateral_step_mm + lateral_error_mm


@dataclass(frozen=True)
class Transition:
    """The outcome of one move of n episodes; every array has shape (n,).

    Attributes
    ----------
    lateral_index, depth_index : (n,) int64
        Net lateral moves and axial moves made after this move.
    lateral_error_mm : (n,) float64, mm
        Accumulated actuator error after this move.
    y_mm, z_mm, d_b_mm : (n,) float64, mm
        The true state reached: lateral offset, depth, deviation.
    stage : (n,) int8
        Index into :data:`planner.model.common.STAGES`.
    reward : (n,) float64
        Eq. 9 reward of the move (multiples of ``reward_scale``).
    terminated : (n,) bool
        Out of range, damage or seated.
    event : (n,) int8
        Index into :data:`planner.model.common.EVENTS`.
    """

    lateral_index: np.ndarray
    depth_index: np.ndarray
    lateral_error_mm: np.ndarray
    y_mm: np.ndarray
    z_mm: np.ndarray
    d_b_mm: np.ndarray
    stage: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    event: np.ndarray


def step_rule(
    d_a_mm,
    tilt_mm,
    lateral_index,
    depth_index,
    lateral_error_mm,
    actions,
    profile: DeviceProfile,
    *,
    reward_k_mm: float | None = None,
    reward_scale: float = 1.0,
    actuator_error_mm=None,
) -> Transition:
    """Apply one move to each of n episodes; pure and vectorised (the env's only dynamics).

    Parameters
    ----------
    d_a_mm : (n,) float, mm
        Start offsets (the true ``d_a`` of each episode).
    tilt_mm : (n,) float, mm
        Tilt terms ``lever · sin θ`` of each episode.
    lateral_index, depth_index : (n,) int
        Moves made so far (see the module docstring).
    lateral_error_mm : (n,) float, mm
        Actuator error accumulated so far.
    actions : (n,) int
        Indices into :data:`ACTIONS`.
    profile : DeviceProfile
    reward_k_mm : float, optional, mm
        Eq. 9's ``k``; default :func:`default_reward_k_mm`.
    reward_scale : float
        Eq. 9's ``Z``.
    actuator_error_mm : (n,) float, optional, mm
        Error added by this move to episodes that move laterally (ignored for axial-only moves).

    Returns
    -------
    Transition
        Reward rules, in order, from the state reached: ``|y| > capture_range`` → −Z,
        terminated; engaged and ``d_b > d_bmax`` → −Z, terminated; seated → +Z, terminated;
        engaged → ``−(d_b/k)·Z``; else 0.
    """
    actions = np.asarray(actions, dtype=np.int64)
    if actions.size and (actions.min() < 0 or actions.max() >= len(ACTIONS)):
        raise InputError(
            f"actions: each must be an index 0..{len(ACTIONS) - 1}, got {actions.min()}..{actions.max()}"
        )
    k_mm = default_reward_k_mm(profile) if reward_k_mm is None else reward_k_mm
    lateral_move = _ACTION_LATERAL[actions]
    new_lateral = lateral_index + lateral_move
    new_depth = depth_index + _ACTION_AXIAL[actions]
    new_error = lateral_error_mm
    if actuator_error_mm is not None:
        new_error = lateral_error_mm + np.where(lateral_move != 0, actuator_error_mm, 0.0)
    y = lateral_mm(d_a_mm, new_lateral, new_error, profile)
    z = depth_mm(new_depth, profile)
    d_b = deviation_mm(y, tilt_mm)
    stage = stage_code(z, profile)
    reward, terminated, event = eq9_outcome(np.abs(y), d_b, stage, profile, k_mm, reward_scale)
    return Transition(
        lateral_index=new_lateral,
        depth_index=new_depth,
        lateral_error_mm=new_error,
        y_mm=y,
        z_mm=z,
        d_b_mm=d_b,
        stage=stage,
        reward=reward,
        terminated=terminated,
        event=event,
    )


def observation_of(y_mm, depth_index, tilt_mm, profile: DeviceProfile) -> np.ndarray:
    """Observations in :data:`OBSERVATION_LAYOUT` order for states as the agent sees them.

    Parameters
    ----------
    y_mm : (n,) float, mm
        Lateral offsets (as measured).
    depth_index : (n,) int
        Axial moves made.
    tilt_mm : (n,) float, mm
        Tilt terms ``lever · sin θ`` (as measured).
    profile : DeviceProfile

    Returns
    -------
    (n, 7) float32, clipped to [OBSERVATION_LOW, OBSERVATION_HIGH].
    """
    y_mm = np.asarray(y_mm, dtype=float)
    tilt_mm = np.asarray(tilt_mm, dtype=float)
    y_steps = y_mm / profile.lateral_step_mm
    moves_left = approach_moves_left(depth_index, profile)
    n_approach = max(profile.n_axial_moves - profile.n_contact_moves, 1)
    obs = np.stack(
        [
            y_mm / profile.capture_range_mm,
            depth_mm(depth_index, profile) / profile.insertion_mm,
            tilt_mm / profile.d_bmax_mm,
            deviation_mm(y_mm, tilt_mm) / profile.d_bmax_mm,
            np.clip(y_steps, -FINE_RANGE_STEPS, FINE_RANGE_STEPS) / FINE_RANGE_STEPS,
            moves_left / n_approach,
            np.clip(np.abs(y_steps) - moves_left, -FINE_RANGE_STEPS, FINE_RANGE_STEPS) / FINE_RANGE_STEPS,
        ],
        axis=1,
    )
    return np.clip(obs, OBSERVATION_LOW, OBSERVATION_HIGH).astype(np.float32)


def measurement_sigmas(measurement_noise) -> tuple[float, float]:
    """(σ of d_a in mm, σ of θ in deg) from None, a (σ_d_a, σ_θ) pair or a mapping."""
    if measurement_noise is None:
        return 0.0, 0.0
    if isinstance(measurement_noise, Mapping):
        unknown = set(measurement_noise) - {"d_a_mm", "theta_deg"}
        if unknown:
            raise InputError(
                f"measurement_noise: unknown key(s) {sorted(unknown)}; expected 'd_a_mm', 'theta_deg'"
            )
        sigmas = (measurement_noise.get("d_a_mm", 0.0), measurement_noise.get("theta_deg", 0.0))
    else:
        sigmas = tuple(measurement_noise)
        if len(sigmas) != 2:
            raise InputError(
                f"measurement_noise: expected (sigma_d_a_mm, sigma_theta_deg), got {measurement_noise!r}"
            )
    sigma_d_a, sigma_theta = (float(s) for s in sigmas)
    for name, value in (("d_a_mm", sigma_d_a), ("theta_deg", sigma_theta)):
        if not np.isfinite(value) or value < 0.0:
            raise InputError(f"measurement_noise: {name} sigma must be finite and ≥ 0, got {value}")
    return sigma_d_a, sigma_theta


def check_start_pose(d_a_mm, theta_deg) -> None:
    if not np.all(np.isfinite(d_a_mm)) or np.any(np.asarray(d_a_mm) < 0.0):
        raise InputError(f"d_a_mm: must be finite and ≥ 0, got {d_a_mm!r}")
    if not np.all(np.isfinite(theta_deg)) or np.any(np.asarray(theta_deg) < 0.0):
        raise InputError(f"theta_deg: must be finite and ≥ 0, got {theta_deg!r}")


class EpisodeBatch:
    """State arrays of n episodes and their observation, shared by :class:`BatchAssembly` and the single
    env (:class:`planner.envs.paper.AssemblyEnv`), so both step the same code."""

    def __init__(
        self,
        n: int,
        profile: DeviceProfile,
        reward_k_mm: float | None,
        reward_scale: float,
        actuator_noise_mm: float,
        measurement_sigmas: tuple[float, float],
    ):
        self.profile = profile
        self.reward_k_mm = default_reward_k_mm(profile) if reward_k_mm is None else float(reward_k_mm)
        self.reward_scale = float(reward_scale)
        self.actuator_noise_mm = float(actuator_noise_mm)
        self.measurement_sigmas = measurement_sigmas
        self.d_a_mm = np.zeros(n)
        self.theta_deg = np.zeros(n)
        self.tilt_mm = np.zeros(n)
        self.lateral_index = np.zeros(n, dtype=np.int64)
        self.depth_index = np.zeros(n, dtype=np.int64)
        self.lateral_error_mm = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        # What the agent believes: a constant measurement error per episode.
        self.observed_offset_error_mm = np.zeros(n)
        self.observed_tilt_mm = np.zeros(n)

    def start(self, index, d_a_mm, theta_deg, unit_errors) -> None:
        """(Re)start episodes ``index`` at the given poses; unit_errors (m, 2) are N(0, 1) draws."""
        profile = self.profile
        self.d_a_mm[index] = d_a_mm
        self.theta_deg[index] = theta_deg
        self.tilt_mm[index] = tilt_term_mm(theta_deg, profile)
        self.lateral_index[index] = 0
        self.depth_index[index] = 0
        self.lateral_error_mm[index] = 0.0
        self.steps[index] = 0
        sigma_d_a, sigma_theta = self.measurement_sigmas
        self.observed_offset_error_mm[index] = sigma_d_a * unit_errors[:, 0]
        # The tilt is a magnitude: a measured θ below zero is the same tilt the other way.
        self.observed_tilt_mm[index] = np.abs(
            tilt_term_mm(theta_deg + sigma_theta * unit_errors[:, 1], profile)
        )

    def advance(self, actions, rng: np.random.Generator) -> Transition:
        actuator_error = None
        if self.actuator_noise_mm > 0.0:
            actuator_error = rng.normal(0.0, self.actuator_noise_mm, size=self.d_a_mm.shape)
        move = step_rule(
            self.d_a_mm,
            self.tilt_mm,
            self.lateral_index,
            self.depth_index,
            self.lateral_error_mm,
            actions,
            self.profile,
            reward_k_mm=self.reward_k_mm,
            reward_scale=self.reward_scale,
            actuator_error_mm=actuator_error,
        )
        self.lateral_index = move.lateral_index
        self.depth_index = move.depth_index
        self.lateral_error_mm = move.lateral_error_mm
        self.steps = self.steps + 1
        return move

    def y_mm(self) -> np.ndarray:
        return lateral_mm(self.d_a_mm, self.lateral_index, self.lateral_error_mm, self.profile)

    def observation(self) -> np.ndarray:
        """(n, 7) float32 normalised observations in :data:`OBSERVATION_LAYOUT` order."""
        y_seen = self.y_mm() + self.observed_offset_error_mm
        return observation_of(y_seen, self.depth_index, self.observed_tilt_mm, self.profile)

    def draw_poses(self, rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """m start poses over the whole feasible set, and their (m, 2) unit measurement errors."""
        d_a = rng.uniform(0.0, self.profile.capture_range_mm, size=m)
        theta = rng.uniform(0.0, self.profile.max_feasible_tilt_deg, size=m)
        return d_a, theta, rng.standard_normal(size=(m, 2))


class BatchAssembly:
    """n assembly episodes of the paper model stepped at once in numpy, with same-step autoreset.

    What :class:`planner.envs.paper.VecAssemblyEnv` (the Gymnasium ``VectorEnv``) is, without Gymnasium, so
    that planning's rollouts step the very same code: ``reset(seed=..., options=...) -> (obs, info)``,
    ``step(actions) -> (obs, reward, terminated, truncated, info)``, ``num_envs``, ``profile``,
    ``max_steps`` and the seeded generator ``rng``. Its Notes say what ``info`` holds.

    Parameters
    ----------
    n_envs : int
    profile : DeviceProfile, str, Path or None
        A profile, a TOML file or None (the shipped one).
    seed : int
        Seeds the one random generator of start poses, measurement and actuator errors.
    max_steps : int
        Moves before an episode is truncated.
    reward_scale, reward_k_mm : float
        Eq. 9's ``Z`` and ``k`` (mm; default :func:`default_reward_k_mm`).
    actuator_noise_mm : float, mm
        σ of the error each lateral move adds.
    measurement_noise : None, (σ_d_a_mm, σ_θ_deg) or mapping
        The agent sees the pose with a constant error drawn per episode.
    """

    def __init__(
        self,
        n_envs: int,
        profile: DeviceProfile | str | Path | None = None,
        seed: int = 0,
        *,
        max_steps: int = DEFAULT_MAX_STEPS,
        reward_scale: float = 1.0,
        reward_k_mm: float | None = None,
        actuator_noise_mm: float = 0.0,
        measurement_noise=None,
    ):
        check_env_options(max_steps, reward_scale, reward_k_mm, actuator_noise_mm)
        self.num_envs = check_n_envs(n_envs)
        self.profile = resolve_profile(profile)
        self.max_steps = int(max_steps)
        self.rng = np.random.default_rng(seed)
        self._batch = EpisodeBatch(
            self.num_envs,
            self.profile,
            reward_k_mm,
            reward_scale,
            actuator_noise_mm,
            measurement_sigmas(measurement_noise),
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start every episode; returns ``(obs (n, obs_dim) float32, {})``.

        ``seed`` re-seeds the generator. Without options each episode starts from a random
        feasible pose; ``options={"d_a_mm": (n,), "theta_deg": (n,)}`` (mm, deg) starts episode i
        from the pose (d_a_mm[i], theta_deg[i]) — measurement errors are still drawn when
        ``measurement_noise`` is set.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        options = dict(options or {})
        unknown = set(options) - {"d_a_mm", "theta_deg"}
        if unknown:
            raise InputError(f"options: unknown key(s) {sorted(unknown)}; expected 'd_a_mm', 'theta_deg'")
        if not options:
            self._restart(np.ones(self.num_envs, dtype=bool))
            return self._batch.observation(), {}
        d_a = np.asarray(options.get("d_a_mm"), dtype=np.float64).reshape(-1)
        theta = np.asarray(options.get("theta_deg"), dtype=np.float64).reshape(-1)
        if d_a.shape != (self.num_envs,) or theta.shape != (self.num_envs,):
            raise InputError(
                f"d_a_mm: expected {self.num_envs} poses, got {d_a.size} offsets and {theta.size} tilts"
            )
        check_start_pose(d_a, theta)
        self._batch.start(slice(None), d_a, theta, self.rng.standard_normal(size=(self.num_envs, 2)))
        return self._batch.observation(), {}

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """One move per episode: actions (n,) int → (obs, reward, terminated, truncated, info).

        Shapes: obs (n, obs_dim) float32; reward (n,) float64; terminated, truncated (n,) bool.
        """
        actions = np.asarray(actions).reshape(-1)
        if actions.shape != (self.num_envs,):
            raise InputError(f"actions: expected {self.num_envs}, got {actions.size}")
        move = self._batch.advance(actions, self.rng)
        terminated = move.terminated
        truncated = ~terminated & (self._batch.steps >= self.max_steps)
        final_obs = self._batch.observation()
        info = {
            "final_obs": final_obs,
            "d_b_mm": move.d_b_mm,
            "y_true_mm": move.y_mm,
            "z_mm": move.z_mm,
            "stage": move.stage,
            "event": move.event,
            "seated": move.event == SEAT_REACHED,
            "episode_steps": self._batch.steps.copy(),
        }
        done = terminated | truncated
        if done.any():
            self._restart(done)
            obs = self._batch.observation()
        else:
            obs = final_obs
        return obs, move.reward, terminated, truncated, info

    def _restart(self, mask: np.ndarray) -> None:
        index = np.flatnonzero(mask)
        d_a, theta, unit_errors = self._batch.draw_poses(self.rng, index.size)
        self._batch.start(index, d_a, theta, unit_errors)
