"""The learned planner: weights on disk, batched rollouts, candidate selection and ``plan``.

Weights file (``torch.save`` of plain data, loadable with ``torch.load(weights_only=True)``)::

    {"state_dict": {name: tensor},
     "metadata": {"format": "oring.policy/1", "algorithm", "dueling", "hidden_sizes",
                  "observation_layout", "actions", "profile", "train_config", "seed",
                  "env_steps", "sha256"}}

``sha256`` is the digest of the state dict's content (names, dtypes, shapes and bytes, in name
order), so a file whose tensors were altered is caught even when it still unpickles.

Planning follows the paper (§5.1): the trained agent's output is not one fixed path, so we roll
out the greedy path and a batch of seeded candidates around it (Boltzmann over near-tied Q values, ε-greedy), drop every path that leaves the
capture range, exceeds ``d_bmax`` or does not seat, keep the safest (lowest P(damage) over strength
and measurement uncertainty, then lowest peak engaged ``d_b``, then fewest moves), and let
:func:`planner.check.check_path` — not the policy — have the last word.

torch is imported inside functions: the CLI imports this module lazily, but keep it cheap anyway.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from metrology.files import InputError, read_input

__all__ = [
    "POLICY_FORMAT",
    "DEFAULT_WEIGHTS",
    "Policy",
    "RolloutBatch",
    "PlanResult",
    "save_policy",
    "load_policy",
    "policy_from_training",
    "greedy_rollout",
    "rollout_batch",
    "plan",
]

POLICY_FORMAT = "oring.policy/1"
#: Shipped weights, inside the package (``planner/weights/``).
DEFAULT_WEIGHTS = "ddqn_default.pt"
#: Profile keys that change the environment the policy was trained in (dynamics, reward, start
#: distribution). The radii, the damage-model numbers and the verdict's ``max_p_damage`` do not:
#: a policy stays valid for them (``max_p_damage`` only narrows the start distribution, inside the
#: one a policy trained at the paper's rule has seen).
ENV_PROFILE_KEYS = ("lever_mm", "insertion_mm", "contact_start", "capture_range_mm", "d_bmax_mm",
                    "lateral_step_mm", "axial_step_mm")


# --------------------------------------------------------------------------------------------
# Policy object and weights I/O
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Policy:
    """A trained Q-network with the metadata it was saved with.

    Attributes
    ----------
    net : torch.nn.Module
        Q-network on the CPU, eval mode: ``(b, obs_dim) float32 -> (b, n_actions)``.
    metadata : dict
        The weights file's metadata (see module docstring).
    name : str
        File name it was loaded from (or "<in memory>").
    sha256 : str
        Content digest of the state dict.
    """

    net: Any
    metadata: dict
    name: str
    sha256: str

    @property
    def algorithm(self) -> str:
        """``"ddqn"`` or ``"dqn"`` (with ``dueling`` in the metadata)."""
        return str(self.metadata["algorithm"])

    def plan_actions(self, d_a_mm: float, theta_deg: float, profile) -> tuple[int, ...]:
        """The :class:`planner.baselines.Planner` interface: actions of :func:`plan`'s path."""
        return plan(d_a_mm, theta_deg, profile=profile, policy=self).path.actions


def _state_dict_sha256(state_dict: dict) -> str:
    """Digest of names, dtypes, shapes and raw bytes, in name order (same weights → same hex)."""
    digest = hashlib.sha256()
    for name in sorted(state_dict):
        tensor = state_dict[name].detach().cpu().contiguous()
        digest.update(name.encode())
        digest.update(str(tensor.dtype).encode())
        digest.update(str(tuple(tensor.shape)).encode())
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()


def _env_layout() -> tuple[list[str], list[list[int]]]:
    from planner import env as env_mod

    return ([str(x) for x in env_mod.OBSERVATION_LAYOUT],
            [[int(v) for v in action] for action in env_mod.ACTIONS])


