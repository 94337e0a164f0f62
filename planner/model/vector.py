"""The vector contact model's physics on the two-axis actuator: moves, states, the step rule, the observation.

Plain numpy, no Gymnasium (the environments of :mod:`planner.envs.vector` wrap it). The inner part is
corrected along the assembly frame's x and y while it is pressed in, and judged by the vector model
(:mod:`planner.model.contact`). The state of an episode is kept as integers where the actuator is exact —
``lateral_index`` (2,) (net x, y moves made) and ``depth_index`` (axial moves made) — so a path
searched by :mod:`planner.planning.oracle`, checked, or run in an env gives the very same floats::

    Δ   = lateral_index · lateral_step_mm                      (mm, (2,), the correction so far)
    z   = min(depth_index · axial_step_mm, insertion_mm)       (mm)
    e_k = |o + z_k·τ + Δ|,  d_b = max_k e_k                    (mm, planner.model.contact)

Stages, Eq. 9's reward and its ``k`` are the paper model's own, shared through
:mod:`planner.model.common` (:func:`~planner.model.common.stage_code`,
:func:`~planner.model.common.eq9_outcome`, :func:`~planner.model.common.default_reward_k_mm`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
from planner.model.contact import (
    centre_plane_mm,
    contact_deviations_mm,
    contact_span_mm,
    max_feasible_tilt_deg,
)
from planner.model.names import ENV_ID_XY as ENV_ID_XY  # the id, named where the CLI reads it cheaply
from planner.model.symmetry import ObservationFrame

#: The 17 moves, as (x steps, y steps, axial steps): every lateral move in {−1, 0, 1}², with or
#: without one axial step, but not the null move. An action is an index into this tuple.
XY_ACTIONS: tuple[tuple[int, int, int], ...] = tuple(
    (dx, dy, dz) for dz in (1, 0) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy, dz) != (0, 0, 0)
)
#: Index of the plain axial move (0, 0, +1): the direct insertion's only action.
XY_AXIAL_ACTION = XY_ACTIONS.index((0, 0, 1))
_ACTION_LATERAL = np.array([move[:2] for move in XY_ACTIONS], dtype=np.int64)  # (17, 2)
_ACTION_AXIAL = np.array([move[2] for move in XY_ACTIONS], dtype=np.int64)  # (17,)

#: Observation entries, numerator/normaliser (lengths mm). "offset" is ``o + Δ`` in the mating
#: plane (what the capture range limits); "half tilt" is ``span/2 · τ`` (each plane's lever about
#: the centre); "centre" is ``c = o + z̄·τ + Δ`` at the plane ``z̄`` midway between the outermost
#: contact planes — the point a best path brings to the bore's axis (then ``d_b = span·sin θ/2``).
#: The fine entries resolve ``c`` at the actuator's scale near zero; "slack" (Chebyshev distance of
#: ``c`` in steps − free corrections left) says whether the centre can still be reached before contact.
#: The last four, in steps and invariant under the square symmetry, say how near the damage limit
#: ``L`` (:func:`damage_limit_mm`) a path is: the best any path can do (``L − |h|``, ``h`` the half
#: tilt), where the centre lies along and across ``ĥ`` (the safe lens is narrow along ``ĥ``), and
#: the margin of the deviation now.
XY_OBSERVATION_LAYOUT: tuple[str, ...] = (
    "offset_x/capture_range",
    "offset_y/capture_range",
    "z/insertion",
    "half_tilt_x/d_bmax",
    "half_tilt_y/d_bmax",
    "d_b/d_bmax",
    "centre_x/capture_range",
    "centre_y/capture_range",
    "clip(centre_x/lateral_step, ±4)/4",
    "clip(centre_y/lateral_step, ±4)/4",
    "approach_moves_left/n_approach_moves",
    "clip(max(|centre_x|, |centre_y|)/lateral_step - approach_moves_left, ±4)/4",
    "clip((limit - |half_tilt|)/lateral_step, ±4)/4",
    "clip(centre·ĥ/lateral_step, ±4)/4",
    "clip(|centre×ĥ|/lateral_step, 0, 8)/8",
    "clip((limit - d_b)/lateral_step, ±4)/4",
)
#: Clip of the fine entries, in lateral steps.
FINE_RANGE_STEPS = 4.0
# Wide enough for every state of a feasible start (|o + Δ| ends at most a diagonal step past the
# capture range); observations are clipped into them, which touches only terminal or absurd states.
XY_OBSERVATION_LOW = np.array([-2, -2, 0, -2, -2, 0, -2, -2, -1, -1, 0, -1, -1, -1, 0, -1], dtype=np.float32)
XY_OBSERVATION_HIGH = np.array([2, 2, 1, 2, 2, 4, 2, 2, 1, 1, 1, 1, 1, 1, 1, 1], dtype=np.float32)
#: The layout's square symmetry (:mod:`planner.model.symmetry`): its (x, y) entries — offset, half tilt,
#: centre, fine centre — and the frame brought into one octant by the half tilt (by the centre
#: when the tilt is zero). A policy trained in this frame records its name.
XY_FRAME = ObservationFrame(
    name="d4:half_tilt,centre",
    vector_pairs=((0, 1), (3, 4), (6, 7), (8, 9)),
    key_pairs=((3, 4), (6, 7)),
    action_lateral=tuple(m[:2] for m in XY_ACTIONS),
    action_axial=tuple(m[2] for m in XY_ACTIONS),
)


def damage_limit_mm(profile: DeviceProfile) -> float:
    """The XY env's damage limit (mm): the largest deviation a safe path may reach, SPEC §4's
    ``d_bmax`` together with the ``max_p_damage`` stress (:attr:`DeviceProfile.max_safe_d_b_mm`,
    0.0807 mm by default; ``d_bmax`` with ``--profile paper``).

    The vector model's feasible set and its tilt limit are defined by this limit, and a path
    between it and ``d_bmax`` is not one ``oring plan`` may call safe; an env that rewarded such a
    path as seated would train a policy for another verdict than the one it is judged by.
    """
    return profile.max_safe_d_b_mm


@dataclass(frozen=True)
class StatesXY:
    """What n states of the XY env are (every array's first axis is n).

    Attributes
    ----------
    correction_mm : (n, 2) float, mm
        ``Δ``, the inner part's cumulative lateral move.
    offset_norm_mm : (n,) float, mm
        ``|o + Δ|``, the offset in the mating plane (the capture range's measure).
    contact_d_b_mm : (n, m) float, mm
        ``e_k`` per contact plane.
    d_b_mm : (n,) float, mm
        ``max_k e_k``.
    z_mm : (n,) float, mm
        Depth.
    stage : (n,) int8
        Index into :data:`planner.model.common.STAGES`.
    """

    correction_mm: np.ndarray
    offset_norm_mm: np.ndarray
    contact_d_b_mm: np.ndarray
    d_b_mm: np.ndarray
    z_mm: np.ndarray
    stage: np.ndarray


def states_xy(offset_mm, tilt, lateral_index, depth_index, profile: DeviceProfile) -> StatesXY:
    """The states n (offset, tilt, indices) describe: the one arithmetic of env, twin and oracle.

    Parameters
    ----------
    offset_mm : (n, 2) float, mm
    tilt : (n, 2) float
    lateral_index : (n, 2) int
    depth_index : (n,) int
    profile : DeviceProfile

    Returns
    -------
    StatesXY
    """
    correction = np.asarray(lateral_index) * profile.lateral_step_mm
    contact = contact_deviations_mm(offset_mm, tilt, correction, profile.contact_planes_mm)
    mating = np.asarray(offset_mm, dtype=np.float64) + correction
    z = depth_mm(np.asarray(depth_index), profile)
    return StatesXY(
        correction_mm=correction,
        offset_norm_mm=np.hypot(mating[:, 0], mating[:, 1]),
        contact_d_b_mm=contact,
        d_b_mm=contact.max(axis=1),
        z_mm=z,
        stage=stage_code(z, profile),
    )


@dataclass(frozen=True)
class TransitionXY:
    """The outcome of one move of n episodes.

    Attributes
    ----------
    lateral_index : (n, 2) int64
    depth_index : (n,) int64
        Net x, y moves and axial moves after this move.
    states : StatesXY
        The states reached.
    reward : (n,) float64
        Eq. 9 reward (multiples of ``reward_scale``).
    terminated : (n,) bool
    event : (n,) int8
        Index into :data:`planner.model.common.EVENTS`.
    """

    lateral_index: np.ndarray
    depth_index: np.ndarray
    states: StatesXY
    reward: np.ndarray
    terminated: np.ndarray
    event: np.ndarray


def step_rule_xy(
    offset_mm,
    tilt,
    lateral_index,
    depth_index,
    actions,
    profile: DeviceProfile,
    *,
    reward_k_mm: float | None = None,
    reward_scale: float = 1.0,
) -> TransitionXY:
    """Apply one move to each of n episodes; pure and vectorised (the XY env's only dynamics).

    Parameters
    ----------
    offset_mm : (n, 2) float, mm
        Start offsets ``o``.
    tilt : (n, 2) float
        Tilts ``τ``.
    lateral_index : (n, 2) int
    depth_index : (n,) int
        Moves made so far.
    actions : (n,) int
        Indices into :data:`XY_ACTIONS`.
    profile : DeviceProfile
    reward_k_mm : float, optional, mm
        Eq. 9's ``k``; default :func:`planner.model.common.default_reward_k_mm`.
    reward_scale : float
        Eq. 9's ``Z``.

    Returns
    -------
    TransitionXY
        Rewards as :func:`planner.model.common.eq9_outcome` with ``|o + Δ|`` against the capture range and
        the vector ``d_b``.
    """
    actions = np.asarray(actions, dtype=np.int64)
    if actions.size and (actions.min() < 0 or actions.max() >= len(XY_ACTIONS)):
        raise InputError(
            f"actions: each must be an index 0..{len(XY_ACTIONS) - 1}, got {actions.min()}..{actions.max()}"
        )
    k_mm = default_reward_k_mm(profile) if reward_k_mm is None else reward_k_mm
    new_lateral = np.asarray(lateral_index, dtype=np.int64) + _ACTION_LATERAL[actions]
    new_depth = np.asarray(depth_index, dtype=np.int64) + _ACTION_AXIAL[actions]
    states = states_xy(offset_mm, tilt, new_lateral, new_depth, profile)
    reward, terminated, event = eq9_outcome(
        states.offset_norm_mm,
        states.d_b_mm,
        states.stage,
        profile,
        k_mm,
        reward_scale,
        damage_limit_mm(profile),
    )
    return TransitionXY(
        lateral_index=new_lateral,
        depth_index=new_depth,
        states=states,
        reward=reward,
        terminated=terminated,
        event=event,
    )


def observation_xy(
    offset_mm, tilt, lateral_index, depth_index, profile: DeviceProfile, states: StatesXY | None = None
) -> np.ndarray:
    """Observations in :data:`XY_OBSERVATION_LAYOUT` order; shapes as :func:`states_xy`.

    ``states``, when given, must be :func:`states_xy` of the same arguments (a caller that has them
    saves recomputing them).

    Returns
    -------
    (n, 16) float32, clipped to [XY_OBSERVATION_LOW, XY_OBSERVATION_HIGH].
    """
    offset_mm = np.asarray(offset_mm, dtype=np.float64)
    tilt = np.asarray(tilt, dtype=np.float64)
    states = states_xy(offset_mm, tilt, lateral_index, depth_index, profile) if states is None else states
    step = profile.lateral_step_mm
    half_tilt = contact_span_mm(profile) / 2.0 * tilt
    centre = offset_mm + centre_plane_mm(profile) * tilt + states.correction_mm
    moves_left = approach_moves_left(depth_index, profile)
    n_approach = max(profile.n_axial_moves - profile.n_contact_moves, 1)
    # The "clip(v, ±4)/4" entries are v/4 here: the layout's bounds clip them (÷4 and ÷8 are exact).
    obs = np.empty((len(offset_mm), len(XY_OBSERVATION_LAYOUT)))
    obs[:, 0:2] = (offset_mm + states.correction_mm) / profile.capture_range_mm
    obs[:, 2] = states.z_mm / profile.insertion_mm
    obs[:, 3:5] = half_tilt / profile.d_bmax_mm
    obs[:, 5] = states.d_b_mm / profile.d_bmax_mm
    obs[:, 6:8] = centre / profile.capture_range_mm
    obs[:, 8:10] = centre / step / FINE_RANGE_STEPS
    obs[:, 10] = moves_left / n_approach
    obs[:, 11] = (np.abs(centre).max(axis=1) / step - moves_left) / FINE_RANGE_STEPS
    obs[:, 12:16] = _limit_features(half_tilt, centre, states.d_b_mm, profile)
    return np.clip(obs, XY_OBSERVATION_LOW, XY_OBSERVATION_HIGH).astype(np.float32)


def _limit_features(
    half_tilt: np.ndarray, centre: np.ndarray, d_b_mm: np.ndarray, profile: DeviceProfile
) -> np.ndarray:
    """The layout's last four entries, (n, 4): the floor's and the deviation's margins to the damage
    limit, and the centre along and across the half tilt's direction ``ĥ`` — all in actuator steps."""
    step, limit = profile.lateral_step_mm, damage_limit_mm(profile)
    length = np.hypot(half_tilt[:, 0], half_tilt[:, 1])
    centre_length = np.hypot(centre[:, 0], centre[:, 1])
    # ĥ; for a zero tilt the centre's own direction (then "along" is |c| and "across" 0), so that
    # every entry is a function of the state alone, the same in every frame of the square symmetry.
    direction = np.where(
        (length > 0)[:, None],
        half_tilt / np.maximum(length, 1e-300)[:, None],
        centre / np.maximum(centre_length, 1e-300)[:, None],
    )
    along = centre[:, 0] * direction[:, 0] + centre[:, 1] * direction[:, 1]
    across = np.abs(centre[:, 0] * direction[:, 1] - centre[:, 1] * direction[:, 0])
    fine = FINE_RANGE_STEPS  # clipped by the layout's bounds, as in observation_xy
    return np.column_stack(
        [
            (limit - length) / step / fine,
            along / step / fine,
            across / step / (2 * fine),
            (limit - d_b_mm) / step / fine,
        ]
    )


def pose_arrays(offset_mm, tilt, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) offsets and tilts from the caller's values, or an InputError naming the field."""
    arrays = []
    for name, value in (("offset_mm", offset_mm), ("tilt", tilt)):
        array = np.asarray(value, dtype=np.float64)
        if array.size != 2 * n:
            raise InputError(f"{name}: expected {n} (x, y) pair(s), got {array.size} values")
        array = array.reshape(n, 2)
        if not np.all(np.isfinite(array)):
            raise InputError(f"{name}: must be finite, got {value!r}")
        arrays.append(array)
    if np.any(np.hypot(arrays[1][:, 0], arrays[1][:, 1]) >= 1.0):
        raise InputError(f"tilt: |tilt| = sin θ must be below 1, got {tilt!r}")
    return arrays[0], arrays[1]


def feasible_poses_xy(
    rng: np.random.Generator, m: int, profile: DeviceProfile, max_tilt_deg: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """m start poses over the vector model's feasible set, the XY env's random starts.

    ``|o| ~ U[0, capture_range]``, ``θ ~ U[0, θ_max]`` (default
    :func:`planner.model.contact.max_feasible_tilt_deg`), the offset's and the tilt's directions
    independent and uniform.

    Returns
    -------
    offset_mm : (m, 2) float, mm
    tilt : (m, 2) float
    """
    max_tilt_deg = max_feasible_tilt_deg(profile) if max_tilt_deg is None else max_tilt_deg
    offset_norm = rng.uniform(0.0, profile.capture_range_mm, size=m)
    offset_angle = rng.uniform(0.0, 2.0 * math.pi, size=m)
    theta = np.radians(rng.uniform(0.0, max_tilt_deg, size=m))
    tilt_angle = rng.uniform(0.0, 2.0 * math.pi, size=m)
    offset = offset_norm[:, None] * np.column_stack([np.cos(offset_angle), np.sin(offset_angle)])
    tilt = np.sin(theta)[:, None] * np.column_stack([np.cos(tilt_angle), np.sin(tilt_angle)])
    return offset, tilt


class EpisodeBatchXY:
    """State arrays of n XY episodes and their observation, shared by :class:`BatchAssemblyXY` and the
    single env (:class:`planner.envs.vector.AssemblyXYEnv`), so both step the same code."""

    def __init__(self, n: int, profile: DeviceProfile, reward_k_mm: float | None, reward_scale: float):
        self.profile = profile
        self.reward_k_mm = default_reward_k_mm(profile) if reward_k_mm is None else float(reward_k_mm)
        self.reward_scale = float(reward_scale)
        self.max_tilt_deg: float | None = None
        self.offset_mm = np.zeros((n, 2))
        self.tilt = np.zeros((n, 2))
        self.lateral_index = np.zeros((n, 2), dtype=np.int64)
        self.depth_index = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)

    def start(self, index, offset_mm, tilt) -> None:
        """(Re)start episodes ``index`` at the given (m, 2) offsets and tilts."""
        self.offset_mm[index] = offset_mm
        self.tilt[index] = tilt
        self.lateral_index[index] = 0
        self.depth_index[index] = 0
        self.steps[index] = 0

    def draw_poses(self, rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
        """m start poses over the vector model's feasible set (:func:`feasible_poses_xy`)."""
        if self.max_tilt_deg is None:  # found by bisection: only once poses are drawn, not for given ones
            self.max_tilt_deg = max_feasible_tilt_deg(self.profile)
        return feasible_poses_xy(rng, m, self.profile, self.max_tilt_deg)

    def advance(self, actions) -> TransitionXY:
        move = step_rule_xy(
            self.offset_mm,
            self.tilt,
            self.lateral_index,
            self.depth_index,
            actions,
            self.profile,
            reward_k_mm=self.reward_k_mm,
            reward_scale=self.reward_scale,
        )
        self.lateral_index = move.lateral_index
        self.depth_index = move.depth_index
        self.steps = self.steps + 1
        return move

    def observation(self, states: StatesXY | None = None) -> np.ndarray:
        """The episodes' observations (``states``: their :meth:`states`, when the caller has them)."""
        return observation_xy(
            self.offset_mm, self.tilt, self.lateral_index, self.depth_index, self.profile, states
        )

    def states(self) -> StatesXY:
        return states_xy(self.offset_mm, self.tilt, self.lateral_index, self.depth_index, self.profile)


class BatchAssemblyXY:
    """n XY episodes stepped at once in numpy, with same-step autoreset:
    :class:`planner.envs.vector.VecAssemblyXYEnv` without Gymnasium, so planning's rollouts step the very
    same code.

    ``reset(seed=..., options=...) -> (obs, info)``, ``step(actions) -> (obs, reward, terminated,
    truncated, info)``, ``num_envs``, ``profile``, ``max_steps``, ``rng``; ``info`` as the env's.

    Parameters
    ----------
    n_envs : int
    profile : DeviceProfile, str, Path or None
    seed : int
        Seeds the one random generator of start poses.
    max_steps, reward_scale, reward_k_mm
        Moves before truncation; Eq. 9's ``Z`` and ``k`` (mm).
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
    ):
        check_env_options(max_steps, reward_scale, reward_k_mm, 0.0)
        self.num_envs = check_n_envs(n_envs)
        self.profile = resolve_profile(profile)
        self.max_steps = int(max_steps)
        self.rng = np.random.default_rng(seed)
        self._batch = EpisodeBatchXY(self.num_envs, self.profile, reward_k_mm, reward_scale)

    def start_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the episodes' start poses: offsets (n, 2) mm and tilts (n, 2)."""
        return self._batch.offset_mm.copy(), self._batch.tilt.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start every episode; returns ``(obs (n, 16) float32, {})``.

        ``seed`` re-seeds the generator; ``options={"offset_mm": (n, 2), "tilt": (n, 2)}`` starts
        episode i from the pose (offset_mm[i], tilt[i]); without options the poses are drawn.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        options = dict(options or {})
        unknown = set(options) - {"offset_mm", "tilt"}
        if unknown:
            raise InputError(f"options: unknown key(s) {sorted(unknown)}; expected 'offset_mm', 'tilt'")
        offset, tilt = self._batch.draw_poses(self.rng, self.num_envs)
        offset, tilt = pose_arrays(options.get("offset_mm", offset), options.get("tilt", tilt), self.num_envs)
        self._batch.start(slice(None), offset, tilt)
        return self._batch.observation(), {}

    def step(self, actions):
        """One move per episode: actions (n,) int → (obs, reward, terminated, truncated, info)."""
        actions = np.asarray(actions).reshape(-1)
        if actions.shape != (self.num_envs,):
            raise InputError(f"actions: expected {self.num_envs}, got {actions.size}")
        move = self._batch.advance(actions)
        terminated = move.terminated
        truncated = ~terminated & (self._batch.steps >= self.max_steps)
        states = move.states
        final_obs = self._batch.observation(states)
        info = {
            "final_obs": final_obs,
            "d_b_mm": states.d_b_mm,
            "contact_d_b_mm": states.contact_d_b_mm,
            "correction_mm": states.correction_mm,
            "offset_norm_mm": states.offset_norm_mm,
            "z_mm": states.z_mm,
            "stage": states.stage,
            "event": move.event,
            "seated": move.event == SEAT_REACHED,
            "episode_steps": self._batch.steps.copy(),
        }
        done = terminated | truncated
        if done.any():
            index = np.flatnonzero(done)
            self._batch.start(index, *self._batch.draw_poses(self.rng, index.size))
            obs = self._batch.observation()
        else:
            obs = final_obs
        return obs, move.reward, terminated, truncated, info
