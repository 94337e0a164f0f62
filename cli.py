"""``oring``: the command line, a thin shell over the ``metrology`` and ``planner`` APIs.

Each command parses its options, checks every output it will write (``metrology.foundation.files``) before any
work, calls the API, renders every result in memory, then writes them: JSON to stdout (or ``-o
FILE``), a human summary to stderr. It exits with SPEC §7's code: 0 done, 2 usage (an option's value
included), 3 input unreadable or invalid (an output that cannot be written included), 4 no safe path,
1 only for a bug, 130 interrupted (Ctrl-C), 141 stdout closed by its reader. A command that fails leaves none
of the outputs it was asked for. Heavy libraries (open3d, torch) are imported inside the commands, so ``oring
--help`` answers at once.
"""

from __future__ import annotations

import os

# One BLAS thread, set before numpy loads OpenBLAS: the fit's products are thin (a million rows by three),
# and on a loaded machine OpenBLAS's threads wait for each other: a 1M-point pair's `scan fit` took 18.6 s
# with its threads and 8.2 s without, same bytes (docs/metrology.md §6.3). A caller's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import ctypes
import math
import sys

import click

from metrology.foundation.files import (
    STDOUT,
    InputError,
    check_output,
    check_output_folder,
    json_text,
    package_version,
    plot_format,
    refuse_output_onto_input,
    withdraw_output,
    write_output,
)
from metrology.foundation.numbers import MM_DECIMALS, rounded
from metrology.foundation.options import SCAN_DEFAULTS, ScanOptions
from planner.model.common import NoSafePathError
from planner.model.names import TRAIN_ENV_OPTIONS
from planner.planning.options import SEARCH_DEFAULTS

EXIT_OK, EXIT_UNEXPECTED, EXIT_USAGE, EXIT_INPUT, EXIT_NO_SAFE_PATH = 0, 1, 2, 3, 4
#: Ctrl-C: the shell's convention, 128 + SIGINT.
EXIT_INTERRUPTED = 130
#: stdout closed by its reader: the shell's convention, 128 + SIGPIPE.
EXIT_CLOSED_STREAM = 141
UNITS = click.Choice(["mm", "m", "in"])


#: Largest magnitude a length (mm) or angle (deg) option takes: far beyond any device, and small
#: enough that every product and sine of it stays finite (1e308 would overflow into inf).
MAX_MAGNITUDE = 1e6


class FiniteFloat(click.ParamType):
    """A finite number within ±:data:`MAX_MAGNITUDE`, optionally at least ``low`` (more than
    ``low`` when ``open_low``).

    click's ``FloatRange`` lets NaN through every bound and infinity through one-sided ones; here
    both are refused, so a bad value is exit 2 naming the option, never a failure deep inside.
    """

    name = "number"

    def __init__(self, low: float | None = None, *, open_low: bool = False) -> None:
        self.low, self.open_low = low, open_low

    def convert(self, value, param, ctx) -> float:
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if abs(number) > MAX_MAGNITUDE:
            self.fail(f"{number:g} is beyond ±{MAX_MAGNITUDE:g}", param, ctx)
        if self.low is not None and (number < self.low or (self.open_low and number == self.low)):
            self.fail(f"{number:g} is not {'>' if self.open_low else '≥'} {self.low:g}", param, ctx)
        return number + 0.0  # -0.0 becomes 0.0: "-0.0000 mm" in a summary would puzzle


#: Option types: a length or angle that may be any finite value, a non-negative one, a positive one.
FINITE, NON_NEGATIVE, POSITIVE = FiniteFloat(), FiniteFloat(0.0), FiniteFloat(0.0, open_low=True)
#: Paths are plain strings: our readers and :func:`check_output` answer with exit 3 naming the file
#: (click's own existence and permission checks would answer first, with exit 2).
PATH = click.Path(readable=False)
#: A seed every generator we seed accepts (numpy, torch: below 2**64).
SEED = click.IntRange(0, 2**32 - 1)


def _log(message: str) -> None:
    try:
        click.echo(message, err=True)
    except BrokenPipeError:  # the reader of stderr went away: the command goes on, its exit code kept
        _silence(sys.stderr)


def _silence(stream) -> None:
    """Point a closed stream's descriptor at /dev/null, so later writes and the final flush are quiet."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, stream.fileno())
    except (OSError, ValueError):
        pass
    finally:
        os.close(devnull)


class StdoutClosed(Exception):
    """stdout's reader went away. Not an ``OSError``, so that click does not turn it into exit 1."""


def _echo(text: str, nl: bool = True) -> None:
    """A result line on stdout (:class:`StdoutClosed` where its reader has gone)."""
    try:
        click.echo(text, nl=nl)
    except BrokenPipeError:
        raise StdoutClosed from None


def _emit_json(document: dict, output: str | None) -> None:
    """Write a JSON document to ``output`` (:func:`_write`), or to stdout when None or ``-``."""
    text = json_text(document)
    if output is not None and output != STDOUT:
        _write(output, text)
    else:
        _echo(text, nl=False)


#: The outputs the running command checked and has not written yet: a command that ends without its
#: result removes what an earlier run left there (:func:`_withdraw_pending_outputs`), so no reader takes
#: another run's path.json or moves.csv for this one's.
_PENDING_OUTPUTS: dict[str, str] = {}


def _write(target: str, data: bytes | str) -> None:
    """Write one finished output (SPEC §7's rules: :func:`metrology.foundation.files.write_output`)."""
    try:
        write_output(target, data)
    except BrokenPipeError:
        raise StdoutClosed from None
    _PENDING_OUTPUTS.pop(target, None)
    if target != STDOUT:
        _log(f"wrote {target}")


def _withdraw_pending_outputs() -> None:
    """Remove the files earlier runs left at the outputs this command did not write (it failed)."""
    while _PENDING_OUTPUTS:
        target, option = _PENDING_OUTPUTS.popitem()
        try:
            if withdraw_output(target):
                _log(f"removed {target} ({option}): an earlier run's file, not this run's result")
        except InputError as err:
            _log(f"warning: {err}")


def _check_outputs(*outputs: tuple[str, str | None], inputs: tuple[str, ...] = ()) -> None:
    """Refuse, before any work, each ``(option, target)`` that could not be written (exit 3).

    An input that does not exist is refused here too, so a mistyped name changes no file; past this
    check, a command that ends without its result removes what earlier runs left at its outputs.
    ``--plot`` targets must also name a figure format by their extension; None is no output. Two
    outputs into one file (or both to stdout) would leave only the last, or a mix: refused too, and
    so is an output onto one of the command's ``inputs`` (a scan replaced by its own pose.json).
    """
    taken: dict[str, str] = {}
    for option, target in outputs:
        if target is None:
            continue
        check_output(target, option, plot=option == "--plot")
        refuse_output_onto_input(target, option, inputs)
        if target != STDOUT and os.path.realpath(target).startswith("/dev/"):
            continue  # /dev/null may take several outputs
        key = target if target == STDOUT else os.path.realpath(target)
        if key in taken:
            raise InputError(f"{option} {target}: {taken[key]} already writes there")
        taken[key] = option
    for source in inputs:  # a typo in an input's name is refused here, and leaves every output as it was
        if source and source != STDOUT and not os.path.exists(source):
            raise InputError(f"{source}: no such file")
    _PENDING_OUTPUTS.update({target: option for option, target in outputs if target not in (None, STDOUT)})


