"""The two-axis assembly environment of the vector contact model: one step rule, a Gymnasium env, its VectorEnv twin.

``oring/AssemblyXY-v0`` (SPEC §5): the inner part is corrected along the assembly frame's x and y
while it is pressed in, and judged by the vector model (:mod:`planner.contact`). The state of an
episode is kept as integers where the actuator is exact — ``lateral_index`` (2,) (net x, y moves
made) and ``depth_index`` (axial moves made) — so a path searched by :mod:`planner.oracle_xy` and
run here gives the very same floats::

    Δ   = lateral_index · lateral_step_mm                      (mm, (2,), the correction so far)
    z   = min(depth_index · axial_step_mm, insertion_mm)       (mm)
    e_k = |o + z_k·τ + Δ|,  d_b = max_k e_k                    (mm, planner.contact)

Stages, Eq. 9's reward and its ``k`` are the paper env's own (:func:`planner.env.stage_code`,
:func:`planner.env.eq9_outcome`, :func:`planner.env.default_reward_k_mm`). ``planner.env`` registers
``"oring/AssemblyXY-v0"`` with this module's :class:`AssemblyXYEnv` as its entry point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from metrology.files import InputError
from metrology.profile import DeviceProfile
from planner.contact import centre_plane_mm, contact_deviations_mm, contact_span_mm, max_feasible_tilt_deg
from planner.env import (DEFAULT_MAX_STEPS, EVENTS, SEAT_REACHED, STAGES, _check_options, _resolve_profile,
                         approach_moves_left, default_reward_k_mm, depth_mm, eq9_outcome, set_up_vector_env,
                         stage_code)
from planner.frame import ObservationFrame

ENV_ID_XY = "oring/AssemblyXY-v0"

#: The 17 moves, as (x steps, y steps, axial steps): every lateral move in {−1, 0, 1}², with or
#: without one axial step, but not the null move. An action is an index into this tuple.
XY_ACTIONS: tuple[tuple[int, int, int], ...] = tuple(
    (dx, dy, dz) for dz in (1, 0) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy, dz) != (0, 0, 0))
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
    "offset_x/capture_range", "offset_y/capture_range", "z/insertion",
    "half_tilt_x/d_bmax", "half_tilt_y/d_bmax", "d_b/d_bmax",
    "centre_x/capture_range", "centre_y/capture_range",
    "clip(centre_x/lateral_step, ±4)/4", "clip(centre_y/lateral_step, ±4)/4",
    "approach_moves_left/n_approach_moves", "clip(max(|centre_x|, |centre_y|)/lateral_step - approach_moves_left, ±4)/4",
    "clip((limit - |half_tilt|)/lateral_step, ±4)/4", "clip(centre·ĥ/lateral_step, ±4)/4",
    "clip(|centre×ĥ|/lateral_step, 0, 8)/8", "clip((limit - d_b)/lateral_step, ±4)/4")
#: Clip of the fine entries, in lateral steps.
FINE_RANGE_STEPS = 4.0
# Wide enough for every state of a feasible start (|o + Δ| ends at most a diagonal step past the
# capture range); observations are clipped into them, which touches only terminal or absurd states.
XY_OBSERVATION_LOW = np.array([-2, -2, 0, -2, -2, 0, -2, -2, -1, -1, 0, -1, -1, -1, 0, -1], dtype=np.float32)
XY_OBSERVATION_HIGH = np.array([2, 2, 1, 2, 2, 4, 2, 2, 1, 1, 1, 1, 1, 1, 1, 1], dtype=np.float32)
#: The layout's square symmetry (:mod:`planner.frame`): its (x, y) entries — offset, half tilt,
#: centre, fine centre — and the frame brought into one octant by the half tilt (by the centre
#: when the tilt is zero). A policy trained in this frame records its name.
XY_FRAME = ObservationFrame(name="d4:half_tilt,centre", vector_pairs=((0, 1), (3, 4), (6, 7), (8, 9)),
                            key_pairs=((3, 4), (6, 7)), action_lateral=tuple(m[:2] for m in XY_ACTIONS),
                            action_axial=tuple(m[2] for m in XY_ACTIONS))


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
        Index into :data:`planner.env.STAGES`.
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
    return StatesXY(correction_mm=correction, offset_norm_mm=np.hypot(mating[:, 0], mating[:, 1]),
                    contact_d_b_mm=contact, d_b_mm=contact.max(axis=1), z_mm=z, stage=stage_code(z, profile))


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
        Index into :data:`planner.env.EVENTS`.
    """

    lateral_index: np.ndarray
    depth_index: np.ndarray
    states: StatesXY
    reward: np.ndarray
    terminated: np.ndarray
    event: np.ndarray


