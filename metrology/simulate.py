"""Synthetic laser scans of the dual-spigot device, with known truth.

The two parts are CAD-like meshes made by revolving 2-D profiles
(:func:`trimesh.creation.revolve`); every dimension lives in one frozen
:class:`DeviceGeometry`.  The parts are placed at a known relative pose, moved
together by a rigid scanner pose, and ray cast from a set of viewpoints with
:class:`open3d.t.geometry.RaycastingScene`.  The scanner model adds range noise
along the beam, incidence-angle dropout, mixed-pixel points at depth jumps,
optional stray points and an optional fixture plane.

Frames
------
*Device frame*: the outer part's axis is ``z``, its mouth is at ``z = 0`` and
the bore goes toward ``+z``.  The inner part sits at ``z < 0`` and is inserted
along ``+z``; its leading end face is at ``z = -gap_mm`` (before the tilt is
applied about the axis point in the mating plane).
*Scanner frame*: the frame of the written point clouds,
``p_scanner = R · p_device + t`` (``R``, ``t`` seeded random or identity).
*Assembly frame* (SPEC §2): origin where the outer axis meets the mating plane,
``z`` along the outer axis, ``x`` = the scanner X axis projected on the mating
plane (scanner Y if X is within 10° of the axis), ``y = z × x``.

Truth follows SPEC §2/§3: the mating plane is ``z = 0`` (the outer's mouth),
``d_a`` is the distance between the axes in that plane (Eq. 4), ``θ`` the angle
between the axes, ``d_b = d_a + lever · sin θ`` (Eq. 5).  Both axis directions
point along the insertion direction (inner → outer).

Heavy libraries (trimesh, open3d, scipy) are imported inside the functions that
need them, so importing this module is cheap.
"""
from __future__ import annotations

import functools
import json
import math
import sys
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from metrology.io import UNITS_TO_MM, InputError, atomic_write_text, write_ply
from metrology.pose import assembly_frame

TRUTH_SCHEMA = "oring.truth/1"

#: Length of one file unit in mm (the PLY files are written in these units).
UNIT_MM = UNITS_TO_MM  # io's table: the scanner writes every unit the reader reads

#: Labels of points that do not lie on a part surface.
STRAY_LABEL = "stray"
MIXED_LABEL = "mixed"
FIXTURE_LABEL = "fixture"

# --------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class DeviceGeometry:
    """Every radius and length of the two parts, in mm.

    Build it from the two first-step radii with :meth:`from_radii`; the other
    dimensions default to a plausible lateral-thrust device (bore Ø80, dual
    spigot, O-rings of 2.6 mm cross-section).

    Attributes
    ----------
    inner_radius_mm : float, mm
        Spigot step 1 radius of the inner part (SPEC §6 ``inner_radius_mm``).
    outer_radius_mm : float, mm
        Bore step 1 radius of the outer part (SPEC §6 ``outer_radius_mm``).
    step_drop_mm : float, mm
        Radius difference between step 1 and the deeper, smaller step 2 (both parts).
    bore_step1_depth_mm : float, mm
        Axial depth of the bore step 1 / step 2 transition, from the mouth.
    bore_depth_mm : float, mm
        Axial depth of the bore bottom, from the mouth.
    outer_wall_radius_mm : float, mm
        Radius of the outer part's outside wall (the front face annulus reaches it).
    outer_bottom_thickness_mm : float, mm
        Material behind the bore bottom.
    spigot2_length_mm, spigot1_length_mm : float, mm
        Axial lengths of the inner's leading step 2 and of step 1 behind it.
    flange_radius_mm, flange_length_mm : float, mm
        The inner's body / flange behind step 1.
    chamfer_mm : float, mm
        45° chamfer on the mouth, the spigot's leading edge and the step-2 shoulder.
    groove_width_mm : float, mm
        Axial width of each O-ring groove (one at the middle of each spigot step).
    oring_cross_section_mm : float, mm
        O-ring cord diameter.
    oring_proud_mm : float, mm
        How far the O-ring stands out of its spigot surface (groove depth =
        cross-section − proud, the O-ring rests on the groove bottom).
    sections : int
        Angular facets of the revolved meshes; 720 keeps the chord error of a
        Ø80 bore below 0.4 µm, far below any scanner noise.
    oring_segments : int
        Facets of the O-ring cross-section circle.
    """

    inner_radius_mm: float = 39.8
    outer_radius_mm: float = 40.0
    step_drop_mm: float = 5.0
    bore_step1_depth_mm: float = 20.0
    bore_depth_mm: float = 40.0
    outer_wall_radius_mm: float = 50.0
    outer_bottom_thickness_mm: float = 10.0
    spigot2_length_mm: float = 20.0
    spigot1_length_mm: float = 20.0
    flange_radius_mm: float = 50.0
    flange_length_mm: float = 10.0
    chamfer_mm: float = 0.5
    groove_width_mm: float = 3.6
    oring_cross_section_mm: float = 2.6
    oring_proud_mm: float = 0.3
    sections: int = 720
    oring_segments: int = 48

    @classmethod
    def from_radii(cls, inner_radius_mm: float = 39.8, outer_radius_mm: float = 40.0,
                   **overrides) -> "DeviceGeometry":
        """Geometry from the two first-step radii (mm); other fields may be overridden."""
        return cls(inner_radius_mm=inner_radius_mm, outer_radius_mm=outer_radius_mm, **overrides)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise InputError(f"{f.name}: must be a positive finite number, got {value!r}")
        checks = (
            (self.inner_radius_mm < self.outer_radius_mm,
             "inner_radius_mm: must be smaller than outer_radius_mm"),
            (self.inner_step2_radius_mm < self.outer_step2_radius_mm,
             "step_drop_mm: step 2 of the inner must be smaller than step 2 of the bore"),
            (self.groove_depth_mm + self.chamfer_mm < self.inner_step2_radius_mm,
             "step_drop_mm: leaves no material under the step 2 groove"),
            (self.oring_proud_mm < self.oring_cross_section_mm,
             "oring_proud_mm: must be smaller than oring_cross_section_mm"),
            (self.oring_cross_section_mm < self.groove_width_mm,
             "groove_width_mm: must exceed oring_cross_section_mm"),
            (self.groove_width_mm + 2 * self.chamfer_mm < min(self.spigot1_length_mm, self.spigot2_length_mm),
             "groove_width_mm: does not fit on a spigot step"),
            (self.chamfer_mm < min(self.step_drop_mm, self.bore_step1_depth_mm),
             "chamfer_mm: larger than the step it cuts"),
            (self.bore_step1_depth_mm < self.bore_depth_mm,
             "bore_step1_depth_mm: must be smaller than bore_depth_mm"),
            (self.outer_wall_radius_mm > self.outer_radius_mm + self.chamfer_mm,
             "outer_wall_radius_mm: must exceed outer_radius_mm + chamfer_mm"),
            (self.flange_radius_mm > self.inner_radius_mm + self.oring_proud_mm,
             "flange_radius_mm: must exceed inner_radius_mm"),
            (self.sections >= 64 and isinstance(self.sections, int),
             "sections: must be an integer >= 64"),
            (self.oring_segments >= 8 and isinstance(self.oring_segments, int),
             "oring_segments: must be an integer >= 8"),
        )
        for ok, message in checks:
            if not ok:
                raise InputError(message)

    @property
    def inner_step2_radius_mm(self) -> float:
        """Radius of the inner's leading step 2, mm."""
        return self.inner_radius_mm - self.step_drop_mm

    @property
    def outer_step2_radius_mm(self) -> float:
        """Radius of the bore's deeper step 2, mm."""
        return self.outer_radius_mm - self.step_drop_mm

    @property
    def groove_depth_mm(self) -> float:
        """Radial depth of an O-ring groove below its spigot surface, mm."""
        return self.oring_cross_section_mm - self.oring_proud_mm

    @property
    def inner_length_mm(self) -> float:
        """Axial length of the inner part, leading end face to back face, mm."""
        return self.spigot2_length_mm + self.spigot1_length_mm + self.flange_length_mm

    def groove_centre_z_mm(self, step: int) -> float:
        """Axial position of the groove on spigot ``step`` (1 or 2), inner local frame, mm.

        The inner's local frame has its leading end face at ``z = 0`` and its
        body toward ``-z``; each groove sits at the middle of its step.
        """
        if step == 2:
            return -0.5 * self.spigot2_length_mm
        if step == 1:
            return -self.spigot2_length_mm - 0.5 * self.spigot1_length_mm
        raise InputError(f"step: must be 1 or 2, got {step!r}")


