#!/usr/bin/env python3
"""Rewrites a summary.json of the first layout (nested `key`, `n`, `e_ci95_mm`, `axis_mm`,
`success`, `across_seeds`) into the flat layout of docs/results.md and writes summary.csv beside
it. Values are carried over unchanged, except the across-seed half-widths, which the first
layout computed with an approximate Student-t quantile (a step table): they are rescaled to the
exact quantile. Fields added later are filled where the summary allows (the Wilson interval of
the collision rate) and left null where they need the episodes (clean success, stuck rate,
collision-free error, never-appeared count). Also brings a flat summary up to the current
fields.

A flat summary written before `success` meant "e < 10 mm and no contact" (it has
`success_rate` and no `reached_rate`) has its names changed, nothing else: `success_rate`
(e < 10 mm alone) becomes `reached_rate`, `clean_success_rate` becomes `success_rate`,
`seeds_clean_success_rate` / `seeds_clean_success_hw` become `seeds_success_rate` /
`seeds_success_hw`. The keys of summary.json and the header of summary.csv are renamed as text,
so every value keeps its bytes. Standard library only.

    python3 scripts/migrate-summary.py reports/agents/summary.json [more.json ...]
"""
import csv
import json
import math
import sys
from pathlib import Path

FLAT = [
    "scenario", "cell", "cell_label", "controller", "variant", "episodes", "seeds",
    "e_mean_mm", "e_std_mm", "e_ci95_lo_mm", "e_ci95_hi_mm", "e_max_mm",
    "ex_mean_mm", "ex_std_mm", "ey_mean_mm", "ey_std_mm", "ez_mean_mm", "ez_std_mm",
    "reached_rate", "collisions", "collision_rate", "collision_ci95_lo", "collision_ci95_hi",
    "success_rate", "stuck_rate", "e_mean_clear_mm", "e_max_clear_mm",
    "min_clearance_mm", "mean_d_tr_mm",
    "path_length_mm", "steps_to_goal", "never_appeared", "agent1_share", "step_time_us",
    "seeds_e_mean_mm", "seeds_e_mean_hw_mm", "seeds_e_max_mm", "seeds_e_max_hw_mm",
    "seeds_collisions", "seeds_collisions_hw", "seeds_mean_d_tr_mm", "seeds_mean_d_tr_hw_mm",
    "seeds_success_rate", "seeds_success_hw", "pooled_scenarios",
]

# Old name -> new name, in the order they must be applied (`"success_rate"` first: the quotes
# keep it from matching inside `"clean_success_rate"`).
RENAMES = [
    ("success_rate", "reached_rate"),
    ("clean_success_rate", "success_rate"),
    ("seeds_clean_success_rate", "seeds_success_rate"),
    ("seeds_clean_success_hw", "seeds_success_hw"),
]


def rename_success(json_path):
    """Renames the success fields of a flat summary and its CSV as text; False if not needed."""
    text = json_path.read_text()
    if '"reached_rate"' in text or '"success_rate"' not in text:
        return False
    for old, new in RENAMES:
        text = text.replace(f'"{old}":', f'"{new}":')
    json_path.write_text(text)
    csv_path = json_path.with_suffix(".csv")
    if csv_path.exists():
        head, sep, body = csv_path.read_text().partition("\n")
        # One pass over the header: each old column name maps to its new one once.
        names = dict(RENAMES)
        out = [names.get(c, c) for c in head.split(",")]
        csv_path.write_text(",".join(out) + sep + body)
    return True


def old_t975(df):
    table = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228]
    if 1 <= df <= 10:
        return table[df - 1]
    return 2.1 if df <= 20 else 2.03 if df <= 60 else 1.96


def t_cdf(x, df):
    """P(T <= x) for x >= 0 by Simpson's rule on the density (plenty for 6 digits)."""
    c = math.gamma((df + 1) / 2) / (math.sqrt(df * math.pi) * math.gamma(df / 2))
    pdf = lambda t: c * (1 + t * t / df) ** (-(df + 1) / 2)
    n = 20000
    h = x / n
    s = pdf(0) + pdf(x) + sum((4 if i % 2 else 2) * pdf(i * h) for i in range(1, n))
    return 0.5 + s * h / 3


