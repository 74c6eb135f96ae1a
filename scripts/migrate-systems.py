#!/usr/bin/env python3
"""Renames the controllers of summaries written before their scenario named its systems.

A scenario's `[systems]` table gives controller specs short names (`suite-system =
"two_agent:avoid_suite,reach_suite"`); results then carry the name (`shielded:<name>` for the
shielded spec). This rewrites the `"controller"` values of summary.json files as text, and the
`controller` column of the summary.csv beside each, so every number keeps its bytes:

    python3 scripts/migrate-systems.py --system suite-system=two_agent:avoid_suite,reach_suite \\
        --system paper-system=two_agent:avoid,reach reports/benchmark/summary.json

Only give it the summaries of scenarios that name those systems. Standard library only.
"""
import argparse
import csv
import io
import json
import re
import sys
from pathlib import Path

SHIELDED = "shielded:"


def renaming(systems):
    """spec -> name, with the shielded forms."""
    m = {}
    for s in systems:
        name, sep, spec = s.partition("=")
        if not sep or not name or not spec:
            sys.exit(f"--system {s!r}: expected NAME=SPEC")
        m[spec] = name
        m[SHIELDED + spec] = SHIELDED + name
    return m


def migrate(path, m):
    text = path.read_text()
    n = 0

    def sub(match):
        nonlocal n
        old = json.loads(match[1])
        if old in m:
            n += 1
            return f'"controller": {json.dumps(m[old])}'
        return match[0]

    path.write_text(re.sub(r'"controller": ("(?:[^"\\]|\\.)*")', sub, text))
    csv_path = path.with_suffix(".csv")
    if csv_path.exists():
        rows = list(csv.reader(io.StringIO(csv_path.read_text(), newline="")))
        c = rows[0].index("controller")
        for r in rows[1:]:
            r[c] = m.get(r[c], r[c])
        buf = io.StringIO(newline="")
        csv.writer(buf, lineterminator="\n").writerows(rows)
        csv_path.write_text(buf.getvalue())
    return n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--system", action="append", required=True, metavar="NAME=SPEC")
    ap.add_argument("files", nargs="+", type=Path)
    a = ap.parse_args()
    m = renaming(a.system)
    for f in a.files:
        print(f"{f}: {migrate(f, m)} groups renamed")


if __name__ == "__main__":
    main()
