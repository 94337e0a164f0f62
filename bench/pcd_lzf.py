"""Read time of a binary_compressed PCD (a Kinect frame), with liblzf and with the pure-Python LZF
decoder, in the same run: best of 5 each.

Run: ``/work/main/.venv/bin/python bench/pcd_lzf.py [FILE.pcd]`` (default ../shared/data/mosd_learn43.pcd).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from metrology.reading.io import read_cloud  # noqa: E402

DEFAULT = ROOT.parent / "shared" / "data" / "mosd_learn43.pcd"


def best_read_s(path: str, repeats: int = 5):
    """(fastest wall time in s, the cloud) over ``repeats`` reads."""
    times, cloud = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        cloud = read_cloud(path, units="m")
        times.append(time.perf_counter() - start)
    return min(times), cloud


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else str(DEFAULT)
    try:
        import lzf  # noqa: F401
    except ImportError:
        print("python-lzf is not installed: only the pure-Python decoder can be timed", file=sys.stderr)
        with_liblzf = None
    else:
        with_liblzf = best_read_s(path)
    sys.modules["lzf"] = None  # hide liblzf: read_cloud falls back to the pure-Python decoder
    python_only = best_read_s(path)
    print(f"{path}: {python_only[1].n_points} points")
    if with_liblzf is not None:
        same = bool((with_liblzf[1].points == python_only[1].points).all())
        print(f"  liblzf            {1000 * with_liblzf[0]:7.0f} ms   (identical points: {same})")
    print(f"  pure-Python LZF   {1000 * python_only[0]:7.0f} ms")


if __name__ == "__main__":
    main()
