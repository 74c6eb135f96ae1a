//! Which figures a run gets, built from its result files:
//! - per scenario and cell (first seed): trajectory figures of the `n` obstacle episodes in which
//!   Agent#1 acted most, plus the first episode with a collision; one sensor point cloud (the
//!   episode with most valid head readings) where the head was simulated;
//! - per scenario: the error distribution of every (cell, controller, variant) group;
//! - per scenario with numeric sweep axes: mean e and collision rate against each axis;
//! - per training scenario and cell: the agents' learning curves across seeds.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use super::cloud::CloudFigure;
use super::curves::{AgentCurves, CurvesFigure};
use super::distribution::{BoxGroup, ErrorBoxFigure, SweepFigure, SweepPoint, SweepSeries};
use super::leaderboard::{LeaderRow, LeaderboardFigure};
use super::trajectory::{ObstacleDraw, TrajPoint, TrajectoryFigure};
use super::{cell_title, save, slug, Figure};
use crate::report::read::{dirs_with, read_job, read_train_curves, EpisodeInfo, JobData, StepRec};
use crate::report::ReportError;
use crate::results::obstacles::{Footprint, ObstacleOutline};
use crate::results::record::JobRecord;
use crate::results::summary::GroupStats;
use crate::results::Variant;

/// Final errors (mm) per (cell label, controller, variant) of one scenario.
type GroupErrors = BTreeMap<(String, String, String), Vec<f64>>;

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FigureOptions {
    /// Trajectory figures per scenario and cell (besides the first collision episode).
    pub trajectories: usize,
    /// Also write PNGs (SVGs are always written).
    pub png: bool,
}

impl Default for FigureOptions {
    fn default() -> Self {
        Self {
            trajectories: 2,
            png: true,
        }
    }
}

fn io(e: String) -> ReportError {
    ReportError::Io(e)
}

/// The controller whose episodes are drawn: the first two-agent one, else the first agent, else
/// whatever ran.
fn main_controller(job: &JobData) -> Option<String> {
    let names: Vec<&str> = job.episodes.iter().map(|e| e.controller.as_str()).collect();
    names
        .iter()
        .find(|c| c.starts_with("two_agent:"))
        .or_else(|| names.iter().find(|c| c.starts_with("agent:")))
        .or(names.first())
        .map(|c| c.to_string())
}

fn variant_pair(job: &JobData) -> (String, Option<String>) {
    let has = |v: Variant| job.episodes.iter().any(|e| e.variant == v.as_str());
    if has(Variant::WithObstacle) {
        (
            Variant::WithObstacle.to_string(),
            has(Variant::WithoutObstacle).then(|| Variant::WithoutObstacle.to_string()),
        )
    } else {
        (
            job.episodes
                .first()
                .map(|e| e.variant.clone())
                .unwrap_or_default(),
            None,
        )
    }
}

fn path_of(steps: &[&StepRec], start_m: [f64; 3]) -> Vec<TrajPoint> {
    let mm = |p: [f64; 3]| p.map(|v| v * 1e3);
    let first_actor = steps.first().map_or(0, |s| s.acting);
    std::iter::once(TrajPoint {
        t: 0,
        p_mm: mm(start_m),
        acting: first_actor,
        contact: false,
    })
    .chain(steps.iter().map(|s| TrajPoint {
        t: s.t,
        p_mm: mm(s.tcp_m),
        acting: s.acting,
        contact: s.contact,
    }))
    .collect()
}

