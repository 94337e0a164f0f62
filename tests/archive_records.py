"""Records for the archive's tests and bench: one real `oring assemble` output, varied.

A full fit per record would cost a second each; an archive's behaviour does not depend on where the numbers
came from. So one real record's files (a SAFE assembly of the shipped sample pair) are taken, and each
synthetic record gets its own serial, station and timestamp and its own pose: the real pose's offset and tilt
vectors scaled (d_a, θ and d_b recomputed so the pose reader accepts it), and the record's characteristics
recomputed from that pose with the record's own functions. The page, path.json and moves.csv stay those of the
real record (they name its serial): they are stored and read back as bytes, never interpreted.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from pathlib import Path

from metrology.foundation.files import json_text
from metrology.foundation.profile import load_profile
from planner.archive.revision import revised_characteristics

RECORD_FILES = ("pose.json", "path.json", "moves.csv", "record.json", "record.html")


def read_record_folder(folder: Path) -> dict[str, bytes]:
    return {
        name: (Path(folder) / name).read_bytes() for name in RECORD_FILES if (Path(folder) / name).exists()
    }


def varied_pose(pose: dict, offset_scale: float, tilt_scale: float) -> dict:
    """The pose with its offset and tilt vectors scaled; d_a, θ, d_b consistent with them (as written)."""
    doc = copy.deepcopy(pose)
    offset = [round(v * offset_scale, 6) for v in pose["offset_mm"]]
    tilt = [round(v * tilt_scale, 9) for v in pose["tilt"]]
    d_a = round(math.hypot(*offset), 6)
    theta = round(math.degrees(math.asin(math.hypot(*tilt))), 7)
    doc.update(
        offset_mm=offset,
        tilt=tilt,
        d_a_mm=d_a,
        theta_deg=theta,
        d_b_mm=round(d_a + pose["lever_mm"] * math.sin(math.radians(theta)), 6),
    )
    return doc


def synthetic_files(
    base: dict[str, bytes],
    *,
    serial: str,
    station: str,
    timestamp: str,
    offset_scale: float = 1.0,
    tilt_scale: float = 1.0,
    profile: str | None = None,
) -> dict[str, bytes]:
    """One record's files: ``base`` with this identification and a varied pose (module docstring)."""
    pose = varied_pose(json.loads(base["pose.json"]), offset_scale, tilt_scale)
    pose_bytes = json_text(pose).encode("utf-8")
    record = json.loads(base["record.json"])
    record["identification"].update(serial=serial, station=station, timestamp=timestamp)
    record["pose"].update(
        sha256=hashlib.sha256(pose_bytes).hexdigest(),
        d_a_mm=pose["d_a_mm"],
        theta_deg=pose["theta_deg"],
        d_b_mm=pose["d_b_mm"],
    )
    path = json.loads(base["path.json"])
    record["characteristics"] = revised_characteristics(
        record["characteristics"], pose, path, load_profile(profile), path.get("model", "vector")
    )
    return {**base, "pose.json": pose_bytes, "record.json": json_text(record).encode("utf-8")}


#: Ten records from two stations: (serial, station, timestamp, offset scale, tilt scale). The tilts run
#: from 0.5× to 3.8× the sample's 0.0498°, i.e. 0.025° … 0.19°: all within the vector model's 0.211°,
#: the ones above 0.1361° beyond the paper model's feasible tilt (d_bmax 0.1 mm − step/2, over lever 40 mm).
TEN = tuple(
    (
        f"LTD-{100 + i}",
        "cell 1" if i % 2 == 0 else "cell 2",
        f"2026-12-{14 + i}T0{i % 10}:15:00Z",
        0.6 + 0.1 * i,
        t,
    )
    for i, t in enumerate((0.5, 1.0, 3.0, 1.5, 2.0, 3.8, 0.8, 1.2, 3.4, 2.5))
)


def ten_records(base: dict[str, bytes], profile: str | None = None) -> list[dict[str, bytes]]:
    """The records of :data:`TEN`, their characteristics decided under ``profile`` (None: the default)."""
    return [
        synthetic_files(
            base, serial=s, station=st, timestamp=ts, offset_scale=o, tilt_scale=t, profile=profile
        )
        for s, st, ts, o, t in TEN
    ]
