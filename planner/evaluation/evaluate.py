"""Evaluation of a planner policy: the numbers of the paper's §5.3 and §6, and ours.

:func:`evaluate` writes ``report.md`` and PNGs into a folder:

* success rate and peak contact deviation of the greedy policy over ``n_random`` seeded poses,
  drawn over the whole feasible set and over the measured ranges of Table 1 — every path
  verified by :func:`planner.checking.paper.check_path`, not by the policy's own claims;
* Table 2: the 20 Table 1 poses planned with :func:`planner.planning.paper.plan`, beside the paper's
  maximum deviations (poses 1–9);
* Table 3 as a Monte Carlo: direct vs planned assembly under the damage model, fraction damaged;
* Table 3 again with the metrology's own σ (a pose.json's covariance) as measurement noise: what
  the verdict calls SAFE, and how many of those really damage, with and without the scan's σ in
  P(damage); and P(damage) against σ(d_b) for Table 1's pose 1 (where a rescan pays);
* path length against the exact oracle;
* the same under actuator and measurement noise (the environment's options);
* training curves (DQN vs DDQN, paper Fig. 17) from log CSVs, when given;
* the paper's contact model beside the vector one (:mod:`planner.evaluation.vector`): Table 2's columns
  and Table 3's Monte Carlo under both, and both models' feasible region.

The verified pose sets are :mod:`planner.evaluation.pose_sets`'s, the two measurement-noise sections
:mod:`planner.evaluation.measurement_noise`'s. Progress goes to stderr; nothing is printed on stdout.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from metrology.foundation.file_set import published_file_set
from metrology.foundation.files import InputError, atomic_write_text
from metrology.foundation.profile import DeviceProfile
from planner.checking.paper import check_path
from planner.evaluation.measurement_noise import measurement_noise_sections
from planner.evaluation.pose_sets import PoseSetResult, verify_greedy, verify_planned
from planner.evaluation.progress import log
from planner.evaluation.table1 import table1_poses
from planner.evaluation.vector import VECTOR_POSES, vector_sections
from planner.figures.plot import plot_histogram, plot_path, plot_training
from planner.model.damage import DamageModel
from planner.paths.paper import StartPose
from planner.planning.baselines import DirectPlanner, OraclePlanner, plan_path
from planner.planning.paper import plan
from planner.policy.policy_file import Policy, load_model_policy
from planner.policy.rollout import rollout_batch
from planner.policy.train_log import read_log_csv

__all__ = ["PAPER_TABLE2_MM", "PoseSetResult", "verify_greedy", "verify_planned", "evaluate"]

#: The paper's Table 2, maximum deviation (mm) of the planned paths for Table 1 poses 1–9.
PAPER_TABLE2_MM = (0.051, 0.058, 0.047, 0.045, 0.030, 0.081, 0.038, 0.080, 0.049)
#: Measured ranges of Table 1 (the distribution results are reported on, SPEC §5).
MEASURED_D_A_MAX_MM = 0.15
MEASURED_THETA_MAX_DEG = 0.1
#: Noise levels of the robustness rows: σ of each lateral move's error (mm), σ of the
#: measured d_a (mm) and θ (deg).
ACTUATOR_NOISE_MM = 0.001
MEASUREMENT_NOISE = {"d_a_mm": 0.003, "theta_deg": 0.003}
#: Poses the (slower, exact) oracle is compared on.
ORACLE_POSES = 300


def _random_poses(rng: np.random.Generator, n: int, d_a_max_mm: float, theta_max_deg: float):
    return rng.uniform(0.0, d_a_max_mm, size=n), rng.uniform(0.0, theta_max_deg, size=n)


def _direct_outcome(profile, d_a_mm, theta_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Direct insertion of each pose, checked: (safe, peak contact d_b mm, p_damage)."""
    damage = DamageModel.from_profile(profile)
    direct = DirectPlanner()
    out_safe, out_peak, out_p = [], [], []
    for d_a, theta in zip(d_a_mm, theta_deg):
        verdict = check_path(
            plan_path(direct, StartPose(float(d_a), float(theta)), profile), profile, damage=damage
        )
        out_safe.append(verdict.safe)
        out_peak.append(verdict.max_contact_d_b_mm)
        out_p.append(verdict.p_damage)
    return np.array(out_safe), np.array(out_peak, dtype=float), np.array(out_p)


