//! Markdown tables of a run's statistics (Table 1 layout, with the paper's tables beside them)
//! and of a check's verdicts.

use super::check::Verdict;
use crate::results::summary::GroupStats;

/// One of the paper's reported tables: (label, e mean, σ, max, |ex|, |ey|, |ez| as (mean, σ)), mm.
pub type PaperRow = (&'static str, f64, f64, f64, [(f64, f64); 3]);

/// The paper's Tables 1 and 2.
pub const PAPER: [PaperRow; 2] = [
    (
        "Table 1 (simulation)",
        3.84,
        1.83,
        8.39,
        [(1.67, 1.32), (2.58, 1.73), (1.43, 1.12)],
    ),
    (
        "Table 2 (real robot)",
        3.91,
        2.51,
        8.74,
        [(1.93, 1.41), (2.69, 2.20), (1.48, 1.25)],
    ),
];

/// `text` split at its commas outside quoted strings, arrays and tables (a cell label's
/// assignments, a TOML array's items), untrimmed, without an empty last part.
fn split_top_level(text: &str) -> Vec<&str> {
    let (mut parts, mut start, mut depth, mut quoted) = (Vec::new(), 0, 0i32, false);
    for (i, c) in text.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '[' | '{' if !quoted => depth += 1,
            ']' | '}' if !quoted => depth -= 1,
            ',' if !quoted && depth == 0 => {
                parts.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if start < text.len() {
        parts.push(&text[start..]);
    }
    parts
}

/// The assignments of a cell label `path=value,…`, split at the commas between assignments
/// (not those inside quoted strings or arrays).
fn assignments(label: &str) -> Vec<(&str, &str)> {
    split_top_level(label)
        .into_iter()
        .filter_map(|p| p.split_once('='))
        .collect()
}

/// A value as a short label: a quoted file path becomes its file stem, other strings lose
/// their quotes, an array is shortened item by item and an inline table is `{…}`.
fn short_value(v: &str) -> String {
    if let Some(inner) = v.strip_prefix('[').and_then(|x| x.strip_suffix(']')) {
        return short_list(inner);
    }
    if v.starts_with('{') {
        return "{…}".into();
    }
    let unquoted = v.trim_matches('"');
    if unquoted.contains('/') || unquoted.contains('.') && v.starts_with('"') {
        if let Some(stem) = std::path::Path::new(unquoted).file_stem() {
            return stem.to_string_lossy().into_owned();
        }
    }
    unquoted.to_string()
}

/// A TOML array's items shortened one by one (tables as `{…}`); past 40 characters its first
/// item and the count.
fn short_list(inner: &str) -> String {
    let items: Vec<&str> = split_top_level(inner)
        .into_iter()
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .collect();
    let short: Vec<String> = items.iter().map(|x| short_value(x)).collect();
    let all = format!("[{}]", short.join(", "));
    match short.first() {
        Some(first) if all.chars().count() > 40 => format!("[{first}, … ({} items)]", short.len()),
        _ => all,
    }
}

/// Short labels of a scenario's cells: only the assignments whose values differ between its
/// cells, each as `last-path-part=value` (file paths as their stem); of assignments that vary
/// together (a zip), the first that is not a file path stands for all. Empty for a single cell.
pub fn short_labels(stats: &[GroupStats]) -> std::collections::BTreeMap<(String, String), String> {
    use std::collections::{BTreeMap, BTreeSet};
    let mut by_scenario: BTreeMap<&str, BTreeMap<&str, &str>> = BTreeMap::new();
    for g in stats {
        by_scenario
            .entry(&g.key.scenario)
            .or_default()
            .insert(&g.key.cell, &g.key.cell_label);
    }
    let mut out = BTreeMap::new();
    for (scenario, cells) in by_scenario {
        let parsed: Vec<(&str, Vec<(&str, &str)>)> = cells
            .iter()
            .map(|(c, l)| (*c, assignments(crate::results::record::label_axes(l))))
            .collect();
        let paths: BTreeSet<&str> = parsed
            .iter()
            .flat_map(|(_, a)| a.iter().map(|(k, _)| *k))
            .collect();
        let column = |path: &str| -> Vec<Option<&str>> {
            parsed
                .iter()
                .map(|(_, a)| a.iter().find(|(k, _)| *k == path).map(|(_, v)| *v))
                .collect()
        };
        let varying: Vec<&str> = paths
            .into_iter()
            .filter(|p| column(p).windows(2).any(|w| w[0] != w[1]))
            .collect();
        // Of paths whose values partition the cells alike, keep one (a non-path value first).
        let mut kept: Vec<&str> = Vec::new();
        let mut ordered = varying.clone();
        ordered.sort_by_key(|p| column(p).iter().any(|v| v.is_some_and(|v| v.contains('/'))));
        for p in ordered {
            let col = column(p);
            let same_partition = |q: &&str| {
                let other = column(q);
                (0..col.len())
                    .all(|i| (0..col.len()).all(|j| (col[i] == col[j]) == (other[i] == other[j])))
            };
            if !kept.iter().any(same_partition) {
                kept.push(p);
            }
        }
        kept.sort_by_key(|p| varying.iter().position(|q| q == p));
        for (cell, a) in &parsed {
            let label: Vec<String> = kept
                .iter()
                .filter_map(|p| a.iter().find(|(k, _)| k == p))
                .map(|(k, v)| format!("{}={}", k.rsplit('.').next().unwrap_or(k), short_value(v)))
                .collect();
            out.insert((scenario.to_string(), cell.to_string()), label.join(","));
        }
    }
    out
}

/// `cell-i (short label)` (a named cell: its name, with its grid/zip values where it has
/// any), or the cell id alone for a scenario with one cell.
fn cell_name(
    labels: &std::collections::BTreeMap<(String, String), String>,
    g: &GroupStats,
) -> String {
    match labels.get(&(g.key.scenario.clone(), g.key.cell.clone())) {
        Some(l) if !l.is_empty() => format!("{} ({l})", g.key.cell),
        _ => g.key.cell.clone(),
    }
}

/// The paper's row for a group, when the paper reports one for it: the two-agent system with
/// the obstacle, on the Table 1 or Table 2 protocol (scenarios `table1`, `table2`).
pub fn paper_row(g: &GroupStats) -> Option<PaperRow> {
    let k = &g.key;
    if !k.controller.starts_with("two_agent:") || !k.variant.has_obstacles() {
        return None;
    }
    match k.scenario.as_str() {
        "table1" => Some(PAPER[0]),
        "table2" => Some(PAPER[1]),
        _ => None,
    }
}

/// Per scenario (or `pooled:<pool>`), the controller its headline shows (`report.headline`;
/// [`crate::results::record::headlines_of`]).
pub type Headlines = std::collections::BTreeMap<String, String>;

/// The group a scenario cell's headline shows, with the obstacle: the controller the scenario
/// names, else the two-agent system, else the shielded one, else the first single learned
/// agent.
fn headline_group<'a>(groups: &[&'a GroupStats], named: Option<&str>) -> Option<&'a GroupStats> {
    let with: Vec<&GroupStats> = groups
        .iter()
        .filter(|g| g.key.variant.has_obstacles())
        .copied()
        .collect();
    let names: Vec<&str> = with.iter().map(|g| g.key.controller.as_str()).collect();
    let c = crate::results::record::choose_headline(&names, named)?;
    with.into_iter().find(|g| g.key.controller == c)
}