def save_policy(result, path, *, profile) -> str:
    """Write a trained net's weights file (atomically) and return its content sha256.

    Parameters
    ----------
    result : TrainResult
        From :func:`planner.dqn.train`: its online net, config and env steps are saved.
    path : path-like
        Output ``.pt`` file.
    profile : DeviceProfile
        Profile the net was trained for.
    """
    import io

    import torch

    from metrology.io import atomic_write_bytes

    state_dict = {k: v.detach().cpu().clone() for k, v in result.online.state_dict().items()}
    metadata = _metadata(state_dict, result, profile)
    buffer = io.BytesIO()
    torch.save({"state_dict": state_dict, "metadata": metadata}, buffer)
    atomic_write_bytes(Path(path), buffer.getvalue())
    return metadata["sha256"]


def _metadata(state_dict: dict, result, profile) -> dict:
    """The weights file's metadata (plain str/int/float/bool/list/dict only)."""
    train_config = result.config
    layout, actions = _env_layout()
    return {
        "format": POLICY_FORMAT,
        "algorithm": train_config.algo,
        "dueling": bool(train_config.dueling),
        "hidden_sizes": [int(h) for h in train_config.hidden_sizes],
        "observation_layout": layout,
        "actions": actions,
        "profile": {k: v if isinstance(v, str) else float(v) for k, v in profile.to_dict().items()},
        "train_config": train_config.to_dict(),
        "seed": int(train_config.seed),
        "env_steps": int(result.env_steps),
        "sha256": _state_dict_sha256(state_dict),
    }


def _default_weights_path() -> Path:
    return Path(str(resources.files("planner") / "weights" / DEFAULT_WEIGHTS))


def _profile_mismatch(name: str, trained: dict, profile) -> None:
    """Raise the one-line retrain message when the env-relevant profile keys differ."""
    in_use = profile.to_dict()
    differing = [k for k in ENV_PROFILE_KEYS
                 if not np.isclose(float(trained.get(k, np.nan)), float(in_use[k]), rtol=1e-9, atol=1e-12)]
    if differing:
        was = ", ".join(f"{k}={trained.get(k)!r}" for k in differing)
        now = ", ".join(f"{k}={in_use[k]!r}" for k in differing)
        raise InputError(f"policy {name} was trained for profile {was} ≠ {now}: "
                         f"retrain with `oring train --profile …`")


def load_policy(path=None, *, profile=None) -> Policy:
    """Load a weights file, on the CPU, with ``weights_only=True``.

    Parameters
    ----------
    path : path-like or None
        Weights file; None = the shipped ``planner/weights/ddqn_default.pt``.
    profile : DeviceProfile or None
        When given, the policy must have been trained for it (environment keys).

    Raises
    ------
    InputError
        Missing, unreadable, corrupted or wrong-format file (the message starts with its name);
        observation/action layout different from :mod:`planner.env`'s; profile mismatch.
    """
    import torch

    from planner.dqn import build_q_network

    file_path = _default_weights_path() if path is None else Path(path)
    name = str(path) if path is not None else f"planner/weights/{DEFAULT_WEIGHTS}"
    raw = read_input(file_path, "policy file") if path is not None else file_path.read_bytes()
    try:
        blob = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types (UnpicklingError, RuntimeError, EOFError...)
        raise InputError(f"{name}: not a readable policy file ({type(err).__name__}); "
                         f"corrupted or not written by `oring train`") from err
    if not isinstance(blob, dict) or not isinstance(blob.get("metadata"), dict) \
            or not isinstance(blob.get("state_dict"), dict):
        raise InputError(f"{name}: not an {POLICY_FORMAT} weights file (no state_dict/metadata)")
    metadata, state_dict = blob["metadata"], blob["state_dict"]
    if metadata.get("format") != POLICY_FORMAT:
        raise InputError(f"{name}: format {metadata.get('format')!r} is not {POLICY_FORMAT!r}")
    required = ("algorithm", "dueling", "hidden_sizes", "observation_layout", "actions", "profile", "sha256")
    missing = [k for k in required if k not in metadata]
    if missing:
        raise InputError(f"{name}: metadata lacks {', '.join(missing)}")
    if not all(isinstance(v, torch.Tensor) for v in state_dict.values()):
        raise InputError(f"{name}: state_dict holds non-tensor entries")
    sha = _state_dict_sha256(state_dict)
    if sha != metadata["sha256"]:
        raise InputError(f"{name}: weights content sha256 {sha[:12]}… does not match the recorded "
                         f"{str(metadata['sha256'])[:12]}…: the file is corrupted")
    layout, actions = _env_layout()
    if list(metadata["observation_layout"]) != layout or \
            [list(a) for a in metadata["actions"]] != actions:
        raise InputError(f"{name}: trained for observation layout {metadata['observation_layout']} and "
                         f"actions {metadata['actions']}, but the environment has {layout} and {actions}: "
                         f"retrain with `oring train`")
    if profile is not None:
        _profile_mismatch(name, metadata["profile"], profile)
    net = build_q_network(len(layout), len(actions), tuple(metadata["hidden_sizes"]),
                          bool(metadata["dueling"]))
    try:
        net.load_state_dict(state_dict)
    except RuntimeError as err:
        raise InputError(f"{name}: state_dict does not fit the network its metadata describes") from err
    net.eval()
    return Policy(net=net, metadata=metadata, name=Path(name).name, sha256=sha)