def _load_profile(path: str | None):
    """The device profile: a shipped one by name (``default``, ``paper``) or a user's TOML file."""
    from metrology.foundation.profile import load_profile

    return load_profile(path)


profile_option = click.option(
    "--profile",
    "profile_path",
    type=PATH,
    default=None,
    metavar="default|paper|FILE",
    help=(
        "Device profile (SPEC §6): 'default' (shipped), 'paper' (the paper's d_bmax-only rule) "
        "or a TOML file."
    ),
)
seed_option = click.option(
    "--seed", type=SEED, default=0, show_default=True, help="Random seed (same seed, same output)."
)


def _options(*decorators):
    """Several click options as one decorator (the options commands share are written once)."""

    def apply(function):
        for decorator in reversed(decorators):
            function = decorator(function)
        return function

    return apply


#: The scan fit's options, as ``oring scan fit`` and ``oring assemble`` take them.
scan_options = _options(
    click.option(
        "--units",
        type=UNITS,
        default=None,
        help="Length unit of both scans (default: each file's declared unit, else mm).",
    ),
    click.option(
        "--lever-mm", type=POSITIVE, default=None, help="Lever d of Eq. 5 (default: the profile's lever_mm)."
    ),
    click.option(
        "--inner-radius-mm",
        type=POSITIVE,
        default=None,
        help="Nominal spigot radius (default: the profile's).",
    ),
    click.option(
        "--outer-radius-mm", type=POSITIVE, default=None, help="Nominal bore radius (default: the profile's)."
    ),
    click.option(
        "--radius-tolerance-mm",
        type=POSITIVE,
        default=SCAN_DEFAULTS.radius_tolerance_mm,
        show_default=True,
        help="Half-width of the radius window.",
    ),
    click.option(
        "--mating-plane-mm",
        type=FINITE,
        default=SCAN_DEFAULTS.mating_plane_mm,
        show_default=True,
        help="Axial shift of the mating plane from the datum (the front face, else the bore's front edge), "
        "along the insertion direction.",
    ),
    click.option(
        "--viewpoint",
        "viewpoint_mm",
        type=FINITE,
        nargs=3,
        default=None,
        metavar="X Y Z",
        help="Scanner position (mm, scanner frame) for clouds without normals or a viewpoint: lets the "
        "fit tell a spigot from a bore.",
    ),
    click.option(
        "--method",
        type=click.Choice(["robust", "ls"]),
        default=SCAN_DEFAULTS.method,
        show_default=True,
        help="Association: robust (RANSAC, window, trimming) or ls (ISO 10360-6 least squares of every "
        "finite point, from 6 points up).",
    ),
    click.option(
        "--inner-view",
        "inner_views",
        type=PATH,
        multiple=True,
        metavar="FILE",
        help="Another view of the inner part, in INNER's frame (repeatable; its own viewpoint and noise).",
    ),
    click.option(
        "--outer-view",
        "outer_views",
        type=PATH,
        multiple=True,
        metavar="FILE",
        help="Another view of the outer part, in OUTER's frame (repeatable; its own viewpoint and noise).",
    ),
)
#: The planner's search options, as ``oring plan`` and ``oring assemble`` take them.
search_options = _options(
    click.option(
        "--policy",
        "policy_path",
        type=PATH,
        default=None,
        help="Policy weights, .safetensors (default: the shipped one of the pose's contact model).",
    ),
    click.option(
        "--candidates",
        type=click.IntRange(1, 4096),
        default=SEARCH_DEFAULTS.n_candidates,
        show_default=True,
        help="Greedy plus sampled candidate paths.",
    ),
    click.option(
        "--beam-width",
        type=click.IntRange(0, 1024),
        default=SEARCH_DEFAULTS.beam_width,
        show_default=True,
        help="Width of the Q-guided beam search (0: off).",
    ),
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="oring", prog_name="oring")
def cli() -> None:
    """Point-cloud metrology and O-ring-safe assembly planning for dual-spigot sealed cavities."""


# --------------------------------------------------------------------------------------------- scan
@cli.group()
def scan() -> None:
    """Fit cylinders to laser scans and measure the relative pose of the two parts."""


@scan.command("fit")
@click.argument("inner", type=PATH)
@click.argument("outer", type=PATH, required=False)
@click.option("-o", "--output", type=PATH, default=None, help="Write pose.json here (default, or -: stdout).")
@scan_options
@click.option(
    "--plot", "plot_path", type=PATH, default=None, help="Residual maps and axes (.png, .pdf or .svg)."
)
@click.option(
    "--station",
    "station_path",
    type=PATH,
    default=None,
    help="Station calibration (`oring calibrate`): its bias is taken off and its uncertainty added "
    "(default: the profile's [scanner] specification, uncalibrated).",
)
@profile_option
@seed_option
def scan_fit(
    inner,
    outer,
    output,
    units,
    lever_mm,
    inner_radius_mm,
    outer_radius_mm,
    radius_tolerance_mm,
    mating_plane_mm,
    viewpoint_mm,
    plot_path,
    station_path,
    method,
    inner_views,
    outer_views,
    profile_path,
    seed,
) -> None:
    """Fit both parts and write their relative pose (d_a, θ, d_b: the paper's Eqs. 4–5) as pose.json.

    With one file (SCENE), both parts are found in it: it needs normals or a viewpoint (convexity tells
    the spigot from the bore), and --plot shows which points went to which part."""
    from metrology.measure import measure_pair

    _check_outputs(
        ("-o", STDOUT if output is None else output),
        ("--plot", plot_path),
        inputs=tuple(path for path in (inner, outer, *inner_views, *outer_views) if path),
    )
    m = measure_pair(
        inner,
        outer,
        inner_views=inner_views,
        outer_views=outer_views,
        units=units,
        profile=_load_profile(profile_path),
        inner_radius_mm=inner_radius_mm,
        outer_radius_mm=outer_radius_mm,
        radius_tolerance_mm=radius_tolerance_mm,
        lever_mm=lever_mm,
        mating_plane_offset_mm=mating_plane_mm,
        viewpoint_mm=viewpoint_mm,
        seed=seed,
        progress=_log,
        method=method,
        station=station_path,
        keep_points=plot_path is not None,  # the residual figure draws the inner part's points
    )
    # Rendered before anything is written: a failing plot leaves no half-done set.
    figure = _fit_figure(m, inner, outer, plot_format(plot_path)) if plot_path else None
    _emit_json(m.document, output)
    if figure is not None:
        _write(plot_path, figure)
    for line in m.summary():
        _log(line)


