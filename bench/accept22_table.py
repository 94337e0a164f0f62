"""accept22: summarise accept22_run.py JSON lines: coverage (|err| ≤ 3σ), σ/RMS error, SAFE, per view."""

import json
import sys

import numpy as np

for f in sys.argv[1:]:
    recs = [json.loads(line) for line in open(f)]
    print(f"## {f}")
    print(
        "| view | n | refused | within 3σ d_a/θ/d_b | σ_rms/err_rms d_a/θ/d_b | worst |err|/σ "
        "| RMS err d_a µm | SAFE |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for v in sorted({r["spec"]["view_deg"] for r in recs}):
        rs = [r for r in recs if r["spec"]["view_deg"] == v]
        ok = [r for r in rs if "est" in r]
        t = np.array([[r["truth"]["d_a"], r["truth"]["theta"], r["truth"]["d_b"]] for r in ok])
        e = np.abs(np.array([r["est"] for r in ok]) - t)
        s = np.array([r["sig"] for r in ok])
        cov = (e <= 3 * s).mean(0)
        ratio = np.sqrt((s**2).mean(0) / (e**2).mean(0))
        z = (e / s).max(0)
        safe = [r["safe"] for r in ok if "safe" in r]
        print(
            f"| {v} | {len(rs)} | {len(rs) - len(ok)} | "
            + "/".join(f"{100 * c:.0f}%" for c in cov)
            + " | "
            + "/".join(f"{x:.2g}" for x in ratio)
            + " | "
            + "/".join(f"{x:.2g}" for x in z)
            + f" | {1e3 * np.sqrt((e[:, 0] ** 2).mean()):.2g} | {sum(safe)}/{len(safe)} |"
        )
    ok = [r for r in recs if "est" in r]
    t = np.array([[r["truth"]["d_a"], r["truth"]["theta"], r["truth"]["d_b"]] for r in ok])
    e = np.abs(np.array([r["est"] for r in ok]) - t)
    s = np.array([r["sig"] for r in ok])
    print("all: within 3σ", (e <= 3 * s).mean(0).round(3), "of", len(ok))
    for r, ee, ss in zip(ok, e, s):
        if (ee > 3 * ss).any() or ("safe" in r and not r["safe"]):
            print(
                "  flagged:",
                r["spec"]["view_deg"],
                r["spec"]["form"],
                r["spec"]["form_on"],
                r["seed"],
                "err/σ",
                (ee / ss).round(2),
                "safe",
                r.get("safe"),
                "truth",
                r["truth"],
            )
