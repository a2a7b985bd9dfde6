#!/usr/bin/env python3
"""The measurement a blow sequence's length rests on, from `spt-vcc run` folders of one
sequence each (one seed per folder): the per-blow settled sets, their lag-1 autocorrelation
over the driven blows, and the counted N60 against the number of counted blows (counting
from blow 2), with its spread over the seeds.

    python3 scripts/sequence_stats.py RUN_DIR [RUN_DIR ...]
"""
import json
import math
import sys


def load(d):
    with open(f"{d}/summary.json") as f:
        s = json.load(f)
    # A run still going has written its blows so far, without the seed: name it by its folder.
    return f"seed {s['seed']}" if s.get("seed") else d.rstrip("/").rsplit("/", 1)[-1], s["blows"]


def lag1(x):
    """Lag-1 autocorrelation of a series about its own mean (None with fewer than 3)."""
    if len(x) < 3:
        return None
    m = sum(x) / len(x)
    den = sum((v - m) ** 2 for v in x)
    num = sum((x[i] - m) * (x[i + 1] - m) for i in range(len(x) - 1))
    return num / den if den > 0 else None


def main(dirs):
    runs = [load(d) for d in dirs]
    k_max = max(len(b) for _, b in runs)
    print("| blow | " + " | ".join(f"{s} set (mm)" for s, _ in runs) + " |")
    print("|---" * (len(runs) + 1) + "|")
    for k in range(k_max):
        cells = [f"{b[k]['penetration'] * 1e3:.2f}" if k < len(b) else "–" for _, b in runs]
        print(f"| {k + 1} | " + " | ".join(cells) + " |")
    print()
    for s, b in runs:
        sets = [x["penetration"] for x in b[1:]]
        r = lag1(sets)
        m = sum(sets) / len(sets) if sets else float("nan")
        sd = math.sqrt(sum((v - m) ** 2 for v in sets) / (len(sets) - 1)) if len(sets) > 1 else float("nan")
        rs = "–" if r is None else f"{r:+.2f}"
        print(f"{s}: driven blows 2–{len(b)}: mean set {m * 1e3:.2f} mm, CV {sd / m * 100:.1f} %, lag-1 autocorrelation {rs}")
    print()
    print("| blows counted (2 … k) | " + " | ".join(f"N60 {s}" for s, _ in runs) + " | ratio high/low over seeds |")
    print("|---" * (len(runs) + 2) + "|")
    for k in range(2, k_max + 1):
        vals = []
        for _, b in runs:
            if len(b) < k:
                vals.append(None)
                continue
            counted = b[1:k]
            S = sum(x["penetration"] for x in counted)
            er = sum(x["ER"] for x in counted) / len(counted)
            vals.append(0.30 * len(counted) / S * er / 0.6 if S > 0 else None)
        have = [v for v in vals if v]
        ratio = f"{max(have) / min(have):.3f}" if len(have) > 1 else "–"
        cells = [f"{v:.1f}" if v else "–" for v in vals]
        print(f"| {k - 1} (2–{k}) | " + " | ".join(cells) + f" | {ratio} |")


if __name__ == "__main__":
    main(sys.argv[1:])
