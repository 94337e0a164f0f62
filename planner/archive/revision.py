"""One archived pose replanned under a new profile: the revision's files (what a Dask worker computes).

:func:`revise` takes the archived pose.json and record.json, plans the pose with the planner's front door
(:func:`planner.plan_pose`, exactly ``oring plan --from-scan pose.json --profile NEW``) and returns the
revision's files: path.json, moves.csv (SAFE only) and a record.json built from the original's. What the new
profile decides is recomputed: the outcome and its reasons, the path's summary, and the characteristics that
come from the pose and the profile (each step's diameter against the profile's nominal and tolerance,
coaxiality over its contact planes, d_a, θ and d_b against its limits, the planned peak). Cylindricity and
the face's perpendicularity need the clouds, which a replan does not read again: their measured value and U
are the original's (they do not depend on the profile), decided again against the new profile's tolerance.
The original record is never changed: the revision is stored beside it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from metrology.foundation.files import InputError, json_text
from planner.record import characteristics as chars
from planner.record.document import NO_GO, REFUSED, SAFE, path_summary, record_document

REVISION_SCHEMA = "oring.revision/1"


@dataclass(frozen=True)
class ReplanContext:
    """What every pose of one replan shares (sent once to each worker).

    Attributes
    ----------
    profile : DeviceProfile
    policy : Policy or None
        Checked against ``profile`` before the replan starts (None: the shipped one of the pose's model).
    profile_info : dict
        record.json's ``inputs.profile`` for the new profile (name or path, sha256).
    software : dict
        record.json's ``software`` of the replanning oring.
    command : str
        The command line that made the revision.
    created : str
        When the replan ran (UTC, ISO 8601).
    """

    profile: object
    policy: object
    profile_info: dict
    software: dict
    command: str
    created: str


@dataclass(frozen=True)
class Revised:
    """One pose's revision: the assembly it is of, its outcome, its files (name → bytes)."""

    assembly_id: int
    outcome: str
    files: dict


def revise(assembly_id: int, pose_bytes: bytes, record_bytes: bytes, context: ReplanContext) -> Revised:
    """Plan one archived pose under ``context.profile``; the revision's files."""
    import hashlib

    from metrology.pose.pose_file import parse_pose
    from planner.checking.paper import NoSafePathError
    from planner.planning.front import plan_pose

    original = json.loads(record_bytes)
    pose = json.loads(pose_bytes)
    files: dict[str, bytes] = {}
    plan = None
    try:
        plan = plan_pose(parse_pose(pose_bytes, "pose.json"), profile=context.profile, policy=context.policy)
    except NoSafePathError as err:
        outcome, reasons = NO_GO, [f"no safe path: {err}"]
    except InputError as err:
        outcome, reasons = REFUSED, [f"error: {err}"]
    if plan is not None:
        lines = [*plan.notes, *plan.summary]
        outcome, reasons = (SAFE, lines) if plan.safe else (NO_GO, [*lines, f"no safe path: {plan.reason}"])
        files["path.json"] = json_text(plan.document).encode("utf-8")
        if plan.safe:
            files["moves.csv"] = plan.moves_csv().encode("utf-8")
    path_doc = None if plan is None else plan.document
    model = None if plan is None else plan.model
    digest = hashlib.sha256(files["path.json"]).hexdigest() if "path.json" in files else None
    record = record_document(
        identification=original["identification"],
        inputs={**original["inputs"], "profile": context.profile_info},
        software=context.software,
        outcome=outcome,
        reasons=reasons,
        characteristics=revised_characteristics(
            original["characteristics"], pose, path_doc, context.profile, model
        ),
        pose=original["pose"],
        path=path_summary(path_doc, digest, "moves.csv" in files),
        warnings=original["warnings"],
        commands=[context.command],
    )
    record["revision"] = {
        "schema": REVISION_SCHEMA,
        "kind": "replan",
        "of_record_sha256": hashlib.sha256(record_bytes).hexdigest(),
        "original_outcome": original["outcome"]["result"],
        "created": context.created,
        "carried": "cylindricity and perpendicularity: measured value and U from the original record (the "
        "replan does not read the scans), decided against this profile's tolerances",
    }
    files["record.json"] = json_text(record).encode("utf-8")
    return Revised(assembly_id, outcome, files)


def revised_characteristics(
    original: list[dict], pose: dict, path: dict | None, profile, model
) -> list[dict]:
    """The record's characteristics under ``profile``: recomputed where the pose suffices, else re-decided."""
    from metrology.foundation.tolerances import PartTolerances
    from planner.model.contact import max_feasible_tilt_deg

    tolerances = profile.tolerances or PartTolerances()
    rows = chars.diameters(pose["inner"], "inner", profile.inner_radius_mm, tolerances.inner_diameter_mm)
    rows += chars.diameters(pose["outer"], "outer", profile.outer_radius_mm, tolerances.outer_diameter_mm)
    carried = {item["name"]: item for item in original}
    for role in ("inner", "outer"):
        item = carried.get(f"{role} part cylindricity")
        if item is not None:
            rows.append(_redecided(item, tolerances.cylindricity_mm))
    rows.append(chars.coaxiality(pose, profile, tolerances.coaxiality_mm))
    face = carried.get("perpendicularity of the front face to A")
    if face is not None:
        rows.append(_redecided(face, tolerances.face_perpendicularity_mm))
    model = model or ("vector" if profile.contact_model == "auto" else profile.contact_model)
    max_tilt = max_feasible_tilt_deg(profile) if model == "vector" else profile.max_feasible_tilt_deg
    rows += chars.pose_characteristics(pose, profile, max_tilt, model)
    if path is not None:
        peak = chars.planned_peak(path, pose, profile)
        rows += [peak] if peak is not None else []
    return rows


def _redecided(item: dict, zone_mm: float | None) -> dict:
    """A zone characteristic (cylindricity, perpendicularity: upper limit only) against a new zone width."""
    return chars.characteristic(
        item["name"],
        item["symbol"],
        item["feature"],
        item["datum"],
        None,
        None if zone_mm is None else (None, zone_mm),
        item["measured_mm"],
        item["U_mm"],
        item["method"],
    )
