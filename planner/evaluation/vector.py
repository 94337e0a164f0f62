"""``oring evaluate``'s side-by-side sections: the paper's contact model beside the vector one.

:func:`vector_sections` adds to the report (:func:`planner.evaluation.evaluate.evaluate`):

* Table 2 under both models: each Table 1 pose (magnitudes ``d_a``, ``θ``) planned by the paper
  model's ``plan()`` and, with seeded random offset and tilt directions, by the vector model's
  :func:`planner.planning.vector.plan_xy`; peak contact ``d_b`` and floor of each, and the exact
  oracle's peak (:func:`planner.planning.oracle.oracle_xy`) as the vector model's yardstick;
* Table 3's Monte Carlo on the same poses: direct insertion, the paper plan and the vector plan,
  each assembly one O-ring strength draw shared by every method. Direct insertion and the paper
  plan are judged twice: by the paper's worst case (offset and tilt aligned) and by the vector
  model at the directions drawn — the O-rings' own geometry, i.e. what the parts really see;
* the feasible region of both models (:mod:`planner.evaluation.feasible`), one plot.

The poses are exact (no measurement noise): P(damage) is over the O-ring strength only.
Directions and strength draws come from their own stream, ``default_rng([seed, DIRECTION_STREAM])``,
so the paper sections' numbers do not move when these are added.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from metrology.foundation.profile import LENGTH_TOLERANCE_MM, DeviceProfile
from planner.checking.verdict import true_peak_d_b_mm
from planner.evaluation.feasible import FeasibleRegion, feasible_region
from planner.evaluation.progress import log
from planner.figures.compare import plot_feasible_region
from planner.model.contact import contact_deviations_mm, contact_span_mm
from planner.model.damage import DamageModel
from planner.planning.oracle import oracle_xy
from planner.planning.vector import plan_xy
from planner.policy.policy_file import Policy

__all__ = [
    "VECTOR_POSES",
    "DIRECTION_STREAM",
    "VectorPlans",
    "random_directions",
    "plan_vector_poses",
    "vector_peak_along_offset_mm",
    "vector_sections",
]

#: Poses of the side-by-side Monte Carlo (each one ``plan_xy`` call), by default.
VECTOR_POSES = 300
#: Second seed word of the directions' and strength draws' stream.
DIRECTION_STREAM = 0x5EC7
#: Poses between two progress calls of :func:`plan_vector_poses`.
PROGRESS_EVERY = 500
#: Offsets the feasible-region figure samples, 0 to the capture range.
REGION_OFFSETS = 9


def random_directions(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n offset and n tilt directions, independent and uniform: two (n, 2) arrays of unit vectors."""
    angles = rng.uniform(0.0, 2.0 * math.pi, size=(2, n))
    return (
        np.column_stack([np.cos(angles[0]), np.sin(angles[0])]),
        np.column_stack([np.cos(angles[1]), np.sin(angles[1])]),
    )


def _direction_deg(unit: np.ndarray) -> float:
    return math.degrees(math.atan2(float(unit[1]), float(unit[0]))) % 360.0


def vector_peak_along_offset_mm(lateral_min_mm, lateral_max_mm, offset_unit, tilt, profile: DeviceProfile):
    """Vector-model peak (mm) of paths corrected along the offset direction only (the paper's plane).

    A paper-model path keeps the inner axis at ``y·u`` in the mating plane (``u`` the offset's
    direction, ``y`` its signed lateral offset, ``d_a`` at the start); its rings sit at
    ``y·u + z_k·τ``. Each ``|y·u + z_k·τ|`` is convex in ``y``, so the peak over the engaged states
    is at one of the two extremes of ``y``.

    Parameters
    ----------
    lateral_min_mm, lateral_max_mm : (n,) float, mm
        Extremes of ``y`` over each path's engaged states (direct insertion: both ``d_a``).
    offset_unit : (n, 2) float
    tilt : (n, 2) float
    profile : DeviceProfile

    Returns
    -------
    (n,) float, mm
    """
    zero = np.zeros_like(np.asarray(tilt, dtype=float))
    peaks = [
        contact_deviations_mm(
            np.asarray(y, dtype=float)[:, None] * offset_unit, tilt, zero, profile.contact_planes_mm
        ).max(axis=1)
        for y in (lateral_min_mm, lateral_max_mm)
    ]
    return np.maximum(*peaks)


