"""One scene holding both parts: the spigot's points told from the bore's
(SPEC §3 "Several views, one scene").

One scanner looking at the fixture sees both parts before docking (the paper's Figure 10): the spigot's
outside on the sensor's side, the bore's inside across its axis, the front face around the mouth. The two
parts are nearly coaxial and lie one after the other along their common axis. The evidence that tells them
apart, in this order:

1. the common axis, from the oriented normals: on a cylinder each normal is ⟂ the axis and its line passes
   through it (faces, whose normals run along the axis, are left out of both estimates);
2. convexity: a normal turned toward the sensor points away from the axis on a spigot (convex) and toward
   it on a bore (concave) — so the scene needs oriented normals (the file's, or a viewpoint);
3. the profile's radii and steps: the spigot's points are convex at one of the inner part's step radii, the
   bore's concave at one of the outer part's;
4. the axial order and the datum face: the spigot lies in front of the bore's mouth, so the scene is cut
   across the axis in the empty gap between the two (the front face, around the mouth, falls on the
   bore's side).

Each part's points then go to its own fit (its own inliers, trimming, steps and quality gate), exactly as a
cropped file of that part would. Where the evidence does not separate them — no orientation, no convex or
no concave surface at the parts' radii, the two overlapping along the axis — the scene is refused, naming
what could not be told apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.fitting.geometry import frame_coordinates, perpendicular_basis
from metrology.reading.io import Cloud, InputError
from metrology.reading.normals import estimate_normals

#: A normal within this of ⟂ the axis (|n·a| below it) is a cylinder's; above 1 − it, a face's.
CYLINDER_NORMAL_COS = 0.15
#: Fewest points of each convexity at its part's radii that make that part found.
MIN_PART_POINTS = 100
#: Bins of the axial histogram in which the gap between the parts is sought (mm).
GAP_BIN_MM = 0.25


@dataclass(frozen=True)
class SceneParts:
    """Which of a scene's points are the spigot's and which the bore's.

    Attributes
    ----------
    inner_mask, outer_mask : (n,) bool
        Every point goes to one part (the fits trim what is neither: strays, fixtures).
    axis_point_mm : (3,) float, mm
    axis_direction : (3,) float
        The common axis, directed from the spigot toward the bore (the insertion direction).
    split_mm : float, mm
        Axial position (from ``axis_point_mm``) of the cut between the parts.
    convex_points, concave_points : int
        Cylinder points convex at an inner radius, concave at an outer one: the evidence.
    """

    inner_mask: np.ndarray
    outer_mask: np.ndarray
    axis_point_mm: np.ndarray
    axis_direction: np.ndarray
    split_mm: float
    convex_points: int
    concave_points: int

    def note(self, source: str) -> str:
        """One line for stderr: how the scene was divided."""
        return (
            f"note: {source}: one scene: {int(self.inner_mask.sum())} points to the spigot (convex, "
            f"{self.convex_points} at its radii), {int(self.outer_mask.sum())} to the bore (concave, "
            f"{self.concave_points} at its radii), cut across the common axis at the gap between them"
        )


def oriented_normals(cloud: Cloud) -> np.ndarray:
    """The cloud's normals turned toward its sensor: the file's, else estimated and turned toward its
    viewpoint (each point's own, for merged scans). InputError where there is no such evidence."""
    if cloud.normals is not None:
        return np.asarray(cloud.normals, dtype=np.float64)
    if cloud.viewpoint is None and cloud.viewpoints is None:
        raise InputError(
            f"{cloud.source}: one scene holding both parts needs convexity evidence to tell the spigot from "
            "the bore: normals in the file, a viewpoint (PLY 'comment viewpoint X Y Z', PCD VIEWPOINT), "
            "or --viewpoint X Y Z"
        )
    centre = cloud.points.mean(axis=0)
    sensor = cloud.viewpoint if cloud.viewpoint is not None else cloud.viewpoints.mean(axis=0)
    normals = estimate_normals(cloud.points - centre, sensor - centre)
    if cloud.viewpoints is not None:  # each point turned toward its own scan's sensor
        away = np.einsum("ij,ij->i", normals, cloud.viewpoints - cloud.points) < 0
        normals[away] *= -1.0
    return normals


def common_axis(
    points: np.ndarray, normals: np.ndarray, radii_mm, *, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point (3,), direction (3,), supporting mask (n,)) of the axis the scene's two parts share.

    Each oriented point votes for where the axis is, in the plane ⟂ a trial direction: a convex point at
    ``r`` mm inward along its normal, a concave one ``r`` mm outward (its normal, turned toward the sensor,
    points at the axis), for each of the parts' radii. The direction whose votes pile up most in one 1 mm
    cell wins — trial directions from the normals' cross products (two normals of one cylinder span the
    plane ⟂ its axis) and Σ n nᵀ's eigenvectors; a plane's points, clutter and faces scatter their votes.
    The points that voted for the peak then refine it: the direction most of their normals are ⟂ to,
    the point where their normal lines meet.

    Parameters
    ----------
    points, normals : (n, 3) float
        The scene (mm) and its normals turned toward the sensor.
    radii_mm : sequence of (float, int)
        Each radius (mm) with its convexity (+1 a spigot's, −1 a bore's).
    seed : int
        Seed of the trial directions.
    """
    rng = np.random.default_rng(seed)
    pairs = rng.integers(0, points.shape[0], size=(_TRIAL_DIRECTIONS, 2))
    trials = np.cross(normals[pairs[:, 0]], normals[pairs[:, 1]])
    length = np.linalg.norm(trials, axis=1)
    trials = trials[length > 0.3] / length[length > 0.3, None]
    trials = np.vstack([np.linalg.eigh(normals.T @ normals)[1].T, trials])
    centre = points.mean(axis=0)
    scored = [_votes(points - centre, normals, direction, radii_mm) for direction in trials]
    best = int(np.argmax([count for count, _, _ in scored]))
    direction, (_, _, support) = trials[best], scored[best]
    for _ in range(2):
        if np.count_nonzero(support) < 2 * MIN_PART_POINTS:
            raise ValueError("too few points whose normals meet at one axis: no cylinders")
        chosen = normals[support]
        direction = np.linalg.eigh(chosen.T @ chosen)[1][:, 0]
        _, _, support = _votes(points - centre, normals, direction, radii_mm)
    point = _lines_meeting(points[support], normals[support], direction)
    return point, direction, support


#: Trial directions of :func:`common_axis` (pairs of normals drawn).
_TRIAL_DIRECTIONS = 120
#: Side of the cells the axis votes are counted in (mm).
_VOTE_CELL_MM = 1.0


def _votes(points, normals, direction, radii_mm) -> tuple[int, np.ndarray, np.ndarray]:
    """(votes in the fullest cell, that cell's centre (2,), the points that voted there) for one trial
    direction (points centred)."""
    cylindrical = np.abs(normals @ direction) < CYLINDER_NORMAL_COS
    if np.count_nonzero(cylindrical) < 3:
        return 0, np.zeros(2), np.zeros(points.shape[0], dtype=bool)
    basis = perpendicular_basis(direction)
    flat = points[cylindrical] @ basis.T
    along = normals[cylindrical] @ basis.T
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-12)
    votes = np.concatenate([flat - sign * radius * along for radius, sign in radii_mm])
    cells = np.floor(votes / _VOTE_CELL_MM).astype(np.int64)
    keys, counts = np.unique(cells, axis=0, return_counts=True)
    peak = keys[int(np.argmax(counts))]
    near = np.all(np.abs(cells - peak) <= 1, axis=1).reshape(len(radii_mm), -1).any(axis=0)
    support = np.zeros(points.shape[0], dtype=bool)
    support[np.flatnonzero(cylindrical)[near]] = True
    return int(counts.max()), (peak + 0.5) * _VOTE_CELL_MM, support


def _lines_meeting(points: np.ndarray, normals: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The point on the axis nearest, in least squares, to every normal line (in the plane ⟂ the axis),
    twice: the second time without the lines that miss it by more than 3 median misses (faces' rims,
    strays)."""
    centre = points.mean(axis=0)
    basis = perpendicular_basis(direction)
    flat = frame_coordinates(points, centre, basis)
    along = normals @ basis.T
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-12)
    keep = np.ones(flat.shape[0], dtype=bool)
    for _ in range(2):
        # A line through p along m: (I − m mᵀ)(c − p) = 0; summed, (Σ P) c = Σ P p.
        projector = np.eye(2)[None] - along[keep, :, None] * along[keep, None, :]
        c = np.linalg.solve(projector.sum(axis=0), np.einsum("nij,nj->i", projector, flat[keep]))
        offset = flat - c
        miss = np.abs(offset[:, 0] * along[:, 1] - offset[:, 1] * along[:, 0])
        keep = miss <= 3.0 * max(float(np.median(miss)), 1e-9)
    return centre + c @ basis


