"""Numeric text tables: XYZ/CSV/TXT/ASC and PTS files, and the row parser ASCII PLY and PCD share.

Values are separated by spaces, tabs, commas or semicolons (a semicolon file's commas are decimal
commas); ``#`` starts a comment; header lines at the top whose first value is not a number are
skipped. Every malformed row is refused with its 1-based line number in the file.
"""

from __future__ import annotations

import numpy as np

from ..files import InputError
from .raw import RawCloud

__all__ = ["numbered_rows", "parse_table", "read_xyz", "read_pts"]


def numbered_rows(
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
    rows, numbers = numbered_rows(data, 1, comment=b"#")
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


def _is_number(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def parse_table(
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


def read_xyz(data: bytes, source: str) -> RawCloud:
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
    table = parse_table(rows, numbers, n_columns, source)
    return RawCloud(points=table[:, :3], normals=table[:, 3:6] if n_columns == 6 else None)


def read_pts(data: bytes, source: str) -> RawCloud:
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
    table = parse_table(rows, numbers, n_columns, source)
    return RawCloud(points=table[:, :3])


