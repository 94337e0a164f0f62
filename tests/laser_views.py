"""A station's views of a spigot/bore pair, written from the geometry with numpy alone (issue 23, item 5).

It shares no code with ``metrology`` nor with the other generators of the tests. Each part is a surface of
revolution given as a profile of segments in its own frame (``z`` the axis, from the inner part toward the
outer one):

* inner part: leading face at ``z = 0``, a 34.8 mm spigot, a shoulder, a 39.8 mm spigot, a flange; each
  spigot carries an O-ring (a torus standing 0.3 mm proud);
* outer part: a front face at ``z = 0`` (the mating plane), a 40.0 mm bore, a shoulder, a 35.0 mm bore, the
  bottom, and the housing's outside wall.

A sensor sees the points whose surface faces it within :data:`MAX_INCIDENCE_DEG`; a laser samples by angle,
so the density falls as ``cos(incidence)``. Its noise is along the beam (``ray``) or along the surface normal
(``normal``); strays fill each file's bounding box. A file carries x, y, z and ``comment viewpoint X Y Z``
(no normals: the reader estimates them).

* :func:`views`: each part cut by azimuth into windows of ``arc_deg`` about each centre, as a station scans
  it from opposite sides, each window with its own sensor (facing a spigot's window; in front of a bore's
  mouth across the axis from the wall it sees);
* :func:`scene`: both parts in one cloud from one sensor position in front of the bore's mouth.

Truth (SPEC §2): ``d_a`` where the inner axis crosses the outer part's front-face plane, ``θ`` between the
axes, ``d_b = d_a + 40·sin θ``. Same arguments → the same bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAX_INCIDENCE_DEG = 80.0
SENSOR_RANGE_MM = 260.0
LEVER_MM = 40.0
PROUD_MM, CORD_MM = 0.3, 1.2  # an O-ring's height above its spigot, its cord radius
#: (name, r0, z0, r1, z1): a segment of the (r, z) profile, run so that its normal out of the material is
#: (−Δz, Δr) / length: outward on a spigot, toward the axis in a bore, toward −z on the front face.
INNER_PROFILE = (
    ("leading_face", 0.0, 0.0, 34.3, 0.0),
    ("chamfer", 34.3, 0.0, 34.8, -0.5),
    ("spigot2", 34.8, -0.5, 34.8, -23.5),
    ("shoulder", 34.8, -23.5, 39.3, -23.5),
    ("chamfer", 39.3, -23.5, 39.8, -24.0),
    ("spigot1", 39.8, -24.0, 39.8, -52.0),
    ("flange_face", 39.8, -52.0, 56.0, -52.0),
)
OUTER_PROFILE = (
    ("front_face", 56.0, 0.0, 40.5, 0.0),
    ("chamfer", 40.5, 0.0, 40.0, 0.5),
    ("bore1", 40.0, 0.5, 40.0, 28.0),
    ("shoulder", 40.0, 28.0, 35.0, 28.0),
    ("bore2", 35.0, 28.0, 35.0, 52.0),
    ("bottom", 35.0, 52.0, 0.0, 52.0),
    ("housing", 56.0, 58.0, 56.0, 0.0),
)
ORINGS = {"inner": ((34.8, -12.0), (39.8, -38.0)), "outer": ()}


@dataclass(frozen=True)
class Pair:
    """Both parts' noise-free surface samples (part frames), their placements and the truth."""

    local: dict  # role -> (points (n, 3), normals (n, 3)), part frame, mm
    to_world: dict  # role -> (4, 4) rigid transform
    d_a_mm: float
    theta_deg: float

    @property
    def d_b_mm(self) -> float:
        return self.d_a_mm + LEVER_MM * math.sin(math.radians(self.theta_deg))


@dataclass(frozen=True)
class Scan:
    """One file's content: points (mm, world), its sensor, the inner part's mask (a scene's), and the RMS of
    its noise along the surface normal (the beam's noise times the RMS cosine of incidence), mm."""

    points_mm: np.ndarray
    viewpoint_mm: np.ndarray
    inner_mask: np.ndarray
    normal_noise_mm: float = float("nan")


