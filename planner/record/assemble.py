"""``assemble``: scan fit, plan and the assembly record in one call — the front door ``oring assemble`` wraps.

Whatever the outcome — SAFE (exit 0), NO-GO (4: no safe path) or REFUSED (3: an input refused) — the
record (record.json, record.html) is written into the folder, beside pose.json and path.json where those
steps were reached and moves.csv for a SAFE path only. A folder that cannot be written is refused before
any work (an :class:`InputError`, no record: there is nowhere to put one).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from dataclasses import dataclass

from metrology.foundation.files import InputError, json_text
from planner.record import characteristics as chars
from planner.record.document import (
    NO_GO,
    REFUSED,
    SAFE,
    Identification,
    command_lines,
    identification_dict,
    input_dict,
    path_summary,
    policy_file,
    pose_summary,
    profile_dict,
    record_document,
    software_dict,
    utc_timestamp,
)
from planner.record.output import held_record_folder, write_record_files
from planner.record.pipeline import Measured, Planned, PlanOptions, ScanOptions, measure, plan


@dataclass(frozen=True)
class AssemblyResult:
    """What ``assemble`` concluded and wrote.

    Attributes
    ----------
    outcome : {"SAFE", "NO-GO", "REFUSED"}
    exit_code : int
        0, 4 or 3 (SPEC §7).
    reasons : tuple of str
        The outcome in words, the lines the command prints for it (record.json ``outcome.reasons``).
    notes : tuple of str
        The measurement's summary lines and warnings, for stderr.
    written : tuple of str
        The files written, in the order they were put in place.
    record : dict
        record.json's document.
    """

    outcome: str
    exit_code: int
    reasons: tuple[str, ...]
    notes: tuple[str, ...]
    written: tuple[str, ...]
    record: dict


@dataclass
class _Run:
    """What the steps reached so far (filled in as they succeed)."""

    profile: object = None
    measured: Measured | None = None
    pose_text: str | None = None
    planned: Planned | None = None
    model: str | None = None
    refusal: InputError | None = None
    clouds: dict | None = None


def assemble(
    inner_path: str,
    outer_path: str | None,
    out_dir: str,
    *,
    identification: Identification | None = None,
    scan: ScanOptions | None = None,
    plan_options: PlanOptions | None = None,
    profile: str | None = None,
    progress=None,
    force: bool = False,
) -> AssemblyResult:
    """Fit both scans, plan the assembly, and write the record into ``out_dir``.

    Parameters
    ----------
    inner_path, outer_path : str, str or None
        Scans of the inner part (spigot) and the outer part (bore), one scanner frame; ``outer_path``
        None: ``inner_path`` is one scene holding both (:func:`metrology.measure.measure_pair`).
    out_dir : str
        The record's folder (created if missing).
    identification : Identification, optional
        Serial, part ids, operator, station, scanner, timestamp (ISO 8601; None: now, UTC).
    scan, plan_options : ScanOptions, PlanOptions, optional
        ``oring scan fit``'s and ``oring plan``'s options.
    profile : str or None
        A shipped profile's name (``default``, ``paper``) or a TOML file; None: ``default``.
    progress : callable or None
        Gets progress lines of long fits.
    force : bool
        Replace a record the folder already holds (otherwise refused).

    Raises
    ------
    InputError
        Nothing is written then: ``out_dir`` cannot be written, already holds a record (without
        ``force``) or is being written by another ``assemble``; the timestamp is not ISO 8601; the
        profile cannot be loaded; a scan file is missing or unreadable. What is refused for its content
        (not a cylinder, a pose out of range) gets a REFUSED record instead.
    """
    identification = identification or Identification()
    scan, plan_options = scan or ScanOptions(), plan_options or PlanOptions()
    try:
        identification = dataclasses.replace(
            identification, timestamp=utc_timestamp(identification.timestamp)
        )
    except ValueError as err:
        raise InputError(f"--timestamp: {err}") from None
    views = (*scan.inner_views, *scan.outer_views)
    _check_options(inner_path, outer_path, profile, views)
    scans = tuple(path for path in (inner_path, outer_path, *views) if path is not None)
    with held_record_folder(out_dir, inputs=(*scans, profile, plan_options.policy), force=force):
        run = _Run()
        outcome, reasons = _run_steps(
            run, inner_path, outer_path, out_dir, scan, plan_options, profile, progress
        )
        files, record = _record_files(
            run,
            outcome,
            reasons,
            inner_path,
            outer_path,
            out_dir,
            identification,
            scan,
            plan_options,
            profile,
        )
        written = write_record_files(out_dir, files)
    # record["warnings"] are the pose's own, which the measurement's summary has said already.
    notes = run.measured.notes if run.measured else ()
    return AssemblyResult(
        outcome=outcome,
        exit_code=record["outcome"]["exit_code"],
        reasons=tuple(reasons),
        notes=notes,
        written=tuple(written),
        record=record,
    )


def _check_options(inner_path: str, outer_path: str | None, profile: str | None, views=()) -> None:
    """Refuse, before the record's folder is touched, what no record should be filed for: a profile that
    does not load (a typo in its name), a scan file that is missing or cannot be opened."""
    from metrology.foundation.profile import load_profile

    load_profile(profile)
    for path in (p for p in (inner_path, outer_path, *views) if p is not None):
        try:
            with open(path, "rb"):
                pass
        except FileNotFoundError:
            raise InputError(f"{path}: no such file") from None
        except IsADirectoryError:
            raise InputError(f"{path}: is a directory, not a scan") from None
        except OSError as err:
            raise InputError(f"{path}: cannot read ({err.strerror or err})") from None


def _run_steps(run: _Run, inner_path, outer_path, out_dir, scan, plan_options, profile, progress):
    """Run profile → fit → plan as far as they go; ``(outcome, reasons)``."""
    from metrology.foundation.profile import load_profile
    from planner.model.common import NoSafePathError
    from planner.model.contact import resolve_contact_model

    try:
        run.profile = load_profile(profile)
        run.measured = measure(inner_path, outer_path, scan, run.profile, progress=progress)
        run.pose_text = json_text(run.measured.document)  # pose.json's bytes, written beside the record
        run.model = resolve_contact_model(run.profile, run.measured.document)
        run.planned = plan(
            run.measured.document,
            os.path.join(out_dir, "pose.json"),
            hashlib.sha256(run.pose_text.encode("utf-8")).hexdigest(),
            plan_options,
            run.profile,
        )
    except InputError as err:
        run.refusal = err
        return REFUSED, [f"error: {err}"]
    except NoSafePathError as err:
        return NO_GO, [f"no safe path: {err}"]
    if not run.planned.safe:
        return NO_GO, [*run.planned.lines, f"no safe path: {run.planned.reason}"]
    return SAFE, list(run.planned.lines)


def _record_files(
    run: _Run, outcome, reasons, inner_path, outer_path, out_dir, identification, scan, plan_options, profile
) -> tuple[dict[str, bytes], dict]:
    """``({file name: bytes}, record document)`` of everything the run reached."""
    from planner.record.page import render_page

    files: dict[str, bytes] = {}
    pose_doc = run.measured.document if run.measured else None
    path_doc = run.planned.document if run.planned else None
    if run.pose_text is not None:
        files["pose.json"] = run.pose_text.encode("utf-8")
    if path_doc is not None:
        files["path.json"] = json_text(path_doc).encode("utf-8")
    if outcome == SAFE:
        files["moves.csv"] = run.planned.moves_csv.encode("utf-8")
    digest = lambda name: hashlib.sha256(files[name]).hexdigest() if name in files else None
    model = run.model or _default_model(run.profile)
    words = _option_words(identification, scan, plan_options, profile)
    record = record_document(
        identification=identification_dict(identification),
        inputs=_inputs(run, inner_path, outer_path, scan, profile),
        software=software_dict(policy_file(plan_options.policy, model)),
        outcome=outcome,
        reasons=reasons,
        characteristics=[] if outcome == REFUSED else _characteristics(run),
        pose=pose_summary(pose_doc, digest("pose.json")),
        path=path_summary(path_doc, digest("path.json"), "moves.csv" in files),
        warnings=list(pose_doc["quality"]["warnings"]) if pose_doc else [],
        commands=command_lines(inner_path, outer_path, out_dir, *words),
    )
    files["record.json"] = json_text(record).encode("utf-8")
    maps, pose_svg, path_svg = _figures(run)
    files["record.html"] = render_page(
        record,
        residual_maps=maps,
        pose_figure=pose_svg,
        path_figure=path_svg,
        refused_figures=_refused_figures(run, inner_path, outer_path),
    ).encode("utf-8")
    return files, record


def _default_model(profile) -> str:
    """The contact model a scan's pose would be planned with (a scan's pose carries the vectors)."""
    model = getattr(profile, "contact_model", "auto")
    return "vector" if model == "auto" else model


def _inputs(run: _Run, inner_path, outer_path, scan: ScanOptions, profile) -> dict:
    """``inputs``: each scan (its cloud where it was read) and the profile."""
    clouds = {"inner": None, "outer": None}
    if run.measured is not None:
        clouds = {
            "inner": run.measured.measurement.inner_cloud,
            "outer": run.measured.measurement.outer_cloud,
        }
    else:  # refused: the points of whichever file can still be read
        from metrology.reading.io import read_cloud

        for role, path in (("inner", inner_path), ("outer", outer_path or inner_path)):
            try:
                clouds[role] = read_cloud(path, units=scan.units, seed=scan.seed)
            except InputError:
                pass
    run.clouds = clouds
    scans = {"inner": None, "outer": None}
    if run.measured is not None:
        m = run.measured.measurement
        scans = {"inner": m.inner_scan, "outer": m.outer_scan}
    entries = {}
    for role, path, views in (
        ("inner", inner_path, scan.inner_views),
        ("outer", outer_path or inner_path, scan.outer_views),  # one scene: both parts' file
    ):
        entries[role] = _input_with_views(path, views, clouds[role], scans[role], scan.units)
    return {**entries, "profile": profile_dict(profile)}


def _input_with_views(path: str, views, cloud, part_scan, units) -> dict:
    """A part's ``inputs`` entry: its first file, and (where it has them) each further view's file."""
    entry = input_dict(path, cloud, units)
    if part_scan is None or len(part_scan.views) < 2:
        return entry
    points = lambda source: sum(view.n_points for view in part_scan.views if view.source == source)
    entry["points"] = points(path)
    if views:
        entry["views"] = []
        for view_path in views:
            view_entry = input_dict(view_path, None, units)
            view_entry["points"], view_entry["units"] = points(view_path), entry["units"]
            entry["views"].append(view_entry)
    return entry


def _characteristics(run: _Run) -> list[dict]:
    """Every characteristic the run's pose (and path) allow."""
    from metrology.foundation.tolerances import PartTolerances
    from planner.model.contact import max_feasible_tilt_deg
    from planner.record.face import measure_face

    if run.measured is None:
        return []
    pose, m, profile = run.measured.document, run.measured.measurement, run.profile
    tolerances = profile.tolerances or PartTolerances()
    rows = chars.diameters(pose["inner"], "inner", profile.inner_radius_mm, tolerances.inner_diameter_mm)
    rows += chars.diameters(pose["outer"], "outer", profile.outer_radius_mm, tolerances.outer_diameter_mm)
    for role, fit in (("inner", m.inner_fit), ("outer", m.outer_fit)):
        # The residual RMS holds the noise and the form: the noise is at most it (a local estimate above it is
        # the neighbourhoods' spread, not the surface's).
        noise = (
            min(fit.noise_sigma_mm, fit.rms_residual_mm)
            if math.isfinite(fit.noise_sigma_mm)
            else fit.rms_residual_mm
        )
        rows.append(chars.cylindricity(pose[role], role, tolerances.cylindricity_mm, noise))
    rows.append(chars.coaxiality(pose, profile, tolerances.coaxiality_mm))
    face = measure_face(m.pose.mating_plane, pose)
    if face is not None:
        rows.append(chars.perpendicularity(face, tolerances.face_perpendicularity_mm))
    max_tilt = max_feasible_tilt_deg(profile) if run.model == "vector" else profile.max_feasible_tilt_deg
    rows += chars.pose_characteristics(pose, profile, max_tilt, run.model)
    if run.planned is not None:
        peak = chars.planned_peak(run.planned.document, pose, profile)
        rows += [peak] if peak is not None else []
    return rows


