//! Reports: read the `episodes.parquet` files of a run directory with polars (never the
//! simulator), aggregate
//! per (scenario, cell, controller, variant) across episodes and seeds, and write Table 1/2-style
//! Markdown and CSV with the paper's numbers alongside; `check` compares against a baseline.
//!
//! Statistics (all over the episodes of a group, pooled across seeds):
//! - `e` = ‖p_T − g‖ at the last step, in mm; mean, sample standard deviation σ (n − 1), max;
//! - `|ex|, |ey|, |ez|` = absolute per-axis final offsets, mean ± σ, mm;
//! - 95 % CI of mean e: percentile bootstrap, 2,000 resamples, fixed seed (byte-stable);
//! - success = share of episodes with e < 10 mm; collisions = episodes with any link contact;
//! - min clearance = smallest link–obstacle distance over the episodes with an obstacle, mm.
//!
//! [`write_page`] adds the figures ([`figures`]) and the self-contained `index.html` ([`html`]).

pub mod figures;
pub mod html;
pub mod read;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::runner::results::write_atomic;
use crate::scenario::{Direction, RegressRule};

/// Errors of reading results.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A results file is unreadable or malformed.
    #[error("{file}:{line}: {what}")]
    Bad {
        /// File.
        file: PathBuf,
        /// Line.
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// Nothing to report.
    #[error("{0}: no episodes.csv below this directory")]
    Empty(PathBuf),
    /// File system.
    #[error("{0}")]
    Io(String),
}

/// The columns a report needs from one episode row.
#[derive(Debug, Clone)]
struct Ep {
    seed: u64,
    d_tr: f64,
    path: f64,
    to_goal: i64,
    agent_steps: [u32; 2],
    obstacle: bool,
    e: f64,
    ax: [f64; 3],
    success: bool,
    collision: bool,
    clearance: f64,
}

/// Group key.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct GroupKey {
    /// Scenario.
    pub scenario: String,
    /// Cell id.
    pub cell: String,
    /// Cell assignments.
    pub cell_label: String,
    /// Controller.
    pub controller: String,
    /// Variant.
    pub variant: String,
}

/// Aggregated statistics of one group (mm where named so).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupStats {
    /// Key.
    pub key: GroupKey,
    /// Episodes.
    pub n: usize,
    /// Distinct seeds.
    pub seeds: usize,
    /// Mean e (mm).
    pub e_mean_mm: f64,
    /// σ of e (mm).
    pub e_std_mm: f64,
    /// Max e (mm).
    pub e_max_mm: f64,
    /// 95 % bootstrap interval of mean e (mm).
    pub e_ci95_mm: (f64, f64),
    /// Mean and σ of |ex|, |ey|, |ez| (mm).
    pub axis_mm: [(f64, f64); 3],
    /// Share of episodes with e < 10 mm.
    pub success: f64,
    /// Episodes with contact.
    pub collisions: usize,
    /// Share of episodes with contact.
    pub collision_rate: f64,
    /// Smallest link clearance over obstacle episodes (mm); `None` when none had an obstacle.
    pub min_clearance_mm: Option<f64>,
    /// Mean over episodes of the mean TCP distance from the start–goal line (mm).
    #[serde(default)]
    pub mean_d_tr_mm: f64,
    /// Mean TCP path length (mm).
    #[serde(default)]
    pub path_length_mm: f64,
    /// Mean first step within 10 mm of the goal, over the episodes that got there.
    #[serde(default)]
    pub steps_to_goal: Option<f64>,
    /// Share of steps taken by Agent#1 (two-agent controllers; 0 otherwise).
    #[serde(default)]
    pub agent1_share: f64,
    /// Across seeds (only with two or more): each seed's statistic over its own episodes, then
    /// mean ± 95 % Student-t half-width over the seeds — the spread of training outcomes, which
    /// the pooled figures above hide.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub across_seeds: Option<AcrossSeeds>,
}

/// Mean ± 95 % half-width over seeds of per-seed statistics (mm, counts per seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AcrossSeeds {
    /// Seeds.
    pub seeds: usize,
    /// Per-seed mean e (mm): mean and half-width.
    pub e_mean_mm: (f64, f64),
    /// Per-seed max e (mm).
    pub e_max_mm: (f64, f64),
    /// Per-seed collision episodes.
    pub collisions: (f64, f64),
    /// Per-seed mean d_tr (mm).
    pub mean_d_tr_mm: (f64, f64),
}

