"""Benchmark: our dueling double-DQN trainer vs Stable-Baselines3's DQN, same env, same budget.

Both train from scratch on ``oring/Assembly-v0`` (ours on its vectorised twin, SB3 on a
``DummyVecEnv`` of ``gymnasium.make("oring/Assembly-v0")``) for the same number of environment
steps, one after the other in this one run, then both greedy policies are scored on the same
seeded 10,000 feasible poses by the environment's own verdict (seated without damage).

    .venv/bin/python bench/train.py [--steps N] [--poses 10000] [--seed 0] \
        [--save-weights planner/weights/ddqn_default.safetensors --log-csv planner/weights/ddqn_default_log.csv]

``--save-weights``/``--log-csv`` keep our run (the default ``TrainConfig``, i.e. exactly what
``oring train`` does) as the shipped policy, so one run gives both the weights and the comparison.

Prints a table (algo, wall s, success rate, median peak contact d_b) and the wall-time and
success ratios on stdout; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _sb3_dqn(profile, config, seed: int):
    """Train SB3's DQN with hyper-parameters matched to ours where SB3 has them."""
    import gymnasium
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.vec_env import DummyVecEnv

    import planner.env  # noqa: F401  (registers oring/Assembly-v0)

    class StallIsFailure(gymnasium.Wrapper):
        """Our trainer's rule for the peer too: hitting the step limit is a failed assembly (−stall_penalty)."""

        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            if truncated and not terminated and config.stall_penalty > 0:
                reward, terminated, truncated = -config.stall_penalty, True, False
            return obs, reward, terminated, truncated, info

    def make():
        return StallIsFailure(gymnasium.make("oring/Assembly-v0", profile=profile, max_steps=config.episode_max_steps))

    vec = DummyVecEnv([make for _ in range(config.n_envs)])
    vec.seed(seed)
    model = DQN("MlpPolicy", vec, learning_rate=config.learning_rate, buffer_size=config.buffer_size,
                learning_starts=config.learning_starts, batch_size=config.batch_size, tau=config.tau,
                gamma=config.gamma, train_freq=config.train_frequency, gradient_steps=config.gradient_steps,
                target_update_interval=config.target_update_interval * config.n_envs,
                exploration_fraction=config.epsilon_decay_fraction,
                exploration_initial_eps=config.epsilon_start, exploration_final_eps=config.epsilon_end,
                max_grad_norm=config.max_grad_norm,
                policy_kwargs={"net_arch": list(config.hidden_sizes)}, seed=seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=config.total_env_steps)
    wall = time.perf_counter() - start
    torch.set_num_threads(config.torch_threads)
    return model.q_net.eval(), wall


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=None, help="env steps for each trainer (default: ours)")
    parser.add_argument("--poses", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save-weights", default=None, help="write our trained policy here")
    parser.add_argument("--log-csv", default=None, help="write our training log here")
    args = parser.parse_args(argv)

    import torch

    from planner.dqn import TrainConfig, train
    from planner.env import tilt_term_mm
    from planner.rollout import rollout_batch
    from metrology.profile import load_profile

    torch.set_num_threads(1)
    profile = load_profile()
    config = TrainConfig(seed=args.seed)
    if args.steps is not None:
        config = dataclasses.replace(config, total_env_steps=args.steps)

    rng = np.random.default_rng([args.seed, 10_000])
    d_a = rng.uniform(0.0, profile.capture_range_mm, args.poses)
    theta = rng.uniform(0.0, profile.max_feasible_tilt_deg, args.poses)
    floor = tilt_term_mm(theta, profile)

    def score(name, net, wall):
        batch = rollout_batch(net, profile, d_a, theta)
        near = batch.safe & (batch.peak_contact_d_b_mm <= floor + profile.lateral_step_mm + 1e-9)
        return (name, wall, batch.safe.mean(), near.mean(), np.nanmedian(batch.peak_contact_d_b_mm))

    rows = []
    print(f"[bench] ours: {config.total_env_steps} env steps", file=sys.stderr)
    ours = train(config, profile, log_csv=args.log_csv)
    if args.save_weights:
        from planner.policy_file import save_policy

        save_policy(ours, args.save_weights, profile=profile)
    rows.append(score("ours ddqn (dueling)", ours.online, ours.wall_s))

    print(f"[bench] sb3 DQN: {config.total_env_steps} env steps", file=sys.stderr)
    sb3_net, sb3_wall = _sb3_dqn(profile, config, args.seed)
    rows.append(score("sb3 DQN", sb3_net, sb3_wall))

    print(f"greedy policies on {args.poses} seeded poses over the whole feasible set, "
          f"{config.total_env_steps} env steps each")
    print(f"| algo | wall s | success | success & peak ≤ floor + 1 step | median peak d_b mm |")
    print(f"|---|---:|---:|---:|---:|")
    for name, wall, success, near, peak in rows:
        print(f"| {name} | {wall:.1f} | {success:.4f} | {near:.4f} | {peak:.4f} |")
    print(f"ratio sb3/ours: wall {rows[1][1] / rows[0][1]:.2f}x, "
          f"success {rows[1][2] / max(rows[0][2], 1e-12):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
