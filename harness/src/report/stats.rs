//! Statistics of a run: read every `episodes.parquet` below a run directory, group by
//! (scenario, cell, controller, variant) and aggregate across episodes and seeds; the
//! scenarios that name one pool (`report.pool`) are aggregated together as well.
//!
//! - `e` = ‖p_T − g‖ at the last step, in mm; mean, sample standard deviation σ (n − 1), max;
//! - `|ex|, |ey|, |ez|` = absolute per-axis final offsets, mean ± σ, mm;
//! - 95 % CI of mean e: percentile bootstrap, 2,000 resamples, fixed seed (byte-stable);
//! - success = share of episodes with e < 10 mm; collisions = episodes with any link contact;
//! - min clearance = smallest link–obstacle distance over the episodes with an obstacle, mm;
//! - across seeds (two or more): each seed's statistic over its own episodes, then mean ± the
//!   exact 95 % Student-t half-width over the seeds.

use crate::results::polars::prelude::DataFrame;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use super::ReportError;
use crate::results::io::{files_named, read_frame, Columns};
use crate::results::summary::{GroupKey, GroupStats};
use crate::results::Variant;
use crate::stats::{bootstrap_ci, mean_std, t975, wilson95};

/// The columns a report needs from one episode row (mm where a length).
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
    /// e < 10 mm (contact or not).
    reached: bool,
    collision: bool,
    /// Two of the arm's links touched; false in result files without the column.
    self_collision: bool,
    clearance: f64,
    /// An obstacle of the episode never appeared; `None` in result files without the column.
    hidden: Option<bool>,
    /// Wall time per control step (µs).
    step_us: f64,
}

impl Ep {
    /// Success: e < 10 mm, no contact with an obstacle and none of the arm with itself.
    fn is_success(&self) -> bool {
        self.reached && !self.collision && !self.self_collision
    }
}

/// Reads every `episodes.parquet` below `run_dir` into one table.
pub fn read_episodes(run_dir: &Path) -> Result<DataFrame, ReportError> {
    let mut all: Option<DataFrame> = None;
    for f in files_named(run_dir, "episodes.parquet")? {
        let df = read_frame(&f)?;
        match &mut all {
            None => all = Some(df),
            Some(a) => {
                a.vstack_mut(&df).map_err(|e| {
                    ReportError::bad(
                        &f,
                        format!("columns differ from the other result files: {e}"),
                    )
                })?;
            }
        }
    }
    all.ok_or_else(|| ReportError::Empty(run_dir.to_path_buf()))
}

fn read_groups(run_dir: &Path) -> Result<BTreeMap<GroupKey, Vec<Ep>>, ReportError> {
    let df = read_episodes(run_dir)?;
    let file = run_dir.join("episodes.parquet");
    let bad = |what: String| ReportError::bad(&file, what);
    let keys = ["scenario", "cell", "cell_label", "controller", "variant"];
    let parts = df
        .partition_by_stable(keys, true)
        .map_err(|e| bad(e.to_string()))?;
    let mut groups = BTreeMap::new();
    for part in parts {
        let c = Columns::new(&part, &file);
        let first = |name: &str| -> Result<String, ReportError> {
            Ok(c.str(name)?.into_iter().next().unwrap_or_default())
        };
        let (f, b) = (|n: &str| c.f64(n), |n: &str| c.bool(n));
        let seeds = c.u64("seed")?;
        let to_goal = c.i64("steps_to_goal")?;
        let u32s = |n: &str| c.u32(n);
        let (wall, steps) = (f("wall_s")?, u32s("steps")?);
        let never = if c.has("never_appeared") {
            Some(c.u32("never_appeared")?)
        } else {
            None
        };
        let (a1, a2) = (u32s("agent1_steps")?, u32s("agent2_steps")?);
        let (d_tr, path) = (f("mean_d_tr_m")?, f("path_length_m")?);
        let key = GroupKey {
            scenario: first("scenario")?,
            cell: first("cell")?,
            cell_label: first("cell_label")?,
            controller: first("controller")?,
            variant: {
                let v = first("variant")?;
                Variant::parse(&v).ok_or_else(|| {
                    bad(format!(
                        "column variant: {v:?} is not as_given, with_obstacle or without_obstacle"
                    ))
                })?
            },
        };
        let (e, ex, ey, ez, clear) = (
            f("e_m")?,
            f("ex_m")?,
            f("ey_m")?,
            f("ez_m")?,
            f("min_clearance_m")?,
        );
        // Rows written before `success` meant e < 10 mm and no contact hold the e-only flag
        // as `success` and have no `reached`.
        let reached = match b("reached") {
            Ok(r) => r,
            Err(_) => b("success")?,
        };
        let (obstacle, collision) = (b("obstacle")?, b("collision")?);
        let self_collision = b("self_collision").ok();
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
                reached: reached[i],
                collision: collision[i],
                self_collision: self_collision.as_ref().is_some_and(|c| c[i]),
                clearance: clear[i] * 1e3,
                hidden: never.as_ref().map(|n| n[i] > 0),
                step_us: wall[i] * 1e6 / f64::from(steps[i].max(1)),
            })
            .collect();
        groups.insert(key, eps);
    }
    Ok(groups)
}

