"""Tests of metrology.reading.io: every input format, units, validation and atomic writes.

Fixtures are written by hand into tmp_path (independently of the writer under test) so each
parser is checked against coordinates we know.
"""

from __future__ import annotations

import hashlib
import os
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from metrology.reading.io import (
    MIN_POINTS,
    Cloud,
    InputError,
    atomic_write_bytes,
    atomic_write_text,
    read_cloud,
    write_ply,
)

MUG_PCD = Path("/work/shared/data/table_scene_mug_stereo_textured.pcd")


# ------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------


def cylinder_cloud(n: int = 200, seed: int = 1, radius: float = 40.0) -> tuple[np.ndarray, np.ndarray]:
    """Points on a cylinder around z (mm) and their outward unit normals, shapes (n, 3)."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2.0 * np.pi, n)
    height = rng.uniform(-10.0, 10.0, n)
    points = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), height])
    normals = np.column_stack([np.cos(angle), np.sin(angle), np.zeros(n)])
    return points, normals


def ply_header(fmt: str, n: int, properties: list[str], extra: list[str] = ()) -> bytes:
    lines = ["ply", f"format {fmt} 1.0", *extra, f"element vertex {n}"]
    lines += [f"property {p}" for p in properties]
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode()


def lzf_compress(data: bytes, literal_only: bool = False) -> bytes:
    """A tiny LZF encoder (liblzf format) for building binary_compressed PCD fixtures.

    With ``literal_only`` every byte goes in literal runs (trivially valid LZF). Otherwise a
    greedy search emits back-references (including overlapping ones) wherever 3+ bytes repeat.
    """
    out = bytearray()
    literal = bytearray()

    def flush_literal() -> None:
        for start in range(0, len(literal), 32):
            chunk = literal[start : start + 32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
        literal.clear()

    position = 0
    while position < len(data):
        best_length, best_offset = 0, 0
        if not literal_only:
            for candidate in range(max(0, position - 8191), position):
                length = 0
                while (
                    length < 264
                    and position + length < len(data)
                    and data[candidate + length] == data[position + length]
                ):
                    length += 1
                if length > best_length:
                    best_length, best_offset = length, position - candidate - 1
        if best_length >= 3:
            flush_literal()
            length_code = best_length - 2
            if length_code < 7:
                out.append((length_code << 5) | (best_offset >> 8))
            else:
                out.append((7 << 5) | (best_offset >> 8))
                out.append(length_code - 7)
            out.append(best_offset & 0xFF)
            position += best_length
        else:
            literal.append(data[position])
            position += 1
    flush_literal()
    return bytes(out)


def pcd_header(fields, sizes, types, n, mode, viewpoint="0 0 0 1 0 0 0", width=None) -> bytes:
    lines = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS " + " ".join(fields),
        "SIZE " + " ".join(map(str, sizes)),
        "TYPE " + " ".join(types),
        "COUNT " + " ".join("1" for _ in fields),
        f"WIDTH {n if width is None else width}",
        "HEIGHT 1",
    ]
    if viewpoint is not None:
        lines.append(f"VIEWPOINT {viewpoint}")
    lines += [f"POINTS {n}", f"DATA {mode}"]
    return ("\n".join(lines) + "\n").encode()


def box_mesh() -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box 2 x 4 x 6 centred at the origin: (8, 3) vertices, (12, 3) outward faces."""
    vertices = np.array([[x, y, z] for x in (-1, 1) for y in (-2, 2) for z in (-3, 3)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = []
    for a, b, c, d in quads:
        faces += [(a, b, c), (a, c, d)]
    faces = np.array(faces)
    # Orient every face outward (normal along the face centre's direction).
    for i, (a, b, c) in enumerate(faces):
        normal = np.cross(vertices[b] - vertices[a], vertices[c] - vertices[a])
        if normal @ vertices[[a, b, c]].mean(axis=0) < 0:
            faces[i] = (a, c, b)
    return vertices, faces


def assert_on_box_surface(cloud: Cloud) -> None:
    half = np.array([1.0, 2.0, 3.0])
    scaled = np.abs(cloud.points) / half
    assert np.all(scaled <= 1 + 1e-9)
    assert np.allclose(scaled.max(axis=1), 1.0)
    # Face normals of a box are the axis of the face each point lies on.
    axis = np.argmax(scaled, axis=1)
    expected = np.zeros_like(cloud.points)
    expected[np.arange(len(axis)), axis] = np.sign(cloud.points[np.arange(len(axis)), axis])
    assert np.allclose(cloud.normals, expected)


# ------------------------------------------------------------------------------------------
# PLY
# ------------------------------------------------------------------------------------------


def test_write_ply_round_trip_is_exact_and_deterministic(tmp_path):
    points, normals = cylinder_cloud()
    target = tmp_path / "scan.ply"
    write_ply(target, points, normals, viewpoint=[0.5, -1.25, 300.0], comments=["made by a test"])
    first_bytes = target.read_bytes()
    cloud = read_cloud(target)
    np.testing.assert_array_equal(cloud.points, points)
    np.testing.assert_allclose(cloud.normals, normals, atol=1e-15)
    np.testing.assert_array_equal(cloud.viewpoint, [0.5, -1.25, 300.0])
    assert cloud.source == str(target)
    assert cloud.sha256 == hashlib.sha256(first_bytes).hexdigest()
    assert b"comment made by a test" in first_bytes
    write_ply(target, points, normals, viewpoint=[0.5, -1.25, 300.0], comments=["made by a test"])
    assert target.read_bytes() == first_bytes


def test_cloud_is_immutable(tmp_path):
    points, _ = cylinder_cloud()
    write_ply(tmp_path / "a.ply", points)
    cloud = read_cloud(tmp_path / "a.ply")
    assert cloud.normals is None and cloud.viewpoint is None
    assert len(cloud) == cloud.n_points == len(points)
    with pytest.raises(ValueError):
        cloud.points[0, 0] = 1.0
    with pytest.raises(AttributeError):
        cloud.points = points  # type: ignore[misc]


def test_ascii_ply_with_extra_properties_and_elements(tmp_path):
    points, normals = cylinder_cloud(n=60)
    # A camera element declared before the vertices: its one row comes first and is skipped.
    header = "\n".join(
        [
            "ply",
            "format ascii 1.0",
            "comment viewpoint 1 2 3",
            "obj_info from a test",
            "element camera 1",
            "property float focal",
            f"element vertex {len(points)}",
            "property float x",
            "property float y",
            "property float z",
            "property uchar red",
            "property float nx",
            "property float ny",
            "property float nz",
            "end_header",
            "",
        ]
    ).encode()
    rows = ["35.0"] + [
        f"{p[0]:.6f} {p[1]:.6f} {p[2]:.6f} 200 {n[0]:.6f} {n[1]:.6f} {n[2]:.6f}"
        for p, n in zip(points, normals)
    ]
    path = tmp_path / "hand.ply"
    path.write_bytes(header + ("\n".join(rows) + "\n").encode())
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.points, points, atol=1e-6)
    np.testing.assert_allclose(cloud.normals, normals, atol=1e-5)
    np.testing.assert_array_equal(cloud.viewpoint, [1.0, 2.0, 3.0])


def test_big_endian_binary_ply_with_extra_property(tmp_path):
    points, _ = cylinder_cloud(n=80)
    record = np.dtype([("x", ">f4"), ("y", ">f4"), ("z", ">f4"), ("quality", ">i4")])
    table = np.zeros(len(points), record)
    table["x"], table["y"], table["z"] = points.T
    table["quality"] = 7
    path = tmp_path / "be.ply"
    path.write_bytes(
        ply_header("binary_big_endian", len(points), ["float x", "float y", "float z", "int quality"])
        + table.tobytes()
    )
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.points, points.astype(np.float32), rtol=0, atol=0)


