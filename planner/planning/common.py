"""What both contact models' planners share: the candidate search's options, its exploration, the ranking,
the verdict's sentence, the removal of needless reversals, and path.json's records of the policy and of
the uncertainty the verdict integrated over.

:func:`planner.planning.paper.plan` (one lateral axis) and :func:`planner.planning.vector.plan_xy` (x and y)
each roll out their own model's candidates; how candidates are sampled around the greedy path
(:func:`exploration_schedule`), which one is kept (:func:`safest_candidate`) and what the verdict says
(:func:`verdict_reason`) are one thing for both, written once here.
"""

from __future__ import annotations

from typing import Any, Iterator

import numpy as np

from metrology.foundation.files import InputError
from metrology.foundation.numbers import sigma_text
from metrology.foundation.profile import DeviceProfile
from planner.checking.common import PathCheck
from planner.checking.execution import EXECUTION_SEED
from planner.checking.verdict import MC_SAMPLES, MC_SEED
from planner.model.reasons import ACTUATOR_TOO_COARSE, NO_SAFE_PATH_FOUND, SCAN_TOO_UNCERTAIN
from planner.paths.reversals import engaged_targets, held_actions, without_needless_reversals
from planner.planning.options import DEFAULT_BEAM_WIDTH, DEFAULT_CANDIDATES

__all__ = [
    "DEFAULT_BEAM_WIDTH",
    "DEFAULT_CANDIDATES",
    "CANDIDATE_EPSILON_RANGE",
    "CANDIDATE_TEMPERATURE_RANGE",
    "check_search_options",
    "exploration_schedule",
    "safest_candidate",
    "policy_record",
    "verdict_reason",
    "uncertainty_record",
    "execution_record",
    "without_needless_reversals_checked",
]

#: Range of ε over the ε-greedy candidates (paper Eq. 10's behaviour policy): from close
#: neighbours of the greedy path to broader explorations of it.
CANDIDATE_EPSILON_RANGE = (0.02, 0.2)
#: Range (geometric) of Boltzmann temperatures, in return units, over the other candidates:
#: the Q gap of "one lateral step less at contact" is ~1e-3 Z, below what a small net resolves
#: reliably, so these candidates try the near-tied moves and the checker keeps the best.
CANDIDATE_TEMPERATURE_RANGE = (3e-4, 1e-2)


def check_search_options(**values) -> None:
    """``n_candidates`` ≥ 1, ``seed`` ≥ 0, ``beam_width`` ≥ 0, each an integer (not a bool)."""
    lowest = {"n_candidates": 1, "seed": 0, "beam_width": 0}
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lowest[name]:
            kind = "a positive" if lowest[name] else "a non-negative"
            raise InputError(f"{name}: must be {kind} integer, got {value!r}")


def exploration_schedule(n_candidates: int) -> tuple[np.ndarray, np.ndarray]:
    """``(epsilon, temperature)``, each (n_candidates,): candidate 0 greedy, the odd ones Boltzmann
    (:data:`CANDIDATE_TEMPERATURE_RANGE`, geometric), the other even ones ε-greedy
    (:data:`CANDIDATE_EPSILON_RANGE`)."""
    index = np.arange(n_candidates)
    boltzmann = index % 2 == 1
    epsilon_greedy = (index % 2 == 0) & (index > 0)
    epsilon = np.zeros(n_candidates)
    temperature = np.zeros(n_candidates)
    if epsilon_greedy.any():
        epsilon[epsilon_greedy] = np.linspace(*CANDIDATE_EPSILON_RANGE, num=int(epsilon_greedy.sum()))
    if boltzmann.any():
        temperature[boltzmann] = np.geomspace(*CANDIDATE_TEMPERATURE_RANGE, num=int(boltzmann.sum()))
    return epsilon, temperature


def safest_candidate(candidates: Iterator[tuple[int, Any]], judge, lateral_moves):
    """``(index, path, check, n_within)`` of the best candidate within ``d_bmax`` (the greedy one, the
    first yielded, when none is); n_within counts the candidates within ``d_bmax``.

    Best: least likely to damage, then the lowest peak, the shortest, the least actuator travel
    (``lateral_moves(path)``), the lowest index. Either model's paths and checks.
    """
    best, greedy, n_within = None, None, 0
    for index, path in candidates:
        verdict = judge(path)
        if greedy is None:
            greedy = (index, path, verdict)
        if not verdict.within_d_bmax:
            continue
        n_within += 1
        peak = verdict.max_contact_d_b_mm  # the verdict's own peak: with the measured form where it is known
        peak = peak if verdict.max_contact_d_b_with_form_mm is None else verdict.max_contact_d_b_with_form_mm
        key = (verdict.p_damage, peak, verdict.n_steps, lateral_moves(path), index)
        if best is None or key < best[0]:
            best = (key, index, path, verdict)
    if best is None:
        return (*greedy, 0)
    return (*best[1:], n_within)


