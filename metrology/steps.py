"""Coaxial steps of a stepped part: other cylindrical sections sharing the nominal step's axis.

A dual spigot (and a stepped bore) holds further coaxial cylinders at other radii. They are found on the
detection sample as clusters of radial distance from the main fit's axis, each an unbroken axial run of
points with radial normals, and then fitted jointly with the nominal step (:func:`metrology.refine.trimmed_fit`
with one radius per step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import Cylinder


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
    eligible = np.abs(normal_radial) > cos_angle_tolerance
    if convex is not None:
        eligible &= (normal_radial > 0) == convex
    eligible &= (distance > radius_range[0] * main.radius) & (distance < radius_range[1] * main.radius)
    # Points of the main step (and a margin) are not another step.
    eligible &= np.abs(distance - main.radius) > 3.0 * threshold_mm
    found: list[StepCandidate] = []
    bin_width = 2.0 * threshold_mm
    while len(found) < max_steps and np.count_nonzero(eligible) >= min_support:
        values = distance[eligible]
        lowest = values.min()
        bins = np.floor((values - lowest) / bin_width).astype(np.int64)
        counts = np.bincount(bins)
        # A cluster may straddle two bins: judge each bin with its neighbours.
        smoothed = counts + np.concatenate([[0], counts[:-1]]) + np.concatenate([counts[1:], [0]])
        peak = int(np.argmax(smoothed))
        if smoothed[peak] < min_support:
            break
        centre = lowest + (peak + 0.5) * bin_width
        near = eligible & (np.abs(distance - centre) < 1.5 * bin_width)
        radius = float(np.median(distance[near]))
        members = eligible & (np.abs(distance - radius) < threshold_mm)
        eligible &= ~(np.abs(distance - radius) < 3.0 * threshold_mm)
        if np.count_nonzero(members) < min_support:
            continue
        window = _longest_axial_run(axial[members], bin_mm=0.25 * min_length_mm)
        if window[1] - window[0] < min_length_mm:
            continue
        on_window = members & (axial >= window[0]) & (axial <= window[1])
        found.append(StepCandidate(radius, window, int(np.count_nonzero(on_window))))
    return tuple(sorted(found, key=lambda step: -step.support))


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
