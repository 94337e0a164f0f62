"""The archive (SPEC §10) on SQLite and on a real PostgreSQL server: stored whole, queried, exported,
replanned.

Records are one real `oring assemble` output (the session's SAFE run) varied by :mod:`archive_records`; the
PostgreSQL server is Debian's, started in a temporary folder (:mod:`archive_servers`); the replan runs on
Dask's distributed scheduler (a LocalCluster of two worker processes).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from archive_records import TEN, read_record_folder, ten_records
from archive_servers import postgres  # noqa: F401  (a fixture)
from cli_runner import run_oring
from conftest import REPO
from record_runs import safe_run  # noqa: F401  (a fixture)

from metrology.foundation.files import json_text
from planner.archive.schema import CHARACTERISTICS, DOCUMENTS, METADATA, REVISIONS, SCHEMA_VERSION
from planner.archive.store import open_archive

TOLERANCES = str(REPO / "samples/tolerances.toml")
#: θ above which the paper model has no safe path: asin((d_bmax − step/2) / lever) = asin(0.095/40).
PAPER_MAX_TILT_DEG = 0.13608


@pytest.fixture(scope="module")
def base(safe_run) -> dict[str, bytes]:
    return read_record_folder(safe_run.folder)


@pytest.fixture(scope="module")
def ten(base) -> list[dict[str, bytes]]:
    return ten_records(base, profile=TOLERANCES)


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def kind(request):
    return request.param


@pytest.fixture(scope="module")
def filled(kind, ten, tmp_path_factory, request) -> str:
    """An archive of kind ``kind`` holding the ten records (its URL)."""
    if kind == "sqlite":
        url = str(tmp_path_factory.mktemp("archive") / "records.db")
    else:
        url = request.getfixturevalue("postgres").new_database()
    with open_archive(url) as archive:
        for files in ten:
            archive.store_record(files)
    return url


def oring(*args, **kwargs):
    return run_oring(*args, **kwargs)


def listed(url: str, *filters) -> list[dict]:
    result = oring("records", "list", "--archive", url, "--json", *filters, check_exit=0)
    return json.loads(result.stdout)["records"]


# ------------------------------------------------------------------------------------ concurrency
def _writer(url, base_folder, station, prefix, count, go_file, *pause):
    script = REPO / "tests" / "archive_writer.py"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")])}
    args = [sys.executable, str(script), url, str(base_folder), station, prefix, str(count), str(go_file)]
    return subprocess.Popen([*args, *map(str, pause)], stdout=subprocess.PIPE, text=True, env=env)


def _read_until(process, word: str, timeout_s: float = 60.0) -> list[str]:
    """Lines of ``process`` up to the first that starts with ``word`` (the lines, that one included)."""
    lines, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        lines.append(line.strip())
        if line.startswith(word):
            return lines
    raise AssertionError(f"no {word!r} from the writer: {lines}")


def test_two_writers_at_once_one_killed_mid_write_lose_nothing_and_leave_no_half_record(
    kind, safe_run, tmp_path, request
):
    url = str(tmp_path / "two.db") if kind == "sqlite" else request.getfixturevalue("postgres").new_database()
    # The archive does not exist yet: the two writers also race to create it.
    go = tmp_path / "go"
    first = _writer(url, safe_run.folder, "cell 1", "A", 5, go)
    second = _writer(url, safe_run.folder, "cell 2", "B", 6, go, 5)  # holds its 6th record, uncommitted
    try:
        _read_until(first, "ready")
        _read_until(second, "ready")
        go.touch()
        said = _read_until(second, "mid")
        os.kill(second.pid, signal.SIGKILL)  # inside the transaction of B-5, its rows inserted
        second.wait(timeout=30)
        rest, _ = first.communicate(timeout=60)
    finally:
        for process in (first, second):
            if process.poll() is None:
                process.kill()
    assert first.returncode == 0 and second.returncode == -signal.SIGKILL
    reported = {line.split()[1] for line in [*said, *rest.splitlines()] if line.startswith("stored")}
    assert reported == {f"A-{i}" for i in range(5)} | {f"B-{i}" for i in range(5)}
    rows = listed(url)
    assert {row["serial"] for row in rows} == reported  # every success listed, the killed B-5 absent
    assert sorted(row["station"] for row in rows) == ["cell 1"] * 5 + ["cell 2"] * 5
    _assert_no_half_record(url, expected_documents=5)


def _assert_no_half_record(url: str, expected_documents: int) -> None:
    """Every revision has all its documents (bytes matching their sha256) and all its characteristic rows."""
    from sqlalchemy import func, select

    with open_archive(url) as archive, archive.reading() as connection:
        for revision_id, record_sha in connection.execute(select(REVISIONS.c.id, REVISIONS.c.record_sha256)):
            documents = connection.execute(
                select(DOCUMENTS.c.name, DOCUMENTS.c.sha256, DOCUMENTS.c.content).where(
                    DOCUMENTS.c.revision_id == revision_id
                )
            ).all()
            assert len(documents) == expected_documents
            assert all(hashlib.sha256(bytes(content)).hexdigest() == sha for _, sha, content in documents)
            record = next(bytes(c) for name, _, c in documents if name == "record.json")
            assert hashlib.sha256(record).hexdigest() == record_sha
            n_rows = connection.execute(
                select(func.count()).where(CHARACTERISTICS.c.revision_id == revision_id)
            ).scalar_one()
            assert n_rows == len(json.loads(record)["characteristics"]) > 0


# --------------------------------------------------------------------------- storing and reading
def test_assemble_archives_its_record_byte_for_byte_and_show_gives_it_back(safe_run, tmp_path):
    url = f"sqlite:///{tmp_path / 'plant.db'}"
    folder = tmp_path / "record"
    done = oring(
        "assemble",
        safe_run.inner,
        safe_run.outer,
        "-o",
        folder,
        "--profile",
        TOLERANCES,
        "--serial",
        "LTD-7",
        "--station",
        "cell 9",
        "--timestamp",
        "2026-12-17T08:30:00Z",
        env={"ORING_ARCHIVE": url},
    )
    assert done.returncode == 0, done.stderr
    assert "archived in" in done.stderr
    shown = oring(
        "records", "show", "LTD-7", "--archive", url, "--html", tmp_path / "page.html", check_exit=0
    )
    assert (tmp_path / "page.html").read_bytes() == (folder / "record.html").read_bytes()
    view = json.loads(shown.stdout)["assemblies"]
    assert len(view) == 1 and view[0]["outcome"] == "SAFE" and view[0]["station"] == "cell 9"
    stored = view[0]["revisions"][0]["documents"]
    on_disk = read_record_folder(folder)
    assert set(stored) == set(on_disk)
    assert all(stored[n]["sha256"] == hashlib.sha256(on_disk[n]).hexdigest() for n in on_disk)
    assert view[0]["record"] == json.loads(on_disk["record.json"])
    # The same record again is the same assembly, not a second one.
    with open_archive(url) as archive:
        assert archive.store_record(on_disk).already


def test_a_bad_archive_is_refused_by_name_before_any_work(safe_run, tmp_path):
    (tmp_path / "notes.txt").write_text("not a database\n")
    foreign = tmp_path / "foreign.db"
    import sqlite3

    with sqlite3.connect(foreign) as connection:
        connection.execute("CREATE TABLE parts (id INTEGER)")
    newer = tmp_path / "newer.db"
    open_archive(str(newer)).close()
    with sqlite3.connect(newer) as connection:
        connection.execute("UPDATE schema_version SET version = ?", (SCHEMA_VERSION + 1,))
    cases = {
        "mysql://db/records": "unknown database",
        str(tmp_path / "missing" / "a.db"): "does not exist",
        str(tmp_path / "notes.txt"): "not a database",
        str(foreign): "not an oring archive",
        str(newer): "newer than this oring",
    }
    for url, words in cases.items():
        result = oring("records", "list", "--archive", url)
        assert result.returncode == 3 and url in result.stderr and words in result.stderr, (
            url,
            result.stderr,
        )
        assert "Traceback" not in result.stderr
    record = tmp_path / "never"
    result = oring(
        "assemble", safe_run.inner, safe_run.outer, "-o", record, "--archive", "mysql://db/records"
    )
    assert result.returncode == 3 and not record.exists()  # refused before the fit and the record


def test_reading_a_mistyped_archive_is_refused_not_answered_by_a_new_empty_one(tmp_path):
    # Before: `records list --archive recrods.db` made an empty archive there and said "0 record(s)", exit 0
    # (an auditor told no records exist); export wrote an empty DFQ; replan "0 revision(s) stored".
    typo, empty = tmp_path / "recrods.db", tmp_path / "empty.db"
    empty.touch()  # a zero-byte file is an empty SQLite database, not an archive
    for url in (str(typo), f"sqlite:///{empty}"):
        for command in (
            ("records", "list"),
            ("records", "export", "--format", "csv", "-o", str(tmp_path / "out.csv")),
            ("records", "spc", "d_a", "--json"),
            ("records", "replan", "--profile", TOLERANCES),
        ):
            result = oring(*command, "--archive", url)
            assert result.returncode == 3 and "no archive there" in result.stderr, (command, result.stderr)
            assert url in result.stderr and "Traceback" not in result.stderr
    assert not typo.exists() and empty.stat().st_size == 0 and not (tmp_path / "out.csv").exists()


def test_a_new_archive_gets_the_current_schema_and_its_tables(tmp_path):
    from sqlalchemy import inspect

    with open_archive(str(tmp_path / "new.db")) as archive, archive.reading() as connection:
        version = connection.exec_driver_sql("SELECT version FROM schema_version").scalar_one()
        found = {name: {c["name"] for c in inspect(connection).get_columns(name)} for name in METADATA.tables}
    assert version == SCHEMA_VERSION
    assert found == {name: {c.name for c in table.columns} for name, table in METADATA.tables.items()}


def test_ten_records_from_two_stations_listed_and_filtered(filled):
    rows = listed(filled)
    assert [row["serial"] for row in rows] == [serial for serial, *_ in TEN]  # time order
    assert [row["station"] for row in rows] == [station for _, station, *_ in TEN]
    assert {row["outcome"] for row in rows} == {"SAFE"}
    assert [r["serial"] for r in listed(filled, "--station", "cell 2")] == [
        s for s, st, *_ in TEN if st == "cell 2"
    ]
    window = listed(filled, "--since", "2026-12-16", "--until", "2026-12-18")
    assert [r["serial"] for r in window] == ["LTD-102", "LTD-103", "LTD-104"]  # --until DATE: its whole day
    assert [r["serial"] for r in listed(filled, "--serial", "LTD-105")] == ["LTD-105"]
    assert listed(filled, "--outcome", "NO-GO") == []
    table = oring("records", "list", "--archive", filled, check_exit=0).stdout.splitlines()
    assert table[0].split()[:4] == ["serial", "timestamp", "station", "outcome"] and len(table) == 11


# ------------------------------------------------------------------------------------------ export
def _expected_values(ten) -> dict[str, list[float]]:
    """Each characteristic's measured values over the ten records, from their record.json."""
    values: dict[str, list[float]] = {}
    for files in ten:
        for item in json.loads(files["record.json"])["characteristics"]:
            unit = "deg" if "measured_deg" in item else "mm"
            values.setdefault(item["name"], []).append(item[f"measured_{unit}"])
    return values


