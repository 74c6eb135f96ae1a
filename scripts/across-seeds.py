#!/usr/bin/env python3
"""Across-seed statistics of agents evaluated side by side as separate controllers.

A run of `scenarios/experiments/suite-seeds/` evaluates the five training seeds of one Agent#1
as the controllers `two_agent:seed0,reach` … `two_agent:seed4,reach`, or each with an Agent#2
seed of its own, `two_agent:seed0,reach_suite0` … (a trailing number on Agent#2's name equal to
the seed is that seed's, not part of the family), and their `shielded:` forms, on each suite. This reads the run's `summary.csv` (docs/results.md) and prints, per
suite, cell (ground truth, sensor head, …) and controller family, each seed's contacts and success, and the mean ± 95 %
interval over the seeds (Student t, n − 1 degrees of freedom) of success (%: e < 10 mm and no contact), contacts,
mean e and max e (mm), then the pooled row over the suites per cell and family. Only the standard library.

Usage: scripts/across-seeds.py RUN_DIR [--committed 0] (one seed for every cell, one per
unnamed cell in cell order: `--committed 0,4` = seed 0 in cell-0, seed 4 in cell-1, or one per
named cell: `--committed mixed=0,head-arm=4`)
"""

import argparse
import csv
import math
import re
import statistics
import sys
from pathlib import Path

# Two-sided 97.5 % quantiles of Student's t by degrees of freedom.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}

PATTERN = re.compile(r"^(?P<prefix>(?:shielded:)?)two_agent:seed(?P<seed>\d+),(?P<reacher>.+?)(?P=seed)?$")


def mean_hw(xs):
    """Mean and the half-width of its 95 % interval (0 for a single value)."""
    m = statistics.fmean(xs)
    if len(xs) < 2:
        return m, 0.0
    return m, T975.get(len(xs) - 1, 1.96) * statistics.stdev(xs) / math.sqrt(len(xs))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--committed", default="0", help="the committed seed, one per cell (0,4) or per named cell (mixed=0,head-arm=4)")
    a = ap.parse_args()
    try:
        items = a.committed.split(",")
        named = {k: int(v) for k, v in (x.split("=") for x in items if "=" in x)}
        committed_seeds = [int(x) for x in items if "=" not in x] or [0]
    except ValueError:
        sys.exit(f"--committed: expected seeds like 0, 0,4 or mixed=0,head-arm=4, found {a.committed!r}")

    def committed_of(cell):
        """The committed seed of `cell` (a named cell by name, `cell-<k>` by its index)."""
        if cell in named:
            return named[cell]
        k = cell.rsplit("-", 1)[-1]
        k = int(k) if cell.startswith("cell-") and k.isdigit() else 0
        return committed_seeds[min(k, len(committed_seeds) - 1)]

    path = a.run_dir / "summary.csv"
    try:
        rows = list(csv.DictReader(path.open(newline="")))
    except OSError as e:
        sys.exit(f"{path}: {e}")
    # (suite, cell, family) -> seed -> row
    groups = {}
    for r in rows:
        m = PATTERN.match(r["controller"])
        # The harness's own pools (`pooled:<pool>`) would count every suite twice.
        if not m or r["variant"] == "without_obstacle" or r["scenario"].startswith("pooled:"):
            continue
        family = f"{m['prefix']}two_agent:seed*,{m['reacher']}"
        suite = r["scenario"]
        cell = r["cell"]
        groups.setdefault((suite, cell, family), {})[int(m["seed"])] = r
    if not groups:
        sys.exit(f"{path}: no two_agent:seedN controllers")
    pooled = {}
    print("| suite | cell | system | per seed: contacts · success | success % (mean ± 95 %) | contacts | mean e (mm) | max e (mm) | committed seed − mean (points) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (suite, cell, family), by_seed in sorted(groups.items()):
        seeds = sorted(by_seed)
        succ = [100 * float(by_seed[s]["success_rate"]) for s in seeds]
        coll = [int(by_seed[s]["collisions"]) for s in seeds]
        emean = [float(by_seed[s]["e_mean_mm"]) for s in seeds]
        emax = [float(by_seed[s]["e_max_mm"]) for s in seeds]
        for s, c in zip(seeds, coll):
            p = pooled.setdefault((cell, family, s), [0, 0.0, 0])
            n = int(by_seed[s]["episodes"])
            p[0] += c
            p[1] += float(by_seed[s]["success_rate"]) * n
            p[2] += n
        per = ", ".join(f"{s}: {c} · {x:.1f} %" for s, c, x in zip(seeds, coll, succ))
        (sm, sh), (cm, ch), (em, eh), (xm, xh) = map(mean_hw, (succ, coll, emean, emax))
        c = committed_of(cell)
        committed = succ[seeds.index(c)] - sm if c in seeds else float("nan")
        print(f"| {suite} | {cell} | {family} | {per} | {sm:.1f} ± {sh:.1f} | {cm:.1f} ± {ch:.1f} | {em:.2f} ± {eh:.2f} | {xm:.1f} ± {xh:.1f} | {committed:+.1f} |")
    for cell, family in sorted({(c, f) for c, f, _ in pooled}):
        seeds = sorted(s for c, f, s in pooled if (c, f) == (cell, family))
        succ = [100 * pooled[(cell, family, s)][1] / pooled[(cell, family, s)][2] for s in seeds]
        coll = [pooled[(cell, family, s)][0] for s in seeds]
        n = pooled[(cell, family, seeds[0])][2]
        per = ", ".join(f"{s}: {c} · {x:.1f} %" for s, c, x in zip(seeds, coll, succ))
        (sm, sh), (cm, ch) = mean_hw(succ), mean_hw(coll)
        print(f"| pooled ({n} episodes) | {cell} | {family} | {per} | {sm:.1f} ± {sh:.1f} | {cm:.1f} ± {ch:.1f} | | | |")

if __name__ == "__main__":
    main()
