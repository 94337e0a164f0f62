"""σ-coverage benchmark: does the pose's stated uncertainty cover its real error on independent scans?

Seeded pairs from ``tests/independent_scans.py`` (a generator sharing no code with
``metrology/synthetic/simulate.py``)
are drawn round-robin over the matrix cells below, each pair with its own random pose (``d_a`` 0–0.15 mm,
``θ`` 0–0.1°, independent offset and tilt directions), world frame and visible azimuths. Every pair goes
through ``metrology.measure_pair`` from files. Per cell the table gives:

- pairs, and how many were refused (``InputError``);
- coverage of ``d_a``, ``θ``, ``d_b``: the share of accepted pairs with ``|err| ≤ 3σ`` (σ the pose's own);
- σ / RMS error per quantity: ``RMS(σ) / RMS(|err|)`` over the accepted pairs;
- worst ``|err| / σ`` over the three quantities;
- within target: the share of accepted pairs with ``d_a`` and ``d_b`` within 5 µm and ``θ`` within 0.005°
  (the issue's accuracy target, which partial arcs and sparse scans cannot always reach: their
  Cramér–Rao bound is several µm);
- confident wrong: accepted pairs with ``|err| > 3σ + 5 µm`` on ``d_a`` or ``d_b`` (or the same 5 µm
  over the 40 mm lever on ``θ``).

The generator's parts are ideal cylinders, and by default the bench declares them so (``form_prior_mm``
0: σ from the points alone). With the shipped profile's allowance for form a partial arc cannot see
(``--form-prior-mm 0.02``), σ on the partial-arc cells grows by design (``metrology.fitting.unseen_form``).

Target (SPEC §3): coverage ≥ 95 % for each quantity, σ ≤ 3× the RMS error, no confident wrong.
Markdown table on stdout, progress on stderr, a final line with the overall coverage. Usage::

    .venv/bin/python bench/coverage.py                # 200 pairs, 20k points a part
    .venv/bin/python bench/coverage.py --pairs 40     # a smaller sample
    .venv/bin/python bench/coverage.py --quick        # 10k points a part
    .venv/bin/python bench/coverage.py --form-prior-mm 0.02   # with the shipped profile's allowance for
                                                              # form a partial arc cannot see
    .venv/bin/python bench/coverage.py --ideal-scanner        # the scanner declared ideal too
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import independent_scans as gen  # noqa: E402

from metrology.foundation.profile import default_profile  # noqa: E402
from metrology.measure import measure_pair  # noqa: E402
from metrology.reading.io import InputError  # noqa: E402

SLACK_MM = 0.005
SLACK_DEG = math.degrees(SLACK_MM / gen.LEVER_MM)
TARGET_COVERAGE = 0.95
TARGET_SIGMA_RATIO = 3.0
QUANTITIES = ("d_a", "theta", "d_b")

S = gen.ScanSpec
# Each cell lists variants; pair k of a cell uses variant k mod len(variants). Pose and azimuths are drawn.
CELLS = {
    "nominal far 360°": [S(frame="far")],
    "origin inside a part": [S(frame="inside_outer", arc_deg=240.0), S(frame="inside_inner", arc_deg=300.0)],
    "metres (PLY / XYZ)": [S(units="m", arc_deg=270.0), S(units="m", file_format="xyz", arc_deg=200.0)],
    "120° arc": [S(arc_deg=120.0)],
    "25% strays + fixture ring": [
        S(stray_fraction=0.25, fixture="front", arc_deg=240.0),
        S(stray_fraction=0.25, fixture="behind", arc_deg=240.0),
    ],
    "no front face": [
        S(front_face=False, stray_fraction=0.05, arc_deg=270.0),
        S(front_face=False, fixture="front", arc_deg=270.0),
    ],
    "merged views": [S(views=3, arc_deg=150.0, frame="inside_outer"), S(views=2, arc_deg=200.0)],
    "far 1e6 mm": [S(frame="far", distance_mm=1e6, arc_deg=200.0)],
    "noise 5 / 50 µm": [S(noise_mm=0.005, arc_deg=240.0), S(noise_mm=0.05, arc_deg=240.0)],
    "2k points": [S(points_per_part=2_000, arc_deg=270.0)],
}


@dataclass
class CellStats:
    """Accumulated results of one cell: per accepted pair, |err| and σ of d_a (mm), θ (deg), d_b (mm)."""

    pairs: int = 0
    refused: int = 0
    errors: list = field(default_factory=list)  # (3,) per accepted pair
    sigmas: list = field(default_factory=list)

    def add(self, errors: np.ndarray, sigmas: np.ndarray) -> None:
        self.errors.append(errors)
        self.sigmas.append(sigmas)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.reshape(self.errors, (-1, 3)), np.reshape(self.sigmas, (-1, 3))


def _measure(spec: gen.ScanSpec, seed: int, folder: str, profile) -> tuple[np.ndarray, np.ndarray] | str:
    """(|err| (3,), σ (3,)) of one pair, or the refusal's message when the pipeline refuses it."""
    pair = gen.make_pair(spec, seed)
    inner, outer = gen.write_pair(pair, folder, stem=f"s{seed}")
    try:
        pose = measure_pair(str(inner), str(outer), units=spec.units, seed=0, profile=profile).pose
    except InputError as err:
        return str(err).split(": ", 1)[-1]
    finally:
        inner.unlink()
        outer.unlink()
    t = pair.truth
    errors = np.abs([pose.d_a_mm - t.d_a_mm, pose.theta_deg - t.theta_deg, pose.d_b_mm - t.d_b_mm])
    return errors, np.array([pose.sigma_d_a_mm, pose.sigma_theta_deg, pose.sigma_d_b_mm])