def split_scene(cloud: Cloud, *, inner_radii_mm, outer_radii_mm, radius_tolerance_mm: float) -> SceneParts:
    """Divide a scene into the spigot's points and the bore's (module docstring); InputError naming what
    could not be told apart.

    Parameters
    ----------
    cloud : Cloud
        The scene, with normals or a viewpoint.
    inner_radii_mm, outer_radii_mm : sequence of float, mm
        Each part's step radii (the first step first), from the profile or the options.
    radius_tolerance_mm : float, mm
        Half-width of each radius window.
    """
    points = np.asarray(cloud.points, dtype=np.float64)
    normals = oriented_normals(cloud)
    radii = [(float(r), 1) for r in inner_radii_mm] + [(float(r), -1) for r in outer_radii_mm]
    try:
        point, direction, _ = common_axis(points, normals, radii)
    except (ValueError, np.linalg.LinAlgError) as error:
        raise InputError(
            f"{cloud.source}: one scene: no common axis of a spigot and a bore ({error})"
        ) from None
    cylindrical = np.abs(normals @ direction) < CYLINDER_NORMAL_COS
    radial = frame_coordinates(points, point, perpendicular_basis(direction))
    radius = np.hypot(radial[:, 0], radial[:, 1])
    outward = np.einsum("ij,ij->i", radial, normals @ perpendicular_basis(direction).T)
    near = lambda radii: np.any(
        np.abs(radius[:, None] - np.asarray(radii, float)[None, :]) <= radius_tolerance_mm, axis=1
    )
    convex = cylindrical & (outward > 0) & near(inner_radii_mm)
    concave = cylindrical & (outward < 0) & near(outer_radii_mm)
    sensor = _sensor_named(cloud)
    if sensor is not None:
        _require_a_sensor_that_sees_a_spigot(cloud.source, sensor, point, direction, min(inner_radii_mm))
    for found, what, radii in (
        (convex, "convex spigot", inner_radii_mm),
        (concave, "concave bore", outer_radii_mm),
    ):
        if np.count_nonzero(found) < MIN_PART_POINTS:
            raise InputError(
                f"{cloud.source}: one scene: no {what} found at r "
                + ", ".join(f"{r:g}" for r in radii)
                + f" ± {radius_tolerance_mm:g} mm ({int(np.count_nonzero(found))} points; the common axis "
                "found may be another object's, or the part is not in view): crop the scene into two files, "
                "or check --inner-radius-mm / --outer-radius-mm" + _viewpoint_doubt(sensor)
            )
    axial = frame_coordinates(points, point, direction[None, :])[:, 0]
    if np.median(axial[convex]) > np.median(axial[concave]):  # direct the axis from the spigot to the bore
        direction, axial = -direction, -axial
    split = _gap_between(axial, axial[convex], axial[concave], cloud.source, _viewpoint_doubt(sensor))
    inner = axial < split
    return SceneParts(
        inner_mask=inner,
        outer_mask=~inner,
        axis_point_mm=point,
        axis_direction=direction,
        split_mm=split,
        convex_points=int(np.count_nonzero(convex & inner)),
        concave_points=int(np.count_nonzero(concave & ~inner)),
    )