@dataclass(frozen=True)
class VectorPlans:
    """``plan_xy`` on n poses, each document's numbers.

    Attributes
    ----------
    offset_mm, tilt : (n, 2) float
        The poses (mm; ``|τ| = sin θ``).
    safe : (n,) bool
        ``PlanResult.safe``.
    peak_mm : (n,) float, mm
        ``summary.max_contact_d_b_mm`` (NaN where the path never engaged).
    p_damage : (n,) float
        ``summary.p_damage`` (strength only: the poses are exact).
    direct_peak_mm, direct_p_damage : (n,) float
        The document's ``direct`` entry: the same pose inserted without correction.
    n_moves : (n,) int
    source : tuple of str
        Which candidate won (``greedy | sampled | beam | oracle``).
    policy : dict
        The documents' ``policy`` entry (name, sha256, ...) of the first pose.
    """

    offset_mm: np.ndarray
    tilt: np.ndarray
    safe: np.ndarray
    peak_mm: np.ndarray
    p_damage: np.ndarray
    direct_peak_mm: np.ndarray
    direct_p_damage: np.ndarray
    n_moves: np.ndarray
    source: tuple[str, ...]
    policy: dict


def plan_vector_poses(
    offset_mm,
    tilt,
    profile: DeviceProfile,
    policy: Policy,
    *,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> VectorPlans:
    """Run :func:`planner.planning.vector.plan_xy` on each pose ((n, 2) offsets mm, (n, 2) tilts).

    ``progress(done, n)``, when given, is called after every :data:`PROGRESS_EVERY` poses.
    """
    offset_mm, tilt = np.asarray(offset_mm, dtype=float), np.asarray(tilt, dtype=float)
    rows = []
    for i, (o, t) in enumerate(zip(offset_mm, tilt)):
        if progress is not None and i and i % PROGRESS_EVERY == 0:
            progress(i, len(offset_mm))
        result = plan_xy(o, t, profile=profile, policy=policy, seed=seed)
        summary, direct = result.document["summary"], result.document["direct"]
        rows.append(
            (
                result.safe,
                _number(summary["max_contact_d_b_mm"]),
                summary["p_damage"],
                _number(direct["max_contact_d_b_mm"]),
                direct["p_damage"],
                summary["n_steps"],
                result.source,
                result.document["policy"],
            )
        )
    safe, peak, p, direct_peak, direct_p, n_moves, source, policies = zip(*rows)
    return VectorPlans(
        offset_mm=offset_mm,
        tilt=tilt,
        safe=np.array(safe, dtype=bool),
        peak_mm=np.array(peak),
        p_damage=np.array(p, dtype=float),
        direct_peak_mm=np.array(direct_peak),
        direct_p_damage=np.array(direct_p, dtype=float),
        n_moves=np.array(n_moves, dtype=int),
        source=tuple(source),
        policy=dict(policies[0]),
    )


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def vector_sections(
    profile: DeviceProfile,
    vector_policy: Policy,
    paper_table2,
    measured,
    *,
    n_vector: int,
    seed: int,
    out: Path,
    region: FeasibleRegion | None = None,
) -> list[str]:
    """The report's side-by-side sections (module docstring).

    Parameters
    ----------
    profile : DeviceProfile
    vector_policy : Policy
        A vector-model policy (:func:`planner.policy.policy_file.load_model_policy`).
    paper_table2 : sequence of (int, float, float, PlanResult)
        Table 1's poses (number, d_a mm, θ deg) and the paper ``plan()``'s result for each.
    measured : planner.evaluation.pose_sets.PoseSetResult
        ``plan()`` on poses over Table 1's ranges (the paper Table 3's poses); the first
        ``n_vector`` are reused.
    n_vector : int
        Poses of the side-by-side Monte Carlo.
    seed : int
        Seeds the directions, the strength draws and ``plan_xy``'s candidates.
    out : Path
        Folder of the figure.
    region : FeasibleRegion, optional
        The feasible region to report; default :func:`planner.evaluation.feasible.feasible_region` at
        :data:`REGION_OFFSETS` offsets.
    """
    rng = np.random.default_rng([seed, DIRECTION_STREAM])
    if region is None:
        log("feasible region of both models (exact oracle per direction)")
        region = feasible_region(profile, n_offsets=REGION_OFFSETS)
    return (
        _table2_both(profile, vector_policy, paper_table2, rng, seed)
        + _table3_both(profile, vector_policy, measured, n_vector, rng, seed)
        + _feasible_region_section(region, profile, out)
    )


def _table2_both(profile, vector_policy, paper_table2, rng, seed: int) -> list[str]:
    """Table 2's columns for Table 1's poses under both models, the oracle beside the vector plan."""
    log("Table 2 under both contact models")
    d_a = np.array([row[1] for row in paper_table2], dtype=float)
    sin_theta = np.sin(np.radians([row[2] for row in paper_table2]))
    offset_unit, tilt_unit = random_directions(rng, d_a.size)
    plans = plan_vector_poses(
        d_a[:, None] * offset_unit, sin_theta[:, None] * tilt_unit, profile, vector_policy, seed=seed
    )
    lines = [
        "## Table 2 under both contact models — paper `plan()` vs vector `plan_xy`",
        "",
        f"Table 1's magnitudes; for the vector model each pose gets an offset and a tilt direction drawn "
        f"uniformly and independently (`default_rng([{seed}, {DIRECTION_STREAM:#x}])`). Floors: paper "
        f"d·sin θ (one lateral axis), vector span·sin θ/2 (centred between the contact planes "
        f"{list(profile.contact_planes_mm)} mm). Vector policy `{plans.policy.get('name')}` "
        f"(sha256 {str(plans.policy.get('sha256', ''))[:12]}…).",
        "",
        "| No. | d_a | θ (°) | offset ° | tilt ° | paper floor | paper peak | paper P(damage) | vector floor "
        "| vector peak | oracle peak | vector P(damage) | source | safe paper / vector |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, (number, _, theta, paper) in enumerate(paper_table2):
        oracle_peak = oracle_xy(plans.offset_mm[i], plans.tilt[i], profile).peak_d_b_mm
        summary = paper.document["summary"]
        lines.append(
            f"| {number} | {d_a[i]:.3f} | {theta:.3f} | {_direction_deg(offset_unit[i]):.0f} | "
            f"{_direction_deg(tilt_unit[i]):.0f} | {profile.tilt_term_mm(theta):.4f} | "
            f"{summary['max_contact_d_b_mm']:.4f} | {summary['p_damage']:.2e} | "
            f"{contact_span_mm(profile) * sin_theta[i] / 2.0:.4f} | {plans.peak_mm[i]:.4f} | "
            f"{oracle_peak:.4f} | {plans.p_damage[i]:.2e} | {plans.source[i]} | "
            f"{'yes' if paper.safe else 'NO'} / {'yes' if plans.safe[i] else 'NO'} |"
        )
    return lines + [""]


def _table3_both(profile, vector_policy, measured, n_vector: int, rng, seed: int) -> list[str]:
    """Table 3's Monte Carlo on the same poses: direct, paper plan, vector plan, under both models."""
    count = min(int(n_vector), measured.d_a_mm.size)
    log(f"Table 3 under both contact models: {count} poses")
    d_a, theta = measured.d_a_mm[:count], measured.theta_deg[:count]
    offset_unit, tilt_unit = random_directions(rng, count)
    tilt = np.sin(np.radians(theta))[:, None] * tilt_unit
    plans = plan_vector_poses(d_a[:, None] * offset_unit, tilt, profile, vector_policy, seed=seed)
    lo, hi = measured.engaged_lateral_mm[:count, 0], measured.engaged_lateral_mm[:count, 1]
    tilt_mm = np.asarray(profile.tilt_term_mm(theta), dtype=float)
    no_error = np.zeros((count, 4))
    damage = DamageModel.from_profile(profile)
    strength_draw = rng.random(count)  # one O-ring per assembly, the same for every method
    vector_peak_of_paper = vector_peak_along_offset_mm(lo, hi, offset_unit, tilt, profile)
    rows = (
        (
            "direct",
            "paper (worst case)",
            true_peak_d_b_mm(d_a, d_a, tilt_mm, profile.lever_mm, no_error),
            None,
        ),
        ("direct", "vector (directions drawn)", plans.direct_peak_mm, None),
        (
            "paper plan `plan()`",
            "paper (worst case)",
            measured.peak_contact_d_b_mm[:count],
            measured.safe[:count],
        ),
        ("paper plan `plan()`", "vector (directions drawn)", vector_peak_of_paper, None),
        ("vector plan `plan_xy`", "vector", plans.peak_mm, plans.safe),
    )
    lines = [
        "## Table 3 under both contact models (Monte Carlo, damage model)",
        "",
        f"The first {count} poses of Table 3's set (Table 1's ranges), each with an offset and a tilt "
        f"direction drawn uniformly and independently (seed {seed}); each assembly draws one O-ring "
        "strength, the same for every row. A paper-model path is corrected along the offset direction only: "
        "the paper's worst case takes the tilt in that plane, the vector model takes the tilt's drawn "
        "direction (what the parts see). Safe: seated, every contact state within d_bmax "
        f"{profile.d_bmax_mm:g} mm and P(damage) ≤ max_p_damage {profile.max_p_damage:g} (the planners' own "
        "verdict for their plans).",
        "",
        "| method | judged by | fraction damaged (MC) | mean P(damage) | max P(damage) | safe | "
        "median peak contact d_b | max peak contact d_b |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for method, judged, peak, verdict in rows:
        p = np.asarray(damage.p_damage(np.nan_to_num(peak, nan=0.0)), dtype=float)
        safe = _safe_at(peak, p, profile) if verdict is None else verdict
        lines.append(
            f"| {method} | {judged} | {np.mean(strength_draw < p):.4f} | {p.mean():.3e} | {p.max():.3e} | "
            f"{np.mean(safe):.4f} | {np.nanmedian(peak):.4f} | {np.nanmax(peak):.4f} |"
        )
    sources = {name: plans.source.count(name) for name in sorted(set(plans.source))}
    return lines + [
        "",
        "`plan_xy`'s winning candidates: "
        + ", ".join(f"{k} {v}" for k, v in sources.items())
        + f"; median moves {np.median(plans.n_moves):.0f}.",
        "",
    ]


def _safe_at(peak_mm: np.ndarray, p_damage: np.ndarray, profile: DeviceProfile) -> np.ndarray:
    """(n,) bool: a seated path with this peak (mm) and P(damage) is safe at zero measurement uncertainty."""
    return (
        np.isfinite(peak_mm)
        & (peak_mm <= profile.d_bmax_mm + LENGTH_TOLERANCE_MM)
        & (p_damage <= profile.max_p_damage)
    )


def _feasible_region_section(region: FeasibleRegion, profile, out: Path) -> list[str]:
    """Largest safe tilt against d_a for both models: a table and the figure."""
    name = "feasible_region.png"
    plot_feasible_region(region, out / name)
    directions = ", ".join(f"({a:g}°, {b:g}°)" for a, b in region.directions_deg)
    lines = [
        "## Feasible region — the largest tilt with a safe path, against d_a",
        "",
        f"Safe peak L = {region.largest_safe_d_b_mm:.4f} mm (d_bmax {profile.d_bmax_mm:g} mm and "
        f"max_p_damage {profile.max_p_damage:g}). Paper model: its floor rule d·sin θ + step/2 ≤ L "
        "(`planner.checking.paper`). Vector model: the analytic line d·sin θ/2 + diagonal step/2 ≤ L "
        "(`max_feasible_tilt_deg`), and the exact oracle's largest safe tilt (scan upward from the analytic "
        f"line, then bisection to {region.tolerance_deg:g}°), the worst over the (offset, tilt) directions "
        f"{directions}: the direction matters only through where the actuator's grid misses the centre, by "
        "at most half a diagonal step. No path of any grid is safe beyond d·sin θ/2 = L, θ = "
        f"{region.centred_limit_deg:.4f}°.",
        "",
        "| d_a (mm) | paper θ_max (°) | vector θ_max, oracle (°) | vector θ_max, analytic (°) | ratio "
        "oracle/paper |",
        "|---|---|---|---|---|",
    ]
    for x, paper, vector in zip(region.d_a_mm, region.paper_deg, region.vector_oracle_deg):
        ratio = f"{vector / paper:.2f}" if paper > 0 else "—"
        lines.append(f"| {x:.3f} | {paper:.4f} | {vector:.4f} | {region.vector_analytic_deg:.4f} | {ratio} |")
    return lines + ["", f"![feasible region]({name})", ""]
