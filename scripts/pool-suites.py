#!/usr/bin/env python3
"""Pools a run's per-suite rows into one row per cell and controller.

An evaluation of several suites (e.g. the six validation draws in `scenarios/validation/`) writes
one `summary.csv` row per suite, cell and controller (docs/results.md). Selecting a candidate
needs the pooled numbers: this prints, per cell and controller, the episodes, contact episodes,
success (%, e < 10 mm and no contact), stuck episodes (e > 50 mm), mean e and max e (mm)
over all the suites' episodes, as a Markdown table sorted by cell then controller (checkpoint
paths in cell labels shortened to `agent=file stem`). The harness's own pooled groups (scenario
`pooled:<pool>`, from `[report] pool`) are left out, so nothing is counted twice. Only the
standard library.

With `--by-suite`: one table per cell instead, a row per controller and a column per suite
(contacts · success; the scenario names' common prefix dropped) and the pooled column.

Usage: scripts/pool-suites.py RUN_DIR [--variant with_obstacle] [--skip SCENARIO]… [--by-suite]
"""

import argparse
import csv
import re
import sys
from collections import defaultdict
from pathlib import Path


CHECKPOINT = re.compile(r'agents\.(?P<agent>[\w-]+)\.checkpoint="(?:[^"]*/)?(?P<stem>[^"/]+?)(?:\.safetensors)?"')


def short(label):
    """A cell label with each checkpoint path shortened to `agent=file stem`."""
    return CHECKPOINT.sub(lambda m: f"{m['agent']}={m['stem']}", label)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument(
        "--variant",
        default=None,
        help="only rows of this variant (default: every variant, pooled separately)",
    )
    ap.add_argument("--skip", action="append", default=[], help="leave out this scenario (repeatable)")
    ap.add_argument("--by-suite", action="store_true", help="a table per cell, a column per suite")
    args = ap.parse_args()
    path = args.run_dir / "summary.csv"
    try:
        rows = list(csv.DictReader(path.open(newline="")))
    except OSError as e:
        sys.exit(f"{path}: cannot read ({e})")
    records = []
    for i, r in enumerate(rows, start=2):
        # The harness's own pools (`[report] pool`) already join these rows: not again.
        if r.get("scenario", "").startswith("pooled:"):
            continue
        if r.get("scenario") in args.skip or (args.variant and r.get("variant") != args.variant):
            continue
        try:
            records.append(
                {
                    "scenario": r["scenario"],
                    "cell": r["cell"],
                    "label": r["cell_label"],
                    "controller": r["controller"],
                    "variant": r["variant"],
                    "n": int(r["episodes"]),
                    "contacts": int(r["collisions"]),
                    "clean": float(r["success_rate"]),
                    "stuck": float(r["stuck_rate"]),
                    "e": float(r["e_mean_mm"]),
                    "max": float(r["e_max_mm"]),
                }
            )
        except (KeyError, ValueError) as e:
            sys.exit(
                f"{path}: row {i}: expected scenario, cell, cell_label, controller, variant, episodes, "
                f"collisions, success_rate, stuck_rate, e_mean_mm, e_max_mm ({e})"
            )
    if args.by_suite:
        print_by_suite(records)
        return
    pooled = defaultdict(lambda: {"n": 0, "contacts": 0, "clean": 0.0, "stuck": 0.0, "e": 0.0, "max": 0.0})
    for r in records:
        p = pooled[(r["label"], r["controller"], r["variant"])]
        n = r["n"]
        p["n"] += n
        p["contacts"] += r["contacts"]
        p["clean"] += n * r["clean"]
        p["stuck"] += n * r["stuck"]
        p["e"] += n * r["e"]
        p["max"] = max(p["max"], r["max"])
    # The variant column only where the run has more than one.
    variants = len({v for (_, _, v) in pooled}) > 1
    print(
        "| cell | controller |"
        + (" variant |" if variants else "")
        + " episodes | contacts | success | stuck | mean e (mm) | max e (mm) |"
    )
    print("|---|---|" + ("---|" if variants else "") + "---|---|---|---|---|---|")
    for (cell, ctrl, variant), p in sorted(pooled.items()):
        n = p["n"]
        print(
            f"| {short(cell)} | {ctrl} |"
            + (f" {variant} |" if variants else "")
            + f" {n} | {p['contacts']} | {100 * p['clean'] / n:.1f} % | "
            f"{round(p['stuck'])} | {p['e'] / n:.2f} | {p['max']:.1f} |"
        )


def print_by_suite(records):
    """A table per cell (by id) and variant: controllers down, suites across, pooled last."""
    suites = list(dict.fromkeys(r["scenario"] for r in records))
    common = ""
    if len(suites) > 1:
        first = suites[0]
        while len(common) < len(first) and all(x.startswith(first[: len(common) + 1]) for x in suites):
            common = first[: len(common) + 1]
        common = common[: common.rfind("-") + 1]
    label = {}
    table = defaultdict(lambda: defaultdict(dict))
    for r in records:
        label.setdefault(r["cell"], r["label"])
        table[(r["cell"], r["variant"])][r["controller"]][r["scenario"]] = r
    for (cell, variant), by_controller in table.items():
        print(f"{cell}: {short(label[cell])} ({variant}) — contacts · success:\n")
        print("| controller | " + " | ".join(x[len(common):] for x in suites) + " | pooled |")
        print("|---|" + "---|" * (len(suites) + 1))
        for ctrl, by_suite in by_controller.items():
            cells = []
            for x in suites:
                got = by_suite.get(x)
                cells.append("–" if got is None else f"{got['contacts']} · {100 * got['clean']:.1f} %")
            n = sum(g["n"] for g in by_suite.values())
            contacts = sum(g["contacts"] for g in by_suite.values())
            clean = sum(g["n"] * g["clean"] for g in by_suite.values()) / n
            cells.append(f"{contacts} · {100 * clean:.1f} % ({n:,})")
            print(f"| `{ctrl}` | " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main()
