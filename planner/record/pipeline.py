"""The record's one call into the rest of oring: scan fit (metrology) and plan (planner), in memory.

:func:`measure` and :func:`plan` run the same steps as ``oring scan fit`` and ``oring plan --from-scan``
and return their documents; they raise what those commands exit on (``InputError``: exit 3,
``NoSafePathError``: exit 4), which :func:`planner.record.assemble` turns into the record's outcome.
"""

from __future__ import annotations

from dataclasses import dataclass

from metrology.foundation.options import ScanOptions
from metrology.foundation.profile import DeviceProfile
from planner.planning.options import DEFAULT_BEAM_WIDTH, DEFAULT_CANDIDATES


@dataclass(frozen=True)
class PlanOptions:
    """``oring plan``'s search options; ``policy`` None is the shipped policy of the pose's contact model."""

    policy: str | None = None
    n_candidates: int = DEFAULT_CANDIDATES
    beam_width: int = DEFAULT_BEAM_WIDTH
    seed: int = 0


@dataclass(frozen=True)
class Measured:
    """What the scan fit gave: the clouds and fits (PairMeasurement) and pose.json's document."""

    measurement: object
    document: dict
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Planned:
    """What the plan gave: path.json's document, the verdict, its stderr lines, the moves and the
    figure's SVG."""

    document: dict
    model: str
    safe: bool
    reason: str | None
    lines: tuple[str, ...]
    moves_csv: str | None
    figure_svg: bytes


def measure(
    inner_path: str, outer_path: str, options: ScanOptions, profile: DeviceProfile, progress=None
) -> Measured:
    """Fit both scans: :func:`metrology.measure_pair` (``oring scan fit``), pose.json's document with it."""
    from metrology.measure import measure_pair

    m = measure_pair(
        inner_path,
        outer_path,
        units=options.units,
        profile=profile,
        inner_radius_mm=options.inner_radius_mm,
        outer_radius_mm=options.outer_radius_mm,
        radius_tolerance_mm=options.radius_tolerance_mm,
        lever_mm=options.lever_mm,
        mating_plane_offset_mm=options.mating_plane_mm,
        viewpoint_mm=options.viewpoint_mm,
        method=options.method,
        seed=options.seed,
        progress=progress,
        station=options.station,
        inner_views=options.inner_views,
        outer_views=options.outer_views,
    )
    return Measured(measurement=m, document=m.document, notes=tuple(m.summary()))


def plan(
    pose_document: dict, pose_name: str, pose_sha256: str, options: PlanOptions, profile: DeviceProfile
) -> Planned:
    """Plan the scan's pose.json document with :func:`planner.plan_pose` (``oring plan --from-scan``), in
    memory, its figure as SVG.

    ``pose_name`` and ``pose_sha256`` are the name the pose goes by in path.json's provenance (where it is
    written) and the digest of its bytes there, so path.json is the one ``oring plan --from-scan
    DIR/pose.json`` writes. The document is checked once, here, at the planner's door (:func:`pose_record`).
    """
    from metrology.pose.pose_file import pose_record
    from planner.planning.front import plan_pose
    from planner.record.figures import svg_text_rc

    result = plan_pose(
        pose_record(pose_document, pose_name, sha256=pose_sha256),
        profile=profile,
        policy=options.policy,
        n_candidates=options.n_candidates,
        beam_width=options.beam_width,
        seed=options.seed,
    )
    with svg_text_rc():
        figure = result.figure("svg")
    return Planned(
        document=result.document,
        model=result.model,
        safe=bool(result.safe),
        reason=None if result.safe else result.reason,
        # The pose's own warnings come back from its reading; the measurement has said them already.
        lines=tuple(n for n in result.notes if not n.startswith(f"warning: {pose_name}: "))
        + tuple(result.summary),
        moves_csv=result.moves_csv(),
        figure_svg=figure,
    )