def test_the_dfq_export_is_read_back_by_aqdefreader_with_every_value(filled, ten, tmp_path):
    reader = pytest.importorskip("aqdefreader", reason="aqdefreader (the test extra) reads DFQ files")
    target = tmp_path / "records.dfq"
    oring("records", "export", "--archive", filled, "--format", "dfq", "-o", target, check_exit=0)
    part = reader.read_dfq_file(str(target)).get_part(0)
    expected = _expected_values(ten)
    first = json.loads(ten[0]["record.json"])["characteristics"]
    characteristics = part.get_characteristics()
    assert [c.get_data("K2002") for c in characteristics] == [item["name"] for item in first]
    stamps = [ts for _, _, ts, *_ in TEN]
    for item, read in zip(first, characteristics):
        values = [m.value for m in read.get_measurements()]
        assert values == expected[item["name"]]  # every value, as archived (the record's rounding)
        # All ten days are after the 12th: the reader's month-first date guess cannot swap day and month.
        assert [m.datetime.strftime("%Y-%m-%dT%H:%M:%SZ") for m in read.get_measurements()] == stamps
        unit = "deg" if "measured_deg" in item else "mm"
        lower, upper = item[f"tolerance_{unit}"] or (None, None)
        base = item[f"nominal_{unit}"] or 0.0
        # aqdefreader keeps K-field numbers written with a decimal point as text.
        for key, limit in (("K2110", lower), ("K2111", upper)):
            read_limit = read.get_data(key)
            assert (None if read_limit is None else float(read_limit)) == (
                None if limit is None else pytest.approx(base + limit, abs=1e-9)
            )
    # The serials: a K0014 line after each value line (the reader keeps no part ident, so read here).
    lines = target.read_bytes().decode("iso-8859-1").splitlines()
    assert [line.split(" ", 1)[1] for line in lines if line.startswith("K0014/0 ")] == [s for s, *_ in TEN]