@dataclass(frozen=True)
class PartMesh:
    """One part's triangle mesh with a surface label per face.

    Attributes
    ----------
    vertices : (v, 3) float64, mm
        Vertex positions in the frame stated by the producer (local or scanner).
    faces : (f, 3) int64
        Vertex indices, outward normals (counter-clockwise seen from outside).
    face_labels : (f,) str
        Surface each face belongs to, e.g. ``'spigot1'``, ``'oring1'``, ``'bore1'``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_labels: np.ndarray

    def transformed(self, transform: np.ndarray) -> "PartMesh":
        """The same mesh moved by a rigid (4, 4) transform."""
        vertices = self.vertices @ transform[:3, :3].T + transform[:3, 3]
        return PartMesh(_frozen(vertices), self.faces, self.face_labels)

    def select(self, labels: Sequence[str]) -> "PartMesh":
        """The faces carrying any of ``labels`` (vertices are kept as they are)."""
        keep = np.isin(self.face_labels, list(labels))
        return PartMesh(self.vertices, _frozen(self.faces[keep]), _frozen(self.face_labels[keep]))

    def to_trimesh(self):
        """A :class:`trimesh.Trimesh` copy (no processing, vertex order kept)."""
        import trimesh

        return trimesh.Trimesh(self.vertices.copy(), self.faces.copy(), process=False)


def _frozen(array: np.ndarray) -> np.ndarray:
    """Make an array read-only so frozen results stay immutable."""
    array = np.asarray(array)
    array.setflags(write=False)
    return array


# A profile is a polyline of (radius, z) vertices with one label per segment.
_Profile = tuple[list[tuple[float, float]], list[str]]


def _inner_profile(g: DeviceGeometry) -> _Profile:
    """(radius, z) polyline of the inner part, axis to axis, local frame (leading face at 0)."""
    r1, r2, c = g.inner_radius_mm, g.inner_step2_radius_mm, g.chamfer_mm
    half_groove, depth = 0.5 * g.groove_width_mm, g.groove_depth_mm
    z_step, z_flange = -g.spigot2_length_mm, -g.spigot2_length_mm - g.spigot1_length_mm
    z_back = z_flange - g.flange_length_mm
    zg2, zg1 = g.groove_centre_z_mm(2), g.groove_centre_z_mm(1)
    points = [
        (0.0, 0.0), (r2 - c, 0.0), (r2, -c),
        (r2, zg2 + half_groove), (r2 - depth, zg2 + half_groove),
        (r2 - depth, zg2 - half_groove), (r2, zg2 - half_groove),
        (r2, z_step), (r1 - c, z_step), (r1, z_step - c),
        (r1, zg1 + half_groove), (r1 - depth, zg1 + half_groove),
        (r1 - depth, zg1 - half_groove), (r1, zg1 - half_groove),
        (r1, z_flange), (g.flange_radius_mm, z_flange),
        (g.flange_radius_mm, z_back), (0.0, z_back),
    ]
    labels = ["end_face", "chamfer2", "spigot2", "groove2", "groove2", "groove2", "spigot2",
              "shoulder", "chamfer1", "spigot1", "groove1", "groove1", "groove1", "spigot1",
              "flange_face", "flange", "back_face"]
    return points, labels


def _outer_profile(g: DeviceGeometry) -> _Profile:
    """(radius, z) polyline of the outer part, axis to axis, local frame (mouth at 0)."""
    r1, r2, c = g.outer_radius_mm, g.outer_step2_radius_mm, g.chamfer_mm
    z_back = g.bore_depth_mm + g.outer_bottom_thickness_mm
    points = [
        (0.0, g.bore_depth_mm), (r2, g.bore_depth_mm), (r2, g.bore_step1_depth_mm),
        (r1, g.bore_step1_depth_mm), (r1, c), (r1 + c, 0.0), (g.outer_wall_radius_mm, 0.0),
        (g.outer_wall_radius_mm, z_back), (0.0, z_back),
    ]
    labels = ["bottom", "bore2", "bore_step", "bore1", "mouth_chamfer", "front_face",
              "outer_wall", "back_face"]
    return points, labels


def _revolve(profile_points: np.ndarray, sections: int):
    """Revolve a (radius, z) polyline about z into a watertight mesh with outward normals."""
    import trimesh

    mesh = trimesh.creation.revolve(profile_points, sections=sections)
    if mesh.volume < 0:  # the profile's walking direction decides the winding
        mesh.invert()
    return mesh


def _labelled_revolution(profile: _Profile, sections: int) -> PartMesh:
    """Revolve a labelled profile; each face takes the label of its nearest profile segment."""
    points, labels = profile
    points = np.asarray(points, dtype=float)
    mesh = _revolve(points, sections)
    centroids = mesh.triangles_center
    rz = np.column_stack([np.hypot(centroids[:, 0], centroids[:, 1]), centroids[:, 2]])
    start, end = points[:-1], points[1:]
    seg = end - start
    # Distance from each face centroid to each segment in the (r, z) half-plane.
    rel = rz[:, None, :] - start[None, :, :]
    u = np.clip(np.einsum("nkj,kj->nk", rel, seg) / np.einsum("kj,kj->k", seg, seg), 0.0, 1.0)
    dist = np.linalg.norm(rel - u[..., None] * seg[None], axis=2)
    face_labels = np.asarray(labels)[np.argmin(dist, axis=1)]
    return PartMesh(_frozen(np.asarray(mesh.vertices, float)), _frozen(np.asarray(mesh.faces, np.int64)),
                    _frozen(face_labels.astype("<U16")))


def _oring_mesh(g: DeviceGeometry, step: int) -> PartMesh:
    """Torus of the O-ring on spigot ``step``, resting on its groove bottom, inner local frame."""
    spigot_radius = g.inner_radius_mm if step == 1 else g.inner_step2_radius_mm
    tube = 0.5 * g.oring_cross_section_mm
    centre_r = spigot_radius + g.oring_proud_mm - tube
    t = np.linspace(0.0, 2.0 * np.pi, g.oring_segments + 1)
    circle = np.column_stack([centre_r + tube * np.cos(t), g.groove_centre_z_mm(step) + tube * np.sin(t)])
    circle[-1] = circle[0]  # exactly closed, so the torus is watertight
    mesh = _revolve(circle, g.sections)
    return PartMesh(_frozen(np.asarray(mesh.vertices, float)), _frozen(np.asarray(mesh.faces, np.int64)),
                    _frozen(np.full(len(mesh.faces), f"oring{step}", dtype="<U16")))


def _concatenate(parts: Sequence[PartMesh]) -> PartMesh:
    """One mesh from several, face labels kept."""
    vertices, faces, offset = [], [], 0
    for part in parts:
        vertices.append(part.vertices)
        faces.append(part.faces + offset)
        offset += len(part.vertices)
    return PartMesh(_frozen(np.concatenate(vertices)), _frozen(np.concatenate(faces)),
                    _frozen(np.concatenate([p.face_labels for p in parts])))


@functools.lru_cache(maxsize=8)  # meshes are read-only, and a frozen geometry is hashable
def inner_mesh(geometry: DeviceGeometry | None = None) -> PartMesh:
    """The inner part (spigot steps, grooves, O-rings, flange), its local frame.

    Local frame: axis ``z``, leading end face at ``z = 0``, body toward ``-z``
    (the part is inserted along ``+z``).  Units mm.
    """
    g = geometry or DeviceGeometry()
    body = _labelled_revolution(_inner_profile(g), g.sections)
    return _concatenate([body, _oring_mesh(g, 1), _oring_mesh(g, 2)])


@functools.lru_cache(maxsize=8)
def outer_mesh(geometry: DeviceGeometry | None = None) -> PartMesh:
    """The outer part (stepped blind bore, front face, outer wall), its local frame.

    Local frame: axis ``z``, mouth at ``z = 0``, bore going toward ``+z``.  Units mm.
    """
    g = geometry or DeviceGeometry()
    return _labelled_revolution(_outer_profile(g), g.sections)


# --------------------------------------------------------------------------- placement


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) rotation taking unit vector ``a`` to unit vector ``b`` about ``a × b``."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-15:
        if c > 0:
            return np.eye(3)
        raise InputError("theta_deg: tilt of 180° is not an assembly pose")
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def _rigid(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation (mm)."""
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, translation
    return transform


