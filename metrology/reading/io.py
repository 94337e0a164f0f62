"""Every way a point cloud enters the program: :func:`read_cloud` and the :class:`Cloud` it returns.

:func:`read_cloud` reads PLY, PCD, XYZ, PTS, STL, OBJ and E57 (every scan with its pose and its sensor
origin, through ``pye57``) through the parsers of :mod:`metrology.reading.formats`, one module a format,
choosing by the file's extension. It converts lengths to millimetres at load (in the unit asked for, else the
one the file declares, else mm), and refuses anything a fit could not use: a missing, empty, truncated or
lying file, malformed numbers, too few finite points, coordinates beyond any physical scan, or points that all
lie on a line or a plane. Every refusal is an :class:`InputError` whose message is one line starting with the
file name.

Scanner realities are handled, not refused (SPEC §3): non-finite rows, rows at exactly (0, 0, 0)
(the usual "no return" marker) and exact duplicate points are dropped and counted on the
:class:`Cloud`; text tables may carry header lines and comma or semicolon separators.

The error, the guarded read and the atomic writes live in :mod:`metrology.foundation.files`, the PLY writer
beside its reader in :mod:`metrology.reading.formats.ply`; this module re-exports them for its callers.
Heavy imports (trimesh, pye57) happen inside the parsers that need them, so importing this module
stays cheap for ``oring --help``.
"""

from __future__ import annotations

import functools
import hashlib
import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from metrology.foundation.files import (
    MAX_INPUT_BYTES,
    InputError,
    atomic_write_bytes,
    atomic_write_text,
    read_input,
)
from metrology.foundation.memory import unaffordable_read_because
from metrology.reading.formats.e57 import read_e57
from metrology.reading.formats.mesh import read_mesh
from metrology.reading.formats.pcd import read_pcd
from metrology.reading.formats.ply import read_binary_ply_file, read_ply, write_ply
from metrology.reading.formats.raw import MAX_COORDINATE_MM, UNITS_TO_MM, RawCloud, check_magnitude
from metrology.reading.formats.text import read_pts, read_xyz
from metrology.reading.normals import estimate_normals

__all__ = [
    "InputError",
    "Cloud",
    "UNITS_TO_MM",
    "MIN_POINTS",
    "MAX_COORDINATE_MM",
    "atomic_write_bytes",
    "atomic_write_text",
    "read_cloud",
    "write_ply",
]

#: Fewest finite points a cloud may have; below this no cylinder fit is meaningful.
MIN_POINTS = 50

#: A cloud whose smallest/largest singular value (of the centred points) is below this is flat.
DEGENERACY_RATIO = 1e-6

#: Rows a block of the reader's elementwise passes holds: their temporaries stay a few MiB at any size.
_ROW_CHUNK = 1 << 16

_POINT_EXTENSIONS = (".ply", ".pcd", ".xyz", ".txt", ".csv", ".asc", ".pts")
_MESH_EXTENSIONS = (".stl", ".obj")
_SCAN_EXTENSIONS = (".e57",)


