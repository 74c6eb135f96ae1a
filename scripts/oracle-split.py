#!/usr/bin/env python3
"""Splits a run's episodes by what the `rrt_connect` oracle could do in them.

A controller that fails where the planner (which knows every obstacle) finds no path with its
clearance margin is failing a different episode from one that fails where the planner succeeds:
the first kind needs a passage narrower than the margin. This reads the `episodes.csv` files of
RUN (an evaluation that included `rrt_connect` at its default margin) and, optionally, of
NARROW (the same episodes with only `rrt_connect`, run at a smaller `rrt_connect.margin_m`),
and prints a Markdown table: per episode class (the oracle succeeds; only the narrow-margin
planner succeeds; neither), the number of episodes and, per controller, its failures (not
e < 10 mm without contact) and stuck episodes (e > 50 mm). Episodes are matched by scenario,
cell, seed and episode index; only the obstacle variant (`with_obstacle` or `as_given`). With
`--oracle ORACLE_RUN` the default-margin oracle's rows come from that run instead (the same
episodes; RUN's other episodes are left out), so the controllers of RUN need not have been run
beside it. Standard library only.

Usage: scripts/oracle-split.py RUN_DIR [NARROW_RUN_DIR] [--oracle ORACLE_RUN_DIR]
"""

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

ORACLE = "rrt_connect"
SUCCESS_M = 0.010
STUCK_M = 0.050


def episodes(run):
    """(scenario, cell, seed, episode) → controller → row, over every episodes.csv under `run`."""
    found = defaultdict(dict)
    files = sorted(Path(run).glob("*/cell-*/seed-*/episodes.csv"))
    if not files:
        sys.exit(f"oracle-split: no */cell-*/seed-*/episodes.csv under {run}")
    for path in files:
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                if row["variant"] not in ("with_obstacle", "as_given"):
                    continue
                key = (row["scenario"], row["cell"], row["seed"], int(row["episode"]))
                found[key][row["controller"]] = row
    return found


def succeeded(row):
    return float(row["e_m"]) < SUCCESS_M and row["collision"] == "false"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("narrow", nargs="?")
    parser.add_argument("--oracle", help="run holding the default-margin rrt_connect rows")
    args = parser.parse_args()
    run = episodes(args.run)
    if args.oracle:
        oracle = episodes(args.oracle)
        run = {key: rows for key, rows in run.items() if ORACLE in oracle.get(key, {})}
        for key, rows in run.items():
            rows[ORACLE] = oracle[key][ORACLE]
    narrow = episodes(args.narrow) if args.narrow else {}

    if args.narrow:
        classes = ["oracle succeeds", "only the narrow-margin planner succeeds", "neither succeeds"]
    else:
        classes = ["oracle succeeds", "oracle fails"]
    count = defaultdict(int)
    fails = defaultdict(int)
    stuck = defaultdict(int)
    controllers = set()
    for key, rows in run.items():
        if ORACLE not in rows:
            sys.exit(f"oracle-split: {args.run} has no {ORACLE} row for episode {key}")
        if succeeded(rows[ORACLE]):
            cls = classes[0]
        elif not args.narrow:
            cls = classes[1]
        else:
            other = narrow.get(key, {}).get(ORACLE)
            if other is None:
                sys.exit(f"oracle-split: {args.narrow} has no {ORACLE} row for episode {key}")
            cls = classes[1] if succeeded(other) else classes[2]
        count[cls] += 1
        for name, row in rows.items():
            if name == ORACLE:
                continue
            controllers.add(name)
            fails[(cls, name)] += not succeeded(row)
            stuck[(cls, name)] += float(row["e_m"]) > STUCK_M

    names = sorted(controllers)
    print("| episodes | n | " + " | ".join(f"`{n}` failed · stuck" for n in names) + " |")
    print("|---|---|" + "---|" * len(names))
    for cls in classes + ["all"]:
        keys = classes if cls == "all" else [cls]
        n = sum(count[k] for k in keys)
        cells = [
            f"{sum(fails[(k, c)] for k in keys)} · {sum(stuck[(k, c)] for k in keys)}" for c in names
        ]
        print(f"| {cls} | {n} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
