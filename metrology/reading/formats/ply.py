"""PLY files, read and written: ascii and binary (either byte order), list properties, faces.

The reader checks every size the header declares against the body, reads a ``comment viewpoint X Y
Z`` line as the sensor position and a ``comment units X`` (or ``obj_info units X``) line as the
file's length unit. A PLY with faces is a mesh and is sampled by area (:mod:`.mesh`). The writer,
beside the reader so the two share one header grammar, writes binary little-endian float64 and
its viewpoint in the comment the reader understands.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from metrology.foundation.files import InputError, atomic_write_bytes, strip_bom
from metrology.reading.formats.mesh import sample_mesh
from metrology.reading.formats.raw import UNITS_TO_MM, RawCloud, as_float64, header_count
from metrology.reading.formats.text import numbered_rows, parse_table

__all__ = ["read_ply", "read_binary_ply_file", "write_ply"]

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
#: The vertex properties read as normals, first match wins: the common spelling, then PCL's.
_NORMAL_PROPERTIES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))

_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}

#: Spellings of the length units a file may declare (PLY ``comment units ...``), by their key in
#: :data:`UNITS_TO_MM`.
_UNIT_NAMES: dict[str, str] = {
    "mm": "mm",
    "millimeter": "mm",
    "millimeters": "mm",
    "millimetre": "mm",
    "millimetres": "mm",
    "m": "m",
    "meter": "m",
    "meters": "m",
    "metre": "m",
    "metres": "m",
    "in": "in",
    "inch": "in",
    "inches": "in",
}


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
    """The header at the start of a PLY file's bytes (its ``end_header`` within the first MiB): format,
    elements and their properties, viewpoint, declared units and where the body starts; an InputError
    naming the line that is wrong."""
    if not data.startswith(b"ply"):
        raise InputError(f"{source}: not a PLY file (it does not start with 'ply')")
    match = re.search(rb"(?:^|\n)end_header[ \t]*\r?\n", data[: 1 << 20])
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
                viewpoint = _ply_viewpoint(words, source, number)
            declared_units = _ply_units(words[1:], declared_units, source, number)
        elif keyword == "obj_info":
            declared_units = _ply_units(words[1:], declared_units, source, number)
        elif keyword == "element":
            count = header_count(words[2]) if len(words) == 3 else None
            if count is None:
                raise InputError(f"{source}: line {number}: malformed element line {line.strip()!r}")
            elements.append((words[1], count, []))
        elif keyword == "property":
            if not elements:
                raise InputError(f"{source}: line {number}: property before any element")
            prop = _ply_property(words, line, source, number)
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


def _ply_viewpoint(words: list[str], source: str, number: int) -> np.ndarray:
    """The sensor position of a ``comment viewpoint X Y Z`` line (its ``words``), mm or file units."""
    try:
        viewpoint = np.array([float(w) for w in words[2:]], dtype=np.float64)
    except ValueError:
        viewpoint = None
    if viewpoint is None or viewpoint.shape != (3,):
        raise InputError(f"{source}: line {number}: malformed 'comment viewpoint X Y Z'")
    return viewpoint


def _ply_property(words: list[str], line: str, source: str, number: int) -> _PlyProperty:
    """The property a ``property TYPE NAME`` or ``property list COUNT_TYPE TYPE NAME`` line declares."""
    if len(words) == 5 and words[1] == "list":
        if words[2] not in _PLY_TYPES or words[3] not in _PLY_TYPES:
            raise InputError(f"{source}: line {number}: unknown PLY type in {line.strip()!r}")
        return _PlyProperty(words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]])
    if len(words) == 3 and words[1] in _PLY_TYPES:
        return _PlyProperty(words[2], _PLY_TYPES[words[1]])
    raise InputError(f"{source}: line {number}: malformed property {line.strip()!r}")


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
        raise InputError(f"{source}: line {number}: declares units {_UNIT_NAMES[name]!r} after {declared!r}")
    return _UNIT_NAMES[name]


def read_ply(data: bytes, source: str, mesh_points: int, seed: int) -> RawCloud:
    """Parse a PLY file's bytes: its vertices, or ``mesh_points`` samples of its faces if it has any.

    Parameters
    ----------
    data : bytes
        The whole file.
    source : str
        The path as given, the start of every error message.
    mesh_points, seed : int
        Sample count and seed of the area sampling of a mesh (:func:`.mesh.sample_mesh`).

    Returns
    -------
    RawCloud
        Points (and normals, the viewpoint, the declared units) in file units; normals are the
        ``nx ny nz`` properties, else ``normal_x normal_y normal_z`` (as PCL writes them).
    """
    # An editor's UTF-8 mark before an ASCII header; every offset below counts from after it.
    data = strip_bom(data)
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
    points = as_float64(np.column_stack([vertices["x"], vertices["y"], vertices["z"]]))
    faces = columns.get("face")
    if faces is not None and len(faces) > 0:
        sampled = sample_mesh(points, faces, source, mesh_points, seed, header.viewpoint)
        return dataclasses.replace(sampled, declared_units=header.declared_units)
    normal_names = next((triple for triple in _NORMAL_PROPERTIES if set(triple) <= names), None)
    normals = None
    if normal_names is not None:
        normals = as_float64(np.column_stack([vertices[name] for name in normal_names]))
    return RawCloud(
        points=points, normals=normals, viewpoint=header.viewpoint, declared_units=header.declared_units
    )


#: Rows of a binary PLY body read per chunk by :func:`read_binary_ply_file` (a few MiB: the body is
#: never held whole beside its columns).
_CHUNK_BYTES = 4 << 20


def read_binary_ply_file(source: str, size: int) -> tuple[RawCloud, str] | None:
    """(RawCloud, hex sha256 of the file) of a plain binary PLY point cloud, read in chunks, or None.

    The common scanner file (binary, one ``vertex`` element of scalar properties, nothing after it):
    its columns are copied chunk by chunk into their float64 arrays and the bytes hashed on the way, so
    the file's bytes are never held whole beside the arrays (:func:`read_ply` reads them whole). The
    arrays and the digest are those :func:`read_ply` and ``hashlib.sha256`` give the whole bytes. Any
    other file (ascii, faces, lists, a byte-order mark, a size that does not match its header) gives
    None: the caller reads it whole, and that reader names whatever is wrong with it.

    Parameters
    ----------
    source : str
        A regular file's path, as given.
    size : int
        Its size in bytes (``os.stat``).
    """
    with open(source, "rb") as handle:
        head = handle.read(min(size, 1 << 20))
        layout = _plain_binary_layout(head, source, size)
        if layout is None:
            return None
        header, vertex, dtype = layout
        hasher = hashlib.sha256(head[: header.body_offset])
        handle.seek(header.body_offset)
        names = {p.name for p in vertex.properties}
        normal_names = next((triple for triple in _NORMAL_PROPERTIES if set(triple) <= names), None)
        points = np.empty((vertex.count, 3))
        normals = None if normal_names is None else np.empty((vertex.count, 3))
        rows = max(1, _CHUNK_BYTES // dtype.itemsize)
        buffer = bytearray(rows * dtype.itemsize)
        for start in range(0, vertex.count, rows):
            chunk = memoryview(buffer)[: min(rows, vertex.count - start) * dtype.itemsize]
            if handle.readinto(chunk) != len(chunk):
                return None  # shorter than it was a moment ago: the whole read names it
            hasher.update(chunk)
            table = np.frombuffer(chunk, dtype=dtype)
            stop = start + table.shape[0]
            with np.errstate(invalid="ignore"):  # as as_float64: a float32 signalling NaN, silently
                for column, name in enumerate(("x", "y", "z")):
                    points[start:stop, column] = table[name]
                for column, name in enumerate(normal_names or ()):
                    normals[start:stop, column] = table[name]
    raw = RawCloud(points, normals, viewpoint=header.viewpoint, declared_units=header.declared_units)
    return raw, hasher.hexdigest()


def _plain_binary_layout(head: bytes, source: str, size: int):
    """(header, vertex element, its record dtype) when ``head`` opens a plain binary point cloud of
    exactly ``size`` bytes (see :func:`read_binary_ply_file`), else None."""
    if not head.startswith(b"ply") or b"end_header" not in head:
        return None
    header = _parse_ply_header(head, source)
    if header.byte_order is None or [e.name for e in header.elements if e.count] != ["vertex"]:
        return None
    vertex = next(e for e in header.elements if e.name == "vertex")
    if vertex.has_lists or not {"x", "y", "z"} <= {p.name for p in vertex.properties}:
        return None
    if any(e.has_lists for e in header.elements):
        return None
    dtype = vertex.scalar_dtype(header.byte_order)
    if header.body_offset + vertex.count * dtype.itemsize != size:
        return None
    return header, vertex, dtype


def _face_index_property(element: _PlyElement) -> str | None:
    for prop in element.properties:
        if prop.count_dtype is not None and prop.name in ("vertex_indices", "vertex_index"):
            return prop.name
    return None


def _read_ply_ascii(data: bytes, header: _PlyHeader, source: str) -> dict:
    """Return ``{"vertex": {name: (n,) array}, "face": (m, 3) int array (if any)}``."""
    # One element instance per non-blank line, in header order.
    rows, numbers = numbered_rows(data[header.body_offset :], header.n_header_lines + 1)
    result: dict = {}
    cursor = 0
    for element in header.elements:
        if cursor + element.count > len(rows):
            raise InputError(
                f"{source}: truncated: header declares {element.count} {element.name} rows, "
                f"body has {max(len(rows) - cursor, 0)}"
            )
        chunk = rows[cursor : cursor + element.count]
        chunk_numbers = numbers[cursor : cursor + element.count]
        cursor += element.count
        if element.name == "vertex":
            table = parse_table(chunk, chunk_numbers, len(element.properties), source)
            result["vertex"] = {p.name: table[:, i] for i, p in enumerate(element.properties)}
        elif element.name == "face" and element.count > 0:
            result["face"] = _ascii_faces(element, chunk, chunk_numbers, source)
    if cursor < len(rows):
        raise InputError(
            f"{source}: header declares {cursor} rows in all but the body has {len(rows)} "
            f"(line {numbers[cursor]} is extra)"
        )
    return result


def _ascii_faces(element: _PlyElement, rows: list[bytes], numbers: list[int], source: str) -> np.ndarray:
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
                values = [int(t) for t in tokens[position + 1 : position + 1 + length]]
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
    data: bytes,
    offset: int,
    element: _PlyElement,
    byte_order: str,
    index_name: str | None,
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
            f"{source}: truncated: the {element.name} element ends before its {element.count} declared rows"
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
