"""The record's one call into the rest of oring: scan fit (metrology) and plan (planner), in memory.

:func:`measure` and :func:`plan` run the same steps as ``oring scan fit`` and ``oring plan --from-scan``
and return their documents; they raise what those commands exit on (``InputError``: exit 3,
``NoSafePathError``: exit 4), which :func:`planner.record.assemble` turns into the record's outcome.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field

from metrology.files import package_version
from metrology.profile import DeviceProfile


@dataclass(frozen=True)
class ScanOptions:
    """``oring scan fit``'s options (None: the profile's value). Lengths in mm."""

    units: str | None = None
    lever_mm: float | None = None
    inner_radius_mm: float | None = None
    outer_radius_mm: float | None = None
    radius_tolerance_mm: float = 1.0
    mating_plane_mm: float = 0.0
    viewpoint_mm: tuple[float, float, float] | None = None
    seed: int = 0


@dataclass(frozen=True)
class PlanOptions:
    """``oring plan``'s search options; ``policy`` None is the shipped policy of the pose's contact model."""

    policy: str | None = None
    n_candidates: int = 32
    beam_width: int = 16
    seed: int = 0


@dataclass(frozen=True)
class Measured:
    """What the scan fit gave: the clouds and fits (PairMeasurement) and pose.json's document."""

    measurement: object
    document: dict
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Planned:
    """What the plan gave: path.json's document, the verdict, its stderr lines and the figure's SVG bytes."""

    document: dict
    model: str
    safe: bool
    reason: str | None
    lines: tuple[str, ...]
    figure_svg: bytes
    result: object = field(repr=False, default=None)


def dump_json(document: dict) -> str:
    """A document as the commands write it: indented, keys in their order, no NaN, one final newline."""
    return json.dumps(document, indent=2, sort_keys=False, allow_nan=False) + "\n"


def measure(inner_path: str, outer_path: str, options: ScanOptions, profile: DeviceProfile,
            progress=None) -> Measured:
    """Fit both scans and build pose.json's document (``oring scan fit``'s)."""
    from metrology.measure import measure_pair
    from metrology.pose_file import pose_document

    settings = {
        "units": options.units,
        "lever_mm": options.lever_mm if options.lever_mm is not None else profile.lever_mm,
        "inner_radius_mm": options.inner_radius_mm if options.inner_radius_mm is not None else profile.inner_radius_mm,
        "outer_radius_mm": options.outer_radius_mm if options.outer_radius_mm is not None else profile.outer_radius_mm,
        "radius_tolerance_mm": options.radius_tolerance_mm,
        "mating_plane_offset_mm": options.mating_plane_mm,
        "seed": options.seed,
    }
    m = measure_pair(inner_path, outer_path, units=options.units, inner_radius_mm=settings["inner_radius_mm"],
                     outer_radius_mm=settings["outer_radius_mm"], radius_tolerance_mm=options.radius_tolerance_mm,
                     lever_mm=settings["lever_mm"], mating_plane_offset_mm=options.mating_plane_mm,
                     viewpoint_mm=options.viewpoint_mm, seed=options.seed, progress=progress)
    file_units = {m.inner_cloud.file_units, m.outer_cloud.file_units}
    settings["units"] = file_units.pop() if len(file_units) == 1 else {
        "inner": m.inner_cloud.file_units, "outer": m.outer_cloud.file_units}
    if options.viewpoint_mm is not None:
        settings["viewpoint_mm"] = [float(value) for value in options.viewpoint_mm]
    document = pose_document(m.pose, m.inner_fit, m.outer_fit, version=package_version(), settings=settings)
    p = m.pose
    notes = tuple(f"  {name}: r = {fit.cylinder.radius:.4f} ± {fit.sigma_radius_mm:.4f} mm, "
                  f"{fit.n_inliers}/{fit.n_points} inliers, RMS {1000 * fit.rms_residual_mm:.1f} µm, arc {fit.arc_deg:.0f}°"
                  for name, fit in (("inner", m.inner_fit), ("outer", m.outer_fit))) + (
        f"  d_a = {p.d_a_mm:.4f} ± {p.sigma_d_a_mm:.4f} mm   θ = {p.theta_deg:.4f} ± {p.sigma_theta_deg:.4f}°   "
        f"d_b = {p.d_b_mm:.4f} ± {p.sigma_d_b_mm:.4f} mm (lever {p.lever_mm:g} mm)",)
    return Measured(measurement=m, document=document, notes=notes)


def plan(pose_text: str, pose_name: str, options: PlanOptions, profile: DeviceProfile) -> Planned:
    """Plan from pose.json's text as ``oring plan --from-scan`` does, and draw its figure as SVG.

    ``pose_name`` is the name the pose goes by in path.json's provenance (where it is written).
    """
    from metrology.pose_file import read_pose
    from planner.contact import require_planned_model
    from planner.document import verdict_lines
    from planner.record.figures import svg_text_rc
    from planner.verdict import uncertainty_of_pose

    with tempfile.TemporaryDirectory(prefix="oring-record-") as folder:
        scratch = os.path.join(folder, "pose.json")
        with open(scratch, "w", encoding="utf-8") as handle:
            handle.write(pose_text)
        record = read_pose(scratch)
    model = require_planned_model(profile, record, where=pose_name)
    uncertainty, _ = uncertainty_of_pose(record)
    provenance = {"source": pose_name, "sha256": record.sha256,
                  "sigma": {"d_a_mm": record.sigma_d_a_mm, "theta_deg": record.sigma_theta_deg,
                            "d_b_mm": record.sigma_d_b_mm},
                  "covariance": [list(row) for row in record.covariance],
                  "quality_warnings": list(record.warnings)}
    search = {"policy": options.policy, "n_candidates": options.n_candidates, "beam_width": options.beam_width,
              "seed": options.seed}
    if model == "vector":
        from planner.planning_xy import plan_xy
        from planner.plot_xy import plot_path_xy as draw

        covariance = uncertainty.assembly_covariance(record.direction_deg, record.tilt)
        result = plan_xy(record.offset_mm, record.tilt, profile=profile, covariance=covariance,
                         covariance_source=uncertainty.source, pose_inputs=provenance, **search)
    else:
        from planner.planning import plan as plan_paper
        from planner.plot import plot_path as draw

        result = plan_paper(record.d_a_mm, record.theta_deg, record.direction_deg, profile=profile,
                            uncertainty=uncertainty, pose_inputs=provenance, **search)
    with svg_text_rc():
        figure = draw(result.path, profile, None, direct=result.direct, fmt="svg")
    lines = tuple(verdict_lines(result.document, profile))
    return Planned(document=result.document, model=model, safe=bool(result.safe),
                   reason=None if result.safe else result.reason, lines=lines, figure_svg=figure, result=result)
