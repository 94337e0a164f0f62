"""``oring``: the command line, a thin shell over the ``metrology`` and ``planner`` APIs.

Each command parses its options, calls the API, prints JSON to stdout (or ``-o FILE``, written
atomically) and a human summary to stderr, and exits with SPEC §7's code: 0 done, 2 usage, 3 input
unreadable or invalid, 4 no safe path, 1 anything unexpected. Heavy libraries (open3d, torch) are
imported inside the commands, so ``oring --help`` answers at once.
"""

from __future__ import annotations

import json
import os
import sys

import click

EXIT_OK, EXIT_UNEXPECTED, EXIT_USAGE, EXIT_INPUT, EXIT_NO_SAFE_PATH = 0, 1, 2, 3, 4
UNITS = click.Choice(["mm", "m", "in"])


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("oring")
    except PackageNotFoundError:
        return "0.0.0+unknown"


def _log(message: str) -> None:
    click.echo(message, err=True)


def _dump_json(document: dict) -> str:
    return json.dumps(document, indent=2, sort_keys=False, allow_nan=False) + "\n"


def _emit_json(document: dict, output: str | None) -> None:
    """Write a JSON document to ``output`` atomically, or to stdout."""
    text = _dump_json(document)
    if output:
        from metrology.io import atomic_write_text

        atomic_write_text(output, text)
        _log(f"wrote {output}")
    else:
        click.echo(text, nl=False)


def _load_profile(path: str | None):
    from planner.profile import load_profile

    return load_profile(path)


profile_option = click.option(
    "--profile", "profile_path", type=click.Path(dir_okay=False), default=None,
    help="Device profile (TOML, SPEC §6); default: the one shipped in the package.",
)
seed_option = click.option("--seed", type=int, default=0, show_default=True, help="Random seed (same seed, same output).")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="oring", prog_name="oring")
def cli() -> None:
    """Point-cloud metrology and O-ring-safe assembly planning for dual-spigot sealed cavities."""


# --------------------------------------------------------------------------------------------- scan
@cli.group()
def scan() -> None:
    """Fit cylinders to laser scans and measure the relative pose of the two parts."""


