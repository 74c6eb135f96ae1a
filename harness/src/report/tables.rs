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

/// Markdown report, Table 1 layout, with the paper's Table 1 beside every row.
pub fn markdown(stats: &[GroupStats]) -> String {
    let p = PAPER[0];
    let mut s = String::new();
    s.push_str("Statistics over the final step of each episode, pooled across seeds: e = ‖p_T − g‖; mean ± sample σ; max; |ex|, |ey|, |ez| mean ± σ; 95 % CI of mean e by percentile bootstrap (2,000 resamples); success = e < 10 mm; collisions = episodes with any link–obstacle contact; min clearance = smallest link–obstacle distance in obstacle episodes; d_tr = mean distance of the TCP from the start–goal line; path = TCP path length; to goal = first step within 10 mm of the goal (mean over episodes that got there); A#1 = share of steps taken by Agent#1. Lengths in mm. Δ = ours − paper Table 1 (3.84 ± 1.83, max 8.39).\n\n");
    s.push_str("| scenario | cell | controller | variant | n (seeds) | e mean ± σ | 95 % CI | max e | \\|ex\\| | \\|ey\\| | \\|ez\\| | success | collisions | min clearance | d_tr | path | to goal | A#1 | Δ mean e | Δ max e |\n");
    s.push_str(
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for g in stats {
        let k = &g.key;
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} ({}) | {:.2} ± {:.2} | {:.2}–{:.2} | {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.0} % | {} | {} | {:.1} | {:.0} | {} | {:.0} % | {:+.2} | {:+.2} |\n",
            k.scenario,
            if k.cell_label.is_empty() { k.cell.clone() } else { format!("{} ({})", k.cell, k.cell_label) },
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
            g.success_rate * 100.0,
            g.collisions,
            g.min_clearance_mm.map_or("–".to_string(), |c| format!("{c:.1}")),
            g.mean_d_tr_mm,
            g.path_length_mm,
            g.steps_to_goal.map_or("–".to_string(), |v| format!("{v:.1}")),
            g.agent1_share * 100.0,
            g.e_mean_mm - p.1,
            g.e_max_mm - p.3,
        ));
    }
    for (label, m, sd, mx, ax) in PAPER {
        s.push_str(&format!(
            "| paper {label} | | two agents | with obstacle | 50 | {m:.2} ± {sd:.2} | | {mx:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | | 0 | | | | | | | |\n",
            ax[0].0, ax[0].1, ax[1].0, ax[1].1, ax[2].0, ax[2].1
        ));
    }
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
    let multi: Vec<_> = stats
        .iter()
        .filter(|g| g.seeds_e_mean_mm.is_some())
        .collect();
    if !multi.is_empty() {
        s.push_str("\nAcross seeds: each seed's statistic over its own episodes, then mean ± 95 % Student-t half-width over the seeds (mm; collisions in episodes per seed).\n\n| scenario | cell | controller | variant | seeds | mean e | max e | collisions | d_tr |\n|---|---|---|---|---|---|---|---|---|\n");
        let v = |x: Option<f64>| x.unwrap_or(f64::NAN);
        for g in multi {
            let k = &g.key;
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.1} ± {:.1} | {:.1} ± {:.1} |\n",
                k.scenario, k.cell, k.controller, k.variant, g.seeds,
                v(g.seeds_e_mean_mm), v(g.seeds_e_mean_hw_mm), v(g.seeds_e_max_mm), v(g.seeds_e_max_hw_mm),
                v(g.seeds_collisions), v(g.seeds_collisions_hw), v(g.seeds_mean_d_tr_mm), v(g.seeds_mean_d_tr_hw_mm),
            ));
        }
        s.push('\n');
    }
    s.push_str(&leaderboard(stats));
    s
}

/// The leaderboard of every (scenario, cell) whose run has the straight line with the
/// obstacle: the suite's difficulty (how often the straight line touches) above a table of every
/// controller's episodes with the obstacle, best benchmark success first. Empty otherwise.
pub fn leaderboard(stats: &[GroupStats]) -> String {
    let mut s = String::new();
    let mut cells: Vec<(&str, &str, &str)> = stats
        .iter()
        .map(|g| {
            (
                g.key.scenario.as_str(),
                g.key.cell.as_str(),
                g.key.cell_label.as_str(),
            )
        })
        .collect();
    cells.dedup();
    let pct = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{:.1} %", v * 100.0));
    let mm = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.2}"));
    for (scenario, cell, label) in cells {
        let with: Vec<&GroupStats> = stats
            .iter()
            .filter(|g| {
                g.key.scenario == scenario
                    && g.key.cell == cell
                    && g.key.variant != "without_obstacle"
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
            b.clean_success_rate
                .unwrap_or(0.0)
                .total_cmp(&a.clean_success_rate.unwrap_or(0.0))
                .then(a.collisions.cmp(&b.collisions))
                .then(a.key.controller.cmp(&b.key.controller))
        });
        for g in rows {
            s.push_str(&format!(
                "| {} | {} | {} / {} ({:.1}–{:.1} %) | {} | {:.2} ± {:.2} | {:.2} | {} | {:.0} | {} | {} |\n",
                g.key.controller,
                pct(g.clean_success_rate),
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
