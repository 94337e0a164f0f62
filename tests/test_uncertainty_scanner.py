"""The scanner's Type B term on a pair (issue 22, SPEC §3 "Uncertainty"): one sensor's law acts on both
parts, so what moves both axes alike is not in the pose's σ — and what does move the pose is covered."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metrology.fitting.fit import fit_cylinder
from metrology.foundation.scanner import ScannerSpec
from metrology.pose.budget import correlated_share, pose_shares
from metrology.pose.relative import relative_pose, scalar_gradients
from metrology.pose.scanner_terms import PATTERNS, pair_scanner_moves, scanner_covariance

ARC_DEG = 200.0
SCANNER = ScannerSpec(probing_form_mpe_mm=0.025, probing_size_mpe_mm=0.025)
BEAM = np.array([-1.0, 0.0, 0.0])  # an orthographic view from +x: the spigot's near side, the bore's far wall


def _surfaces(seed: int):
    """(inner points, their outward normals, outer points, their outward normals): a spigot seen from +x
    and a bore's far wall seen across its axis, 5 µm noise."""
    rng = np.random.default_rng(seed)
    out = []
    for radius, z0, z1, centre in ((39.8, -25.0, -1.0, 0.0), (40.0, 1.0, 25.0, math.pi)):
        phi = centre + math.radians(ARC_DEG) * (rng.random(6000) - 0.5)
        z = rng.uniform(z0, z1, 6000)
        normal = np.column_stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)])
        points = (radius + rng.normal(0.0, 0.005, phi.size))[:, None] * normal + np.outer(z, [0, 0, 1.0])
        out += [points, normal]
    return out


def _measured(inner_points, outer_points):
    """Both fits, their pose (the points' covariance), and the scanner's joint share of it (4, 4), the
    parts' own evaluations and moves, as the measurement makes them (no viewpoint: an orthographic view)."""
    inner = fit_cylinder(inner_points, nominal_radius_mm=39.8)
    outer = fit_cylinder(outer_points, nominal_radius_mm=40.0)
    pose = relative_pose(inner, outer, lever_mm=40.0)
    reference = (pose.frame[2], pose.mating_plane_point_mm)
    moves = pair_scanner_moves((inner, outer), (inner_points, outer_points), (None, None), SCANNER, reference)
    own = tuple(
        scanner_covariance(fit, points, None, SCANNER, role)
        for fit, points, role in ((inner, inner_points, "inner"), (outer, outer_points, "outer"))
    )
    separate = pose_shares(inner, outer, {"s": own[0]}, {"s": own[1]}, pose, parts_named=("s",))["s"]
    joint = separate + correlated_share(inner, outer, moves, own, pose)
    return {
        "fits": (inner, outer),
        "pose": pose,
        "moves": moves,
        "own": own,
        "separate": separate,
        "joint": joint,
    }


@pytest.fixture(scope="module")
def pair():
    inner_points, inner_normals, outer_points, outer_normals = _surfaces(5)
    return {"points": (inner_points, inner_normals, outer_points, outer_normals)} | _measured(
        inner_points, outer_points
    )


def _sigmas(pose, share):
    """σ of (d_a mm, θ rad) of a (4, 4) share along the pose's gradients."""
    grad_d_a, grad_sin, _ = scalar_gradients(pose.covariance, pose.offset_mm, pose.tilt, pose.lever_mm)
    return math.sqrt(max(grad_d_a @ share @ grad_d_a, 0.0)), math.sqrt(max(grad_sin @ share @ grad_sin, 0.0))


def test_a_law_that_moves_both_axes_alike_leaves_the_pose_and_the_joint_share_is_smaller(pair):
    pose, (inner, outer) = pair["pose"], pair["fits"]
    joint = pair["joint"]
    assert np.all(np.linalg.eigvalsh(joint) > -1e-18)  # a covariance
    d_a_joint, theta_joint = _sigmas(pose, joint)
    d_a_separate, theta_separate = _sigmas(pose, pair["separate"])
    assert d_a_joint < 0.8 * d_a_separate and theta_joint < 0.5 * theta_separate
    # The trend along the axis is a displacement of every cross-section alike: it tilts each part, and
    # both the same way (its joint share of the pose is nothing, its separate one is not).
    trend = PATTERNS.index("trend")
    rows = tuple(m[trend : trend + 1] for m in pair["moves"])
    own = tuple(r.T @ r for r in rows)
    alone = pose_shares(inner, outer, {"s": own[0]}, {"s": own[1]}, pose, parts_named=("s",))["s"]
    together = alone + correlated_share(inner, outer, rows, own, pose)
    assert _sigmas(pose, alone)[1] > 1e-6  # rad: each part's own tilt
    assert _sigmas(pose, together)[0] < 1e-6  # mm
    assert _sigmas(pose, together)[1] < 1e-3 * _sigmas(pose, alone)[1]


def test_a_grazing_bias_within_the_form_mpe_moves_the_pose_within_3_sigma_of_the_joint_term(pair):
    """The law itself applied to both clouds: reads farther along the beam by P_Form·sin²(incidence); a
    point turned away from the sensor was seen head-on by another view (no grazing bias)."""
    inner_points, inner_normals, outer_points, outer_normals = pair["points"]
    moved = []
    for points, normals, facing_side in (
        (inner_points, inner_normals, 1.0),
        (outer_points, outer_normals, -1.0),
    ):
        cos_incidence = np.clip(facing_side * (normals @ -BEAM), 0.0, None)  # 0: turned away
        grazing = np.where(cos_incidence > 0.0, 1.0 - cos_incidence**2, 0.0)
        moved.append(points + np.outer(SCANNER.probing_form_mpe_mm * grazing, BEAM))
    biased = _measured(*moved)
    pose, shifted = pair["pose"], biased["pose"]
    assert abs(shifted.d_a_mm - pose.d_a_mm) > 3.0 * pose.sigma_d_a_mm  # the points alone would not cover it
    # σ as the measurement of the biased scans states it: the points' and the scanner's (its joint share).
    sigma_d_a, sigma_theta = _sigmas(shifted, biased["joint"] + shifted.covariance)
    assert abs(shifted.d_a_mm - pose.d_a_mm) <= 3.0 * sigma_d_a
    assert abs(math.radians(shifted.theta_deg - pose.theta_deg)) <= 3.0 * sigma_theta