@pytest.mark.parametrize(
    "fmt, code",
    [("binary_little_endian", "<f8"), ("binary_big_endian", ">f4"), ("binary_little_endian", "<f4")],
)
def test_a_binary_ply_read_in_chunks_is_the_file_read_whole(tmp_path, monkeypatch, fmt, code):
    # read_cloud streams a plain binary PLY a chunk at a time; cut into chunks of 7 rows here (a chunk's
    # end inside the body, a short last chunk), it must give the arrays and the sha256 of the whole read.
    import metrology.reading.formats.ply as ply_format

    points, normals = cylinder_cloud(n=250)
    points[3] = np.nan  # a row the cleaning drops
    names = ["x", "y", "z", "nx", "ny", "nz"]
    record = np.dtype([(name, code) for name in names] + [("quality", code[0] + "i2")])
    table = np.zeros(len(points), record)
    for column, name in enumerate(names):
        table[name] = (points if column < 3 else normals)[:, column % 3]
    kind = "double" if code.endswith("8") else "float"
    data = ply_header(fmt, len(points), [f"{kind} {name}" for name in names] + ["short quality"])
    path = tmp_path / "chunks.ply"
    path.write_bytes(data + table.tobytes())
    whole = ply_format.read_ply(path.read_bytes(), str(path), 1, 0)
    monkeypatch.setattr(ply_format, "_CHUNK_BYTES", 7 * record.itemsize)
    streamed, sha256 = ply_format.read_binary_ply_file(str(path), path.stat().st_size)
    np.testing.assert_array_equal(streamed.points, whole.points)
    np.testing.assert_array_equal(streamed.normals, whole.normals)
    assert sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    cloud = read_cloud(path)
    assert cloud.sha256 == sha256 and cloud.dropped_nonfinite_rows == 1 and cloud.n_points == 249
    # One byte more than the header declares: not the plain layout, read whole (and refused by name).
    path.write_bytes(data + table.tobytes() + b"\x00")
    assert ply_format.read_binary_ply_file(str(path), path.stat().st_size) is None
    with pytest.raises(InputError, match="chunks.ply: header sizes disagree with the body"):
        read_cloud(path)


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian"])
def test_ply_mesh_is_sampled_by_area_deterministically(tmp_path, fmt):
    vertices, faces = box_mesh()
    header = ply_header(fmt, len(vertices), ["float x", "float y", "float z"])
    header = header.replace(
        b"end_header",
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header".encode(),
    )
    if fmt == "ascii":
        body = "".join(f"{v[0]} {v[1]} {v[2]}\n" for v in vertices)
        body += "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)
        data = header + body.encode()
    else:
        face_records = np.zeros(len(faces), [("n", "u1"), ("i", "<i4", (3,))])
        face_records["n"] = 3
        face_records["i"] = faces
        data = header + vertices.astype("<f4").tobytes() + face_records.tobytes()
    path = tmp_path / "box.ply"
    path.write_bytes(data)
    cloud = read_cloud(path, mesh_points=3000, seed=4)
    assert cloud.n_points == 3000
    assert_on_box_surface(cloud)
    # Uniform by area: the two 4 x 6 faces (x = +-1) hold 24*2/88 of the area.
    share = np.mean(np.isclose(np.abs(cloud.points[:, 0]), 1.0))
    assert abs(share - 48 / 88) < 0.05
    again = read_cloud(path, mesh_points=3000, seed=4)
    np.testing.assert_array_equal(again.points, cloud.points)
    other = read_cloud(path, mesh_points=3000, seed=5)
    assert not np.array_equal(other.points, cloud.points)