def step_rule_xy(offset_mm, tilt, lateral_index, depth_index, actions, profile: DeviceProfile, *,
                 reward_k_mm: float | None = None, reward_scale: float = 1.0) -> TransitionXY:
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
        Eq. 9's ``k``; default :func:`planner.env.default_reward_k_mm`.
    reward_scale : float
        Eq. 9's ``Z``.

    Returns
    -------
    TransitionXY
        Rewards as :func:`planner.env.eq9_outcome` with ``|o + Δ|`` against the capture range and
        the vector ``d_b``.
    """
    actions = np.asarray(actions, dtype=np.int64)
    if actions.size and (actions.min() < 0 or actions.max() >= len(XY_ACTIONS)):
        raise InputError(f"actions: each must be an index 0..{len(XY_ACTIONS) - 1}, got {actions.min()}..{actions.max()}")
    k_mm = default_reward_k_mm(profile) if reward_k_mm is None else reward_k_mm
    new_lateral = np.asarray(lateral_index, dtype=np.int64) + _ACTION_LATERAL[actions]
    new_depth = np.asarray(depth_index, dtype=np.int64) + _ACTION_AXIAL[actions]
    states = states_xy(offset_mm, tilt, new_lateral, new_depth, profile)
    reward, terminated, event = eq9_outcome(states.offset_norm_mm, states.d_b_mm, states.stage, profile,
                                            k_mm, reward_scale, damage_limit_mm(profile))
    return TransitionXY(lateral_index=new_lateral, depth_index=new_depth, states=states, reward=reward,
                        terminated=terminated, event=event)


def observation_xy(offset_mm, tilt, lateral_index, depth_index, profile: DeviceProfile,
                   states: StatesXY | None = None) -> np.ndarray:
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


def _limit_features(half_tilt: np.ndarray, centre: np.ndarray, d_b_mm: np.ndarray, profile: DeviceProfile) -> np.ndarray:
    """The layout's last four entries, (n, 4): the floor's and the deviation's margins to the damage
    limit, and the centre along and across the half tilt's direction ``ĥ`` — all in actuator steps."""
    step, limit = profile.lateral_step_mm, damage_limit_mm(profile)
    length = np.hypot(half_tilt[:, 0], half_tilt[:, 1])
    centre_length = np.hypot(centre[:, 0], centre[:, 1])
    # ĥ; for a zero tilt the centre's own direction (then "along" is |c| and "across" 0), so that
    # every entry is a function of the state alone, the same in every frame of the square symmetry.
    direction = np.where((length > 0)[:, None], half_tilt / np.maximum(length, 1e-300)[:, None],
                         centre / np.maximum(centre_length, 1e-300)[:, None])
    along = centre[:, 0] * direction[:, 0] + centre[:, 1] * direction[:, 1]
    across = np.abs(centre[:, 0] * direction[:, 1] - centre[:, 1] * direction[:, 0])
    fine = FINE_RANGE_STEPS  # clipped by the layout's bounds, as in observation_xy
    return np.column_stack([(limit - length) / step / fine, along / step / fine, across / step / (2 * fine),
                            (limit - d_b_mm) / step / fine])


def _pose_arrays(offset_mm, tilt, n: int) -> tuple[np.ndarray, np.ndarray]:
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