def verdict_reason(
    label: str, n_within: int, verdict: PathCheck, profile: DeviceProfile, sigma_d_b_mm: float
) -> tuple[str | None, str]:
    """``(cause or None, sentence)`` for the selected candidate, named ``label`` (either model)."""
    p, p_limit = verdict.p_damage, profile.max_p_damage
    if n_within == 0:
        return NO_SAFE_PATH_FOUND, (
            f"none of the candidate paths stays within d_bmax {profile.d_bmax_mm:g} mm (greedy: "
            + ("not seated" if not verdict.reached else _peak_text(verdict))
            + ")"
        )
    if verdict.safe:
        return None, (
            f"{label}, safest of {n_within} within d_bmax: P(damage) {100 * p:.2f}% "
            f"≤ max_p_damage {100 * p_limit:g}%, {_peak_text(verdict)} "
            f"≤ d_bmax {profile.d_bmax_mm:g} mm in {verdict.n_steps} moves"
        )
    if verdict.p_damage_strength_only <= p_limit and _actuator_decides(verdict, profile):
        return ACTUATOR_TOO_COARSE, _actuator_sentence(verdict, profile)
    if verdict.p_damage_strength_only <= p_limit:
        # With a real stage p is the total (measurement and actuator): quote the scan's own share too.
        alone = (
            ""
            if profile.actuator.is_exact
            else f" and the actuator's errors, {100 * verdict.p_damage_measurement_only:.2f}% over the "
            "measurement uncertainty alone"
        )
        return SCAN_TOO_UNCERTAIN, (
            f"σ(d_b) {sigma_text(sigma_d_b_mm)} mm is too uncertain to call any path safe: rescan (the "
            f"safest path carries P(damage) {100 * p:.2f}% > max_p_damage {100 * p_limit:g}% over the "
            f"measurement uncertainty{alone}, "
            f"{100 * verdict.p_damage_strength_only:.2f}% at the measured pose)"
        )
    return NO_SAFE_PATH_FOUND, (
        f"no candidate path meets max_p_damage {100 * p_limit:g}%: the safest ({_peak_text(verdict)}) "
        f"carries P(damage) {100 * p:.2f}%"
    )


def _peak_text(verdict: PathCheck) -> str:
    """The peak a sentence quotes: the axes' and, where the pose carries the parts' form, the verdict's."""
    formed = verdict.max_contact_d_b_with_form_mm
    extra = "" if formed is None else f" ({formed:.4f} mm with the measured form)"
    return f"peak contact d_b {verdict.max_contact_d_b_mm:.4f} mm{extra}"


def _actuator_decides(verdict: PathCheck, profile: DeviceProfile) -> bool:
    """Whether the actuator's errors, not the scan's, are what keeps the safest path from being safe: the
    larger of the two terms (each with the strength) decides, the scan where the actuator is exact."""
    return (
        not profile.actuator.is_exact and verdict.p_damage_execution_only > verdict.p_damage_measurement_only
    )


def _actuator_sentence(verdict: PathCheck, profile: DeviceProfile) -> str:
    a, p_limit = profile.actuator, profile.max_p_damage
    return (
        f"actuator too coarse to call any path safe (step 1σ {a.step_error_mm:g} mm, backlash "
        f"{a.backlash_mm:g} mm, repeatability {a.repeatability_mm:g} mm): the safest path carries P(damage) "
        f"{100 * verdict.p_damage:.2f}% > max_p_damage {100 * p_limit:g}%, "
        f"{100 * verdict.p_damage_execution_only:.2f}% over the actuator's errors alone, "
        f"{100 * verdict.p_damage_measurement_only:.2f}% over the measurement uncertainty alone"
    )


def execution_record(profile: DeviceProfile) -> dict:
    """path.json's ``execution_uncertainty``: the ``[actuator]`` errors the verdict integrated over, how."""
    exact = profile.actuator.is_exact
    return {
        **profile.actuator.to_dict(),
        "integral": "none (exact actuator)" if exact else "Monte Carlo",
        "mc_samples": 0 if exact else MC_SAMPLES,
        "mc_seed": EXECUTION_SEED,
    }


