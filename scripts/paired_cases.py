#!/usr/bin/env python3
"""Two studies of the same cases under one change, compared case by case from their case files
(`DIR/cases/*.json`): the first blow, which starts from the same state in both and so shows
the change's own effect, and the counted sequence (blows `counted_from` … `count`), whose later
blows start from states the change has already moved. Prints a Markdown table and the paired
geometric mean of N60(B)/N60(A) over the cases with its 95 % Student-t interval and the sd of
one case's move, and the settling and total steps of each study's blows.

    python3 scripts/paired_cases.py STUDY_A STUDY_B
"""
import glob
import json
import math
import os
import sys


def t95(dof):
    """The two-sided 95 % quantile of Student's t: the x where the CDF reaches 0.975, the CDF
    integrated from the density (Simpson's rule) and inverted by bisection."""

    def pdf(x):
        c = math.lgamma((dof + 1) / 2) - math.lgamma(dof / 2) - 0.5 * math.log(dof * math.pi)
        return math.exp(c - (dof + 1) / 2 * math.log1p(x * x / dof))

    def cdf(x, n=2000):
        h = x / n
        s = pdf(0) + pdf(x) + sum((4 if k % 2 else 2) * pdf(k * h) for k in range(1, n))
        return 0.5 + s * h / 3

    lo, hi = 0.0, 100.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if cdf(mid) < 0.975 else (lo, mid)
    return (lo + hi) / 2


def cases(study):
    out = {}
    for f in sorted(glob.glob(f"{study}/cases/*.json")):
        with open(f) as fh:
            out[os.path.basename(f)[:-5]] = json.load(fh)["summary"]["blows"]
    return out


def counted(blows):
    """(counted set, N60) of blows 2 … k (the presets' `counted_from` default)."""
    c = blows[1:]
    s = sum(b["penetration"] for b in c)
    er = sum(b["ER"] for b in c) / len(c)
    return s, 0.30 * len(c) / s * er / 0.6


def steps(blows, key):
    """A key's sum over the blows (0 where a file predates it)."""
    return sum(b.get(key, 0) for b in blows)


def main(a_dir, b_dir):
    a, b = cases(a_dir), cases(b_dir)
    names = [n for n in a if n in b]
    if not names:
        sys.exit(f"no case of {a_dir} is in {b_dir}")
    print("| case | blow 1 set A → B (mm) | change | t_switch A → B (ms) | E_blow change | "
          "counted set A → B (mm) | change | N60 A → B | settling steps A → B | steps A → B |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    logs = []
    for n in names:
        x, y = a[n], b[n]
        s1, s2 = x[0]["penetration"], y[0]["penetration"]
        e1, e2 = x[0]["e_blow"], y[0]["e_blow"]
        (ca, na), (cb, nb) = counted(x), counted(y)
        logs.append(math.log(nb / na))
        print(f"| {n} | {s1 * 1e3:.3f} → {s2 * 1e3:.3f} | {(s2 / s1 - 1) * 100:+.3f} % | "
              f"{x[0]['t_switch'] * 1e3:.1f} → {y[0]['t_switch'] * 1e3:.1f} | "
              f"{(e2 / e1 - 1) * 100:+.3f} % | {ca * 1e3:.2f} → {cb * 1e3:.2f} | "
              f"{(cb / ca - 1) * 100:+.1f} % | {na:.2f} → {nb:.2f} | "
              f"{steps(x, 'settling_steps'):,} → {steps(y, 'settling_steps'):,} | "
              f"{steps(x, 'steps'):,} → {steps(y, 'steps'):,} |")
    m = sum(logs) / len(logs)
    if len(logs) > 1:
        sd = math.sqrt(sum((v - m) ** 2 for v in logs) / (len(logs) - 1))
        half = t95(len(logs) - 1) * sd / math.sqrt(len(logs))
        print(f"\nN60(B)/N60(A), paired over {len(logs)} cases: {math.exp(m):.3f} "
              f"[{math.exp(m - half):.3f}, {math.exp(m + half):.3f}]; a case's move "
              f"(sd of ln N60(B)/N60(A)): {sd * 100:.1f} %")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