/// Per-seed statistics of a group, mean and 95 % half-width over the seeds; `None` with fewer
/// than two seeds.
struct AcrossSeeds {
    e_mean: (f64, f64),
    e_max: (f64, f64),
    collisions: (f64, f64),
    d_tr: (f64, f64),
    success: (f64, f64),
}

fn across_seeds(eps: &[Ep]) -> Option<AcrossSeeds> {
    let mut by_seed: BTreeMap<u64, Vec<&Ep>> = BTreeMap::new();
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
        e_mean: stat(&|g| mean(g, |x| x.e)),
        e_max: stat(&|g| g.iter().map(|x| x.e).fold(0.0, f64::max)),
        collisions: stat(&|g| g.iter().filter(|x| x.collision).count() as f64),
        d_tr: stat(&|g| mean(g, |x| x.d_tr)),
        success: stat(&|g| g.iter().filter(|x| x.is_success()).count() as f64 / g.len() as f64),
    })
}

/// The share of the two agents' steps that Agent#1 took (0 when neither acted).
fn agent1_share(eps: &[Ep]) -> f64 {
    let (a1, a2) = eps.iter().fold((0u64, 0u64), |(a, b), x| {
        (
            a + u64::from(x.agent_steps[0]),
            b + u64::from(x.agent_steps[1]),
        )
    });
    if a1 + a2 > 0 {
        a1 as f64 / (a1 + a2) as f64
    } else {
        0.0
    }
}

/// The statistics of one group's episodes (e in mm).
fn group_stats(key: GroupKey, eps: &[Ep]) -> GroupStats {
    let e: Vec<f64> = eps.iter().map(|x| x.e).collect();
    let (m, s) = mean_std(&e);
    let axis = [0, 1, 2].map(|i| mean_std(&eps.iter().map(|x| x.ax[i]).collect::<Vec<_>>()));
    let seeds = eps.iter().map(|x| x.seed).collect::<BTreeSet<_>>().len();
    let collisions = eps.iter().filter(|x| x.collision).count();
    let clear = eps
        .iter()
        .filter(|x| x.obstacle)
        .map(|x| x.clearance)
        .fold(f64::INFINITY, f64::min);
    let reached: Vec<f64> = eps
        .iter()
        .filter(|x| x.to_goal >= 0)
        .map(|x| x.to_goal as f64)
        .collect();
    let ci = bootstrap_ci(&e);
    let collision_ci = wilson95(collisions, eps.len());
    let clear_e: Vec<f64> = eps.iter().filter(|x| !x.collision).map(|x| x.e).collect();
    let across = across_seeds(eps);
    let pick = |f: fn(&AcrossSeeds) -> (f64, f64)| across.as_ref().map(f);
    let n = eps.len() as f64;
    let share = |f: &dyn Fn(&Ep) -> bool| eps.iter().filter(|x| f(x)).count() as f64 / n;
    let mean_of = |f: &dyn Fn(&Ep) -> f64| eps.iter().map(f).sum::<f64>() / n;
    GroupStats {
        key,
        episodes: eps.len(),
        seeds,
        e_mean_mm: m,
        e_std_mm: s,
        e_ci95_lo_mm: ci.0,
        e_ci95_hi_mm: ci.1,
        e_max_mm: e.iter().cloned().fold(0.0, f64::max),
        ex_mean_mm: axis[0].0,
        ex_std_mm: axis[0].1,
        ey_mean_mm: axis[1].0,
        ey_std_mm: axis[1].1,
        ez_mean_mm: axis[2].0,
        ez_std_mm: axis[2].1,
        reached_rate: share(&|x| x.reached),
        collisions,
        collision_rate: collisions as f64 / n,
        collision_ci95_lo: collision_ci.0,
        collision_ci95_hi: collision_ci.1,
        success_rate: Some(share(&Ep::is_success)),
        stuck_rate: Some(share(&|x| x.e > crate::results::STUCK_M * 1000.0)),
        e_mean_clear_mm: (!clear_e.is_empty())
            .then(|| clear_e.iter().sum::<f64>() / clear_e.len() as f64),
        e_max_clear_mm: clear_e.iter().cloned().reduce(f64::max),
        min_clearance_mm: clear.is_finite().then_some(clear),
        mean_d_tr_mm: mean_of(&|x| x.d_tr),
        path_length_mm: mean_of(&|x| x.path),
        steps_to_goal: (!reached.is_empty())
            .then(|| reached.iter().sum::<f64>() / reached.len() as f64),
        never_appeared: eps
            .iter()
            .map(|x| x.hidden.map(usize::from))
            .sum::<Option<usize>>(),
        step_time_us: Some(mean_of(&|x| x.step_us)),
        agent1_share: agent1_share(eps),
        seeds_e_mean_mm: pick(|a| a.e_mean).map(|v| v.0),
        seeds_e_mean_hw_mm: pick(|a| a.e_mean).map(|v| v.1),
        seeds_e_max_mm: pick(|a| a.e_max).map(|v| v.0),
        seeds_e_max_hw_mm: pick(|a| a.e_max).map(|v| v.1),
        seeds_collisions: pick(|a| a.collisions).map(|v| v.0),
        seeds_collisions_hw: pick(|a| a.collisions).map(|v| v.1),
        seeds_mean_d_tr_mm: pick(|a| a.d_tr).map(|v| v.0),
        seeds_mean_d_tr_hw_mm: pick(|a| a.d_tr).map(|v| v.1),
        seeds_success_rate: pick(|a| a.success).map(|v| v.0),
        seeds_success_hw: pick(|a| a.success).map(|v| v.1),
        pooled_scenarios: None,
    }
}