def _segment_points(rng, segment, density_per_mm2):
    """Area-uniform points and unit normals of one profile segment, all the way round (part frame)."""
    _, r0, z0, r1, z1 = segment
    length = math.hypot(r1 - r0, z1 - z0)
    area = math.pi * (r0 + r1) * length
    n = rng.poisson(density_per_mm2 * area)
    u = rng.random(n)
    if abs(r1 - r0) < 1e-12:
        t = u
    else:  # density ∝ r along the segment
        t = (np.sqrt(r0**2 + u * (r1**2 - r0**2)) - r0) / (r1 - r0)
    r, z = r0 + t * (r1 - r0), z0 + t * (z1 - z0)
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    nr, nz = -(z1 - z0) / length, (r1 - r0) / length
    points = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    normals = np.column_stack([nr * np.cos(phi), nr * np.sin(phi), np.full(n, nz)])
    return points, normals


def _oring_points(rng, spigot_r, z_mm, density_per_mm2):
    """The cap of a torus standing ``PROUD_MM`` above a spigot of radius ``spigot_r`` (outward normals)."""
    centre_r = spigot_r + PROUD_MM - CORD_MM
    half = math.acos((spigot_r - centre_r) / CORD_MM)
    area = 2.0 * math.pi * CORD_MM * 2.0 * half * (centre_r + CORD_MM)  # an upper bound: then rejection
    n = rng.poisson(density_per_mm2 * area)
    psi, phi = rng.uniform(-half, half, n), rng.uniform(0.0, 2.0 * math.pi, n)
    keep = rng.random(n) * (centre_r + CORD_MM) < centre_r + CORD_MM * np.cos(psi)
    psi, phi = psi[keep], phi[keep]
    r, z = centre_r + CORD_MM * np.cos(psi), z_mm + CORD_MM * np.sin(psi)
    points = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    normals = np.column_stack([np.cos(psi) * np.cos(phi), np.cos(psi) * np.sin(phi), np.sin(psi)])
    return points, normals


def _part(rng, role, density_per_mm2):
    profile = INNER_PROFILE if role == "inner" else OUTER_PROFILE
    pieces = [_segment_points(rng, segment, density_per_mm2) for segment in profile]
    pieces += [_oring_points(rng, r, z, density_per_mm2) for r, z in ORINGS[role]]
    points = np.concatenate([p for p, _ in pieces])
    normals = np.concatenate([n for _, n in pieces])
    if role == "inner":  # the O-rings stand over their grooves: the spigot under them is hidden
        for r, z in ORINGS[role]:
            half_width = CORD_MM * math.sqrt(1.0 - ((CORD_MM - PROUD_MM) / CORD_MM) ** 2)
            on_spigot = np.abs(np.hypot(points[:, 0], points[:, 1]) - r) < 1e-9
            under = on_spigot & (np.abs(points[:, 2] - z) < half_width)
            points, normals = points[~under], normals[~under]
    return points, normals


def _rotation(rng) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _rigid(rotation, translation) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, translation
    return transform


def make_pair(seed: int, *, density_per_mm2: float = 4.0, d_a_mm=None, theta_deg=None) -> Pair:
    """Both parts, placed: the inner part 3 mm in front of the mouth, offset ``d_a``, tilted ``θ``."""
    rng = np.random.default_rng(seed)
    d_a = rng.uniform(0.0, 0.15) if d_a_mm is None else d_a_mm
    theta = rng.uniform(0.0, 0.1) if theta_deg is None else theta_deg
    local = {role: _part(rng, role, density_per_mm2) for role in ("inner", "outer")}
    # Inner frame in the outer's: axis tilted by θ toward azimuth ψ, crossing z = 0 at d_a toward β, its
    # leading face 3 mm before the mouth (along its own axis).
    psi, beta, roll = rng.uniform(0.0, 2.0 * math.pi, 3)
    t = math.radians(theta)
    axis = np.array([math.sin(t) * math.cos(psi), math.sin(t) * math.sin(psi), math.cos(t)])
    x = np.cross([0.0, 1.0, 0.0], axis)
    x /= np.linalg.norm(x)
    y = np.cross(axis, x)
    tilt = np.column_stack([x, y, axis])
    spin = np.array([[math.cos(roll), -math.sin(roll), 0], [math.sin(roll), math.cos(roll), 0], [0, 0, 1]])
    crossing = d_a * np.array([math.cos(beta), math.sin(beta), 0.0])
    inner_in_outer = _rigid(tilt @ spin, crossing - 3.0 / math.cos(t) * axis)
    outer_to_world = _rigid(_rotation(rng), rng.uniform(-400.0, 400.0, 3))
    to_world = {"outer": outer_to_world, "inner": outer_to_world @ inner_in_outer}
    return Pair(local, to_world, float(d_a), float(theta))