def test_binary_ply_with_mixed_polygons_and_face_properties(tmp_path):
    vertices, _ = box_mesh()
    # The box as quads, except one side split into two triangles; each face carries a flag.
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4)]
    polygons = quads + [(1, 5, 7), (1, 7, 3)]
    face_bytes = b"".join(struct.pack(f"<B{len(p)}iB", len(p), *p, 1) for p in polygons)
    header = ply_header("binary_little_endian", len(vertices), ["double x", "double y", "double z"])
    header = header.replace(
        b"end_header",
        (
            f"element face {len(polygons)}\nproperty list uchar int vertex_indices\n"
            "property uchar flag\nend_header"
        ).encode(),
    )
    path = tmp_path / "mixed.ply"
    path.write_bytes(header + vertices.astype("<f8").tobytes() + face_bytes)
    cloud = read_cloud(path, mesh_points=1000, seed=0)
    scaled = np.abs(cloud.points) / [1.0, 2.0, 3.0]
    assert np.allclose(scaled.max(axis=1), 1.0)
    # Every side of the box is sampled, the two-triangle one included.
    sides = {(int(a), int(np.sign(cloud.points[i, a]))) for i, a in enumerate(np.argmax(scaled, axis=1))}
    assert len(sides) == 6
    path.write_bytes(header + vertices.astype("<f8").tobytes() + face_bytes[:-3])
    with pytest.raises(InputError, match="truncated"):
        read_cloud(path)


def test_zero_normals_mean_no_normals_and_nan_normals_drop_rows(tmp_path):
    points, normals = cylinder_cloud(n=80)
    path = tmp_path / "n.ply"
    write_ply(path, points, np.zeros_like(points))
    assert read_cloud(path).normals is None
    normals[:5] = np.nan
    rows = "\n".join(" ".join(map(str, np.r_[p, n])) for p, n in zip(points, normals))
    (tmp_path / "n.xyz").write_text(rows)
    cloud = read_cloud(tmp_path / "n.xyz")
    np.testing.assert_allclose(cloud.points, points[5:])
    np.testing.assert_allclose(np.linalg.norm(cloud.normals, axis=1), 1.0)


def test_million_point_binary_ply_loads_whole(tmp_path):
    # Load speed is measured in bench/fit.py; here: a big binary body is read completely and exactly.
    rng = np.random.default_rng(0)
    points = rng.normal(size=(1_000_000, 3)).astype("<f4")
    path = tmp_path / "big.ply"
    path.write_bytes(
        ply_header("binary_little_endian", len(points), ["float x", "float y", "float z"]) + points.tobytes()
    )
    cloud = read_cloud(path)
    assert cloud.n_points == 1_000_000
    np.testing.assert_array_equal(cloud.points[[0, 499_999, -1]], points[[0, 499_999, -1]].astype(np.float64))


# ------------------------------------------------------------------------------------------
# Units
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("units, factor", [("mm", 1.0), ("m", 1000.0), ("in", 25.4)])
def test_units_scale_points_and_viewpoint_not_normals(tmp_path, units, factor):
    points, normals = cylinder_cloud()
    path = tmp_path / "u.ply"
    write_ply(path, points / 1000.0, normals, viewpoint=[0.0, 0.0, 0.5])
    cloud = read_cloud(path, units=units)
    np.testing.assert_allclose(cloud.points, points / 1000.0 * factor, rtol=1e-12)
    np.testing.assert_allclose(cloud.viewpoint, [0.0, 0.0, 0.5 * factor])
    np.testing.assert_allclose(cloud.normals, normals, atol=1e-15)


# ------------------------------------------------------------------------------------------
# XYZ and PTS
# ------------------------------------------------------------------------------------------


def test_xyz_whitespace_comments_and_normals(tmp_path):
    points, normals = cylinder_cloud(n=55)
    lines = ["# exported by a scanner", ""]
    lines += [f"{p[0]}\t{p[1]}  {p[2]} {n[0]} {n[1]} {n[2]}  # ok" for p, n in zip(points, normals)]
    path = tmp_path / "scan.xyz"
    path.write_text("\n".join(lines) + "\n")
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.points, points)
    np.testing.assert_allclose(cloud.normals, normals, atol=1e-12)


def test_csv_three_columns(tmp_path):
    points, _ = cylinder_cloud(n=60)
    path = tmp_path / "scan.csv"
    path.write_text("\n".join(f"{p[0]},{p[1]},{p[2]}" for p in points))
    cloud = read_cloud(path, units="m")
    np.testing.assert_allclose(cloud.points, points * 1000.0)
    assert cloud.normals is None


def test_pts_with_count_line_and_colour_columns(tmp_path):
    points, _ = cylinder_cloud(n=70)
    lines = [str(len(points))] + [f"{p[0]} {p[1]} {p[2]} -120 10 20 30" for p in points]
    path = tmp_path / "scan.pts"
    path.write_text("\n".join(lines) + "\n")
    np.testing.assert_allclose(read_cloud(path).points, points)


def test_pts_count_that_lies_is_refused(tmp_path):
    points, _ = cylinder_cloud(n=70)
    path = tmp_path / "lies.pts"
    path.write_text("\n".join([str(len(points) + 5)] + [f"{p[0]} {p[1]} {p[2]}" for p in points]))
    with pytest.raises(InputError, match="declares 75 points"):
        read_cloud(path)


# ------------------------------------------------------------------------------------------
# PCD
# ------------------------------------------------------------------------------------------


