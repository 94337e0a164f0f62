"""accept22 driver: fit pairs from accept22_gen through measure_pair; one JSON line per pair on stdout.

Modes: ``mix`` (4 views × 4 pairs), ``ideal0`` (parts declared ideal), ``bias`` (a scanner biased within
its specification, 200° and 360°), ``one``; ``table`` and ``table-bias``: issue 22 item 6's table, views
120–360° × 6 pairs (2 ideal, 4 formed within the prior: ovals and 3-lobes on either part) with the scanner
unbiased, or 120–360° × 3 pairs (ideal, an oval bore, a 3-lobed spigot) with it biased along the beam
(3 µm head-on, 8 µm·(1/cos i − 1), capped at 40 µm); ``spec-mix`` and ``spec-mix-harmonic``: SPEC §3's
class, per view 150–360° 8 pairs (``--pairs N``, a multiple of 4; ``--views 150,180``), each a cell of
ideal/formed parts × ideal/biased scanner (forms drawn from the drawing's prior, or one harmonic k = 2..6 at
the prior's full amplitude; the bias drawn within the shipped ``[scanner]`` MPEs), 60,000 points a part, the
pose planned. ``before``/``after``
is which checkout is on PYTHONPATH (``PYTHONPATH=/path/to/main``)::

    PYTHONPATH=$PWD .venv/bin/python bench/accept22_run.py table > /tmp/t.jsonl
    .venv/bin/python bench/accept22_table.py /tmp/t.jsonl
"""

import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import accept22_gen as g

from metrology.foundation.profile import default_profile
from metrology.measure import measure_pair
from metrology.reading.io import InputError


def spec_mix(mode, views, pairs):
    """SPEC §3's mix: per view ``pairs`` pairs, a quarter in each cell (ideal | formed) × (ideal | biased).

    Each pair's pose, form and bias come from its own seed (``default_rng([seed, 22])``), so a flagged
    case is rebuilt from its seed alone, whichever views and pairs were asked for.
    """
    prof = default_profile()
    amp_mm = prof.form_prior_mm  # the shipped profile has no [tolerances]: the prior's zone is 2A
    variant = "harmonic" if mode == "spec-mix-harmonic" else "prior"
    jobs = []
    for v in views:
        for k in range(pairs):
            formed, biased = k % 2 == 1, (k // 2) % 2 == 1
            seed = (60000 if variant == "prior" else 90000) + 100 * v + k
            pr = np.random.default_rng([seed, 22])
            spec = g.Spec(v, pr.uniform(0, 0.1), pr.uniform(0, 0.08), points=60000)
            extra = {}
            if formed:
                (c_in, how_in), (c_out, how_out) = (
                    g.draw_form(pr, amp_mm, variant),
                    g.draw_form(pr, amp_mm, variant),
                )
                spec = replace(
                    spec, form="field", form_on="both", form_in_mm=tuple(c_in), form_out_mm=tuple(c_out)
                )
                extra["form_drawn"] = dict(inner=how_in, outer=how_out)
            if biased:
                sc = prof.scanner
                b0, b1, cap = g.draw_bias(pr, sc.probing_form_mpe_mm, sc.probing_size_mpe_mm)
                spec = replace(spec, bias_um=(b0, b1), grazing_cap_um=cap)
            jobs.append((spec, seed, None, extra))
    return jobs


def one(spec, seed, prior=None, plan=True, folder=f"/tmp/acc22_{os.getpid()}"):
    Path(folder).mkdir(exist_ok=True)
    a, b, vp, t = g.make(spec, seed)
    fi, fo = f"{folder}/i{seed}.xyz", f"{folder}/o{seed}.xyz"
    g.write(fi, a)
    g.write(fo, b)
    prof = default_profile() if prior is None else replace(default_profile(), form_prior_mm=prior)
    t0 = time.time()
    fields = {"bias_um": list(spec.bias_um), "form_in_mm": list(spec.form_in_mm)}
    rec = dict(
        spec=vars(spec) | fields | {"form_out_mm": list(spec.form_out_mm)}, seed=seed, prior=prior, truth=t
    )
    try:
        m = measure_pair(fi, fo, seed=0, profile=prof)
    except InputError as e:
        rec["refused"] = str(e)
        return rec
    p = m.pose
    rec.update(
        est=[p.d_a_mm, p.theta_deg, p.d_b_mm],
        sig=[p.sigma_d_a_mm, p.sigma_theta_deg, p.sigma_d_b_mm],
        fit_s=round(time.time() - t0, 1),
    )
    if plan:
        from planner import NoSafePathError, plan_pose

        try:
            rec["safe"] = bool(plan_pose(m.document, profile=prof).safe)
        except NoSafePathError as e:  # the planner's refusal of the measured pose: not SAFE
            rec["safe"], rec["no_safe_path"] = False, str(e)
    return rec


if __name__ == "__main__":
    mode = sys.argv[1]
    rng = np.random.default_rng(2222)
    views = [150, 200, 270, 360]
    jobs = []
    if mode == "mix":
        for v in views:
            for k, (form, on) in enumerate(
                [("ideal", "outer"), ("oval", "outer"), ("lobe3", "inner"), ("oval", "inner")]
            ):
                jobs.append(
                    (g.Spec(v, rng.uniform(0, 0.1), rng.uniform(0, 0.08), form, on), 1000 + 10 * v + k, None)
                )
    elif mode == "ideal0":
        for v in views:
            for k in range(3):
                jobs.append((g.Spec(v, rng.uniform(0, 0.1), rng.uniform(0, 0.08)), 5000 + 10 * v + k, 0.0))
    elif mode == "bias":
        for v in [200, 360]:
            for k in range(2):
                jobs.append(
                    (
                        g.Spec(v, rng.uniform(0, 0.1), rng.uniform(0, 0.08), bias_um=(3.0, 8.0)),
                        7000 + 10 * v + k,
                        None,
                    )
                )
    elif mode in ("table", "table-bias"):
        bias = (3.0, 8.0) if mode == "table-bias" else (0.0, 0.0)
        cells = [("ideal", "outer"), ("oval", "outer"), ("lobe3", "inner"), ("ideal", "inner")]
        views = [120, 150, 180, 200, 240, 270, 360]
        if mode == "table":
            cells += [("oval", "inner"), ("lobe3", "outer")]
        else:  # the biased scanner's table: 3 pairs a view (ideal, and formed on either part)
            cells, views = cells[:3], [120, 150, 200, 270, 360]
        for v in views:
            for k, (form, on) in enumerate(cells):
                spec = g.Spec(v, rng.uniform(0, 0.1), rng.uniform(0, 0.08), form, on, bias_um=bias)
                jobs.append((spec, 3000 + 10 * v + k, None))
    elif mode in ("spec-mix", "spec-mix-harmonic"):
        opt = dict(zip(sys.argv[2::2], sys.argv[3::2]))
        views = [int(x) for x in opt.get("--views", "150,180,200,240,270,360").split(",")]
        jobs = spec_mix(mode, views, int(opt.get("--pairs", 8)))
    elif mode == "one":
        jobs.append((g.Spec(200, 0.05, 0.04, "oval"), 1, None))
    for spec, seed, prior, *extra in jobs:
        t0 = time.time()
        rec = one(spec, seed, prior, plan=mode != "ideal0") | (extra[0] if extra else {})
        print(json.dumps(rec), flush=True)
        print(f"{mode} view {spec.view_deg} seed {seed}: {time.time() - t0:.0f} s", file=sys.stderr)