/// The compact table a run's report starts with: per scenario and cell, the learned system
/// with the obstacle (mean e ± σ, max e, collisions of episodes, success = e < 10 mm without
/// contact), and below a
/// scenario of the paper's protocol the paper's row. Under 100 characters a row for the
/// paper's scenarios. `named`: the controller a scenario's `report.headline` names.
pub fn headline(stats: &[GroupStats], named: &Headlines) -> String {
    let labels = short_labels(stats);
    let mut cells: Vec<(&str, &str)> = stats
        .iter()
        .map(|g| (g.key.scenario.as_str(), g.key.cell.as_str()))
        .collect();
    cells.dedup();
    let mut rows = String::new();
    let mut papers: Vec<PaperRow> = Vec::new();
    let flush = |papers: &mut Vec<PaperRow>, rows: &mut String| {
        for (label, m, sd, mx, _) in papers.drain(..) {
            rows.push_str(&format!(
                "| paper {label} | | two agents | {m:.2} ± {sd:.2} | {mx:.2} | 0/50 | |\n"
            ));
        }
    };
    for (i, (scenario, cell)) in cells.iter().enumerate() {
        let groups: Vec<&GroupStats> = stats
            .iter()
            .filter(|g| g.key.scenario == *scenario && g.key.cell == *cell)
            .collect();
        if let Some(g) = headline_group(&groups, named.get(*scenario).map(String::as_str)) {
            // One assignment: its value names the cell.
            let label = match labels.get(&(scenario.to_string(), cell.to_string())) {
                Some(l) if !l.is_empty() && !l.contains(',') => {
                    l.split_once('=').map_or(l.clone(), |(_, v)| v.to_string())
                }
                Some(l) if !l.is_empty() => l.clone(),
                _ => cell.to_string(),
            };
            rows.push_str(&format!(
                "| {scenario} | {label} | {} | {:.2} ± {:.2} | {:.2} | {}/{} | {} |\n",
                g.key.controller,
                g.e_mean_mm,
                g.e_std_mm,
                g.e_max_mm,
                g.collisions,
                g.episodes,
                g.success_rate
                    .map_or("–".into(), |r| format!("{:.0} %", r * 100.0)),
            ));
            if let Some(p) = paper_row(g) {
                if !papers.iter().any(|q| q.0 == p.0) {
                    papers.push(p);
                }
            }
        }
        if cells.get(i + 1).is_none_or(|n| n.0 != *scenario) {
            flush(&mut papers, &mut rows);
        }
    }
    if rows.is_empty() {
        return String::new();
    }
    format!(
        "| scenario | cell | system | e mean ± σ | max e | collisions | success |\n\
         |---|---|---|---|---|---|---|\n{rows}"
    )
}