def _figures(run: _Run) -> tuple[list[tuple[str, str]], str | None, str | None]:
    """(residual maps, pose figure, path figure) as SVG markup, each where the run reached it."""
    from planner.record.figures import path_svg, pose_svg, residual_map_svg, scoped_ids

    if run.measured is None:
        return [], None, None
    pose, m = run.measured.document, run.measured.measurement
    plane_point = pose["mating_plane"]["point_mm"]
    maps = []
    inner_fit, outer_fit = m.oriented_fits()  # axial positions signed as pose.json's axial_range_mm
    for role, fit, cloud in (("inner", inner_fit, m.inner_cloud), ("outer", outer_fit, m.outer_cloud)):
        at_mm = float(
            sum((p - c) * d for p, c, d in zip(plane_point, fit.cylinder.point, fit.cylinder.direction))
        )
        low, high = (float(v) for v in fit.axial_range_mm)
        shown = at_mm if low - 0.25 * (high - low) <= at_mm <= high + 0.25 * (high - low) else None
        title = (
            f"{role}: {os.path.basename(fit.source)}, RMS {fit.rms_residual_mm:.4f} mm, "
            f"{fit.n_inliers} inliers"
        )
        label = f"mating plane ({pose['mating_plane']['datum'].replace('_', ' ')})"
        caption = (
            f"{role} part: residual of each inlier to its own step; × points trimmed near the surface"
            + ("; the part's axis is datum A" if role == "outer" else "")
            + ("" if shown is not None else "; the mating plane lies beyond this band")
        )
        maps.append((caption, residual_map_svg(title, fit, cloud.points, datum_mm=shown, datum_label=label)))
    profile = run.profile
    pose_figure = pose_svg(pose, profile.capture_range_mm, profile.d_bmax_mm, profile.contact_planes_mm)
    path_figure = path_svg(run.planned.figure_svg) if run.planned is not None else None
    maps = [(caption, scoped_ids(markup, f"map{index}-")) for index, (caption, markup) in enumerate(maps)]
    return (
        maps,
        scoped_ids(pose_figure, "pose-"),
        None if path_figure is None else scoped_ids(path_figure, "path-"),
    )