@dataclass(frozen=True, eq=False)
class Cloud:
    """A validated point cloud in millimetres.

    Attributes
    ----------
    points : (n, 3) float64, mm
        Finite points, n >= 1 (``read_cloud`` guarantees n >= 50 and a non-degenerate spread).
    normals : (n, 3) float64 or None
        Unit normals, one per point, as the file gives them (mesh samples: face normals).
    viewpoint : (3,) float64 or None, mm
        Sensor position, from a PCD ``VIEWPOINT`` header, a PLY ``comment viewpoint X Y Z``, or the one
        sensor origin of an E57 file's scans.
    source : str
        The path as given to :func:`read_cloud`.
    sha256 : str
        Hex SHA-256 digest of the file's bytes.
    file_units : {"mm", "m", "in"}
        The unit the file's coordinates were read in (and scaled from).
    declared_units : {"mm", "m", "in"} or None
        The unit the file itself declares (PLY ``comment units``; E57: metres), None if it is silent.
    dropped_nonfinite_rows : int
        Rows dropped for a NaN or infinite coordinate, or a normal of zero or non-finite length.
    dropped_zero_rows : int
        Rows at exactly (0, 0, 0), the usual scanner "no return" marker, dropped.
    collapsed_duplicates : int
        Rows dropped because an earlier row has exactly the same coordinates (the first is kept,
        with its normal).
    viewpoints : (n, 3) float64 or None, mm
        Each point's own sensor position, where the file says (E57: the sensor origin of the point's
        scan). When they differ (merged scans) and the file has no normals, ``normals`` are estimated
        and each is turned toward its own point's sensor: oriented evidence for convexity.
    facet_mm : float or None, mm
        A mesh's typical facet width (the points were sampled from its flat facets): the data's
        resolution on a curved surface, whose sag the fit's noise floor allows for.

    Notes
    -----
    The arrays are made read-only, so a Cloud can be shared without defensive copies.
    Equality is identity (arrays have no single truth value).
    """

    points: np.ndarray
    normals: np.ndarray | None
    viewpoint: np.ndarray | None
    source: str
    sha256: str
    file_units: str = "mm"
    declared_units: str | None = None
    dropped_nonfinite_rows: int = 0
    dropped_zero_rows: int = 0
    collapsed_duplicates: int = 0
    viewpoints: np.ndarray | None = None
    facet_mm: float | None = None

    def __post_init__(self) -> None:
        points = _frozen_array(self.points, "points")
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise InputError(f"points: expected shape (n, 3) with n >= 1, got {points.shape}")
        object.__setattr__(self, "points", points)
        if self.normals is not None:
            normals = _frozen_array(self.normals, "normals")
            if normals.shape != points.shape:
                raise InputError(
                    f"normals: expected shape {points.shape} like the points, got {normals.shape}"
                )
            object.__setattr__(self, "normals", normals)
        if self.viewpoint is not None:
            viewpoint = _frozen_array(self.viewpoint, "viewpoint")
            if viewpoint.shape != (3,):
                raise InputError(f"viewpoint: expected shape (3,), got {viewpoint.shape}")
            object.__setattr__(self, "viewpoint", viewpoint)
        if self.viewpoints is not None:
            viewpoints = _frozen_array(self.viewpoints, "viewpoints")
            if viewpoints.shape != points.shape:
                raise InputError(
                    f"viewpoints: expected shape {points.shape} like the points, got {viewpoints.shape}"
                )
            object.__setattr__(self, "viewpoints", viewpoints)

    @property
    def n_points(self) -> int:
        """Number of points, n."""
        return int(self.points.shape[0])

    def __len__(self) -> int:
        return self.n_points

    def without_normals(self) -> Cloud:
        """This cloud with ``normals`` None, its other arrays the same (not copied, not checked again): what
        is kept of a scan once its fit, the one reader of its normals, is done (23 MiB a 1M-point part)."""
        lean = Cloud.__new__(Cloud)
        lean.__dict__.update(self.__dict__, normals=None)  # the other fields and the centroid's cache
        return lean

    @functools.cached_property
    def centroid(self) -> np.ndarray:
        """The mean of the points, ``points.mean(axis=0)``: (3,) float64, mm (computed once: the reader's
        spread check already takes it, and every fit centres its working copy on it)."""
        return self.points.mean(axis=0)


def _frozen_array(values: object, field: str) -> np.ndarray:
    """``values`` as a read-only float64 array of the Cloud's own, refused if any is not finite.

    A read-only array that owns its data (what :func:`read_cloud` hands over) is taken as it is; any
    other is copied, so that no caller keeps a writeable handle on a Cloud's arrays.
    """
    array = np.asarray(values, dtype=np.float64)
    if array.flags.writeable or not array.flags.owndata:
        array = array.copy()
    if not np.all(np.isfinite(array)):
        raise InputError(f"{field}: contains NaN or infinite values")
    array.setflags(write=False)
    return array