@dataclass(frozen=True)
class Placement:
    """Where the parts are, as rigid (4, 4) transforms (mm).

    Attributes
    ----------
    inner_to_device : (4, 4) float
        Inner local frame → device frame (the tilt and offset of the pose).
    device_to_scanner : (4, 4) float
        Device frame → scanner frame (the scanner pose).
    """

    inner_to_device: np.ndarray
    device_to_scanner: np.ndarray


def place_parts(*, d_a_mm: float, theta_deg: float, offset_direction_deg: float,
                tilt_direction_deg: float, gap_mm: float, scanner_pose: str,
                rng: np.random.Generator) -> Placement:
    """Transforms for a relative pose and a scanner pose.

    The inner axis is tilted by ``theta_deg`` toward ``tilt_direction_deg``
    (azimuth about the outer axis) and shifted so that it meets the mating plane
    ``z = 0`` at ``d_a_mm`` from the outer axis toward ``offset_direction_deg``;
    its leading end face centre is where the inner axis crosses ``z = -gap_mm``.

    Parameters
    ----------
    d_a_mm, theta_deg, offset_direction_deg, tilt_direction_deg, gap_mm : float
        Relative pose, mm and degrees.
    scanner_pose : {"random", "identity"}
        ``"random"``: a uniformly random rotation and a translation uniform in
        ±500 mm per coordinate, drawn from ``rng``.
    rng : numpy.random.Generator
        Source of the scanner pose.
    """
    phi, psi, theta = np.radians(offset_direction_deg), np.radians(tilt_direction_deg), np.radians(theta_deg)
    direction = np.array([math.sin(theta) * math.cos(psi), math.sin(theta) * math.sin(psi), math.cos(theta)])
    rotation = _rotation_between(np.array([0.0, 0.0, 1.0]), direction)
    axis_at_mating_plane = np.array([d_a_mm * math.cos(phi), d_a_mm * math.sin(phi), 0.0])
    leading_face_centre = axis_at_mating_plane - (gap_mm / direction[2]) * direction
    inner_to_device = _rigid(rotation, leading_face_centre)
    if scanner_pose == "identity":
        device_to_scanner = np.eye(4)
    elif scanner_pose == "random":
        from scipy.spatial.transform import Rotation

        scanner_rotation = Rotation.random(random_state=rng).as_matrix()
        device_to_scanner = _rigid(scanner_rotation, rng.uniform(-500.0, 500.0, size=3))
    else:
        raise InputError(f"scanner_pose: must be 'random' or 'identity', got {scanner_pose!r}")
    return Placement(_frozen(inner_to_device), _frozen(device_to_scanner))


