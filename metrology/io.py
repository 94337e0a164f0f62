"""Every way a point cloud enters or leaves the program.

This is the only module that opens input files. It reads PLY, PCD, XYZ, PTS, STL, OBJ (and E57 when
the optional ``pye57`` package is installed), converts lengths to millimetres at load (in the unit
asked for, else the one the file declares, else mm), and refuses anything a fit could not use: a
missing, empty, truncated or lying file, malformed numbers, too few finite points, coordinates
beyond any physical scan, or points that all lie on a line or a plane. Every refusal is an
:class:`InputError` whose message is one line starting with the file name.

Scanner realities are handled, not refused (SPEC §3): non-finite rows, rows at exactly (0, 0, 0)
(the usual "no return" marker) and exact duplicate points are dropped and counted on the
:class:`Cloud`; text tables may carry header lines and comma or semicolon separators.

It also holds the atomic writers every output goes through (temporary file in the same folder,
fsync, ``os.replace``), and :func:`write_ply`, the binary PLY writer of synthetic scans.

Heavy imports (trimesh, pye57) happen inside the functions that need them, so importing this module
stays cheap for ``oring --help``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

__all__ = [
    "InputError",
    "Cloud",
    "UNITS_TO_MM",
    "MIN_POINTS",
    "atomic_write_bytes",
    "atomic_write_text",
    "read_cloud",
    "write_ply",
]

#: Scale factor from each accepted input unit to millimetres.
UNITS_TO_MM: dict[str, float] = {"mm": 1.0, "m": 1000.0, "in": 25.4}

#: Fewest finite points a cloud may have; below this no cylinder fit is meaningful.
MIN_POINTS = 50

#: A cloud whose smallest/largest singular value (of the centred points) is below this is flat.
DEGENERACY_RATIO = 1e-6

#: Largest coordinate magnitude accepted, mm (1000 km). No fixture is that far from its scanner's
#: origin, so anything beyond is a corrupt file or wrong units; the bound also keeps every sum of
#: squares the fit takes far from float64 overflow.
MAX_COORDINATE_MM = 1e9

#: Spellings of the length units a file may declare (PLY ``comment units ...``), by their key in
#: :data:`UNITS_TO_MM`.
_UNIT_NAMES: dict[str, str] = {
    "mm": "mm", "millimeter": "mm", "millimeters": "mm", "millimetre": "mm", "millimetres": "mm",
    "m": "m", "meter": "m", "meters": "m", "metre": "m", "metres": "m",
    "in": "in", "inch": "in", "inches": "in",
}

_POINT_EXTENSIONS = (".ply", ".pcd", ".xyz", ".txt", ".csv", ".asc", ".pts")
_MESH_EXTENSIONS = (".stl", ".obj")
_OPTIONAL_EXTENSIONS = (".e57",)


# ---------------------------------------------------------------------------------------------
# Atomic writes: they live in the foundation module files.py (SPEC §7's output rules), re-exported
# here for the writers below and for older callers.
# ---------------------------------------------------------------------------------------------

from .files import InputError, atomic_write_bytes, atomic_write_text, read_input  # noqa: E402


# ---------------------------------------------------------------------------------------------
# The cloud
# ---------------------------------------------------------------------------------------------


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
        Sensor position, from a PCD ``VIEWPOINT`` header or a PLY ``comment viewpoint X Y Z``.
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

    @property
    def n_points(self) -> int:
        """Number of points, n."""
        return int(self.points.shape[0])

    def __len__(self) -> int:
        return self.n_points


def _frozen_array(values: object, field: str) -> np.ndarray:
    array = np.array(values, dtype=np.float64, copy=True)
    if not np.all(np.isfinite(array)):
        raise InputError(f"{field}: contains NaN or infinite values")
    array.setflags(write=False)
    return array


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _RawCloud:
    """What a format parser returns: arrays in the file's own units, before any cleaning.

    points : (n, 3) float, file units; may hold NaN rows.
    normals : (n, 3) float or None.
    viewpoint : (3,) float or None, file units.
    declared_units : {"mm", "m", "in"} or None, the unit the file declares.
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    viewpoint: np.ndarray | None = None
    declared_units: str | None = None


