"""The robust fit's speed, trees side by side: ``fit_cylinder`` in each tree, interleaved in separate
processes.

Each source tree (a git worktree of some commit) fits in a Python process of its own, on the same clouds
(20 µm noise, r 40 mm, 40 mm long, drawn once here by ``metrology.fitting.crb.sample_cylinder_surface``).
Each process fits every cloud once untimed (imports, caches); then the trees take turns, one fit each,
so that a machine whose load drifts during the run loads every tree alike. Per cloud the best of
``--fits`` fits is kept; the round is repeated ``--repeats`` times and the table gives each tree's best
per round, with the ratio of each tree to the first.

    .venv/bin/python bench/fit_speed.py --trees /work/wt-old,/work/wt-speed [--fits 5] [--repeats 3]

With ``--pairs`` it times the whole ``oring scan fit`` of scan pairs instead (``oring samples make``
folders holding inner.ply and outer.ply), each tree in a fresh process, beside the pair's *floor*: the
least any fit of those files could cost, a fresh Python that imports numpy, reads both files and makes
ten passes over each part (:data:`FLOOR`). Each round runs the floor and every tree once, in turn; the
table gives the minimum over ``--repeats`` rounds of the wall time, of the CPU time (user + system: a
fit that uses both cores spends more of it than its wall time) and of the peak resident memory (the
child's ``ru_maxrss``), the median over the rounds of each tree's time (and CPU time) over the same
round's floor and of each later tree's time over the first tree's (the "before"), its peak bytes per
point of the pair, and whether its pose.json is byte-identical to the first tree's. Each tree is
byte-compiled first (``compileall``), as an installed package is, so no run pays for compiling its
modules. ``--peers cgal,cylfit`` adds the peers of ``bench/peers.py`` fitting both parts' points
(already in memory; imports and reading not counted):

    .venv/bin/python bench/fit_speed.py --trees /work/wt-base,$PWD --pairs /tmp/big [--repeats 3] \
        [--peers cgal]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

SIZES = (10_000, 100_000)
ARCS_DEG = (360.0, 120.0)

WORKER = r"""
import json, sys, time
import numpy as np
try:
    from metrology.fitting.fit import fit_cylinder
except ImportError:  # trees before the fitting package
    from metrology.fit import fit_cylinder
clouds = {name: np.load(path) for name, path in json.loads(sys.argv[1]).items()}
for points in clouds.values():
    fit_cylinder(points, nominal_radius_mm=40.0)  # imports, caches
print("ready", flush=True)
for name in sys.stdin:
    start = time.perf_counter()
    fit_cylinder(clouds[name.strip()], nominal_radius_mm=40.0)
    print(time.perf_counter() - start, flush=True)
"""


def draw_clouds(folder: str) -> dict[str, str]:
    """The benchmark's clouds, written as .npy files in ``folder``; name → path."""
    from metrology.fitting.crb import sample_cylinder_surface
    from metrology.fitting.geometry import Cylinder

    truth = Cylinder(point=[120.0, -35.0, 60.0], direction=[0.1, 0.2, 1.0], radius=40.0)
    paths = {}
    for size in SIZES:
        for arc in ARCS_DEG:
            points, _ = sample_cylinder_surface(
                truth,
                size,
                length_mm=40.0,
                arc_deg=arc,
                noise_sigma_mm=0.02,
                rng=np.random.default_rng(size + int(arc)),
            )
            name = f"{size // 1000}k, {arc:.0f}°"
            paths[name] = os.path.join(folder, f"cloud_{size}_{arc:.0f}.npy")
            np.save(paths[name], points)
    return paths