@scan.command("fit")
@click.argument("inner", type=click.Path(dir_okay=True))
@click.argument("outer", type=click.Path(dir_okay=True))
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None, help="Write pose.json here (default: stdout).")
@click.option("--units", type=UNITS, default="mm", show_default=True, help="Length unit of both scans.")
@click.option("--lever-mm", type=float, default=None, help="Lever d of Eq. 5 (default: the profile's lever_mm).")
@click.option("--inner-radius-mm", type=float, default=None, help="Nominal spigot radius (default: the profile's).")
@click.option("--outer-radius-mm", type=float, default=None, help="Nominal bore radius (default: the profile's).")
@click.option("--radius-tolerance-mm", type=float, default=1.0, show_default=True, help="Half-width of the radius window.")
@click.option("--mating-plane-mm", type=float, default=0.0, show_default=True,
              help="Axial offset of the mating plane from the bore's front edge.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None, help="Residual maps and axes (PNG).")
@profile_option
@seed_option
def scan_fit(inner, outer, output, units, lever_mm, inner_radius_mm, outer_radius_mm, radius_tolerance_mm,
             mating_plane_mm, plot_path, profile_path, seed) -> None:
    """Fit both parts and write their relative pose (d_a, θ, d_b: the paper's Eqs. 4–5) as pose.json."""
    from metrology.measure import measure_pair
    from metrology.pose import pose_document

    profile = _load_profile(profile_path)
    settings = {
        "units": units,
        "lever_mm": lever_mm if lever_mm is not None else profile.lever_mm,
        "inner_radius_mm": inner_radius_mm if inner_radius_mm is not None else profile.inner_radius_mm,
        "outer_radius_mm": outer_radius_mm if outer_radius_mm is not None else profile.outer_radius_mm,
        "radius_tolerance_mm": radius_tolerance_mm,
        "mating_plane_offset_mm": mating_plane_mm,
        "seed": seed,
    }
    m = measure_pair(
        inner, outer, units=units, inner_radius_mm=settings["inner_radius_mm"],
        outer_radius_mm=settings["outer_radius_mm"], radius_tolerance_mm=radius_tolerance_mm,
        lever_mm=settings["lever_mm"], mating_plane_offset_mm=mating_plane_mm, seed=seed,
    )
    document = pose_document(m.pose, m.inner_fit, m.outer_fit, version=_version(), settings=settings)
    _emit_json(document, output)
    p = m.pose
    for name, fit in (("inner", m.inner_fit), ("outer", m.outer_fit)):
        _log(f"  {name}: r = {fit.cylinder.radius:.4f} ± {fit.sigma_radius_mm:.4f} mm, "
             f"{int(fit.inlier_mask.sum())}/{fit.n_points} inliers, RMS {1000 * fit.rms_residual_mm:.1f} µm, "
             f"arc {fit.arc_deg:.0f}°")
    _log(f"  d_a = {p.d_a_mm:.4f} ± {p.sigma_d_a_mm:.4f} mm   θ = {p.theta_deg:.4f} ± {p.sigma_theta_deg:.4f}°   "
         f"d_b = {p.d_b_mm:.4f} ± {p.sigma_d_b_mm:.4f} mm (lever {p.lever_mm:g} mm)")
    if plot_path:
        from metrology.plot import plot_fit_residuals

        plot_fit_residuals(
            [("inner " + os.path.basename(inner), m.inner_fit, m.inner_cloud.points),
             ("outer " + os.path.basename(outer), m.outer_fit, m.outer_cloud.points)],
            pose=document, path=plot_path,
        )
        _log(f"wrote {plot_path}")


@scan.command("cylinder")
@click.argument("cloud", type=click.Path(dir_okay=True))
@click.option("--units", type=UNITS, default="mm", show_default=True, help="Length unit of the scan.")
@click.option("--radius-mm", type=float, default=None, help="Nominal radius (default: the cylinder with most inliers).")
@click.option("--radius-tolerance-mm", type=float, default=None,
              help="Half-width of the radius window (default: 1 mm, or 25% of the radius when larger).")
@click.option("--role", type=click.Choice(["inner", "outer"]), default=None, help="Convex spigot or concave bore.")
@click.option("--json", "as_json", is_flag=True, help="Print the fit as JSON (pose.json's inner/outer object).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None, help="Residual map (PNG).")
@seed_option
def scan_cylinder(cloud, units, radius_mm, radius_tolerance_mm, role, as_json, plot_path, seed) -> None:
    """Fit one cylinder to one cloud."""
    from metrology.fit import fit_cylinder, to_dict
    from metrology.io import read_cloud

    if radius_tolerance_mm is None:
        radius_tolerance_mm = max(1.0, 0.25 * radius_mm) if radius_mm else 1.0
    points = read_cloud(cloud, units=units, seed=seed)
    fit = fit_cylinder(points, nominal_radius_mm=radius_mm, role=role, radius_tolerance_mm=radius_tolerance_mm, seed=seed)
    c = fit.cylinder
    summary = (f"{cloud}: radius {c.radius:.4f} ± {fit.sigma_radius_mm:.4f} mm, axis through "
               f"({c.point[0]:.3f}, {c.point[1]:.3f}, {c.point[2]:.3f}) mm along "
               f"({c.direction[0]:.5f}, {c.direction[1]:.5f}, {c.direction[2]:.5f}), "
               f"{int(fit.inlier_mask.sum())}/{fit.n_points} inliers, RMS {1000 * fit.rms_residual_mm:.1f} µm, "
               f"arc {fit.arc_deg:.0f}°, length {fit.axial_range_mm[1] - fit.axial_range_mm[0]:.2f} mm")
    if as_json:
        _emit_json(to_dict(fit), None)
        _log(summary)
    else:
        click.echo(summary)
    if plot_path:
        from metrology.plot import plot_fit_residuals

        plot_fit_residuals([(os.path.basename(cloud), fit, points.points)], pose=None, path=plot_path)
        _log(f"wrote {plot_path}")


# ------------------------------------------------------------------------------------------ samples
@cli.group()
def samples() -> None:
    """Synthetic scans of the device with known truth."""


@samples.command("make")
@click.option("-o", "--output", "folder", type=click.Path(file_okay=False), required=True, help="Folder for inner.ply, outer.ply, truth.json.")
@click.option("--d-a-mm", type=float, default=0.09, show_default=True, help="Offset of the inner axis at the mating plane.")
@click.option("--theta-deg", type=float, default=0.05, show_default=True, help="Tilt between the axes.")
@click.option("--direction-deg", type=float, default=0.0, show_default=True, help="Direction of the offset.")
@click.option("--tilt-direction-deg", type=float, default=None, help="Direction of the tilt (default: the offset's).")
@click.option("--gap-mm", type=float, default=5.0, show_default=True, help="Axial gap before docking.")
@click.option("--noise-mm", type=float, default=0.02, show_default=True, help="Scanner noise along the beam (1σ).")
@click.option("--arc-deg", type=float, default=360.0, show_default=True, help="Angular coverage of the scan.")
@click.option("--outliers", type=float, default=0.0, show_default=True, help="Fraction of stray points.")
@click.option("--fixture-plane", is_flag=True, help="Add a fixture plane under the parts.")
@click.option("--points", "points_per_part", type=int, default=100_000, show_default=True, help="Points per part (about).")
@click.option("--units", type=UNITS, default="mm", show_default=True, help="Length unit of the written files.")
@profile_option
@seed_option
def samples_make(folder, d_a_mm, theta_deg, direction_deg, tilt_direction_deg, gap_mm, noise_mm, arc_deg, outliers,
                 fixture_plane, points_per_part, units, profile_path, seed) -> None:
    """Write a synthetic scan pair with its truth (inner.ply, outer.ply, truth.json)."""
    from metrology.simulate import DeviceGeometry, make_scans, write_pair

    profile = _load_profile(profile_path)
    geometry = DeviceGeometry.from_radii(profile.inner_radius_mm, profile.outer_radius_mm)
    pair = make_scans(
        d_a_mm=d_a_mm, theta_deg=theta_deg, offset_direction_deg=direction_deg,
        tilt_direction_deg=tilt_direction_deg, gap_mm=gap_mm, noise_mm=noise_mm, arc_deg=arc_deg,
        outlier_fraction=outliers, fixture_plane=fixture_plane, units=units,
        points_per_part=points_per_part, geometry=geometry, lever_mm=profile.lever_mm, seed=seed,
    )
    paths = write_pair(pair, folder)
    for path in (paths.inner, paths.outer, paths.truth):
        click.echo(str(path))


# --------------------------------------------------------------------------------------------- plan
def _pose_from_file(path: str) -> dict:
    """The planner's inputs from a pose.json, validated (SPEC §7: exit 3 on anything wrong)."""
    import math

    from metrology.io import InputError

    try:
        with open(path, "rb") as handle:
            document = json.loads(handle.read().decode("utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a pose.json") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(document, dict):
        raise InputError(f"{path}: not a pose document (a JSON object is expected)")
    if document.get("schema") != "oring.pose/1":
        raise InputError(f"{path}: unknown schema {document.get('schema')!r} (expected 'oring.pose/1')")
    pose = {}
    for key in ("d_a_mm", "theta_deg", "direction_deg", "lever_mm"):
        value = document.get(key)
        if value is None:
            raise InputError(f"{path}: field '{key}' is missing")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{path}: field '{key}' is not a finite number ({value!r})")
        if key != "direction_deg" and value < 0:
            raise InputError(f"{path}: field '{key}' is negative ({value})")
        pose[key] = float(value)
    return pose


@cli.command()
@click.option("--from-scan", "pose_path", type=click.Path(dir_okay=True), default=None, help="pose.json from `oring scan fit`.")
@click.option("--d-a-mm", type=float, default=None, help="Offset at the mating plane (without a scan).")
@click.option("--theta-deg", type=float, default=None, help="Tilt between the axes (without a scan).")
@click.option("--direction-deg", type=float, default=0.0, show_default=True, help="Offset direction (without a scan).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None, help="Write path.json here (default: stdout).")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False), default=None, help="Machine moves, one row a step.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None, help="The path in the deviation plane (PNG).")
@click.option("--policy", "policy_path", type=click.Path(dir_okay=False), default=None, help="Policy weights (default: shipped).")
@click.option("--candidates", type=click.IntRange(min=1), default=32, show_default=True, help="Greedy plus sampled candidate paths.")
@click.option("--beam-width", type=click.IntRange(min=0), default=16, show_default=True, help="Width of the Q-guided beam search (0: off).")
@profile_option
@seed_option
def plan(pose_path, d_a_mm, theta_deg, direction_deg, output, csv_path, plot_path, policy_path, candidates,
         beam_width, profile_path, seed) -> None:
    """Plan an O-ring-safe correction path for a measured pose (exit 4 when none is safe)."""
    if pose_path is None and (d_a_mm is None or theta_deg is None):
        raise click.UsageError("give --from-scan pose.json, or both --d-a-mm and --theta-deg")
    if pose_path is not None and (d_a_mm is not None or theta_deg is not None):
        raise click.UsageError("--from-scan and --d-a-mm/--theta-deg exclude each other")
    profile = _load_profile(profile_path)
    if pose_path is not None:
        pose = _pose_from_file(pose_path)
        if abs(pose["lever_mm"] - profile.lever_mm) > 1e-9:
            _log(f"note: {pose_path} used lever {pose['lever_mm']:g} mm; the profile's {profile.lever_mm:g} mm is used")
        d_a_mm, theta_deg, direction_deg = pose["d_a_mm"], pose["theta_deg"], pose["direction_deg"]
    else:
        for name, value in (("--d-a-mm", d_a_mm), ("--theta-deg", theta_deg)):
            if value < 0 or value != value:
                raise click.BadParameter(f"must be a non-negative number, got {value}", param_hint=name)

    from planner.check import require_feasible

    require_feasible(d_a_mm, theta_deg, profile)  # an impossible pose needs no network: exit 4 at once

    from planner.path import moves_csv
    from planner.policy import load_policy, plan as plan_path

    policy = load_policy(policy_path, profile=profile)
    result = plan_path(d_a_mm, theta_deg, direction_deg, profile=profile, policy=policy, n_candidates=candidates,
                       beam_width=beam_width, seed=seed)
    document = result.document
    _emit_json(document, output)
    if csv_path:
        from metrology.io import atomic_write_text

        atomic_write_text(csv_path, moves_csv(result.path))
        _log(f"wrote {csv_path}")
    if plot_path:
        from planner.baselines import DirectPlanner, plan_path
        from planner.plot import plot_path as draw

        draw(result.path, profile, plot_path, direct=plan_path(DirectPlanner(), result.path.pose, profile))
        _log(f"wrote {plot_path}")
    s, d = document["summary"], document["direct"]
    _log(f"  planned: {s['n_steps']} moves, peak contact d_b {s['max_contact_d_b_mm']:.3f} mm, "
         f"P(damage) {100 * s['p_damage']:.2f}% -> {'SAFE' if s['safe'] else 'NOT SAFE'}")
    _log(f"  direct insertion: peak contact d_b {d['max_contact_d_b_mm']:.3f} mm, P(damage) {100 * d['p_damage']:.2f}% "
         f"-> {'safe' if d['safe'] else 'damages the O-rings'}")
    if not s["safe"]:
        _log(f"no safe path: {result.reason}")
        sys.exit(EXIT_NO_SAFE_PATH)


# -------------------------------------------------------------------------------------- train, eval
@cli.command()
@click.option("--algo", type=click.Choice(["ddqn", "dqn"]), default="ddqn", show_default=True, help="Dueling double-DQN or plain DQN.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="Weights file to write (.pt).")
@click.option("--steps", "total_env_steps", type=click.IntRange(min=1), default=None, help="Environment steps (default: the config's).")
@click.option("--log-csv", type=click.Path(dir_okay=False), default=None, help="Training log (default: next to the weights).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None, help="Training curve (default: next to the weights).")
@click.option("--dueling/--no-dueling", default=None,
              help="Dueling head (default: on for ddqn, off for plain dqn, as in the paper's Fig. 17).")
@click.option("--device", type=click.Choice(["auto", "cpu", "cuda"]), default="cpu", show_default=True, help="Torch device.")
@profile_option
@seed_option
def train(algo, output, total_env_steps, log_csv, plot_path, dueling, device, profile_path, seed) -> None:
    """Train a planner policy on the assembly environment (progress on stderr)."""
    import dataclasses

    from planner.dqn import TrainConfig, train as run_training
    from planner.policy import save_policy
    from planner.plot import plot_training

    profile = _load_profile(profile_path)
    config = TrainConfig(algo=algo, dueling=(algo == "ddqn") if dueling is None else dueling, seed=seed, device=device)
    if total_env_steps is not None:
        config = dataclasses.replace(config, total_env_steps=total_env_steps)
    stem = os.path.splitext(output)[0]
    log_csv = log_csv or stem + "_log.csv"
    plot_path = plot_path or stem + "_curve.png"
    result = run_training(config, profile, log_csv=log_csv)
    save_policy(result, output, profile=profile)
    plot_training({algo: log_csv}, plot_path)
    _log(f"wrote {output}, {log_csv}, {plot_path}")
    click.echo(output)


@cli.command()
@click.option("--policy", "policy_path", type=click.Path(dir_okay=False), default=None, help="Policy weights (default: shipped).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="evaluation", show_default=True, help="Folder for report.md and PNGs.")
@click.option("--n-random", type=click.IntRange(min=1), default=10_000, show_default=True, help="Random in-range poses to evaluate.")
@click.option("--curves", multiple=True, type=click.Path(dir_okay=False), help="Training log CSVs to plot (repeatable).")
@profile_option
@seed_option
def evaluate(policy_path, out_dir, n_random, curves, profile_path, seed) -> None:
    """Evaluate a policy: success rate, the paper's Tables 2–3, path length vs the oracle, robustness."""
    from planner.evaluate import evaluate as run_evaluation
    from planner.policy import load_policy

    profile = _load_profile(profile_path)
    policy = load_policy(policy_path, profile=profile)
    report = run_evaluation(policy, profile, n_random=n_random, seed=seed, out_dir=out_dir, curve_logs=list(curves))
    click.echo(str(report))


@cli.command()
@click.option("--d-b-mm", type=float, default=None, help="Deviation in contact, mm.")
@click.option("--table", "table_path", type=click.Path(dir_okay=True), default=None, help="FE results CSV (d_b_mm,stress_mpa).")
@click.option("--variant", type=click.Choice(["normal", "linear"]), default="normal", show_default=True,
              help="P(damage): normal shear strength, or the paper's linear variant.")
@profile_option
def damage(d_b_mm, table_path, variant, profile_path) -> None:
    """Contact stress and P(damage) for a deviation; or fit the stress line to a finite-element table."""
    from planner.damage import DamageModel

    if d_b_mm is None and table_path is None:
        raise click.UsageError("give --d-b-mm, --table, or both")
    if d_b_mm is not None and not (d_b_mm >= 0):
        raise click.BadParameter(f"must be a non-negative number, got {d_b_mm}", param_hint="--d-b-mm")
    profile = _load_profile(profile_path)
    model = DamageModel.from_fe_table(table_path, profile, variant=variant) if table_path else DamageModel.from_profile(profile, variant=variant)
    document = {"schema": "oring.damage/1", "oring_version": _version(), "model": model.to_dict()}
    if d_b_mm is not None:
        stress = float(model.stress_mpa(d_b_mm))
        document.update({
            "d_b_mm": round(d_b_mm, 6),
            "stress_mpa": round(stress, 6),
            "p_damage": round(float(model.p_damage_at(stress)), 6),
            "within_d_bmax": bool(d_b_mm <= profile.d_bmax_mm),
        })
        _log(f"  d_b {d_b_mm:.4f} mm -> stress {stress:.3f} MPa -> P(damage) {100 * document['p_damage']:.2f}%")
    _emit_json(document, None)


# ------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the CLI and map failures to SPEC §7's exit codes, one line on stderr."""
    try:
        cli.main(args=argv, prog_name="oring", standalone_mode=False)
    except click.exceptions.Exit as done:
        sys.exit(done.exit_code)
    except click.exceptions.Abort:
        _log("aborted")
        sys.exit(EXIT_UNEXPECTED)
    except click.ClickException as err:
        err.show()
        sys.exit(EXIT_USAGE)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        _log("interrupted")
        sys.exit(EXIT_UNEXPECTED)
    except Exception as err:  # noqa: BLE001 - the one place that turns errors into exit codes
        from metrology.io import InputError

        no_safe = _no_safe_path_error()
        if isinstance(err, InputError):
            _log(f"error: {err}")
            sys.exit(EXIT_INPUT)
        if no_safe is not None and isinstance(err, no_safe):
            _log(f"no safe path: {err}")
            sys.exit(EXIT_NO_SAFE_PATH)
        if os.environ.get("ORING_DEBUG"):
            raise
        _log(f"unexpected error: {type(err).__name__}: {err} (set ORING_DEBUG=1 for a traceback)")
        sys.exit(EXIT_UNEXPECTED)
    sys.exit(EXIT_OK)


def _no_safe_path_error():
    """The planner's NoSafePathError class, if the planner is importable (it is light: no torch)."""
    try:
        from planner.check import NoSafePathError
    except ImportError:
        return None
    return NoSafePathError


if __name__ == "__main__":
    main()
