#!/usr/bin/env python3
"""Shortens the cell labels over 80 characters in summaries written before cells had names
(summary.json, summary*.csv): an unnamed cell's label was its overrides in full,
`agents.avoid.checkpoint="../../agents/pretrained/avoid-head.safetensors",…`, up to 312
characters. Names change, nothing else: every other byte of the file stays as it was.

The short label keeps the overrides whose values differ between the file's cells (all of them
in a file of one cell), each as `last-path-part=value` with file paths as their stem, arrays as
their length and inline tables as `{…}`, joined by `, `; past 80 characters it is cut with `…`.
Where two cells of a scenario would share a label, the cell id goes first. Run it again: labels of 80
characters or fewer are left alone. Standard library only.

    python3 scripts/migrate-labels.py reports/suite-agents/*/summary*.csv [more ...]
"""
import csv
import io
import json
import sys
from pathlib import Path

LIMIT = 80


def split_top(text):
    """`text` split at the commas outside brackets, braces and quotes."""
    parts, depth, quoted, cur = [], 0, False, ""
    for ch in text:
        if ch == '"':
            quoted = not quoted
        elif not quoted and ch in "[{":
            depth += 1
        elif not quoted and ch in "]}":
            depth -= 1
        if ch == "," and depth == 0 and not quoted:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return [p for p in parts if p]


def short_value(v):
    if v.startswith("["):
        return f"[{len(split_top(v[1:-1]))} items]"
    if v.startswith("{"):
        return "{…}"
    s = v.strip('"')
    if "/" in s or (v.startswith('"') and "." in s):
        return Path(s).stem
    return s


def assignments(label):
    out = []
    for part in split_top(label):
        path, _, value = part.partition("=")
        out.append((path, value))
    return out


def short_labels(cells):
    """{(scenario, cell id): label} -> the same keys: new label, for the labels over the
    limit (the cells of one file are compared across its scenarios)."""
    parsed = {c: assignments(l) for c, l in cells.items()}
    paths = {p for a in parsed.values() for p, _ in a}
    varying = {
        p for p in paths if len({dict(a).get(p) for a in parsed.values()}) > 1
    } or paths
    new = {}
    for c, label in cells.items():
        if len(label) <= LIMIT:
            continue
        kept = [(p, v) for p, v in parsed[c] if p in varying]
        s = ", ".join(f"{p.split('.')[-1]}={short_value(v)}" for p, v in kept)
        new[c] = s if len(s) <= LIMIT else s[: LIMIT - 1] + "…"
    taken = [(c[0], new.get(c, l)) for c, l in cells.items()]
    for c in list(new):
        if taken.count((c[0], new[c])) > 1:
            s = f"{c[1]}: {new[c]}"
            new[c] = s if len(s) <= LIMIT else s[: LIMIT - 1] + "…"
    return new


def migrate_csv(path, text):
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or "cell_label" not in rows[0] or "cell" not in rows[0]:
        return None
    ci, li = rows[0].index("cell"), rows[0].index("cell_label")
    si = rows[0].index("scenario") if "scenario" in rows[0] else None
    key = lambda r: (r[si] if si is not None else "", r[ci])
    cells = {}
    for r in rows[1:]:
        cells.setdefault(key(r), r[li])
    new = short_labels(cells)
    if not new:
        return None
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    for k, r in enumerate(rows):
        if k > 0 and key(r) in new:
            r[li] = new[key(r)]
        w.writerow(r)
    return out.getvalue()


def migrate_json(path, text):
    data = json.loads(text)
    groups = data if isinstance(data, list) else data.get("groups", [])
    cells = {}
    for g in groups:
        if isinstance(g, dict) and "cell_label" in g:
            cells.setdefault((g.get("scenario", ""), g["cell"]), g["cell_label"])
    new = short_labels(cells)
    for c, label in new.items():
        old = json.dumps(cells[c], ensure_ascii=False)
        text = text.replace(f'"cell_label": {old}', f'"cell_label": {json.dumps(label, ensure_ascii=False)}')
    return text if new else None


def main(paths):
    changed = 0
    for p in map(Path, paths):
        text = p.read_text(encoding="utf-8")
        out = migrate_json(p, text) if p.suffix == ".json" else migrate_csv(p, text)
        if out is not None and out != text:
            tmp = p.with_suffix(p.suffix + ".tmp")
            tmp.write_text(out, encoding="utf-8")
            tmp.replace(p)
            changed += 1
    print(f"migrate-labels: {changed} of {len(paths)} files changed")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