def read_cloud(
    path: str | os.PathLike,
    units: str | None = None,
    *,
    mesh_points: int = 200_000,
    seed: int = 0,
    min_points: int = MIN_POINTS,
) -> Cloud:
    """Read a point cloud or mesh file into a validated :class:`Cloud` in millimetres.

    Scanner realities are handled, not refused: non-finite rows, rows at exactly (0, 0, 0) (the
    usual "no return" marker) and exact duplicate points are dropped, and counted on the Cloud.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.ply`` (points, or a mesh if it has faces), ``.pcd``, ``.xyz``/``.txt``/``.csv``/
        ``.asc``, ``.pts``, ``.stl``, ``.obj`` or ``.e57`` file.
    units : {"mm", "m", "in"} or None
        Length unit of the file's coordinates. None: the unit the file declares (PLY
        ``comment units m``; E57 is metres by its standard), else mm. An explicit unit that
        contradicts the file's declaration is refused. Points and viewpoint are scaled to mm;
        normals are unit vectors and stay unchanged.
    mesh_points : int
        Number of points sampled (uniformly by area) from a mesh.
    seed : int
        Seed of the mesh sampling; the same file and seed give the same points.
    min_points : int
        Fewest distinct finite points accepted: :data:`MIN_POINTS` for the robust fit; the plain
        least-squares association (``--method ls``) works from 6.

    Returns
    -------
    Cloud
        At least ``min_points`` distinct points, none at the origin, every coordinate within
        :data:`MAX_COORDINATE_MM`, not all on a line or a plane.

    Raises
    ------
    InputError
        One line starting with ``str(path)``: missing file, a folder, empty file, unknown
        extension, not a point cloud, truncated body, a header whose sizes disagree with the body,
        malformed numbers, no finite points, fewer than ``MIN_POINTS``, collinear or coplanar
        points, coordinates beyond ``MAX_COORDINATE_MM``, unknown or contradicting units.
    """
    source = os.fspath(path)
    if not isinstance(source, str):
        source = os.fsdecode(source)
    if units is not None and units not in UNITS_TO_MM:
        raise InputError(f"{source}: unknown units {units!r} (expected one of {', '.join(UNITS_TO_MM)})")
    if isinstance(mesh_points, bool) or not isinstance(mesh_points, (int, np.integer)) or mesh_points < 1:
        raise InputError(f"{source}: mesh_points must be a positive integer, got {mesh_points!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{source}: seed must be a non-negative integer, got {seed!r}")

    extension = Path(source).suffix.lower()
    streamed = _streamed_ply(source) if extension == ".ply" else None
    if streamed is not None:
        raw, sha256 = streamed
        return _finish_cloud(
            raw, source, sha256, _resolve_units(units, raw.declared_units, source), min_points
        )
    data = read_input(source, "point-cloud file")
    if extension == ".ply":
        raw = read_ply(data, source, mesh_points, int(seed))
    elif extension == ".pcd":
        raw = read_pcd(data, source)
    elif extension in (".xyz", ".txt", ".csv", ".asc"):
        raw = read_xyz(data, source)
    elif extension == ".pts":
        raw = read_pts(data, source)
    elif extension in _MESH_EXTENSIONS:
        raw = read_mesh(data, source, extension, mesh_points, int(seed))
    elif extension == ".e57":
        raw = read_e57(source)
    else:
        known = ", ".join(_POINT_EXTENSIONS + _MESH_EXTENSIONS + _SCAN_EXTENSIONS)
        raise InputError(
            f"{source}: unknown point-cloud format {extension or '(no extension)'!r} "
            f"(expected one of {known})"
        )
    file_units = _resolve_units(units, raw.declared_units, source)
    return _finish_cloud(raw, source, hashlib.sha256(data).hexdigest(), file_units, int(min_points))


def _streamed_ply(source: str):
    """(RawCloud, sha256) of a plain binary PLY read in chunks (:func:`read_binary_ply_file`), or None for
    any file :func:`read_input` should read whole: also every one it would refuse, so it names why."""
    try:
        status = os.stat(source)
    except OSError:
        return None
    if not stat.S_ISREG(status.st_mode) or not 0 < status.st_size <= MAX_INPUT_BYTES:
        return None
    if unaffordable_read_because(status, "point-cloud file") is not None:
        return None
    try:
        return read_binary_ply_file(source, status.st_size)
    except OSError:
        return None


def _resolve_units(requested: str | None, declared: str | None, source: str) -> str:
    """The unit to read the file in: the one asked for, else the file's own, else mm."""
    if requested is None:
        return declared or "mm"
    if declared is not None and requested != declared:
        raise InputError(
            f"{source}: units {requested!r} were asked for but the file declares {declared!r}: "
            f"leave the units out to use the file's, or fix the file"
        )
    return requested