def read_cloud(
    path: str | os.PathLike,
    units: str | None = None,
    *,
    mesh_points: int = 200_000,
    seed: int = 0,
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

    Returns
    -------
    Cloud
        At least :data:`MIN_POINTS` distinct points, none at the origin, every coordinate within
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
        raise InputError(
            f"{source}: unknown units {units!r} (expected one of {', '.join(UNITS_TO_MM)})"
        )
    if isinstance(mesh_points, bool) or not isinstance(mesh_points, (int, np.integer)) or mesh_points < 1:
        raise InputError(f"{source}: mesh_points must be a positive integer, got {mesh_points!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{source}: seed must be a non-negative integer, got {seed!r}")

    data = _read_file_bytes(source)
    extension = Path(source).suffix.lower()
    if extension == ".ply":
        raw = _parse_ply(data, source, mesh_points, int(seed))
    elif extension == ".pcd":
        raw = _parse_pcd(data, source)
    elif extension in (".xyz", ".txt", ".csv", ".asc"):
        raw = _parse_xyz(data, source)
    elif extension == ".pts":
        raw = _parse_pts(data, source)
    elif extension in _MESH_EXTENSIONS:
        raw = _parse_trimesh_file(data, source, extension, mesh_points, int(seed))
    elif extension == ".e57":
        raw = _parse_e57(source)
    else:
        known = ", ".join(_POINT_EXTENSIONS + _MESH_EXTENSIONS + _OPTIONAL_EXTENSIONS)
        raise InputError(
            f"{source}: unknown point-cloud format {extension or '(no extension)'!r} "
            f"(expected one of {known})"
        )
    file_units = _resolve_units(units, raw.declared_units, source)
    return _finish_cloud(raw, source, hashlib.sha256(data).hexdigest(), file_units)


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


def _read_file_bytes(source: str) -> bytes:
    return read_input(source, "point-cloud file")


def _finish_cloud(raw: _RawCloud, source: str, sha256: str, file_units: str) -> Cloud:
    """Drop unusable, no-return and duplicate rows, scale to mm and reject degenerate clouds."""
    scale_to_mm = UNITS_TO_MM[file_units]
    points = np.asarray(raw.points, dtype=np.float64)
    n_rows = points.shape[0]
    keep, normals = _usable_rows(points, raw.normals)
    n_finite = int(np.count_nonzero(keep))
    if n_finite == 0:
        raise InputError(f"{source}: no finite points ({n_rows} rows, none finite)")
    # Exactly (0, 0, 0) is what scanners write for a beam that saw nothing, never a measured point.
    at_origin = keep & ~points.any(axis=1)
    n_zero = int(np.count_nonzero(at_origin))
    if n_zero == n_finite:
        raise InputError(
            f"{source}: all {n_zero} finite rows are (0, 0, 0), the scanner's no-return marker: "
            f"no points"
        )
    keep &= ~at_origin
    if not keep.all():
        points = points[keep]
        normals = None if normals is None else normals[keep]
    _check_magnitude(points, source, file_units, "coordinate")
    first = _first_occurrences(points)
    n_duplicates = 0 if first is None else points.shape[0] - first.size
    if first is not None:
        points = points[first]
        normals = None if normals is None else normals[first]
    if points.shape[0] < MIN_POINTS:
        dropped = [f"{n_zero} (0, 0, 0) rows"] * bool(n_zero) + \
                  [f"{n_duplicates} duplicates"] * bool(n_duplicates)
        detail = f" (after dropping {' and '.join(dropped)})" if dropped else ""
        raise InputError(
            f"{source}: only {points.shape[0]} finite points{detail}; at least {MIN_POINTS} "
            f"are needed for a fit"
        )
    _check_spread(points, source)
    viewpoint = None
    if raw.viewpoint is not None:
        viewpoint = np.asarray(raw.viewpoint, dtype=np.float64)
        if viewpoint.shape != (3,) or not np.all(np.isfinite(viewpoint)):
            raise InputError(f"{source}: viewpoint must be three finite numbers")
        _check_magnitude(viewpoint[None, :], source, file_units, "viewpoint coordinate")
        viewpoint = viewpoint * scale_to_mm
    return Cloud(
        points=points * scale_to_mm if scale_to_mm != 1.0 else points,
        normals=normals,
        viewpoint=viewpoint,
        source=source,
        sha256=sha256,
        file_units=file_units,
        declared_units=raw.declared_units,
        dropped_nonfinite_rows=n_rows - n_finite,
        dropped_zero_rows=n_zero,
        collapsed_duplicates=n_duplicates,
    )


def _usable_rows(points: np.ndarray, normals: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Mask of rows with finite coordinates (and a usable normal), and the unit normals or None.

    points : (n, 3) float; normals : (n, 3) float or None. Returns keep : (n,) bool.
    """
    keep = np.isfinite(points).all(axis=1)
    if normals is None:
        return keep, None
    normals = np.asarray(normals, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        lengths = np.linalg.norm(normals, axis=1)
    usable = np.isfinite(lengths) & (lengths > 1e-12)
    # A writer that has no normals often fills them with zeros: then there are none. Otherwise
    # a point without a usable normal is dropped, because the detector needs oriented points.
    if not np.any(usable & keep):
        return keep, None
    return keep & usable, normals / np.where(usable, lengths, 1.0)[:, None]


def _check_magnitude(values: np.ndarray, source: str, file_units: str | None, what: str) -> None:
    """Refuse finite values whose magnitude in mm exceeds :data:`MAX_COORDINATE_MM`.

    values : (k, 3) float, file units, all finite. ``file_units`` None (not known yet) checks
    them as mm, the smallest unit, so no value that any unit would accept is refused.
    """
    if values.size == 0:
        return
    largest = float(np.abs(values).max())
    if largest * UNITS_TO_MM[file_units or "mm"] > MAX_COORDINATE_MM:
        unit = f" {file_units}" if file_units else ""
        raise InputError(
            f"{source}: {what} {largest:.6g}{unit} is beyond ±{MAX_COORDINATE_MM:.0e} mm: "
            f"not a physical scan (corrupt file or wrong units?)"
        )


def _first_occurrences(points: np.ndarray) -> np.ndarray | None:
    """Indices (ascending) of the first row of each distinct point, or None if all are distinct.

    points : (n, 3) float64, finite. Rows are equal when their coordinates are equal (0.0 == -0.0).
    """
    if points.shape[0] < 2:
        return None
    # Bit patterns as integers sort fast; adding 0.0 turns -0.0 into 0.0 so equal values match.
    keys = np.ascontiguousarray(points + 0.0).view(np.uint64)
    # Cheap screen first: if a hash of the rows has no repeats, no two rows are equal.
    mixed = (keys[:, 0] * np.uint64(0x9E3779B97F4A7C15)) ^ (keys[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)) \
        ^ (keys[:, 2] * np.uint64(0x165667B19E3779F9))
    mixed.sort()
    if not np.any(mixed[1:] == mixed[:-1]):
        return None
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))  # stable: ties stay in file order
    ordered = keys[order]
    starts = np.ones(order.size, dtype=bool)
    starts[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    if starts.all():
        return None
    return np.sort(order[starts])


def _check_spread(points: np.ndarray, source: str) -> None:
    """Raise if the points coincide, lie on a line or lie on a plane.

    The singular values of the centred points, relative to the largest, measure the spread in each
    principal direction independent of scale. They come from the 3x3 scatter matrix because a full
    SVD of a million points would dominate the load time.
    """
    centred = points - points.mean(axis=0)
    scatter = centred.T @ centred
    singular = np.sqrt(np.clip(np.linalg.eigvalsh(scatter), 0.0, None))[::-1]  # descending
    largest = singular[0]
    if not largest > 0.0:
        raise InputError(f"{source}: all {points.shape[0]} points coincide")
    if singular[1] / largest < DEGENERACY_RATIO:
        raise InputError(f"{source}: all points lie on a line (degenerate cloud, no cylinder)")
    if singular[2] / largest < DEGENERACY_RATIO:
        raise InputError(f"{source}: all points lie on a plane (degenerate cloud, no cylinder)")


# ---------------------------------------------------------------------------------------------
# Numeric text tables (shared by XYZ, PTS, ASCII PLY and ASCII PCD)
# ---------------------------------------------------------------------------------------------


def _numbered_rows(
    text: bytes, first_line_number: int, *, comment: bytes | None = None
) -> tuple[list[bytes], list[int]]:
    """Split ``text`` into non-blank rows, remembering each row's 1-based line number in the file."""
    rows: list[bytes] = []
    numbers: list[int] = []
    for index, line in enumerate(text.split(b"\n")):
        if comment is not None:
            line = line.split(comment, 1)[0]
        if line.strip():
            rows.append(line)
            numbers.append(first_line_number + index)
    return rows, numbers


def _delimited_rows(data: bytes) -> tuple[list[bytes], list[int], int]:
    """Rows of a free-form text table (XYZ, CSV, PTS) split on whitespace, with header lines cut.

    Comma or semicolon separators become spaces. A semicolon-separated file is a European-locale
    export whose commas are decimal commas (``1,5;2,5;3,5``), so there they become points; read as
    separators they would silently turn three coordinates into six numbers. Lines at the top whose
    first value is not a number (``x,y,z``, ``X Y Z``, ``//X Y Z``) are a header and skipped.

    Returns
    -------
    rows, numbers, n_header
        The data rows, their 1-based line numbers, and how many header lines were skipped.
    """
    rows, numbers = _numbered_rows(data, 1, comment=b"#")
    joined = b"\n".join(rows)
    if b";" in joined:
        joined = joined.replace(b",", b".").replace(b";", b" ")
    else:
        joined = joined.replace(b",", b" ")
    rows = joined.split(b"\n") if rows else []
    n_header = 0
    while n_header < len(rows) and not _is_number((rows[n_header].split() or [b""])[0]):
        n_header += 1
    return rows[n_header:], numbers[n_header:], n_header


def _count(word: str) -> int | None:
    """A header's element or point count: ASCII digits only (no sign, no ``_``), else None.

    At most 18 digits, so the value always fits an int64 offset and the conversion never meets
    Python's limit on long digit strings.
    """
    return int(word) if re.fullmatch(r"[0-9]{1,18}", word) else None


def _as_float64(values: np.ndarray) -> np.ndarray:
    """``values`` as float64; a signalling NaN in a float32 file becomes a plain NaN, silently
    (it is dropped as non-finite later; NumPy would otherwise warn on stderr)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(values, dtype=np.float64)


def _is_number(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _parse_table(
    rows: list[bytes], numbers: list[int], n_columns: int, source: str
) -> np.ndarray:
    """Parse rows of exactly ``n_columns`` numbers each.

    Returns
    -------
    (len(rows), n_columns) float64
    """
    tokens = b" ".join(rows).split()
    if len(tokens) != len(rows) * n_columns:
        for row, number in zip(rows, numbers):
            found = len(row.split())
            if found != n_columns:
                raise InputError(
                    f"{source}: line {number}: expected {n_columns} values, found {found}"
                )
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError:
        # Slow path only on failure: find the first bad token so the message can point at it.
        for row, number in zip(rows, numbers):
            for token in row.split():
                try:
                    float(token)
                except ValueError:
                    raise InputError(
                        f"{source}: line {number}: malformed number "
                        f"{token.decode('latin-1')[:40]!r}"
                    ) from None
        raise InputError(f"{source}: malformed numbers") from None
    return values.reshape(len(rows), n_columns)


# ---------------------------------------------------------------------------------------------
# XYZ and PTS
# ---------------------------------------------------------------------------------------------


def _parse_xyz(data: bytes, source: str) -> _RawCloud:
    """XYZ text: ``x y z`` or ``x y z nx ny nz`` per line.

    Spaces, tabs, commas or semicolons separate values; ``#`` starts a comment; header lines at the
    top are skipped (see :func:`_delimited_rows`).
    """
    rows, numbers, n_header = _delimited_rows(data)
    if not rows:
        what = f"{n_header} header lines" if n_header else "only comments or blank lines"
        raise InputError(f"{source}: no data rows ({what}, no line starting with a number)")
    n_columns = len(rows[0].split())
    if n_columns not in (3, 6):
        raise InputError(
            f"{source}: line {numbers[0]}: expected 3 (x y z) or 6 (x y z nx ny nz) values, "
            f"found {n_columns}"
        )
    table = _parse_table(rows, numbers, n_columns, source)
    return _RawCloud(points=table[:, :3], normals=table[:, 3:6] if n_columns == 6 else None)


def _parse_pts(data: bytes, source: str) -> _RawCloud:
    """PTS text: optional first line with the point count, then ``x y z [intensity [r g b]]``.

    Separators, comments and header lines as in XYZ (:func:`_delimited_rows`).
    """
    rows, numbers, _ = _delimited_rows(data)
    if not rows:
        raise InputError(f"{source}: no data rows (no line starting with a number)")
    declared = None
    first = rows[0].split()
    if len(first) == 1:
        try:
            declared = int(first[0])
        except ValueError:
            raise InputError(
                f"{source}: line {numbers[0]}: expected a point count or x y z, "
                f"found {first[0].decode('latin-1')[:40]!r}"
            ) from None
        rows, numbers = rows[1:], numbers[1:]
        if declared < 0:
            raise InputError(f"{source}: line 1: negative point count {declared}")
        if len(rows) < declared:
            raise InputError(
                f"{source}: truncated: header declares {declared} points, body has {len(rows)}"
            )
        if len(rows) > declared:
            raise InputError(
                f"{source}: header declares {declared} points but the body has {len(rows)} rows"
            )
    if not rows:
        raise InputError(f"{source}: no finite points (no data rows)")
    n_columns = len(rows[0].split())
    if n_columns not in (3, 4, 6, 7):
        raise InputError(
            f"{source}: line {numbers[0]}: expected x y z [intensity] [r g b], found {n_columns} values"
        )
    table = _parse_table(rows, numbers, n_columns, source)
    return _RawCloud(points=table[:, :3])


# ---------------------------------------------------------------------------------------------
# PLY
# ---------------------------------------------------------------------------------------------

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


@dataclass(frozen=True)
class _PlyProperty:
    name: str
    dtype: str  # numpy type code without byte order, e.g. "f4"
    count_dtype: str | None = None  # set for list properties: the type of the length prefix


@dataclass(frozen=True)
class _PlyElement:
    name: str
    count: int
    properties: tuple[_PlyProperty, ...]

    @property
    def has_lists(self) -> bool:
        return any(p.count_dtype is not None for p in self.properties)

    def scalar_dtype(self, byte_order: str) -> np.dtype:
        return np.dtype([(p.name, byte_order + p.dtype) for p in self.properties])


@dataclass(frozen=True)
class _PlyHeader:
    byte_order: str | None  # None for ascii
    elements: tuple[_PlyElement, ...]
    viewpoint: np.ndarray | None
    body_offset: int
    n_header_lines: int
    declared_units: str | None = None


def _parse_ply_header(data: bytes, source: str) -> _PlyHeader:
    if not data.startswith(b"ply"):
        raise InputError(f"{source}: not a PLY file (it does not start with 'ply')")
    match = re.search(rb"(?:^|\n)end_header[ \t]*\r?\n", data[:1 << 20])
    if match is None:
        raise InputError(f"{source}: PLY header has no 'end_header' line")
    header_lines = data[: match.start()].decode("latin-1").splitlines()
    byte_order: str | None = None
    format_seen = False
    viewpoint = None
    declared_units: str | None = None
    elements: list[tuple[str, int, list[_PlyProperty]]] = []
    for number, line in enumerate(header_lines[1:], start=2):
        words = line.split()
        if not words:
            continue
        keyword = words[0]
        if keyword == "format":
            if len(words) < 2 or words[1] not in _PLY_FORMATS:
                raise InputError(f"{source}: line {number}: unknown PLY format {line.strip()!r}")
            byte_order = _PLY_FORMATS[words[1]]
            format_seen = True
        elif keyword == "comment":
            if len(words) >= 2 and words[1] == "viewpoint":
                try:
                    viewpoint = np.array([float(w) for w in words[2:]], dtype=np.float64)
                except ValueError:
                    viewpoint = None
                if viewpoint is None or viewpoint.shape != (3,):
                    raise InputError(
                        f"{source}: line {number}: malformed 'comment viewpoint X Y Z'"
                    )
            declared_units = _ply_units(words[1:], declared_units, source, number)
        elif keyword == "obj_info":
            declared_units = _ply_units(words[1:], declared_units, source, number)
        elif keyword == "element":
            count = _count(words[2]) if len(words) == 3 else None
            if count is None:
                raise InputError(f"{source}: line {number}: malformed element line {line.strip()!r}")
            elements.append((words[1], count, []))
        elif keyword == "property":
            if not elements:
                raise InputError(f"{source}: line {number}: property before any element")
            if len(words) == 5 and words[1] == "list":
                if words[2] not in _PLY_TYPES or words[3] not in _PLY_TYPES:
                    raise InputError(f"{source}: line {number}: unknown PLY type in {line.strip()!r}")
                prop = _PlyProperty(words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]])
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                prop = _PlyProperty(words[2], _PLY_TYPES[words[1]])
            else:
                raise InputError(f"{source}: line {number}: malformed property {line.strip()!r}")
            if any(p.name == prop.name for p in elements[-1][2]):
                raise InputError(f"{source}: line {number}: property {prop.name!r} declared twice")
            elements[-1][2].append(prop)
        else:
            raise InputError(f"{source}: line {number}: unknown PLY header keyword {keyword!r}")
    if not format_seen:
        raise InputError(f"{source}: PLY header has no 'format' line")
    return _PlyHeader(
        byte_order=byte_order,
        elements=tuple(_PlyElement(n, c, tuple(p)) for n, c, p in elements),
        viewpoint=viewpoint,
        body_offset=match.end(),
        n_header_lines=len(header_lines) + 1,
        declared_units=declared_units,
    )


def _ply_units(words: list[str], declared: str | None, source: str, number: int) -> str | None:
    """The unit a ``comment units X`` / ``obj_info units X`` line declares (else ``declared``).

    Only a comment of exactly those two words is a declaration; other comments are free text.
    """
    if len(words) != 2 or words[0].lower().rstrip(":=") != "units":
        return declared
    name = words[1].lower()
    if name not in _UNIT_NAMES:
        raise InputError(
            f"{source}: line {number}: unknown units {' '.join(words[1:])!r} "
            f"(expected one of {', '.join(UNITS_TO_MM)})"
        )
    if declared is not None and _UNIT_NAMES[name] != declared:
        raise InputError(
            f"{source}: line {number}: declares units {_UNIT_NAMES[name]!r} after {declared!r}"
        )
    return _UNIT_NAMES[name]


def _parse_ply(data: bytes, source: str, mesh_points: int, seed: int) -> _RawCloud:
    header = _parse_ply_header(data, source)
    vertex = next((e for e in header.elements if e.name == "vertex"), None)
    if vertex is None:
        raise InputError(f"{source}: PLY has no 'vertex' element")
    names = {p.name for p in vertex.properties}
    if not {"x", "y", "z"} <= names:
        raise InputError(f"{source}: PLY vertex element lacks x, y, z properties")
    if vertex.has_lists:
        raise InputError(f"{source}: PLY vertex element has list properties (unsupported)")
    if header.byte_order is None:
        columns = _read_ply_ascii(data, header, source)
    else:
        columns = _read_ply_binary(data, header, source)
    vertices = columns["vertex"]
    points = _as_float64(np.column_stack([vertices["x"], vertices["y"], vertices["z"]]))
    faces = columns.get("face")
    if faces is not None and len(faces) > 0:
        sampled = _sample_mesh(points, faces, source, mesh_points, seed, header.viewpoint)
        return dataclasses.replace(sampled, declared_units=header.declared_units)
    normals = None
    if {"nx", "ny", "nz"} <= names:
        normals = _as_float64(np.column_stack([vertices["nx"], vertices["ny"], vertices["nz"]]))
    return _RawCloud(points=points, normals=normals, viewpoint=header.viewpoint,
                     declared_units=header.declared_units)


def _face_index_property(element: _PlyElement) -> str | None:
    for prop in element.properties:
        if prop.count_dtype is not None and prop.name in ("vertex_indices", "vertex_index"):
            return prop.name
    return None


def _read_ply_ascii(data: bytes, header: _PlyHeader, source: str) -> dict:
    """Return ``{"vertex": {name: (n,) array}, "face": (m, 3) int array (if any)}``."""
    # One element instance per non-blank line, in header order.
    rows, numbers = _numbered_rows(data[header.body_offset:], header.n_header_lines + 1)
    result: dict = {}
    cursor = 0
    for element in header.elements:
        if cursor + element.count > len(rows):
            raise InputError(
                f"{source}: truncated: header declares {element.count} {element.name} rows, "
                f"body has {max(len(rows) - cursor, 0)}"
            )
        chunk = rows[cursor: cursor + element.count]
        chunk_numbers = numbers[cursor: cursor + element.count]
        cursor += element.count
        if element.name == "vertex":
            table = _parse_table(chunk, chunk_numbers, len(element.properties), source)
            result["vertex"] = {p.name: table[:, i] for i, p in enumerate(element.properties)}
        elif element.name == "face" and element.count > 0:
            result["face"] = _ascii_faces(element, chunk, chunk_numbers, source)
    if cursor < len(rows):
        raise InputError(
            f"{source}: header declares {cursor} rows in all but the body has {len(rows)} "
            f"(line {numbers[cursor]} is extra)"
        )
    return result


def _ascii_faces(
    element: _PlyElement, rows: list[bytes], numbers: list[int], source: str
) -> np.ndarray:
    index_name = _face_index_property(element)
    if index_name is None:
        raise InputError(f"{source}: PLY face element has no vertex_indices list")
    polygons: list[list[int]] = []
    for row, number in zip(rows, numbers):
        tokens = row.split()
        position = 0
        try:
            for prop in element.properties:
                if prop.count_dtype is None:
                    position += 1
                    continue
                length = int(tokens[position])
                values = [int(t) for t in tokens[position + 1: position + 1 + length]]
                if len(values) != length:
                    raise IndexError
                position += 1 + length
                if prop.name == index_name:
                    polygons.append(values)
        except (ValueError, IndexError):
            raise InputError(f"{source}: line {number}: malformed face row") from None
    return _triangulate(polygons, source)


def _read_ply_binary(data: bytes, header: _PlyHeader, source: str) -> dict:
    """Return ``{"vertex": structured array, "face": (m, 3) int array (if any)}``."""
    byte_order = header.byte_order
    assert byte_order is not None
    offset = header.body_offset
    body_size = len(data) - offset
    result: dict = {}
    for element in header.elements:
        if not element.has_lists:
            dtype = element.scalar_dtype(byte_order)
            needed = element.count * dtype.itemsize
            if offset + needed > len(data):
                raise InputError(
                    f"{source}: truncated: header declares {element.count} {element.name} "
                    f"rows ({needed} bytes) but only {len(data) - offset} bytes remain"
                )
            if element.name == "vertex":
                result["vertex"] = np.frombuffer(data, dtype=dtype, count=element.count, offset=offset)
            offset += needed
        else:
            if element.name == "face" and element.count > 0 and _face_index_property(element) is None:
                raise InputError(f"{source}: PLY face element has no vertex_indices list")
            polygons, offset = _read_binary_list_element(data, offset, element, byte_order, source)
            if element.name == "face" and element.count > 0:
                result["face"] = _triangulate(polygons, source)
    trailing = data[offset:]
    if trailing.strip():
        raise InputError(
            f"{source}: header sizes disagree with the body: the elements declared take "
            f"{offset - header.body_offset} bytes but the body has {body_size}"
        )
    return result


def _read_binary_list_element(
    data: bytes, offset: int, element: _PlyElement, byte_order: str, source: str
) -> tuple[list[np.ndarray], int]:
    """Read an element with list properties; return the face index lists and the new offset.

    Fast path: if every instance has the same list lengths as the first (all triangles, say),
    the element is one fixed-size record array. Otherwise fall back to an instance-by-instance walk.
    """
    if element.count == 0:
        return [], offset
    index_name = _face_index_property(element)
    first_lengths: list[int] = []
    cursor = offset
    try:
        for prop in element.properties:  # walk instance 0 to learn its list lengths
            if prop.count_dtype is None:
                cursor += np.dtype(prop.dtype).itemsize
                continue
            length = _list_length(data, cursor, byte_order + prop.count_dtype, element, source)
            first_lengths.append(length)
            cursor += np.dtype(prop.count_dtype).itemsize + length * np.dtype(prop.dtype).itemsize
    except InputError:
        raise
    except ValueError:  # np.frombuffer past the end of the data
        raise InputError(f"{source}: truncated in the {element.name} element") from None
    fields = []
    lengths_iter = iter(first_lengths)
    for prop in element.properties:
        if prop.count_dtype is None:
            fields.append((prop.name, byte_order + prop.dtype))
        else:
            fields.append((prop.name + "__count", byte_order + prop.count_dtype))
            fields.append((prop.name, byte_order + prop.dtype, (next(lengths_iter),)))
    record = np.dtype(fields)
    needed = element.count * record.itemsize
    if offset + needed <= len(data):
        table = np.frombuffer(data, dtype=record, count=element.count, offset=offset)
        uniform = all(
            np.all(table[p.name + "__count"] == length)
            for p, length in zip([p for p in element.properties if p.count_dtype], first_lengths)
        )
        if uniform:
            polygons = [] if index_name is None else table[index_name].astype(np.int64)
            return polygons, offset + needed
    return _walk_binary_list_element(data, offset, element, byte_order, index_name, source)


def _list_length(data: bytes, offset: int, count_dtype: str, element: _PlyElement, source: str) -> int:
    """The length prefix of one list at ``offset``; ValueError past the end of the data."""
    value = np.frombuffer(data, count_dtype, 1, offset)[0]
    if not (0 <= value < len(data) and value == int(value)):  # else every later row misaligns
        raise InputError(f"{source}: a list in the {element.name} element has an impossible length {value}")
    return int(value)


def _walk_binary_list_element(
    data: bytes, offset: int, element: _PlyElement, byte_order: str, index_name: str | None,
    source: str,
) -> tuple[list[np.ndarray], int]:
    polygons: list[np.ndarray] = []
    try:
        for _ in range(element.count):
            for prop in element.properties:
                if prop.count_dtype is None:
                    offset += np.dtype(prop.dtype).itemsize
                    continue
                length = _list_length(data, offset, byte_order + prop.count_dtype, element, source)
                offset += np.dtype(prop.count_dtype).itemsize
                values = np.frombuffer(data, byte_order + prop.dtype, length, offset)
                offset += length * np.dtype(prop.dtype).itemsize
                if prop.name == index_name:
                    polygons.append(values.astype(np.int64))
    except InputError:
        raise
    except ValueError:  # np.frombuffer past the end of the data
        raise InputError(
            f"{source}: truncated: the {element.name} element ends before its "
            f"{element.count} declared rows"
        ) from None
    if offset > len(data):
        raise InputError(f"{source}: truncated in the {element.name} element")
    return polygons, offset


def _triangulate(polygons, source: str) -> np.ndarray:
    """Fan-triangulate polygons (list of index arrays, or an (m, k) array) into (t, 3) int64."""
    if isinstance(polygons, np.ndarray):
        if polygons.ndim != 2 or polygons.shape[1] < 3:
            raise InputError(f"{source}: PLY faces must have at least 3 vertices")
        if polygons.shape[1] == 3:
            return polygons
        polygons = list(polygons)
    triangles = []
    for polygon in polygons:
        if len(polygon) < 3:
            raise InputError(f"{source}: a PLY face has fewer than 3 vertices")
        for i in range(1, len(polygon) - 1):
            triangles.append((polygon[0], polygon[i], polygon[i + 1]))
    return np.asarray(triangles, dtype=np.int64).reshape(-1, 3)


# ---------------------------------------------------------------------------------------------
# Meshes (PLY with faces, STL, OBJ): sampled uniformly by area
# ---------------------------------------------------------------------------------------------


def _sample_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    source: str,
    mesh_points: int,
    seed: int,
    viewpoint: np.ndarray | None = None,
) -> _RawCloud:
    """Sample ``mesh_points`` points uniformly by area; normals are the face normals.

    vertices : (v, 3) float, file units; faces : (f, 3) int.
    """
    import trimesh  # heavy: keep out of `oring --help`

    faces = np.asarray(faces, dtype=np.int64)
    vertices = np.asarray(vertices, dtype=np.float64)
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise InputError(f"{source}: a face refers to a vertex index outside 0..{len(vertices) - 1}")
    used = vertices[np.unique(faces)] if faces.size else vertices
    if not np.all(np.isfinite(used)):
        raise InputError(f"{source}: mesh has non-finite vertices")
    _check_magnitude(used, source, None, "mesh vertex coordinate")  # before areas overflow
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)
    if not mesh.area > 0.0:
        raise InputError(f"{source}: mesh has zero surface area")
    points, face_index = trimesh.sample.sample_surface(mesh, int(mesh_points), seed=seed)
    normals = np.asarray(mesh.face_normals)[face_index]
    return _RawCloud(points=np.asarray(points), normals=normals, viewpoint=viewpoint)


def _parse_trimesh_file(
    data: bytes, source: str, extension: str, mesh_points: int, seed: int
) -> _RawCloud:
    """STL (ascii or binary) and OBJ through trimesh, then area sampling."""
    import io as stdlib_io
    import trimesh

    try:
        loaded = trimesh.load(
            stdlib_io.BytesIO(data), file_type=extension[1:], force="mesh", process=False
        )
    except Exception as error:  # trimesh raises many types; all mean "unreadable"
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise InputError(f"{source}: not a readable {extension[1:].upper()} mesh ({message})") from None
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3))), dtype=np.int64)
    if vertices.size and (vertices.ndim != 2 or vertices.shape[1] != 3):  # e.g. `v 1 2` lines
        raise InputError(f"{source}: vertices are not x y z triples (shape {vertices.shape})")
    if faces.size == 0:
        if extension == ".obj" and len(vertices) > 0:
            return _RawCloud(points=vertices)  # an OBJ of bare `v` lines is a point cloud
        raise InputError(f"{source}: no faces: not a usable {extension[1:].upper()} mesh")
    if faces.ndim != 2 or faces.shape[1] != 3:  # e.g. `f 1 2` lines: edges, not triangles
        raise InputError(f"{source}: faces are not triangles (shape {faces.shape}): not a usable mesh")
    return _sample_mesh(vertices, faces, source, mesh_points, seed)


# ---------------------------------------------------------------------------------------------
# PCD
# ---------------------------------------------------------------------------------------------

_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
              ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}
#: Largest PCD field COUNT accepted (PCL's widest descriptor, VFH, has 308 components).
_MAX_FIELD_COUNT = 1 << 16
_PCD_KEYWORDS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
                 "POINTS", "DATA")


def _parse_pcd(data: bytes, source: str) -> _RawCloud:
    entries: dict[str, list[str]] = {}
    position = 0
    line_number = 0
    while "DATA" not in entries:
        end = data.find(b"\n", position)
        if end < 0:
            if position >= len(data):
                raise InputError(f"{source}: PCD header has no DATA line")
            end = len(data)
        line = data[position:end].decode("latin-1").strip()
        position = end + 1
        line_number += 1
        if line_number == 1 and not (line.startswith("#") or line.startswith("VERSION")
                                     or line.startswith("FIELDS")):
            raise InputError(f"{source}: not a PCD file (header does not start with VERSION/FIELDS)")
        if not line or line.startswith("#"):
            continue
        words = line.split()
        if words[0] not in _PCD_KEYWORDS:
            raise InputError(f"{source}: line {line_number}: unknown PCD header keyword {words[0]!r}")
        entries[words[0]] = words[1:]
    body_offset = min(position, len(data))

    fields = entries.get("FIELDS")
    if not fields:
        raise InputError(f"{source}: PCD header has no FIELDS")
    n_fields = len(fields)
    sizes = _pcd_ints(entries, "SIZE", n_fields, source)
    types = entries.get("TYPE")
    if types is None or len(types) != n_fields:
        raise InputError(f"{source}: PCD TYPE must list one type per field ({n_fields})")
    counts = _pcd_ints(entries, "COUNT", n_fields, source, default=1)
    width = _pcd_single_int(entries, "WIDTH", source)
    height = _pcd_single_int(entries, "HEIGHT", source, default=1)
    n_points = _pcd_single_int(entries, "POINTS", source, default=width * height)
    if n_points != width * height:
        raise InputError(
            f"{source}: PCD header disagrees with itself: POINTS {n_points} != WIDTH {width} "
            f"x HEIGHT {height}"
        )
    dtypes = []
    for name, size, kind, count in zip(fields, sizes, types, counts):
        code = _PCD_TYPES.get((kind.upper(), size))
        if code is None:
            raise InputError(f"{source}: PCD field {name!r} has unsupported TYPE {kind} SIZE {size}")
        if not 1 <= count <= _MAX_FIELD_COUNT:
            raise InputError(f"{source}: PCD field {name!r} has COUNT {count} (expected 1 to {_MAX_FIELD_COUNT})")
        dtypes.append((name, "<" + code, count))
    for required in ("x", "y", "z"):
        if required not in fields:
            raise InputError(f"{source}: PCD has no {required!r} field")
    viewpoint = None
    if "VIEWPOINT" in entries:
        try:
            pose = [float(v) for v in entries["VIEWPOINT"]]
        except ValueError:
            pose = []
        if len(pose) != 7:
            raise InputError(f"{source}: PCD VIEWPOINT must be 7 numbers (tx ty tz qw qx qy qz)")
        viewpoint = np.array(pose[:3])

    mode = (entries["DATA"] or [""])[0].lower()
    if mode == "ascii":
        columns = _pcd_ascii(data[body_offset:], dtypes, n_points, line_number + 1, source)
    elif mode == "binary":
        columns = _pcd_binary(data[body_offset:], dtypes, n_points, source)
    elif mode == "binary_compressed":
        columns = _pcd_binary_compressed(data[body_offset:], dtypes, n_points, source)
    else:
        raise InputError(f"{source}: unknown PCD DATA mode {mode!r}")

    def first_component(name: str) -> np.ndarray:
        values = _as_float64(columns[name])
        return values[:, 0] if values.ndim == 2 else values

    points = np.column_stack([first_component(c) for c in ("x", "y", "z")])
    normals = None
    if all(c in fields for c in ("normal_x", "normal_y", "normal_z")):
        normals = np.column_stack([first_component(c) for c in ("normal_x", "normal_y", "normal_z")])
    return _RawCloud(points=points, normals=normals, viewpoint=viewpoint)


def _pcd_ints(entries, key, n_fields, source, default=None) -> list[int]:
    if key not in entries:
        if default is None:
            raise InputError(f"{source}: PCD header has no {key}")
        return [default] * n_fields
    try:
        values = [int(v) for v in entries[key]]
    except ValueError:
        raise InputError(f"{source}: PCD {key} must be integers") from None
    if len(values) != n_fields:
        raise InputError(f"{source}: PCD {key} lists {len(values)} values for {n_fields} fields")
    return values


def _pcd_single_int(entries, key, source, default=None) -> int:
    if key not in entries:
        if default is None:
            raise InputError(f"{source}: PCD header has no {key}")
        return default
    words = entries[key]
    value = _count(words[0]) if len(words) == 1 else None
    if value is None:
        raise InputError(f"{source}: PCD {key} must be one non-negative integer")
    return value


def _pcd_ascii(body: bytes, dtypes, n_points: int, first_line: int, source: str) -> dict:
    rows, numbers = _numbered_rows(body, first_line)
    if len(rows) < n_points:
        raise InputError(f"{source}: truncated: header declares {n_points} points, body has {len(rows)}")
    if len(rows) > n_points:
        raise InputError(
            f"{source}: header declares {n_points} points but the body has {len(rows)} rows"
        )
    n_columns = sum(count for _, _, count in dtypes)
    table = _parse_table(rows, numbers, n_columns, source)
    columns, start = {}, 0
    for name, _, count in dtypes:
        columns[name] = table[:, start: start + count] if count > 1 else table[:, start]
        start += count
    return columns


def _pcd_binary(body: bytes, dtypes, n_points: int, source: str) -> dict:
    record = np.dtype([(name, code, (count,)) if count > 1 else (name, code)
                       for name, code, count in dtypes])
    needed = n_points * record.itemsize
    if len(body) < needed:
        raise InputError(
            f"{source}: truncated: header declares {n_points} points ({needed} bytes), "
            f"body has {len(body)} bytes"
        )
    if body[needed:].strip():
        raise InputError(
            f"{source}: header sizes disagree with the body: {n_points} points take {needed} "
            f"bytes but the body has {len(body)}"
        )
    table = np.frombuffer(body, dtype=record, count=n_points)
    return {name: table[name] for name, _, _ in dtypes}


def _pcd_binary_compressed(body: bytes, dtypes, n_points: int, source: str) -> dict:
    """PCL's binary_compressed: two uint32 sizes, then LZF of the fields stored one after another."""
    if len(body) < 8:
        raise InputError(f"{source}: truncated: binary_compressed PCD lacks its size words")
    compressed_size, uncompressed_size = (int(v) for v in np.frombuffer(body, "<u4", 2))
    record_size = sum(np.dtype(code).itemsize * count for _, code, count in dtypes)
    if uncompressed_size != n_points * record_size:
        raise InputError(
            f"{source}: header sizes disagree: {n_points} points take {n_points * record_size} "
            f"bytes but the compressed block says {uncompressed_size}"
        )
    if uncompressed_size > _LZF_MAX_RATIO * compressed_size:  # checked before allocating it
        raise InputError(
            f"{source}: corrupt LZF data in binary_compressed PCD: {compressed_size} compressed "
            f"bytes cannot hold {uncompressed_size}"
        )
    if len(body) - 8 < compressed_size:
        raise InputError(
            f"{source}: truncated: compressed block declares {compressed_size} bytes, "
            f"{len(body) - 8} present"
        )
    raw = _lzf_decompress(body[8: 8 + compressed_size], uncompressed_size, source)
    columns, offset = {}, 0
    for name, code, count in dtypes:  # column-major: all x, then all y, ...
        dtype = np.dtype((code, (count,))) if count > 1 else np.dtype(code)
        columns[name] = np.frombuffer(raw, dtype=dtype, count=n_points, offset=offset)
        offset += n_points * dtype.itemsize
    return columns


#: Most bytes one LZF input byte can stand for: a 3-byte back-reference copies at most 264 bytes.
_LZF_MAX_RATIO = 88


def _lzf_decompress(compressed: bytes, expected_size: int, source: str) -> bytes:
    """Decompress an LZF block of exactly ``expected_size`` bytes, or raise InputError.

    liblzf (C) does it when its binding, package python-lzf (module ``lzf``), is importable; the
    pure-Python decoder, a per-byte loop, stands in for it otherwise.
    """
    try:
        import lzf
    except ImportError:
        lzf = None
    if lzf is None or expected_size == 0:  # liblzf answers None for a zero-size output
        return _lzf_decompress_python(compressed, expected_size, source)
    try:
        # None when the output would exceed expected_size; ValueError on corrupt input.
        output = lzf.decompress(compressed, expected_size)
    except ValueError:
        output = None
    if output is None:
        raise InputError(f"{source}: corrupt LZF data in binary_compressed PCD")
    if len(output) != expected_size:
        raise InputError(
            f"{source}: corrupt or truncated LZF data: {len(output)} of {expected_size} bytes decoded"
        )
    return output


def _lzf_decompress_python(compressed: bytes, expected_size: int, source: str) -> bytes:
    """Decompress an LZF block (liblzf format) of known output size, in pure Python.

    A control byte below 32 starts a literal run of ``ctrl + 1`` bytes; otherwise its top three bits
    are a match length (7 = read one more byte) and the low five plus the next byte an offset back
    into the output. Matches may overlap their own output (run-length), hence the per-byte path.
    """
    output = bytearray(expected_size)
    source_index, output_index = 0, 0
    source_end = len(compressed)
    try:
        while source_index < source_end:
            control = compressed[source_index]
            source_index += 1
            if control < 32:
                length = control + 1
                if source_index + length > source_end or output_index + length > expected_size:
                    raise IndexError
                output[output_index: output_index + length] = compressed[source_index: source_index + length]
                source_index += length
                output_index += length
                continue
            length = control >> 5
            if length == 7:
                length += compressed[source_index]
                source_index += 1
            length += 2
            reference = output_index - ((control & 0x1F) << 8) - compressed[source_index] - 1
            source_index += 1
            if reference < 0 or output_index + length > expected_size:
                raise IndexError
            if output_index - reference >= length:
                output[output_index: output_index + length] = output[reference: reference + length]
            else:  # overlapping copy: repeat the period until the run is filled
                period = output[reference:output_index]
                repeats = -(-length // len(period))
                output[output_index: output_index + length] = (period * repeats)[:length]
            output_index += length
    except IndexError:
        raise InputError(f"{source}: corrupt LZF data in binary_compressed PCD") from None
    if output_index != expected_size:
        raise InputError(
            f"{source}: corrupt or truncated LZF data: {output_index} of {expected_size} bytes decoded"
        )
    return bytes(output)


# ---------------------------------------------------------------------------------------------
# E57 (optional)
# ---------------------------------------------------------------------------------------------


def _parse_e57(source: str) -> _RawCloud:
    try:
        import pye57
    except ImportError:
        raise InputError(
            f"{source}: reading E57 needs the optional package pye57 (pip install pye57)"
        ) from None
    try:
        reader = pye57.E57(source)
        blocks = []
        for index in range(reader.scan_count):
            scan = reader.read_scan(index, transform=True, ignore_missing_fields=True)
            blocks.append(np.column_stack([scan["cartesianX"], scan["cartesianY"], scan["cartesianZ"]]))
    except Exception as error:
        raise InputError(f"{source}: not a readable E57 file ({type(error).__name__})") from None
    if not blocks:
        raise InputError(f"{source}: E57 file has no scans")
    return _RawCloud(points=np.concatenate(blocks), declared_units="m")  # the E57 standard fixes metres


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------


def write_ply(
    path: str | os.PathLike,
    points: np.ndarray,
    normals: np.ndarray | None = None,
    *,
    viewpoint: np.ndarray | None = None,
    comments: Iterable[str] = (),
) -> None:
    """Write a binary little-endian PLY (float64 x y z [nx ny nz]) atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; written whole or not at all.
    points : (n, 3) float, mm
        Finite coordinates.
    normals : (n, 3) float or None
        Optional per-point normals, written as ``nx ny nz``.
    viewpoint : (3,) float or None, mm
        Sensor position, written as ``comment viewpoint X Y Z`` (read back by :func:`read_cloud`).
    comments : iterable of str
        Extra ``comment`` lines, one line each.

    Raises
    ------
    InputError
        Named after the offending argument: wrong shape, non-finite values, a multi-line comment.
    """
    points = _checked_matrix(points, "points")
    columns = [points]
    properties = ["x", "y", "z"]
    if normals is not None:
        normals = _checked_matrix(normals, "normals")
        if normals.shape != points.shape:
            raise InputError(f"normals: expected shape {points.shape} like the points, got {normals.shape}")
        columns.append(normals)
        properties += ["nx", "ny", "nz"]
    lines = ["ply", "format binary_little_endian 1.0"]
    for comment in comments:
        if not isinstance(comment, str) or "\n" in comment or "\r" in comment or not comment.isascii():
            raise InputError(f"comments: each comment must be one line of ASCII text, got {comment!r}")
        lines.append(f"comment {comment}".rstrip())
    if viewpoint is not None:
        position = np.asarray(viewpoint, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise InputError(f"viewpoint: expected three finite numbers, got {viewpoint!r}")
        # repr round-trips float64 exactly.
        lines.append("comment viewpoint " + " ".join(repr(float(v)) for v in position))
    lines.append(f"element vertex {points.shape[0]}")
    lines += [f"property double {name}" for name in properties]
    lines.append("end_header")
    body = np.ascontiguousarray(np.hstack(columns), dtype="<f8").tobytes()
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("ascii") + body)


def _checked_matrix(values: np.ndarray, field: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{field}: not numeric") from None
    if array.ndim != 2 or array.shape[1] != 3:
        raise InputError(f"{field}: expected shape (n, 3), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{field}: contains NaN or infinite values")
    return array