def _fit_figure(m, inner: str, outer: str, fmt: str) -> bytes:
    """``--plot``'s figure of a measured pair ``m`` (PairMeasurement) in format ``fmt``: one scene's points
    by part, else each part's residual map and axis."""
    if m.scene is not None:
        from metrology.one_scene import plot_scene_parts

        return plot_scene_parts(m.scene.cloud.points, m.scene.parts, m.oriented_fits(), fmt=fmt)
    from metrology.fitting.plot import plot_fit_residuals

    inner_fit, outer_fit = m.oriented_fits()  # axial positions signed as pose.json's
    return plot_fit_residuals(
        [
            ("inner " + os.path.basename(inner), inner_fit, m.inner_cloud.points),
            ("outer " + os.path.basename(outer), outer_fit, m.outer_cloud.points),
        ],
        pose=m.document,
        path=None,
        fmt=fmt,
    )


@scan.command("cylinder")
@click.argument("cloud", type=PATH)
@click.option(
    "-o",
    "--output",
    type=PATH,
    default=None,
    help="Write the fit's JSON here (-: stdout); the summary goes to stderr.",
)
@click.option(
    "--units",
    type=UNITS,
    default=None,
    help="Length unit of the scan (default: the file's declared unit, else mm).",
)
@click.option(
    "--radius-mm",
    type=POSITIVE,
    default=None,
    help="Nominal radius (default: with --profile and --role, the profile's for that role; else the "
    "cylinder with most inliers).",
)
@click.option(
    "--radius-tolerance-mm",
    type=POSITIVE,
    default=SCAN_DEFAULTS.radius_tolerance_mm,
    show_default=True,
    help="Half-width of the radius window (as for scan fit).",
)
@click.option(
    "--role", type=click.Choice(["inner", "outer"]), default=None, help="Convex spigot or concave bore."
)
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print the fit as JSON on stdout (pose.json's inner/outer object).",
)
@click.option("--plot", "plot_path", type=PATH, default=None, help="Residual map (.png, .pdf or .svg).")
@click.option(
    "--viewpoint",
    "viewpoint_mm",
    type=FINITE,
    nargs=3,
    default=None,
    metavar="X Y Z",
    help="Scanner position (mm, scanner frame) for a cloud without normals or a viewpoint: lets the "
    "fit tell a spigot from a bore.",
)
@click.option(
    "--method",
    type=click.Choice(["robust", "ls"]),
    default=SCAN_DEFAULTS.method,
    show_default=True,
    help="Association: robust (RANSAC, window, trimming) or ls (ISO 10360-6 least squares of every "
    "finite point, from 6 points up).",
)
@click.option(
    "--view",
    "views",
    type=PATH,
    multiple=True,
    metavar="FILE",
    help="Another view of the part, in CLOUD's frame (repeatable; its own viewpoint and noise).",
)
@profile_option
@seed_option
def scan_cylinder(
    cloud,
    output,
    units,
    radius_mm,
    radius_tolerance_mm,
    role,
    as_json,
    plot_path,
    viewpoint_mm,
    method,
    views,
    profile_path,
    seed,
) -> None:
    """Fit one cylinder to one cloud (its JSON with --json or -o; the summary on stderr)."""
    from metrology.measure import measure_cylinder

    json_target = output if output is not None else (STDOUT if as_json else None)
    _check_outputs(("-o", json_target), ("--plot", plot_path), inputs=(cloud, *views))
    profile = _load_profile(profile_path) if profile_path is not None else None
    m = measure_cylinder(
        cloud,
        units=units,
        profile=profile,
        radius_mm=radius_mm,
        radius_tolerance_mm=radius_tolerance_mm,
        role=role,
        viewpoint_mm=viewpoint_mm,
        method=method,
        seed=seed,
        views=views,
    )
    figure = None
    if plot_path:
        from metrology.fitting.plot import plot_fit_residuals

        figure = plot_fit_residuals(
            [(os.path.basename(cloud), m.fit, m.cloud.points)],
            pose=None,
            path=None,
            fmt=plot_format(plot_path),
        )
    if json_target is not None:
        _emit_json(m.document, json_target)
    if figure is not None:
        _write(plot_path, figure)
    for line in m.summary():
        _log(line)


# ------------------------------------------------------------------------------------------ samples
@cli.group()
def samples() -> None:
    """Synthetic scans of the device with known truth."""


@samples.command("make")
@click.option(
    "-o", "--output", "folder", type=PATH, required=True, help="Folder for inner.ply, outer.ply, truth.json."
)
@click.option(
    "--d-a-mm",
    type=NON_NEGATIVE,
    default=0.09,
    show_default=True,
    help="Offset of the inner axis at the mating plane.",
)
@click.option(
    "--theta-deg", type=NON_NEGATIVE, default=0.05, show_default=True, help="Tilt between the axes."
)
@click.option("--direction-deg", type=FINITE, default=0.0, show_default=True, help="Direction of the offset.")
@click.option(
    "--tilt-direction-deg", type=FINITE, default=None, help="Direction of the tilt (default: the offset's)."
)
@click.option("--gap-mm", type=NON_NEGATIVE, default=5.0, show_default=True, help="Axial gap before docking.")
@click.option(
    "--noise-mm",
    type=NON_NEGATIVE,
    default=0.02,
    show_default=True,
    help="Scanner noise along the beam (1σ).",
)
@click.option(
    "--arc-deg",
    type=click.FloatRange(120.0, 360.0),
    default=360.0,
    show_default=True,
    help="Angular coverage of the scan.",
)
@click.option(
    "--outliers",
    type=click.FloatRange(0.0, 0.5),
    default=0.0,
    show_default=True,
    help="Fraction of stray points.",
)
@click.option("--fixture-plane", is_flag=True, help="Add a fixture plane under the parts.")
@click.option(
    "--points",
    "points_per_part",
    type=click.IntRange(100, 5_000_000),
    default=100_000,
    show_default=True,
    help="Points per part (about).",
)
@click.option(
    "--units", type=UNITS, default="mm", show_default=True, help="Length unit of the written files."
)
@click.option("--force", is_flag=True, help="Replace scans already in the folder.")
@profile_option
@seed_option
def samples_make(
    folder,
    d_a_mm,
    theta_deg,
    direction_deg,
    tilt_direction_deg,
    gap_mm,
    noise_mm,
    arc_deg,
    outliers,
    fixture_plane,
    points_per_part,
    units,
    force,
    profile_path,
    seed,
) -> None:
    """Write a synthetic scan pair with its truth (inner.ply, outer.ply, truth.json)."""
    from metrology.synthetic.simulate import DeviceGeometry, make_scans, write_pair

    check_output_folder(folder, "-o")
    held = [
        name
        for name in ("inner.ply", "outer.ply", "truth.json")
        if os.path.lexists(os.path.join(folder, name))
    ]
    if held and not force:  # they may be real scans: synthetic ones never replace them unasked
        raise InputError(f"-o {folder}: already holds {' and '.join(held)}; give --force to replace them")
    _check_outputs(
        *(
            ("-o", os.path.join(folder, name))
            for name in ("inner.ply", "outer.ply", "truth.json")
            if os.path.lexists(os.path.join(folder, name))
        )
    )
    profile = _load_profile(profile_path)
    geometry = DeviceGeometry.from_profile(profile)
    pair = make_scans(
        d_a_mm=d_a_mm,
        theta_deg=theta_deg,
        offset_direction_deg=direction_deg,
        tilt_direction_deg=tilt_direction_deg,
        gap_mm=gap_mm,
        noise_mm=noise_mm,
        arc_deg=arc_deg,
        outlier_fraction=outliers,
        fixture_plane=fixture_plane,
        units=units,
        points_per_part=points_per_part,
        geometry=geometry,
        lever_mm=profile.lever_mm,
        seed=seed,
    )
    paths = write_pair(pair, folder)
    for path in (paths.inner, paths.outer, paths.truth):
        _echo(str(path))


