"""The `oring` command end to end: outputs, determinism, exit codes (SPEC §7), clean errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_runner import run_oring as run
from conftest import REPO
from documents import assert_same_document, load_printed
from pose_docs import pose_document, write_pose

ORING = [sys.executable, "-c", "import cli; cli.main()"]


def run_process(*args, cwd=None, check_exit=None):
    """`oring ARGS` as its own process: for what the process boundary decides (exit status, imports)."""
    proc = subprocess.run(
        ORING + [str(a) for a in args],
        capture_output=True,
        text=True,
        cwd=cwd or REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        timeout=300,
    )
    if check_exit is not None:
        assert proc.returncode == check_exit, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    return proc


def assert_one_clean_error_line(proc, *fragments):
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_help_imports_neither_torch_nor_open3d():
    code = (
        "import sys, cli\n"
        "try:\n    cli.main(['--help'])\nexcept SystemExit:\n    pass\n"
        "for name in ('torch', 'open3d', 'trimesh', 'gymnasium', 'matplotlib'):\n"
        "    assert name not in sys.modules, name\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "scan" in proc.stdout and "plan" in proc.stdout


def test_scan_fit_loads_no_planner_model_and_no_package_metadata_reader(nominal_pair, tmp_path):
    # Imports paid only where used: `--env`'s choices are plain names, the version a plain dist-info's.
    code = (
        "import sys, cli\n"
        "try:\n    cli.main(sys.argv[1:])\nexcept SystemExit as done:\n    assert done.code == 0, done.code\n"
        "models = {'planner.model.registry', 'planner.model.paper', 'planner.model.vector'}\n"
        "assert not models & set(sys.modules), models & set(sys.modules)\n"
        "assert 'importlib.metadata' not in sys.modules\n"
    )
    pair = [str(nominal_pair["inner"]), str(nominal_pair["outer"])]
    command = [sys.executable, "-c", code, "scan", "fit", *pair, "-o", str(tmp_path / "p.json")]
    proc = subprocess.run(command, capture_output=True, text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_scan_fit_runs_and_gives_the_same_bytes_where_mallopt_is_unavailable(nominal_pair, tmp_path):
    # The allocator's setting (cli.main) is glibc's alone: without it (another C library: no confstr, or
    # no mallopt among the process's symbols) the command runs all the same, to the same bytes.
    preludes = (
        "",
        "import os\ndel os.confstr\n",
        "import ctypes\nctypes.CDLL = lambda name: (_ for _ in ()).throw(OSError('no libc'))\n",
    )
    outputs = []
    for prelude in preludes:
        out = tmp_path / f"pose{len(outputs)}.json"
        code = prelude + "import sys, cli\ncli.main(sys.argv[1:])\n"
        pair = [str(nominal_pair["inner"]), str(nominal_pair["outer"])]
        command = [sys.executable, "-c", code, "scan", "fit", *pair, "-o", str(out)]
        proc = subprocess.run(command, capture_output=True, text=True, cwd=REPO, timeout=60)
        assert proc.returncode == 0, proc.stderr
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1] == outputs[2]


def test_the_allocator_is_set_on_glibc_only_and_never_over_the_callers_tunables(monkeypatch):
    import cli

    if not hasattr(os, "confstr") or not os.confstr("CS_GNU_LIBC_VERSION"):
        pytest.skip("not glibc: nothing to set")
    for name in ("GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"):
        # Dask's LocalCluster (the archive's tests, in this process) leaves MALLOC_TRIM_THRESHOLD_ set.
        monkeypatch.delenv(name, raising=False)
    assert cli._keep_freed_arrays_for_reuse() is True
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "1000000")
    assert cli._keep_freed_arrays_for_reuse() is False  # the caller's tunable wins
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_")
    monkeypatch.delattr(os, "confstr")
    assert cli._keep_freed_arrays_for_reuse() is False  # no way to tell the C library: nothing set


def test_scan_fit_writes_pose_matching_truth_and_is_byte_identical(nominal_pair, tmp_path):
    # One run in this process, one in a fresh one: the same bytes whatever the process's hash seed.
    out1, out2 = tmp_path / "a.json", tmp_path / "b.json"
    for out, oring in ((out1, run), (out2, run_process)):
        proc = oring(
            "scan", "fit", nominal_pair["inner"], nominal_pair["outer"], "-o", out, "--seed", 5, check_exit=0
        )
        assert proc.stdout == ""  # the document went to the file; the summary to stderr
        assert "d_a =" in proc.stderr
    assert out1.read_bytes() == out2.read_bytes()
    pose, truth = json.loads(out1.read_text()), nominal_pair["truth"]
    assert pose["schema"] == "oring.pose/1"
    assert abs(pose["d_a_mm"] - truth["d_a_mm"]) < 0.005
    assert abs(pose["theta_deg"] - truth["theta_deg"]) < 0.005
    assert abs(pose["d_b_mm"] - truth["d_b_mm"]) < 0.005


def test_scan_fit_plot_and_stdout_json(nominal_pair, tmp_path):
    png = tmp_path / "fit.png"
    proc = run("scan", "fit", nominal_pair["inner"], nominal_pair["outer"], "--plot", png, check_exit=0)
    assert json.loads(proc.stdout)["schema"] == "oring.pose/1"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_swapped_parts_are_an_input_error(nominal_pair):
    proc = run("scan", "fit", nominal_pair["outer"], nominal_pair["inner"], check_exit=3)
    assert_one_clean_error_line(proc, "swapped")


@pytest.mark.parametrize(
    "content,problem",
    [(b"", "empty"), (b"ply\nformat ascii 1.0\nelement vertex 10\nproperty float x\nend_header\n1 2\n", "")],
)
def test_bad_scan_file_exit_3_names_the_file(tmp_path, nominal_pair, content, problem):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(content)
    proc = run("scan", "fit", bad, nominal_pair["outer"], check_exit=3)
    assert_one_clean_error_line(proc, "bad.ply", problem)


def test_missing_file_exit_3_and_existing_output_untouched(tmp_path, nominal_pair):
    out = tmp_path / "pose.json"
    out.write_text("precious")
    proc = run("scan", "fit", tmp_path / "nope.ply", nominal_pair["outer"], "-o", out, check_exit=3)
    assert_one_clean_error_line(proc, "nope.ply")
    assert out.read_text() == "precious"


def test_usage_error_exit_2():
    assert run("scan", "fit", "--units", "furlong", "a.ply", "b.ply").returncode == 2
    assert run("plan").returncode == 2


@pytest.mark.parametrize(
    "mutation,fragment",
    [
        (lambda d: d.pop("d_a_mm"), "d_a_mm"),
        (lambda d: d.update(theta_deg=-0.1), "theta_deg"),
        (lambda d: d.update(schema="other/1"), "schema"),
    ],
)
def test_plan_rejects_bad_pose_with_exit_3(tmp_path, mutation, fragment):
    pose = pose_document(d_a_mm=0.05, theta_deg=0.05, direction_deg=10.0)
    mutation(pose)
    proc = run("plan", "--from-scan", write_pose(tmp_path, pose), check_exit=3)
    assert_one_clean_error_line(proc, "pose.json", fragment)


def test_plan_rejects_nan_pose_with_exit_3(tmp_path):
    path = write_pose(tmp_path, dict(pose_document(), d_a_mm=float("nan")))
    assert "NaN" in path.read_text()
    proc = run_process("plan", "--from-scan", path, check_exit=3)  # the process's exit status itself
    assert_one_clean_error_line(proc, "pose.json", "d_a_mm")


def test_plan_from_scan_is_safe_and_deterministic(nominal_pair, tmp_path):
    pose = tmp_path / "pose.json"
    run("scan", "fit", nominal_pair["inner"], nominal_pair["outer"], "-o", pose, check_exit=0)
    paths = [tmp_path / "p1.json", tmp_path / "p2.json"]
    for path in paths:
        run("plan", "--from-scan", pose, "-o", path, "--csv", tmp_path / "moves.csv", check_exit=0)
    assert paths[0].read_bytes() == paths[1].read_bytes()
    document = json.loads(paths[0].read_text())
    assert document["schema"] == "oring.path/1"
    assert document["summary"]["safe"] is True and document["summary"]["reached"] is True
    assert document["direct"]["safe"] is False  # 0.09 mm + 40·sin 0.05° in contact: direct insertion damages
    rows = (tmp_path / "moves.csv").read_text().strip().splitlines()
    assert len(rows) == document["summary"]["n_steps"] + 1  # header + one row a move


@pytest.mark.parametrize(
    "args", [("--d-a-mm", 0.25, "--theta-deg", 0.01), ("--d-a-mm", 0.0, "--theta-deg", 0.2)]
)
def test_plan_without_safe_path_exit_4(args):
    proc = run("plan", *args, check_exit=4)
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_damage_command_hand_values():
    proc = run("damage", "--d-b-mm", 0.08, check_exit=0)
    document = json.loads(proc.stdout)
    assert document["stress_mpa"] == pytest.approx(2.0 + 0.08 * 23.0, abs=1e-6)
    from scipy.stats import norm

    assert document["p_damage"] == pytest.approx(norm.cdf((3.84 - 4.6) / 0.32), abs=1e-6)


def test_committed_sample_pose_is_what_the_fit_gives_on_the_nominal_pair():
    # `oring plan --from-scan samples/pose.json` must work out of the box, on a pose that is current: the
    # same document field by field, each float to the precision it was printed with (the committed file
    # may come from a machine whose BLAS rounds a last digit the other way).
    proc = run("scan", "fit", "samples/nominal/inner.ply", "samples/nominal/outer.ply", check_exit=0)
    assert_same_document((REPO / "samples" / "pose.json").read_text(), proc.stdout)
    run("plan", "--from-scan", "samples/pose.json", check_exit=0)


def test_the_document_comparison_sees_a_changed_field_and_forgives_a_last_digit():
    text = (REPO / "samples" / "pose.json").read_text()
    document, printed = json.loads(text), load_printed(text)
    ulp = printed["d_a_mm"].ulp  # one unit of the last digit d_a was printed with
    assert_same_document(text, text.replace(document["oring_version"], "99.0.0"))
    assert_same_document(text, json.dumps(dict(document, d_a_mm=document["d_a_mm"] + ulp)))
    for changed in (
        dict(document, d_a_mm=document["d_a_mm"] + 3 * ulp),
        dict(document, schema="oring.pose/2"),
        {**document, "sigma": {**document["sigma"], "d_a_mm": 2 * document["sigma"]["d_a_mm"]}},
    ):
        with pytest.raises(AssertionError, match="documents differ"):
            assert_same_document(text, json.dumps(changed))


def test_out_of_range_sample_has_no_safe_path(tmp_path):
    pose = tmp_path / "pose.json"
    run(
        "scan",
        "fit",
        "samples/out_of_range/inner.ply",
        "samples/out_of_range/outer.ply",
        "-o",
        pose,
        check_exit=0,
    )
    proc = run("plan", "--from-scan", pose, check_exit=4)
    assert "capture range" in proc.stderr and "Traceback" not in proc.stderr


# ------------------------------------------------------------------ outputs and exit codes (SPEC §7)
def run_here(*args) -> tuple[int, str, str]:
    """Run the CLI in this process: exit code, stdout, stderr."""
    result = run(*args)
    return result.returncode, result.stdout, result.stderr


def one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in text, text
    return lines[0]


@pytest.mark.parametrize(
    "args,option",
    [
        (("scan", "fit", "a.ply", "b.ply", "--lever-mm", "-1"), "--lever-mm"),
        (("scan", "fit", "a.ply", "b.ply", "--lever-mm", "1e308"), "--lever-mm"),
        (("scan", "fit", "a.ply", "b.ply", "--radius-tolerance-mm", "0"), "--radius-tolerance-mm"),
        (("scan", "fit", "a.ply", "b.ply", "--inner-radius-mm", "nan"), "--inner-radius-mm"),
        (("scan", "fit", "a.ply", "b.ply", "--outer-radius-mm", "-inf"), "--outer-radius-mm"),
        (("scan", "fit", "a.ply", "b.ply", "--mating-plane-mm", "1e308"), "--mating-plane-mm"),
        (("scan", "fit", "a.ply", "b.ply", "--seed", "-1"), "--seed"),
        (("scan", "cylinder", "a.ply", "--radius-mm", "0"), "--radius-mm"),
        (("scan", "cylinder", "a.ply", "--radius-tolerance-mm", "inf"), "--radius-tolerance-mm"),
        (("plan", "--d-a-mm", "nan", "--theta-deg", "0.05"), "--d-a-mm"),
        (("plan", "--d-a-mm", "0.05", "--theta-deg", "-0.01"), "--theta-deg"),
        (("plan", "--d-a-mm", "0.05", "--theta-deg", "0.05", "--direction-deg", "inf"), "--direction-deg"),
        (("plan", "--d-a-mm", "0.05", "--theta-deg", "0.05", "--candidates", "0"), "--candidates"),
        (("damage", "--d-b-mm", "nan"), "--d-b-mm"),
        (("damage", "--d-b-mm", "1e308"), "--d-b-mm"),
        (("damage", "--d-b-mm", "1000"), "--d-b-mm"),  # wider than the bore: no contact deviation
        (("samples", "make", "-o", "x", "--noise-mm", "-0.1"), "--noise-mm"),
        (("samples", "make", "-o", "x", "--arc-deg", "90"), "--arc-deg"),
        (("samples", "make", "-o", "x", "--points", "1"), "--points"),
        (("evaluate", "--n-random", "0"), "--n-random"),
        (("train", "-o", "p.safetensors", "--steps", "0"), "--steps"),
    ],
)
def test_bad_option_value_exits_2_naming_the_option(args, option):
    code, out, err = run_here(*args)
    assert code == 2 and out == ""
    assert f"'{option}'" in one_line(err)


def test_unreadable_input_exits_3(tmp_path, nominal_pair):
    from test_outputs import unprivileged

    secret = tmp_path / "secret.ply"
    secret.write_bytes(Path(nominal_pair["inner"]).read_bytes())
    secret.chmod(0o000)
    for args in (
        ("scan", "cylinder", secret),
        ("plan", "--from-scan", secret),
        ("damage", "--d-b-mm", "0.1", "--profile", secret),
    ):
        proc = subprocess.run(
            unprivileged() + ORING + [str(a) for a in args],
            capture_output=True,
            text=True,
            cwd=REPO,
            env={**os.environ, "PYTHONPATH": str(REPO)},
            timeout=120,
        )
        assert proc.returncode == 3, (args, proc.stderr)
        assert_one_clean_error_line(proc, "secret.ply", "ermission denied")


def test_missing_folder_is_refused_before_the_fit_names_the_target(tmp_path, nominal_pair):
    target = tmp_path / "nodir" / "pose.json"
    code, out, err = run_here("scan", "fit", nominal_pair["inner"], nominal_pair["outer"], "-o", target)
    line = one_line(err)  # no fit summary: refused before the fit
    assert code == 3 and out == ""
    assert str(target) in line and ".tmp" not in line


def test_unknown_plot_extension_refused_before_work_and_nothing_written(tmp_path, nominal_pair):
    pose = tmp_path / "pose.json"
    code, _, err = run_here(
        "scan",
        "fit",
        nominal_pair["inner"],
        nominal_pair["outer"],
        "-o",
        pose,
        "--plot",
        tmp_path / "fit.jpg",
    )
    assert code == 3 and "fit.jpg: unknown figure format" in one_line(err)
    assert os.listdir(tmp_path) == []


def test_train_into_a_missing_folder_is_refused_before_training(tmp_path):
    code, _, err = run_here("train", "-o", tmp_path / "nodir" / "p.safetensors", "--steps", 10)
    assert code == 3 and "nodir" in one_line(err)  # one line: no training progress was printed


def test_train_refuses_a_pickled_pt_name_before_training(tmp_path):
    target = tmp_path / "p.pt"
    code, out, err = run_here("train", "-o", target, "--steps", 10)
    line = one_line(err)  # one line: no training progress was printed
    assert (
        code == 3
        and out == ""
        and line.endswith(
            f"{target}: weights are written as safetensors, not a "
            f"pickled .pt: name it {tmp_path / 'p.safetensors'}"
        )
    )
    assert os.listdir(tmp_path) == []


def test_train_writes_safetensors_that_plan_reads(tmp_path):
    from planner.policy.policy_file import load_policy

    weights = tmp_path / "tiny.safetensors"
    trained = run("train", "-o", weights, "--steps", 64, "--seed", 3, check_exit=0)
    assert trained.stdout.strip() == str(weights)
    assert weights.read_bytes()[8:9] == b"{"  # a safetensors header, not a pickle
    policy = load_policy(weights)
    assert policy.metadata["env_steps"] == 64 and policy.metadata["seed"] == 3
    assert policy.metadata["contact_model"] == "paper"
    path_json = tmp_path / "path.json"
    planned = run("plan", "--policy", weights, "--d-a-mm", 0.05, "--theta-deg", 0.02, "-o", path_json)
    assert planned.returncode in (0, 4), planned.stderr  # an untrained net may find no safe path; it was read
    document = json.loads(path_json.read_text())
    assert document["policy"]["name"] == "tiny.safetensors" and document["policy"]["sha256"] == policy.sha256


def test_read_only_output_is_refused_before_planning_and_kept(tmp_path):
    target = tmp_path / "path.json"
    target.write_text("signed off")
    target.chmod(0o444)
    code, _, err = run_here("plan", "--d-a-mm", 0.05, "--theta-deg", 0.05, "-o", target)
    assert code == 3 and one_line(err).endswith("path.json: is read-only")
    assert target.read_text() == "signed off"


def test_dash_is_stdout(nominal_pair, tmp_path):
    proc = run(
        "scan", "fit", nominal_pair["inner"], nominal_pair["outer"], "-o", "-", cwd=tmp_path, check_exit=0
    )
    assert json.loads(proc.stdout)["schema"] == "oring.pose/1"
    assert os.listdir(tmp_path) == []  # no file named "-"


def test_plot_svg_writes_svg(nominal_pair, tmp_path):
    figure = tmp_path / "fit.svg"
    code, _, _ = run_here("scan", "cylinder", nominal_pair["inner"], "--plot", figure)
    assert code == 0 and figure.read_bytes().startswith(b"<?xml") and b"<svg" in figure.read_bytes()


def test_samples_make_in_inches_fits_back_to_the_truth(tmp_path):
    code, _, err = run_here("samples", "make", "-o", tmp_path, "--units", "in", "--points", 3000)
    assert code == 0, err
    from metrology.reading.io import read_cloud

    truth = json.loads((tmp_path / "truth.json").read_text())
    points_in = read_cloud(tmp_path / "outer.ply", units="in").points / 25.4  # back to the file's numbers
    assert truth["units"] == "in"
    assert np.abs(points_in).max() < 30.0  # a ~100 mm part in inches, not in mm
    code, out, err = run_here("scan", "fit", tmp_path / "inner.ply", tmp_path / "outer.ply", "--units", "in")
    assert code == 0, err
    assert abs(json.loads(out)["d_a_mm"] - truth["d_a_mm"]) < 0.01


def test_samples_make_partial_arc_with_fixture_plane(tmp_path):
    code, _, err = run_here(
        "samples", "make", "-o", tmp_path, "--arc-deg", 120, "--fixture-plane", "--points", 3000
    )
    assert code == 0, err
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["outer"]["label_counts"]["bore1"] > 0.1 * 3000  # the bore wall is seen despite the plate
    code, out, err = run_here("scan", "fit", tmp_path / "inner.ply", tmp_path / "outer.ply")
    assert code == 0, err
    # 374 bore inliers over 120°: right within the pose's own σ, which is itself ~20 µm (all form terms
    # estimated with the axis under the prior).
    pose = json.loads(out)
    assert abs(pose["d_a_mm"] - truth["d_a_mm"]) < 3 * pose["sigma"]["d_a_mm"] < 0.075


def test_two_outputs_into_one_file_are_refused(tmp_path):
    target = tmp_path / "path.json"
    code, _, err = run_here("plan", "--d-a-mm", 0.05, "--theta-deg", 0.05, "-o", target, "--csv", target)
    assert code == 3 and "--csv" in one_line(err) and "-o already writes there" in err
    code, _, err = run_here("plan", "--d-a-mm", 0.05, "--theta-deg", 0.05, "--plot", "-")
    assert code == 3 and "--plot -" in one_line(err)  # path.json already goes to stdout
    assert os.listdir(tmp_path) == []


def test_group_without_command_shows_the_help():
    code, out, err = run_here("scan")
    assert code == 2 and "Commands:" in out + err and "cylinder" in out + err
