"""The archive at scale: insert and query rates on SQLite and PostgreSQL, and replan on Dask with 1, 2, 4
workers.

Records: one real `oring assemble` of the shipped sample pair (samples/nominal, samples/tolerances.toml),
varied
as the tests vary it (tests/archive_records.py): a pool of 100 poses with offsets 0.5–1.5× and tilts 0.5–3.8×
the sample's, each record its own serial, station (of 4) and timestamp, so record.json, pose.json and the 13
characteristic rows are each record's own. Making 10⁵ full records (a fit each) would take a day, hence these
realistic synthetic rows from one real record. The record's page (567 kB with its inline figures) is replaced
by a 4 kB stand-in unless ``--full-page``: 10⁵ real pages are 57 GB, beyond this machine's disk for a bench;
the page's own cost is measured on ``--page-records`` records with the real page.

Each record is one transaction (as `oring assemble --archive` stores it); SQLite in WAL mode with
synchronous=FULL, PostgreSQL (Debian's server, started here in a temporary folder, Unix socket) with its
defaults (fsync on). Queries: the listing of every record, one characteristic's values in time order (what
`records spc` reads), and every characteristic row (what `records export` reads).

    python bench/archive.py [--sizes 10000 100000] [--replan 10000] [--workers 1 2 4]
                            [--databases sqlite postgresql] [--replan-profile default]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np
from archive_records import read_record_folder, synthetic_files
from archive_servers import PostgresServer, postgres_binaries

from metrology.foundation.files import json_text
from planner.archive.query import Filters, characteristic_table, list_records
from planner.archive.replan import replan_archive, replan_context
from planner.archive.store import open_archive

REPO = Path(__file__).resolve().parents[1]
POOL = 100
STATIONS = ("cell 1", "cell 2", "cell 3", "cell 4")


def real_record(folder: Path) -> dict[str, bytes]:
    """One real `oring assemble` (SAFE) of the shipped sample pair."""
    subprocess.run(
        [sys.executable, "-c", "import cli; cli.main()", "assemble", "samples/nominal/inner.ply",
         "samples/nominal/outer.ply", "-o", str(folder), "--profile", "samples/tolerances.toml",
         "--serial", "BENCH-0", "--timestamp", "2026-12-01T00:00:00Z"],
        cwd=REPO, check=True, capture_output=True,
    )  # fmt: skip
    return read_record_folder(folder)


def pose_pool(base: dict[str, bytes]) -> list[dict[str, bytes]]:
    rng = np.random.default_rng(24)
    return [
        synthetic_files(
            base, serial="pool", station="pool", timestamp="2026-12-01T00:00:00Z",
            offset_scale=float(rng.uniform(0.5, 1.5)), tilt_scale=float(rng.uniform(0.5, 3.8)),
            profile=str(REPO / "samples/tolerances.toml"),
        )
        for _ in range(POOL)
    ]  # fmt: skip


def record_files(pool, index: int, full_page: bool) -> dict[str, bytes]:
    """Record ``index``: a pool entry with its own serial, station and time (one a minute from Dec 1)."""
    files = dict(pool[index % POOL])
    record = json.loads(files["record.json"])
    minute = np.datetime64("2026-12-01T00:00:00") + np.timedelta64(index, "m")
    record["identification"].update(
        serial=f"LTD-{index:06d}", station=STATIONS[index % len(STATIONS)], timestamp=f"{minute}Z"
    )
    files["record.json"] = json_text(record).encode("utf-8")
    if not full_page:
        files["record.html"] = (f"<!doctype html><title>LTD-{index:06d}</title>" + " " * 4000).encode()
    return files


def insert(url: str, pool, count: int, full_page: bool = False) -> float:
    """Records per second, each its own transaction."""
    with open_archive(url) as archive:
        started = time.perf_counter()
        for index in range(count):
            archive.store_record(record_files(pool, index, full_page))
        return count / (time.perf_counter() - started)


def queries(url: str) -> dict[str, float]:
    """Seconds of each query over the whole archive."""
    seconds = {}
    with open_archive(url) as archive:
        for name, query in (
            ("list", lambda: list_records(archive, Filters())),
            ("list, one station", lambda: list_records(archive, Filters(station="cell 2"))),
            ("one characteristic (spc)", lambda: characteristic_table(archive, Filters(), "d_a")),
            ("every row (export)", lambda: characteristic_table(archive, Filters())),
        ):
            started = time.perf_counter()
            rows = query()
            seconds[name] = (time.perf_counter() - started, len(rows))
    return seconds


def replan_runs(url: str, workers: list[int], profile: str) -> list[tuple[int, float, int]]:
    """(workers, seconds, poses) of one `records replan --profile PROFILE` each (cluster start included)."""
    runs = []
    for n in workers:
        context = replan_context(profile, None, "bench")
        with open_archive(url) as archive:
            result = replan_archive(archive, context, workers=n)
        runs.append((n, result.seconds, result.planned))
        print(f"  replan, {n} worker(s): {result.seconds:.1f} s for {result.planned} poses", file=sys.stderr)
    return runs


def plan_times(pool, profile_name: str) -> tuple[float, float]:
    """(ms a pose in one process through plan_pose, s of one `oring plan --from-scan` command)."""
    from metrology.foundation.profile import load_profile
    from metrology.pose.pose_file import parse_pose
    from planner.checking.paper import NoSafePathError
    from planner.planning.front import plan_pose

    profile = load_profile(profile_name)
    started = time.perf_counter()
    for files in pool:
        try:
            plan_pose(parse_pose(files["pose.json"], "pose.json"), profile=profile)
        except NoSafePathError:
            pass
    per_pose_ms = 1000 * (time.perf_counter() - started) / len(pool)
    with tempfile.TemporaryDirectory() as folder:
        pose = Path(folder) / "pose.json"
        pose.write_bytes(pool[0]["pose.json"])
        started = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", "import cli; cli.main()", "plan", "--from-scan", str(pose),
             "-o", str(Path(folder) / "path.json"), "--profile", profile_name],
            cwd=REPO, capture_output=True,
        )  # fmt: skip
        command_s = time.perf_counter() - started
    return per_pose_ms, command_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[10_000, 100_000])
    parser.add_argument("--replan", type=int, default=10_000, help="Archived poses to replan (0: none).")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--page-records", type=int, default=1000, help="Records stored with the real page.")
    parser.add_argument(
        "--databases", nargs="+", choices=["sqlite", "postgresql"], default=["sqlite", "postgresql"]
    )
    parser.add_argument(
        "--replan-profile", default="default", help="The profile the poses are replanned under."
    )
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="oring-bench-archive-"))
    server = None
    try:
        pool = pose_pool(real_record(work / "record"))
        urls = {"SQLite": lambda size: str(work / f"archive-{size}.db")} if "sqlite" in args.databases else {}
        if "postgresql" in args.databases and postgres_binaries():
            server = PostgresServer(tempfile.mkdtemp(prefix="oring-pg-"), postgres_binaries())
            server.start()
            urls["PostgreSQL"] = lambda size: server.new_database()
        print(
            "| database | records | insert (records/s) | list all (s) | list one station (s) | d_a values "
            "(s) | every row (s) |"
        )
        print("|---|---|---|---|---|---|---|")
        replan_url = None
        for name, make_url in urls.items():
            for size in args.sizes:
                url = make_url(size)
                rate = insert(url, pool, size)
                took = queries(url)
                cells = " | ".join(f"{took[q][0]:.2f} ({took[q][1]:,} rows)" for q in took)
                print(f"| {name} | {size:,} | {rate:,.0f} | {cells} |", flush=True)
            if args.page_records:
                rate = insert(make_url("page"), pool, args.page_records, full_page=True)
                print(
                    f"| {name}, real 567 kB page | {args.page_records:,} | {rate:,.0f} | | | | |", flush=True
                )
        if args.replan:
            replan_url = str(work / "replan.db")
            insert(replan_url, pool, args.replan)
            runs = replan_runs(replan_url, args.workers, args.replan_profile)
            per_pose_ms, command_s = plan_times(pool, args.replan_profile)
            print()
            print(f"| workers | replan of {args.replan:,} poses (s) | ms a pose | speed-up |")
            print("|---|---|---|---|")
            for n, seconds, planned in runs:
                print(
                    f"| {n} | {seconds:.1f} | {1000 * seconds / planned:.1f} | {runs[0][1] / seconds:.2f}× |"
                )
            print()
            print(f"plan_pose in one process: {per_pose_ms:.1f} ms a pose; one "
                  "`oring plan --from-scan` command: "
                  f"{command_s:.2f} s (start-up included); CPU cores here: {os.cpu_count()}")  # fmt: skip
    finally:
        if server is not None:
            server.stop()
            shutil.rmtree(server.folder, ignore_errors=True)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
