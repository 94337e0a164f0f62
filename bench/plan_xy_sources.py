"""Benchmark: the vector planner ``plan_xy`` on seeded feasible poses — which stage wins, how often safe, how fast.

    .venv/bin/python bench/plan_xy_sources.py [--n 200] [--seed 1] [--policy FILE] [--sigma-scale 0]

Poses: :func:`planner.env_xy.feasible_poses_xy` (``np.random.default_rng(seed)``, the shipped profile).
Each is planned with the defaults (32 candidates, beam 16, seed 0) after one load of the weights;
``--sigma-scale s`` gives every pose the sample scan's covariance (samples/pose.json) times ``s²``
(0: exact poses). Prints a markdown table on stdout: wins per source, % safe, median and p95 wall time.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--policy", default=None)
    parser.add_argument("--sigma-scale", type=float, default=0.0)
    args = parser.parse_args()

    from metrology.pose_file import read_pose
    from metrology.profile import load_profile
    from planner.env_xy import ENV_ID_XY, feasible_poses_xy
    from planner.planning_xy import SOURCES, plan_xy, vector_weights_path
    from planner.policy_file import load_policy

    profile = load_profile()
    policy = load_policy(args.policy or vector_weights_path(), profile=profile, contact_model="vector", env_id=ENV_ID_XY)
    covariance = None
    if args.sigma_scale > 0:
        covariance = np.asarray(read_pose(ROOT / "samples" / "pose.json").covariance) * args.sigma_scale ** 2
    offsets, tilts = feasible_poses_xy(np.random.default_rng(args.seed), args.n, profile)
    wins, safe, wall = Counter(), 0, []
    for offset, tilt in zip(offsets, tilts):
        start = time.perf_counter()
        result = plan_xy(offset, tilt, profile=profile, policy=policy, covariance=covariance)
        wall.append(time.perf_counter() - start)
        wins[result.source] += 1
        safe += result.safe
    print(f"{args.n} poses, feasible_poses_xy(default_rng({args.seed})), policy {policy.name} "
          f"({policy.sha256[:12]}), covariance scale {args.sigma_scale:g}\n")
    print("| source | wins | share |\n|---|---|---|")
    for source in SOURCES:
        print(f"| {source} | {wins[source]} | {100 * wins[source] / args.n:.1f} % |")
    print(f"\nsafe: {safe}/{args.n} ({100 * safe / args.n:.1f} %); wall per plan_xy: median "
          f"{1000 * np.median(wall):.1f} ms, p95 {1000 * np.percentile(wall, 95):.1f} ms, max {1000 * max(wall):.1f} ms")


if __name__ == "__main__":
    main()