def _finish_cloud(
    raw: RawCloud, source: str, sha256: str, file_units: str, min_points: int = MIN_POINTS
) -> Cloud:
    """Drop unusable, no-return and duplicate rows, scale to mm and reject degenerate clouds."""
    scale_to_mm = UNITS_TO_MM[file_units]
    n_rows = np.shape(raw.points)[0]
    points, normals, viewpoints, n_finite, n_zero = _measured_rows(raw, source)
    check_magnitude(points, source, file_units, "coordinate")
    first = _first_occurrences(points)
    n_duplicates = 0 if first is None else points.shape[0] - first.size
    if first is not None:
        points, normals, viewpoints = (None if a is None else a[first] for a in (points, normals, viewpoints))
    _require_enough(points.shape[0], min_points, n_zero, n_duplicates, source)
    mean = _check_spread(points, source)
    viewpoint = _viewpoint_mm(raw.viewpoint, source, file_units)
    points = points * scale_to_mm if scale_to_mm != 1.0 else points
    if viewpoints is not None:
        viewpoints, viewpoint, normals = _sensor_evidence(
            points, viewpoints, scale_to_mm, normals, source, file_units
        )
    # Arrays made here are handed over read-only, so the Cloud takes them without a copy.
    for array in (points, normals, viewpoints):
        if array is not None and array.flags.owndata:
            array.setflags(write=False)
    cloud = Cloud(
        points=points,
        normals=normals,
        viewpoint=viewpoint,
        viewpoints=viewpoints,
        source=source,
        sha256=sha256,
        file_units=file_units,
        declared_units=raw.declared_units,
        dropped_nonfinite_rows=n_rows - n_finite,
        dropped_zero_rows=n_zero,
        collapsed_duplicates=n_duplicates,
        facet_mm=None if raw.facet is None else float(raw.facet) * scale_to_mm,
    )
    if cloud.points is points:  # the very array the spread check averaged (mm: not scaled since)
        cloud.__dict__["centroid"] = mean  # Cloud.centroid's cache, filled with the same bits
    return cloud


def _measured_rows(raw: RawCloud, source: str):
    """(points, unit normals or None, viewpoints or None, rows finite, rows at the origin) of the raw
    cloud's rows that hold a measurement: finite, with a usable normal where there are normals, and not
    at exactly (0, 0, 0), what scanners write for a beam that saw nothing."""
    points = np.asarray(raw.points, dtype=np.float64)
    keep, normals = _usable_rows(points, raw.normals)
    n_finite = int(np.count_nonzero(keep))
    if n_finite == 0:
        raise InputError(f"{source}: no finite points ({points.shape[0]} rows, none finite)")
    at_origin = keep & (points[:, 0] == 0.0) & (points[:, 1] == 0.0) & (points[:, 2] == 0.0)
    n_zero = int(np.count_nonzero(at_origin))
    if n_zero == n_finite:
        raise InputError(
            f"{source}: all {n_zero} finite rows are (0, 0, 0), the scanner's no-return marker: no points"
        )
    keep &= ~at_origin
    viewpoints = None if raw.viewpoints is None else np.asarray(raw.viewpoints, dtype=np.float64)
    if not keep.all():
        points, normals, viewpoints = (None if a is None else a[keep] for a in (points, normals, viewpoints))
    return points, normals, viewpoints, n_finite, n_zero


def _require_enough(n_points: int, min_points: int, n_zero: int, n_duplicates: int, source: str) -> None:
    """InputError when fewer than ``min_points`` distinct points are left, saying what was dropped."""
    if n_points >= min_points:
        return
    dropped = [f"{n_zero} (0, 0, 0) rows"] * bool(n_zero) + [f"{n_duplicates} duplicates"] * bool(
        n_duplicates
    )
    detail = f" (after dropping {' and '.join(dropped)})" if dropped else ""
    least_squares = min_points > 6 and n_points >= 6
    raise InputError(
        f"{source}: only {n_points} finite points{detail}; at least {min_points} are needed for a fit"
        + (" (the least-squares association, --method ls, works from 6)" if least_squares else "")
    )


def _viewpoint_mm(viewpoint, source: str, file_units: str) -> np.ndarray | None:
    """The file's one sensor position in mm (None where it states none); InputError if it is no position."""
    if viewpoint is None:
        return None
    viewpoint = np.asarray(viewpoint, dtype=np.float64)
    if viewpoint.shape != (3,) or not np.all(np.isfinite(viewpoint)):
        raise InputError(f"{source}: viewpoint must be three finite numbers")
    check_magnitude(viewpoint[None, :], source, file_units, "viewpoint coordinate")
    return viewpoint * UNITS_TO_MM[file_units]