def policy_record(policy, n_candidates: int, beam_width: int, seed: int, candidate: int) -> dict:
    """path.json's ``policy`` (either model): the weights that planned (name, algorithm, hashes), the
    search's options and the index of the candidate kept."""
    return {
        "name": policy.name,
        "algorithm": policy.algorithm,
        "dueling": bool(policy.metadata["dueling"]),
        "sha256": policy.sha256,
        "tensors_sha256": policy.tensors_sha256,
        "n_candidates": n_candidates,
        "beam_width": beam_width,
        "seed": seed,
        "candidate": candidate,
    }


def uncertainty_record(source: str, sigma_d_b_mm: float, layout, covariance, verdict: PathCheck) -> dict:
    """path.json's ``pose.measurement_uncertainty`` (either model): the covariance (4, 4) in ``layout``'s
    order that the verdict integrated over, and how."""
    exact = not np.any(np.asarray(covariance, dtype=np.float64))
    return {
        "source": source,
        "sigma_d_b_mm": sigma_d_b_mm,
        "layout": list(layout),
        "covariance": [[float(v) for v in row] for row in covariance],
        "integral": "none (exact pose)" if exact else "Monte Carlo",
        "mc_samples": 0 if exact else MC_SAMPLES,
        "mc_seed": MC_SEED,
        "p_damage_stderr": verdict.p_damage_stderr,
    }


#: A re-checked peak or P(damage) this much above the original is "higher" (float noise only: the states
#: of a path without a dither are states it already visits, computed by the same floats).
NO_HIGHER_MM = 1e-12
NO_HIGHER_P = 1e-15


def without_needless_reversals_checked(
    path, verdict: PathCheck, remake, judge, action_table, profile: DeviceProfile
):
    """The path with the lateral moves its verdict does not need taken out, and its check: ``(path, check)``.

    First, for each correction the path's engaged states hold, the path that makes it in the approach and
    then only inserts (:func:`planner.paths.reversals.held_actions`: no lateral move in contact): under
    either contact model a state's deviation does not depend on its depth, so such a path's peak is that
    correction's, never above the path's own. The best of those that the planner's own ranking (P(damage),
    the peak, the moves, the lateral steps: :func:`safest_candidate`) puts no lower than the path, and that
    is as safe, replaces it; then every reversal left is taken out
    (:func:`planner.paths.reversals.without_needless_reversals`) where the path without it is as safe, with
    no higher peak contact ``d_b``, no higher P(damage) and no more moves. Each path is judged by the
    checker, re-derived from its pose. A path not within ``d_bmax`` is returned as it is.

    Parameters
    ----------
    path : PlannedPath or PlannedPathXY
        The chosen path.
    verdict : PathCheck
        Its check.
    remake : callable, actions → path
        The model's rollout from the same pose.
    judge : callable, path → PathCheck
        The model's checker with the pose's uncertainty (the same draws as the verdict's).
    action_table : tuple of tuple of int
        The model's actions.
    profile : DeviceProfile
        Where the contact stage begins.
    """
    if not verdict.within_d_bmax:
        return path, verdict
    checked = {path.actions: (path, verdict)}

    def judged(actions: tuple[int, ...]):
        if actions not in checked:
            candidate = remake(actions)
            checked[actions] = (candidate, judge(candidate))
        return checked[actions][1]

    def as_safe(check: PathCheck) -> bool:
        return check.within_d_bmax and (check.safe or not verdict.safe)

    n_approach = profile.n_axial_moves - profile.n_contact_moves
    original = _rank(verdict, path.actions, action_table)
    held = [
        actions
        for target in engaged_targets(path.actions, action_table, n_approach)
        for actions in (held_actions(target, action_table, profile.n_axial_moves, n_approach),)
        if as_safe(judged(actions)) and _rank(judged(actions), actions, action_table)[:4] <= original[:4]
    ]
    start = min(held, key=lambda a: _rank(checked[a][1], a, action_table), default=path.actions)
    base = checked[start][1]

    def accept(actions: tuple[int, ...]) -> bool:
        check = judged(actions)
        return (
            as_safe(check)
            and check.max_contact_d_b_mm <= base.max_contact_d_b_mm + NO_HIGHER_MM
            and check.p_damage <= base.p_damage + NO_HIGHER_P
            and len(actions) <= len(start)
        )

    return checked[without_needless_reversals(start, action_table, accept)]


def _rank(check: PathCheck, actions: tuple[int, ...], action_table) -> tuple:
    """Lower is better: P(damage), the peak, the moves, the lateral steps, then the actions themselves."""
    lateral = sum(abs(v) for a in actions for v in action_table[a][:-1])
    return (check.p_damage, check.max_contact_d_b_mm, len(actions), lateral, actions)