def _confident_wrong(errors: np.ndarray, sigmas: np.ndarray) -> np.ndarray:
    slack = np.array([SLACK_MM, SLACK_DEG, SLACK_MM])
    return np.any(errors > 3 * sigmas + slack, axis=1)


def _on_target(errors: np.ndarray) -> np.ndarray:
    """(k,) bool: d_a and d_b within 5 µm and θ within 0.005°."""
    return (errors[:, 0] < SLACK_MM) & (errors[:, 1] < 0.005) & (errors[:, 2] < SLACK_MM)


def _percent(x: float) -> str:
    return "–" if math.isnan(x) else f"{100 * x:.0f} %"


def _ratio(x: float) -> str:
    return "–" if math.isnan(x) else (f"{x:.2g}" if x < 100 else f"{x:.0f}")


def _row(name: str, stats: CellStats) -> tuple[str, np.ndarray, np.ndarray]:
    errors, sigmas = stats.arrays()
    with np.errstate(divide="ignore", invalid="ignore"):
        covered = (errors <= 3 * sigmas).mean(axis=0) if len(errors) else np.full(3, np.nan)
        ratio = (
            np.sqrt((sigmas**2).mean(axis=0)) / np.sqrt((errors**2).mean(axis=0))
            if len(errors)
            else np.full(3, np.nan)
        )
        worst = float(np.max(errors / sigmas)) if len(errors) else math.nan
        on_target = float(np.mean(_on_target(errors))) if len(errors) else math.nan
    wrong = int(_confident_wrong(errors, sigmas).sum()) if len(errors) else 0
    cells = [
        name,
        str(stats.pairs),
        str(stats.refused),
        *map(_percent, covered),
        *map(_ratio, ratio),
        _ratio(worst),
        _percent(on_target),
        str(wrong),
    ]
    return "| " + " | ".join(cells) + " |", errors, sigmas