def _sensor_evidence(points, viewpoints, scale_to_mm, normals, source, file_units):
    """(viewpoints mm, the one viewpoint or None, normals) of a cloud whose points carry their own sensor.

    points : (n, 3) mm; viewpoints : (n, 3) file units; normals : (n, 3) or None. One sensor position for
    all points is the cloud's viewpoint; several (merged scans) without file normals give estimated
    normals, each turned toward its own point's sensor (:func:`metrology.reading.normals.estimate_normals`).
    """
    if not np.all(np.isfinite(viewpoints)):
        raise InputError(f"{source}: sensor origins must be finite numbers")
    check_magnitude(viewpoints, source, file_units, "sensor origin coordinate")
    viewpoints = viewpoints * scale_to_mm
    if np.all(viewpoints == viewpoints[0]):
        return viewpoints, viewpoints[0].copy(), normals
    if normals is None:
        normals = estimate_normals(points)
        facing_away = np.einsum("ij,ij->i", normals, viewpoints - points) < 0
        normals[facing_away] *= -1.0
    return viewpoints, None, normals


def _usable_rows(points: np.ndarray, normals: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Mask of rows with finite coordinates (and a usable normal), and the unit normals or None.

    points : (n, 3) float; normals : (n, 3) float or None (a parser's own array is scaled in place).
    Returns keep : (n,) bool. Worked in blocks of :data:`_ROW_CHUNK` rows: no (n, 3) or (n,) float
    temporaries beside the arrays (each value the same operation on the same operands).
    """
    keep = np.ones(points.shape[0], dtype=bool)
    for start in range(0, points.shape[0], _ROW_CHUNK):
        finite = np.isfinite(points[start : start + _ROW_CHUNK])
        # One flat test first: a clean block (the usual case) needs no row-by-row reduction, 10× slower.
        if not finite.all():
            keep[start : start + _ROW_CHUNK] = finite.all(axis=1)
    if normals is None:
        return keep, None
    normals = np.asarray(normals, dtype=np.float64)
    # A writer that has no normals often fills them with zeros: then there are none. Otherwise a point
    # without a usable normal is dropped, because the detector needs oriented points.
    in_place = normals.flags.writeable and normals.flags.owndata  # the parser's own array
    unit = normals if in_place else np.empty_like(normals)
    usable = np.empty(normals.shape[0], dtype=bool)
    for start in range(0, normals.shape[0], _ROW_CHUNK):
        block = normals[start : start + _ROW_CHUNK]
        with np.errstate(over="ignore", invalid="ignore"):
            # ‖n‖ as np.linalg.norm(axis=1) sums it, (x² + y²) + z², column by column: the same bits
            # without a (k, 3) temporary of the squares.
            lengths = block[:, 0] * block[:, 0]
            lengths += block[:, 1] * block[:, 1]
            lengths += block[:, 2] * block[:, 2]
            np.sqrt(lengths, out=lengths)
        usable[start : start + _ROW_CHUNK] = fine = np.isfinite(lengths) & (lengths > 1e-12)
        lengths[~fine] = 1.0  # left as they are
        np.divide(block, lengths[:, None], out=unit[start : start + _ROW_CHUNK])
    if not np.any(usable & keep):
        return keep, None
    return keep & usable, unit


def _first_occurrences(points: np.ndarray) -> np.ndarray | None:
    """Indices (ascending) of the first row of each distinct point, or None if all are distinct.

    points : (n, 3) float64, finite. Rows are equal when their coordinates are equal (0.0 == -0.0).
    """
    if points.shape[0] < 2:
        return None
    # Cheap screen first: if a hash of the rows has no repeats, no two rows are equal. Bit patterns as
    # integers (adding 0.0 turns -0.0 into 0.0 so equal values match), a column at a time.
    mixed = np.zeros(points.shape[0], dtype=np.uint64)
    for start in range(0, points.shape[0], _ROW_CHUNK):  # no (n,) temporary of each column's keys
        block = points[start : start + _ROW_CHUNK]
        for column, factor in enumerate((0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9)):
            key = (block[:, column] + 0.0).view(np.uint64)
            key *= np.uint64(factor)
            mixed[start : start + _ROW_CHUNK] ^= key
    mixed.sort()
    if not np.any(mixed[1:] == mixed[:-1]):
        return None
    keys = np.ascontiguousarray(points + 0.0).view(np.uint64)
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))  # stable: ties stay in file order
    ordered = keys[order]
    starts = np.ones(order.size, dtype=bool)
    starts[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    if starts.all():
        return None
    return np.sort(order[starts])


def _check_spread(points: np.ndarray, source: str) -> np.ndarray:
    """The points' mean, ``points.mean(axis=0)`` (3,); raise if they coincide, lie on a line or lie on a
    plane.

    The singular values of the centred points, relative to the largest, measure the spread in each
    principal direction independent of scale. They come from the 3x3 scatter matrix because a full
    SVD of a million points would dominate the load time.
    """
    mean = points.mean(axis=0)
    scatter = np.zeros((3, 3))
    for start in range(0, points.shape[0], _ROW_CHUNK):  # no (n, 3) centred copy
        centred = points[start : start + _ROW_CHUNK] - mean
        scatter += centred.T @ centred
    singular = np.sqrt(np.clip(np.linalg.eigvalsh(scatter), 0.0, None))[::-1]  # descending
    largest = singular[0]
    if not largest > 0.0:
        raise InputError(f"{source}: all {points.shape[0]} points coincide")
    if singular[1] / largest < DEGENERACY_RATIO:
        raise InputError(f"{source}: all points lie on a line (degenerate cloud, no cylinder)")
    if singular[2] / largest < DEGENERACY_RATIO:
        raise InputError(f"{source}: all points lie on a plane (degenerate cloud, no cylinder)")
    return mean


def cloud_note(cloud: Cloud) -> str | None:
    """What the reader dropped or merged (SPEC §3 scanner realities), as one line; None when nothing."""
    notes = [
        f"{count} {what}"
        for count, what in (
            (cloud.dropped_nonfinite_rows, "rows with a NaN or infinite value dropped"),
            (cloud.dropped_zero_rows, "rows at (0, 0, 0) dropped"),
            (cloud.collapsed_duplicates, "duplicate points merged"),
        )
        if count
    ]
    return f"note: {cloud.source}: " + ", ".join(notes) if notes else None


def cloud_arrays(cloud_or_points):
    """``(points (n, 3), normals (n, 3) or None, viewpoint (3,) or None, source, sha256)`` of a :class:`Cloud`
    or of a bare (n, 3) array of points (mm; named ``"points"``, its sha256 over the float64 bytes)."""
    if isinstance(cloud_or_points, Cloud):
        cloud = cloud_or_points
        return (
            np.asarray(cloud.points, np.float64),
            None if cloud.normals is None else np.asarray(cloud.normals),
            cloud.viewpoint,
            cloud.source,
            cloud.sha256,
        )
    points = np.asarray(cloud_or_points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"points: expected an (n, 3) array, got shape {points.shape}")
    return points, None, None, "points", hashlib.sha256(np.ascontiguousarray(points).tobytes()).hexdigest()


@dataclass(frozen=True)
class UsableRows:
    """A fit's input with its usable rows found once: finite points (and normals), and where they were.

    Attributes
    ----------
    points : (k, 3) float64, mm
        The usable rows.
    normals : (k, 3) float64 or None
    viewpoint : (3,) float64 or None, mm
    source, sha256 : str
    kept : (k,) int
        Their indices among the ``n_points`` rows given (ascending).
    n_points : int
        Rows given, usable or not.
    """

    points: np.ndarray
    normals: np.ndarray | None
    viewpoint: np.ndarray | None
    source: str
    sha256: str
    kept: np.ndarray
    n_points: int


def usable_rows(cloud_or_points) -> UsableRows:
    """The rows of a :class:`Cloud` or a bare (n, 3) array that a fit can use, found once.

    A Cloud is trusted as it is: its reader dropped the rows with a non-finite coordinate or normal and
    its constructor refuses any, so its rows are all taken, without another pass or copy. A bare array
    is not: its rows with a non-finite coordinate are left out here.
    """
    points, normals, viewpoint, source, sha256 = cloud_arrays(cloud_or_points)
    n_points = int(points.shape[0])
    if isinstance(cloud_or_points, Cloud):
        kept = np.arange(n_points)
    else:
        kept = np.flatnonzero(np.all(np.isfinite(points), axis=1))
        if kept.size < n_points:
            points = points[kept]
    return UsableRows(points, normals, viewpoint, source, sha256, kept, n_points)