def policy_from_training(result, profile) -> Policy:
    """Wrap a :class:`planner.dqn.TrainResult` as an in-memory :class:`Policy` (no file)."""
    state_dict = {k: v.detach().cpu() for k, v in result.online.state_dict().items()}
    metadata = _metadata(state_dict, result, profile)
    return Policy(net=result.online, metadata=metadata, name="<in memory>", sha256=metadata["sha256"])


# --------------------------------------------------------------------------------------------
# Batched rollouts on the vectorised environment (the env's one step rule)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RolloutBatch:
    """Outcome of rolling a policy out from n poses at once.

    Attributes
    ----------
    actions : (n, max_moves) int
        Action indices into ``env.ACTIONS``, padded with -1 after each episode's end.
    n_moves : (n,) int
        Moves until the episode ended (or the step limit).
    safe : (n,) bool
        Ended seated without leaving the range or exceeding ``d_bmax`` (the environment's verdict).
    peak_contact_d_b_mm : (n,) float, mm
        Largest ``d_b`` over the engaged states of the path (NaN if never engaged).
    """

    actions: np.ndarray
    n_moves: np.ndarray
    safe: np.ndarray
    peak_contact_d_b_mm: np.ndarray

    def action_sequence(self, i: int) -> tuple[int, ...]:
        """The i-th rollout's actions, unpadded."""
        return tuple(int(a) for a in self.actions[i, : self.n_moves[i]])