fn obstacle_draws(outlines: &[ObstacleOutline], steps: &[&StepRec]) -> Vec<ObstacleDraw> {
    let poly = |parts: &[Footprint]| -> Vec<Vec<(f64, f64)>> {
        parts
            .iter()
            .map(|p| p.xy_m.iter().map(|q| (q[0] * 1e3, q[1] * 1e3)).collect())
            .collect()
    };
    outlines
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let end = poly(&o.end);
            let ext = |k: usize| {
                let v = o
                    .end
                    .iter()
                    .flat_map(|p| p.xy_m.iter().map(move |q| q[k] * 1e3));
                let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
                (lo, hi)
            };
            let z = o
                .end
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.z_m[0] * 1e3), b.max(p.z_m[1] * 1e3))
                });
            // Present from the step after which `present` first counts this obstacle; at step
            // 0 when it was there after the first action and due from the start.
            let first_step = steps.iter().find(|s| s.present as usize > i).map(|s| {
                if s.t == 1 && o.appear_step == 0 {
                    0
                } else {
                    s.t
                }
            });
            ObstacleDraw {
                start_xy: (o.start != o.end).then(|| poly(&o.start)),
                part_z: o
                    .end
                    .iter()
                    .map(|p| (p.z_m[0] * 1e3, p.z_m[1] * 1e3))
                    .collect(),
                end_xy: end,
                extent: [ext(0), ext(1), z],
                first_step,
                kind: o.kind.clone(),
            }
        })
        .collect()
}

/// Writes every figure of `run_dir` into `fig_dir`, file names starting with `prefix`.
pub fn figures_for_run(
    run_dir: &Path,
    fig_dir: &Path,
    prefix: &str,
    stats: &[GroupStats],
    records: &[JobRecord],
    opts: FigureOptions,
) -> Result<Vec<Figure>, ReportError> {
    let mut figs = Vec::new();
    let mut jobs: Vec<JobData> = Vec::new();
    for dir in dirs_with(run_dir, "episodes.parquet")? {
        jobs.push(read_job(&dir)?);
    }
    // Episode figures: first seed of each (scenario, cell).
    let mut seen = BTreeSet::new();
    for job in &jobs {
        if job.steps.is_empty() || !seen.insert((job.scenario.clone(), job.cell.clone())) {
            continue;
        }
        figs.extend(episode_figures(job, fig_dir, prefix, opts)?);
    }
    figs.extend(error_figures(&jobs, fig_dir, prefix, opts)?);
    figs.extend(leaderboard_figures(stats, fig_dir, prefix, opts)?);
    figs.extend(sweep_figures(stats, records, fig_dir, prefix, opts)?);
    figs.extend(curve_figures(run_dir, fig_dir, prefix, opts)?);
    Ok(figs)
}

/// The episodes of one job worth a figure: the `opts.trajectories` where Agent#1 acted
/// longest, the first with contact, and the sensor head's point cloud of the episode with the
/// most readings.
fn episode_figures(
    job: &JobData,
    fig_dir: &Path,
    prefix: &str,
    opts: FigureOptions,
) -> Result<Vec<Figure>, ReportError> {
    let mut figs = Vec::new();
    let Some(ctrl) = main_controller(job) else {
        return Ok(figs);
    };
    let (with_v, _) = variant_pair(job);
    let steps_of = |variant: &str, ep: usize| -> Vec<&StepRec> {
        job.steps
            .iter()
            .filter(|s| s.controller == ctrl && s.variant == variant && s.episode == ep)
            .collect()
    };
    let outlines: BTreeMap<usize, &Vec<ObstacleOutline>> = job
        .obstacles
        .iter()
        .flat_map(|f| f.episodes.iter().map(|e| (e.episode, &e.obstacles)))
        .collect();
    let mut cands: Vec<_> = job
        .episodes
        .iter()
        .filter(|e| {
            e.controller == ctrl && e.variant == with_v && outlines.contains_key(&e.episode)
        })
        .collect();
    cands.sort_by(|a, b| {
        b.agent1_steps
            .cmp(&a.agent1_steps)
            .then(a.episode.cmp(&b.episode))
    });
    let chosen = chosen_episodes(&cands, opts.trajectories);
    let cell = cell_title(&job.cell, &job.cell_label, &job.assignments);
    let section = job.scenario.clone();
    for ep in chosen {
        if let Some((fig, stem, caption)) = episode_figure(job, &ctrl, ep, prefix) {
            figs.push(save(&fig, fig_dir, &stem, &section, &caption, opts.png).map_err(io)?);
        }
    }
    let n_sensors = job.steps.first().map_or(0, |s| s.hits.len());
    if n_sensors > 0 {
        let best = cands
            .iter()
            .map(|e| {
                let n: usize = steps_of(&with_v, e.episode)
                    .iter()
                    .map(|s| s.hits.iter().flatten().count())
                    .sum();
                (n, std::cmp::Reverse(e.episode), e)
            })
            .max_by_key(|x| (x.0, x.1));
        if let Some((n, _, info)) = best.filter(|b| b.0 > 0) {
            let steps = steps_of(&with_v, info.episode);
            let fig = cloud_figure(
                job,
                &ctrl,
                &cell,
                info,
                &steps,
                outlines.get(&info.episode).copied(),
            );
            let stem = format!(
                "{prefix}{}-{}-cloud-ep{}",
                slug(&job.scenario),
                slug(&job.cell),
                info.episode
            );
            let caption = format!(
                "{}: obstacle points reported by each of the {n_sensors} head sensors in episode {} ({n} valid readings), over the TCP path and the true outline.",
                job.scenario, info.episode
            );
            figs.push(save(&fig, fig_dir, &stem, &section, &caption, opts.png).map_err(io)?);
        }
    }
    Ok(figs)
}