/// The legend of the system names the tables use (`[systems]`), as a paragraph; empty where
/// the records name none.
pub fn systems_legend(
    systems: &std::collections::BTreeMap<String, std::collections::BTreeSet<String>>,
) -> String {
    if systems.is_empty() {
        return String::new();
    }
    let entries: Vec<String> = systems
        .iter()
        .map(|(name, specs)| {
            let specs: Vec<String> = specs.iter().map(|s| format!("`{s}`")).collect();
            format!("`{name}` = {}", specs.join(" or "))
        })
        .collect();
    format!(
        "Systems (the names the tables give controllers; `shielded:<name>` is the same inside \
         the shield): {}.\n\n",
        entries.join(" · ")
    )
}

/// A run's Markdown report preceded by the legend of the systems its records name.
pub fn with_legend(records: &[crate::results::record::JobRecord], markdown: String) -> String {
    systems_legend(&crate::results::record::systems_of(records)) + &markdown
}

/// What a sweep prints on the terminal: with `wide` the whole report, else the headline table
/// and where the rest is (the whole report when there is no headline).
pub fn terminal(
    stats: &[GroupStats],
    named: &Headlines,
    report: &str,
    wide: bool,
    report_md: &std::path::Path,
) -> String {
    let head = headline(stats, named);
    if wide || head.is_empty() {
        return report.to_string();
    }
    format!(
        "{head}\nEvery controller and variant, seeds and leaderboards: {} (or --wide).\n",
        report_md.display()
    )
}

