"""The station's Type B terms of one part's cylinder: the scanner's specification and the part's temperature.

Where no station calibration is given (SPEC §3), the scanner's ISO 10360-8 specification bounds what it adds
to the points; ISO 15530-4 and the GUM (4.3.7) turn such a bound into a standard uncertainty:

* **size** — ``P_Size`` bounds the error of a sphere's diameter: the radius error lies within ``±P_Size/2``,
  taken as rectangular, ``u = P_Size / (2√3)``, on every step's radius at once (one scale of the sensor);
* **form** — ``P_Form`` bounds the range of the residuals the scanner itself adds. Which pattern it takes
  depends on the view: triangulation is biased along the beam, a few µm head-on and most at grazing
  incidence. A pattern ``f`` of radial deviations at the points moves the least-squares cylinder by
  ``B f`` with ``B = (JᵀJ)⁻¹ Jᵀ`` (J the cylinder's Jacobian at the points), so the cylinder's covariance
  gains ``Σ_k B f_k f_kᵀ Bᵀ · P_Form²/(3K)`` over the K low-order patterns below, each scaled to a range of 1
  and its amplitude rectangular within ``±P_Form``; the error is one of them, its shape not known (each
  with equal chance: ``Σ_k … · P_Form²/(3K)`` over the K patterns). On a full band seen all round the
  patterns average out (``B f`` ≈ 0 but for the radius); on a partial arc they become offsets and tilts.

  The patterns, each a bias along the beam projected on the surface normal: ``sin²φ`` (grazing incidence,
  symmetric about the view's middle), the signed side of the beam across the axis (a skewed laser line),
  and a linear trend along the axis (a depth-dependent scale), each less its mean over the points (a
  constant is a size error, ``P_Size``'s). The beam runs from the cloud's viewpoint
  (the sensor) to each point; without one, parallel to the view's middle (an orthographic view); on a band
  seen all round (which no one sensor sees: the viewpoint is then one of several), along each normal. A point
  turned away from the sensor was seen by another view (a merged scan): head-on, as far as is known. A band
  seen all round from every side thus gains a radius term only.
* **temperature** — lengths are reported at 20 °C (ISO 1): each radius is scaled by ``1 − α·(T − 20)``, and
  ``u²(r) = (r α u_T)² + (r (T − 20) u_α)²`` with ``u_α`` :data:`EXPANSION_RELATIVE_UNCERTAINTY` of α. The
  offset and tilt are differences of two axes measured together: expansion about the fixture changes them
  by α·ΔT of themselves (parts per million of 0.1 mm), which is not counted.

Every covariance here is in the fit's own parameters (shifts along ``fit.basis``, tilts toward it, then
each step's radius, the nominal one first: (4 + K) × (4 + K)), the order of ``CylinderFit.covariance_parts``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.form import (
    JOINT_HARMONICS,
    N_JOINT_COLUMNS,
    SurfaceCoordinates,
    axial_scale,
    field_design,
    joint_prior_variances,
)
from metrology.fitting.result import CylinderFit
from metrology.foundation.scanner import ScannerSpec
from metrology.reading.handed import SHARE_POINTS, PointShare, share_rows

#: Standard uncertainty of an expansion coefficient, as a share of it (a handbook value for an alloy).
EXPANSION_RELATIVE_UNCERTAINTY = 0.1
#: From this arc up a band is seen all round (several views): every point head-on, as far as is known.
FULL_BAND_ARC_DEG = 350.0
#: Lengths are reported at this temperature (ISO 1), °C.
REFERENCE_TEMPERATURE_C = 20.0
#: The patterns' sensitivities are ratios of sums over the surface: an evenly strided share suffices.
_PATTERN_POINTS = SHARE_POINTS
#: A pattern whose range over the points is below this share of its largest possible one is not there
#: (an axial trend on a band with no length).
_NEGLIGIBLE_RANGE = 1e-9
#: Below this length of the points' mean radial direction they lie all round: the largest gap places the arc.
_BULK_RESULTANT = 0.05
#: The scanner's low-order patterns (bias laws along the beam), in :func:`_patterns`' order.
PATTERNS = ("grazing", "side", "trend")


@dataclass(frozen=True)
class View:
    """How one part was seen, in the assembly frame (what a station calibration is valid for).

    Attributes
    ----------
    arc_deg : float, degrees
        The visible arc around the axis.
    arc_centre_deg : float, degrees in [0, 360)
        Azimuth of the arc's middle, from the assembly frame's x axis toward its y.
    sensor_mm : (3,) float or None, mm
        The sensor's position (the cloud's viewpoint) in the assembly frame; None when the cloud has none.
    """

    arc_deg: float
    arc_centre_deg: float
    sensor_mm: tuple | None

    def to_dict(self) -> dict:
        """JSON/TOML-ready: arc and centre at 0.1°, the sensor at 1 µm (or left out)."""
        out = {"arc_deg": round(self.arc_deg, 1), "arc_centre_deg": round(self.arc_centre_deg, 1)}
        if self.sensor_mm is not None:
            out["sensor_mm"] = [round(float(v), 3) for v in self.sensor_mm]
        return out


@dataclass(frozen=True)
class _Surface:
    """The fit's inliers as the patterns need them: radial unit vectors, axial positions, beams, steps."""

    radial: np.ndarray  # (m, 3) outward unit vectors from the axis
    axial: np.ndarray  # (m,) mm from the fit's axis point
    beam: np.ndarray  # (m, 3) unit vectors from the sensor toward each point
    step_of: np.ndarray  # (m,) index of each point's step
    basis: np.ndarray  # (2, 3)