/// Two-sided 95 % Student-t quantile for `df` degrees of freedom.
fn t975(df: usize) -> f64 {
    const T: [f64; 10] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    match df {
        0 => f64::NAN,
        1..=10 => T[df - 1],
        11..=20 => 2.1,
        21..=60 => 2.03,
        _ => 1.96,
    }
}

fn across_seeds(eps: &[Ep]) -> Option<AcrossSeeds> {
    let mut by_seed: std::collections::BTreeMap<u64, Vec<&Ep>> = Default::default();
    for e in eps {
        by_seed.entry(e.seed).or_default().push(e);
    }
    let n = by_seed.len();
    if n < 2 {
        return None;
    }
    let stat = |f: &dyn Fn(&[&Ep]) -> f64| {
        let v: Vec<f64> = by_seed.values().map(|g| f(g)).collect();
        let (m, s) = mean_std(&v);
        (m, t975(n - 1) * s / (n as f64).sqrt())
    };
    let mean = |g: &[&Ep], f: fn(&Ep) -> f64| g.iter().map(|x| f(x)).sum::<f64>() / g.len() as f64;
    Some(AcrossSeeds {
        seeds: n,
        e_mean_mm: stat(&|g| mean(g, |x| x.e)),
        e_max_mm: stat(&|g| g.iter().map(|x| x.e).fold(0.0, f64::max)),
        collisions: stat(&|g| g.iter().filter(|x| x.collision).count() as f64),
        mean_d_tr_mm: stat(&|g| mean(g, |x| x.d_tr)),
    })
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

fn bootstrap_ci(v: &[f64]) -> (f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x7ab1e1);
    let mut means: Vec<f64> = (0..2000)
        .map(|_| {
            (0..v.len())
                .map(|_| v[rng.random_range(0..v.len())])
                .sum::<f64>()
                / v.len() as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    (means[49], means[1949])
}

fn find_results(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p.is_dir() {
            find_results(&p, out)?;
        } else if p.file_name().is_some_and(|n| n == "episodes.parquet") {
            out.push(p);
        }
    }
    Ok(())
}

/// Reads every `episodes.parquet` below `run_dir` into one polars DataFrame.
pub fn read_episodes(run_dir: &Path) -> Result<polars::prelude::DataFrame, ReportError> {
    use polars::prelude::{ParquetReader, SerReader};
    let mut files = Vec::new();
    find_results(run_dir, &mut files)
        .map_err(|e| ReportError::Io(format!("{}: {e}", run_dir.display())))?;
    let mut all: Option<polars::prelude::DataFrame> = None;
    for f in files {
        let bad = |what: String| ReportError::Bad {
            file: f.clone(),
            line: 0,
            what,
        };
        let file = std::fs::File::open(&f).map_err(|e| bad(e.to_string()))?;
        let df = ParquetReader::new(file)
            .finish()
            .map_err(|e| bad(format!("not a readable Parquet file: {e}")))?;
        match &mut all {
            None => all = Some(df),
            Some(a) => {
                a.vstack_mut(&df)
                    .map_err(|e| bad(format!("columns differ from the other result files: {e}")))?;
            }
        }
    }
    all.ok_or_else(|| ReportError::Empty(run_dir.to_path_buf()))
}

fn read_groups(run_dir: &Path) -> Result<BTreeMap<GroupKey, Vec<Ep>>, ReportError> {
    let df = read_episodes(run_dir)?;
    let bad = |what: String| ReportError::Bad {
        file: run_dir.join("episodes.parquet"),
        line: 0,
        what,
    };
    let keys = ["scenario", "cell", "cell_label", "controller", "variant"];
    let parts = df
        .partition_by_stable(keys, true)
        .map_err(|e| bad(e.to_string()))?;
    let mut groups = BTreeMap::new();
    for part in parts {
        let series = |name: &str| -> Result<polars::prelude::Series, ReportError> {
            Ok(part
                .column(name)
                .map_err(|e| bad(e.to_string()))?
                .as_materialized_series()
                .clone())
        };
        let s = |name: &str| -> Result<String, ReportError> {
            let v = series(name)?;
            let ca = v.str().map_err(|e| bad(format!("{name}: {e}")))?;
            Ok(ca.get(0).unwrap_or("").to_string())
        };
        let f = |name: &str| -> Result<Vec<f64>, ReportError> {
            let v = series(name)?;
            let ca = v.f64().map_err(|e| bad(format!("{name}: {e}")))?;
            Ok(ca.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect())
        };
        let b = |name: &str| -> Result<Vec<bool>, ReportError> {
            let v = series(name)?;
            let ca = v.bool().map_err(|e| bad(format!("{name}: {e}")))?;
            Ok(ca.into_iter().map(|v| v.unwrap_or(false)).collect())
        };
        let seeds: Vec<u64> = {
            let v = series("seed")?;
            let ca = v.u64().map_err(|e| bad(format!("seed: {e}")))?;
            ca.into_iter().map(|v| v.unwrap_or(0)).collect()
        };
        let u32s = |name: &str| -> Result<Vec<u32>, ReportError> {
            let v = series(name)?;
            let ca = v.u32().map_err(|e| bad(format!("{name}: {e}")))?;
            Ok(ca.into_iter().map(|v| v.unwrap_or(0)).collect())
        };
        let to_goal: Vec<i64> = {
            let v = series("steps_to_goal")?;
            let ca = v.i64().map_err(|e| bad(format!("steps_to_goal: {e}")))?;
            ca.into_iter().map(|v| v.unwrap_or(-1)).collect()
        };
        let (a1, a2) = (u32s("agent1_steps")?, u32s("agent2_steps")?);
        let (d_tr, path) = (f("mean_d_tr_m")?, f("path_length_m")?);
        let key = GroupKey {
            scenario: s("scenario")?,
            cell: s("cell")?,
            cell_label: s("cell_label")?,
            controller: s("controller")?,
            variant: s("variant")?,
        };
        let (e, ex, ey, ez, clear) = (
            f("e_m")?,
            f("ex_m")?,
            f("ey_m")?,
            f("ez_m")?,
            f("min_clearance_m")?,
        );
        let (obstacle, success, collision) = (b("obstacle")?, b("success")?, b("collision")?);
        let eps = (0..part.height())
            .map(|i| Ep {
                seed: seeds[i],
                d_tr: d_tr[i] * 1e3,
                path: path[i] * 1e3,
                to_goal: to_goal[i],
                agent_steps: [a1[i], a2[i]],
                obstacle: obstacle[i],
                e: e[i] * 1e3,
                ax: [ex[i] * 1e3, ey[i] * 1e3, ez[i] * 1e3],
                success: success[i],
                collision: collision[i],
                clearance: clear[i] * 1e3,
            })
            .collect();
        groups.insert(key, eps);
    }
    Ok(groups)
}

/// Aggregates every group of a run directory.
pub fn summarize(run_dir: &Path) -> Result<Vec<GroupStats>, ReportError> {
    let groups = read_groups(run_dir)?;
    Ok(groups
        .into_iter()
        .map(|(key, eps)| {
            let e: Vec<f64> = eps.iter().map(|x| x.e).collect();
            let (m, s) = mean_std(&e);
            let axis_mm =
                [0, 1, 2].map(|i| mean_std(&eps.iter().map(|x| x.ax[i]).collect::<Vec<_>>()));
            let seeds = eps
                .iter()
                .map(|x| x.seed)
                .collect::<std::collections::BTreeSet<_>>()
                .len();
            let collisions = eps.iter().filter(|x| x.collision).count();
            let clear = eps
                .iter()
                .filter(|x| x.obstacle)
                .map(|x| x.clearance)
                .fold(f64::INFINITY, f64::min);
            GroupStats {
                n: eps.len(),
                seeds,
                e_mean_mm: m,
                e_std_mm: s,
                e_max_mm: e.iter().cloned().fold(0.0, f64::max),
                e_ci95_mm: bootstrap_ci(&e),
                axis_mm,
                success: eps.iter().filter(|x| x.success).count() as f64 / eps.len() as f64,
                collisions,
                collision_rate: collisions as f64 / eps.len() as f64,
                min_clearance_mm: clear.is_finite().then_some(clear),
                mean_d_tr_mm: eps.iter().map(|x| x.d_tr).sum::<f64>() / eps.len() as f64,
                path_length_mm: eps.iter().map(|x| x.path).sum::<f64>() / eps.len() as f64,
                steps_to_goal: {
                    let r: Vec<f64> = eps
                        .iter()
                        .filter(|x| x.to_goal >= 0)
                        .map(|x| x.to_goal as f64)
                        .collect();
                    (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64)
                },
                agent1_share: {
                    let (a, b) = eps.iter().fold((0u64, 0u64), |(a, b), x| {
                        (
                            a + u64::from(x.agent_steps[0]),
                            b + u64::from(x.agent_steps[1]),
                        )
                    });
                    if a + b > 0 {
                        a as f64 / (a + b) as f64
                    } else {
                        0.0
                    }
                },
                across_seeds: across_seeds(&eps),
                key,
            }
        })
        .collect())
}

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
            g.n,
            g.seeds,
            g.e_mean_mm,
            g.e_std_mm,
            g.e_ci95_mm.0,
            g.e_ci95_mm.1,
            g.e_max_mm,
            g.axis_mm[0].0,
            g.axis_mm[0].1,
            g.axis_mm[1].0,
            g.axis_mm[1].1,
            g.axis_mm[2].0,
            g.axis_mm[2].1,
            g.success * 100.0,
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
    let multi: Vec<_> = stats
        .iter()
        .filter_map(|g| g.across_seeds.as_ref().map(|a| (g, a)))
        .collect();
    if !multi.is_empty() {
        s.push_str("\nAcross seeds: each seed's statistic over its own episodes, then mean ± 95 % Student-t half-width over the seeds (mm; collisions in episodes per seed).\n\n| scenario | cell | controller | variant | seeds | mean e | max e | collisions | d_tr |\n|---|---|---|---|---|---|---|---|---|\n");
        for (g, a) in multi {
            let k = &g.key;
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.1} ± {:.1} | {:.1} ± {:.1} |\n",
                k.scenario, k.cell, k.controller, k.variant, a.seeds,
                a.e_mean_mm.0, a.e_mean_mm.1, a.e_max_mm.0, a.e_max_mm.1,
                a.collisions.0, a.collisions.1, a.mean_d_tr_mm.0, a.mean_d_tr_mm.1,
            ));
        }
        s.push('\n');
    }
    s
}