def test_pcd_ascii_drops_nan_rows_and_reads_viewpoint(tmp_path):
    points, _ = cylinder_cloud(n=60)
    rows = [f"{p[0]} {p[1]} {p[2]}" for p in points] + ["nan nan nan"] * 4
    path = tmp_path / "a.pcd"
    path.write_bytes(
        pcd_header(
            "x y z".split(), [4, 4, 4], "F F F".split(), len(rows), "ascii", viewpoint="0.1 0.2 0.3 1 0 0 0"
        )
        + ("\n".join(rows) + "\n").encode()
    )
    cloud = read_cloud(path, units="m")
    np.testing.assert_allclose(cloud.points, points * 1000.0)
    np.testing.assert_allclose(cloud.viewpoint, [100.0, 200.0, 300.0])


def test_pcd_binary_with_normals_and_padding_field(tmp_path):
    points, normals = cylinder_cloud(n=90)
    fields = ["x", "y", "z", "rgb", "normal_x", "normal_y", "normal_z", "curvature"]
    record = np.dtype([(f, "<f4") for f in fields])
    table = np.zeros(len(points), record)
    table["x"], table["y"], table["z"] = points.T
    table["normal_x"], table["normal_y"], table["normal_z"] = normals.T
    path = tmp_path / "b.pcd"
    path.write_bytes(pcd_header(fields, [4] * 8, ["F"] * 8, len(points), "binary") + table.tobytes())
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.points, points.astype(np.float32))
    np.testing.assert_allclose(cloud.normals, normals, atol=1e-6)
    assert cloud.viewpoint is None  # PCL's default VIEWPOINT 0 0 0 1 0 0 0 is no evidence (SPEC §3)


@pytest.mark.parametrize("literal_only", [True, False])
def test_pcd_binary_compressed(tmp_path, literal_only):
    points, _ = cylinder_cloud(n=64)
    points[:, 2] = np.round(points[:, 2])  # repeated bytes, so the encoder emits back-references
    points[10:20] = np.nan  # organised clouds carry NaNs
    columns = b"".join(points[:, i].astype("<f4").tobytes() for i in range(3))  # field-major
    compressed = lzf_compress(columns, literal_only=literal_only)
    if not literal_only:
        assert len(compressed) < len(columns)
    body = struct.pack("<II", len(compressed), len(columns)) + compressed
    path = tmp_path / "c.pcd"
    path.write_bytes(
        pcd_header("x y z".split(), [4, 4, 4], "F F F".split(), len(points), "binary_compressed") + body
    )
    cloud = read_cloud(path)
    finite = np.isfinite(points).all(axis=1)
    np.testing.assert_allclose(cloud.points, points[finite].astype(np.float32))


def test_real_organised_pcd_in_metres():
    if not MUG_PCD.exists():
        pytest.skip("shared data folder not present")
    cloud = read_cloud(MUG_PCD, units="m")
    # 640 x 480 organised, with NaN where the stereo camera saw nothing.
    assert 50_000 < cloud.n_points < 640 * 480
    extent = cloud.points.max(axis=0) - cloud.points.min(axis=0)
    assert np.all(extent > 100.0) and np.all(extent < 5000.0)  # a table scene: 0.1 m .. 5 m
    assert 300.0 < cloud.points[:, 2].min() and cloud.points[:, 2].max() < 5000.0
    np.testing.assert_array_equal(cloud.viewpoint, [0.0, 0.0, 0.0])
    raw = read_cloud(MUG_PCD)  # read as mm: the same numbers, a thousand times smaller
    np.testing.assert_allclose(raw.points * 1000.0, cloud.points)


# ------------------------------------------------------------------------------------------
# STL and OBJ meshes
# ------------------------------------------------------------------------------------------


def write_stl_ascii(path: Path, vertices, faces) -> None:
    lines = ["solid box"]
    for face in faces:
        lines += ["facet normal 0 0 0", "outer loop"]
        lines += [f"vertex {v[0]} {v[1]} {v[2]}" for v in vertices[face]]
        lines += ["endloop", "endfacet"]
    lines.append("endsolid box")
    path.write_text("\n".join(lines) + "\n")


def write_stl_binary(path: Path, vertices, faces) -> None:
    chunks = [b"binary stl".ljust(80, b" "), struct.pack("<I", len(faces))]
    for face in faces:
        chunks.append(struct.pack("<12fH", 0, 0, 0, *vertices[face].ravel(), 0))
    path.write_bytes(b"".join(chunks))


def write_obj(path: Path, vertices, faces) -> None:
    lines = ["# box"] + [f"v {v[0]} {v[1]} {v[2]}" for v in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    "name, writer",
    [
        ("box.stl", write_stl_ascii),
        ("box_binary.stl", write_stl_binary),
        ("box.obj", write_obj),
    ],
)
def test_meshes_are_sampled_deterministically(tmp_path, name, writer):
    vertices, faces = box_mesh()
    path = tmp_path / name
    writer(path, vertices, faces)
    cloud = read_cloud(path, mesh_points=2000, seed=11)
    assert cloud.n_points == 2000
    assert_on_box_surface(cloud)
    np.testing.assert_array_equal(read_cloud(path, mesh_points=2000, seed=11).points, cloud.points)
    assert not np.array_equal(read_cloud(path, mesh_points=2000, seed=12).points, cloud.points)
    in_metres = read_cloud(path, units="m", mesh_points=2000, seed=11)
    np.testing.assert_allclose(in_metres.points, cloud.points * 1000.0)


# ------------------------------------------------------------------------------------------
# Validation: every bad input is an InputError naming the file, on one line
# ------------------------------------------------------------------------------------------


def _good_ply_bytes(n: int = 100) -> bytes:
    points, _ = cylinder_cloud(n=n)
    return (
        ply_header("binary_little_endian", n, ["float x", "float y", "float z"])
        + points.astype("<f4").tobytes()
    )