/// Of the candidate episodes (sorted by how long Agent#1 acted, longest first), the first `n`
/// and the first with contact.
fn chosen_episodes(cands: &[&EpisodeInfo], n: usize) -> Vec<usize> {
    let mut chosen: Vec<usize> = cands.iter().take(n).map(|e| e.episode).collect();
    if let Some(c) = cands
        .iter()
        .filter(|e| e.collision)
        .min_by_key(|e| e.episode)
    {
        if !chosen.contains(&c.episode) {
            chosen.push(c.episode);
        }
    }
    chosen
}

/// The sensor head's point cloud of episode `info` (its `steps`) of `job`.
fn cloud_figure(
    job: &JobData,
    ctrl: &str,
    cell: &str,
    info: &EpisodeInfo,
    steps: &[&StepRec],
    outlines: Option<&Vec<ObstacleOutline>>,
) -> CloudFigure {
    let n_sensors = job.steps.first().map_or(0, |s| s.hits.len());
    let hits = (0..n_sensors)
        .map(|i| {
            steps
                .iter()
                .filter_map(|s| s.hits.get(i).copied().flatten())
                .map(|p| (p[0] * 1e3, p[1] * 1e3))
                .collect()
        })
        .collect();
    CloudFigure {
        title: format!(
            "{} · {}episode {} · sensor head",
            job.scenario,
            if cell.is_empty() {
                String::new()
            } else {
                format!("{cell} · ")
            },
            info.episode
        ),
        controller: ctrl.to_string(),
        path: path_of(steps, info.start_m),
        hits,
        obstacles: outlines
            .map(|o| obstacle_draws(o, steps))
            .unwrap_or_default(),
        goal_mm: info.goal_m.map(|v| v * 1e3),
    }
}

/// The distribution of the final error per scenario: one box per cell, controller and
/// variant.
fn error_figures(
    jobs: &[JobData],
    fig_dir: &Path,
    prefix: &str,
    opts: FigureOptions,
) -> Result<Vec<Figure>, ReportError> {
    let mut figs = Vec::new();
    let mut by_scenario: BTreeMap<&str, GroupErrors> = BTreeMap::new();
    let mut cell_of: BTreeMap<String, String> = BTreeMap::new();
    for job in jobs {
        cell_of.insert(
            job.cell_label.clone(),
            cell_title(&job.cell, &job.cell_label, &job.assignments),
        );
        for e in &job.episodes {
            if e.controller == "straight_line" {
                continue;
            }
            by_scenario
                .entry(job.scenario.as_str())
                .or_default()
                .entry((
                    job.cell_label.clone(),
                    e.controller.clone(),
                    e.variant.clone(),
                ))
                .or_default()
                .push(e.e_m * 1e3);
        }
    }
    for (scenario, groups) in &by_scenario {
        let controllers: Vec<&String> = {
            let mut c: Vec<&String> = groups.keys().map(|k| &k.1).collect();
            c.sort();
            c.dedup();
            c
        };
        let boxes = groups
            .iter()
            .map(|((cell, ctrl, variant), e)| BoxGroup {
                label: {
                    let c = cell_of.get(cell).cloned().unwrap_or_default();
                    let c = if c.chars().count() > 60 {
                        format!("{}…", c.chars().take(59).collect::<String>())
                    } else {
                        c
                    };
                    format!(
                        "{}{ctrl} · {variant} (n={})",
                        if c.is_empty() {
                            String::new()
                        } else {
                            format!("{c} · ")
                        },
                        e.len()
                    )
                },
                color: controllers.iter().position(|c| *c == ctrl).unwrap_or(0),
                e_mm: e.clone(),
            })
            .collect();
        let fig = ErrorBoxFigure {
            title: format!("{scenario}: distribution of the final error"),
            groups: boxes,
        };
        let stem = format!("{prefix}{}-errors", slug(scenario));
        let caption = format!(
            "{scenario}: final error e of every episode per cell, controller and variant (the scripted straight line, e = 0 by construction, is left out)."
        );
        figs.push(save(&fig, fig_dir, &stem, scenario, &caption, opts.png).map_err(io)?);
    }
    Ok(figs)
}

