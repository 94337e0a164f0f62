"""A scanning station with a laser triangulation scanner's view-dependent bias (issue 22, item 2's test bed).

It shares no code with ``metrology``. The parts are drawn by the independent generator
(:mod:`independent_scans`: analytic surfaces, area-uniform, Gaussian noise along the normal, optional form),
then put on a station's fixture: the outer part's front face at ``z = 0`` with its axis along ``z`` (the
fixture frame, which is the scanner frame of the files), each part turned about its own axis so that its
visible arc faces the station's sensor — as a fixture holds every part the same way. The sensor sits at
``view_azimuth_deg``: outside the spigot, and in front of the bore's mouth on the same side, looking across
the axis at the bore's far wall.

The scanner's errors, each point moved along its beam (from the sensor to the point), away from the sensor:

* **grazing incidence**: ``head_on_bias_mm + (grazing_bias_mm − head_on_bias_mm)·sin²φ``, φ the angle
  between the beam and the surface normal (a few µm head-on, tens of µm at grazing, as triangulation's
  speckle and spot-elongation errors run). A band point turned away from the sensor cannot be seen from it:
  another view saw it, head-on (the arcs beyond what one sensor sees are merged views);
* **scale**: each part's radius biased by ``radius_bias_mm`` (inner, outer).

The parts may be off the temperature the profile states by ``temperature_offset_k``: each then expands by
``α·ΔT`` about its own axis (the truth stays the radii at 20 °C, the temperature the profile states).

Within a scanner whose ISO 10360-8 probing form MPE is at least ``grazing_bias_mm`` and size MPE twice the
radius bias plus what the grazing term adds to it. The files carry x, y, z and ``comment viewpoint`` (the
sensor, as E57 scans carry their sensor origin). Same spec and seed → same bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from independent_form import Form
from independent_scans import ScanSpec, make_pair

INNER_RADIUS_MM, OUTER_RADIUS_MM = 39.8, 40.0
#: Surfaces whose normal is along the axis (faces); every other surface's is taken as radial.
AXIAL_SURFACES = ("front_face", "leading_face", "shoulder", "flange_face", "bottom", "bore_shoulder")


@dataclass(frozen=True)
class StationSpec:
    """One station and one scan pair on it (mm, degrees)."""

    arc_deg: float = 200.0
    points_per_part: int = 20_000
    noise_mm: float = 0.02
    view_azimuth_deg: float = 30.0
    inner_sensor_mm: tuple = (150.0, -40.0)  # (distance from the axis, z)
    outer_sensor_mm: tuple = (25.0, -120.0)
    head_on_bias_mm: float = 0.003
    grazing_bias_mm: float = 0.025
    radius_bias_mm: tuple = (-0.004, 0.004)  # inner, outer
    temperature_offset_k: float = 0.0  # the parts' temperature less the one the profile states
    expansion_per_k: tuple = (11.5e-6, 23.1e-6)  # the parts' materials: steel, an aluminium alloy
    d_a_mm: float = 0.0
    theta_deg: float = 0.0
    inner_form: Form = field(default_factory=Form)
    outer_form: Form = field(default_factory=Form)

    @property
    def turntable(self) -> bool:
        """Beyond 300° one sensor cannot see the arc: the part turns under it (each point seen from the
        sensor turned to the point's own azimuth), and the files carry no single viewpoint."""
        return self.arc_deg > 300.0

    def without_bias(self) -> "StationSpec":
        """The same scans from an ideal scanner."""
        return StationSpec(
            **{**self.__dict__, "head_on_bias_mm": 0.0, "grazing_bias_mm": 0.0, "radius_bias_mm": (0.0, 0.0)}
        )


@dataclass(frozen=True)
class StationTruth:
    """The true pose in the fixture's assembly frame (the identity: the outer axis is z, x is scanner X)."""

    offset_mm: tuple
    tilt: tuple
    d_a_mm: float
    theta_deg: float
    d_b_mm: float
    inner_radius_mm: float = INNER_RADIUS_MM
    outer_radius_mm: float = OUTER_RADIUS_MM


def _rz(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _to_local(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    return (points - transform[:3, 3]) @ transform[:3, :3]


def _view_centre_rad(local: np.ndarray, labels: np.ndarray, band: str) -> float:
    angles = np.arctan2(local[labels == band, 1], local[labels == band, 0])
    return math.atan2(float(np.sin(angles).mean()), float(np.cos(angles).mean()))


def _beam_biased(points, labels, sensor, spec: StationSpec, radius_bias_mm: float, part: str) -> np.ndarray:
    """``points`` (fixture frame) moved along their beams by the grazing term and radially by the scale."""
    radial = points.copy()
    radial[:, 2] = 0.0
    radial /= np.maximum(np.linalg.norm(radial, axis=1), 1e-12)[:, None]
    faces = np.isin(labels, AXIAL_SURFACES)
    # The side each band faces: a spigot and the housing's outside outward, a bore inward.
    outward = (labels == "housing_wall") if part == "outer" else np.ones(len(points), bool)
    normal = np.where(outward[:, None], radial, -radial)
    normal[faces] = [0.0, 0.0, 1.0]
    if spec.turntable:  # the sensor turned to each point's azimuth
        turn = np.arctan2(points[:, 1], points[:, 0]) - math.atan2(sensor[1], sensor[0])
        c, s = np.cos(turn), np.sin(turn)
        sensor = np.stack(
            [c * sensor[0] - s * sensor[1], s * sensor[0] + c * sensor[1], np.full_like(c, sensor[2])], 1
        )
    beam = points - np.asarray(sensor)
    beam /= np.linalg.norm(beam, axis=1)[:, None]
    # A band point turned away from the sensor cannot be seen from it: another view saw it, head-on.
    away = ~faces & (np.einsum("ij,ij->i", beam, normal) > 0.0)
    beam[away] = -normal[away]
    cos_incidence = np.abs(np.einsum("ij,ij->i", beam, normal))
    bias = spec.head_on_bias_mm + (spec.grazing_bias_mm - spec.head_on_bias_mm) * (1.0 - cos_incidence**2)
    moved = points + bias[:, None] * beam
    moved[~faces] += radius_bias_mm * radial[~faces]
    return moved


def station_pair(spec: StationSpec, seed: int):
    """Both parts' points on the fixture (n, 3) mm, each sensor (3,), and the truth."""
    pair = make_pair(
        ScanSpec(
            points_per_part=spec.points_per_part,
            noise_mm=spec.noise_mm,
            arc_deg=spec.arc_deg,
            distance_mm=1000.0,
            d_a_mm=spec.d_a_mm,
            theta_deg=spec.theta_deg,
            inner_form=spec.inner_form,
            outer_form=spec.outer_form,
        ),
        seed,
    )
    azimuth = math.radians(spec.view_azimuth_deg)
    outer_local = _to_local(pair.outer_to_world, pair.outer_points_mm)
    outer_local[:, :2] *= 1.0 + spec.expansion_per_k[1] * spec.temperature_offset_k
    # The bore's far wall (azimuth + 180°) faces the sensor; the fixture frame is the outer part so turned.
    turn_outer = _rz(azimuth + math.pi - _view_centre_rad(outer_local, pair.outer_labels, "bore1"))
    inner_local = _to_local(pair.inner_to_world, pair.inner_points_mm)
    inner_local[:, :2] *= 1.0 + spec.expansion_per_k[0] * spec.temperature_offset_k
    inner_to_outer = np.linalg.inv(pair.outer_to_world) @ pair.inner_to_world
    # The spigot turned about its own axis (exact: a surface of revolution) so that its view centre, once on
    # the fixture, faces the sensor; the map to the fixture turns it about z by about atan2(M10, M00).
    to_fixture = turn_outer @ inner_to_outer[:3, :3]
    centre = _view_centre_rad(inner_local, pair.inner_labels, "spigot1")
    own_turn = _rz(azimuth - centre - math.atan2(to_fixture[1, 0], to_fixture[0, 0]))
    inner_fixture = inner_local @ (to_fixture @ own_turn).T + turn_outer @ inner_to_outer[:3, 3]
    outer_fixture = outer_local @ turn_outer.T
    sensors = (
        np.array(
            [
                spec.inner_sensor_mm[0] * math.cos(azimuth),
                spec.inner_sensor_mm[0] * math.sin(azimuth),
                spec.inner_sensor_mm[1],
            ]
        ),
        np.array(
            [
                spec.outer_sensor_mm[0] * math.cos(azimuth),
                spec.outer_sensor_mm[0] * math.sin(azimuth),
                spec.outer_sensor_mm[1],
            ]
        ),
    )
    inner_fixture = _beam_biased(
        inner_fixture, pair.inner_labels, sensors[0], spec, spec.radius_bias_mm[0], "inner"
    )
    outer_fixture = _beam_biased(
        outer_fixture, pair.outer_labels, sensors[1], spec, spec.radius_bias_mm[1], "outer"
    )
    point = turn_outer @ inner_to_outer[:3, 3]
    direction = turn_outer @ inner_to_outer[:3, 2]
    offset = (point - point[2] / direction[2] * direction)[:2]
    tilt = direction[:2]
    theta = math.degrees(math.asin(min(float(np.linalg.norm(tilt)), 1.0)))
    d_a = float(np.linalg.norm(offset))
    truth = StationTruth(tuple(offset), tuple(tilt), d_a, theta, d_a + 40.0 * math.sin(math.radians(theta)))
    return inner_fixture, outer_fixture, sensors, truth


def write_ply(path: Path, points: np.ndarray, sensor: np.ndarray | None) -> Path:
    """Binary little-endian PLY (x, y, z float64) with ``comment viewpoint`` (the sensor, when one), mm."""
    viewpoint = (
        "" if sensor is None else f"comment viewpoint {sensor[0]:.6f} {sensor[1]:.6f} {sensor[2]:.6f}\n"
    )
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment units mm\n"
        f"{viewpoint}"
        f"element vertex {len(points)}\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
    )
    path.write_bytes(header.encode("ascii") + np.ascontiguousarray(points, "<f8").tobytes())
    return path


def write_station_pair(spec: StationSpec, seed: int, folder, stem: str):
    """Write ``<stem>_inner.ply`` and ``<stem>_outer.ply``; return both paths and the truth."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    inner, outer, sensors, truth = station_pair(spec, seed)
    return (
        write_ply(folder / f"{stem}_inner.ply", inner, None if spec.turntable else sensors[0]),
        write_ply(folder / f"{stem}_outer.ply", outer, None if spec.turntable else sensors[1]),
        truth,
    )


#: The work pieces' poses on the station: offsets and tilts of the paper's Table 1 range, fixed per seed.
WORK_D_A_MM, WORK_THETA_DEG = (0.02, 0.14), (0.0, 0.09)
#: The parts' temperature scatters about the stated one by this (K, 1σ): the profile's shipped uncertainty.
TEMPERATURE_SCATTER_K = 1.0
MASTER_SEEDS = 1000  # master scans use seeds from here, work pieces from 0: never the same points


@dataclass(frozen=True)
class Trial:
    """One work piece measured both ways: errors and σ (mm, degrees) of d_a, θ, d_b and the radii."""

    calibrated: bool
    errors: dict
    sigmas: dict
    warnings: tuple


def work_spec(arc_deg: float, seed: int, **overrides) -> StationSpec:
    """A work piece on the station: its pose drawn from the seed (Table 1's ranges)."""
    rng = np.random.default_rng(10_000 + seed)
    return StationSpec(
        arc_deg=arc_deg,
        d_a_mm=float(rng.uniform(*WORK_D_A_MM)),
        theta_deg=float(rng.uniform(*WORK_THETA_DEG)),
        temperature_offset_k=float(rng.normal(0.0, TEMPERATURE_SCATTER_K)),
        **overrides,
    )


def master_spec(arc_deg: float, k: int, **overrides) -> StationSpec:
    """The master pair's k-th scan: coaxial, at a temperature that scatters like the work pieces'."""
    rng = np.random.default_rng(20_000 + k)
    return StationSpec(
        arc_deg=arc_deg, temperature_offset_k=float(rng.normal(0.0, TEMPERATURE_SCATTER_K)), **overrides
    )


def trials(
    folder,
    arc_deg: float,
    masters: int,
    work_seeds,
    profile,
    certificate,
    measure,
    calibrate,
    points=20_000,
    **scanner,
):
    """Calibrate on ``masters`` master scans at ``arc_deg``, then measure each work piece uncalibrated and
    calibrated (``points`` a part). ``measure(inner, outer, profile=, station=)`` and
    ``calibrate(pairs, certificate, profile=, date=)`` are metrology's front doors (passed in: this
    generator imports nothing of metrology). ``scanner``: :class:`StationSpec` fields of the station's
    scanner (its biases), the masters' and the work pieces' alike."""
    folder = Path(folder)
    pairs = [
        write_station_pair(
            master_spec(arc_deg, k, points_per_part=points, **scanner), MASTER_SEEDS + k, folder, f"master{k}"
        )[:2]
        for k in range(masters)
    ]
    station = calibrate(pairs, certificate, profile=profile, date="2026-01-01")
    out = []
    for seed in work_seeds:
        inner, outer, truth = write_station_pair(
            work_spec(arc_deg, seed, points_per_part=points, **scanner), seed, folder, f"work{seed}"
        )
        for calibration in (None, station.calibration):
            m = measure(str(inner), str(outer), profile=profile, station=calibration)
            p = m.pose
            errors = {
                "d_a_mm": p.d_a_mm - truth.d_a_mm,
                "theta_deg": p.theta_deg - truth.theta_deg,
                "d_b_mm": p.d_b_mm - truth.d_b_mm,
                "inner_radius_mm": m.inner_fit.cylinder.radius - truth.inner_radius_mm,
                "outer_radius_mm": m.outer_fit.cylinder.radius - truth.outer_radius_mm,
            }
            sigmas = {
                "d_a_mm": p.sigma_d_a_mm,
                "theta_deg": p.sigma_theta_deg,
                "d_b_mm": p.sigma_d_b_mm,
                "inner_radius_mm": m.inner_fit.sigma_radius_mm,
                "outer_radius_mm": m.outer_fit.sigma_radius_mm,
            }
            out.append(Trial(calibration is not None, errors, sigmas, tuple(p.warnings)))
    return station, out