/// The statistics as JSON for scripts (`harness eval … --json`): one object per group with
/// `avg_e_mm`, `std_e_mm`, `max_e_mm`, `collision_episodes`, `episodes`, `seeds`, per-axis means,
/// success, clearance, d_tr and the group key.
pub fn summary_json(stats: &[GroupStats]) -> serde_json::Value {
    serde_json::Value::Array(
        stats
            .iter()
            .map(|g| {
                serde_json::json!({
                    "scenario": g.key.scenario,
                    "cell": g.key.cell,
                    "cell_label": g.key.cell_label,
                    "controller": g.key.controller,
                    "variant": g.key.variant,
                    "episodes": g.n,
                    "seeds": g.seeds,
                    "avg_e_mm": g.e_mean_mm,
                    "std_e_mm": g.e_std_mm,
                    "max_e_mm": g.e_max_mm,
                    "ci95_e_mm": [g.e_ci95_mm.0, g.e_ci95_mm.1],
                    "avg_ex_mm": g.axis_mm[0].0,
                    "avg_ey_mm": g.axis_mm[1].0,
                    "avg_ez_mm": g.axis_mm[2].0,
                    "success_rate": g.success,
                    "collision_episodes": g.collisions,
                    "min_clearance_mm": g.min_clearance_mm,
                    "mean_d_tr_mm": g.mean_d_tr_mm,
                    "agent1_share": g.agent1_share,
                    "across_seeds": g.across_seeds,
                })
            })
            .collect(),
    )
}