def inlier_points(fit: CylinderFit, points) -> np.ndarray:
    """The fit's inliers, (m, 3) mm, from the cloud's ``points`` it was fitted to (strided to a share);
    the same rows of any per-point array (a cloud's per-point viewpoints). ``points`` may be the
    :class:`metrology.reading.handed.PointShare` a cloud kept of them (those rows: ValueError if not)."""
    rows = share_rows(np.flatnonzero(np.asarray(fit.inlier_mask, dtype=bool)), _PATTERN_POINTS)
    if isinstance(points, PointShare):  # a cloud whose points went once its fit had taken this share
        if not np.array_equal(points.rows, rows):
            raise ValueError("the cloud's points were let go, and the share kept is not this fit's inliers")
        return points.points
    # The strided rows gathered alone: a million-point cloud's inliers are not copied to keep a share.
    return np.asarray(points, dtype=np.float64).take(rows, axis=0)


def _surface(fit: CylinderFit, inliers: np.ndarray, viewpoint, role: str) -> _Surface:
    """Radial directions, axial positions, beams and steps of ``inliers`` about ``fit``'s axis
    (``viewpoint``: (3,), one per inlier (m, 3), or None)."""
    axis = np.asarray(fit.cylinder.direction, dtype=np.float64)
    basis = np.asarray(fit.basis, dtype=np.float64)
    relative = inliers - np.asarray(fit.cylinder.point, dtype=np.float64)
    axial = relative @ axis
    across = relative - np.outer(axial, axis)
    distance = np.linalg.norm(across, axis=1)
    radial = across / np.maximum(distance, 1e-12)[:, None]
    radii = np.array([step.radius_mm for step in fit.steps])
    step_of = np.argmin(np.abs(distance[:, None] - radii[None, :]), axis=1)
    per_point = viewpoint is not None and np.ndim(viewpoint) == 2
    if fit.arc_deg >= FULL_BAND_ARC_DEG and not per_point:  # seen all round, so by several sensors: head-on
        beam = -radial if role == "inner" else radial.copy()
    elif viewpoint is not None:
        beam = inliers - np.asarray(viewpoint, dtype=np.float64)
        beam /= np.maximum(np.linalg.norm(beam, axis=1), 1e-12)[:, None]
    else:
        beam = np.tile(_orthographic_beam(radial, basis, role), (inliers.shape[0], 1))
    # A surface faces its sensor: a spigot's outward normal, a bore's inward one, against the beam. A point
    # turned away from the sensor was seen by another view (a merged scan): head-on, as far as is known.
    inward = radial if role == "outer" else -radial
    away = np.einsum("ij,ij->i", beam, inward) < 0.0
    beam[away] = inward[away]
    return _Surface(radial, axial, beam, step_of, basis)


def _orthographic_beam(radial: np.ndarray, basis: np.ndarray, role: str) -> np.ndarray:
    """The beam of a view with no sensor position: toward the arc's middle, from outside a spigot and from
    across the axis into a bore (the side a bore's visible wall is seen from).

    The middle is where the points' bulk lies (their mean direction): a few inliers across the arc's gap
    (strays that happen to lie on the cylinder) move the largest gap, never the bulk — at 240° they turned
    a bore's beam by tens of degrees and the grazing pattern's move with it.
    """
    mean = radial.mean(axis=0) if radial.size else np.zeros(3)
    along = np.array([mean @ basis[0], mean @ basis[1]])
    if np.linalg.norm(along) > _BULK_RESULTANT:
        centre = math.atan2(along[1], along[0])
    else:  # points all round: no side is the view's
        centre = arc_centre_rad(np.arctan2(radial @ basis[1], radial @ basis[0]))
    middle = math.cos(centre) * basis[0] + math.sin(centre) * basis[1]
    return middle if role == "outer" else -middle