/// Learning curves per (scenario, cell): every agent's reward and final distance.
fn curve_figures(
    run_dir: &Path,
    fig_dir: &Path,
    prefix: &str,
    opts: FigureOptions,
) -> Result<Vec<Figure>, ReportError> {
    let mut figs = Vec::new();
    let mut curves: BTreeMap<(String, String), Vec<AgentCurves>> = BTreeMap::new();
    for ((scenario, cell, agent), seeds) in read_train_curves(run_dir)? {
        curves
            .entry((scenario, cell))
            .or_default()
            .push(AgentCurves::new(&agent, &seeds));
    }
    for ((scenario, cell), agents) in curves {
        let fig = CurvesFigure {
            title: format!("{scenario} · {cell}: learning curves"),
            agents,
        };
        let stem = format!("{prefix}{}-{}-learning", slug(&scenario), slug(&cell));
        let caption = format!(
            "{scenario} ({cell}): episode reward and final distance to the goal against environment steps, per agent; lines are means across seeds, bands ±1 σ."
        );
        figs.push(save(&fig, fig_dir, &stem, &scenario, &caption, opts.png).map_err(io)?);
    }
    Ok(figs)
}

/// The trajectory figure of episode `ep` of `job` driven by `ctrl`, with its file stem and
/// caption; `None` when the job holds no such episode.
pub fn episode_figure(
    job: &JobData,
    ctrl: &str,
    ep: usize,
    prefix: &str,
) -> Option<(TrajectoryFigure, String, String)> {
    let (with_v, without_v) = variant_pair(job);
    let steps_of = |variant: &str| -> Vec<&StepRec> {
        job.steps
            .iter()
            .filter(|s| s.controller == ctrl && s.variant == variant && s.episode == ep)
            .collect()
    };
    let info = job
        .episodes
        .iter()
        .find(|e| e.controller == ctrl && e.variant == with_v && e.episode == ep)?;
    let with_steps = steps_of(&with_v);
    let without = without_v.as_ref().map(|v| {
        let e = job
            .episodes
            .iter()
            .find(|e| e.controller == ctrl && &e.variant == v && e.episode == ep)
            .map(|e| e.e_m * 1e3);
        (path_of(&steps_of(v), info.start_m), e)
    });
    let obstacles = job
        .obstacles
        .iter()
        .flat_map(|f| f.episodes.iter())
        .find(|e| e.episode == ep)
        .map(|o| obstacle_draws(&o.obstacles, &with_steps))
        .unwrap_or_default();
    let cell = cell_title(&job.cell, &job.cell_label, &job.assignments);
    let title = format!(
        "{} · {}episode {ep} · {ctrl}{}",
        job.scenario,
        if cell.is_empty() {
            String::new()
        } else {
            format!("{cell} · ")
        },
        if info.collision { " · contact" } else { "" }
    );
    let fig = TrajectoryFigure {
        title,
        controller: ctrl.to_string(),
        start_mm: info.start_m.map(|v| v * 1e3),
        goal_mm: info.goal_m.map(|v| v * 1e3),
        with: path_of(&with_steps, info.start_m),
        without: without.as_ref().map(|w| w.0.clone()),
        obstacles,
        e_mm: (info.e_m * 1e3, without.and_then(|w| w.1)),
    };
    let stem = format!(
        "{prefix}{}-{}-{}-traj-ep{ep}",
        slug(&job.scenario),
        slug(&job.cell),
        slug(ctrl)
    );
    let caption = format!(
        "{}{}: TCP path of episode {ep} ({ctrl}), coloured by the acting agent; {} Agent#1 steps, final e {:.2} mm{}. Top view: obstacle parts entirely above or below the heights the TCP visited are drawn lighter; a moving obstacle is dashed where it entered. Rows below: each coordinate against the step, goal dashed, the obstacle's extent shaded from the step it is present.",
        job.scenario,
        if cell.is_empty() { String::new() } else { format!(" ({cell})") },
        info.agent1_steps,
        info.e_m * 1e3,
        if info.collision { ", with a contact" } else { "" }
    );
    Some((fig, stem, caption))
}