def _refused_figures(run: _Run, inner_path: str, outer_path: str) -> list[tuple[str, str]]:
    """(caption, SVG) of the cloud a refusal names, with the fit it refused where the error carries one
    (``fit``, and ``others``: the second surfaces found); none where no fit was reached for want of a file."""
    from planner.record.figures import refused_cloud_svg, scoped_ids

    if run.refusal is None or run.measured is not None or not run.clouds:
        return []
    message = str(run.refusal)
    figures = []
    for role, path in (("inner", inner_path), ("outer", outer_path or inner_path)):
        cloud = run.clouds.get(role)
        one_file = outer_path is None or inner_path == outer_path
        if cloud is None or not message.startswith(f"{path}: ") or (figures and one_file):
            continue
        fit = getattr(run.refusal, "fit", None)
        others = tuple(getattr(run.refusal, "others", ()) or ())
        what = "the refused fit and the second surface it found" if others else "the refused fit"
        caption = f"{role} scan {os.path.basename(path)}: " + (
            what if fit is not None else "the cloud as read; the refusal came before a fit"
        )
        title = f"{role}: {os.path.basename(path)}, {cloud.n_points} points"
        markup = refused_cloud_svg(title, cloud.points, fit, others)
        figures.append((caption, scoped_ids(markup, f"refused{len(figures)}-")))
    return figures