def _bad_inputs(tmp_path: Path) -> dict[str, tuple[Path, str, dict]]:
    """name -> (path, expected message fragment, read_cloud kwargs)."""
    cases = {}

    def make(name, data, fragment, **kwargs):
        path = tmp_path / name
        if data is not None:
            path.write_bytes(data)
        cases[name] = (path, fragment, kwargs)

    make("missing.ply", None, "no such file")
    (tmp_path / "folder.ply").mkdir()
    cases["folder.ply"] = (tmp_path / "folder.ply", "directory", {})
    make("empty.ply", b"", "empty file")
    make("scan.docx", b"PK\x03\x04 something", "unknown point-cloud format")
    make("garbage.ply", b"hello world\n1 2 3\n", "not a PLY")
    make("noend.ply", b"ply\nformat ascii 1.0\nelement vertex 3\n", "end_header")
    good = _good_ply_bytes()
    make("truncated.ply", good[:-50], "truncated")
    make("lying.ply", good.replace(b"element vertex 100", b"element vertex 60"), "disagree")
    make("badnumber.xyz", b"1 2 3\n4 5 six\n", "line 2: malformed number")
    make("ragged.xyz", b"1 2 3\n4 5\n", "line 2: expected 3 values")
    points, _ = cylinder_cloud(n=60)
    nan_rows = "\n".join("nan nan nan" for _ in range(60)).encode()
    make(
        "allnan.pcd",
        pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 60, "ascii") + nan_rows,
        "no finite points",
    )
    few = "\n".join(f"{p[0]} {p[1]} {p[2]}" for p in points[: MIN_POINTS - 1]).encode()
    make("few.xyz", few, f"only {MIN_POINTS - 1} finite points")
    t = np.linspace(0, 1, 80)
    make("line.xyz", "\n".join(f"{2 * s} {3 * s} {s}" for s in t).encode(), "line")
    grid = [(x, y, 0.0) for x in range(9) for y in range(9)]
    make("plane.xyz", "\n".join(f"{x} {y} {2 * x - y + 5}" for x, y, _ in grid).encode(), "plane")
    make("units.ply", good, "unknown units", units="ft")
    make(
        "points.pcd",
        pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 60, "ascii", width=50) + nan_rows,
        "POINTS 60",
    )
    corrupt = struct.pack("<II", 4, 720) + bytes([0xE0, 0xFF, 0xFF, 0x00])
    make(
        "corrupt.pcd",
        pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 60, "binary_compressed") + corrupt,
        "LZF",
    )
    make("empty_mesh.stl", b"solid nothing\nendsolid nothing\n", ".stl")
    return cases


def test_every_bad_input_names_the_file(tmp_path):
    for name, (path, fragment, kwargs) in _bad_inputs(tmp_path).items():
        with pytest.raises(InputError) as caught:
            read_cloud(path, **kwargs)
        message = str(caught.value)
        assert message.startswith(str(path) + ":"), (name, message)
        assert "\n" not in message, (name, message)
        assert fragment in message, (name, message)


def test_input_error_is_a_value_error_and_given_path_kept(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "inner.ply").write_bytes(b"")
    with pytest.raises(ValueError, match=r"^inner\.ply: empty file$"):
        read_cloud("inner.ply")


def test_e57_without_pye57_is_a_clear_error(tmp_path):
    path = tmp_path / "scan.e57"
    path.write_bytes(b"ASTM-E57" + bytes(100))
    try:
        import pye57  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match=r"scan\.e57: .*pye57"):
            read_cloud(path)
    else:
        with pytest.raises(InputError, match=r"scan\.e57: "):
            read_cloud(path)


def test_write_ply_refuses_bad_arrays_by_field_name(tmp_path):
    with pytest.raises(InputError, match=r"^points: "):
        write_ply(tmp_path / "x.ply", np.zeros((5, 2)))
    with pytest.raises(InputError, match=r"^normals: "):
        write_ply(tmp_path / "x.ply", np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(InputError, match=r"^viewpoint: "):
        write_ply(tmp_path / "x.ply", np.zeros((5, 3)), viewpoint=[np.nan, 0, 0])
    with pytest.raises(InputError, match=r"^comments: "):
        write_ply(tmp_path / "x.ply", np.zeros((5, 3)), comments=["two\nlines"])
    assert not (tmp_path / "x.ply").exists()


# ------------------------------------------------------------------------------------------
# Atomic writes
# ------------------------------------------------------------------------------------------


def test_atomic_write_replaces_whole_file(tmp_path):
    target = tmp_path / "out.json"
    atomic_write_text(target, "old\n")
    atomic_write_text(target, "new\r\n")
    assert target.read_bytes() == b"new\r\n"
    assert sorted(os.listdir(tmp_path)) == ["out.json"]


def test_failed_atomic_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "pose.json"
    atomic_write_bytes(target, b"old content")

    def broken_replace(*args, **kwargs):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", broken_replace)
    # A failed write is an InputError naming the target (SPEC §7: exit 3), not the temporary file.
    with pytest.raises(InputError, match="pose.json: cannot write .disk gone"):
        atomic_write_bytes(target, b"new content")
    points, _ = cylinder_cloud()
    with pytest.raises(InputError, match="pose.json: cannot write .disk gone"):
        write_ply(target, points)
    monkeypatch.undo()
    assert target.read_bytes() == b"old content"
    assert sorted(os.listdir(tmp_path)) == ["pose.json"]


def test_failed_fsync_leaves_old_file(tmp_path, monkeypatch):
    target = tmp_path / "path.csv"
    target.write_bytes(b"keep me")
    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError("io error")))
    with pytest.raises(InputError, match="path.csv: cannot write .io error"):
        atomic_write_text(target, "half")
    monkeypatch.undo()
    assert target.read_bytes() == b"keep me"
    assert sorted(os.listdir(tmp_path)) == ["path.csv"]


