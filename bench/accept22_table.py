"""accept22: summarise accept22_run.py JSON lines: coverage (|err| ≤ 3σ), σ/RMS error, SAFE, per view.

A ``spec-mix`` file (its pairs carry a drawn form or a bias within class) also gets the same table split by
ideal/formed parts and unbiased/biased scanner, and every pair beyond 3σ or not SAFE listed with its seed,
view, form and bias (rebuilt by ``accept22_run.spec_mix``)."""

import json
import sys

import numpy as np

HEAD = (
    "| view | subset | n | refused | within 3σ d_a/θ/d_b | σ_rms/err_rms d_a/θ/d_b | worst \\|err\\|/σ "
    "| RMS err / RMS σ d_a µm | SAFE |\n|---|---|---|---|---|---|---|---|---|"
)


def errors(ok):
    """|error| (n, 3) and σ (n, 3) of d_a (mm), θ (°), d_b (mm)."""
    t = np.array([[r["truth"]["d_a"], r["truth"]["theta"], r["truth"]["d_b"]] for r in ok])
    return np.abs(np.array([r["est"] for r in ok]) - t), np.array([r["sig"] for r in ok])


def row(v, name, rs):
    ok = [r for r in rs if "est" in r]
    if not ok:
        return f"| {v} | {name} | {len(rs)} | {len(rs)} | | | | | |"
    e, s = errors(ok)
    cov = (e <= 3 * s).mean(0)
    ratio = np.sqrt((s**2).mean(0) / (e**2).mean(0))
    safe = [r["safe"] for r in ok if "safe" in r]
    rms = f"{1e3 * np.sqrt((e[:, 0] ** 2).mean()):.2g} / {1e3 * np.sqrt((s[:, 0] ** 2).mean()):.2g}"
    return (
        f"| {v} | {name} | {len(rs)} | {len(rs) - len(ok)} | "
        + "/".join(f"{100 * c:.0f}%" for c in cov)
        + " | "
        + "/".join(f"{x:.2g}" for x in ratio)
        + " | "
        + "/".join(f"{x:.2g}" for x in (e / s).max(0))
        + f" | {rms} | {sum(safe)}/{len(safe)} |"
    )


def is_spec_mix(r):
    return r["spec"]["form"] == "field" or r["spec"].get("grazing_cap_um") is not None


SUBSETS = {
    "ideal parts": lambda r: r["spec"]["form"] != "field",
    "formed parts": lambda r: r["spec"]["form"] == "field",
    "unbiased scanner": lambda r: not any(r["spec"]["bias_um"]),
    "biased scanner": lambda r: any(r["spec"]["bias_um"]),
}


def flagged(recs):
    ok = [r for r in recs if "est" in r]
    e, s = errors(ok)
    for r, ee, ss in zip(ok, e, s):
        if (ee > 3 * ss).any() or ("safe" in r and not r["safe"]):
            sp = r["spec"]
            form = sp["form"] + (f" {r['form_drawn']}" if "form_drawn" in r else f" on {sp['form_on']}")
            print(
                f"  flagged: view {sp['view_deg']} seed {r['seed']} form {form} bias_um "
                f"{np.round(sp['bias_um'], 2).tolist()} cap {sp.get('grazing_cap_um')} err/σ "
                f"{(ee / ss).round(2).tolist()} err µm/m° {(1e3 * ee).round(2).tolist()} "
                f"safe {r.get('safe')} "
                f"truth {r['truth']}"
            )


for f in sys.argv[1:]:
    recs = [json.loads(line) for line in open(f)]
    mix = any(is_spec_mix(r) for r in recs)
    print(f"## {f}")
    print(HEAD)
    views = sorted({r["spec"]["view_deg"] for r in recs})
    for v in views:
        print(row(v, "all", [r for r in recs if r["spec"]["view_deg"] == v]))
    if mix:
        print("\nsplit:\n" + HEAD)
        for name, keep in SUBSETS.items():
            for v in views:
                print(row(v, name, [r for r in recs if r["spec"]["view_deg"] == v and keep(r)]))
    ok = [r for r in recs if "est" in r]
    e, s = errors(ok)
    print("all: within 3σ", (e <= 3 * s).mean(0).round(3), "of", len(ok))
    flagged(recs)