def arc_centre_rad(angles_rad) -> float:
    """The middle of the arc the angles cover: opposite the largest gap between neighbours (rad)."""
    ordered = np.sort(np.mod(np.asarray(angles_rad, dtype=np.float64), 2.0 * math.pi))
    if ordered.size == 0:
        return 0.0
    gaps = np.diff(np.concatenate([ordered, [ordered[0] + 2.0 * math.pi]]))
    widest = int(np.argmax(gaps))
    start = ordered[(widest + 1) % ordered.size]  # the arc runs from after the gap ...
    end = ordered[widest]  # ... round to before it
    span = (end - start) % (2.0 * math.pi)
    return float((start + 0.5 * span) % (2.0 * math.pi))


def _jacobian(surface: _Surface, n_steps: int) -> np.ndarray:
    """∂(residual)/∂(shift u, shift v, tilt u, tilt v, radius of each step), (m, 4 + n_steps)."""
    along = surface.radial @ surface.basis.T  # (m, 2): ê·u, ê·v
    jacobian = np.zeros((surface.axial.size, 4 + n_steps))
    jacobian[:, 0:2] = -along
    jacobian[:, 2:4] = -surface.axial[:, None] * along
    jacobian[np.arange(surface.axial.size), 4 + surface.step_of] = -1.0
    return jacobian


def _raw_patterns(surface: _Surface, inliers, reference=None) -> list[np.ndarray]:
    """The scanner's low-order radial patterns at the points, one per :data:`PATTERNS`, each less its mean
    (a constant is a size error, P_Size's) and not yet scaled (see the module's notes).

    ``reference``: (axis (3,), point (3,), beam (3,)) of a pair seen by one sensor, so that both parts'
    patterns are one law of it: the side of the beam is taken across that axis, and the trend along the
    axis is a displacement along the pair's mean ``beam`` growing from ``point`` (the sensor's sweep off
    straight, or its field of view's offset along the laser line: every point of a cross-section moved
    alike, whichever way it faces). None: the part alone — the side across its own axis, the trend a
    reading along each beam about the points' middle.
    """
    facing = np.einsum("ij,ij->i", surface.beam, surface.radial)  # cos of the incidence, signed
    axis = np.cross(surface.basis[0], surface.basis[1])
    if reference is None:
        side = np.cross(surface.beam, surface.radial) @ axis
        trend = (surface.axial - surface.axial.mean()) * facing
    else:
        axis, point, beam = (np.asarray(v, dtype=np.float64) for v in reference)
        side = np.cross(surface.beam, surface.radial) @ axis
        trend = ((inliers - point) @ axis) * (surface.radial @ beam)
    patterns = []
    for radial in ((1.0 - facing * facing) * facing, side * facing, trend):
        patterns.append(radial - radial.mean())
    return patterns


def _extents(patterns) -> np.ndarray:
    """Each pattern's range over the points (0 where it is not there: an axial trend on a band with no
    length, a grazing pattern on a band seen head-on all round)."""
    extents = np.array([float(np.ptp(p)) if p.size else 0.0 for p in patterns])
    return np.where(extents > _NEGLIGIBLE_RANGE, extents, 0.0)


def _moves(fit: CylinderFit, surface: _Surface, patterns, extents, scanner: ScannerSpec) -> np.ndarray:
    """Each pattern's move of ``fit``'s parameters, (len(PATTERNS), 4 + K), pattern k scaled to range 1 by
    ``extents[k]`` and to its standard uncertainty ``P_Form/√(3·len(PATTERNS))`` (zeros: singular).

    The move is the estimator's own: where the fit estimated its form's terms (harmonics 2–6, taper,
    barrel) with the axis under the drawing's prior (``form_fitted_jointly``), a pattern is shared between
    the axis and those terms as the joint fit shares it — on a partial arc a pattern that looks like an
    oval beside an offset moves that estimate otherwise than it moves a cylinder alone.
    """
    n_steps = len(fit.steps)
    n_parameters = 4 + n_steps
    moves = np.zeros((len(PATTERNS), n_parameters))
    design = _jacobian(surface, n_steps)
    precision = np.zeros(n_parameters)
    joint = _joint_columns(fit, surface)
    if joint is not None:
        design = np.concatenate([design, joint[0]], axis=1)
        precision = np.concatenate([precision, joint[1]])
    try:
        bread = np.linalg.inv(design.T @ design + np.diag(precision))
    except np.linalg.LinAlgError:
        return moves
    if not np.all(np.isfinite(bread)):
        return moves
    # The scanner's form error is one of the patterns, each with equal chance, its amplitude rectangular
    # within ±P_Form.
    scale = scanner.probing_form_mpe_mm / math.sqrt(3.0 * len(PATTERNS))
    for k, (pattern, extent) in enumerate(zip(patterns, extents)):
        if extent > 0.0:
            moves[k] = (bread @ (design.T @ pattern))[:n_parameters] * (scale / extent)
    return moves