def test_the_csv_and_parquet_exports_hold_every_characteristic_row(filled, ten, tmp_path):
    import pyarrow.parquet as pq

    expected = [
        (json.loads(f["record.json"])["identification"]["serial"], name, value)
        for f in ten
        for name, value in [
            (i["name"], i.get("measured_mm", i.get("measured_deg")))
            for i in json.loads(f["record.json"])["characteristics"]
        ]
    ]
    oring("records", "export", "--archive", filled, "--format", "csv", "-o", tmp_path / "r.csv", check_exit=0)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "r.csv").read_text())))
    assert [(r["serial"], r["name"], float(r["measured"])) for r in rows] == expected
    oring(
        "records", "export", "--archive", filled, "--format", "parquet", "-o", tmp_path / "r.pq", check_exit=0
    )
    table = pq.read_table(tmp_path / "r.pq").to_pydict()
    assert list(zip(table["serial"], table["name"], table["measured"])) == expected
    assert str(table["timestamp"][0]) == "2026-12-14 00:15:00+00:00"


# ------------------------------------------------------------------------------------------ replan
def test_replan_on_dask_stores_revisions_beside_the_untouched_originals(filled, kind, base):
    if kind != "postgresql":
        pytest.skip("one Dask run is enough: the replan is the same on either database")
    with open_archive(filled) as archive:  # a REFUSED record (no pose) beside the ten: counted and skipped
        archive.store_record(_refused_files(base))
    before = _originals(filled)
    result = oring(
        "records", "replan", "--archive", filled, "--profile", "paper", "--workers", "2", check_exit=0
    )
    assert "Dask worker" in result.stderr and "10/10 poses" in result.stderr  # progress on stderr
    assert "1 record(s) without a pose skipped" in result.stderr
    changed = [re.split(r"\s{2,}", line) for line in result.stdout.splitlines()[1:]]  # "cell 1": one space
    tilted = [s for s, *_ in TEN if _theta(s) > PAPER_MAX_TILT_DEG]
    assert tilted == ["LTD-102", "LTD-105", "LTD-108"]
    assert [(line[0], line[3], line[4]) for line in changed] == [(s, "SAFE", "NO-GO") for s in tilted]
    assert _originals(filled) == before  # revision 0 untouched, byte for byte
    rows = [row for row in listed(filled) if row["serial"] != "LTD-999"]
    assert {r["revision"] for r in rows} == {1} and {r["original_outcome"] for r in rows} == {"SAFE"}
    assert [r["serial"] for r in rows if r["outcome"] == "NO-GO"] == tilted
    assert [(r["outcome"], r["revision"]) for r in listed(filled, "--serial", "LTD-999")] == [("REFUSED", 0)]
    view = json.loads(oring("records", "show", "LTD-105", "--archive", filled, check_exit=0).stdout)
    revisions = view["assemblies"][0]["revisions"]
    assert [(r["revision"], r["kind"], r["outcome"]) for r in revisions] == [
        (0, "assemble", "SAFE"),
        (1, "replan", "NO-GO"),
    ]
    revision = view["assemblies"][0]["record"]["revision"]
    assert revision["of_record_sha256"] == before["LTD-105"]["record.json"]
    _assert_no_half_record_per_kind(filled)