def _seen(rng, pair, role, sensor_world, azimuth_window, noise_mm, noise_along, sampling="laser"):
    """The points of ``role`` a sensor sees (world frame), with noise, and the noise's RMS along the normal
    (mm); thinned as ``cos(incidence)`` where ``sampling`` is "laser" (rays evenly spread), kept
    area-uniform where it is "area"."""
    points, normals = pair.local[role]
    transform = pair.to_world[role]
    keep = np.ones(len(points), dtype=bool)
    if azimuth_window is not None:
        centre_deg, half_deg = azimuth_window
        azimuth = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
        keep = np.abs((azimuth - centre_deg + 180.0) % 360.0 - 180.0) <= half_deg
    world = points[keep] @ transform[:3, :3].T + transform[:3, 3]
    normal = normals[keep] @ transform[:3, :3].T
    beam = world - sensor_world
    beam /= np.linalg.norm(beam, axis=1, keepdims=True)
    cosine = -np.einsum("ij,ij->i", normal, beam)
    seen = cosine > math.cos(math.radians(MAX_INCIDENCE_DEG))
    if sampling == "laser":
        seen &= rng.random(len(world)) < cosine
    world, normal, beam = world[seen], normal[seen], beam[seen]
    along = beam if noise_along == "ray" else normal
    normal_rms = noise_mm * math.sqrt(np.mean(cosine[seen] ** 2)) if noise_along == "ray" else noise_mm
    return world + rng.normal(0.0, noise_mm, (len(world), 1)) * along, normal_rms


def _with_strays(rng, points, share):
    low, high = points.min(axis=0) - 5.0, points.max(axis=0) + 5.0
    strays = low + (high - low) * rng.random((int(share * len(points)), 3))
    return np.concatenate([points, strays])


def _to_world(pair, role, point_local):
    transform = pair.to_world[role]
    return transform[:3, :3] @ np.asarray(point_local, float) + transform[:3, 3]


def views(
    pair,
    role,
    *,
    seed,
    centres_deg=(0.0, 180.0),
    arc_deg=150.0,
    noise_mm=0.02,
    noise_along="ray",
    strays=0.02,
    range_mm=SENSOR_RANGE_MM,
    axial_mm=-26.0,
    sampling="laser",
) -> list[Scan]:
    """``role`` cut into windows of ``arc_deg`` about each centre azimuth (its frame), each from its sensor.

    A spigot's sensor is ``range_mm`` off its axis at ``axial_mm`` along it (part frame); a bore's is
    ``range_mm`` in front of its mouth, 25 mm off the axis.
    """
    rng = np.random.default_rng([seed, 1 if role == "inner" else 2])
    out = []
    for centre in centres_deg:
        sensor = _to_world(pair, role, _sensor_local(role, centre, range_mm, axial_mm))
        points, rms = _seen(rng, pair, role, sensor, (centre, arc_deg / 2.0), noise_mm, noise_along, sampling)
        points = _with_strays(rng, points, strays)
        mask = np.full(len(points), role == "inner")
        out.append(Scan(points[rng.permutation(len(points))], sensor, mask, rms))
    return out