def t975(df):
    lo, hi = 0.0, 100.0
    for _ in range(80):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if t_cdf(mid, df) < 0.975 else (lo, mid)
    return (lo + hi) / 2


def wilson95(k, n):
    """Wilson score 95 % interval of k / n (as harness/src/report/stats.rs computes it)."""
    z, p = 1.959963984540054, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo = 0.0 if k == 0 else max(centre - half, 0.0)
    hi = 1.0 if k == n else min(centre + half, 1.0)
    return lo, hi


def migrate(g):
    if "episodes" in g:
        # Flat, before the later counts existed: those that need the episodes stay null.
        g.setdefault("never_appeared", None)
        if "reached_rate" not in g:
            g["reached_rate"] = g.pop("success_rate")
            g["success_rate"] = g.pop("clean_success_rate", None)
            for old, new in RENAMES[2:]:
                if old in g:
                    g[new] = g.pop(old)
        for name in ["success_rate", "stuck_rate", "e_mean_clear_mm", "e_max_clear_mm", "step_time_us",
                     "seeds_success_rate", "seeds_success_hw", "pooled_scenarios"]:
            g.setdefault(name, None)
        if "collision_ci95_lo" not in g:
            g["collision_ci95_lo"], g["collision_ci95_hi"] = wilson95(g["collisions"], g["episodes"])
        return {name: g[name] for name in FLAT}
    k = g["key"]
    out = {name: k[name] for name in ["scenario", "cell", "cell_label", "controller", "variant"]}
    out.update(
        episodes=g["n"], seeds=g["seeds"],
        e_mean_mm=g["e_mean_mm"], e_std_mm=g["e_std_mm"],
        e_ci95_lo_mm=g["e_ci95_mm"][0], e_ci95_hi_mm=g["e_ci95_mm"][1],
        e_max_mm=g["e_max_mm"],
    )
    for axis, (m, s) in zip("xyz", g["axis_mm"]):
        out[f"e{axis}_mean_mm"] = m
        out[f"e{axis}_std_mm"] = s
    out.update(
        reached_rate=g["success"], collisions=g["collisions"],
        collision_rate=g["collision_rate"], min_clearance_mm=g["min_clearance_mm"],
        success_rate=None, stuck_rate=None, e_mean_clear_mm=None, e_max_clear_mm=None,
        step_time_us=None,
        mean_d_tr_mm=g.get("mean_d_tr_mm", 0.0), path_length_mm=g.get("path_length_mm", 0.0),
        steps_to_goal=g.get("steps_to_goal"), never_appeared=None,
        agent1_share=g.get("agent1_share", 0.0),
    )
    out["collision_ci95_lo"], out["collision_ci95_hi"] = wilson95(g["collisions"], g["n"])
    a = g.get("across_seeds")
    scale = t975(a["seeds"] - 1) / old_t975(a["seeds"] - 1) if a else None
    for new, old in [("e_mean_mm", "e_mean_mm"), ("e_max_mm", "e_max_mm"),
                     ("collisions", "collisions"), ("mean_d_tr_mm", "mean_d_tr_mm")]:
        unit = "_mm" if new.endswith("_mm") else ""
        stem = new[: -len(unit)] if unit else new
        out[f"seeds_{new}"] = a[old][0] if a else None
        out[f"seeds_{stem}_hw{unit}"] = a[old][1] * scale if a else None
    return {name: out[name] for name in FLAT}


def main(paths):
    for p in map(Path, paths):
        if rename_success(p):
            print(f"{p}: success fields renamed")
            continue
        first = (json.loads(p.read_text()) or [{}])[0]
        if "reached_rate" in first:
            print(f"{p}: already in the current layout, left as it is")
            continue
        groups = [migrate(g) for g in json.loads(p.read_text())]
        p.write_text(json.dumps(groups, indent=2, ensure_ascii=False) + "\n")
        with open(p.with_name("summary.csv"), "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(FLAT)
            for g in groups:
                w.writerow("" if g[c] is None else str(g[c]).lower() if isinstance(g[c], bool) else g[c] for c in FLAT)
        print(f"{p}: {len(groups)} groups")


if __name__ == "__main__":
    main(sys.argv[1:])