/// `harness plot`: the trajectory figure of one episode of a run (first matching job; the
/// controller defaults to the one the report draws).
pub fn plot_episode(
    run_dir: &Path,
    scenario: Option<&str>,
    cell: Option<&str>,
    episode: usize,
    controller: Option<&str>,
    out: &Path,
) -> Result<Figure, ReportError> {
    for dir in dirs_with(run_dir, "episodes.parquet")? {
        let job = read_job(&dir)?;
        if scenario.is_some_and(|s| s != job.scenario) || cell.is_some_and(|c| c != job.cell) {
            continue;
        }
        if job.steps.is_empty() {
            continue;
        }
        let Some(ctrl) = controller
            .map(str::to_string)
            .or_else(|| main_controller(&job))
        else {
            continue;
        };
        if let Some((fig, stem, caption)) = episode_figure(&job, &ctrl, episode, "") {
            return save(&fig, out, &stem, &job.scenario, &caption, true).map_err(io);
        }
    }
    Err(ReportError::Io(format!(
        "{}: no recorded steps for episode {episode}{}{}{} (run the scenario with eval.record_steps = true)",
        run_dir.display(),
        scenario.map(|s| format!(" of scenario {s}")).unwrap_or_default(),
        cell.map(|c| format!(" in {c}")).unwrap_or_default(),
        controller.map(|c| format!(" with controller {c}")).unwrap_or_default(),
    )))
}

/// The (path, TOML value) assignments of a group's cell that are numeric sweep axes (grid and
/// zip; every assignment in records written before named cells), from the run's job records.
fn assignments_of(records: &[JobRecord], g: &GroupStats) -> Vec<(String, String)> {
    records
        .iter()
        .find(|r| r.scenario == g.key.scenario && r.cell == g.key.cell)
        .map(|r| {
            r.assignments
                .iter()
                .filter(|a| r.axes.as_ref().is_none_or(|axes| axes.contains(&a.path)))
                .map(|a| (a.path.clone(), a.value.clone()))
                .collect()
        })
        .unwrap_or_default()
}

/// Mean e and collision rate against each numeric cell parameter with two or more values.
/// The scenarios of these groups, in their order, each once.
fn scenarios_of(stats: &[GroupStats]) -> Vec<&str> {
    let mut scenarios: Vec<&str> = stats.iter().map(|g| g.key.scenario.as_str()).collect();
    scenarios.dedup();
    scenarios
}