# --------------------------------------------------------------------------- scanner


@dataclass(frozen=True)
class Viewpoint:
    """One scanner station: a pinhole raster of rays.

    Attributes
    ----------
    position : (3,) float, mm
        Where the beams start.
    look_at : (3,) float, mm
        The point at the image centre.
    up : (3,) float
        Image up direction (need not be orthogonal to the view direction).
    fov_deg : float, degrees
        Full field of view, both image directions.
    """

    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray
    fov_deg: float

    def transformed(self, transform: np.ndarray) -> "Viewpoint":
        """The same station moved by a rigid (4, 4) transform."""
        rotation, translation = transform[:3, :3], transform[:3, 3]
        return Viewpoint(rotation @ self.position + translation, rotation @ self.look_at + translation,
                         rotation @ self.up, self.fov_deg)

    def rays(self, resolution: int) -> np.ndarray:
        """(resolution, resolution, 3) unit beam directions, row-major image order."""
        forward = self.look_at - self.position
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        half = math.tan(math.radians(self.fov_deg) / 2.0)
        grid = np.linspace(-half, half, resolution)
        u, v = np.meshgrid(grid, -grid)  # rows top to bottom, columns left to right
        directions = forward + u[..., None] * right + v[..., None] * up
        return directions / np.linalg.norm(directions, axis=2, keepdims=True)


@dataclass(frozen=True)
class ScannerModel:
    """The sensor's error model.

    Attributes
    ----------
    noise_mm : float, mm
        Standard deviation of the Gaussian range error along the beam.
    max_incidence_deg : float, degrees
        Hits with a larger angle between beam and surface normal are never returned.
    dropout_exponent : float
        Dropout probability ``(incidence / max_incidence) ** dropout_exponent``.
    mixed_pixel_jump_mm : float, mm
        A neighbour this much nearer along the beam marks a depth discontinuity.
    mixed_pixel_probability : float
        Chance that a background pixel at a discontinuity returns a mixed point,
        placed uniformly between the foreground and background depth along its beam.
    """

    noise_mm: float = 0.02
    max_incidence_deg: float = 80.0
    dropout_exponent: float = 4.0
    mixed_pixel_jump_mm: float = 2.0
    mixed_pixel_probability: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_mm) and self.noise_mm >= 0):
            raise InputError(f"noise_mm: must be finite and >= 0, got {self.noise_mm!r}")
        if not 0 < self.max_incidence_deg <= 90:
            raise InputError(f"max_incidence_deg: must be in (0, 90], got {self.max_incidence_deg!r}")
        if not (self.dropout_exponent > 0 and self.mixed_pixel_jump_mm > 0):
            raise InputError("dropout_exponent: it and mixed_pixel_jump_mm must be positive")
        if not 0 <= self.mixed_pixel_probability <= 1:
            raise InputError(f"mixed_pixel_probability: must be in [0, 1], got {self.mixed_pixel_probability!r}")


#: ``keep(points (..., 3) mm) -> (...) bool``: the region a sensor returns points from.
KeepRegion = Callable[[np.ndarray], np.ndarray]


def _progress(message: str) -> None:
    """One progress line on stderr (stdout carries only results)."""
    print(f"simulate: {message}", file=sys.stderr, flush=True)


def _sector_azimuths(arc_deg: float, arc_centre_deg: float, count: int) -> np.ndarray:
    """``count`` azimuths (rad) spread evenly over the sector."""
    offsets = (np.arange(count) + 0.5) / count - 0.5
    return np.radians(arc_centre_deg + offsets * arc_deg)


def _stations_per_ring(arc_deg: float) -> int:
    # One station per 45° keeps every surface direction within ~60° of some beam.
    return max(2, math.ceil(arc_deg / 45.0))


def inner_viewpoints(geometry: DeviceGeometry, arc_deg: float = 360.0,
                     arc_centre_deg: float = 90.0) -> list[Viewpoint]:
    """Stations around the inner part's outside, inner local frame (mm).

    Two rings: one square to the axis at the spigot, one from ahead of the
    leading end (sees the end face and the leading step).  Stations sit at
    azimuths inside the sector, so the seen arc of the spigot ≈ ``arc_deg``
    plus what a beam reaches around the side; :func:`make_scans` crops to the sector.
    """
    length = geometry.inner_length_mm
    middle = np.array([0.0, 0.0, -0.5 * length])
    stations = []
    for azimuth in _sector_azimuths(arc_deg, arc_centre_deg, _stations_per_ring(arc_deg)):
        radial = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        stations.append(Viewpoint(middle + 260.0 * radial, middle, np.array([0.0, 0.0, 1.0]), 26.0))
        stations.append(Viewpoint(np.array([0.0, 0.0, 160.0]) + 180.0 * radial,
                                  np.array([0.0, 0.0, -0.4 * length]), np.array([0.0, 0.0, 1.0]), 36.0))
    return stations


def _raised_above(station: Viewpoint, plate_y_mm: float, clearance_mm: float = 5.0) -> Viewpoint:
    """``station`` moved up (device +y) to ``clearance_mm`` above the plate at ``y = plate_y_mm``."""
    position = np.array(station.position, dtype=np.float64)
    position[1] = plate_y_mm + clearance_mm
    return replace(station, position=position)


def outer_viewpoints(geometry: DeviceGeometry, arc_deg: float = 360.0,
                     arc_centre_deg: float = 90.0) -> list[Viewpoint]:
    """Stations looking into the outer part's mouth, outer (device) frame (mm).

    A station at azimuth ``a`` sees the bore wall around ``a + 180°`` (the near
    wall faces away from it), so stations sit opposite the sector they cover.
    """
    # Aim at the mouth region and keep the field narrow: the bore wall matters, the face less.
    look_at = np.array([0.0, 0.0, 0.25 * geometry.bore_depth_mm])
    stations = []
    for azimuth in _sector_azimuths(arc_deg, arc_centre_deg, _stations_per_ring(arc_deg)) + np.pi:
        radial = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        stations.append(Viewpoint(np.array([0.0, 0.0, -170.0]) + 110.0 * radial, look_at,
                                  np.array([0.0, 0.0, 1.0]), 24.0))
    return stations