# --------------------------------------------------------------------------------------------- plan
#: The plan command's pose options, by the field each one sets (its errors name the option: exit 2).
POSE_OPTIONS = {
    "d_a_mm": "--d-a-mm",
    "theta_deg": "--theta-deg",
    "direction_deg": "--direction-deg",
    "sigma_d_a_mm": "--sigma-d-a-mm",
    "sigma_theta_deg": "--sigma-theta-deg",
}


def _read_pose_source(pose_path: str | None, typed: dict, profile):
    """The pose to plan: a pose.json (``-``: read from stdin) or the typed options (their errors: exit 2)."""
    from metrology.pose.pose_file import PoseFieldError, parse_pose
    from planner.planning.measured_pose import MeasuredPose, measured_pose

    if pose_path == STDOUT:
        return measured_pose(parse_pose(sys.stdin.buffer.read(), "<stdin>"), profile)
    if pose_path is not None:
        return measured_pose(pose_path, profile)
    try:
        return MeasuredPose.from_magnitudes(
            **{key: value for key, value in typed.items() if value is not None}
        )
    except PoseFieldError as err:
        raise click.BadParameter(err.problem, param_hint=f"'{POSE_OPTIONS[err.field]}'") from None


@cli.command()
@click.option("--from-scan", "pose_path", type=PATH, default=None, help="pose.json from `oring scan fit`.")
@click.option("--d-a-mm", type=FINITE, default=None, help="Offset at the mating plane (without a scan).")
@click.option(
    "--theta-deg", type=FINITE, default=None, help="Tilt between the axes, 0 ≤ θ < 90 (without a scan)."
)
@click.option(
    "--direction-deg", type=FINITE, default=None, help="Offset direction (without a scan; default 0)."
)
@click.option("--sigma-d-a-mm", type=FINITE, default=None, help="Standard error of --d-a-mm (default 0).")
@click.option(
    "--sigma-theta-deg", type=FINITE, default=None, help="Standard error of --theta-deg (default 0)."
)
@click.option("-o", "--output", type=PATH, default=None, help="Write path.json here (default, or -: stdout).")
@click.option("--csv", "csv_path", type=PATH, default=None, help="Machine moves, one row a step.")
@click.option(
    "--plot",
    "plot_path",
    type=PATH,
    default=None,
    help="The path: the deviation plane (paper model) or the mating plane's top view and each contact "
    "plane's deviation (vector model); .png, .pdf or .svg.",
)
@search_options
@profile_option
@seed_option
def plan(
    pose_path,
    d_a_mm,
    theta_deg,
    direction_deg,
    sigma_d_a_mm,
    sigma_theta_deg,
    output,
    csv_path,
    plot_path,
    policy_path,
    candidates,
    beam_width,
    profile_path,
    seed,
) -> None:
    """Plan an O-ring-safe correction path for a measured pose and give the verdict
    (exit 4 when none is safe).

    SAFE means: seated, every contact step within d_bmax, and P(damage) — over the O-ring strength
    and the pose's measurement uncertainty — at most the profile's max_p_damage.
    """
    typed = {
        "d_a_mm": d_a_mm,
        "theta_deg": theta_deg,
        "direction_deg": direction_deg,
        "sigma_d_a_mm": sigma_d_a_mm,
        "sigma_theta_deg": sigma_theta_deg,
    }
    if pose_path is None and (d_a_mm is None or theta_deg is None):
        raise click.UsageError("give --from-scan pose.json, or both --d-a-mm and --theta-deg")
    if pose_path is not None and any(value is not None for value in typed.values()):
        raise click.UsageError(
            "--from-scan and the typed pose options (--d-a-mm, --theta-deg, --direction-deg, "
            "--sigma-*) exclude each other"
        )
    _check_outputs(
        ("-o", STDOUT if output is None else output),
        ("--csv", csv_path),
        ("--plot", plot_path),
        inputs=(pose_path, policy_path),
    )
    from planner.planning.front import plan_pose

    profile = _load_profile(profile_path)
    pose = _read_pose_source(pose_path, typed, profile)
    for line in pose.notes:
        _log(line)
    # The planner refuses an impossible pose (exit 4) before it reads any weights.
    result = plan_pose(
        pose, profile=profile, policy=policy_path, n_candidates=candidates, beam_width=beam_width, seed=seed
    )
    # Rendered before anything is written: a failing plot leaves no half-done set.
    figure = result.figure(plot_format(plot_path)) if plot_path else None
    _emit_json(result.document, output)
    if csv_path and result.safe:  # a controller runs this file: no moves for a path that is not safe
        _write(csv_path, result.moves_csv())
    if figure is not None:
        _write(plot_path, figure)
    for line in result.summary:
        _log(line)
    if not result.safe:
        if csv_path:
            _log(f"  {csv_path} not written: the path is not safe")
        _log(f"no safe path: {result.reason}")
        sys.exit(EXIT_NO_SAFE_PATH)


# -------------------------------------------------------------------------------------- train, eval
#: ``oring train --env`` names and the environments they train in (planner.envs.spec's ids).
TRAIN_ENVS = TRAIN_ENV_OPTIONS  # --env value → environment id (plain names: no model loaded to list them)