def _sensor_local(role, centre_deg, range_mm=SENSOR_RANGE_MM, axial_mm=-26.0) -> np.ndarray:
    """Part-frame sensor of a window centred at ``centre_deg``: facing a spigot's window, level with its
    spigots; in front of a bore's mouth, across the axis from the wall it sees."""
    angle = math.radians(centre_deg)
    if role == "inner":
        return np.array([range_mm * math.cos(angle), range_mm * math.sin(angle), axial_mm])
    return np.array([-25.0 * math.cos(angle), -25.0 * math.sin(angle), -range_mm])


def full_band(pair, role, *, seed, sensors=4, noise_mm=0.02, noise_along="ray", strays=0.02) -> Scan:
    """``role`` all the way round: ``sensors`` windows of 360°/sensors, each from its own sensor, merged
    into one cloud (as station software exports a registered band); its viewpoint is the first sensor's,
    which a file of the band should not declare."""
    windows = [360.0 * k / sensors for k in range(sensors)]
    scans = views(
        pair,
        role,
        seed=seed,
        centres_deg=windows,
        arc_deg=360.0 / sensors,
        noise_mm=noise_mm,
        noise_along=noise_along,
        strays=strays,
    )
    points = np.concatenate([scan.points_mm for scan in scans])
    return Scan(points, scans[0].viewpoint_mm, np.full(len(points), role == "inner"))


def cut(pair, role, band: Scan, *, centres_deg=(0.0, 180.0), arc_deg=150.0) -> list[Scan]:
    """A band cut by azimuth (part frame) into windows of ``arc_deg``, each with the sensor of
    :func:`views` for that window: one 360° scan cut into views, as an acceptance test cuts one."""
    inverse = np.linalg.inv(pair.to_world[role])
    local = band.points_mm @ inverse[:3, :3].T + inverse[:3, 3]
    azimuth = np.degrees(np.arctan2(local[:, 1], local[:, 0]))
    out = []
    for centre in centres_deg:
        keep = np.abs((azimuth - centre + 180.0) % 360.0 - 180.0) <= arc_deg / 2.0
        sensor = _to_world(pair, role, _sensor_local(role, centre))
        out.append(Scan(band.points_mm[keep], sensor, band.inner_mask[keep]))
    return out


def scene(
    pair, *, seed, azimuth_deg=40.0, noise_mm=0.02, noise_along="ray", strays=0.01, sampling="laser"
) -> Scan:
    """Both parts from one sensor in front of the mouth, off to one side (outer frame), in one cloud."""
    rng = np.random.default_rng([seed, 3])
    angle = math.radians(azimuth_deg)
    local = np.array([180.0 * math.cos(angle), 180.0 * math.sin(angle), -SENSOR_RANGE_MM])
    sensor = _to_world(pair, "outer", local)
    inner, _ = _seen(rng, pair, "inner", sensor, None, noise_mm, noise_along, sampling)
    outer, _ = _seen(rng, pair, "outer", sensor, None, noise_mm, noise_along, sampling)
    points = np.concatenate([inner, outer])
    mask = np.arange(len(points)) < len(inner)
    order = rng.permutation(len(points))
    points, mask = points[order], mask[order]
    strayed = _with_strays(rng, points, strays)
    return Scan(strayed, sensor, np.concatenate([mask, np.zeros(len(strayed) - len(points), bool)]))


def write(path: Path, scan: Scan, *, with_viewpoint: bool = True) -> Path:
    """A binary PLY of x, y, z (float64) with the sensor as ``comment viewpoint`` (unless told not to);
    ``scan`` any value with ``points_mm`` and ``viewpoint_mm``."""
    comment = "comment viewpoint " + " ".join(f"{v:.17g}" for v in scan.viewpoint_mm) + "\n"
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        + (comment if with_viewpoint else "")
        + f"element vertex {len(scan.points_mm)}\nproperty double x\nproperty double y\nproperty double z\n"
        "end_header\n"
    )
    path = Path(path)
    path.write_bytes(header.encode("ascii") + np.ascontiguousarray(scan.points_mm, "<f8").tobytes())
    return path