def fixture_mesh(geometry: DeviceGeometry, gap_mm: float) -> PartMesh:
    """A flat plate under both parts (device frame ``y = -(largest radius + 1 mm)``), mm."""
    radius = max(geometry.outer_wall_radius_mm, geometry.flange_radius_mm)
    y, half_width = -(radius + 1.0), radius + 30.0
    # A plate just larger than the parts: a real fixture fills little of the field of view.
    z0 = -gap_mm - geometry.inner_length_mm - 20.0
    z1 = geometry.bore_depth_mm + geometry.outer_bottom_thickness_mm + 20.0
    vertices = np.array([[-half_width, y, z0], [half_width, y, z0], [half_width, y, z1], [-half_width, y, z1]])
    faces = np.array([[0, 2, 1], [0, 3, 2]])  # normal +y: facing the parts
    return PartMesh(_frozen(vertices), _frozen(faces), _frozen(np.full(2, FIXTURE_LABEL, dtype="<U16")))


@dataclass(frozen=True)
class Scan:
    """Points from ray casting one part, in the frame the meshes were given in.

    Attributes
    ----------
    points : (n, 3) float64, mm
    normals : (n, 3) float64
        Unit surface normals oriented toward the station that saw the point.
    labels : (n,) str
        Surface of origin (a face label, ``'mixed'`` or ``'stray'``).
    station : (n,) int
        Index of the viewpoint that produced the point (-1 for stray points).
    """

    points: np.ndarray
    normals: np.ndarray
    labels: np.ndarray
    station: np.ndarray