def _sensor_named(cloud: Cloud) -> np.ndarray | None:
    """The one sensor position the normals were turned toward (the file's or ``--viewpoint``), where the
    file gives no normals of its own; None otherwise: the normals are the evidence, or each of several
    scans turned its points toward its own sensor (their mean may well lie on the axis)."""
    if cloud.normals is not None:
        return None
    if cloud.viewpoint is not None:
        return np.asarray(cloud.viewpoint, dtype=np.float64)
    if cloud.viewpoints is None or not np.all(cloud.viewpoints == cloud.viewpoints[0]):
        return None
    return np.asarray(cloud.viewpoints[0], dtype=np.float64)


def _require_a_sensor_that_sees_a_spigot(source, sensor, point, direction, radius_mm: float) -> None:
    """Refuse a viewpoint from which no spigot's outside can be seen: nearer the common axis than the
    spigot's radius (every outside point then faces away from it), so normals turned toward it are wrong."""
    basis = perpendicular_basis(direction)
    off_axis_mm = float(np.hypot(*frame_coordinates(sensor[None, :], point, basis)[0]))
    if off_axis_mm < radius_mm:
        raise InputError(
            f"{source}: one scene: the viewpoint ({', '.join(f'{v:.1f}' for v in sensor)}) mm is "
            f"{off_axis_mm:.1f} mm from the parts' common axis, inside the spigot's radius {radius_mm:g} mm: "
            "no spigot's outside is seen from there, so the normals turned toward it cannot tell the spigot "
            "from the bore: is it the sensor's position? (--viewpoint X Y Z, or the file's viewpoint)"
        )


def _viewpoint_doubt(sensor) -> str:
    """The refusal's clause naming the viewpoint the normals were turned toward ('' without one)."""
    if sensor is None:
        return ""
    return (
        f"; or the viewpoint ({', '.join(f'{v:.1f}' for v in sensor)}) mm is not the sensor's position "
        "(--viewpoint X Y Z, or the file's): normals turned toward a wrong one flip a surface's convexity"
    )