# ------------------------------------------------------------------------------------------
# Scanner realities (SPEC §3): handled, not refused
# ------------------------------------------------------------------------------------------


def write_xyz(path: Path, points: np.ndarray, header: str = "", separator: str = " ") -> Path:
    rows = [separator.join(repr(float(v)) for v in p) for p in points]
    path.write_text(header + "\n".join(rows) + "\n")
    return path


def test_zero_rows_are_dropped_and_counted(tmp_path):
    points, normals = cylinder_cloud(n=400)
    with_zeros = points.copy()
    with_zeros[::5] = 0.0  # 20 % "no return" rows
    path = tmp_path / "zeros.ply"
    write_ply(path, with_zeros, normals)
    cloud = read_cloud(path)
    kept = np.arange(400) % 5 != 0
    assert cloud.dropped_zero_rows == 80
    np.testing.assert_array_equal(cloud.points, points[kept])
    np.testing.assert_allclose(cloud.normals, normals[kept], atol=1e-15)
    assert cloud.collapsed_duplicates == 0 and cloud.dropped_nonfinite_rows == 0


def test_a_point_with_one_zero_coordinate_is_kept(tmp_path):
    points, _ = cylinder_cloud(n=100)
    points[0] = [0.0, 40.0, 0.0]  # on the cylinder: only all three zero is the marker
    cloud = read_cloud(write_xyz(tmp_path / "a.xyz", points))
    assert cloud.dropped_zero_rows == 0 and cloud.n_points == 100


def test_all_zero_rows_is_a_clear_error(tmp_path):
    path = write_xyz(tmp_path / "dark.xyz", np.zeros((100, 3)))
    with pytest.raises(InputError, match=r"^.*dark\.xyz: all 100 finite rows are \(0, 0, 0\)"):
        read_cloud(path)


def test_too_few_points_after_dropping_says_what_was_dropped(tmp_path):
    points, _ = cylinder_cloud(n=40)
    path = write_xyz(tmp_path / "few.xyz", np.vstack([points, points, np.zeros((30, 3))]))
    with pytest.raises(
        InputError,
        match=r"only 40 finite points \(after dropping 30 \(0, 0, 0\) "
        r"rows and 40 duplicates\)",
    ):
        read_cloud(path)


def test_exact_duplicates_collapse_keeping_the_first_in_file_order(tmp_path):
    points, normals = cylinder_cloud(n=100)
    order = np.random.default_rng(3).permutation(200) % 100  # every point twice, shuffled
    doubled_normals = normals[order].copy()
    second = np.zeros(200, bool)
    seen: set[int] = set()
    for row, index in enumerate(order):
        second[row] = index in seen
        seen.add(index)
    doubled_normals[second] *= -1.0  # the later copy's normal differs: the first one must win
    path = tmp_path / "twice.ply"
    write_ply(path, points[order], doubled_normals)
    cloud = read_cloud(path)
    assert cloud.collapsed_duplicates == 100
    np.testing.assert_array_equal(cloud.points, points[order][~second])
    np.testing.assert_allclose(cloud.normals, normals[order][~second], atol=1e-15)


def test_duplicates_count_negative_zero_as_zero_and_keep_near_duplicates(tmp_path):
    points, _ = cylinder_cloud(n=100)
    points[:, 2] = np.where(np.arange(100) < 10, 0.0, points[:, 2])
    signed = points[:10].copy()
    signed[:, 2] = -0.0
    near = points[10:20].copy()
    near[:, 0] = np.nextafter(near[:, 0], np.inf)  # one ulp apart: a different point
    cloud = read_cloud(write_xyz(tmp_path / "d.xyz", np.vstack([points, signed, near])))
    assert cloud.collapsed_duplicates == 10
    assert cloud.n_points == 110


def test_zero_rows_and_duplicates_do_not_break_the_fit(tmp_path):
    from metrology.fitting.fit import fit_cylinder

    rng = np.random.default_rng(5)
    points, _ = cylinder_cloud(n=3000, radius=39.8)
    points += rng.normal(0.0, 0.005, points.shape)
    scan = np.vstack([points, points])  # every point duplicated ...
    scan[rng.random(len(scan)) < 0.2] = 0.0  # ... and 20 % no-return rows
    cloud = read_cloud(write_xyz(tmp_path / "real.xyz", scan))
    fit = fit_cylinder(cloud, nominal_radius_mm=39.8, seed=0)
    assert abs(fit.cylinder.radius - 39.8) < 0.005


@pytest.mark.parametrize(
    "declaration, factor",
    [
        ("comment units m", 1000.0),
        ("comment units mm", 1.0),
        ("comment units in", 25.4),
        ("obj_info units m", 1000.0),
        ("comment units: inches", 25.4),
    ],
)
def test_ply_declared_units_are_honoured(tmp_path, declaration, factor):
    points, _ = cylinder_cloud()
    path = tmp_path / "declared.ply"
    path.write_bytes(
        ply_header(
            "binary_little_endian", len(points), ["double x", "double y", "double z"], extra=[declaration]
        )
        + points.astype("<f8").tobytes()
    )
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.points, points * factor, rtol=1e-12)
    assert cloud.declared_units == cloud.file_units == {1000.0: "m", 1.0: "mm", 25.4: "in"}[factor]
    # Asking for the same unit explicitly changes nothing.
    np.testing.assert_array_equal(read_cloud(path, units=cloud.file_units).points, cloud.points)


