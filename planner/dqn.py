"""Deep Q-learning for the assembly planner: network, replay buffer, trainer.

CleanRL-style, readable top to bottom. One trainer serves both algorithms of the paper (§5.1):

* ``algo="dqn"``  — target ``r + γⁿ · max_a Q_target(s', a)``;
* ``algo="ddqn"`` — double DQN: the *online* net picks ``a* = argmax_a Q_online(s', a)``,
  the *target* net values it, ``r + γⁿ · Q_target(s', a*)`` (removes the max-operator's
  overestimation bias).

Either can use the dueling head (``dueling=True``): a shared MLP feeds a state-value head ``V(s)``
and an advantage head ``A(s, a)``, combined as ``Q = V + A − mean_a A`` (the mean makes the
split identifiable).

Returns are n-step (``n_step``): an assembly takes 40+ moves and the reward that matters (seated,
+Z) comes at the very end, so bootstrapping over several real rewards propagates it much faster
than one-step targets.

Training runs on :class:`planner.env.VecAssemblyEnv` (many poses stepped at once in numpy).
Everything random flows from ``TrainConfig.seed``: one :class:`numpy.random.Generator` (ε-greedy
draws and replay sampling), ``torch.manual_seed`` (weight initialisation) and the environment's
seed. On the CPU, with the same seed, two runs give the same weights bit for bit.

torch is imported inside functions (and :class:`QNetwork` is built by a factory) so that importing
this module stays cheap for the command line.
"""

from __future__ import annotations

import csv
import io
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Callable

import numpy as np

__all__ = [
    "TrainConfig",
    "LogRow",
    "TrainResult",
    "ReplayBuffer",
    "QNetwork",
    "build_q_network",
    "resolve_device",
    "train",
    "write_log_csv",
    "read_log_csv",
    "stderr_progress",
]

ALGORITHMS = ("ddqn", "dqn")
DEVICES = ("auto", "cpu", "cuda")