def _refused_files(base: dict[str, bytes]) -> dict[str, bytes]:
    """A REFUSED record (its scan refused before any fit): record.json and the page, no pose, no path."""
    record = json.loads(base["record.json"])
    record["identification"].update(serial="LTD-999", station="cell 3", timestamp="2026-12-25T09:00:00Z")
    record.update(characteristics=[], pose=None, path=None)
    record["outcome"] = {"result": "REFUSED", "exit_code": 3, "reasons": ["error: inner.ply: no data rows"]}
    return {"record.json": json_text(record).encode(), "record.html": base["record.html"]}


def _theta(serial: str) -> float:
    scale = next(t for s, _, _, _, t in TEN if s == serial)
    return 0.0497921 * scale


def _originals(url: str) -> dict[str, dict[str, str]]:
    """Revision 0's documents of each serial: {serial: {name: sha256 of the stored bytes}}."""
    from sqlalchemy import select

    from planner.archive.schema import ASSEMBLIES

    with open_archive(url) as archive, archive.reading() as connection:
        rows = connection.execute(
            select(ASSEMBLIES.c.serial, DOCUMENTS.c.name, DOCUMENTS.c.content)
            .select_from(ASSEMBLIES.join(REVISIONS).join(DOCUMENTS))
            .where(REVISIONS.c.revision == 0)
        ).all()
    found: dict[str, dict[str, str]] = {}
    for serial, name, content in rows:
        found.setdefault(serial, {})[name] = hashlib.sha256(bytes(content)).hexdigest()
    return found