def test_units_default_to_mm_when_the_file_is_silent(tmp_path):
    points, _ = cylinder_cloud()
    path = tmp_path / "silent.ply"
    write_ply(path, points, comments=["units are written in the job sheet"])  # free text
    cloud = read_cloud(path)
    assert cloud.declared_units is None and cloud.file_units == "mm"
    np.testing.assert_array_equal(cloud.points, points)


def test_explicit_units_contradicting_the_file_are_refused_naming_both(tmp_path):
    points, _ = cylinder_cloud()
    path = tmp_path / "metres.ply"
    write_ply(path, points / 1000.0, comments=["units m"])
    with pytest.raises(InputError) as caught:
        read_cloud(path, units="mm")
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and "'mm'" in message and "'m'" in message


@pytest.mark.parametrize(
    "comments, fragment",
    [
        (["units furlong"], "unknown units 'furlong'"),
        (["units m", "units mm"], "declares units 'mm' after 'm'"),
    ],
)
def test_bad_unit_declarations_are_refused(tmp_path, comments, fragment):
    points, _ = cylinder_cloud()
    path = tmp_path / "bad_units.ply"
    write_ply(path, points, comments=comments)
    with pytest.raises(InputError, match=rf"^{path}: line \d+: {fragment}"):
        read_cloud(path)


@pytest.mark.parametrize(
    "name, header, separator",
    [
        ("comma_header.csv", "x,y,z\n", ","),
        ("upper_header.xyz", "X Y Z\n", " "),
        ("cloudcompare.txt", "//X Y Z\n", " "),
        ("comment_header.xyz", "# scanner export\n#x y z\n", " "),
        ("two_headers.csv", "scan 17 of part A\nx,y,z\n", ","),
        ("semicolon.csv", "x;y;z\n", ";"),
    ],
)
def test_text_header_lines_and_separators_are_accepted(tmp_path, name, header, separator):
    points, _ = cylinder_cloud(n=60)
    cloud = read_cloud(write_xyz(tmp_path / name, points, header, separator))
    np.testing.assert_array_equal(cloud.points, points)


def test_semicolon_separated_decimal_commas_are_decimals(tmp_path):
    points, _ = cylinder_cloud(n=60)
    rows = [";".join(f"{v:.6f}".replace(".", ",") for v in p) for p in points]
    path = tmp_path / "european.csv"
    path.write_text("X;Y;Z\n" + "\n".join(rows) + "\n")
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.points, np.round(points, 6), atol=1e-12)


def test_non_numeric_line_in_the_body_is_refused_with_its_line_number(tmp_path):
    points, _ = cylinder_cloud(n=60)
    lines = ["x,y,z"] + [",".join(str(v) for v in p) for p in points]
    lines.insert(31, "x,y,z")  # a second header pasted in the middle: line 32
    path = tmp_path / "pasted.csv"
    path.write_text("\n".join(lines))
    with pytest.raises(InputError, match=rf"^{path}: line 32: malformed number 'x'"):
        read_cloud(path)


def test_only_header_lines_is_a_clear_error(tmp_path):
    path = tmp_path / "header_only.csv"
    path.write_text("x,y,z\nnx,ny,nz\n")
    with pytest.raises(InputError, match=r"header_only\.csv: no data rows \(2 header lines"):
        read_cloud(path)


@pytest.mark.parametrize("value, units", [(1e300, "mm"), (2e9, "mm"), (2e6, "m")])
def test_absurd_coordinates_are_refused(tmp_path, value, units):
    points, _ = cylinder_cloud(n=200)
    points[:10] = value  # ten points at an absurd distance
    path = write_xyz(tmp_path / "absurd.xyz", points)
    with pytest.raises(InputError, match=rf"^{path}: coordinate .* is beyond ±1e\+09 mm"):
        read_cloud(path, units=units)


def test_a_part_far_from_the_origin_reads_exactly(tmp_path):
    points, _ = cylinder_cloud(n=200)
    far = points + np.array([1e6, -1e6, 1e6])
    cloud = read_cloud(write_xyz(tmp_path / "far.xyz", far))
    np.testing.assert_array_equal(cloud.points, far)


def test_mesh_with_absurd_vertices_is_refused(tmp_path):
    vertices, faces = box_mesh()
    path = tmp_path / "huge.stl"
    write_stl_binary(path, vertices * 1e30, faces)  # float32 STL: 1e30 still fits
    with pytest.raises(InputError, match=rf"^{path}: mesh vertex coordinate .* is beyond"):
        read_cloud(path)


def test_cloud_reading_records_default_to_nothing_dropped():
    points, _ = cylinder_cloud(n=10)
    cloud = Cloud(points=points, normals=None, viewpoint=None, source="x", sha256="0")
    assert (cloud.dropped_zero_rows, cloud.collapsed_duplicates, cloud.dropped_nonfinite_rows) == (0, 0, 0)
    assert cloud.declared_units is None and cloud.file_units == "mm"


@pytest.mark.parametrize("literal_only", [True, False])
def test_liblzf_and_the_python_decoder_agree(literal_only):
    pytest.importorskip("lzf")
    from metrology.reading.formats.pcd import _lzf_decompress, _lzf_decompress_python

    rng = np.random.default_rng(2)
    data = np.round(rng.normal(0, 3, 3000)).astype("<f4").tobytes()
    compressed = lzf_compress(data, literal_only=literal_only)
    assert _lzf_decompress(compressed, len(data), "x") == data
    assert _lzf_decompress_python(compressed, len(data), "x") == data
    for corrupt in (compressed[:-3], b"\xe0\xff\xff\x00" + compressed):
        with pytest.raises(InputError):
            _lzf_decompress(corrupt, len(data), "x")
        with pytest.raises(InputError):
            _lzf_decompress_python(corrupt, len(data), "x")


