"""Views and scenes cut from the independent generator's scans (:mod:`independent_scans`), with truth.

Nothing here comes from ``metrology``: a full-band pair of :func:`independent_scans.make_pair` is cut by
each point's azimuth around its own part's true axis (the pair's part-to-world transforms), as a scanner
at one position sees it:

* :func:`views`: one part seen from several positions, each view a window of ``arc_deg`` around its centre
  azimuth, with its sensor position (a spigot's view: the sensor outside it, facing the window; a bore's:
  in front of the mouth, across the axis from the wall it sees);
* :func:`scene`: both parts in one cloud from one sensor position (the paper's Figure 10): the spigot's
  outside that faces the sensor, the bore's inside across the axis from it, the front face and the housing
  wall on the sensor's side (back faces culled by azimuth; no occlusion).

Files are PLY with x, y, z and ``comment viewpoint X Y Z`` (the sensor), or without it when asked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import independent_scans as gen
import laser_views
import numpy as np

#: The bore's surfaces seen from inside (their normals point at the axis); the rest of the outer part, the
#: front face aside, faces outward, as the whole spigot does.
CONCAVE_LABELS = (
    "mouth_chamfer",
    "bore1",
    "bore_shoulder",
    "step_chamfer",
    "bore2",
    "bottom",
    "fixture_bore",
)
SENSOR_DISTANCE_MM = 250.0


@dataclass(frozen=True)
class View:
    """One view: its points (mm, world frame) and its sensor position; a scene's also says which points
    are the inner part's (the truth a fit of the scene must find)."""

    points_mm: np.ndarray
    viewpoint_mm: np.ndarray
    inner_mask: np.ndarray | None = None

    def part(self, role: str) -> "View":
        """The scene's points of one part, as a file cropped to it would hold them."""
        mask = self.inner_mask if role == "inner" else ~self.inner_mask
        return View(self.points_mm[mask], self.viewpoint_mm)


def _local(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    inverse = np.linalg.inv(transform)
    return points @ inverse[:3, :3].T + inverse[:3, 3]


def _world(transform: np.ndarray, point: np.ndarray) -> np.ndarray:
    return transform[:3, :3] @ point + transform[:3, 3]


def _azimuth_deg(local: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(local[:, 1], local[:, 0]))


def _within(azimuth_deg: np.ndarray, centre_deg: float, half_deg: float) -> np.ndarray:
    return np.abs((azimuth_deg - centre_deg + 180.0) % 360.0 - 180.0) <= half_deg


def _sensor(role: str, centre_deg: float, axial_mm: float) -> np.ndarray:
    """Part-local sensor position: facing a spigot's window, or across a bore's axis from its window."""
    angle = math.radians(centre_deg)
    if role == "inner":
        return np.array(
            [SENSOR_DISTANCE_MM * math.cos(angle), SENSOR_DISTANCE_MM * math.sin(angle), axial_mm]
        )
    across = 20.0  # off the axis, opposite the wall seen, in front of the mouth
    return np.array([-across * math.cos(angle), -across * math.sin(angle), -SENSOR_DISTANCE_MM])


def views(pair: gen.ScanPair, role: str, centres_deg=(0.0, 180.0), arc_deg: float = 150.0) -> list[View]:
    """``role``'s scan cut into windows of ``arc_deg`` around each centre azimuth (part frame), each with its
    sensor. The pair should be a full band (``ScanSpec(arc_deg=360)``)."""
    points = pair.inner_points_mm if role == "inner" else pair.outer_points_mm
    labels = pair.inner_labels if role == "inner" else pair.outer_labels
    transform = pair.inner_to_world if role == "inner" else pair.outer_to_world
    local = _local(transform, points)
    azimuth = _azimuth_deg(local)
    out = []
    for centre in centres_deg:
        # A bore's wall is seen across the axis: the window of its inside is where the sensor looks.
        keep = _within(azimuth, centre, arc_deg / 2.0) & (labels != "stray")
        axial = float(np.median(local[keep, 2]))
        out.append(View(points[keep], _world(transform, _sensor(role, centre, axial))))
    return out


#: Surfaces whose normal runs along the part's axis (sign: +1 toward the part's local +z).
FACE_NORMALS = {
    "front_face": -1.0,
    "leading_face": 1.0,
    "shoulder": 1.0,
    "flange_face": 1.0,
    "bottom": -1.0,
    "bore_shoulder": -1.0,
}
#: A scanner returns no point where its ray meets the surface more obliquely than this.
MAX_INCIDENCE_DEG = 75.0


def _true_normals(local: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Part-local unit normals of the drawn points: radial (outward, inward on the bore's inside), or
    axial on the faces."""
    radial = np.column_stack([local[:, 0], local[:, 1], np.zeros(len(local))])
    radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-12)
    normals = np.where(np.isin(labels, CONCAVE_LABELS)[:, None], -radial, radial)
    for label, sign in FACE_NORMALS.items():
        normals[labels == label] = (0.0, 0.0, sign)
    return normals


def scene(pair: gen.ScanPair, sensor_azimuth_deg: float = 30.0) -> View:
    """Both parts as one sensor sees them (outer part's frame: in front of the mouth, off to one side): the
    points whose surface faces the sensor within :data:`MAX_INCIDENCE_DEG` (no occlusion)."""
    angle = math.radians(sensor_azimuth_deg)
    sensor_local = np.array(
        [SENSOR_DISTANCE_MM * math.cos(angle), SENSOR_DISTANCE_MM * math.sin(angle), -SENSOR_DISTANCE_MM]
    )
    sensor = _world(pair.outer_to_world, sensor_local)
    kept = []
    for points, labels, transform in (
        (pair.inner_points_mm, pair.inner_labels, pair.inner_to_world),
        (pair.outer_points_mm, pair.outer_labels, pair.outer_to_world),
    ):
        normals = _true_normals(_local(transform, points), labels) @ transform[:3, :3].T
        ray = sensor - points
        cosine = np.einsum("ij,ij->i", normals, ray) / np.linalg.norm(ray, axis=1)
        kept.append(points[(cosine > math.cos(math.radians(MAX_INCIDENCE_DEG))) & (labels != "stray")])
    inner_mask = np.arange(sum(map(len, kept))) < len(kept[0])
    return View(np.concatenate(kept), sensor, inner_mask)


def write_view(path: Path, view: View, *, with_viewpoint: bool = True) -> Path:
    """A binary PLY of the view's x, y, z, its sensor as ``comment viewpoint`` (unless told not to): the
    station generator's writer (:func:`laser_views.write`), which reads only those two fields."""
    return laser_views.write(path, view, with_viewpoint=with_viewpoint)