@cli.command()
@click.option(
    "--algo",
    type=click.Choice(["ddqn", "dqn"]),
    default="ddqn",
    show_default=True,
    help="Dueling double-DQN or plain DQN.",
)
@click.option(
    "-o", "--output", type=PATH, required=True, help="Weights file to write (.safetensors; -: stdout)."
)
@click.option(
    "--steps",
    "total_env_steps",
    type=click.IntRange(min=1),
    default=None,
    help="Environment steps (default: the config's).",
)
@click.option(
    "--log-csv",
    type=PATH,
    default=None,
    help="Training log (default: next to the weights; none when the weights go to stdout).",
)
@click.option(
    "--plot",
    "plot_path",
    type=PATH,
    default=None,
    help="Training curve, .png, .pdf or .svg (default: next to the weights; none for stdout).",
)
@click.option(
    "--dueling/--no-dueling",
    default=None,
    help="Dueling head (default: on for ddqn, off for plain dqn, as in the paper's Fig. 17).",
)
@click.option(
    "--device",
    type=click.Choice(["auto", "cpu", "cuda"]),
    default="cpu",
    show_default=True,
    help="Torch device.",
)
@click.option(
    "--env",
    "env_name",
    type=click.Choice(list(TRAIN_ENVS)),
    default="paper",
    show_default=True,
    help=(
        "paper: oring/Assembly-v0 (the paper model's YOZ plane); xy: oring/AssemblyXY-v0 (the vector model)."
    ),
)
@profile_option
@seed_option
def train(
    algo, output, total_env_steps, log_csv, plot_path, dueling, device, env_name, profile_path, seed
) -> None:
    """Train a planner policy on an assembly environment (progress on stderr)."""
    from planner.policy.policy_file import require_safetensors_target

    require_safetensors_target(output)  # a pickle's name (.pt) is refused before minutes of training
    if output != STDOUT:
        stem = os.path.splitext(output)[0]
        log_csv = log_csv or stem + "_log.csv"
        plot_path = plot_path or stem + "_curve.png"
    _check_outputs(
        ("-o", output), ("--log-csv", log_csv), ("--plot", plot_path)
    )  # before minutes of training

    import dataclasses

    from planner.figures.plot import plot_training
    from planner.policy.dqn import default_config
    from planner.policy.dqn import train as run_training
    from planner.policy.interrupt import stop_requests
    from planner.policy.policy_file import save_policy
    from planner.policy.train_log import write_log_csv

    profile = _load_profile(profile_path)
    config = default_config(
        TRAIN_ENVS[env_name],
        algo=algo,
        dueling=(algo == "ddqn") if dueling is None else dueling,
        seed=seed,
        device=device,
    )
    if total_env_steps is not None:
        config = dataclasses.replace(config, total_env_steps=total_env_steps)
    with stop_requests() as stop_requested:
        _log(
            f"[train] {TRAIN_ENVS[env_name]}, {config.total_env_steps} env steps, seed {config.seed} "
            "(Ctrl-C stops at the next step)"
        )
        result = run_training(
            config, profile, log_csv=None, env_id=TRAIN_ENVS[env_name], stop_requested=stop_requested
        )
    figure = plot_training({algo: result.log}, None, fmt=plot_format(plot_path)) if plot_path else None
    save_policy(result, output, profile=profile)
    if log_csv:
        write_log_csv(result.log, log_csv)
    if figure is not None:
        write_output(plot_path, figure)
    _log("wrote " + ", ".join(t for t in (output, log_csv, plot_path) if t and t != STDOUT))
    if output != STDOUT:
        _echo(output)


@cli.command()
@click.option(
    "--policy",
    "policy_path",
    type=PATH,
    default=None,
    help="Policy weights, .safetensors (default: shipped).",
)
@click.option(
    "--out",
    "out_dir",
    type=PATH,
    default="evaluation",
    show_default=True,
    help="Folder for report.md and PNGs.",
)
@click.option(
    "--n-random",
    type=click.IntRange(1, 10_000_000),
    default=10_000,
    show_default=True,
    help="Random in-range poses to evaluate.",
)
@click.option("--curves", multiple=True, type=PATH, help="Training log CSVs to plot (repeatable).")
@click.option(
    "--pose",
    "measurement_pose",
    type=PATH,
    default=None,
    help="pose.json whose covariance is the measurement noise (default: samples/pose.json).",
)
@click.option(
    "--vector-policy",
    "vector_policy_path",
    type=PATH,
    default=None,
    help=(
        "Vector-model policy weights, .safetensors (default: shipped; none shipped: those sections skipped)."
    ),
)
@click.option(
    "--n-vector",
    type=click.IntRange(1, 1_000_000),
    default=300,
    show_default=True,
    help="Poses of the paper-vs-vector Monte Carlo (each one vector plan).",
)
@profile_option
@seed_option
def evaluate(
    policy_path, out_dir, n_random, curves, measurement_pose, vector_policy_path, n_vector, profile_path, seed
) -> None:
    """Evaluate a policy: success rate, the paper's Tables 2–3, path length vs the oracle,
    robustness, paper vs vector."""
    from planner.evaluation.evaluate import evaluate as run_evaluation
    from planner.policy.policy_file import load_model_policy, load_policy

    check_output_folder(out_dir, "--out")
    profile = _load_profile(profile_path)
    policy = load_policy(policy_path, profile=profile, contact_model="paper")  # the paper model's policy
    vector_policy = (
        load_model_policy("vector", vector_policy_path, profile=profile)
        if vector_policy_path is not None
        else None
    )
    report = run_evaluation(
        policy,
        profile,
        n_random=n_random,
        seed=seed,
        out_dir=out_dir,
        curve_logs=list(curves),
        measurement_pose=measurement_pose,
        vector_policy=vector_policy,
        n_vector=n_vector,
    )
    _echo(str(report))


@cli.command()
@click.option("--d-b-mm", type=NON_NEGATIVE, default=None, help="Deviation in contact, mm.")
@click.option("--table", "table_path", type=PATH, default=None, help="FE results CSV (d_b_mm,stress_mpa).")
@click.option(
    "--variant",
    type=click.Choice(["normal", "linear"]),
    default="normal",
    show_default=True,
    help="P(damage): normal shear strength, or the paper's linear variant.",
)
@profile_option
def damage(d_b_mm, table_path, variant, profile_path) -> None:
    """Contact stress and P(damage) for a deviation; or fit the stress line to a finite-element table."""
    from planner.model.damage import DamageModel

    if d_b_mm is None and table_path is None:
        raise click.UsageError("give --d-b-mm, --table, or both")
    profile = _load_profile(profile_path)
    if d_b_mm is not None and d_b_mm > profile.outer_radius_mm:
        # A deviation wider than the bore is no contact the stress line describes (and overflows it).
        raise click.BadParameter(
            f"{d_b_mm:g} mm is more than the bore's radius ({profile.outer_radius_mm:g} mm): "
            f"not a contact deviation",
            param_hint="'--d-b-mm'",
        )
    model = (
        DamageModel.from_fe_table(table_path, profile, variant=variant)
        if table_path
        else DamageModel.from_profile(profile, variant=variant)
    )
    document = {"schema": "oring.damage/1", "oring_version": package_version(), "model": model.to_dict()}
    if d_b_mm is not None:
        stress = float(model.stress_mpa(d_b_mm))
        document.update(
            {
                "d_b_mm": rounded(d_b_mm, MM_DECIMALS),
                "stress_mpa": rounded(stress, MM_DECIMALS),
                "p_damage": rounded(float(model.p_damage_at(stress)), MM_DECIMALS),
                "within_d_bmax": bool(d_b_mm <= profile.d_bmax_mm),
            }
        )
        _log(
            f"  d_b {d_b_mm:.4f} mm -> stress {stress:.3f} MPa -> P(damage) {100 * document['p_damage']:.2f}%"
        )
    _emit_json(document, None)