fn sweep_figures(
    stats: &[GroupStats],
    records: &[JobRecord],
    fig_dir: &Path,
    prefix: &str,
    opts: FigureOptions,
) -> Result<Vec<Figure>, ReportError> {
    let mut figs = Vec::new();
    let scenarios = scenarios_of(stats);
    for scenario in scenarios {
        let groups: Vec<&GroupStats> = stats
            .iter()
            .filter(|g| g.key.scenario == scenario)
            .collect();
        let mut axes: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for g in &groups {
            for (k, v) in assignments_of(records, g) {
                axes.entry(k).or_default().insert(v);
            }
        }
        for (axis, values) in axes {
            if values.len() < 2 || values.iter().any(|v| v.parse::<f64>().is_err()) {
                continue;
            }
            let mut series: BTreeMap<String, Vec<SweepPoint>> = BTreeMap::new();
            for g in &groups {
                let a = assignments_of(records, g);
                let Some(x) = a
                    .iter()
                    .find(|(k, _)| *k == axis)
                    .and_then(|(_, v)| v.parse::<f64>().ok())
                else {
                    continue;
                };
                let others: Vec<String> = a
                    .iter()
                    .filter(|(k, _)| *k != axis)
                    .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
                    .collect();
                let label = format!(
                    "{} · {}{}",
                    g.key.controller,
                    g.key.variant,
                    if others.is_empty() {
                        String::new()
                    } else {
                        format!(" · {}", others.join(", "))
                    }
                );
                series.entry(label).or_default().push((
                    x,
                    g.e_mean_mm,
                    (g.e_ci95_lo_mm, g.e_ci95_hi_mm),
                    g.collision_rate,
                ));
            }
            let series: Vec<SweepSeries> = series
                .into_iter()
                .map(|(label, mut points)| {
                    points.sort_by(|a, b| a.0.total_cmp(&b.0));
                    SweepSeries { label, points }
                })
                .collect();
            let fig = SweepFigure {
                title: format!("{scenario}: metrics against {axis}"),
                parameter: axis.clone(),
                series,
            };
            let stem = format!("{prefix}{}-sweep-{}", slug(scenario), slug(&axis));
            let caption = format!("{scenario}: mean final error (95 % CI) and collision rate against the swept parameter {axis}.");
            figs.push(save(&fig, fig_dir, &stem, scenario, &caption, opts.png).map_err(io)?);
        }
    }
    Ok(figs)
}

/// Per scenario (pooled groups included) with the straight line among its controllers, the
/// leaderboard figure: every cell and controller's success and contacts with their intervals,
/// the same groups as the report's leaderboard tables.
fn leaderboard_figures(
    stats: &[GroupStats],
    fig_dir: &Path,
    prefix: &str,
    opts: FigureOptions,
) -> Result<Vec<Figure>, ReportError> {
    let mut figs = Vec::new();
    let scenarios = scenarios_of(stats);
    let mut controllers: Vec<&str> = stats.iter().map(|g| g.key.controller.as_str()).collect();
    controllers.sort();
    controllers.dedup();
    for scenario in scenarios {
        let with: Vec<&GroupStats> = stats
            .iter()
            .filter(|g| g.key.scenario == scenario && g.key.variant.has_obstacles())
            .collect();
        if !with.iter().any(|g| g.key.controller == "straight_line") {
            continue;
        }
        let mut cells: Vec<&str> = with.iter().map(|g| g.key.cell.as_str()).collect();
        cells.dedup();
        let rows: Vec<LeaderRow> = with
            .iter()
            .filter_map(|g| {
                // A grid cell reads better by its values than by its number.
                let cell = match g.key.cell_label.as_str() {
                    l if l.is_empty() || l.chars().count() > 40 => g.key.cell.as_str(),
                    l => l,
                };
                let label = match cells.len() {
                    1 => g.key.controller.clone(),
                    _ => format!("{cell} · {}", g.key.controller),
                };
                let color = controllers
                    .iter()
                    .position(|c| *c == g.key.controller)
                    .unwrap_or(0);
                LeaderRow::of(g, label, color)
            })
            .collect();
        let fig = LeaderboardFigure {
            title: format!("{scenario}: success and contacts"),
            rows,
        };
        let stem = format!("{prefix}{}-leaderboard", slug(scenario));
        let caption = format!(
            "{scenario}: per cell and controller, the episodes with the obstacle that end within 10 mm without a contact, and those with a contact, each with its Wilson 95 % interval."
        );
        figs.push(save(&fig, fig_dir, &stem, scenario, &caption, opts.png).map_err(io)?);
    }
    Ok(figs)
}