/// Markdown report: the headline table, then every group in the Table 1 layout (with the
/// difference to the paper's table where the paper has the row), seeds and leaderboards.
pub fn markdown(stats: &[GroupStats], named: &Headlines) -> String {
    let mut s = String::new();
    let head = headline(stats, named);
    if !head.is_empty() {
        s.push_str("The learned system with the obstacle, per scenario and cell (e = final TCP error, mean ± σ and max, mm; collisions = episodes with contact of all episodes; success = e < 10 mm and no contact), with the paper's table below a scenario of its protocol:\n\n");
        s.push_str(&head);
        s.push_str("\nEvery controller and variant:\n\n");
    }
    s.push_str("Statistics over the final step of each episode, pooled across seeds: e = ‖p_T − g‖; mean ± sample σ; max; |ex|, |ey|, |ez| mean ± σ; 95 % CI of mean e by percentile bootstrap (2,000 resamples); success = e < 10 mm and no contact; reached = e < 10 mm, contact or not; collisions = episodes with any link–obstacle contact; min clearance = smallest link–obstacle distance in obstacle episodes; d_tr = mean distance of the TCP from the start–goal line; path = TCP path length; to goal = first step within 10 mm of the goal (mean over episodes that got there); A#1 = share of steps taken by Agent#1. Lengths in mm. Δ = ours − the paper's table of the same protocol (Table 1: 3.84 ± 1.83, max 8.39; Table 2: 3.91 ± 2.51, max 8.74), on the two-agent rows with the obstacle of `table1` and `table2` only.\n\n");
    s.push_str("| scenario | cell | controller | variant | n (seeds) | e mean ± σ | 95 % CI | max e | \\|ex\\| | \\|ey\\| | \\|ez\\| | success | reached | collisions | min clearance | d_tr | path | to goal | A#1 | Δ mean e | Δ max e |\n");
    s.push_str(
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let labels = short_labels(stats);
    for g in stats {
        s.push_str(&group_row(&labels, g));
    }
    for (label, m, sd, mx, ax) in PAPER {
        s.push_str(&format!(
            "| paper {label} | | two agents | with obstacle | 50 | {m:.2} ± {sd:.2} | | {mx:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | | 0 | | | | | | | |\n",
            ax[0].0, ax[0].1, ax[1].0, ax[1].1, ax[2].0, ax[2].1
        ));
    }
    s.push_str(&never_appeared(stats));
    s.push_str(&across_seeds_table(stats));
    s.push_str(&leaderboard(stats));
    s
}

/// The row of group `g` in the table of every controller and variant.
fn group_row(
    labels: &std::collections::BTreeMap<(String, String), String>,
    g: &GroupStats,
) -> String {
    let k = &g.key;
    let delta = paper_row(g).map_or(("–".to_string(), "–".to_string()), |p| {
        (
            format!("{:+.2}", g.e_mean_mm - p.1),
            format!("{:+.2}", g.e_max_mm - p.3),
        )
    });
    format!(
        "| {} | {} | {} | {} | {} ({}) | {:.2} ± {:.2} | {:.2}–{:.2} | {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {} | {:.0} % | {} | {} | {:.1} | {:.0} | {} | {:.0} % | {} | {} |\n",
        k.scenario,
        cell_name(labels, g),
        k.controller,
        k.variant,
        g.episodes,
        g.seeds,
        g.e_mean_mm,
        g.e_std_mm,
        g.e_ci95_lo_mm,
        g.e_ci95_hi_mm,
        g.e_max_mm,
        g.ex_mean_mm,
        g.ex_std_mm,
        g.ey_mean_mm,
        g.ey_std_mm,
        g.ez_mean_mm,
        g.ez_std_mm,
        g.success_rate.map_or("–".into(), |r| format!("{:.0} %", r * 100.0)),
        g.reached_rate * 100.0,
        g.collisions,
        g.min_clearance_mm.map_or("–".to_string(), |c| format!("{c:.1}")),
        g.mean_d_tr_mm,
        g.path_length_mm,
        g.steps_to_goal.map_or("–".to_string(), |v| format!("{v:.1}")),
        g.agent1_share * 100.0,
        delta.0,
        delta.1,
    )
}

/// The groups in which an obstacle never appeared (held back by the appearance gate), as a
/// note; empty when there are none.
fn never_appeared(stats: &[GroupStats]) -> String {
    let mut s = String::new();
    let hidden: Vec<String> = stats
        .iter()
        .filter(|g| g.never_appeared.is_some_and(|n| n > 0))
        .map(|g| {
            format!(
                "{} {} {} {}: {} of {}",
                g.key.scenario,
                g.key.cell,
                g.key.controller,
                g.key.variant,
                g.never_appeared.unwrap_or(0),
                g.episodes
            )
        })
        .collect();
    if !hidden.is_empty() {
        s.push_str(&format!(
            "\nObstacle never appeared (held back by the run-time appearance gate, `env.episode.appear_clearance_m`; nothing was avoided in these episodes): {}.\n",
            hidden.join("; ")
        ));
    }
    s
}

/// The statistics across seeds of the groups with more than one seed; empty when there are
/// none.
fn across_seeds_table(stats: &[GroupStats]) -> String {
    let mut s = String::new();
    let multi: Vec<_> = stats
        .iter()
        .filter(|g| g.seeds_e_mean_mm.is_some())
        .collect();
    if !multi.is_empty() {
        s.push_str("\nAcross seeds: each seed's statistic over its own episodes, then mean ± 95 % Student-t half-width over the seeds (mm; collisions in episodes per seed; success = e < 10 mm and no contact, in %).\n\n| scenario | cell | controller | variant | seeds | mean e | max e | collisions | d_tr | success |\n|---|---|---|---|---|---|---|---|---|---|\n");
        let v = |x: Option<f64>| x.unwrap_or(f64::NAN);
        for g in multi {
            let k = &g.key;
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.1} ± {:.1} | {:.1} ± {:.1} | {:.1} ± {:.1} |\n",
                k.scenario, k.cell, k.controller, k.variant, g.seeds,
                v(g.seeds_e_mean_mm), v(g.seeds_e_mean_hw_mm), v(g.seeds_e_max_mm), v(g.seeds_e_max_hw_mm),
                v(g.seeds_collisions), v(g.seeds_collisions_hw), v(g.seeds_mean_d_tr_mm), v(g.seeds_mean_d_tr_hw_mm),
                100.0 * v(g.seeds_success_rate), 100.0 * v(g.seeds_success_hw),
            ));
        }
        s.push('\n');
    }
    s
}