# ---------------------------------------------------------------------------------------- calibrate
@cli.command()
@click.argument("scans", nargs=-1, required=True, type=PATH, metavar="INNER1 OUTER1 [INNER2 OUTER2 ...]")
@click.option(
    "--certificate",
    "certificate_path",
    type=PATH,
    required=True,
    help="The master pair's certificate (TOML: [master], [master.U]; see samples/master_certificate.toml).",
)
@click.option("-o", "--output", type=PATH, required=True, help="Write the station file here (-: stdout).")
@click.option(
    "--temperature-c",
    type=FiniteFloat(-40.0),
    default=None,
    help="The master's temperature when scanned, °C (default: the profile's [scanner] part_temperature_c).",
)
@click.option(
    "--date",
    type=click.DateTime(formats=["%Y-%m-%d"]),
    default=None,
    help="The calibration's date, YYYY-MM-DD (default: the newest scan's, UTC).",
)
@scan_options
@profile_option
@seed_option
def calibrate(
    scans,
    certificate_path,
    output,
    temperature_c,
    date,
    units,
    lever_mm,
    inner_radius_mm,
    outer_radius_mm,
    radius_tolerance_mm,
    mating_plane_mm,
    viewpoint_mm,
    method,
    inner_views,
    outer_views,
    profile_path,
    seed,
) -> None:
    """Calibrate the station on repeated scans of a certified master pair (ISO 15530-3):
    INNER1 OUTER1 [INNER2 OUTER2 ...] -> the station file for --station."""
    from metrology.station import calibrate_station

    if len(scans) % 2:
        raise click.UsageError(f"expected pairs of scans (INNER OUTER ...), got {len(scans)} files")
    if inner_views or outer_views:
        raise click.UsageError(
            "--inner-view/--outer-view: each master scan pair is one INNER and one OUTER file"
        )
    _check_outputs(("-o", output), inputs=(*scans, certificate_path))
    result = calibrate_station(
        list(zip(scans[::2], scans[1::2])),
        certificate_path,
        profile=_load_profile(profile_path),
        temperature_c=temperature_c,
        date=None if date is None else date.date().isoformat(),
        progress=_log,
        output_name=os.path.basename(output),
        units=units,
        lever_mm=lever_mm,
        inner_radius_mm=inner_radius_mm,
        outer_radius_mm=outer_radius_mm,
        radius_tolerance_mm=radius_tolerance_mm,
        mating_plane_offset_mm=mating_plane_mm,
        viewpoint_mm=viewpoint_mm,
        method=method,
        seed=seed,
    )
    _write(output, result.text)
    c = result.calibration
    _log(
        f"  bias: offset ({1000 * c.bias_pose[0]:+.1f}, {1000 * c.bias_pose[1]:+.1f}) µm, tilt "
        f"({1e6 * c.bias_pose[2]:+.0f}, {1e6 * c.bias_pose[3]:+.0f}) µrad, radii "
        f"{1000 * c.bias_radius_mm['inner']:+.1f} / {1000 * c.bias_radius_mm['outer']:+.1f} µm "
        f"over {c.scans} master scans"
    )


# ----------------------------------------------------------------------------------------- assemble
class Timestamp(click.ParamType):
    """An ISO 8601 date and time (no offset: UTC); a bad one is exit 2 naming the option."""

    name = "ISO8601"

    def convert(self, value, param, ctx) -> str:
        from planner.record.document import utc_timestamp

        try:
            return utc_timestamp(value)
        except ValueError as err:
            self.fail(str(err), param, ctx)


@cli.command()
@click.argument("inner", type=PATH)
@click.argument("outer", type=PATH, required=False)
@click.option(
    "-o",
    "--output",
    "out_dir",
    type=PATH,
    required=True,
    help="Folder of the record: pose.json, path.json, moves.csv (SAFE only), record.json, record.html.",
)
@click.option("--serial", default=None, help="Serial number of the assembly.")
@click.option("--inner-id", default=None, help="Identifier of the inner part.")
@click.option("--outer-id", default=None, help="Identifier of the outer part.")
@click.option("--operator", default=None, help="Who scanned and assembles.")
@click.option("--station", default=None, help="Assembly station.")
@click.option(
    "--station-file",
    "station_path",
    type=PATH,
    default=None,
    help="Station calibration (`oring calibrate`), as scan fit's --station FILE (--station is the ID).",
)
@click.option("--scanner", default=None, help="Scanner used.")
@click.option(
    "--timestamp",
    type=Timestamp(),
    default=None,
    help=(
        "Time of the record, ISO 8601 (default: now, UTC); "
        "the same inputs and timestamp give the same record.json."
    ),
)
@click.option("--force", is_flag=True, help="Replace a record the folder already holds.")
@click.option(
    "--archive",
    "archive_url",
    envvar="ORING_ARCHIVE",
    default=None,
    metavar="URL",
    help=(
        "Also store the record here (SPEC §10): sqlite:///PATH, a file path, "
        "or postgresql://… (env ORING_ARCHIVE)."
    ),
)
@scan_options
@search_options
@profile_option
@seed_option
def assemble(
    inner,
    outer,
    out_dir,
    serial,
    inner_id,
    outer_id,
    operator,
    station,
    station_path,
    scanner,
    timestamp,
    force,
    archive_url,
    policy_path,
    candidates,
    beam_width,
    profile_path,
    seed,
    **scan,
) -> None:
    """Scan fit, plan and the assembly record in one step (exit 0 SAFE, 4 NO-GO, 3 REFUSED; the record is
    written in each case). With one file (SCENE), both parts are found in it, as by `oring scan fit`."""
    # ``scan``: the scan_options (``--units`` … ``--outer-view``), named as ScanOptions' fields.
    from planner.record import Identification, PlanOptions
    from planner.record import assemble as run_assembly

    # A bad URL is refused before any work; assemble alone creates an archive where there is none.
    archive = _open_archive(archive_url, create=True) if archive_url else None
    result = run_assembly(
        inner,
        outer,
        out_dir,
        identification=Identification(
            serial=serial,
            inner_id=inner_id,
            outer_id=outer_id,
            operator=operator,
            station=station,
            scanner=scanner,
            timestamp=timestamp,
        ),
        scan=_scan_options(scan, seed=seed, station=station_path),
        plan_options=PlanOptions(
            policy=policy_path, n_candidates=candidates, beam_width=beam_width, seed=seed
        ),
        profile=profile_path,
        progress=_log,
        force=force,
    )
    for line in (*result.notes, *result.reasons):
        _log(line)
    _log("wrote " + ", ".join(result.written))
    _log(f"{result.outcome}: record in {os.path.join(out_dir, 'record.html')}")
    if archive is not None:
        _archive_record(archive, result, out_dir)
    sys.exit(result.exit_code)