# --------------------------------------------------------------------------------------------
# Configuration and results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainConfig:
    """Every knob of one training run (defaults = the shipped policy's recipe).

    Attributes
    ----------
    algo : {"ddqn", "dqn"}
        Target rule: double DQN (online argmax, target value) or plain DQN (target max).
    dueling : bool
        Dueling head (``Q = V + A − mean A``) instead of a plain linear Q head.
    hidden_sizes : tuple of int
        Widths of the shared MLP's hidden layers (ReLU).
    n_envs : int
        Poses stepped in parallel in the vectorised environment.
    episode_max_steps : int
        Step limit of a training episode; an assembly needs ``insertion/axial_step`` = 40
        moves by default.
    stall_penalty : float
        Reward (in units of Z, as a loss) given when a training episode hits
        ``episode_max_steps`` without seating, which then counts as terminated (no bootstrap).
        On the machine an assembly that stalls is a failed one; without this, lateral moves
        back and forth before contact cost only the discount ``(1−γ)·V`` — below the Q-error
        of a small net at high tilt — and greedy policies loop. 0 = plain bootstrapped
        truncation.
    total_env_steps : int
        Training budget, counted in single-environment transitions (``n_envs`` per vector step).
    learning_rate : float
        Adam step size at the start ...
    learning_rate_end : float
        ... annealed linearly to this at the end of training (small late steps let the fine
        Q-value gaps between near-equal moves, ~(1−γ)·V, settle instead of oscillating).
    gamma : float
        Discount factor per move, in (0, 1].
    n_step : int
        Length of the multi-step return (1 = classic one-step DQN target).
    buffer_size : int
        Replay capacity, in transitions.
    batch_size : int
        Transitions per gradient step.
    learning_starts : int
        Env steps collected (acting ε-greedily) before the first gradient step.
    train_frequency : int
        Vector steps between training phases.
    gradient_steps : int
        Gradient steps per training phase.
    target_update_interval : int
        Gradient steps between target-network updates.
    tau : float
        Target update rate: 1.0 = hard copy, < 1 = Polyak averaging ``θ' ← τθ + (1−τ)θ'``.
    epsilon_start, epsilon_end : float
        ε of the ε-greedy behaviour policy (paper Eq. 10), linearly annealed from start to end ...
    epsilon_decay_fraction : float
        ... over this fraction of ``total_env_steps``, then held at ``epsilon_end``.
    huber_delta : float
        Threshold of the Huber (smooth-L1) TD loss, in return units.
    max_grad_norm : float
        Gradient-norm clip per step.
    log_interval : int
        Env steps between log rows (and progress lines).
    eval_poses : int
        Size of the fixed, seeded pose set the greedy policy is scored on at each log row
        (0 = no greedy evaluation).
    keep_best : bool
        Return the online net of the log row with the best greedy evaluation — seated safely
        within one lateral step of the tilt floor, then seated safely (ties: the later row) —
        rather than the last one; DQN's greedy policy can oscillate late in training.
    seed : int
        The one seed of the run.
    device : {"auto", "cpu", "cuda"}
        Where the networks live; "auto" = CUDA when available, else CPU.
    torch_threads : int
        Intra-op CPU threads for torch (small nets are fastest and deterministic on 1–2).
    """

    algo: str = "ddqn"
    dueling: bool = True
    hidden_sizes: tuple[int, ...] = (64, 64)
    n_envs: int = 8
    episode_max_steps: int = 100
    stall_penalty: float = 1.0
    total_env_steps: int = 400_000
    learning_rate: float = 1e-3
    learning_rate_end: float = 5e-5
    gamma: float = 0.99
    n_step: int = 5
    buffer_size: int = 200_000
    batch_size: int = 256
    learning_starts: int = 10_000
    train_frequency: int = 1
    gradient_steps: int = 2
    target_update_interval: int = 1
    tau: float = 0.005
    epsilon_start: float = 1.0
    epsilon_end: float = 0.02
    epsilon_decay_fraction: float = 0.3
    huber_delta: float = 1.0
    max_grad_norm: float = 10.0
    log_interval: int = 20_000
    eval_poses: int = 512
    keep_best: bool = True
    seed: int = 0
    device: str = "cpu"
    torch_threads: int = 1

    def __post_init__(self) -> None:
        # Validate here so that a bad CLI flag or a corrupted weights file fails with the field's name.
        from metrology.files import InputError

        if self.algo not in ALGORITHMS:
            raise InputError(f"algo: {self.algo!r} is not one of {ALGORITHMS}")
        if self.device not in DEVICES:
            raise InputError(f"device: {self.device!r} is not one of {DEVICES}")
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise InputError(f"hidden_sizes: {self.hidden_sizes!r} must be positive widths")
        positive_ints = ("n_envs", "total_env_steps", "n_step", "buffer_size", "batch_size",
                         "train_frequency", "gradient_steps", "target_update_interval", "episode_max_steps",
                         "log_interval", "torch_threads")
        for name in positive_ints:
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name}: must be ≥ 1, got {getattr(self, name)!r}")
        for name in ("learning_starts", "eval_poses", "seed"):
            if int(getattr(self, name)) < 0:
                raise InputError(f"{name}: must be ≥ 0, got {getattr(self, name)!r}")
        if not 0.0 < self.gamma <= 1.0:
            raise InputError(f"gamma: must be in (0, 1], got {self.gamma!r}")
        if not self.stall_penalty >= 0.0:
            raise InputError(f"stall_penalty: must be ≥ 0, got {self.stall_penalty!r}")
        if not 0.0 < self.tau <= 1.0:
            raise InputError(f"tau: must be in (0, 1], got {self.tau!r}")
        for name in ("epsilon_start", "epsilon_end", "epsilon_decay_fraction"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise InputError(f"{name}: must be in [0, 1], got {getattr(self, name)!r}")
        for name in ("learning_rate", "learning_rate_end", "huber_delta", "max_grad_norm"):
            if not float(getattr(self, name)) > 0.0:
                raise InputError(f"{name}: must be > 0, got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain ``dict`` (lists, not tuples) for the weights file's metadata."""
        out = asdict(self)
        out["hidden_sizes"] = list(self.hidden_sizes)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrainConfig":
        """Inverse of :meth:`to_dict`; unknown keys are ignored (forward compatibility)."""
        known = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in known}
        if "hidden_sizes" in kwargs:
            kwargs["hidden_sizes"] = tuple(kwargs["hidden_sizes"])
        return cls(**kwargs)


@dataclass(frozen=True)
class LogRow:
    """One training-log row (one per ``log_interval`` env steps).

    Attributes
    ----------
    env_steps : int
        Transitions collected so far (all envs).
    wall_s : float
        Seconds since training started.
    episodes : int
        Episodes finished so far.
    mean_return : float
        Mean undiscounted return of the episodes finished in this interval (NaN if none).
    success_rate : float
        Fraction of those episodes that ended seated (behaviour policy, ε-greedy).
    eval_success_rate : float
        Greedy policy's seated-and-safe fraction on the fixed evaluation poses (NaN if disabled).
    eval_near_floor_rate : float
        Fraction of those poses seated safely with a peak contact ``d_b`` within one lateral
        step of the floor ``d·sin θ`` (the product's promise; what ``keep_best`` ranks by).
    loss : float
        Mean TD loss of this interval's gradient steps (NaN before learning starts).
    epsilon : float
        Exploration rate at the end of the interval.
    """

    env_steps: int
    wall_s: float
    episodes: int
    mean_return: float
    success_rate: float
    eval_success_rate: float
    eval_near_floor_rate: float
    loss: float
    epsilon: float


LOG_COLUMNS = tuple(f.name for f in fields(LogRow))
_INT_COLUMNS = ("env_steps", "episodes")


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` returns.

    Attributes
    ----------
    online : torch.nn.Module
        The trained Q-network (on the CPU, eval mode) — the one the policy uses.
    target : torch.nn.Module
        The target network at the end of training (on the CPU).
    config : TrainConfig
        The configuration that produced it.
    log : tuple of LogRow
        The training curve.
    env_steps : int
        Transitions actually collected.
    wall_s : float
        Training wall time, s.
    observation_layout : tuple of str
        The environment's observation layout the net was trained on.
    actions : tuple of (int, int)
        The environment's action set (index = network output).
    """

    online: Any
    target: Any
    config: TrainConfig
    log: tuple[LogRow, ...]
    env_steps: int
    wall_s: float
    observation_layout: tuple[str, ...] = field(default=())
    actions: tuple[tuple[int, int], ...] = field(default=())


# --------------------------------------------------------------------------------------------
# Replay buffer
# --------------------------------------------------------------------------------------------
class ReplayBuffer:
    """Fixed-capacity numpy ring buffer of (n-step) transitions.

    Each stored transition is ``(obs, action, return, next_obs, discount)`` where ``return`` is
    the discounted sum of the (up to n) real rewards and ``discount`` is ``γᵐ`` for the m rewards
    summed, or 0 when the episode terminated inside them (no bootstrap). Truncation is not
    termination: a truncated episode bootstraps from its final observation.

    Parameters
    ----------
    capacity : int
        Maximum number of transitions kept (oldest overwritten first).
    obs_dim : int
        Observation length.
    """

    def __init__(self, capacity: int, obs_dim: int) -> None:
        if capacity < 1 or obs_dim < 1:
            raise ValueError("capacity and obs_dim must be ≥ 1")
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.returns = np.zeros(capacity, dtype=np.float32)
        self.discounts = np.zeros(capacity, dtype=np.float32)
        self._next = 0
        self.size = 0

    def add(self, obs: np.ndarray, action: int, ret: float, next_obs: np.ndarray,
            discount: float) -> None:
        """Store one transition; ``obs``, ``next_obs`` : (obs_dim,) float."""
        i = self._next
        self.obs[i] = obs
        self.actions[i] = action
        self.returns[i] = ret
        self.next_obs[i] = next_obs
        self.discounts[i] = discount
        self._next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Uniform sample with replacement: dict of arrays with leading dimension ``batch_size``."""
        if self.size == 0:
            raise ValueError("cannot sample an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return {"obs": self.obs[idx], "actions": self.actions[idx], "returns": self.returns[idx],
                "next_obs": self.next_obs[idx], "discounts": self.discounts[idx]}


class _NStepAccumulator:
    """Turns per-env one-step transitions into n-step ones before they enter the replay buffer.

    Keeps, per environment, the last ``n`` (obs, action, reward) triples. A full window emits its
    oldest transition bootstrapped from the newest observation; an episode end flushes the whole
    window (each pending transition summing the rewards up to the end).
    """

    def __init__(self, n_envs: int, n_step: int, gamma: float, buffer: ReplayBuffer) -> None:
        self.n_step = n_step
        self.gamma = gamma
        self.buffer = buffer
        self.pending: list[list[tuple[np.ndarray, int, float]]] = [[] for _ in range(n_envs)]

    def _emit(self, env: int, next_obs: np.ndarray, terminated: bool) -> None:
        window = self.pending[env]
        obs, action, _ = window[0]
        ret = 0.0
        for j, (_, _, reward) in enumerate(window):
            ret += (self.gamma ** j) * reward
        discount = 0.0 if terminated else self.gamma ** len(window)
        self.buffer.add(obs, action, ret, next_obs, discount)
        window.pop(0)

    def push(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
             next_obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> None:
        """Add one vector step; ``next_obs`` must be the *real* next observation (pre-reset)."""
        for env in range(len(self.pending)):
            self.pending[env].append((obs[env].copy(), int(actions[env]), float(rewards[env])))
            if terminated[env] or truncated[env]:
                while self.pending[env]:
                    self._emit(env, next_obs[env], bool(terminated[env]))
            elif len(self.pending[env]) == self.n_step:
                self._emit(env, next_obs[env], False)


# --------------------------------------------------------------------------------------------
# Network
# --------------------------------------------------------------------------------------------
def build_q_network(obs_dim: int, n_actions: int, hidden_sizes: tuple[int, ...] = (64, 64),
                    dueling: bool = True):
    """Build a :class:`QNetwork` (torch imported here, not at module import).

    Parameters
    ----------
    obs_dim : int
        Observation length (normalised features).
    n_actions : int
        Number of discrete actions.
    hidden_sizes : tuple of int
        Shared MLP widths.
    dueling : bool
        Value + advantage heads (True) or one linear Q head.

    Returns
    -------
    QNetwork
        ``forward(obs: (b, obs_dim) float32) -> (b, n_actions)`` Q-values, in return units.
    """
    return _q_network_class()(obs_dim, n_actions, tuple(hidden_sizes), bool(dueling))


_QNET_CLASS = None


def _q_network_class():
    """Define ``QNetwork`` on first use, so torch is only imported when a network is needed."""
    global _QNET_CLASS
    if _QNET_CLASS is not None:
        return _QNET_CLASS
    import torch
    from torch import nn

    class QNetwork(nn.Module):
        """MLP Q-function; dueling: ``Q(s, a) = V(s) + A(s, a) − mean_a A(s, a)``."""

        def __init__(self, obs_dim: int, n_actions: int, hidden_sizes: tuple[int, ...],
                     dueling: bool) -> None:
            super().__init__()
            self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
            self.hidden_sizes, self.dueling = tuple(hidden_sizes), bool(dueling)
            layers: list[nn.Module] = []
            width = self.obs_dim
            for h in self.hidden_sizes:
                layers += [nn.Linear(width, h), nn.ReLU()]
                width = h
            self.body = nn.Sequential(*layers)
            if self.dueling:
                self.value_head = nn.Linear(width, 1)
                self.advantage_head = nn.Linear(width, self.n_actions)
            else:
                self.q_head = nn.Linear(width, self.n_actions)

        def forward(self, obs: "torch.Tensor") -> "torch.Tensor":
            features = self.body(obs)
            if not self.dueling:
                return self.q_head(features)
            advantage = self.advantage_head(features)
            return self.value_head(features) + advantage - advantage.mean(dim=1, keepdim=True)

    _QNET_CLASS = QNetwork
    globals()["QNetwork"] = QNetwork
    return QNetwork


def __getattr__(name: str):
    # ``from planner.dqn import QNetwork`` works too; torch is imported only at that moment.
    if name == "QNetwork":
        return _q_network_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def resolve_device(device: str) -> str:
    """Map ``"auto"`` to ``"cuda"`` when available, else ``"cpu"``; validate the others."""
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        from metrology.files import InputError

        raise InputError("device: 'cuda' was asked for but torch sees no CUDA device")
    if device not in DEVICES:
        from metrology.files import InputError

        raise InputError(f"device: {device!r} is not one of {DEVICES}")
    return device


# --------------------------------------------------------------------------------------------
# Progress and log files
# --------------------------------------------------------------------------------------------
def stderr_progress(row: LogRow, total_env_steps: int) -> None:
    """Default progress callback: one line per log row on stderr (stdout stays for results)."""
    print(f"[train] {row.env_steps:>8d}/{total_env_steps} steps  {row.wall_s:6.1f} s  "
          f"episodes {row.episodes:>6d}  return {row.mean_return:+.3f}  "
          f"success {row.success_rate:.3f}  greedy {row.eval_success_rate:.3f} "
          f"(near floor {row.eval_near_floor_rate:.3f})  "
          f"loss {row.loss:.2e}  eps {row.epsilon:.3f}", file=sys.stderr, flush=True)


def _format_log_csv(rows: tuple[LogRow, ...] | list[LogRow]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(LOG_COLUMNS)
    for row in rows:
        writer.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in asdict(row).values()])
    return buffer.getvalue()


def write_log_csv(rows: tuple[LogRow, ...] | list[LogRow], path) -> None:
    """Write the training log as CSV (columns = :class:`LogRow` fields), atomically."""
    from metrology.io import atomic_write_text

    atomic_write_text(path, _format_log_csv(rows))


def read_log_csv(path) -> tuple[LogRow, ...]:
    """Read a log written by :func:`write_log_csv`; bad file → ``InputError`` naming it."""
    from metrology.files import InputError

    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            missing = set(LOG_COLUMNS) - set(reader.fieldnames or ())
            if missing:
                raise InputError(f"{path}: not a training log (missing columns {sorted(missing)})")
            rows = []
            for raw in reader:
                rows.append(LogRow(**{
                    name: int(float(raw[name])) if name in _INT_COLUMNS else float(raw[name])
                    for name in LOG_COLUMNS}))
    except OSError as err:
        raise InputError(f"{path}: cannot read training log ({err.strerror})") from err
    except (ValueError, KeyError) as err:
        if isinstance(err, InputError):
            raise
        raise InputError(f"{path}: malformed training log ({err})") from err
    if not rows:
        raise InputError(f"{path}: training log has no rows")
    return tuple(rows)


# --------------------------------------------------------------------------------------------
# Environment adapter
# --------------------------------------------------------------------------------------------
def _split_step(step_out) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    obs, reward, terminated, truncated, info = step_out
    return (np.asarray(obs, dtype=np.float32), np.asarray(reward, dtype=np.float64),
            np.asarray(terminated, dtype=bool), np.asarray(truncated, dtype=bool), info)


def _reset_obs(reset_out) -> np.ndarray:
    # VecAssemblyEnv.reset may return obs or (obs, info), like Gymnasium's.
    obs = reset_out[0] if isinstance(reset_out, tuple) else reset_out
    return np.asarray(obs, dtype=np.float32)


def _episode_succeeded(reward: np.ndarray, terminated: np.ndarray, info: dict) -> np.ndarray:
    """Seated-and-safe flags of the envs that just ended.

    The env's info says so when it can ("seated"); otherwise the Eq. 9 reward does: the only
    terminal move with a positive reward is reaching the seat.
    """
    if isinstance(info, dict) and "seated" in info:
        return np.asarray(info["seated"], dtype=bool) & terminated
    return terminated & (reward > 0)


def _fixed_eval_poses(profile, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded uniform poses over the feasible set (d_a mm, θ deg), independent of training."""
    rng = np.random.default_rng([seed, 0x0E7A1])
    d_a = rng.uniform(0.0, profile.capture_range_mm, size=n)
    theta = rng.uniform(0.0, profile.max_feasible_tilt_deg, size=n)
    return d_a, theta


def greedy_scores(net, profile, d_a_mm: np.ndarray, theta_deg: np.ndarray,
                  device: str = "cpu") -> tuple[float, float]:
    """(seated-safely fraction, seated-safely-within-one-step-of-the-floor fraction) of the
    greedy policy of ``net`` (batched, no grad).

    Parameters
    ----------
    net : QNetwork
    profile : DeviceProfile
    d_a_mm : (n,) float, mm
    theta_deg : (n,) float, deg
    """
    from planner.env import tilt_term_mm
    from planner.policy import greedy_rollout

    outcome = greedy_rollout(net, profile, d_a_mm, theta_deg, device=device)
    floor = tilt_term_mm(np.asarray(theta_deg, dtype=float), profile)
    near = outcome.safe & (outcome.peak_contact_d_b_mm <= floor + profile.lateral_step_mm + 1e-9)
    return float(np.mean(outcome.safe)), float(np.mean(near))


def greedy_success_rate(net, profile, d_a_mm: np.ndarray, theta_deg: np.ndarray,
                        device: str = "cpu") -> float:
    """Fraction of poses the greedy policy of ``net`` seats safely (see :func:`greedy_scores`)."""
    return greedy_scores(net, profile, d_a_mm, theta_deg, device)[0]


# --------------------------------------------------------------------------------------------
# Trainer
# --------------------------------------------------------------------------------------------
def _epsilon(config: TrainConfig, env_steps: int) -> float:
    decay_steps = max(1.0, config.epsilon_decay_fraction * config.total_env_steps)
    fraction = min(1.0, env_steps / decay_steps)
    return config.epsilon_start + fraction * (config.epsilon_end - config.epsilon_start)


def train(config: TrainConfig, profile, progress: Callable[[LogRow, int], None] | None = stderr_progress,
          log_csv=None) -> TrainResult:
    """Train a (dueling) DQN / double DQN on the vectorised assembly environment.

    Parameters
    ----------
    config : TrainConfig
        The run's knobs and its one seed.
    profile : DeviceProfile
        Device the environment simulates (SPEC §6).
    progress : callable(LogRow, total_env_steps) or None
        Called at each log row; the default prints one line on stderr. None = silent.
    log_csv : path or None
        Where to write the training log (CSV), if anywhere.

    Returns
    -------
    TrainResult
        Online and target nets (CPU, eval mode), the log, the steps and time it took.
    """
    import torch
    import torch.nn.functional as F

    from planner import env as env_mod

    previous_threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    try:
        device = resolve_device(config.device)
        rng = np.random.default_rng(config.seed)
        torch.manual_seed(config.seed)

        vec_env = env_mod.VecAssemblyEnv(n_envs=config.n_envs, profile=profile, seed=config.seed,
                                         max_steps=config.episode_max_steps)
        obs = _reset_obs(vec_env.reset(seed=config.seed))
        obs_dim = obs.shape[1]
        n_actions = len(env_mod.ACTIONS)

        online = build_q_network(obs_dim, n_actions, config.hidden_sizes, config.dueling).to(device)
        target = build_q_network(obs_dim, n_actions, config.hidden_sizes, config.dueling).to(device)
        target.load_state_dict(online.state_dict())
        target.eval()
        optimizer = torch.optim.Adam(online.parameters(), lr=config.learning_rate)

        buffer = ReplayBuffer(min(config.buffer_size, config.total_env_steps), obs_dim)
        n_step = _NStepAccumulator(config.n_envs, config.n_step, config.gamma, buffer)
        eval_d_a, eval_theta = _fixed_eval_poses(profile, config.eval_poses, config.seed)

        episode_returns = np.zeros(config.n_envs)
        interval_returns: list[float] = []
        interval_successes: list[bool] = []
        interval_losses: list[float] = []
        episodes = 0
        gradient_updates = 0
        log: list[LogRow] = []
        best_eval, best_state = (-1.0, -1.0), None
        start = time.perf_counter()
        env_steps, vector_steps, next_log = 0, 0, config.log_interval

        while env_steps < config.total_env_steps:
            # --- act: ε-greedy over the online net (paper Eq. 10) ---
            epsilon = _epsilon(config, env_steps)
            with torch.no_grad():
                q_values = online(torch.as_tensor(obs, device=device))
                actions = q_values.argmax(dim=1).cpu().numpy()
            explore = rng.random(config.n_envs) < epsilon
            actions = np.where(explore, rng.integers(0, n_actions, size=config.n_envs), actions)

            next_obs, rewards, terminated, truncated, info = _split_step(vec_env.step(actions))
            done = terminated | truncated
            if config.stall_penalty > 0 and truncated.any():
                # A stalled assembly is a failed one (see TrainConfig.stall_penalty).
                rewards = np.where(truncated, -config.stall_penalty, rewards)
                terminated, truncated = terminated | truncated, np.zeros_like(truncated)
            # Auto-reset: the real successor of a finished episode is in info["final_obs"].
            real_next = next_obs.copy()
            if done.any():
                real_next[done] = np.asarray(info["final_obs"], dtype=np.float32)[done]
            n_step.push(obs, actions, rewards, real_next, terminated, truncated)

            episode_returns += rewards
            if done.any():
                succeeded = _episode_succeeded(rewards, terminated, info)
                for env_index in np.flatnonzero(done):
                    interval_returns.append(float(episode_returns[env_index]))
                    interval_successes.append(bool(succeeded[env_index]))
                episode_returns[done] = 0.0
                episodes += int(done.sum())
            obs = next_obs
            env_steps += config.n_envs
            vector_steps += 1

            # --- learn: (double) DQN target on an n-step replay batch ---
            if env_steps >= config.learning_starts and vector_steps % config.train_frequency == 0:
                progress_fraction = min(1.0, env_steps / config.total_env_steps)
                for group in optimizer.param_groups:
                    group["lr"] = config.learning_rate + progress_fraction * (
                        config.learning_rate_end - config.learning_rate)
                for _ in range(config.gradient_steps):
                    batch = buffer.sample(config.batch_size, rng)
                    b_obs = torch.as_tensor(batch["obs"], device=device)
                    b_next = torch.as_tensor(batch["next_obs"], device=device)
                    b_actions = torch.as_tensor(batch["actions"], device=device)
                    b_returns = torch.as_tensor(batch["returns"], device=device)
                    b_discounts = torch.as_tensor(batch["discounts"], device=device)
                    with torch.no_grad():
                        target_q = target(b_next)
                        if config.algo == "ddqn":
                            # Double DQN: the online net chooses, the target net evaluates.
                            best_next = online(b_next).argmax(dim=1, keepdim=True)
                            next_value = target_q.gather(1, best_next).squeeze(1)
                        else:
                            next_value = target_q.max(dim=1).values
                        td_target = b_returns + b_discounts * next_value
                    predicted = online(b_obs).gather(1, b_actions.unsqueeze(1)).squeeze(1)
                    loss = F.huber_loss(predicted, td_target, delta=config.huber_delta)
                    optimizer.zero_grad()
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(online.parameters(), config.max_grad_norm)
                    optimizer.step()
                    interval_losses.append(float(loss.detach()))
                    gradient_updates += 1
                    if gradient_updates % config.target_update_interval == 0:
                        with torch.no_grad():
                            for p_target, p_online in zip(target.parameters(), online.parameters()):
                                p_target.mul_(1.0 - config.tau).add_(p_online, alpha=config.tau)

            # --- log ---
            if env_steps >= next_log or env_steps >= config.total_env_steps:
                next_log += config.log_interval
                eval_rate = near_floor_rate = float("nan")
                if config.eval_poses:
                    online.eval()
                    eval_rate, near_floor_rate = greedy_scores(online, profile, eval_d_a, eval_theta, device)
                    online.train()
                    if config.keep_best and (near_floor_rate, eval_rate) >= best_eval:
                        best_eval = (near_floor_rate, eval_rate)
                        best_state = {k: v.detach().cpu().clone() for k, v in online.state_dict().items()}
                row = LogRow(
                    env_steps=env_steps, wall_s=time.perf_counter() - start, episodes=episodes,
                    mean_return=float(np.mean(interval_returns)) if interval_returns else float("nan"),
                    success_rate=float(np.mean(interval_successes)) if interval_successes else float("nan"),
                    eval_success_rate=eval_rate, eval_near_floor_rate=near_floor_rate,
                    loss=float(np.mean(interval_losses)) if interval_losses else float("nan"),
                    epsilon=_epsilon(config, env_steps))
                log.append(row)
                interval_returns, interval_successes, interval_losses = [], [], []
                if progress is not None:
                    progress(row, config.total_env_steps)

        wall_s = time.perf_counter() - start
        online = online.cpu()
        if best_state is not None:
            online.load_state_dict(best_state)
        online.eval()
        target = target.cpu().eval()
        if log_csv is not None:
            write_log_csv(log, log_csv)
        return TrainResult(online=online, target=target, config=config, log=tuple(log),
                           env_steps=env_steps, wall_s=wall_s,
                           observation_layout=tuple(env_mod.OBSERVATION_LAYOUT),
                           actions=tuple(tuple(int(x) for x in a) for a in env_mod.ACTIONS))
    finally:
        torch.set_num_threads(previous_threads)
