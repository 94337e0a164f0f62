"""The evaluation under the metrology's own measurement error: Table 3 again, and P(damage) against σ.

The measurement noise is a pose.json's covariance (default: the committed ``samples/pose.json``, the
metrology's fit of the nominal pair). :func:`measurement_noise_sections` gives the report's two sections:
Table 3 where each assembly's true pose differs from the measured one by a draw of that error, and
P(damage) of Table 1's pose 1 planned at each σ(d_b) of the error's shape (:func:`sigma_figure`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from metrology.foundation.files import InputError
from metrology.foundation.profile import LENGTH_TOLERANCE_MM
from metrology.pose.pose_file import read_pose
from planner.checking.verdict import PoseUncertainty, path_p_damage, true_peak_d_b_mm
from planner.evaluation.pose_sets import PoseSetResult
from planner.evaluation.progress import log
from planner.evaluation.table1 import table1_poses
from planner.figures.plot import plot_p_damage_vs_sigma
from planner.model.damage import DamageModel
from planner.model.paper import tilt_term_mm
from planner.planning.paper import plan

#: Assemblies of the measurement-noise Table 3 (each costs one P(damage) integral).
MEASUREMENT_TABLE3_POSES = 2000
#: σ(d_b) grid (mm) of the P(damage)-against-σ figure.
SIGMA_D_B_GRID_MM = tuple(np.round(np.linspace(0.0, 0.04, 17), 6))


def default_measurement_pose() -> Path:
    """The repository's ``samples/pose.json``: the metrology's own fit of the nominal pair."""
    return Path(__file__).resolve().parents[2] / "samples" / "pose.json"


def measurement_uncertainty(path=None):
    """The metrology's measurement covariance from a pose.json
    (:class:`planner.checking.verdict.PoseUncertainty`).

    Parameters
    ----------
    path : path-like or None
        A pose.json; None = :func:`default_measurement_pose`.

    Raises
    ------
    InputError
        The file is missing or invalid (:func:`metrology.pose.pose_file.read_pose`).
    """
    record = read_pose(default_measurement_pose() if path is None else path)
    return PoseUncertainty.from_pose_covariance(
        record.covariance, record.direction_deg, record.tilt, source=f"{Path(record.source).name} covariance"
    )


def measurement_noise_sections(
    policy,
    profile,
    measured: PoseSetResult,
    rng: np.random.Generator,
    table1_csv,
    measurement_pose,
    seed: int,
    out: Path,
) -> list[str]:
    """Table 3 under the metrology's own σ, and P(damage) against σ; skipped (with a note) when the
    default sample pose is missing or invalid — a pose.json given by the caller must be valid."""
    try:
        uncertainty = measurement_uncertainty(measurement_pose)
    except InputError as err:
        if measurement_pose is not None:
            raise
        log(f"measurement-noise Table 3 skipped: {err}")
        return ["## Table 3 under measurement noise — skipped", "", f"No valid sample pose: {err}", ""]
    return measurement_table3(profile, measured, uncertainty, rng) + sigma_figure(
        policy, profile, table1_poses(table1_csv)[0], uncertainty, out, seed
    )


def measurement_table3(profile, measured: PoseSetResult, uncertainty, rng: np.random.Generator) -> list[str]:
    """Report lines: direct vs planned when the measured pose is off by the scan's own error.

    Each assembly draws one measurement error (the truth differs from the measured pose by it)
    and one O-ring strength; the path is the one planned for the measured pose. A verdict that
    ignores σ (strength only) is set beside the one over σ: what each calls SAFE, and how many of
    those really damage.
    """
    log("Table 3 under the metrology's measurement noise")
    damage = DamageModel.from_profile(profile)
    count = min(MEASUREMENT_TABLE3_POSES, measured.d_a_mm.size)
    d_a, extremes = measured.d_a_mm[:count], measured.engaged_lateral_mm[:count]
    tilt = np.asarray(tilt_term_mm(measured.theta_deg[:count], profile), dtype=float)
    truth_error = rng.standard_normal((count, 4)) @ uncertainty.factor().T
    strength_draw = rng.random(count)
    draws = uncertainty.errors()
    rows = []
    direct_within = d_a + tilt <= profile.d_bmax_mm + LENGTH_TOLERANCE_MM  # direct insertion keeps y = d_a
    planned_within = measured.within_d_bmax[:count]
    for label, lo, hi, within in (
        ("direct", d_a, d_a, direct_within),
        ("planned (`plan()`)", extremes[:, 0], extremes[:, 1], planned_within),
    ):
        true_peak = true_peak_d_b_mm(lo, hi, tilt, profile.lever_mm, truth_error)
        damaged = strength_draw < np.asarray(damage.p_damage(true_peak), dtype=float)
        strength_only = np.asarray(damage.p_damage(np.maximum(np.abs(lo), np.abs(hi)) + tilt), dtype=float)
        over_sigma = np.array(
            [
                path_p_damage([lo[i], hi[i]], tilt[i], profile.lever_mm, damage, draws).p_damage
                for i in range(count)
            ]
        )
        called_naive = within & (strength_only <= profile.max_p_damage)
        called = within & (over_sigma <= profile.max_p_damage)
        rows.append(
            f"| {label} | {damaged.mean():.4f} | {over_sigma.mean():.4f} | {called_naive.mean():.4f} | "
            f"{_fraction(damaged, called_naive)} | {called.mean():.4f} | {_fraction(damaged, called)} |"
        )
    sigma_d_b = uncertainty.sigma_d_b_mm(profile.lever_mm)
    return [
        "## Table 3 under the metrology's measurement noise",
        "",
        f"{count} of those poses, each now the *measured* pose of an assembly whose true pose differs by "
        f"one draw of the measurement error ({uncertainty.source}: σ(d_b) {1000 * sigma_d_b:.2f} µm), "
        "and one O-ring strength draw; the path is planned on the measured pose and applied open loop. "
        f'"Called SAFE" is the verdict at max_p_damage {profile.max_p_damage:g}: within d_bmax and '
        "P(damage) over the strength only, or over the strength and the scan's σ (what `oring plan` does).",
        "",
        "| method | fraction damaged (MC, true pose) | mean P(damage) over σ | called SAFE, strength only | "
        "damaged among those | called SAFE, over σ | damaged among those |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def _fraction(damaged: np.ndarray, called: np.ndarray) -> str:
    return f"{damaged[called].mean():.4f}" if called.any() else "—"


def sigma_figure(policy, profile, pose1, uncertainty, out: Path, seed: int) -> list[str]:
    """P(damage) of Table 1's pose 1, planned at each σ(d_b) of the scan's error shape; report lines."""
    number, d_a, theta = pose1
    log(f"P(damage) against σ(d_b), Table 1 pose {number}")
    scan_sigma = uncertainty.sigma_d_b_mm(profile.lever_mm)
    planned, direct = [], []
    for sigma in SIGMA_D_B_GRID_MM:
        scaled = (
            PoseUncertainty.none() if sigma == 0.0 else uncertainty.scaled_to(float(sigma), profile.lever_mm)
        )
        document = plan(d_a, theta, profile=profile, policy=policy, seed=seed, uncertainty=scaled).document
        planned.append(document["summary"]["p_damage"])
        direct.append(document["direct"]["p_damage"])
    planned = np.array(planned)
    name = "p_damage_vs_sigma_table1_pose1.png"
    plot_p_damage_vs_sigma(
        SIGMA_D_B_GRID_MM,
        {"planned": planned, "direct": np.array(direct)},
        out / name,
        max_p_damage=profile.max_p_damage,
        scan_sigma_d_b_mm=scan_sigma,
        title=f"Table 1 pose {number}: d_a {d_a:g} mm, θ {theta:g}°",
    )
    above = [s for s, p in zip(SIGMA_D_B_GRID_MM, planned) if p > profile.max_p_damage]
    where = (
        f"above max_p_damage {profile.max_p_damage:g} from σ(d_b) = {1000 * above[0]:.1f} µm on: rescan there"
        if above
        else "within max_p_damage over the whole grid"
    )
    table = [
        "| σ(d_b) µm | " + " | ".join(f"{1000 * s:.1f}" for s in SIGMA_D_B_GRID_MM) + " |",
        "|---|" + "---|" * len(SIGMA_D_B_GRID_MM),
        "| P(damage) planned | " + " | ".join(f"{p:.4f}" for p in planned) + " |",
    ]
    return [
        f"## P(damage) against σ(d_b) — Table 1 pose {number}",
        "",
        f"The scan's error shape ({uncertainty.source}) scaled to each σ(d_b), re-planned at each; "
        f"the scan's own σ(d_b) is {1000 * scan_sigma:.2f} µm. The planned path's P(damage) is {where}.",
        "",
        *table,
        "",
        f"![P(damage) vs σ]({name})",
        "",
    ]