def _scan_options(values: dict, *, seed: int, station: str | None) -> ScanOptions:
    """The record's ScanOptions of the scan_options' ``values`` (a list of views, a viewpoint: tuples)."""
    viewpoint = values["viewpoint_mm"]
    return ScanOptions(
        **{
            **values,
            "viewpoint_mm": None if viewpoint is None else tuple(viewpoint),
            "inner_views": tuple(values["inner_views"]),
            "outer_views": tuple(values["outer_views"]),
        },
        seed=seed,
        station=station,
    )


def _archive_record(archive, result, out_dir: str) -> None:
    """Store the written record ``result`` (AssemblyResult) in ``archive`` and close it; a record it
    refuses exits 3 (the record in ``out_dir`` stays)."""
    from planner.archive.front import archive_assembly

    try:
        stored = archive_assembly(archive, result.written, result.record)
    except InputError as err:
        _log(f"error: {err}; the record in {out_dir} is not archived")
        sys.exit(EXIT_INPUT)
    finally:
        archive.close()
    again = " (already there)" if stored.already else ""
    _log(f"archived in {archive.shown}: assembly {stored.assembly_id}, revision {stored.revision}{again}")


# ------------------------------------------------------------------------------------------- records
def _open_archive(url: str, create: bool = False):
    """The archive of ``--archive URL``; only ``assemble`` (``create``) makes one where there is none."""
    from planner.archive.store import open_archive

    return open_archive(url, create=create)


archive_option = click.option(
    "--archive",
    "archive_url",
    envvar="ORING_ARCHIVE",
    required=True,
    metavar="URL",
    help="The archive: sqlite:///PATH, a file path, or postgresql://… (env ORING_ARCHIVE).",
)
#: The records' filters, as list, export and spc take them.
filter_options = _options(
    click.option("--since", default=None, help="From this time on (ISO 8601, or a date; UTC)."),
    click.option("--until", default=None, help="Up to this time (ISO 8601, or a date: its whole day; UTC)."),
    click.option("--station", default=None, help="Only this station's records."),
    click.option(
        "--outcome", type=click.Choice(["SAFE", "NO-GO", "REFUSED"]), default=None, help="Current outcome."
    ),
    click.option("--serial", default=None, help="Only this serial's records."),
)


def _filters(since, until, station, outcome, serial):
    from planner.archive.front import make_filters

    return make_filters(since, until, station, outcome, serial)


@cli.group()
def records() -> None:
    """The archive of assembly records: list, show, export, spc, replan (SPEC §10)."""


@records.command("list")
@archive_option
@filter_options
@click.option("--json", "as_json", is_flag=True, help="JSON on stdout instead of a table.")
def records_list(archive_url, since, until, station, outcome, serial, as_json) -> None:
    """Each archived assembly at its current revision (time order)."""
    from planner.archive.front import listing, listing_lines

    filters = _filters(since, until, station, outcome, serial)
    with _open_archive(archive_url) as archive:
        rows = listing(archive, filters)
    if as_json:
        _emit_json({"records": rows}, None)
    else:
        _echo("\n".join(listing_lines(rows)))
    _log(f"{len(rows)} record(s)")


@records.command("show")
@click.argument("serial")
@archive_option
@click.option(
    "--html", "html_path", type=PATH, default=None, help="Write the record's page (record.html) here."
)
def records_show(serial, archive_url, html_path) -> None:
    """Every record of SERIAL with its revisions (JSON on stdout)."""
    from planner.archive.front import show

    _check_outputs(("--html", html_path))
    with _open_archive(archive_url) as archive:
        shown = show(archive, serial)
    if html_path is not None:
        if shown.page is None:
            raise InputError(f"--archive: the record of {serial!r} has no page (record.html)")
        _write(html_path, shown.page)
    if shown.page_note:
        _log(f"note: {shown.page_note}")
    _emit_json({"serial": serial, "assemblies": shown.assemblies}, None)


@records.command("export")
@archive_option
@click.option(
    "--format", "fmt", type=click.Choice(["dfq", "csv", "parquet"]), required=True, help="File format."
)
@click.option("-o", "--output", type=PATH, required=True, help="The file to write (-: stdout).")
@filter_options
def records_export(archive_url, fmt, output, since, until, station, outcome, serial) -> None:
    """The characteristics of the records as DFQ (Q-DAS AQDEF), CSV or Parquet."""
    from planner.archive.front import export

    _check_outputs(("-o", output))
    filters = _filters(since, until, station, outcome, serial)
    with _open_archive(archive_url) as archive:
        data, count = export(archive, fmt, filters)
    _write(output, data)
    _log(f"{count} record(s) exported as {fmt}")


@records.command("spc")
@click.argument("characteristic")
@archive_option
@filter_options
@click.option("-o", "--output", type=PATH, default=None, help="The chart's page (HTML).")
@click.option("--plot", "plot_path", type=PATH, default=None, help="The chart as a figure (.png or .svg).")
@click.option("--json", "as_json", is_flag=True, help="The chart's document (SPEC §10) on stdout.")
@click.option(
    "--subgroup", type=click.IntRange(1, 25), default=1, show_default=True, help="Subgroup size (X̄–R)."
)
def records_spc(
    characteristic, archive_url, since, until, station, outcome, serial, output, plot_path, as_json, subgroup
):
    """Control chart, Western Electric rules, Cp and Cpk of one characteristic (its name or symbol)."""
    import tempfile

    from planner.archive.front import spc_input
    from planner.archive.spc import chart_document, chart_page, control_chart, write_chart_figure

    _check_outputs(("-o", output), ("--plot", plot_path))
    filters = _filters(since, until, station, outcome, serial)
    with _open_archive(archive_url) as archive:
        data = spc_input(archive, characteristic, filters)
    if data.note:
        _log(f"note: {data.note}")
    chart = control_chart(
        data.values,
        data.serials,
        characteristic=data.name,
        unit=data.unit,
        lower_limit=data.lower_limit,
        upper_limit=data.upper_limit,
        subgroup_size=subgroup,
    )
    if output is not None:
        _write(output, chart_page(chart))
    if plot_path is not None:
        with tempfile.TemporaryDirectory() as folder:
            staged = os.path.join(folder, "chart." + plot_format(plot_path))
            write_chart_figure(chart, staged)
            with open(staged, "rb") as handle:
                _write(plot_path, handle.read())
    document = chart_document(chart)
    if as_json:
        _emit_json(document, None)
    else:
        shown = lambda key: "-" if document[key] is None else document[key]
        _echo(
            f"{data.name}: {len(data.values)} values, centre {shown('centre_line')}, "
            f"LCL {shown('lcl')}, UCL {shown('ucl')}, Cpk {shown('cpk')}"
        )