def rollout_batch(net, profile, d_a_mm, theta_deg, *, epsilon=0.0, temperature=0.0, seed: int | None = None,
                  device: str = "cpu", env_options: dict | None = None) -> RolloutBatch:
    """Roll the Q-network's (ε-)greedy policy out from many poses at once, without gradients.

    Parameters
    ----------
    net : QNetwork
    profile : DeviceProfile
    d_a_mm : (n,) float, mm
        Start offsets.
    theta_deg : (n,) float, deg
        Start tilts.
    epsilon : float or (n,) float
        Probability of a uniformly random action at each move (0 = greedy), per rollout.
    temperature : float or (n,) float
        Boltzmann temperature, in Q (return) units, per rollout: where > 0 the action is drawn
        with probability ∝ exp((Q − max Q)/temperature), so near-tied moves (the net's
        "correct now or next move" choices, Q gaps ~1e-3) are tried while clearly bad ones
        (gaps ~0.1 and more: leaving the range, damage) are not. 0 = greedy (then ε applies).
    seed : int or None
        Seed of the ε / Boltzmann draws (required when either is > 0, so candidates are reproducible).
    device : str
        torch device of ``net``.
    env_options : dict or None
        Extra keyword arguments for :class:`planner.env.VecAssemblyEnv` (e.g. noise).
    """
    import torch

    from planner import env as env_mod

    d_a = np.atleast_1d(np.asarray(d_a_mm, dtype=float))
    theta = np.atleast_1d(np.asarray(theta_deg, dtype=float))
    n = d_a.shape[0]
    epsilon = np.broadcast_to(np.asarray(epsilon, dtype=float), (n,))
    temperature = np.broadcast_to(np.asarray(temperature, dtype=float), (n,))
    boltzmann = temperature > 0
    sampled = bool(np.any(epsilon > 0) or np.any(boltzmann))
    if sampled and seed is None:
        raise InputError("seed: required for sampled candidates (reproducibility)")
    rng = np.random.default_rng(seed)
    vec_env = env_mod.VecAssemblyEnv(n_envs=n, profile=profile, seed=0 if seed is None else seed,
                                     **(env_options or {}))
    reset_out = vec_env.reset_to(d_a, theta)
    obs = np.asarray(reset_out[0] if isinstance(reset_out, tuple) else reset_out, dtype=np.float32)
    max_moves = int(getattr(vec_env, "max_steps", 200))
    actions = np.full((n, max_moves), -1, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    n_moves = np.zeros(n, dtype=np.int64)
    safe = np.zeros(n, dtype=bool)
    peak = np.full(n, np.nan)
    n_actions = len(env_mod.ACTIONS)
    for move in range(max_moves):
        with torch.no_grad():
            q_values = net(torch.as_tensor(obs, device=device)).cpu().numpy().astype(np.float64)
        chosen = q_values.argmax(axis=1)
        if sampled:
            # Draw every random number every move, so a rollout's draws don't depend on the others'.
            explore = rng.random(n) < epsilon
            uniform_action = rng.integers(0, n_actions, size=n)
            chosen = np.where(explore, uniform_action, chosen)
            u = rng.random(n)
            if boltzmann.any():
                gaps = (q_values[boltzmann] - q_values[boltzmann].max(axis=1, keepdims=True))
                weights = np.exp(gaps / temperature[boltzmann, None])
                cumulative = np.cumsum(weights / weights.sum(axis=1, keepdims=True), axis=1)
                drawn = (u[boltzmann, None] > cumulative).sum(axis=1)
                chosen[boltzmann] = np.minimum(drawn, n_actions - 1)
        obs_out, reward, terminated, truncated, info = vec_env.step(chosen)
        obs = np.asarray(obs_out, dtype=np.float32)
        reward = np.asarray(reward)
        terminated, truncated = np.asarray(terminated, bool), np.asarray(truncated, bool)
        actions[active, move] = chosen[active]
        n_moves[active] += 1
        # info describes the move just made (before the env's auto-reset).
        engaged = (np.asarray(info["stage"]) >= env_mod.CONTACT) & active
        d_b = np.asarray(info["d_b_mm"], float)
        peak[engaged] = np.fmax(peak[engaged], d_b[engaged])
        ended = active & (terminated | truncated)
        safe[ended] = (terminated & np.asarray(info["seated"], bool))[ended]
        active &= ~ended
        if not active.any():
            break
    return RolloutBatch(actions=actions, n_moves=n_moves, safe=safe, peak_contact_d_b_mm=peak)


def greedy_rollout(net, profile, d_a_mm, theta_deg, *, device: str = "cpu",
                   env_options: dict | None = None) -> RolloutBatch:
    """Greedy rollouts from many poses (see :func:`rollout_batch`)."""
    return rollout_batch(net, profile, d_a_mm, theta_deg, epsilon=0.0, seed=0, device=device,
                         env_options=env_options)


# --------------------------------------------------------------------------------------------
# Planning one pose: candidates, selection, verification
# --------------------------------------------------------------------------------------------
#: Range of ε over the ε-greedy candidates (paper Eq. 10's behaviour policy): from close
#: neighbours of the greedy path to broader explorations of it.
CANDIDATE_EPSILON_RANGE = (0.02, 0.2)
#: Partial paths kept by plan()'s Q-guided beam search.
DEFAULT_BEAM_WIDTH = 16
#: The beam stops this many moves after its first seated path (longer paths are not wanted).
BEAM_EXTRA_MOVES = 2
#: Range (geometric) of Boltzmann temperatures, in return units, over the other candidates:
#: the Q gap of "one lateral step less at contact" is ~1e-3 Z, below what a small net resolves
#: reliably, so these candidates try the near-tied moves and the checker keeps the best.
CANDIDATE_TEMPERATURE_RANGE = (3e-4, 1e-2)


@dataclass(frozen=True)
class PlanResult:
    """The planner's answer for one pose.

    Attributes
    ----------
    path : PlannedPath
        The selected path (the safest verified candidate; the greedy one if none is safe).
    check : PathCheck
        :func:`planner.check.check_path`'s verdict on ``path`` — the one to trust.
    document : dict
        The ``oring.path/1`` document (with the direct-insertion comparison).
    safe : bool
        ``check.safe``: seated, every contact state at ``d_b ≤ d_bmax``, P(damage) ≤ max_p_damage.
    reason : str
        One sentence: why this path was chosen, or why none is safe.
    cause : str or None
        None when safe; else a :mod:`planner.check` cause (``SCAN_TOO_UNCERTAIN``, ``NO_SAFE_PATH_FOUND``).
    """

    path: Any
    check: Any
    document: dict
    safe: bool
    reason: str
    cause: str | None = None


def beam_candidates(net, profile, d_a_mm: float, theta_deg: float, width: int, *,
                    device: str = "cpu") -> tuple[tuple[int, ...], ...]:
    """Action sequences of the seated paths found by a beam search guided by the Q-network.

    The greedy rollout follows the network's top action; where the network's Q values of two
    moves differ by less than it resolves (the "correct now or at the next move" choices near
    zero offset), greedy can pick the worse one. The beam keeps the ``width`` partial paths of
    highest estimated return — reward so far plus ``Q(s, a)`` — so near-tied alternatives
    survive, while moves the network clearly rejects are never expanded. Partial paths that reach
    the same state keep the one with the lower peak engaged ``d_b``, then the higher estimate.
    Deterministic: no random draws.

    Parameters
    ----------
    net : QNetwork
    profile : DeviceProfile
    d_a_mm : float, mm
    theta_deg : float, deg
    width : int
        Partial paths kept after each move (≥ 1).
    device : str
        torch device of ``net``.

    Returns
    -------
    tuple of tuple of int
        The seated paths, in the order they were completed.
    """
    import torch

    from planner import env as env_mod

    n_actions = len(env_mod.ACTIONS)
    tilt = float(env_mod.tilt_term_mm(theta_deg, profile))
    lateral = np.zeros(1, dtype=np.int64)
    depth = np.zeros(1, dtype=np.int64)
    cumulative = np.zeros(1)
    peak = np.full(1, -np.inf)
    histories: list[tuple[int, ...]] = [()]
    seated: list[tuple[int, ...]] = []
    for moves in range(env_mod.DEFAULT_MAX_STEPS):
        # Paths more than BEAM_EXTRA_MOVES longer than the first seated one are not wanted.
        if not histories or (seated and moves >= len(seated[0]) + BEAM_EXTRA_MOVES):
            break
        y = env_mod.lateral_mm(d_a_mm, lateral, 0.0, profile)
        obs = env_mod.observation_of(y, depth, np.full(len(y), tilt), profile)
        with torch.no_grad():
            q_values = net(torch.as_tensor(obs, device=device)).cpu().numpy().astype(np.float64)
        parent = np.repeat(np.arange(len(histories)), n_actions)
        action = np.tile(np.arange(n_actions), len(histories))
        move = env_mod.step_rule(np.full(len(parent), d_a_mm), np.full(len(parent), tilt), lateral[parent],
                                 depth[parent], np.zeros(len(parent)), action, profile)
        engaged = np.asarray(move.stage) >= env_mod.CONTACT
        child_peak = np.where(engaged, np.maximum(peak[parent], move.d_b_mm), peak[parent])
        estimate = cumulative[parent] + q_values[parent, action]
        event = np.asarray(move.event)
        for child in np.flatnonzero(event == env_mod.SEAT_REACHED):
            seated.append(histories[parent[child]] + (int(action[child]),))
        alive = np.flatnonzero(event == env_mod.NO_EVENT)
        # Best first: higher estimate, then lower peak; stable, so ties keep expansion order.
        alive = alive[np.lexsort((child_peak[alive], -estimate[alive]))]
        kept, seen = [], {}
        for child in alive:
            state = (int(move.lateral_index[child]), int(move.depth_index[child]))
            if state in seen:
                if child_peak[child] < child_peak[seen[state]]:
                    kept[kept.index(seen[state])] = child
                    seen[state] = child
                continue
            if len(kept) < width:
                seen[state] = child
                kept.append(child)
        kept = np.asarray(kept, dtype=np.int64)
        histories = [histories[parent[c]] + (int(action[c]),) for c in kept]
        lateral, depth = move.lateral_index[kept], move.depth_index[kept]
        cumulative = cumulative[parent[kept]] + np.asarray(move.reward)[kept]
        peak = child_peak[kept]
    return tuple(seated)


def straightened(actions, profile) -> tuple[int, ...]:
    """The same path with its approach stage made direct.

    Before the O-rings engage, moves cost nothing under Eq. 9, so a learned path may wander
    there (out and back). This keeps every move from the one that engages onward, and replaces
    the moves before it by the same net lateral correction and the same axial travel made
    directly: diagonal moves toward the target offset first, then lateral-only moves if the
    axial travel runs out, then axial moves. The contact stage — and so the peak ``d_b`` and the
    verdict — is unchanged; the path has no more moves and no more actuator travel than before,
    and its approach offsets lie between ``d_a`` and the offset at engagement (inside the range).

    Parameters
    ----------
    actions : sequence of int
        Indices into :data:`planner.env.ACTIONS`.
    profile : DeviceProfile

    Returns
    -------
    tuple of int
        The straightened actions (the input, when the path never engages).
    """
    from planner import env as env_mod

    moves = [env_mod.ACTIONS[a] for a in actions]
    n_approach = profile.n_axial_moves - profile.n_contact_moves
    axial = 0
    for engage, (_, axial_steps) in enumerate(moves):
        axial += axial_steps
        if axial >= n_approach:
            break
    else:
        return tuple(int(a) for a in actions)
    lateral = sum(lat for lat, _ in moves[:engage])
    axial_before = sum(ax for _, ax in moves[:engage])
    side = 1 if lateral > 0 else -1
    diagonal = min(abs(lateral), axial_before)
    index = {move: i for i, move in enumerate(env_mod.ACTIONS)}
    direct = ([index[(side, 1)]] * diagonal + [index[(side, 0)]] * (abs(lateral) - diagonal)
              + [index[(0, 1)]] * (axial_before - diagonal))
    return tuple(direct) + tuple(int(a) for a in actions[engage:])


def _candidate_paths(policy: Policy, start, profile, n_candidates: int, seed: int, beam_width: int):
    """Roll out the greedy path and ``n_candidates − 1`` sampled ones, then the beam's; yield (index, path).

    Candidate 0 is greedy; of the other sampled ones, the odd ones are Boltzmann samples
    (temperatures over :data:`CANDIDATE_TEMPERATURE_RANGE`), the even ones ε-greedy
    (:data:`CANDIDATE_EPSILON_RANGE`); indices from ``n_candidates`` on are the seated paths of
    :func:`beam_candidates` (none when ``beam_width`` is 0); then each of those
    :func:`straightened`. Duplicate action sequences are yielded once.
    """
    from planner.path import rollout

    index = np.arange(n_candidates)
    boltzmann = index % 2 == 1
    epsilon_greedy = (index % 2 == 0) & (index > 0)
    epsilon = np.zeros(n_candidates)
    temperature = np.zeros(n_candidates)
    if epsilon_greedy.any():
        epsilon[epsilon_greedy] = np.linspace(*CANDIDATE_EPSILON_RANGE, num=int(epsilon_greedy.sum()))
    if boltzmann.any():
        temperature[boltzmann] = np.geomspace(*CANDIDATE_TEMPERATURE_RANGE, num=int(boltzmann.sum()))
    batch = rollout_batch(policy.net, profile, np.full(n_candidates, start.d_a_mm),
                          np.full(n_candidates, start.theta_deg), epsilon=epsilon, temperature=temperature,
                          seed=seed)
    sequences = [batch.action_sequence(candidate) for candidate in range(n_candidates)]
    if beam_width > 0:
        sequences += beam_candidates(policy.net, profile, start.d_a_mm, start.theta_deg, beam_width)
    sequences += [straightened(actions, profile) for actions in sequences]
    seen: set[tuple[int, ...]] = set()
    for candidate, actions in enumerate(sequences):
        if actions in seen:
            continue
        seen.add(actions)
        yield candidate, rollout(actions, start, profile, planner=policy.name)


def plan(d_a_mm: float, theta_deg: float, direction_deg: float = 0.0, *, profile=None, policy=None,
         n_candidates: int = 32, beam_width: int = DEFAULT_BEAM_WIDTH, seed: int = 0,
         uncertainty=None, pose_inputs: dict | None = None) -> PlanResult:
    """Plan an O-ring-safe correction path for a measured pose (paper §5.1) and give the verdict (SPEC §4).

    Parameters
    ----------
    d_a_mm : float, mm
        Offset at the mating plane (Eq. 4), ≥ 0.
    theta_deg : float, deg
        Tilt between the axes, in [0, 90).
    direction_deg : float, deg
        Offset direction in the assembly frame (orients the machine moves).
    profile : DeviceProfile, optional
        Default: the shipped profile.
    policy : Policy, optional
        Default: the shipped weights (checked against ``profile``).
    n_candidates : int
        Paths rolled out: the greedy one and ``n_candidates − 1`` seeded samples around it
        (Boltzmann over near-tied Q values, and ε-greedy).
    beam_width : int
        Width of the Q-guided beam search whose seated paths join the candidates
        (:func:`beam_candidates`); 0 turns it off.
    seed : int
        Seed of the samples: the same pose and seed give the same path, byte for byte.
    uncertainty : PoseUncertainty, optional
        The pose's measurement covariance (:mod:`planner.verdict`); default none (exact pose).
    pose_inputs : dict, optional
        Extra provenance for path.json's ``pose`` (source file, sha256, the file's sigma, ...).

    Returns
    -------
    PlanResult
        Candidates that leave the range, exceed ``d_bmax`` in contact or do not seat are dropped;
        of the rest the lowest P(damage) (over strength and measurement uncertainty) wins, then
        the lowest peak engaged ``d_b``, the fewest moves, the fewest lateral moves, the lowest
        candidate index (the greedy path first). ``check_path`` verifies the winner; it is safe
        when its P(damage) ≤ ``max_p_damage``.

    Raises
    ------
    NoSafePathError
        The pose is outside the feasible set (offset beyond capture, tilt floor beyond d_bmax or
        beyond the ``max_p_damage`` stress).
    InputError
        Invalid pose values (named by field), or a policy trained for another profile.
    """
    from metrology.pose_file import check_pose_values
    from planner.baselines import DirectPlanner, plan_path
    from planner.check import check_path, require_feasible
    from planner.damage import DamageModel
    from planner.path import StartPose, path_document
    from planner.profile import load_profile
    from planner.verdict import MC_SAMPLES, MC_SEED, LOCAL_LAYOUT, PoseUncertainty

    profile = load_profile() if profile is None else profile
    pose = check_pose_values({"d_a_mm": d_a_mm, "theta_deg": theta_deg, "direction_deg": direction_deg})
    start = StartPose(**pose)
    if isinstance(n_candidates, bool) or not isinstance(n_candidates, (int, np.integer)) or n_candidates < 1:
        raise InputError(f"n_candidates: must be a positive integer, got {n_candidates!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed: must be a non-negative integer, got {seed!r}")
    if isinstance(beam_width, bool) or not isinstance(beam_width, (int, np.integer)) or beam_width < 0:
        raise InputError(f"beam_width: must be a non-negative integer, got {beam_width!r}")
    damage = DamageModel.from_profile(profile)
    require_feasible(start.d_a_mm, start.theta_deg, profile, damage)
    if policy is None:
        policy = load_policy(profile=profile)
    else:
        _profile_mismatch(policy.name, policy.metadata["profile"], profile)
    uncertainty = PoseUncertainty.none() if uncertainty is None else uncertainty
    draws = uncertainty.errors()

    from planner import env as env_mod

    best = None  # (key, index, path, check)
    greedy = None
    n_within = 0
    for index, path in _candidate_paths(policy, start, profile, int(n_candidates), int(seed), int(beam_width)):
        verdict = check_path(path, profile, damage=damage, uncertainty=uncertainty, draws=draws)
        if greedy is None:
            greedy = (index, path, verdict)
        if not verdict.within_d_bmax:
            continue
        n_within += 1
        # Least likely to damage first, then the lowest peak, the shortest, the least actuator travel.
        lateral_moves = sum(1 for action in path.actions if env_mod.ACTIONS[action][0] != 0)
        key = (verdict.p_damage, verdict.max_contact_d_b_mm, verdict.n_steps, lateral_moves, index)
        if best is None or key < best[0]:
            best = (key, index, path, verdict)
    sigma_d_b = uncertainty.sigma_d_b_mm(profile.lever_mm)
    if best is not None:
        _, index, path, verdict = best
        cause, reason = _verdict_reason(index, n_candidates, n_within, verdict, profile, sigma_d_b)
    else:
        from planner.check import NO_SAFE_PATH_FOUND

        index, path, verdict = greedy
        cause = NO_SAFE_PATH_FOUND
        reason = (f"none of the candidate paths stays within d_bmax {profile.d_bmax_mm:g} mm (greedy: "
                  + ("not seated" if not verdict.reached else
                     f"peak contact d_b {verdict.max_contact_d_b_mm:.4f} mm")
                  + ")")

    direct_check = check_path(plan_path(DirectPlanner(), start, profile), profile, damage=damage,
                              uncertainty=uncertainty, draws=draws)
    policy_info = {"name": policy.name, "algorithm": policy.algorithm,
                   "dueling": bool(policy.metadata["dueling"]), "sha256": policy.sha256,
                   "n_candidates": int(n_candidates), "beam_width": int(beam_width), "seed": int(seed),
                   "candidate": int(index)}
    recorded = {**(pose_inputs or {}), "d_a_mm": start.d_a_mm, "theta_deg": start.theta_deg,
                "direction_deg": start.direction_deg,
                "measurement_uncertainty": {
                    "source": uncertainty.source, "sigma_d_b_mm": sigma_d_b,
                    "layout": list(LOCAL_LAYOUT), "covariance": [list(row) for row in uncertainty.covariance],
                    "integral": "Monte Carlo" if not uncertainty.is_zero else "none (exact pose)",
                    "mc_samples": MC_SAMPLES if not uncertainty.is_zero else 0, "mc_seed": MC_SEED,
                    "p_damage_stderr": verdict.p_damage_stderr}}
    document = path_document(path, verdict, damage, policy_info, direct_check, profile, recorded)
    return PlanResult(path=path, check=verdict, document=document, safe=bool(verdict.safe), reason=reason,
                      cause=None if verdict.safe else cause)


def _verdict_reason(index: int, n_candidates: int, n_within: int, verdict, profile, sigma_d_b_mm: float):
    """``(cause or None, sentence)`` for the best candidate within ``d_bmax``."""
    from planner.check import NO_SAFE_PATH_FOUND, SCAN_TOO_UNCERTAIN

    p, p_limit = verdict.p_damage, profile.max_p_damage
    if verdict.safe:
        kind = "greedy" if index == 0 else ("sampled" if index < n_candidates else "beam or straightened")
        return None, (f"candidate {index} ({kind}), safest of {n_within} within d_bmax: P(damage) {100 * p:.2f}% "
                      f"≤ max_p_damage {100 * p_limit:g}%, peak contact d_b {verdict.max_contact_d_b_mm:.4f} mm "
                      f"≤ d_bmax {profile.d_bmax_mm:g} mm in {verdict.n_steps} moves")
    if verdict.p_damage_strength_only <= p_limit:
        return SCAN_TOO_UNCERTAIN, (
            f"σ(d_b) {sigma_d_b_mm:.3f} mm is too uncertain to call any path safe: rescan (the safest path "
            f"carries P(damage) {100 * p:.2f}% > max_p_damage {100 * p_limit:g}% over the measurement "
            f"uncertainty, {100 * verdict.p_damage_strength_only:.2f}% at the measured pose)")
    return NO_SAFE_PATH_FOUND, (
        f"no candidate path meets max_p_damage {100 * p_limit:g}%: the safest (peak contact d_b "
        f"{verdict.max_contact_d_b_mm:.4f} mm) carries P(damage) {100 * p:.2f}%")