def _option_words(identification: Identification, scan: ScanOptions, plan_options: PlanOptions, profile):
    """The command-line words of the options given (defaults left out): (assemble, scan fit, plan)."""

    def words(pairs) -> list[str]:
        out: list[str] = []
        for flag, value, default in pairs:
            if value is None or value == default:
                continue
            out += [flag, *map(_word, value)] if isinstance(value, (tuple, list)) else [flag, _word(value)]
        return out

    shared = [("--profile", profile, None)]
    scan_default, plan_default = ScanOptions(), PlanOptions()  # the defaults, as the commands state them
    scan_words = words(
        [
            ("--units", scan.units, scan_default.units),
            ("--lever-mm", scan.lever_mm, scan_default.lever_mm),
            ("--inner-radius-mm", scan.inner_radius_mm, scan_default.inner_radius_mm),
            ("--outer-radius-mm", scan.outer_radius_mm, scan_default.outer_radius_mm),
            ("--radius-tolerance-mm", scan.radius_tolerance_mm, scan_default.radius_tolerance_mm),
            ("--mating-plane-mm", scan.mating_plane_mm, scan_default.mating_plane_mm),
            ("--viewpoint", scan.viewpoint_mm, scan_default.viewpoint_mm),
            ("--method", scan.method, scan_default.method),
            *(("--inner-view", view, None) for view in scan.inner_views),
            *(("--outer-view", view, None) for view in scan.outer_views),
            *shared,
            ("--seed", scan.seed, scan_default.seed),
        ]
    )
    search = [
        ("--policy", plan_options.policy, plan_default.policy),
        ("--candidates", plan_options.n_candidates, plan_default.n_candidates),
        ("--beam-width", plan_options.beam_width, plan_default.beam_width),
    ]
    plan_words = words([*search, *shared, ("--seed", plan_options.seed, plan_default.seed)])
    ident = words(
        [
            (f"--{name.replace('_', '-')}", getattr(identification, name), None)
            for name in ("serial", "inner_id", "outer_id", "operator", "station", "scanner", "timestamp")
        ]
    )
    # A station calibration: scan fit's --station FILE is assemble's --station-file (its --station: the ID).
    station_file = lambda flag: words([(flag, scan.station, None)])  # noqa: E731
    # oring assemble takes one --seed for both steps: the scan's words carry it.
    assemble_words = ident + scan_words + station_file("--station-file") + words(search)
    return assemble_words, scan_words + station_file("--station"), plan_words


def _word(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)