def run(n_pairs: int, points_per_part: int, form_prior_mm: float = 0.0, ideal_scanner: bool = False) -> None:
    names = list(CELLS)
    stats = {name: CellStats() for name in names}
    profile = replace(default_profile(), form_prior_mm=form_prior_mm)
    if ideal_scanner:  # the generator's scanner adds noise alone: its MPEs 0 declare it so
        scanner = replace(profile.scanner, probing_form_mpe_mm=0.0, probing_size_mpe_mm=0.0)
        profile = replace(profile, scanner=scanner)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        for k in range(n_pairs):
            name = names[k % len(names)]
            variants = CELLS[name]
            spec = variants[(k // len(names)) % len(variants)]
            if spec.points_per_part == S().points_per_part:  # cells that do not fix their own size
                spec = replace(spec, points_per_part=points_per_part)
            result = _measure(spec, seed=10_000 + k, folder=folder, profile=profile)
            stats[name].pairs += 1
            refused = isinstance(result, str)
            if refused:
                stats[name].refused += 1
            else:
                stats[name].add(*result)
            print(
                f"[{k + 1}/{n_pairs}] {name}: {'refused: ' + result if refused else 'measured'} "
                f"({time.perf_counter() - start:.0f} s)",
                file=sys.stderr,
            )

    print(
        f"σ coverage on independent scans: {n_pairs} pairs, {points_per_part} points a part "
        f"(2k cell: 2000), form_prior_mm {form_prior_mm:g}; coverage = share of accepted pairs "
        "with |err| ≤ 3σ. "
        f"Target: coverage ≥ {TARGET_COVERAGE:.0%}, σ / RMS error ≤ {TARGET_SIGMA_RATIO:g}, "
        f"confident wrong = 0.\n"
    )
    print(
        "| cell | pairs | refused | cov d_a | cov θ | cov d_b | σ/RMS d_a | σ/RMS θ | σ/RMS d_b "
        "| worst \\|err\\|/σ | within target | confident wrong |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    all_errors, all_sigmas = [], []
    for name in names:
        line, errors, sigmas = _row(name, stats[name])
        print(line)
        all_errors.append(errors)
        all_sigmas.append(sigmas)
    errors, sigmas = np.concatenate(all_errors), np.concatenate(all_sigmas)
    refused = sum(s.refused for s in stats.values())
    covered = (errors <= 3 * sigmas).mean(axis=0) if len(errors) else np.full(3, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.sqrt((sigmas**2).mean(axis=0)) / np.sqrt((errors**2).mean(axis=0))
    print(
        f"\nσ / RMS error over every accepted pair: d_a {_ratio(ratio[0])}, θ {_ratio(ratio[1])}, "
        f"d_b {_ratio(ratio[2])}"
    )
    print(
        f"overall: coverage d_a {_percent(covered[0])}, θ {_percent(covered[1])}, d_b {_percent(covered[2])} "
        f"over {len(errors)} accepted of {n_pairs} pairs; within target "
        f"{_percent(float(np.mean(_on_target(errors)))) if len(errors) else '–'}; refused {refused}; "
        f"confident wrong {int(_confident_wrong(errors, sigmas).sum()) if len(errors) else 0} "
        f"(target ≥ {TARGET_COVERAGE:.0%}, σ ≤ {TARGET_SIGMA_RATIO:g}× RMS error, 0 confident wrong)"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=200, help="number of seeded pairs (default 200)")
    parser.add_argument("--quick", action="store_true", help="10k points a part instead of 20k")
    parser.add_argument(
        "--form-prior-mm",
        type=float,
        default=0.0,
        help="the profile's allowance for unseen form (default 0: the generator's parts are "
        "ideal, declared so; the shipped profile's is 0.02)",
    )
    parser.add_argument(
        "--ideal-scanner",
        action="store_true",
        help="declare the scanner ideal too (probing MPEs 0: the generator's adds noise alone)",
    )
    args = parser.parse_args(argv)
    if args.pairs < 1:
        parser.error("--pairs must be at least 1")
    run(args.pairs, 10_000 if args.quick else 20_000, args.form_prior_mm, args.ideal_scanner)


if __name__ == "__main__":
    main()