def _cast_stations(mesh: PartMesh, viewpoints: Sequence[Viewpoint], resolution: int,
                   scanner: ScannerModel, rng: np.random.Generator,
                   keep: "KeepRegion | None") -> Scan:
    """Ray cast every station at ``resolution``² rays and apply the scanner model."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    triangles = mesh.vertices[mesh.faces]  # (f, 3, 3) float64 for exact re-intersection
    face_normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    face_normals /= np.linalg.norm(face_normals, axis=1, keepdims=True)
    cos_limit = math.cos(math.radians(scanner.max_incidence_deg))

    chunks = []
    for index, view in enumerate(viewpoints):
        directions = view.rays(resolution)
        origins = np.broadcast_to(view.position, directions.shape)
        rays = np.concatenate([origins, directions], axis=2).astype(np.float32)
        # nthreads=1: results do not depend on the thread count and we share the CPUs.
        hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)
        face = hit["primitive_ids"].numpy().astype(np.int64)
        found = np.isfinite(hit["t_hit"].numpy())
        face = np.where(found, face, 0)
        normal = face_normals[face]
        # Re-intersect in float64 with the hit triangle's plane: Embree works in float32.
        denom = np.einsum("hwj,hwj->hw", directions, normal)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.einsum("hwj,hwj->hw", triangles[face, 0] - view.position, normal) / denom
        depth = np.where(found, depth, np.inf)
        cos_incidence = np.abs(denom)
        incidence_ratio = np.degrees(np.arccos(np.clip(cos_incidence, 0, 1))) / scanner.max_incidence_deg
        returned = found & (cos_incidence > cos_limit) \
            & (rng.random(depth.shape) >= incidence_ratio ** scanner.dropout_exponent)
        depth = np.where(returned, depth, np.inf)

        # Mixed pixels: a background pixel beside a much nearer foreground pixel
        # returns a range between the two, along its own beam (i.e. in free air).
        nearest_neighbour = np.full(depth.shape, np.inf)
        nearest_neighbour[:, 1:] = np.minimum(nearest_neighbour[:, 1:], depth[:, :-1])
        nearest_neighbour[:, :-1] = np.minimum(nearest_neighbour[:, :-1], depth[:, 1:])
        nearest_neighbour[1:, :] = np.minimum(nearest_neighbour[1:, :], depth[:-1, :])
        nearest_neighbour[:-1, :] = np.minimum(nearest_neighbour[:-1, :], depth[1:, :])
        with np.errstate(invalid="ignore"):  # inf - inf where neither pixel returned
            jump = depth - nearest_neighbour
        edge = np.isfinite(jump) & (jump > scanner.mixed_pixel_jump_mm)
        mixed = edge & (rng.random(depth.shape) < scanner.mixed_pixel_probability)
        blend = rng.random(depth.shape)
        depth[mixed] = nearest_neighbour[mixed] + blend[mixed] * jump[mixed]

        depth = depth + scanner.noise_mm * rng.standard_normal(depth.shape)
        points = view.position + depth[..., None] * directions
        oriented = np.where((denom > 0)[..., None], -normal, normal)  # toward the station
        labels = np.where(mixed, MIXED_LABEL, mesh.face_labels[face])
        select = np.isfinite(depth)
        if keep is not None:
            select[select] = keep(points[select])
        chunks.append((points[select], oriented[select], labels[select],
                       np.full(int(select.sum()), index, dtype=np.int64)))
    return Scan(*(np.concatenate([c[i] for c in chunks]) for i in range(4)))


def scan_part(mesh: PartMesh, viewpoints: Sequence[Viewpoint], n_points: int, *,
              scanner: ScannerModel | None = None, rng: np.random.Generator,
              keep: "KeepRegion | None" = None, stray_fraction: float = 0.0,
              stray_box_mm: np.ndarray | None = None) -> Scan:
    """Scan one mesh from several stations and return about ``n_points`` points.

    A coarse pass measures how many rays come back; the full pass is sized to
    overshoot by ~30 % and is then thinned at random to ``n_points`` (fewer only
    when the surfaces cannot give more).

    Parameters
    ----------
    mesh : PartMesh
        The scene (part plus optional fixture), mm.
    viewpoints : sequence of Viewpoint
        Stations in the mesh's frame.
    n_points : int
        Total points wanted, stray ones included.
    scanner : ScannerModel, optional
        Error model (default :class:`ScannerModel()`).
    rng : numpy.random.Generator
        The only randomness used.
    keep : callable, optional
        ``keep(points (..., 3)) -> (...) bool``: the sensor's working region;
        points outside it are not returned.
    stray_fraction : float
        Fraction of the returned points that are stray, uniform in ``stray_box_mm``.
    stray_box_mm : (2, 3) float, mm, optional
        Lower and upper corner of the stray-point box (default: mesh bounds + 10 mm).
    """
    scanner = scanner or ScannerModel()
    if not viewpoints:
        raise InputError("viewpoints: at least one station is needed")
    if not 0 <= stray_fraction < 1:
        raise InputError(f"outlier_fraction: must be in [0, 1), got {stray_fraction!r}")
    n_stray = int(round(stray_fraction * n_points))
    n_surface = n_points - n_stray

    probe_resolution = 48
    probe = _cast_stations(mesh, viewpoints, probe_resolution, scanner, rng, keep)
    yield_per_ray = max(len(probe.points), 1) / (len(viewpoints) * probe_resolution ** 2)
    rays_per_station = 1.3 * n_surface / (yield_per_ray * len(viewpoints))
    resolution = int(np.clip(math.ceil(math.sqrt(rays_per_station)), 16, 3000))
    scan = _cast_stations(mesh, viewpoints, resolution, scanner, rng, keep)
    if len(scan.points) > n_surface:
        chosen = np.sort(rng.choice(len(scan.points), size=n_surface, replace=False))
        scan = Scan(*(a[chosen] for a in (scan.points, scan.normals, scan.labels, scan.station)))

    if n_stray:
        box = stray_box_mm if stray_box_mm is not None else np.array(
            [mesh.vertices.min(axis=0) - 10.0, mesh.vertices.max(axis=0) + 10.0])
        stray_points = rng.uniform(box[0], box[1], size=(n_stray, 3))
        stray_normals = rng.standard_normal((n_stray, 3))
        stray_normals /= np.linalg.norm(stray_normals, axis=1, keepdims=True)
        # Scanners orient every normal toward the sensor; use the first station.
        flip = np.einsum("nj,nj->n", stray_normals, viewpoints[0].position - stray_points) < 0
        stray_normals[flip] *= -1
        scan = Scan(np.concatenate([scan.points, stray_points]),
                    np.concatenate([scan.normals, stray_normals]),
                    np.concatenate([scan.labels, np.full(n_stray, STRAY_LABEL)]),
                    np.concatenate([scan.station, np.full(n_stray, -1, dtype=np.int64)]))
    return scan


# --------------------------------------------------------------------------- the pair


@dataclass(frozen=True)
class SyntheticPair:
    """Two synthetic scans and the truth they were made from.

    Attributes
    ----------
    inner_points, outer_points : (n, 3) float64, file units (``truth["units"]``), scanner frame
    inner_normals, outer_normals : (n, 3) float64
        Unit normals oriented toward the station that saw each point.
    inner_labels, outer_labels : (n,) str
        Surface of origin of each point: ``'spigot1'``, ``'oring1'``, ``'bore1'``,
        ``'front_face'``, ``'fixture'``, ``'mixed'``, ``'stray'``, ...
    inner_viewpoint, outer_viewpoint : (3,) float64, file units, scanner frame
        First station of each scan (written as the PLY's ``comment viewpoint``).
    inner_mesh, outer_mesh : PartMesh
        The placed meshes in the scanner frame, **mm** (for checking the points).
    fixture : PartMesh or None
        The fixture plate in the scanner frame, mm, if one was scanned.
    truth : dict
        JSON-ready truth (lengths mm, angles degrees), see :func:`make_scans`.
    """

    inner_points: np.ndarray
    inner_normals: np.ndarray
    inner_labels: np.ndarray
    outer_points: np.ndarray
    outer_normals: np.ndarray
    outer_labels: np.ndarray
    inner_viewpoint: np.ndarray
    outer_viewpoint: np.ndarray
    inner_mesh: PartMesh
    outer_mesh: PartMesh
    fixture: PartMesh | None
    truth: dict


def _azimuth_window(transform_to_local: np.ndarray, arc_deg: float, arc_centre_deg: float):
    """``keep`` predicate: azimuth about a part's local z axis within the sector."""
    if arc_deg >= 360.0:
        return None
    rotation, translation = transform_to_local[:3, :3], transform_to_local[:3, 3]
    centre, half = math.radians(arc_centre_deg), math.radians(arc_deg) / 2.0

    def keep(points: np.ndarray) -> np.ndarray:
        local = points @ rotation.T + translation
        azimuth = np.arctan2(local[..., 1], local[..., 0])
        return np.abs(np.angle(np.exp(1j * (azimuth - centre)))) <= half

    return keep


def _check_number(name: str, value, low: float | None = None, high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value):
        raise InputError(f"{name}: must be a finite number, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise InputError(f"{name}: must be in [{low}, {high}], got {value!r}")
    return float(value)


def _listify(value) -> object:
    """numpy → plain Python for JSON."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def make_scans(*, d_a_mm: float = 0.09, theta_deg: float = 0.05, offset_direction_deg: float = 0.0,
               tilt_direction_deg: float | None = None, gap_mm: float = 5.0, noise_mm: float = 0.02,
               arc_deg: float = 360.0, arc_centre_deg: float = 90.0, outlier_fraction: float = 0.0,
               fixture_plane: bool = False, units: str = "mm", scanner_pose: str = "random",
               points_per_part: int = 100_000, geometry: DeviceGeometry | None = None,
               lever_mm: float = 40.0, mixed_pixel_probability: float = 0.5,
               seed: int = 0) -> SyntheticPair:
    """Scan the inner and the outer part at a known relative pose.

    Parameters
    ----------
    d_a_mm : float, mm
        Distance of the inner axis from the outer axis in the mating plane (Eq. 4).
    theta_deg : float, degrees
        Tilt of the inner axis relative to the outer axis, in [0, 10].
    offset_direction_deg : float, degrees
        Azimuth of the offset about the outer axis, device frame.
    tilt_direction_deg : float, degrees, optional
        Azimuth toward which the inner axis leans (its far end moves that way);
        default = ``offset_direction_deg`` (offset and tilt add up: Eq. 5's worst case).
    gap_mm : float, mm
        Axial gap between the inner's leading end face and the mating plane.
    noise_mm : float, mm
        Gaussian range noise along the beam (1σ).
    arc_deg : float, degrees
        Angular sector of each part the scanner covers, 120..360.
    arc_centre_deg : float, degrees
        Azimuth (each part's own frame) at the middle of that sector.
    outlier_fraction : float
        Fraction of each cloud that is stray points, uniform in a box around the part.
    fixture_plane : bool
        Put a plate under the parts; it is scanned too, and stations below it are dropped.
    units : {"mm", "m", "in"}
        Units of the returned points and of the PLY files (truth stays in mm).
    scanner_pose : {"random", "identity"}
        Rigid pose of the device in the scanner frame (random: seeded from ``seed``).
    points_per_part : int
        Points in each cloud (fewer only if the visible surfaces cannot give them).
    geometry : DeviceGeometry, optional
        Part dimensions (default :class:`DeviceGeometry()`).
    lever_mm : float, mm
        ``d`` of Eq. 5 for the truth's ``d_b_mm``.
    mixed_pixel_probability : float
        Chance that a pixel just behind a depth jump returns a mixed point.
    seed : int
        Every random draw comes from this seed: same arguments → same arrays.

    Returns
    -------
    SyntheticPair
        Clouds in the scanner frame and ``truth`` with: ``schema``, ``d_a_mm``,
        ``theta_deg``, ``d_b_mm``, ``lever_mm``, ``offset_mm`` [2] and
        ``direction_deg`` (assembly frame), ``mating_plane_point_mm`` [3],
        ``frame`` (assembly frame rows, scanner coordinates),
        ``bore_front_edge_point_mm`` and ``d_a_at_bore_front_edge_mm`` (the same
        at the end of the mouth chamfer, where a fitted bore begins), ``inner`` and
        ``outer`` (``axis_point_mm`` at the mating plane, ``axis_direction``
        along insertion, ``radius_mm``, ``step2_radius_mm``, ``points``,
        ``label_counts``, ``viewpoint_mm``), ``scanner_to_device`` pose,
        ``parameters`` (the arguments) and ``geometry``.
    """
    g = geometry or DeviceGeometry()
    d_a_mm = _check_number("d_a_mm", d_a_mm, 0.0, 0.5 * g.step_drop_mm)
    theta_deg = _check_number("theta_deg", theta_deg, 0.0, 10.0)
    offset_direction_deg = _check_number("offset_direction_deg", offset_direction_deg)
    tilt_direction_deg = offset_direction_deg if tilt_direction_deg is None \
        else _check_number("tilt_direction_deg", tilt_direction_deg)
    gap_mm = _check_number("gap_mm", gap_mm, 0.0, 1000.0)
    arc_deg = _check_number("arc_deg", arc_deg, 120.0, 360.0)
    arc_centre_deg = _check_number("arc_centre_deg", arc_centre_deg)
    outlier_fraction = _check_number("outlier_fraction", outlier_fraction, 0.0, 0.5)
    lever_mm = _check_number("lever_mm", lever_mm, 0.0)
    if units not in UNIT_MM:
        raise InputError(f"units: must be one of {sorted(UNIT_MM)}, got {units!r}")
    if isinstance(points_per_part, bool) or not isinstance(points_per_part, (int, np.integer)) \
            or not 100 <= points_per_part <= 5_000_000:
        raise InputError(f"points_per_part: must be an integer in [100, 5000000], got {points_per_part!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed: must be a non-negative integer, got {seed!r}")
    scanner = ScannerModel(noise_mm=_check_number("noise_mm", noise_mm, 0.0, 5.0),
                           mixed_pixel_probability=mixed_pixel_probability)

    pose_rng, inner_rng, outer_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    placement = place_parts(d_a_mm=d_a_mm, theta_deg=theta_deg, offset_direction_deg=offset_direction_deg,
                            tilt_direction_deg=tilt_direction_deg, gap_mm=gap_mm,
                            scanner_pose=scanner_pose, rng=pose_rng)
    inner_to_device = placement.inner_to_device
    inner_device = inner_mesh(g).transformed(inner_to_device)
    outer_device = outer_mesh(g)
    inner_stations = [v.transformed(inner_to_device) for v in inner_viewpoints(g, arc_deg, arc_centre_deg)]
    outer_stations = outer_viewpoints(g, arc_deg, arc_centre_deg)
    fixture = fixture_mesh(g, gap_mm) if fixture_plane else None
    if fixture is not None:
        # A station under the plate would see only its underside: the plate hides that side.
        plate_y = fixture.vertices[0, 1]
        inner_stations = [v for v in inner_stations if v.position[1] > plate_y]
        # A bore is seen through its mouth from the side opposite the wall, so the upper wall (an
        # arc centred on top) needs stations low down: raised to just above the plate, they still
        # look into the mouth, instead of leaving that wall unseen.
        outer_stations = [v if v.position[1] > plate_y else _raised_above(v, plate_y) for v in outer_stations]

    device_to_inner = np.linalg.inv(inner_to_device)
    _progress(f"ray casting inner part ({len(inner_stations)} stations)")
    inner_scan = scan_part(_concatenate([inner_device] + ([fixture] if fixture else [])), inner_stations,
                           points_per_part, scanner=scanner, rng=inner_rng,
                           keep=_azimuth_window(device_to_inner, arc_deg, arc_centre_deg),
                           stray_fraction=outlier_fraction)
    _progress(f"ray casting outer part ({len(outer_stations)} stations)")
    outer_scan = scan_part(_concatenate([outer_device] + ([fixture] if fixture else [])), outer_stations,
                           points_per_part, scanner=scanner, rng=outer_rng,
                           keep=_azimuth_window(np.eye(4), arc_deg, arc_centre_deg),
                           stray_fraction=outlier_fraction)

    to_scanner = placement.device_to_scanner
    rotation, translation = to_scanner[:3, :3], to_scanner[:3, 3]
    scale = 1.0 / UNIT_MM[units]

    def to_file(points_mm: np.ndarray) -> np.ndarray:
        return _frozen((points_mm @ rotation.T + translation) * scale)

    # Truth, from the placement transforms (device frame, then scanner frame).
    z_axis = np.array([0.0, 0.0, 1.0])
    inner_direction_device = inner_to_device[:3, :3] @ z_axis
    leading_centre = inner_to_device[:3, 3]
    # Where the inner axis crosses the mating plane z = 0.

    def inner_axis_at(z_mm: float) -> np.ndarray:
        """Where the inner axis crosses the plane ``z = z_mm`` (device frame), mm."""
        return leading_centre + ((z_mm - leading_centre[2]) / inner_direction_device[2]) * inner_direction_device

    inner_at_plane_device = inner_axis_at(0.0)
    d_a = float(np.hypot(inner_at_plane_device[0], inner_at_plane_device[1]))
    # A fit finds the bore's front edge where the mouth chamfer ends, chamfer_mm deeper than
    # the mouth face; d_a there differs by chamfer_mm * tan(theta) (sub-micrometre here).
    at_bore_edge = inner_axis_at(g.chamfer_mm)
    # atan2 of (sin, cos) keeps full precision for the tiny tilts of interest (arccos does not).
    theta = float(np.degrees(np.arctan2(np.linalg.norm(np.cross(inner_direction_device, z_axis)),
                                        inner_direction_device @ z_axis)))
    outer_direction = rotation @ z_axis
    frame = assembly_frame(outer_direction)
    offset_scanner = rotation @ inner_at_plane_device
    offset = frame[:2] @ offset_scanner
    mating_plane_point = translation.copy()

    def part_truth(scan: Scan, point_mm, direction, radius, step2_radius, station) -> dict:
        labels, counts = np.unique(scan.labels, return_counts=True)
        return {
            "axis_point_mm": point_mm, "axis_direction": direction,
            "radius_mm": radius, "step2_radius_mm": step2_radius, "points": int(len(scan.points)),
            "label_counts": {str(k): int(v) for k, v in zip(labels, counts)},
            "viewpoint_mm": rotation @ station.position + translation,
        }

    truth = {
        "schema": TRUTH_SCHEMA,
        "units": units,
        "d_a_mm": d_a, "theta_deg": theta, "lever_mm": lever_mm,
        "d_b_mm": d_a + lever_mm * math.sin(math.radians(theta)),
        "offset_mm": offset, "direction_deg": float(np.degrees(np.arctan2(offset[1], offset[0]))) % 360.0,
        "mating_plane_point_mm": mating_plane_point, "frame": frame,
        "bore_front_edge_point_mm": rotation @ np.array([0.0, 0.0, g.chamfer_mm]) + translation,
        "d_a_at_bore_front_edge_mm": float(np.hypot(at_bore_edge[0], at_bore_edge[1])),
        "inner": part_truth(inner_scan, rotation @ inner_at_plane_device + translation,
                            rotation @ inner_direction_device, g.inner_radius_mm, g.inner_step2_radius_mm,
                            inner_stations[0]),
        "outer": part_truth(outer_scan, mating_plane_point, outer_direction, g.outer_radius_mm,
                            g.outer_step2_radius_mm, outer_stations[0]),
        "device_to_scanner": to_scanner, "inner_to_device": inner_to_device,
        "parameters": {
            "d_a_mm": d_a_mm, "theta_deg": theta_deg, "offset_direction_deg": offset_direction_deg,
            "tilt_direction_deg": tilt_direction_deg, "gap_mm": gap_mm, "noise_mm": scanner.noise_mm,
            "arc_deg": arc_deg, "arc_centre_deg": arc_centre_deg, "outlier_fraction": outlier_fraction,
            "fixture_plane": bool(fixture_plane), "scanner_pose": scanner_pose,
            "points_per_part": int(points_per_part), "mixed_pixel_probability": mixed_pixel_probability,
            "seed": int(seed),
        },
        "geometry": asdict(g),
    }
    truth = json.loads(json.dumps(truth, default=_listify))  # plain, JSON-safe Python values

    return SyntheticPair(
        inner_points=to_file(inner_scan.points), inner_normals=_frozen(inner_scan.normals @ rotation.T),
        inner_labels=_frozen(inner_scan.labels),
        outer_points=to_file(outer_scan.points), outer_normals=_frozen(outer_scan.normals @ rotation.T),
        outer_labels=_frozen(outer_scan.labels),
        inner_viewpoint=to_file(inner_stations[0].position), outer_viewpoint=to_file(outer_stations[0].position),
        inner_mesh=inner_device.transformed(to_scanner), outer_mesh=outer_device.transformed(to_scanner),
        fixture=fixture.transformed(to_scanner) if fixture is not None else None,
        truth=truth,
    )


# --------------------------------------------------------------------------- files


@dataclass(frozen=True)
class PairPaths:
    """Files written by :func:`write_pair`."""

    inner: Path
    outer: Path
    truth: Path


def truth_json(truth: dict) -> str:
    """The truth document as text: sorted keys, no NaN, trailing newline."""
    return json.dumps(truth, sort_keys=True, allow_nan=False, indent=2) + "\n"


def write_pair(pair: SyntheticPair, folder: str | Path) -> PairPaths:
    """Write ``inner.ply``, ``outer.ply`` (binary, points + normals) and ``truth.json``.

    Each PLY carries ``comment viewpoint X Y Z`` (first station, file units,
    scanner frame) and ``comment units mm|m|in``.  Every file is written atomically.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    units = pair.truth["units"]
    paths = PairPaths(folder / "inner.ply", folder / "outer.ply", folder / "truth.json")
    for path, points, normals, viewpoint in (
            (paths.inner, pair.inner_points, pair.inner_normals, pair.inner_viewpoint),
            (paths.outer, pair.outer_points, pair.outer_normals, pair.outer_viewpoint)):
        write_ply(path, points, normals, viewpoint=viewpoint,
                  comments=(f"units {units}", "oring synthetic scan, see truth.json"))
    atomic_write_text(paths.truth, truth_json(pair.truth))
    return paths


#: The shipped sample sets: folder name → make_scans arguments.
SAMPLE_SETS = {
    # Table 1, row 2 of the paper: a typical measured pose, well inside the capture range.
    "nominal": dict(d_a_mm=0.09, theta_deg=0.05),
    # Offset beyond the 0.2 mm capture range: `oring plan` must refuse it (exit 4).
    "out_of_range": dict(d_a_mm=0.25, theta_deg=0.08, offset_direction_deg=135.0),
    # A 150° scan: the fit must cope with a partial arc.
    "partial_arc": dict(d_a_mm=0.055, theta_deg=0.07, offset_direction_deg=-60.0, arc_deg=150.0),
}


def write_sample_set(folder: str | Path, seed: int = 0, *, points_per_part: int = 20_000) -> dict[str, PairPaths]:
    """Write ``folder/{nominal,out_of_range,partial_arc}/`` with their ``truth.json``.

    The PLYs are float64 with normals (48 bytes a point), so 20k points per
    part keeps each folder, both clouds and the truth, under 2 MB.  Set ``k``
    uses seed ``seed + k``.  Progress goes to stderr.
    """
    written = {}
    for index, (name, arguments) in enumerate(SAMPLE_SETS.items()):
        _progress(f"sample set {name}")
        pair = make_scans(points_per_part=points_per_part, seed=seed + index, **arguments)
        written[name] = write_pair(pair, Path(folder) / name)
    return written
