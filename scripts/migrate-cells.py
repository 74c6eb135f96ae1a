#!/usr/bin/env python3
"""Renames the cells of summaries written before a scenario named its cells (`[[cells]]`).

An unnamed cell was `cell-<i>`, its label its assignments; a named cell is its name, in the same
position (a cell's random draws derive from its position, so its numbers do not change). The
names come from the scenarios themselves: `harness sweep PATHS --dry-run --no-estimate` lists
every cell of every scenario in position order. Each summary.json is renamed as text (its
`"cell"` and `"cell_label"` values), and its summary.csv by rewriting those two columns, so every
number keeps its bytes; groups of scenarios that still have unnamed cells are left alone.
A `pooled:<pool>` group takes the names of the scenarios it pools (same cell id and label).

    python3 scripts/migrate-cells.py --harness target/release/harness --scenarios scenarios \\
        reports/benchmark/summary.json [more.json ...]

With `--legend DIR/cells.toml`: the names come from that file instead (for a measurement made
before its scenario named its cells: each `[cell-<i>]` table gives `name`, `about` and the
`overrides` labels it had), and DIR's summary.json, summary.csv and report.md are renamed; a
label the legend does not list is refused, so a legend cannot name the wrong cell.

With `--compare OLD NEW`: after migrating a copy of OLD (cells here; the success fields with
scripts/migrate-summary.py first), says whether every group of OLD is in NEW with every value
equal to the last bit (`step_time_us`, a wall time, excepted), and exits 1 if not.
Standard library only.
"""
import argparse
import csv
import io
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

CELL = re.compile(r"cell-(\d+)")


def cell_names(harness, scenarios):
    """Scenario name -> its cell names in position order, from the dry run's plan."""
    out = subprocess.run(
        [harness, "sweep", *scenarios, "--dry-run", "--no-estimate"],
        check=True, capture_output=True, text=True,
    ).stdout
    names = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) < 3 or not parts[2].startswith("seed-"):
            continue
        scenario, cell = parts[0], parts[1]
        cells = names.setdefault(scenario, [])
        if cell not in cells:
            cells.append(cell)
    return names


def mapping(groups, names):
    """(scenario, old cell id) -> new name, for the groups of scenarios with named cells."""
    m = {}
    for g in groups:
        match = CELL.fullmatch(g["cell"])
        cells = names.get(g["scenario"])
        if match and cells and int(match[1]) < len(cells):
            new = cells[int(match[1])]
            if new != g["cell"]:
                m[(g["scenario"], g["cell"])] = (new, g["cell_label"])
    # A pooled group: the name its member scenarios give the same cell id and label.
    by_label = {(old, label): new for (s, old), (new, label) in m.items()}
    for g in groups:
        if g["scenario"].startswith("pooled:"):
            new = by_label.get((g["cell"], g["cell_label"]))
            if new:
                m[(g["scenario"], g["cell"])] = (new, g["cell_label"])
    return m


def legend_mapping(groups, legend, where):
    """(scenario, old cell id) -> new name, from a legend file; refuses a label it does not list."""
    m = {}
    for g in groups:
        entry = legend.get(g["cell"])
        if entry is None or g["cell_label"] not in entry["overrides"]:
            sys.exit(f"{where}: cell {g['cell']} labelled {g['cell_label']!r} is not in the legend")
        m[(g["scenario"], g["cell"])] = (entry["name"], g["cell_label"])
    return m


REPORT_CELL = re.compile(r"cell-(\d+) \(([^|\n]*)\)(?= \||\n)")


def migrate_report(path, legend):
    """Renames `cell-<i> (short label)` in a report.md, and the bare short labels of its headline."""
    text = path.read_text()
    short = {}
    for match in REPORT_CELL.finditer(text):
        name = legend[f"cell-{match[1]}"]["name"]
        # The headline table writes the same short label without its keys.
        for label in (match[2], re.sub(r"(^|,)[\w.]+=", r"\1", match[2])):
            short.setdefault(label, set()).add(name)
    text = REPORT_CELL.sub(lambda mt: legend[f"cell-{mt[1]}"]["name"], text)
    lines = []
    for line in text.split("\n"):
        cols = line.split(" | ")
        if line.startswith("| ") and len(cols) > 2 and len(short.get(cols[1], ())) == 1:
            cols[1] = next(iter(short[cols[1]]))
            line = " | ".join(cols)
        lines.append(line)
    path.write_text("\n".join(lines))


def migrate(path, names, legend=None):
    text = path.read_text()
    groups = json.loads(text)
    m = legend_mapping(groups, legend, path) if legend else mapping(groups, names)
    if not m:
        return 0
    # Rewrite each group's two fields in place, group by group, as text.
    out, pos = [], 0
    pattern = re.compile(r'"scenario": ("(?:[^"\\]|\\.)*"),\s*"cell": ("(?:[^"\\]|\\.)*"),(\s*)"cell_label": ("(?:[^"\\]|\\.)*")')
    for match in pattern.finditer(text):
        scenario, cell = json.loads(match[1]), json.loads(match[2])
        new = m.get((scenario, cell))
        out.append(text[pos:match.start()])
        if new:
            out.append(f'"scenario": {match[1]},{match[3]}"cell": {json.dumps(new[0])},{match[3]}"cell_label": {json.dumps(new[0])}')
        else:
            out.append(match[0])
        pos = match.end()
    out.append(text[pos:])
    path.write_text("".join(out))
    csv_path = path.with_suffix(".csv")
    if csv_path.exists():
        rows = list(csv.reader(io.StringIO(csv_path.read_text(), newline="")))
        head = rows[0]
        s, c, l = head.index("scenario"), head.index("cell"), head.index("cell_label")
        for r in rows[1:]:
            new = m.get((r[s], r[c]))
            if new:
                r[c] = r[l] = new[0]
        buf = io.StringIO(newline="")
        csv.writer(buf, lineterminator="\n").writerows(rows)
        csv_path.write_text(buf.getvalue())
    return len(m)


def compare(old_path, new_path):
    key = lambda g: (g["scenario"], g["cell"], g["controller"], g["variant"])
    new = {key(g): g for g in json.loads(Path(new_path).read_text())}
    bad, same = [], 0
    for g in json.loads(Path(old_path).read_text()):
        n = new.get(key(g))
        if n is None:
            bad.append(f"{key(g)}: not in {new_path}")
            continue
        for f, v in g.items():
            if f == "step_time_us":
                continue
            if n.get(f) != v or (isinstance(v, float) and v.hex() != n[f].hex()):
                bad.append(f"{key(g)}: {f} {v!r} -> {n.get(f)!r}")
        same += 1
    for b in bad[:20]:
        print(b)
    print(f"{same} groups compared, {len(bad)} differences")
    return not bad


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--harness", default="target/release/harness")
    ap.add_argument("--scenarios", nargs="+", default=["scenarios"])
    ap.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"))
    ap.add_argument("--legend", type=Path)
    ap.add_argument("files", nargs="*")
    a = ap.parse_args()
    if a.compare:
        sys.exit(0 if compare(*a.compare) else 1)
    if a.legend:
        legend = tomllib.loads(a.legend.read_text())
        summary = a.legend.parent / "summary.json"
        print(f"{summary}: {migrate(summary, {}, legend)} cells renamed")
        report = a.legend.parent / "report.md"
        if report.exists():
            migrate_report(report, legend)
        return
    names = cell_names(a.harness, a.scenarios)
    for f in map(Path, a.files):
        print(f"{f}: {migrate(f, names)} cells renamed")


if __name__ == "__main__":
    main()