def _noisy_success(policy, profile, d_a, theta, env_options: dict) -> tuple[float, float]:
    """Success rate and median peak contact d_b (mm) judged by the environment's true state."""
    batch = rollout_batch(policy.net, profile, d_a, theta, epsilon=0.0, seed=1, env_options=env_options)
    return float(np.mean(batch.safe)), float(np.nanmedian(batch.peak_contact_d_b_mm))


def evaluate(
    policy: Policy,
    profile: DeviceProfile,
    *,
    n_random: int = 10_000,
    seed: int = 0,
    out_dir="evaluation",
    curve_logs: Sequence = (),
    table1_csv=None,
    measurement_pose=None,
    vector_policy: Policy | None = None,
    n_vector: int = VECTOR_POSES,
) -> Path:
    """Evaluate a policy and write ``report.md`` and PNGs into ``out_dir``.

    Parameters
    ----------
    policy : Policy
        From :func:`planner.policy.policy_file.load_policy`.
    profile : DeviceProfile
    n_random : int
        Random poses per distribution (feasible set, and Table 1's measured ranges).
    seed : int
        Seeds every pose draw and the Monte Carlo.
    out_dir : path-like
        Created if needed.
    curve_logs : sequence of path-like
        Training log CSVs to plot (file stem = curve name; e.g. DQN and DDQN logs for Fig. 17).
    table1_csv : path-like, optional
        Table 1 poses (default :func:`table1_poses`).
    measurement_pose : path-like, optional
        pose.json whose covariance is the measurement noise of the second Table 3 and the σ figure; default
        :func:`planner.evaluation.measurement_noise.default_measurement_pose` (those sections are skipped,
        with a note, when that default file is missing or invalid; a file given here must be valid).

    Returns
    -------
    pathlib.Path
        The written ``report.md``.
    """
    for name, value in (("n_random", n_random), ("n_vector", n_vector)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(f"{name}: must be a positive integer, got {value!r}")
    # Written into a staging folder and published as one set: an interrupted or failed run leaves the
    # folder's earlier report and figures as they were, never a report beside another policy's figures.
    with published_file_set(out_dir, "report.md") as out:  # every section's figures, report.md last
        rng = np.random.default_rng(seed)  # one stream, drawn from section by section in this order
        lines = [
            f"# Planner evaluation — policy `{policy.name}` ({policy.algorithm}, "
            f"dueling={policy.metadata['dueling']}, {policy.digest_label})",
            "",
            f"Seed {seed}. Every path below is verified by `check_path`; d_b in mm.",
            "",
        ]
        sets, section = _random_pose_sets(policy, profile, n_random, rng)
        lines += section
        table2_lines, paper_table2 = _table2(policy, profile, table1_csv, seed, out)
        lines += table2_lines
        measured = sets[("Table 1 ranges", "plan()")]
        lines += _table3(profile, measured, rng, out)
        lines += measurement_noise_sections(
            policy, profile, measured, rng, table1_csv, measurement_pose, seed, out
        )
        lines += _oracle_lengths(policy, profile, sets[("feasible set", "greedy")], seed)
        lines += _noise_robustness(policy, profile, measured, n_random)
        if curve_logs:
            lines += _training_curves(curve_logs, out)
        lines += side_by_side(profile, vector_policy, paper_table2, measured, n_vector, seed, out)
        atomic_write_text(out / "report.md", "\n".join(lines))
    report = Path(out_dir) / "report.md"
    log(f"wrote {report}")
    return report


def _random_pose_sets(policy, profile, n_random: int, rng: np.random.Generator):
    """Greedy and ``plan()`` on random poses of the whole feasible set and of Table 1's ranges:
    ``({(distribution, planner): PoseSetResult}, report lines)``."""
    lines = [
        "## Random poses: the network alone (greedy) and `plan()`",
        "",
        "`plan()` = greedy + sampled candidates + Q-guided beam, safest kept (what `oring plan` runs).",
        "",
        "| distribution | planner | poses | safe (check_path) | safe & peak ≤ floor + 1 step | "
        "median peak contact d_b | median (peak − floor) | max (peak − floor) | median moves |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    sets = {}
    for label, d_a_max, theta_max in (
        ("feasible set", profile.capture_range_mm, profile.max_feasible_tilt_deg),
        ("Table 1 ranges", MEASURED_D_A_MAX_MM, MEASURED_THETA_MAX_DEG),
    ):
        d_a, theta = _random_poses(rng, n_random, d_a_max, theta_max)
        for planner_name, verify in (("greedy", verify_greedy), ("plan()", verify_planned)):
            log(f"{label}: {n_random} poses, {planner_name}")
            result = verify(policy, profile, d_a, theta)
            sets[(label, planner_name)] = result
            excess = result.peak_contact_d_b_mm - result.floor_mm
            near = result.safe & (excess <= profile.lateral_step_mm + 1e-9)
            lines.append(
                f"| {label} (d_a ≤ {d_a_max:g} mm, θ ≤ {theta_max:.4g}°) | {planner_name} | {n_random} | "
                f"{result.success_rate:.4%} | {np.mean(near):.4%} | "
                f"{np.nanmedian(result.peak_contact_d_b_mm):.4f} | "
                f"{np.nanmedian(excess):.4f} | {np.nanmax(excess):.4f} | {np.median(result.n_moves):.0f} |"
            )
    lines += [
        "",
        "The floor is the tilt term d·sin θ, which no lateral move can remove. For `plan()`, the rates "
        "are exact; peaks and lengths are the greedy path's wherever greedy already met the promise "
        "(`planner.evaluation.evaluate.verify_planned`).",
        "",
    ]
    return sets, lines


def side_by_side(
    profile, vector_policy, paper_table2, measured, n_vector: int, seed: int, out: Path
) -> list[str]:
    """The paper model beside the vector one (:func:`planner.evaluation.vector.vector_sections`); skipped,
    with a note, when no vector policy was given and none ships."""
    if vector_policy is None:
        try:
            vector_policy = load_model_policy("vector", profile=profile)
        except InputError as err:
            log(f"paper vs vector sections skipped: {err}")
            return ["## Paper vs vector contact model — skipped", "", f"No vector-model policy: {err}", ""]
    return vector_sections(
        profile, vector_policy, paper_table2, measured, n_vector=n_vector, seed=seed, out=out
    )


def _table2(policy, profile, table1_csv, seed: int, out: Path) -> tuple[list[str], list]:
    """Table 2: the Table 1 poses planned, beside the paper's peaks; the first one's path figure.

    Returns the report lines and ``[(number, d_a_mm, theta_deg, PlanResult)]`` of every pose."""
    log("Table 2: the Table 1 poses")
    lines = [
        "## Table 2 — maximum deviation of the planned paths (Table 1 poses)",
        "",
        "| No. | d_a (mm) | θ (°) | floor d·sin θ | planned peak d_b | paper | direct peak d_b | "
        "moves | safe |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    first_path, planned = None, []
    for number, d_a, theta in table1_poses(table1_csv):
        result = plan(d_a, theta, profile=profile, policy=policy, seed=seed)
        planned.append((number, d_a, theta, result))
        if first_path is None:
            first_path = (number, result)
        summary, direct = result.document["summary"], result.document["direct"]
        paper = f"{PAPER_TABLE2_MM[number - 1]:.3f}" if 1 <= number <= len(PAPER_TABLE2_MM) else "—"
        floor = profile.tilt_term_mm(theta)
        lines.append(
            f"| {number} | {d_a:.3f} | {theta:.3f} | {floor:.4f} | {summary['max_contact_d_b_mm']:.4f} | "
            f"{paper} | {direct['max_contact_d_b_mm']:.4f} | {summary['n_steps']} | "
            f"{'yes' if result.safe else 'NO'} |"
        )
    if first_path is not None:
        number, result = first_path
        plot_path(
            result.path,
            profile,
            out / "path_table1_pose1.png",
            title=f"Table 1 pose {number}: d_a {result.path.d_a_mm:g} mm, θ {result.path.theta_deg:g}°",
            direct=result.direct,
        )
    return lines + ["", "![path](path_table1_pose1.png)", ""], planned


def _table3(profile, measured: PoseSetResult, rng: np.random.Generator, out: Path) -> list[str]:
    """Table 3 as a Monte Carlo: direct vs planned, one O-ring strength draw per assembly."""
    log("Table 3: direct vs planned Monte Carlo")
    direct_safe, direct_peak, direct_p = _direct_outcome(profile, measured.d_a_mm, measured.theta_deg)
    draws = rng.random(measured.d_a_mm.size)  # one strength draw per assembly, shared by both methods
    damaged_direct = draws < direct_p
    damaged_planned = draws < measured.p_damage
    plot_histogram(
        {
            "direct": direct_peak[np.isfinite(direct_peak)],
            "planned": measured.peak_contact_d_b_mm[np.isfinite(measured.peak_contact_d_b_mm)],
        },
        out / "peak_d_b_direct_vs_planned.png",
        xlabel="peak contact d_b (mm)",
        vline=profile.d_bmax_mm,
        vline_label="d_bmax",
    )
    return [
        "## Table 3 — direct vs planned assembly (Monte Carlo, damage model)",
        "",
        f"{measured.d_a_mm.size} poses over Table 1's ranges; each assembly draws one O-ring "
        "strength (the same draw for both methods).",
        "",
        "| method | fraction damaged (MC) | mean P(damage) | within d_bmax | median peak contact d_b |",
        "|---|---|---|---|---|",
        f"| direct | {damaged_direct.mean():.4f} | {direct_p.mean():.4f} | {direct_safe.mean():.4f} | "
        f"{np.nanmedian(direct_peak):.4f} |",
        f"| planned (`plan()`) | {damaged_planned.mean():.4f} | {measured.p_damage.mean():.4f} | "
        f"{measured.success_rate:.4f} | {np.nanmedian(measured.peak_contact_d_b_mm):.4f} |",
        "",
        "The paper's bench test (10 assemblies): direct 5 damaged, planned 1 with minor damage.",
        "",
        "![peak d_b](peak_d_b_direct_vs_planned.png)",
        "",
    ]


def _oracle_lengths(policy, profile, feasible: PoseSetResult, seed: int) -> list[str]:
    """Path length of ``plan()`` against the exact oracle on the first poses of the feasible set."""
    log(f"oracle on {ORACLE_POSES} poses")
    count = min(ORACLE_POSES, feasible.d_a_mm.size)
    oracle = OraclePlanner()
    oracle_moves = np.array(
        [
            len(oracle.plan_actions(float(feasible.d_a_mm[i]), float(feasible.theta_deg[i]), profile))
            for i in range(count)
        ]
    )
    policy_moves = np.array(
        [
            plan(
                float(feasible.d_a_mm[i]),
                float(feasible.theta_deg[i]),
                profile=profile,
                policy=policy,
                seed=seed,
            ).check.n_steps
            for i in range(count)
        ]
    )
    return [
        "## Path length vs the oracle",
        "",
        f"{count} poses of the feasible set: median moves `plan()` {np.median(policy_moves):.0f}, oracle "
        f"{np.median(oracle_moves):.0f} (ratio {np.median(policy_moves) / np.median(oracle_moves):.3f}); "
        f"mean extra moves {np.mean(policy_moves - oracle_moves):.2f}.",
        "",
    ]


def _noise_robustness(policy, profile, measured: PoseSetResult, n_random: int) -> list[str]:
    """The greedy policy under actuator and measurement noise, judged on the environment's true state."""
    log("noise robustness")
    n_noise = min(n_random, 2000)
    lines = [
        "## Under noise (environment's true state; greedy policy)",
        "",
        "| condition | poses | success | median peak contact d_b |",
        "|---|---|---|---|",
    ]
    d_a, theta = measured.d_a_mm[:n_noise], measured.theta_deg[:n_noise]
    for label, options in (
        ("no noise", {}),
        (f"actuator σ {ACTUATOR_NOISE_MM} mm per lateral move", {"actuator_noise_mm": ACTUATOR_NOISE_MM}),
        (
            f"measurement σ d_a {MEASUREMENT_NOISE['d_a_mm']} mm, θ {MEASUREMENT_NOISE['theta_deg']}°",
            {"measurement_noise": MEASUREMENT_NOISE},
        ),
    ):
        rate, median_peak = _noisy_success(policy, profile, d_a, theta, options)
        lines.append(f"| {label} | {n_noise} | {rate:.4f} | {median_peak:.4f} |")
    return lines + [""]


def _training_curves(curve_logs: Sequence, out: Path) -> list[str]:
    """Training curves from log CSVs (paper Fig. 17) and their final and best greedy scores."""
    logs = {Path(p).stem: read_log_csv(p) for p in curve_logs}
    plot_training(logs, out / "training_curves.png")
    lines = [
        "## Training curves (paper Fig. 17)",
        "",
        "![training](training_curves.png)",
        "",
        "| run | env steps | wall s | final greedy success | best greedy success |",
        "|---|---|---|---|---|",
    ]
    for name, rows in logs.items():
        lines.append(
            f"| {name} | {rows[-1].env_steps} | {rows[-1].wall_s:.0f} | "
            f"{rows[-1].eval_success_rate:.3f} | {max(r.eval_success_rate for r in rows):.3f} |"
        )
    return lines + [""]