/// The leaderboard of every (scenario, cell) whose run has the straight line with the
/// obstacle: the suite's difficulty (how often the straight line touches) above a table of every
/// controller's episodes with the obstacle, best benchmark success first. Empty otherwise.
pub fn leaderboard(stats: &[GroupStats]) -> String {
    let mut s = String::new();
    let labels = short_labels(stats);
    let mut cells: Vec<(&str, &str, &str)> = stats
        .iter()
        .map(|g| {
            let label = labels
                .get(&(g.key.scenario.clone(), g.key.cell.clone()))
                .map_or("", |l| l.as_str());
            (g.key.scenario.as_str(), g.key.cell.as_str(), label)
        })
        .collect();
    cells.dedup();
    let pct = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{:.1} %", v * 100.0));
    let mm = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.2}"));
    for (scenario, cell, label) in cells {
        let with: Vec<&GroupStats> = stats
            .iter()
            .filter(|g| {
                g.key.scenario == scenario && g.key.cell == cell && g.key.variant.has_obstacles()
            })
            .collect();
        let Some(line) = with.iter().find(|g| g.key.controller == "straight_line") else {
            continue;
        };
        if s.is_empty() {
            s.push_str("\n## Leaderboards\n\nPer scenario and cell, the episodes with the obstacle. Difficulty = how often the scripted straight line touches the obstacle. Success = e < 10 mm and no contact; collisions with their Wilson 95 % interval; stuck = e > 50 mm; e over all episodes and over the collision-free ones (mm); path = mean TCP path length (mm); to goal = mean first step within 10 mm; step = mean wall time per control step (µs, this machine).\n");
        }
        s.push_str(&format!(
            "\n### {scenario} · {cell}{}\n\nDifficulty: the straight line touches in {} of {} episodes ({:.1} %).\n\n| controller | success | collisions (95 % CI) | stuck | e mean ± σ | max e | e mean, no contact | path | to goal | step |\n|---|---|---|---|---|---|---|---|---|---|\n",
            if label.is_empty() { String::new() } else { format!(" ({label})") },
            line.collisions,
            line.episodes,
            line.collision_rate * 100.0
        ));
        let mut rows = with.clone();
        rows.sort_by(|a, b| {
            b.success_rate
                .unwrap_or(0.0)
                .total_cmp(&a.success_rate.unwrap_or(0.0))
                .then(a.collisions.cmp(&b.collisions))
                .then(a.key.controller.cmp(&b.key.controller))
        });
        for g in rows {
            s.push_str(&format!(
                "| {} | {} | {} / {} ({:.1}–{:.1} %) | {} | {:.2} ± {:.2} | {:.2} | {} | {:.0} | {} | {} |\n",
                g.key.controller,
                pct(g.success_rate),
                g.collisions,
                g.episodes,
                g.collision_ci95_lo * 100.0,
                g.collision_ci95_hi * 100.0,
                pct(g.stuck_rate),
                g.e_mean_mm,
                g.e_std_mm,
                g.e_max_mm,
                mm(g.e_mean_clear_mm),
                g.path_length_mm,
                g.steps_to_goal.map_or("–".to_string(), |v| format!("{v:.1}")),
                g.step_time_us.map_or("–".to_string(), |v| format!("{v:.0}")),
            ));
        }
    }
    s
}

/// Formats verdicts as a Markdown table.
pub fn verdict_table(v: &[Verdict]) -> String {
    let mut s = String::from("| scenario | cell | controller | variant | metric | baseline | now | tolerance | verdict |\n|---|---|---|---|---|---|---|---|---|\n");
    for x in v {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.4} | {:.4} | {:.4} | {} |\n",
            x.key.scenario,
            x.key.cell,
            x.key.controller,
            x.key.variant,
            x.metric,
            x.baseline,
            x.now,
            x.allowed,
            if x.ok { "ok" } else { "REGRESSION" }
        ));
    }
    s
}