def _gap_between(
    axial: np.ndarray, spigot: np.ndarray, bore: np.ndarray, source: str, doubt: str = ""
) -> float:
    """The axial position of the emptiest stretch between the spigot's and the bore's cylinder points.

    Refused where the two overlap along the axis (a spigot already in its bore, two parts side by side,
    or normals turned toward a wrong viewpoint: ``doubt`` names it): there the axial order cannot tell
    them apart.
    """
    spigot_end, bore_start = np.quantile(spigot, 0.99), np.quantile(bore, 0.01)
    if spigot_end >= bore_start:
        raise InputError(
            f"{source}: one scene: the convex spigot and the concave bore overlap along their common axis "
            f"by {spigot_end - bore_start:.1f} mm: the cut between them cannot be told (a spigot already "
            f"inside its bore?); crop the scene into two files{doubt}"
        )
    low, high = float(np.median(spigot)), float(np.median(bore))
    edges = np.arange(low, high + GAP_BIN_MM, GAP_BIN_MM)
    counts, _ = np.histogram(axial, bins=edges)
    between = (edges[:-1] >= spigot_end - GAP_BIN_MM) & (edges[1:] <= bore_start + GAP_BIN_MM)
    if not between.any():
        return 0.5 * (spigot_end + bore_start)
    emptiest = counts[between].min()
    run = _longest_run(between & (counts == emptiest))
    return float(0.5 * (edges[run[0]] + edges[run[1] + 1]))


def _longest_run(flags: np.ndarray) -> tuple[int, int]:
    """(first, last) index of the longest run of True in ``flags`` (at least one True)."""
    best, start = (0, -1), None
    for index, flag in enumerate(np.append(flags, False)):
        if flag and start is None:
            start = index
        elif not flag and start is not None:
            if index - 1 - start > best[1] - best[0]:
                best = (start, index - 1)
            start = None
    return best


def plot_scene_parts(points, parts: SceneParts, fits, *, path=None, fmt: str | None = None) -> bytes:
    """The scene with its points coloured by the part they went to: (a) distance from the common axis
    against the axial position (the cut dashed), (b) the view along the axis with each fit's circle.

    Parameters
    ----------
    points : (n, 3) float, mm
        The scene.
    parts : SceneParts
    fits : (CylinderFit, CylinderFit)
        The spigot's and the bore's fits (their radii and RMS in the legend).
    path : str, os.PathLike or None
        Output figure (written by :func:`metrology.foundation.files.save_figure`); None: render only.
    fmt : {"png", "pdf", "svg"} or None
    """
    from metrology.foundation.files import pyplot, save_figure

    plt = pyplot()
    points = np.asarray(points, dtype=np.float64)
    basis = perpendicular_basis(parts.axis_direction)
    across = frame_coordinates(points, parts.axis_point_mm, basis)
    axial = frame_coordinates(points, parts.axis_point_mm, parts.axis_direction[None, :])[:, 0]
    radius = np.hypot(across[:, 0], across[:, 1])
    shown = np.random.default_rng(0).permutation(points.shape[0])[:40_000]
    figure, (side, end) = plt.subplots(1, 2, figsize=(10, 4.2))
    for mask, fit, colour, name in (
        (parts.inner_mask, fits[0], "tab:blue", "spigot (inner)"),
        (parts.outer_mask, fits[1], "tab:orange", "bore (outer)"),
    ):
        picked = shown[mask[shown]]
        label = (
            f"{name}: {int(mask.sum())} points, r {fit.cylinder.radius:.4f} mm, "
            f"RMS {fit.rms_residual_mm:.4f} mm"
        )
        side.scatter(axial[picked], radius[picked], s=0.6, color=colour, rasterized=True, label=label)
        end.scatter(across[picked, 0], across[picked, 1], s=0.6, color=colour, rasterized=True)
        circle = np.linspace(0.0, 2.0 * np.pi, 181)
        centre = frame_coordinates(fit.cylinder.point[None, :], parts.axis_point_mm, basis)[0]
        end.plot(
            centre[0] + fit.cylinder.radius * np.cos(circle),
            centre[1] + fit.cylinder.radius * np.sin(circle),
            "-",
            color=colour,
            lw=0.8,
        )
    side.axvline(parts.split_mm, color="k", ls="--", lw=0.8, label="cut between the parts")
    side.set_xlabel("axial position along the common axis, toward the bore (mm)")
    side.set_ylabel("distance from the common axis (mm)")
    side.set_title("(a) the scene, points by part", fontsize=9)
    side.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=7, frameon=False, markerscale=8)
    end.set_aspect("equal", adjustable="datalim")
    end.set_xlabel("across the axis, u (mm)")
    end.set_ylabel("v (mm)")
    end.set_title("(b) along the axis, each part's fitted circle", fontsize=9)
    figure.tight_layout()
    return save_figure(figure, path, fmt)
