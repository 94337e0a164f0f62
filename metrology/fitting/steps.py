"""Coaxial steps of a stepped part: other cylindrical sections sharing the nominal step's axis.

A dual spigot (and a stepped bore) holds further coaxial cylinders at other radii. They are found on the
detection sample as clusters of radial distance from the main fit's axis, each an unbroken axial run of
points with radial normals, and then fitted jointly with the nominal step
(:func:`metrology.fitting.trimming.trimmed_fit` with one radius per step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.fitting.geometry import BRIDGED_GAP_TO_RADIUS, Cylinder, dense_axial_run


@dataclass(frozen=True)
class StepCandidate:
    """A coaxial cylindrical section found beside the main fit.

    Attributes
    ----------
    radius_mm : float, mm
        Median radial distance of its points.
    axial_window_mm : (2,) float, mm
        Axial interval (along the main axis, from the main axis point) it occupies.
    support : int
        Number of sample points on it.
    """

    radius_mm: float
    axial_window_mm: np.ndarray
    support: int


def find_coaxial_steps(
    sample_points,
    sample_normals,
    main: Cylinder,
    *,
    convex: bool | None,
    threshold_mm: float,
    cos_angle_tolerance: float,
    min_support: int,
    min_length_mm: float,
    radius_range: tuple[float, float] = (0.6, 1.0),
    max_steps: int = 3,
) -> tuple[StepCandidate, ...]:
    """Other coaxial cylindrical sections: sample points whose radial distance clusters at another radius.

    A section is a step of the part only where a stepped part's geometry puts one (:func:`stepped_chain`):
    axially next to the nominal step or to another step (a shoulder and its chamfers apart), all on one
    side of the nominal step, each narrower than the one before it. A nearly coaxial surface of another
    part — a bore seen in the inner scan, tens of mm ahead of the spigot — is not a step.

    Parameters
    ----------
    sample_points, sample_normals : (s, 3) float
        The oriented detection sample (normals unit, oriented toward the sensor).
    main : Cylinder
        The main fit (shared axis).
    convex : bool or None
        Convexity of the main step; a step must share it (a bore's outer wall is convex, its steps concave).
    threshold_mm : float, mm
        Half-width of a radius cluster.
    cos_angle_tolerance : float
        Normals must be radial within this (``|n·ê| > cos``).
    min_support : int
        Fewest sample points for a step.
    min_length_mm : float, mm
        Shortest unbroken axial extent of a step: O-ring crowns and chamfer edges are shorter, and two
        crowns at one radius are two short bands, not one long one.
    radius_range : (float, float)
        Radii searched, as fractions of the main radius. The nominal step is the largest section of a
        spigot or a bore; a wider coaxial surface (an inner part's collar) is another feature, whose
        machining need not share the spigot's axis, so it is not pooled by default.
    max_steps : int
        Most extra steps returned.

    Returns
    -------
    tuple of StepCandidate
        Ordered by support, largest first.
    """
    offsets = sample_points - main.point
    axial = offsets @ main.direction
    radial = offsets - axial[:, None] * main.direction
    distance = np.linalg.norm(radial, axis=1)
    safe = np.where(distance > 0, distance, 1.0)
    normal_radial = np.einsum("ij,ij->i", sample_normals, radial) / safe
    radial_normal = np.abs(normal_radial) > cos_angle_tolerance
    if convex is not None:
        radial_normal &= (normal_radial > 0) == convex
    on_main = radial_normal & (np.abs(distance - main.radius) < threshold_mm)
    if np.count_nonzero(on_main) < 2:
        return ()
    bridge_mm = BRIDGED_GAP_TO_RADIUS * main.radius
    main_run = np.array(dense_axial_run(axial[on_main], bridge_gap_mm=bridge_mm)[:2])
    eligible = (
        radial_normal
        & (distance > radius_range[0] * main.radius)
        & (distance < radius_range[1] * main.radius)
    )
    # Points of the main step (and a margin) are not another step.
    eligible &= np.abs(distance - main.radius) > 3.0 * threshold_mm
    found = _radius_clusters(
        distance,
        axial,
        eligible,
        threshold_mm=threshold_mm,
        min_support=min_support,
        min_length_mm=min_length_mm,
        bridge_mm=bridge_mm,
        rounds=4 * max_steps,
    )
    chained = stepped_chain(main.radius, main_run, found, max_gap_mm=bridge_mm)
    return tuple(sorted(chained, key=lambda step: -step.support))[:max_steps]


def _radius_clusters(
    distance, axial, eligible, *, threshold_mm, min_support, min_length_mm, bridge_mm, rounds
):
    """Clusters of radial distance among the ``eligible`` sample points: (StepCandidate, bridged run) each.

    ``distance``, ``axial`` (s,) mm are the points' radial and axial coordinates about the main axis;
    a cluster is kept when it holds ``min_support`` points and an unbroken axial run ``min_length_mm`` long.
    """
    eligible = eligible.copy()
    found: list[tuple[StepCandidate, np.ndarray]] = []
    bin_width = 2.0 * threshold_mm
    for _ in range(rounds):  # each round removes a cluster's points from ``eligible``
        if np.count_nonzero(eligible) < min_support:
            break
        values = distance[eligible]
        lowest = values.min()
        bins = np.floor((values - lowest) / bin_width).astype(np.int64)
        counts = np.bincount(bins)
        # A cluster may straddle two bins: judge each bin with its neighbours.
        smoothed = counts + np.concatenate([[0], counts[:-1]]) + np.concatenate([counts[1:], [0]])
        peak = int(np.argmax(smoothed))
        if smoothed[peak] < min_support:
            break
        radius = lowest + (peak + 0.5) * bin_width
        for width in (1.5 * bin_width, threshold_mm, threshold_mm):  # settle on the denser of two close radii
            radius = float(np.median(distance[eligible & (np.abs(distance - radius) < width)]))
        members = eligible & (np.abs(distance - radius) < threshold_mm)
        run = (
            np.array(dense_axial_run(axial[members], bridge_gap_mm=bridge_mm)[:2])
            if np.any(members)
            else None
        )
        # The cluster's tails (±3 thresholds) go only where the cluster lies along the axis: another
        # section a fraction of a mm away in radius but elsewhere on the axis is still to be found.
        tails = np.abs(distance - radius) < 3.0 * threshold_mm
        if run is not None:
            tails &= (axial >= run[0] - bridge_mm) & (axial <= run[1] + bridge_mm)
        eligible &= ~(tails | members)
        if np.count_nonzero(members) < min_support:
            continue
        # The step's window is the longest unbroken run inside the dense run the chain judges (bridged
        # over grooves), so a cluster mixing two sections cannot be judged on one and fitted on the other.
        in_run = members & (axial >= run[0]) & (axial <= run[1])
        window = _longest_axial_run(axial[in_run], bin_mm=0.25 * min_length_mm)
        if window[1] - window[0] < min_length_mm:
            continue
        on_window = in_run & (axial >= window[0]) & (axial <= window[1])
        found.append((StepCandidate(radius, window, int(np.count_nonzero(on_window))), run))
    return found


def stepped_chain(
    main_radius_mm: float, main_run_mm, candidates, *, max_gap_mm: float
) -> list[StepCandidate]:
    """The candidates a stepped part can hold: a chain from the nominal step along one side of the axis.

    Each link starts within ``max_gap_mm`` (a shoulder, its chamfers, a groove) of where the chain so
    far ends, and is narrower than the section before it (a spigot or a bore narrows step by step away
    from its nominal section). Of the two sides, the one whose chain holds more support is kept.

    Parameters
    ----------
    main_radius_mm : float, mm
    main_run_mm : (2,) float, mm
        Axial ends of the nominal step's dense run (main axis coordinates).
    candidates : list of (StepCandidate, (2,) float run in mm or None)
    max_gap_mm : float, mm

    Returns
    -------
    list of StepCandidate
    """
    best: list[StepCandidate] = []
    for side in (1.0, -1.0):
        chain, end, radius = [], side * (main_run_mm[1] if side > 0 else main_run_mm[0]), main_radius_mm
        remaining = [(step, run) for step, run in candidates if run is not None]
        while True:
            # Along this side, positions grow with ``side * axial``.
            links = [
                (step, run)
                for step, run in remaining
                if step.radius_mm < radius
                and side * (run[0] if side > 0 else run[1]) <= end + max_gap_mm
                and side * (run[1] if side > 0 else run[0]) > end
            ]
            if not links:
                break
            step, run = min(links, key=lambda link: side * (link[1][0] if side > 0 else link[1][1]))
            chain.append(step)
            end, radius = side * (run[1] if side > 0 else run[0]), step.radius_mm
            remaining = [link for link in remaining if link[0] is not step]
        if sum(step.support for step in chain) > sum(step.support for step in best):
            best = chain
    return best


def _longest_axial_run(axial, *, bin_mm: float) -> np.ndarray:
    """(start, end) in mm of the longest unbroken run of axial bins holding at least two points."""
    low = float(axial.min())
    counts = np.bincount(np.floor((axial - low) / bin_mm).astype(np.int64))
    occupied = np.concatenate([[False], counts >= 2, [False]])
    edges = np.flatnonzero(np.diff(occupied.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]  # run k covers bins starts[k] … ends[k] − 1
    if starts.size == 0:
        return np.array([low, low])
    longest = int(np.argmax(ends - starts))
    return np.array([low + starts[longest] * bin_mm, low + ends[longest] * bin_mm])