def start_worker(tree: str, clouds: dict[str, str]) -> subprocess.Popen:
    """A process fitting with ``tree``'s code, warmed up, that times one fit per cloud name sent to it."""
    worker = subprocess.Popen(
        [sys.executable, "-c", WORKER, json.dumps(clouds)],
        cwd=tree,
        env=dict(os.environ, PYTHONPATH=tree),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    if worker.stdout.readline().strip() != "ready":
        raise RuntimeError(f"{tree}: the worker did not start")
    return worker


def timed_fit(worker: subprocess.Popen, name: str) -> float:
    """Seconds of one ``fit_cylinder`` of the cloud ``name`` in ``worker``."""
    worker.stdin.write(name + "\n")
    worker.stdin.flush()
    return float(worker.stdout.readline())


#: The floor of a pair's fit: start Python, import numpy, read both files (binary PLY bodies viewed in
#: place, ``np.frombuffer``), then ten passes over each part, each pass the radial distance of every
#: point from an axis (one product with three rows and a sum of squares: what one residual costs).
FLOOR = r"""
import sys
import numpy as np
for path in sys.argv[1:]:
    data = open(path, "rb").read()
    body = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:body].decode("ascii").split("\n")
    columns = sum(line.startswith("property double") for line in header)
    table = np.frombuffer(data, dtype="<f8", offset=body).reshape(-1, columns)
    points = table[:, :3]
    rows = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    for _ in range(10):
        local = points @ rows.T - rows @ points[0]
        radius = np.sqrt(local[:, 0] ** 2 + local[:, 1] ** 2)
    print(points.shape[0], float(radius[0]))
"""

PEER_WORKER = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, "bench")
from peers import PEERS
from metrology.reading.io import read_cloud
clouds = [np.asarray(read_cloud(path).points) for path in sys.argv[2:]]
start = time.perf_counter()
for points in clouds:
    PEERS[sys.argv[1]](points, 0)
print(time.perf_counter() - start)
"""


def timed_child(command: list[str], cwd: str, env: dict) -> tuple[float, int, float]:
    """(wall s, peak resident bytes, CPU s) of one child process run to its end; raises if it fails."""
    start = time.perf_counter()
    child = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - start
    child.returncode = os.waitstatus_to_exitcode(status)
    stderr = child.stderr.read().decode(errors="replace")
    child.stderr.close()
    if child.returncode != 0:
        raise RuntimeError(f"{' '.join(command[:4])}: exit {child.returncode}: {stderr.strip()[-500:]}")
    return seconds, usage.ru_maxrss * 1024, usage.ru_utime + usage.ru_stime  # ru_maxrss: KiB on Linux


def pair_points(folder: str) -> int:
    """Points of the pair in ``folder``: the two PLY headers' vertex counts."""
    total = 0
    for part in ("inner.ply", "outer.ply"):
        with open(os.path.join(folder, part), "rb") as handle:
            header = handle.read(4096).split(b"end_header")[0].decode("ascii")
        total += int(
            next(line.split()[2] for line in header.splitlines() if line.startswith("element vertex"))
        )
    return total


def one_round(trees: list[str], folder: str, scratch: str) -> dict[str, tuple[float, int, float]]:
    """Floor and every tree's ``oring scan fit`` of the pair in ``folder``, once each: name →
    (s, B, CPU s)."""
    parts = [os.path.join(folder, "inner.ply"), os.path.join(folder, "outer.ply")]
    # The floor at its fastest: one BLAS thread, as `oring` itself runs (cli.py).
    floor_env = {"OPENBLAS_NUM_THREADS": "1", **os.environ}
    results = {"floor": timed_child([sys.executable, "-c", FLOOR, *parts], os.getcwd(), floor_env)}
    for index, tree in enumerate(trees):
        output = os.path.join(scratch, f"pose_{index}.json")
        command = [sys.executable, "-c", "import cli; cli.main()", "scan", "fit", *parts, "-o", output]
        results[tree] = timed_child(command, tree, dict(os.environ, PYTHONPATH=tree))
    return results


def peer_seconds(peer: str, folder: str, tree: str) -> float:
    """Seconds of ``peer`` fitting both parts of the pair in ``folder`` (points read by ``tree``)."""
    parts = [os.path.join(folder, "inner.ply"), os.path.join(folder, "outer.ply")]
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    output = subprocess.run(
        [sys.executable, "-c", PEER_WORKER, peer, *parts],
        cwd=here,
        env=dict(os.environ, PYTHONPATH=tree),
        capture_output=True,
        text=True,
        check=True,
    )
    return float(output.stdout.split()[-1])


