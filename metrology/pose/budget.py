"""The uncertainty budget of a pose (SPEC §3, "Uncertainty"): each contribution, evaluated and named.

Each part's covariance is a sum of named parts, each in the fit's own parameters (shifts along
``fit.basis``, tilts toward it, each step's radius: (4 + K) × (4 + K), the nominal step first):

* ``points`` and ``unseen_form`` — the fit's own, from the points and from the form its view cannot see
  (``CylinderFit.covariance_parts``, written by the fit; where a fit carries no split, its whole covariance
  is one part, ``points_and_unseen_form``);
* ``scanner`` — the scanner's specification, a Type B term (:mod:`metrology.pose.scanner_terms`), or, with a
  station calibration, ``station`` in its place (:mod:`metrology.pose.station_file`, added to the pose);
* ``temperature`` — the radii at 20 °C.

The measurement writes every part into the fit's ``covariance_parts`` too (where the fit keeps one), so the
fit's covariance and σ are their sum.

The relative pose is a smooth map of both fits' axis parameters and the datum's axial position
(:func:`metrology.pose.relative.pose_jacobian`), so every part's share of the 4 × 4 covariance of (offset,
tilt) is ``J C_k Jᵀ``; the datum's is its own; the station's is in the pose already. These shares sum to
the pose's covariance, and each one's share of ``d_a``, ``θ`` and ``d_b`` is ``g C_k gᵀ`` along the same
first-order gradients ``g`` as the combined σ (:func:`metrology.pose.relative.scalar_gradients`): the
combined standard uncertainty is the root sum of squares of the rows.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from metrology.fitting.result import CylinderFit
from metrology.foundation.numbers import is_number, uncertainty
from metrology.pose.relative import (
    RelativePose,
    oriented_pair,
    pose_jacobian,
    scalar_gradients,
    scalar_sigmas,
)

#: The contributions in the order pose.json lists them (those a measurement has).
CONTRIBUTIONS = (
    "points",
    "unseen_form",
    "points_and_unseen_form",
    "scanner",
    "station",
    "temperature",
    "datum",
)
#: Where a fit carries no split of its covariance: its whole covariance, under this name.
UNSPLIT_FIT_PART = "points_and_unseen_form"
#: The budget's quantities, each with its pose.json key.
QUANTITIES = ("d_a_mm", "theta_deg", "d_b_mm", "inner_radius_mm", "outer_radius_mm")


def fit_parts(fit: CylinderFit) -> dict[str, np.ndarray]:
    """The fit's own covariance parts, (4 + K, 4 + K) each: its ``covariance_parts`` where it has them,
    else its whole covariance as one (the steps' radii uncorrelated, as far as it says)."""
    parts = getattr(fit, "covariance_parts", None)
    if parts:
        return {name: np.asarray(matrix, dtype=np.float64).copy() for name, matrix in parts.items()}
    whole = np.zeros((4 + len(fit.steps), 4 + len(fit.steps)))
    whole[:4, :4] = np.asarray(fit.axis_covariance, dtype=np.float64)
    whole[4:, 4:] = np.diag([float(step.sigma_radius_mm) ** 2 for step in fit.steps])
    whole[4, 4] = float(fit.sigma_radius_mm) ** 2
    return {UNSPLIT_FIT_PART: whole}


def _oriented_parts(fit: CylinderFit, oriented: CylinderFit, parts: dict) -> dict:
    """``parts`` in the oriented fit's parameters: a flipped direction flips both tilts' signs."""
    if float(np.dot(fit.cylinder.direction, oriented.cylinder.direction)) > 0:
        return parts
    flip = np.ones(max(matrix.shape[0] for matrix in parts.values()))
    flip[2:4] = -1.0
    return {
        name: matrix * np.outer(flip[: matrix.shape[0]], flip[: matrix.shape[0]])
        for name, matrix in parts.items()
    }


def pose_shares(
    inner: CylinderFit,
    outer: CylinderFit,
    inner_parts: dict,
    outer_parts: dict,
    pose: RelativePose,
    pose_parts: dict | None = None,
    parts_named=CONTRIBUTIONS,
) -> dict[str, np.ndarray]:
    """Each contribution's (4, 4) share of the pose's covariance of (offset x, y, tilt x, y) (of the parts'
    axis blocks: ``[:4, :4]``).

    Parameters
    ----------
    inner, outer : CylinderFit
        The fits the pose was computed from (either orientation).
    inner_parts, outer_parts : dict name → (4 + K, 4 + K)
        Their covariance parts, in each fit's own parameters.
    pose : RelativePose
        The pose (its datum's axial position and σ give the ``datum`` share).
    pose_parts : dict name → (4, 4) or None
        Shares that enter at the pose itself (a station calibration's, the scanner's correlation).
    parts_named : tuple of str
        The contributions to share out (:data:`CONTRIBUTIONS`).
    """
    oriented_inner, oriented_outer = oriented_pair(inner, outer)
    parts_i = _oriented_parts(inner, oriented_inner, inner_parts)
    parts_o = _oriented_parts(outer, oriented_outer, outer_parts)
    jacobian = pose_jacobian(oriented_inner, oriented_outer, pose.mating_plane.axial_mm)
    shares = {}
    for name in parts_named:
        share = np.zeros((4, 4))
        if name in parts_i:
            share += jacobian[:, :4] @ parts_i[name][:4, :4] @ jacobian[:, :4].T
        if name in parts_o:
            share += jacobian[:, 4:8] @ parts_o[name][:4, :4] @ jacobian[:, 4:8].T
        if name == "datum":
            share += np.outer(jacobian[:, 8], jacobian[:, 8]) * float(pose.mating_plane.sigma_axial_mm) ** 2
        if pose_parts and name in pose_parts:
            share += np.asarray(pose_parts[name], dtype=np.float64)
        if name in parts_i or name in parts_o or name == "datum" or (pose_parts and name in pose_parts):
            shares[name] = 0.5 * (share + share.T)
    return shares


def _oriented_moves(fit: CylinderFit, oriented: CylinderFit, moves: np.ndarray) -> np.ndarray:
    """``moves`` (rows of the fit's axis parameters) in the oriented fit's: a flipped direction flips the
    tilts' signs."""
    moves = np.asarray(moves, dtype=np.float64)[:, :4].copy()
    if float(np.dot(fit.cylinder.direction, oriented.cylinder.direction)) < 0:
        moves[:, 2:4] *= -1.0
    return moves


def correlated_share(inner: CylinderFit, outer: CylinderFit, moves, own, pose: RelativePose) -> np.ndarray:
    """What one error acting on both parts changes in the pose's covariance, (4, 4): its joint share less
    the shares of each part's own evaluation of it.

    Parameters
    ----------
    inner, outer : CylinderFit
        The fits the pose was computed from (either orientation).
    moves : ((n, ≥ 4), (n, ≥ 4)) float
        Row k of each: what the same k-th error, at its standard uncertainty, moves that part by (in its
        own parameters; :func:`metrology.pose.scanner_terms.pair_scanner_moves`).
    own : ((4 + K, 4 + K), (4 + K, 4 + K)) float
        Each part's own covariance of the error (evaluated on the part alone), in the pose already.
    pose : RelativePose

    The pose's covariance then holds ``Σ_k (J_i m_ik + J_o m_ok)(J_i m_ik + J_o m_ok)ᵀ`` for the error:
    an error that moves both axes alike moves their offset and tilt not at all.
    """
    oriented_inner, oriented_outer = oriented_pair(inner, outer)
    jacobian = pose_jacobian(oriented_inner, oriented_outer, pose.mating_plane.axial_mm)
    both = (
        jacobian[:, :4] @ _oriented_moves(inner, oriented_inner, moves[0]).T
        + jacobian[:, 4:8] @ _oriented_moves(outer, oriented_outer, moves[1]).T
    )
    joint = both @ both.T
    separate = pose_shares(inner, outer, {"own": own[0]}, {"own": own[1]}, pose, parts_named=("own",))
    return joint - separate["own"]


def with_added_covariance(pose: RelativePose, extra) -> RelativePose:
    """``pose`` whose covariance gains ``extra`` (4, 4), its σ of ``d_a``, ``θ``, ``d_b`` from the sum."""
    covariance = np.asarray(pose.covariance, dtype=np.float64) + np.asarray(extra, dtype=np.float64)
    covariance = 0.5 * (covariance + covariance.T)
    theta = math.radians(pose.theta_deg)
    sigma_d_a, sigma_theta, sigma_d_b = scalar_sigmas(
        covariance, pose.offset_mm, pose.tilt, pose.lever_mm, theta
    )
    return dataclasses.replace(
        pose,
        sigma_d_a_mm=sigma_d_a,
        sigma_theta_deg=math.degrees(sigma_theta),
        sigma_d_b_mm=sigma_d_b,
        covariance=covariance,
    )


def pose_budget(pose: RelativePose, shares: dict, inner_parts: dict, outer_parts: dict) -> dict:
    """pose.json's ``uncertainty_budget``: per quantity, each contribution's standard uncertainty and the
    combined one (mm, degrees), in :data:`CONTRIBUTIONS` order.

    Parameters
    ----------
    pose : RelativePose
        The final pose (its offset, tilt and covariance give the gradients).
    shares : dict name → (4, 4)
        :func:`pose_shares`.
    inner_parts, outer_parts : dict name → (4 + K, 4 + K)
        The parts' covariance parts (the nominal radius's entries; a station's radius share is one of them).
    """
    covariance = np.asarray(pose.covariance, dtype=np.float64)
    grad_d_a, grad_sin, grad_d_b = scalar_gradients(covariance, pose.offset_mm, pose.tilt, pose.lever_mm)
    cos_theta = max(math.cos(math.radians(pose.theta_deg)), 1e-12)
    pose_variances = {
        "d_a_mm": lambda c: grad_d_a @ c @ grad_d_a,
        "theta_deg": lambda c: (grad_sin @ c @ grad_sin) * (math.degrees(1.0) / cos_theta) ** 2,
        "d_b_mm": lambda c: grad_d_b @ c @ grad_d_b,
    }
    variances = {
        key: {name: max(float(of(share)), 0.0) for name, share in shares.items()}
        for key, of in pose_variances.items()
    }
    for role, parts in (("inner", inner_parts), ("outer", outer_parts)):
        variances[f"{role}_radius_mm"] = {
            name: max(float(parts[name][4, 4]), 0.0) for name in CONTRIBUTIONS if name in parts
        }
    return {key: _row(variances[key]) for key in QUANTITIES}


def _row(variances: dict) -> dict:
    """Standard uncertainties of one quantity's contributions and the combined one (root sum of squares)."""
    row = {name: uncertainty(math.sqrt(value)) for name, value in variances.items()}
    row["combined"] = uncertainty(math.sqrt(sum(variances.values())))
    return row


def summed(parts: dict) -> np.ndarray:
    """The sum of a dict of equally shaped matrices."""
    return sum(np.asarray(matrix, dtype=np.float64) for matrix in parts.values())


#: Where pose.json states each budget row's combined σ a second time (the field the planner reads).
_SIGMA_FIELDS = {
    "d_a_mm": ("sigma", "d_a_mm"),
    "theta_deg": ("sigma", "theta_deg"),
    "d_b_mm": ("sigma", "d_b_mm"),
    "inner_radius_mm": ("inner", "sigma", "radius_mm"),
    "outer_radius_mm": ("outer", "sigma", "radius_mm"),
}


def budget_disagreement(document: dict, relative: float = 0.02) -> tuple[str, str] | None:
    """The first ``uncertainty_budget`` row whose combined σ is not the σ field it restates, as
    ``(field, problem)`` (None: all agree, or the document has no budget).

    The budget is what an assessor signs; the planner decides from ``sigma`` and the covariance. A hand
    edit of one without the other would leave the page and the decision on two different σ.
    """
    budget = document.get("uncertainty_budget")
    if budget is None:
        return None
    if not isinstance(budget, dict):
        return "uncertainty_budget", "expected a table"
    for key, path in _SIGMA_FIELDS.items():
        combined = budget.get(key, {}).get("combined") if isinstance(budget.get(key), dict) else None
        stated = document
        for name in path:
            stated = stated.get(name) if isinstance(stated, dict) else None
        if not is_number(combined) or not math.isfinite(combined):
            return f"uncertainty_budget.{key}.combined", "expected a finite number"
        if is_number(stated) and abs(combined - stated) > relative * abs(stated) + 1e-9:
            return (
                f"uncertainty_budget.{key}.combined",
                f"{combined:g} disagrees with {'.'.join(path)} {stated:g}",
            )
    return None