/// CSV of the same statistics.
pub fn csv(stats: &[GroupStats]) -> String {
    let mut s = String::from("scenario,cell,cell_label,controller,variant,n,seeds,e_mean_mm,e_std_mm,e_ci95_lo_mm,e_ci95_hi_mm,e_max_mm,ex_mean_mm,ex_std_mm,ey_mean_mm,ey_std_mm,ez_mean_mm,ez_std_mm,success,collisions,min_clearance_mm\n");
    for g in stats {
        let k = &g.key;
        s.push_str(&format!(
            "{},{},\"{}\",{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{}\n",
            k.scenario, k.cell, k.cell_label.replace('"', "\"\""), k.controller, k.variant, g.n, g.seeds,
            g.e_mean_mm, g.e_std_mm, g.e_ci95_mm.0, g.e_ci95_mm.1, g.e_max_mm,
            g.axis_mm[0].0, g.axis_mm[0].1, g.axis_mm[1].0, g.axis_mm[1].1, g.axis_mm[2].0, g.axis_mm[2].1,
            g.success, g.collisions, g.min_clearance_mm.map_or(String::new(), |c| format!("{c:.4}"))
        ));
    }
    s
}

/// Writes `report.md`, `summary.csv` and `summary.json` into the run directory and returns the
/// Markdown.
pub fn write_report(run_dir: &Path) -> Result<String, ReportError> {
    let stats = summarize(run_dir)?;
    let md = markdown(&stats);
    write_atomic(&run_dir.join("report.md"), &md).map_err(ReportError::Io)?;
    write_atomic(&run_dir.join("summary.csv"), &csv(&stats)).map_err(ReportError::Io)?;
    let json = serde_json::to_string_pretty(&stats).map_err(|e| ReportError::Io(e.to_string()))?;
    write_atomic(&run_dir.join("summary.json"), &json).map_err(ReportError::Io)?;
    Ok(md)
}