def feasible_poses_xy(rng: np.random.Generator, m: int, profile: DeviceProfile,
                      max_tilt_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """m start poses over the vector model's feasible set, the XY env's random starts.

    ``|o| ~ U[0, capture_range]``, ``θ ~ U[0, θ_max]`` (default
    :func:`planner.contact.max_feasible_tilt_deg`), the offset's and the tilt's directions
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


class _EpisodeBatchXY:
    """State arrays of n XY episodes and their observation; shared by both env classes."""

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
        move = step_rule_xy(self.offset_mm, self.tilt, self.lateral_index, self.depth_index, actions, self.profile,
                            reward_k_mm=self.reward_k_mm, reward_scale=self.reward_scale)
        self.lateral_index = move.lateral_index
        self.depth_index = move.depth_index
        self.steps = self.steps + 1
        return move

    def observation(self, states: StatesXY | None = None) -> np.ndarray:
        """The episodes' observations (``states``: their :meth:`states`, when the caller has them)."""
        return observation_xy(self.offset_mm, self.tilt, self.lateral_index, self.depth_index, self.profile, states)

    def states(self) -> StatesXY:
        return states_xy(self.offset_mm, self.tilt, self.lateral_index, self.depth_index, self.profile)


class AssemblyXYEnv(gymnasium.Env):
    """Pressing the inner cylinder in with corrections along two lateral axes, judged at the O-rings' planes.

    ## Description
    The inner part starts at the scan's pose — offset ``o`` (2,) mm in the mating plane and tilt
    ``τ`` (2,) (``|τ| = sin θ``), both in the assembly frame — and is pressed in over
    ``insertion_mm``. The agent moves it by one actuator step along x and/or y while it inserts.
    From ``z_contact = contact_start · insertion_mm`` on the O-rings are engaged and each contact
    plane k of the profile's ``contact_planes_mm`` sits at ``e_k = |o + z_k·τ + Δ|`` from the
    bore's axis (:mod:`planner.contact`); ``d_b = max_k e_k`` above the safe limit damages them. The
    tilt cannot be corrected, but centring the part between its contact planes holds ``d_b`` at
    ``span·sin θ / 2`` (``d·sin θ / 2`` by default), half the paper model's floor.

    ## Action Space
    ``Discrete(17)``, indices into :data:`XY_ACTIONS` = (x steps, y steps, axial steps):
    indices 0–8 are ``(dx, dy, +1)`` for dx, dy ∈ {−1, 0, 1} (index 4 = (0, 0, +1), the plain axial
    move, :data:`XY_AXIAL_ACTION`), 9–16 the lateral-only moves ``(dx, dy, 0)`` without (0, 0, 0).
    A lateral step is ``lateral_step_mm`` (0.01 mm) per axis, an axial step ``axial_step_mm``
    (1 mm), the depth clipped at ``insertion_mm``.

    ## Observation Space
    ``Box(16,) float32``, entries :data:`XY_OBSERVATION_LAYOUT`, clipped to
    [XY_OBSERVATION_LOW, XY_OBSERVATION_HIGH]:

    | index | entry | meaning |
    |---|---|---|
    | 0, 1 | offset/capture_range | ``o + Δ`` (mm) in the mating plane, x and y |
    | 2 | z/insertion | depth (1 = seated) |
    | 3, 4 | half_tilt/d_bmax | ``span/2 · τ`` (mm), x and y |
    | 5 | d_b/d_bmax | the vector model's deviation |
    | 6, 7 | centre/capture_range | ``c = o + z̄·τ + Δ`` (mm), z̄ midway between the contact planes |
    | 8, 9 | clip(centre/lateral_step, ±4)/4 | ``c`` in actuator steps, fine near zero |
    | 10 | approach_moves_left/n_approach_moves | free corrections left before contact |
    | 11 | slack | ``max(|c_x|, |c_y|)/lateral_step − approach moves left``, clipped ±4, /4 |
    | 12 | floor margin | ``(L − |h|)/lateral_step``, clipped ±4, /4; ``L`` the damage limit, ``h = span/2·τ`` |
    | 13 | centre along ĥ | ``c·ĥ/lateral_step``, clipped ±4, /4 |
    | 14 | centre across ĥ | ``|c × ĥ|/lateral_step``, clipped to [0, 8], /8 |
    | 15 | deviation margin | ``(L − d_b)/lateral_step``, clipped ±4, /4 |

    ## Rewards (Eq. 9, ``Z = reward_scale``, from the state a move leads to)
    - ``|o + Δ| > capture_range_mm``: −Z, terminated (out of range);
    - else engaged and ``d_b`` above :func:`damage_limit_mm` (``d_bmax_mm``, or less where the
      ``max_p_damage`` stress comes first: 0.0807 mm by default): −Z, terminated (damage);
    - else seated: +Z, terminated;
    - else engaged: ``−(d_b / k)·Z``, ``k = reward_k_mm`` (default ``d_bmax_mm · n_contact_moves``);
    - else (approach): 0.

    ## Starting State
    ``Δ = 0``, ``z = 0``; ``|o| ~ U[0, capture_range_mm]``, ``θ ~ U[0, θ_max]`` with θ_max the
    vector model's feasible limit (:func:`planner.contact.max_feasible_tilt_deg`: ``span·sin θ/2``
    plus half a diagonal step within ``d_bmax`` and the ``max_p_damage`` stress; 0.2109° by
    default), the directions of ``o`` and ``τ`` independent and uniform, seeded by
    ``reset(seed=...)``; ``reset(options={"offset_mm": [x, y], "tilt": [x, y]})`` starts from a
    given pose (a key left out is drawn).

    ## Episode End
    Terminated on out of range, damage or seated; truncated after ``max_steps`` moves (default 200;
    seating takes ``insertion/axial_step`` = 40 axial moves by default).

    ## Info
    ``d_b_mm``, ``contact_d_b_mm`` (one per plane), ``correction_mm`` [x, y], ``offset_norm_mm``
    (``|o + Δ|``), ``z_mm``, ``stage`` (name), ``event`` (one of :data:`planner.env.EVENTS`),
    ``offset_mm`` and ``tilt`` (the start pose).

    ## Arguments
    ``profile`` (DeviceProfile, TOML path or None for the shipped one), ``max_steps``,
    ``reward_scale``, ``reward_k_mm``.
    """

    metadata = {"render_modes": []}

    def __init__(self, profile: DeviceProfile | str | Path | None = None, *, max_steps: int = DEFAULT_MAX_STEPS,
                 reward_scale: float = 1.0, reward_k_mm: float | None = None, render_mode: str | None = None):
        _check_options(max_steps, reward_scale, reward_k_mm, 0.0)
        self.profile = _resolve_profile(profile)
        self.max_steps = int(max_steps)
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(len(XY_ACTIONS))
        self.observation_space = spaces.Box(XY_OBSERVATION_LOW, XY_OBSERVATION_HIGH, dtype=np.float32)
        self._batch = _EpisodeBatchXY(1, self.profile, reward_k_mm, reward_scale)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"offset_mm", "tilt"}
        if unknown:
            raise InputError(f"options: unknown key(s) {sorted(unknown)}; expected 'offset_mm', 'tilt'")
        offset, tilt = self._batch.draw_poses(self.np_random, 1)
        offset, tilt = _pose_arrays(options.get("offset_mm", offset), options.get("tilt", tilt), 1)
        self._batch.start(slice(None), offset, tilt)
        return self._batch.observation()[0], self._info(None)

    def step(self, action):
        move = self._batch.advance(np.array([int(action)]))
        terminated = bool(move.terminated[0])
        truncated = (not terminated) and int(self._batch.steps[0]) >= self.max_steps
        return self._batch.observation()[0], float(move.reward[0]), terminated, truncated, self._info(move)

    def _info(self, move: TransitionXY | None) -> dict[str, Any]:
        batch = self._batch
        states = batch.states()
        return {"d_b_mm": float(states.d_b_mm[0]), "contact_d_b_mm": states.contact_d_b_mm[0].tolist(),
                "correction_mm": states.correction_mm[0].tolist(), "offset_norm_mm": float(states.offset_norm_mm[0]),
                "z_mm": float(states.z_mm[0]), "stage": STAGES[int(states.stage[0])],
                "event": EVENTS[0 if move is None else int(move.event[0])],
                "offset_mm": batch.offset_mm[0].tolist(), "tilt": batch.tilt[0].tolist()}