def _joint_columns(fit: CylinderFit, surface: _Surface):
    """(columns (m, K·N_JOINT_COLUMNS), their prior precision) of the form terms the fit estimated with its
    axis, on ``surface`` (:func:`metrology.fitting.form.solve_with_form`'s, each step its own), or None.

    The joint fit's normal equations carry ``s²/q`` on each term over all its inliers; on the share of
    them here, that share of it.
    """
    if not (fit.form_fitted_jointly and fit.form_prior_mm > 0.0):
        return None
    n_steps = len(fit.steps)
    where = SurfaceCoordinates(
        surface.radial @ surface.basis[0], surface.radial @ surface.basis[1], surface.axial
    )
    columns = np.zeros((surface.axial.size, N_JOINT_COLUMNS * n_steps))
    for k in range(n_steps):
        on_step = np.flatnonzero(surface.step_of == k)
        if on_step.size < 2:
            continue
        middle, half = axial_scale(surface.axial[on_step])
        s = np.clip((surface.axial[on_step] - middle) / half, -1.0, 1.0)
        columns[on_step, k * N_JOINT_COLUMNS : (k + 1) * N_JOINT_COLUMNS] = field_design(
            where.take(on_step), s, float(np.mean(s * s)), cylinder_terms=False, harmonics=JOINT_HARMONICS
        )
    noise = fit.deformed_rms_mm if math.isfinite(fit.deformed_rms_mm) else fit.rms_residual_mm
    share = surface.axial.size / max(int(np.count_nonzero(fit.inlier_mask)), 1)
    precision = share * noise**2 / np.tile(joint_prior_variances(fit.form_prior_mm), n_steps)
    return columns, precision


def _part_surface(fit: CylinderFit, points, viewpoint, role: str):
    """(surface, inliers) of ``fit`` for the patterns, or None where there are too few inliers."""
    inliers = inlier_points(fit, points)
    if viewpoint is not None and np.ndim(viewpoint) == 2:
        viewpoint = inlier_points(fit, viewpoint)
    if inliers.shape[0] <= 4 + len(fit.steps):
        return None
    return _surface(fit, inliers, viewpoint, role), inliers


def scanner_moves(fit: CylinderFit, points, viewpoint, scanner: ScannerSpec, role: str) -> np.ndarray:
    """Each scanner pattern's move of ``fit``'s parameters at its standard uncertainty, (len(PATTERNS),
    4 + K) mm and rad, each pattern of range 1 over the part's own points (rows of zeros: a pattern not
    there, no form MPE, too few inliers, a singular fit). Arguments as :func:`scanner_covariance`."""
    moves = np.zeros((len(PATTERNS), 4 + len(fit.steps)))
    part = _part_surface(fit, points, viewpoint, role) if scanner.probing_form_mpe_mm > 0 else None
    if part is None:
        return moves
    patterns = _raw_patterns(part[0], part[1])
    return _moves(fit, part[0], patterns, _extents(patterns), scanner)