def pair_table(trees: list[str], folders: list[str], repeats: int, peers: str) -> None:
    """Print the ``--pairs`` table: floor, each tree's time, its ratio to the floor, CPU, peak memory, each
    later tree's time over the first's, and pose identity.

    Times and peaks are the minimum over the rounds; the ratios are the median over the rounds of each
    round's own ratio (the floor and the trees of one round ran back to back, so a machine whose load
    drifts loads them alike).
    """
    names = [os.path.basename(tree.rstrip("/")) for tree in trees]
    peer_names = [name for name in peers.split(",") if name]
    header = ["pair points", "floor (s)", "floor CPU (s)"]
    for name in names:
        header += [f"{name} (s)", f"{name} / floor", f"{name} CPU (s)", f"{name} CPU / floor CPU"]
        header += [f"{name} peak MiB", f"{name} B/point"]
    header += [f"{name} / {names[0]}" for name in names[1:]]
    header += ["poses identical"] + [f"{peer} / {names[-1]}" for peer in peer_names]
    print("| " + " | ".join(header) + " |")
    print("|" + "---:|" * len(header))
    for tree in trees:  # byte-compiled, as an installed package is (PYTHONDONTWRITEBYTECODE may be set)
        subprocess.run(
            [sys.executable, "-m", "compileall", "-q", "cli.py", "metrology", "planner"], cwd=tree, check=True
        )
    for folder in folders:
        points = pair_points(folder)
        with tempfile.TemporaryDirectory() as scratch:
            rounds = []
            for repeat in range(repeats):
                rounds.append(one_round(trees, folder, scratch))
                print(f"{folder}: round {repeat + 1} of {repeats}", file=sys.stderr)
            poses = []
            for index in range(len(trees)):
                with open(os.path.join(scratch, f"pose_{index}.json"), "rb") as handle:
                    poses.append(handle.read())
        cells = pair_cells(trees, rounds, points)
        cells.append("yes" if all(pose == poses[0] for pose in poses) else "**no**")
        best_seconds = min(measured[trees[-1]][0] for measured in rounds)
        cells += [f"{peer_seconds(peer, folder, trees[-1]) / best_seconds:.1f}" for peer in peer_names]
        print("| " + " | ".join(cells) + " |", flush=True)


def pair_cells(trees: list[str], rounds: list[dict], points: int) -> list[str]:
    """The table's cells of one pair from its ``rounds`` (name → (s, B, CPU s)), up to the poses column."""

    def best(name: str, index: int) -> float:
        return min(measured[name][index] for measured in rounds)

    def median_ratio(name: str, other: str, index: int) -> float:
        return float(np.median([measured[name][index] / measured[other][index] for measured in rounds]))

    cells = [f"{points:,}", f"{best('floor', 0):.3f}", f"{best('floor', 2):.3f}"]
    for tree in trees:
        cells += [f"{best(tree, 0):.3f}", f"{median_ratio(tree, 'floor', 0):.2f}", f"{best(tree, 2):.3f}"]
        cells += [f"{median_ratio(tree, 'floor', 2):.2f}", f"{best(tree, 1) / 2**20:.0f}"]
        cells.append(f"{best(tree, 1) / points:.0f}")
    cells += [f"{median_ratio(tree, trees[0], 0):.2f}" for tree in trees[1:]]
    return cells


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--trees", required=True, help="comma-separated source trees; ratios are to the first"
    )
    parser.add_argument("--fits", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--pairs", help="comma-separated scan-pair folders: time `oring scan fit` of each")
    parser.add_argument("--peers", default="", help="with --pairs: comma-separated peers (cgal, cylfit)")
    arguments = parser.parse_args()
    trees = arguments.trees.split(",")
    if arguments.pairs:
        pair_table(trees, arguments.pairs.split(","), arguments.repeats, arguments.peers)
        return
    with tempfile.TemporaryDirectory() as folder:
        clouds = draw_clouds(folder)
        workers = {tree: start_worker(tree, clouds) for tree in trees}
        # rounds[repeat][tree][cloud]: best of the fits, taken in turn tree by tree, fit by fit.
        rounds = []
        for repeat in range(arguments.repeats):
            started = time.perf_counter()
            best = {tree: {} for tree in trees}
            for name in clouds:
                for _ in range(arguments.fits):
                    for tree, worker in workers.items():
                        best[tree][name] = min(best[tree].get(name, np.inf), timed_fit(worker, name))
            rounds.append(best)
            print(f"round {repeat + 1}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
        for worker in workers.values():
            worker.stdin.close()
            worker.wait()
    header = " | ".join(f"{os.path.basename(tree)} (s)" for tree in trees)
    ratios = " | ".join(f"{os.path.basename(tree)} / {os.path.basename(trees[0])}" for tree in trees[1:])
    print(f"| cloud | round | {header} | {ratios} |")
    print("|---|---:|" + "---:|" * (2 * len(trees) - 1))
    for name in clouds:
        for index, times in enumerate(rounds):
            seconds = [times[tree][name] for tree in trees]
            cells = " | ".join(f"{value:.3f}" for value in seconds)
            ratio_cells = " | ".join(f"{value / seconds[0]:.2f}" for value in seconds[1:])
            print(f"| {name} | {index + 1} | {cells} | {ratio_cells} |")


if __name__ == "__main__":
    main()