/// The groups of the scenarios that name a pool, joined per pool, cell (id and assignments),
/// controller and variant under scenario `pooled:<pool>`, with how many scenarios each joins;
/// a group only one scenario has is no pool and is left out.
fn pooled(
    groups: &BTreeMap<GroupKey, Vec<Ep>>,
    pools: &BTreeMap<String, String>,
) -> BTreeMap<GroupKey, (Vec<Ep>, usize)> {
    let mut out: BTreeMap<GroupKey, (Vec<Ep>, usize)> = BTreeMap::new();
    for (key, eps) in groups {
        let Some(pool) = pools.get(&key.scenario) else {
            continue;
        };
        let joined = out
            .entry(GroupKey {
                scenario: format!("pooled:{pool}"),
                ..key.clone()
            })
            .or_default();
        joined.0.extend(eps.iter().cloned());
        joined.1 += 1;
    }
    out.retain(|_, (_, n)| *n > 1);
    out
}

/// Aggregates every group of a run directory, and the pools its scenarios name
/// (`report.pool`), in key order.
pub fn summarize(run_dir: &Path) -> Result<Vec<GroupStats>, ReportError> {
    let groups = read_groups(run_dir)?;
    let pools = crate::results::record::pools_of_run(run_dir)?;
    let mut all: BTreeMap<GroupKey, GroupStats> = pooled(&groups, &pools)
        .into_iter()
        .map(|(key, (eps, n))| {
            let mut g = group_stats(key.clone(), &eps);
            g.pooled_scenarios = Some(n);
            (key, g)
        })
        .collect();
    for (key, eps) in groups {
        let g = group_stats(key.clone(), &eps);
        all.insert(key, g);
    }
    Ok(all.into_values().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wilson_interval_matches_reference_values_and_stays_inside_zero_one() {
        let (lo, hi) = wilson95(1, 50);
        assert!(
            (lo - 0.00354).abs() < 1e-4 && (hi - 0.10499).abs() < 1e-4,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson95(0, 200);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.01884).abs() < 1e-4, "{hi}");
        assert_eq!(wilson95(200, 200).1, 1.0);
    }

    #[test]
    fn the_student_t_quantile_is_exact_for_every_sample_size() {
        // Reference values of the two-sided 95 % quantile.
        for (df, q) in [
            (1, 12.7062),
            (4, 2.7764),
            (12, 2.1788),
            (20, 2.0860),
            (60, 2.0003),
        ] {
            assert!((t975(df) - q).abs() < 1e-4, "df {df}: {}", t975(df));
        }
    }
}