class VecAssemblyXYEnv(VectorEnv):
    """n XY episodes stepped at once in numpy, with the step rule of :class:`AssemblyXYEnv`.

    A Gymnasium ``VectorEnv`` computed as one batch, like :class:`planner.env.VecAssemblyEnv`:
    same-step autoreset (``metadata["autoreset_mode"]``), ``info["final_obs"]`` (n, 16) holds what
    every move led to, and the (n,) arrays ``d_b_mm``, ``offset_norm_mm``, ``z_mm``, ``stage``,
    ``event``, ``seated``, ``episode_steps`` plus ``contact_d_b_mm`` (n, m) and ``correction_mm``
    (n, 2) describe the move before any reset.

    Parameters
    ----------
    n_envs : int
    profile : DeviceProfile, str, Path or None
    seed : int
        Seeds the one random generator of start poses.
    max_steps, reward_scale, reward_k_mm
        As for :class:`AssemblyXYEnv`.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, n_envs: int, profile: DeviceProfile | str | Path | None = None, seed: int = 0, *,
                 max_steps: int = DEFAULT_MAX_STEPS, reward_scale: float = 1.0, reward_k_mm: float | None = None):
        _check_options(max_steps, reward_scale, reward_k_mm, 0.0)
        set_up_vector_env(self, n_envs, profile, max_steps, len(XY_ACTIONS), XY_OBSERVATION_LOW,
                          XY_OBSERVATION_HIGH, seed)
        self._batch = _EpisodeBatchXY(self.num_envs, self.profile, reward_k_mm, reward_scale)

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
        offset, tilt = _pose_arrays(options.get("offset_mm", offset), options.get("tilt", tilt), self.num_envs)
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
        info = {"final_obs": final_obs, "d_b_mm": states.d_b_mm, "contact_d_b_mm": states.contact_d_b_mm,
                "correction_mm": states.correction_mm, "offset_norm_mm": states.offset_norm_mm, "z_mm": states.z_mm,
                "stage": states.stage, "event": move.event, "seated": move.event == SEAT_REACHED,
                "episode_steps": self._batch.steps.copy()}
        done = terminated | truncated
        if done.any():
            index = np.flatnonzero(done)
            self._batch.start(index, *self._batch.draw_poses(self.rng, index.size))
            obs = self._batch.observation()
        else:
            obs = final_obs
        return obs, move.reward, terminated, truncated, info