/// What [`write_page`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct PageOutput {
    /// The page (`<out>/index.html`).
    pub index: PathBuf,
    /// The Markdown of all runs (`<out>/report.md`).
    pub markdown: String,
    /// Every figure, in page order.
    pub figures: Vec<figures::Figure>,
}

fn run_name(dir: &Path) -> String {
    dir.file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("run")
        .to_string()
}

/// Writes the report of one or more run directories into `out`: `report.md` (every run's
/// tables), `summary.csv` and `summary.json` (the first run's, when it is the only one),
/// `figures/*.svg|png` and `index.html`, which references only those files. Figures of earlier
/// reports in `out/figures` are removed first so that the page never shows stale ones.
pub fn write_page(
    run_dirs: &[PathBuf],
    out: &Path,
    opts: figures::select::FigureOptions,
) -> Result<PageOutput, ReportError> {
    let fig_dir = out.join("figures");
    if let Ok(entries) = std::fs::read_dir(&fig_dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "svg" || x == "png") {
                std::fs::remove_file(&p)
                    .map_err(|e| ReportError::Io(format!("{}: {e}", p.display())))?;
            }
        }
    }
    let mut sections = Vec::new();
    let mut all_md = String::new();
    for dir in run_dirs {
        let stats = summarize(dir)?;
        let md = markdown(&stats);
        let prefix = if run_dirs.len() > 1 {
            format!("{}-", figures::slug(&run_name(dir)))
        } else {
            String::new()
        };
        let figs = figures::select::figures_for_run(dir, &fig_dir, &prefix, &stats, opts)?;
        if run_dirs.len() == 1 {
            write_atomic(&out.join("summary.csv"), &csv(&stats)).map_err(ReportError::Io)?;
            let json =
                serde_json::to_string_pretty(&stats).map_err(|e| ReportError::Io(e.to_string()))?;
            write_atomic(&out.join("summary.json"), &json).map_err(ReportError::Io)?;
            all_md.push_str(&md);
        } else {
            all_md.push_str(&format!("## {}\n\n{md}\n", run_name(dir)));
        }
        sections.push(html::PageSection {
            title: run_name(dir),
            markdown: md,
            figures: figs,
        });
    }
    write_atomic(&out.join("report.md"), &all_md).map_err(ReportError::Io)?;
    let title = format!(
        "Report: {}",
        run_dirs
            .iter()
            .map(|d| run_name(d))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let intro = format!(
        "Generated by `harness report` from the result files of {}. Lengths in mm. Agent colours as in the paper: Agent#1 purple, Agent#2 cyan.",
        run_dirs
            .iter()
            .map(|d| format!("`{}`", d.display()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let page = html::render(&title, &intro, &sections, out);
    let index = out.join("index.html");
    write_atomic(&index, &page).map_err(ReportError::Io)?;
    Ok(PageOutput {
        index,
        markdown: all_md,
        figures: sections.into_iter().flat_map(|s| s.figures).collect(),
    })
}

/// Saves the run's statistics as a baseline directory (`summary.json`).
pub fn save_baseline(run_dir: &Path, baseline_dir: &Path) -> Result<usize, ReportError> {
    let stats = summarize(run_dir)?;
    let json = serde_json::to_string_pretty(&stats).map_err(|e| ReportError::Io(e.to_string()))?;
    write_atomic(&baseline_dir.join("summary.json"), &json).map_err(ReportError::Io)?;
    Ok(stats.len())
}

/// One line of a check.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// Group.
    pub key: GroupKey,
    /// `metric.stat`.
    pub metric: String,
    /// Baseline value.
    pub baseline: f64,
    /// Current value.
    pub now: f64,
    /// Allowed change in the bad direction.
    pub allowed: f64,
    /// Passed.
    pub ok: bool,
}

fn value(g: &GroupStats, metric: &str, stat: &str) -> Option<f64> {
    Some(match (metric, stat) {
        ("e_mm", "mean") => g.e_mean_mm,
        ("e_mm", "std") => g.e_std_mm,
        ("e_mm", "max") => g.e_max_mm,
        ("ex_mm", "mean") => g.axis_mm[0].0,
        ("ey_mm", "mean") => g.axis_mm[1].0,
        ("ez_mm", "mean") => g.axis_mm[2].0,
        ("ex_mm", "std") => g.axis_mm[0].1,
        ("ey_mm", "std") => g.axis_mm[1].1,
        ("ez_mm", "std") => g.axis_mm[2].1,
        ("success", "mean") => g.success,
        ("collision", "mean") => g.collision_rate,
        ("min_clearance_mm", "min") => g.min_clearance_mm?,
        _ => return None,
    })
}

/// The `[[regress]]` rules of every frozen `config.toml` below a run directory, deduplicated,
/// in a stable order.
pub fn rules_of_run(run_dir: &Path) -> Vec<RegressRule> {
    let mut files = Vec::new();
    let mut stack = vec![run_dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().is_some_and(|n| n == "config.toml") {
                files.push(p);
            }
        }
    }
    files.sort();
    let mut rules: Vec<RegressRule> = Vec::new();
    for f in files {
        let Ok(sc) = std::fs::read_to_string(&f)
            .map_err(|e| e.to_string())
            .and_then(|t| {
                toml::from_str::<crate::scenario::Scenario>(&t).map_err(|e| e.to_string())
            })
        else {
            continue;
        };
        for r in sc.regress {
            if !rules.contains(&r) {
                rules.push(r);
            }
        }
    }
    rules
}

/// Compares a run with a baseline under the given rules (each rule applies to every group of
/// its controller). Groups missing from the baseline fail.
pub fn check(
    run_dir: &Path,
    baseline_dir: &Path,
    rules: &[RegressRule],
) -> Result<Vec<Verdict>, ReportError> {
    let now = summarize(run_dir)?;
    let bpath = baseline_dir.join("summary.json");
    let text = std::fs::read_to_string(&bpath)
        .map_err(|e| ReportError::Io(format!("{}: {e}", bpath.display())))?;
    let base: Vec<GroupStats> = serde_json::from_str(&text).map_err(|e| ReportError::Bad {
        file: bpath.clone(),
        line: e.line(),
        what: e.to_string(),
    })?;
    let mut out = Vec::new();
    for r in rules {
        for g in now.iter().filter(|g| g.key.controller == r.controller) {
            let metric = format!("{}.{}", r.metric, r.stat);
            let Some(v) = value(g, &r.metric, &r.stat) else {
                continue;
            };
            let b = base
                .iter()
                .find(|b| b.key == g.key)
                .and_then(|b| value(b, &r.metric, &r.stat));
            let Some(bv) = b else {
                out.push(Verdict {
                    key: g.key.clone(),
                    metric,
                    baseline: f64::NAN,
                    now: v,
                    allowed: 0.0,
                    ok: false,
                });
                continue;
            };
            let allowed = r.tolerance.abs + r.tolerance.rel * bv.abs();
            let worse = match r.direction {
                Direction::LowerIsBetter => v - bv,
                Direction::HigherIsBetter => bv - v,
            };
            out.push(Verdict {
                key: g.key.clone(),
                metric,
                baseline: bv,
                now: v,
                allowed,
                ok: worse <= allowed || (v.is_nan() && bv.is_nan()),
            });
        }
    }
    Ok(out)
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