def _assert_no_half_record_per_kind(url: str) -> None:
    from sqlalchemy import select

    with open_archive(url) as archive, archive.reading() as connection:
        kinds = connection.execute(select(REVISIONS.c.kind, REVISIONS.c.outcome, REVISIONS.c.id)).all()
        assert len(kinds) == 21
        for kind, outcome, revision_id in kinds:
            query = select(DOCUMENTS.c.name).where(DOCUMENTS.c.revision_id == revision_id)
            names = set(connection.execute(query).scalars())
            # A replan's revision: its record and, where a path was planned, path.json (moves for SAFE only);
            # no page (its figures need the scans) and no pose (the original's is the one planned).
            expected = {"record.json", "path.json", "moves.csv"} if outcome == "SAFE" else {"record.json"}
            if kind == "assemble":
                expected = {"record.json", "record.html", "pose.json", "path.json", "moves.csv"}
                expected = {"record.json", "record.html"} if outcome == "REFUSED" else expected
            assert names == expected, (kind, outcome, names)


def test_replan_refuses_a_profile_before_any_cluster_starts(filled, tmp_path):
    bad = tmp_path / "bad.toml"
    shipped = (REPO / "metrology/profiles/default.toml").read_text()
    assert "d_bmax_mm = 0.1 " in shipped
    bad.write_text(shipped.replace("d_bmax_mm = 0.1 ", "d_bmax_mm = 0.2 "))  # its policy was trained for 0.1
    result = oring("records", "replan", "--archive", filled, "--profile", bad)
    assert result.returncode == 3 and "trained for profile" in result.stderr
    assert "Dask" not in result.stderr
    result = oring(
        "records", "replan", "--archive", filled, "--profile", "default", "--scheduler", "sched:8786"
    )
    assert result.returncode == 3 and "tcp://HOST:PORT" in result.stderr


def test_a_revision_under_the_same_profile_repeats_the_original_characteristics(base):
    from metrology.foundation.profile import load_profile
    from planner.archive.revision import revised_characteristics

    record = json.loads(base["record.json"])
    again = revised_characteristics(
        record["characteristics"],
        json.loads(base["pose.json"]),
        json.loads(base["path.json"]),
        load_profile(TOLERANCES),
        "vector",
    )
    assert again == record["characteristics"]


# --------------------------------------------------------------------------------------------- spc
def test_records_spc_gives_the_textbook_individuals_chart_of_the_archived_values(filled, kind, ten, tmp_path):
    pytest.importorskip("planner.archive.spc", reason="the SPC module (planner/archive/spc.py)")
    if kind != "sqlite":
        pytest.skip("the chart is the same from either database (the rows are tested on both by the exports)")
    page, figure = tmp_path / "spc.html", tmp_path / "spc.png"
    result = oring("records", "spc", "d_a", "--archive", filled, "--json", "-o", page, "--plot", figure)
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    values = _expected_values(ten)["offset at the mating plane"]
    mean = sum(values) / len(values)
    mr_bar = sum(abs(b - a) for a, b in zip(values, values[1:])) / (len(values) - 1)
    # Individuals chart: centre x̄, limits x̄ ± 3·MR̄/d2 with d2 = 1.128 for moving ranges of two.
    assert document["characteristic"] == "offset at the mating plane" and document["unit"] == "mm"
    assert document["values"] == values and document["serials"] == [s for s, *_ in TEN]
    assert document["centre_line"] == pytest.approx(mean, abs=1e-9)
    assert document["mr_bar"] == pytest.approx(mr_bar, rel=1e-9)
    assert document["ucl"] == pytest.approx(mean + 3 * mr_bar / 1.128, rel=1e-9)
    assert document["lcl"] == pytest.approx(mean - 3 * mr_bar / 1.128, rel=1e-9)
    assert page.read_bytes().startswith(b"<!") and figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ambiguous = oring("records", "spc", "cylindricity", "--archive", filled)
    assert ambiguous.returncode == 3 and "inner part cylindricity" in ambiguous.stderr
    # θ as typed on a keyboard without it (before: "no characteristic named 'theta'", exit 3).
    typed, symbol = (
        json.loads(oring("records", "spc", name, "--archive", filled, "--json", check_exit=0).stdout)
        for name in ("theta", "θ")
    )
    assert typed == symbol and symbol["characteristic"] == "tilt between the axes"