def test_binary_compressed_pcd_reads_the_same_without_liblzf(tmp_path, monkeypatch):
    points, _ = cylinder_cloud(n=64)
    points[:, 2] = np.round(points[:, 2])
    columns = b"".join(points[:, i].astype("<f4").tobytes() for i in range(3))
    compressed = lzf_compress(columns)
    path = tmp_path / "c.pcd"
    path.write_bytes(
        pcd_header("x y z".split(), [4, 4, 4], "F F F".split(), len(points), "binary_compressed")
        + struct.pack("<II", len(compressed), len(columns))
        + compressed
    )
    with_module = read_cloud(path).points
    monkeypatch.setitem(__import__("sys").modules, "lzf", None)  # import lzf now fails
    np.testing.assert_array_equal(read_cloud(path).points, with_module)
    np.testing.assert_allclose(with_module, points.astype(np.float32))


# ------------------------------------------------------------------------------------------
# Inputs the reader fuzz (tests/test_fuzz_readers.py) found crashing, now clean refusals
# ------------------------------------------------------------------------------------------


def _fuzz_found_inputs() -> list[tuple[str, bytes, str]]:
    """(file name, bytes, expected message fragment) for each input the fuzz found crashing."""
    points, normals = cylinder_cloud(n=60)
    xyz = points.astype("<f4")
    pcd = pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 60, "binary")
    sig_nan = xyz.copy().view("<u4")
    sig_nan[0, 0] = 0x7F800001  # a signalling NaN: casting it to float64 warned on stderr
    ply = ply_header("binary_little_endian", 60, ["float x", "float y", "float z"])
    vertices, faces = box_mesh()
    mesh_header = ply_header("binary_little_endian", 8, ["float x", "float y", "float z"]).replace(
        b"end_header\n", b"element face 12\nproperty list char int vertex_indices\nend_header\n"
    )
    face_rows = b"".join(struct.pack("<b3i", -1 if i == 0 else 3, *f) for i, f in enumerate(faces))
    squeezed = struct.pack("<II", 4, 720) + bytes([0xE0, 0xFF, 0xFF, 0x00])
    return [
        ("huge_count.pcd", pcd.replace(b"COUNT 1 1 1", b"COUNT 1 4294967296 1"), "COUNT 4294967296"),
        ("signalling_nan.pcd", pcd + sig_nan.tobytes(), ""),  # accepted: the NaN row is dropped
        (
            "two_d.obj",
            b"".join(b"v %g %g\n" % (p[0], p[1]) for p in points) + b"f 1 2 3\n",
            "not x y z triples",
        ),
        (
            "twice.ply",
            ply.replace(b"property float z", b"property float z\nproperty float z"),
            "declared twice",
        ),
        (
            "negative_list.ply",
            mesh_header + vertices.astype("<f4").tobytes() + face_rows,
            "impossible length -1",
        ),
        (
            "digits.ply",
            ply.replace(b"element vertex 60", b"element vertex " + b"9" * 5000),
            "malformed element",
        ),
        (
            "superscript.ply",
            ply.replace(b"element vertex 60", "element vertex 6²".encode("latin-1")),
            "malformed element",
        ),
        (
            "ratio.pcd",
            pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 60, "binary_compressed") + squeezed,
            "cannot hold 720",
        ),
    ]


@pytest.mark.parametrize(
    "name, data, fragment", [pytest.param(*case, id=case[0]) for case in _fuzz_found_inputs()]
)
def test_fuzz_found_inputs_read_cleanly(tmp_path, name, data, fragment):
    path = tmp_path / name
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        if not fragment:
            assert read_cloud(path).n_points == 59
            return
        with pytest.raises(InputError) as caught:
            read_cloud(path)
    assert str(caught.value).startswith(f"{path}: ") and fragment in str(caught.value)


def test_a_device_is_refused_not_read_forever():
    # /dev/zero would be read until memory runs out: every reader refuses devices up front.
    from metrology.foundation.files import read_input

    with pytest.raises(InputError, match=r"^/dev/zero: is a device or socket, not a point-cloud file$"):
        read_cloud("/dev/zero")
    with pytest.raises(InputError, match=r"^/dev/null: is a device"):
        read_input("/dev/null", "pose.json")


def test_a_fifo_is_read_like_a_file(tmp_path):
    # A shell's process substitution, `oring scan cylinder <(zcat scan.xyz.gz)`, hands us a pipe.
    import threading

    fifo = tmp_path / "scan.xyz"
    os.mkfifo(fifo)
    rng = np.random.default_rng(0)
    text = "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in rng.normal(size=(200, 3)))
    writer = threading.Thread(target=lambda: fifo.write_text(text))
    writer.start()
    cloud = read_cloud(fifo)
    writer.join()
    assert cloud.n_points == 200


@pytest.mark.parametrize(
    "viewpoint, expected",
    [("0 0 0 1 0 0 0", None), ("0 0 0 0 1 0 0", [0.0, 0.0, 0.0]), ("0 0 5 1 0 0 0", [0.0, 0.0, 5.0])],
)
def test_pcd_default_viewpoint_is_no_viewpoint(tmp_path, viewpoint, expected):
    """PCL's default pose says nothing about the sensor; any other pose's translation is the viewpoint."""
    points, _ = cylinder_cloud(n=60)
    path = tmp_path / "v.pcd"
    path.write_bytes(
        pcd_header("x y z".split(), [4, 4, 4], "F F F".split(), len(points), "binary", viewpoint=viewpoint)
        + points.astype("<f4").tobytes()
    )
    cloud = read_cloud(path)
    if expected is None:
        assert cloud.viewpoint is None
    else:
        np.testing.assert_allclose(cloud.viewpoint, expected)