def pair_scanner_moves(fits, clouds_points, viewpoints, scanner: ScannerSpec, reference) -> tuple:
    """Both parts' pattern moves (inner, outer), (len(PATTERNS), 4 + K) each, as one law of the sensor.

    One sensor saw both parts: its bias law is the same on both, so pattern k takes the same amplitude on
    both. The patterns are taken along and from one ``reference`` (the assembly's axis, the mating plane's
    point; the trend along the pair's mean beam: :func:`_raw_patterns`) and each scaled to range 1 over
    the larger of its two ranges (the law within ±P_Form on either part).
    """
    roles = ("inner", "outer")
    parts = [
        _part_surface(fit, points, viewpoint, role) if scanner.probing_form_mpe_mm > 0 else None
        for fit, points, viewpoint, role in zip(fits, clouds_points, viewpoints, roles)
    ]
    if any(part is None for part in parts):
        return tuple(np.zeros((len(PATTERNS), 4 + len(fit.steps))) for fit in fits)
    axis, point = (np.asarray(v, dtype=np.float64) for v in reference)
    beam = np.mean(np.concatenate([surface.beam for surface, _ in parts]), axis=0)
    beam -= (beam @ axis) * axis  # a displacement along the axis leaves a cylinder where it is
    patterns = [_raw_patterns(surface, inliers, (axis, point, beam)) for surface, inliers in parts]
    extents = np.maximum(_extents(patterns[0]), _extents(patterns[1]))
    return tuple(
        _moves(fit, part[0], pattern, extents, scanner) for fit, part, pattern in zip(fits, parts, patterns)
    )


def scanner_covariance(fit: CylinderFit, points, viewpoint, scanner: ScannerSpec, role: str) -> np.ndarray:
    """The covariance the scanner's specification adds to ``fit``, (4 + K, 4 + K) (zeros: an ideal scanner).

    Parameters
    ----------
    fit : CylinderFit
        The part's cylinder (its own parameters: shifts along ``fit.basis``, tilts, each step's radius).
    points : (n, 3) float, mm
        The cloud ``fit`` was fitted to (its ``inlier_mask`` picks the inliers).
    viewpoint : (3,) or (n, 3) float or None, mm
        The sensor's position, or each point's (a cloud's ``viewpoints``: the scans of an E57 file); None:
        an orthographic view toward the arc's middle.
    scanner : ScannerSpec
        The probing form and size MPEs.
    role : {"inner", "outer"}
        A spigot is seen from outside, a bore's wall from across its axis (the beam of a view with no
        viewpoint).
    """
    n_steps = len(fit.steps)
    if scanner.ideal:
        return np.zeros((4 + n_steps, 4 + n_steps))
    size = np.zeros(4 + n_steps)
    size[4:] = 1.0  # one sensor scale moves every step's radius alike
    full = np.outer(size, size) * (0.5 * scanner.probing_size_mpe_mm) ** 2 / 3.0
    moves = scanner_moves(fit, points, viewpoint, scanner, role)
    return full + moves.T @ moves


def temperature_covariance(fit: CylinderFit, role: str, scanner: ScannerSpec) -> np.ndarray:
    """The covariance (4 + K, 4 + K) of the radii at 20 °C from the part's temperature and expansion (one
    temperature: every step's radius alike, in proportion)."""
    alpha = scanner.expansion_per_k(role)
    difference_k = scanner.part_temperature_c - REFERENCE_TEMPERATURE_C
    radii = np.concatenate([np.zeros(4), [step.radius_mm for step in fit.steps]])
    per_radius = (alpha * scanner.temperature_uncertainty_k) ** 2 + (
        difference_k * EXPANSION_RELATIVE_UNCERTAINTY * alpha
    ) ** 2
    return np.outer(radii, radii) * per_radius


def at_reference_temperature(fit: CylinderFit, role: str, scanner: ScannerSpec) -> CylinderFit:
    """``fit`` with every radius scaled to 20 °C, ``1 − α·(T − 20)`` (the same fit at 20 °C)."""
    scale = 1.0 - scanner.expansion_per_k(role) * (scanner.part_temperature_c - REFERENCE_TEMPERATURE_C)
    if scale == 1.0:
        return fit
    cylinder = dataclasses.replace(fit.cylinder, radius=fit.cylinder.radius * scale)
    steps = tuple(dataclasses.replace(step, radius_mm=step.radius_mm * scale) for step in fit.steps)
    return dataclasses.replace(fit, cylinder=cylinder, steps=steps)


def part_view(fit: CylinderFit, points, viewpoint, frame, origin_mm) -> View:
    """How ``fit``'s part was seen, in the assembly frame (rows x, y, z of ``frame``, origin
    ``origin_mm``)."""
    inliers = inlier_points(fit, points)
    frame = np.asarray(frame, dtype=np.float64)
    relative = inliers - np.asarray(fit.cylinder.point, dtype=np.float64)
    angles = np.arctan2(relative @ frame[1], relative @ frame[0])
    sensor = None
    if viewpoint is not None:
        sensor = tuple(
            float(v) for v in frame @ (np.asarray(viewpoint, float) - np.asarray(origin_mm, float))
        )
    return View(float(fit.arc_deg), math.degrees(arc_centre_rad(angles)) % 360.0, sensor)
