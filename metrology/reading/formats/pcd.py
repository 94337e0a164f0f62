"""PCD (Point Cloud Library) files: ascii, binary and binary_compressed (LZF).

The header's sizes are checked against the body before any array is built. binary_compressed
stores each field's column one after another, LZF-compressed; liblzf decodes it when its binding,
package python-lzf (module ``lzf``), is importable, a pure-Python decoder otherwise.
"""

from __future__ import annotations

import numpy as np

from metrology.foundation.files import InputError, strip_bom
from metrology.reading.formats.raw import RawCloud, as_float64, header_count
from metrology.reading.formats.text import numbered_rows, parse_table

__all__ = ["read_pcd"]

_PCD_TYPES = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
}
#: Largest PCD field COUNT accepted (PCL's widest descriptor, VFH, has 308 components).
_MAX_FIELD_COUNT = 1 << 16
#: The VIEWPOINT PCL writes by default (tx ty tz qw qx qy qz): read as "no viewpoint".
_PCL_DEFAULT_VIEWPOINT = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_PCD_KEYWORDS = (
    "VERSION",
    "FIELDS",
    "SIZE",
    "TYPE",
    "COUNT",
    "WIDTH",
    "HEIGHT",
    "VIEWPOINT",
    "POINTS",
    "DATA",
)


def read_pcd(data: bytes, source: str) -> RawCloud:
    """Parse a PCD file's bytes (DATA ascii, binary or binary_compressed).

    Returns the first component of the ``x y z`` fields as points, of ``normal_x normal_y
    normal_z`` as normals if all three are present, and the VIEWPOINT translation, in file units.
    """
    data = strip_bom(data, source)
    entries, body_offset, line_number = _pcd_header(data, source)
    fields, dtypes, n_points = _pcd_layout(entries, source)
    viewpoint = _pcd_viewpoint(entries, source)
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
        values = as_float64(columns[name])
        return values[:, 0] if values.ndim == 2 else values

    points = np.column_stack([first_component(c) for c in ("x", "y", "z")])
    normals = None
    if all(c in fields for c in ("normal_x", "normal_y", "normal_z")):
        normals = np.column_stack([first_component(c) for c in ("normal_x", "normal_y", "normal_z")])
    return RawCloud(points=points, normals=normals, viewpoint=viewpoint)


def _pcd_header(data: bytes, source: str) -> tuple[dict[str, list[str]], int, int]:
    """(keyword → its words, the body's offset, the DATA line's number) of a PCD header."""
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
        if line_number == 1 and not (
            line.startswith("#") or line.startswith("VERSION") or line.startswith("FIELDS")
        ):
            raise InputError(f"{source}: not a PCD file (header does not start with VERSION/FIELDS)")
        if not line or line.startswith("#"):
            continue
        words = line.split()
        if words[0] not in _PCD_KEYWORDS:
            raise InputError(f"{source}: line {line_number}: unknown PCD header keyword {words[0]!r}")
        entries[words[0]] = words[1:]
    return entries, min(position, len(data)), line_number


def _pcd_layout(entries: dict[str, list[str]], source: str) -> tuple[list[str], list, int]:
    """(field names, the body's (name, dtype, count) fields, number of points) the header declares."""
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
            raise InputError(
                f"{source}: PCD field {name!r} has COUNT {count} (expected 1 to {_MAX_FIELD_COUNT})"
            )
        dtypes.append((name, "<" + code, count))
    for required in ("x", "y", "z"):
        if required not in fields:
            raise InputError(f"{source}: PCD has no {required!r} field")
    return fields, dtypes, n_points


def _pcd_viewpoint(entries: dict[str, list[str]], source: str) -> np.ndarray | None:
    """The sensor position a PCD ``VIEWPOINT`` states (None: none, or PCL's default identity pose)."""
    if "VIEWPOINT" not in entries:
        return None
    try:
        pose = [float(v) for v in entries["VIEWPOINT"]]
    except ValueError:
        pose = []
    if len(pose) != 7:
        raise InputError(f"{source}: PCD VIEWPOINT must be 7 numbers (tx ty tz qw qx qy qz)")
    # PCL writes this identity pose into every file it saves, whether or not a sensor stood at the
    # origin (a part-frame cloud, a merged scan): it is no evidence of where the sensor was.
    if pose != list(_PCL_DEFAULT_VIEWPOINT):
        return np.array(pose[:3])
    return None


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
    value = header_count(words[0]) if len(words) == 1 else None
    if value is None:
        raise InputError(f"{source}: PCD {key} must be one non-negative integer")
    return value


def _pcd_ascii(body: bytes, dtypes, n_points: int, first_line: int, source: str) -> dict:
    rows, numbers = numbered_rows(body, first_line)
    if len(rows) < n_points:
        raise InputError(f"{source}: truncated: header declares {n_points} points, body has {len(rows)}")
    if len(rows) > n_points:
        raise InputError(f"{source}: header declares {n_points} points but the body has {len(rows)} rows")
    n_columns = sum(count for _, _, count in dtypes)
    table = parse_table(rows, numbers, n_columns, source)
    columns, start = {}, 0
    for name, _, count in dtypes:
        columns[name] = table[:, start : start + count] if count > 1 else table[:, start]
        start += count
    return columns


def _pcd_binary(body: bytes, dtypes, n_points: int, source: str) -> dict:
    record = np.dtype([(name, code, (count,)) if count > 1 else (name, code) for name, code, count in dtypes])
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
            f"{source}: truncated: compressed block declares {compressed_size} bytes, {len(body) - 8} present"
        )
    raw = _lzf_decompress(body[8 : 8 + compressed_size], uncompressed_size, source)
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
                output[output_index : output_index + length] = compressed[
                    source_index : source_index + length
                ]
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
                output[output_index : output_index + length] = output[reference : reference + length]
            else:  # overlapping copy: repeat the period until the run is filled
                period = output[reference:output_index]
                repeats = -(-length // len(period))
                output[output_index : output_index + length] = (period * repeats)[:length]
            output_index += length
    except IndexError:
        raise InputError(f"{source}: corrupt LZF data in binary_compressed PCD") from None
    if output_index != expected_size:
        raise InputError(
            f"{source}: corrupt or truncated LZF data: {output_index} of {expected_size} bytes decoded"
        )
    return bytes(output)