@records.command("replan")
@archive_option
@click.option(
    "--profile",
    "profile_path",
    type=PATH,
    required=True,
    metavar="default|paper|FILE",
    help="The new profile.",
)
@click.option("--policy", "policy_path", type=PATH, default=None, help="Weights trained for the new profile.")
@click.option(
    "--scheduler", default="local", show_default=True, help="'local' (a LocalCluster) or tcp://HOST:PORT."
)
@click.option(
    "--workers", type=click.IntRange(1, 64), default=2, show_default=True, help="Local worker processes."
)
def records_replan(archive_url, profile_path, policy_path, scheduler, workers) -> None:
    """Every archived pose replanned under a new profile on Dask, stored as new revisions
    beside the originals."""
    import shlex

    from planner.archive.front import changed_lines
    from planner.archive.replan import replan_archive, replan_context

    words = ["oring", "records", "replan", "--profile", profile_path]
    words += ["--policy", policy_path] if policy_path else []
    context = replan_context(profile_path, policy_path, " ".join(shlex.quote(str(w)) for w in words))
    with _open_archive(archive_url) as archive:
        result = replan_archive(archive, context, scheduler=scheduler, workers=workers, progress=_log)
    _log(
        f"replan: {result.stored} revision(s) stored, {result.skipped} record(s) without a pose skipped, "
        f"{len(result.changed)} outcome(s) changed, {result.seconds:.1f} s on {result.workers} worker(s)"
    )
    _echo("\n".join(changed_lines(result.changed)))


# ------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the CLI and map failures to SPEC §7's exit codes, one line on stderr.

    A command that ends without its result (any exit but 0) leaves none of the outputs it was asked for:
    what an earlier run left there is removed. A reader that closed stdout or stderr early (``| head``)
    ends the command quietly, as a shell's pipeline expects."""
    _keep_freed_arrays_for_reuse()
    _PENDING_OUTPUTS.clear()
    try:
        _run(argv)
    except SystemExit as done:
        if done.code not in (0, None):
            _withdraw_pending_outputs()
        raise
    except StdoutClosed:
        # The reader of stdout went away before the result was all written (``| head``): quiet, and the
        # shell's code for a pipe closed under a writer (128 + SIGPIPE), not a bug's 1.
        _silence(sys.stdout)
        _silence(sys.stderr)
        for target in list(_PENDING_OUTPUTS):
            try:
                withdraw_output(target)
            except InputError:
                pass
        _PENDING_OUTPUTS.clear()
        sys.exit(EXIT_CLOSED_STREAM)


#: glibc's ``mallopt`` parameters (malloc.h) and the values set: below 32 MiB (glibc's largest mmap
#: threshold) a block comes from the heap, and up to 1 GiB free at the heap's top stays there.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES, _TRIM_THRESHOLD_BYTES = 32 << 20, 1 << 30


def _keep_freed_arrays_for_reuse() -> bool:
    """Have glibc's malloc reuse a freed array's memory for the next one; True where it was set.

    A fit allocates and frees arrays of a few to tens of MB over and over (a million points' residuals,
    Jacobians, masks). By default glibc hands many of them back to the kernel (a mapped block unmapped,
    the heap's top trimmed), and the next array is faulted in again page by page: kernel time that a
    fit of a large scan spends on nothing. The same bytes are computed either way. The setting is the
    process's, for the rest of its life (a Python caller of :func:`main` keeps it too); setting it again
    changes nothing. Nothing is done where the C library is not glibc or where the caller set malloc's
    own tunables (theirs win).
    """
    tunables = ("GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")
    if any(name in os.environ for name in tunables):
        return False
    try:
        if not os.confstr("CS_GNU_LIBC_VERSION"):
            return False
        mallopt = ctypes.CDLL(None).mallopt
    except (AttributeError, ValueError, OSError, ImportError):  # no confstr, no such name, no libc symbols
        return False
    # The threshold first: a trim threshold set alone would fix the mmap threshold at its 128 kB default
    # (setting either ends glibc's own adjustment of both), and every array would be mapped anew.
    return bool(
        mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
        and mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES)
    )


def _run(argv: list[str] | None) -> None:
    """The CLI, its failures mapped to exit codes (:func:`main`)."""
    try:
        cli.main(args=argv, prog_name="oring", standalone_mode=False)
    except click.exceptions.Exit as done:
        sys.exit(done.exit_code)
    except (click.exceptions.Abort, KeyboardInterrupt):  # click turns Ctrl-C into Abort
        _log("interrupted")
        sys.exit(EXIT_INTERRUPTED)
    except _NO_ARGS_IS_HELP as err:  # `oring` or `oring scan` alone: the help, as click shows it
        err.show()
        sys.exit(EXIT_USAGE)
    except click.ClickException as err:
        # One line, as for every other error: the command, the option, what is wrong.
        context = getattr(err, "ctx", None)
        where = f"{context.command_path}: " if context is not None else ""
        hint = f" (see {context.command_path} --help)" if context is not None else ""
        _log(f"error: {where}{' '.join(err.format_message().split())}{hint}")
        sys.exit(EXIT_USAGE)
    except InputError as err:
        _log(f"error: {err}")
        sys.exit(EXIT_INPUT)
    except NoSafePathError as err:
        _log(f"no safe path: {err}")
        sys.exit(EXIT_NO_SAFE_PATH)
    except MemoryError:
        # An input too large for this machine's memory is refused like any other input.
        _log("error: out of memory: the input is too large for this machine (downsample or crop the scan)")
        sys.exit(EXIT_INPUT)
    except StdoutClosed:
        raise
    except Exception as err:  # noqa: BLE001 - the one place that turns errors into exit codes
        if os.environ.get("ORING_DEBUG"):
            raise
        _log(f"unexpected error: {type(err).__name__}: {err} (set ORING_DEBUG=1 for a traceback)")
        sys.exit(EXIT_UNEXPECTED)
    sys.exit(EXIT_OK)


#: click (≥ 8.2) raises this, with the help as its message, for a group called without a command.
_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


if __name__ == "__main__":
    main()
