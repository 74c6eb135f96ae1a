//! An eval job: every controller of `eval.controllers` built by the scenario, run on the
//! job's episodes (with and without the obstacle where asked), and the episode rows, step
//! rows and obstacle outlines written into the job's folder.

use std::sync::Arc;

use super::{Job, Progress};
use crate::backend::{self, Backend, BackendKind};
use crate::config::{home_and_tool, load_robot, EnvConfig};
use crate::control;
use crate::env::{EpisodeSpec, ReachAvoidEnv};
use crate::eval::{evaluate_observed, EpisodeResult};
use crate::results::io::write_json;
use crate::results::obstacles::{EpisodeObstacles, Footprint, ObstacleOutline, ObstaclesFile};
use crate::results::record::choose_headline;
use crate::results::rows::{write_episodes, write_steps, EpisodeRow, JobKey, StepRow, TaggedStep};
use crate::results::{ResultsError, Variant, SUCCESS_M};
use agents::seed::derive_seed;

/// One line on the headline system with the obstacle (`report.headline`, else the rule of
/// [`choose_headline`], else the first controller): what a user waiting on a sweep wants to see
/// first.
fn headline_note(rows: &[EpisodeRow], named: Option<&str>) -> Option<String> {
    let with: Vec<&str> = rows
        .iter()
        .filter(|r| r.variant.has_obstacles())
        .map(|r| r.controller.as_str())
        .collect();
    let c = match choose_headline(&with, named) {
        Some(name) => rows
            .iter()
            .find(|r| r.controller == name && r.variant.has_obstacles())?,
        None => rows.first()?,
    };
    let e: Vec<f64> = rows
        .iter()
        .filter(|r| r.controller == c.controller && r.variant == c.variant)
        .map(|r| r.e_m * 1e3)
        .collect();
    let (mean, sd) = crate::stats::mean_std(&e);
    let max = e.iter().copied().fold(0.0, f64::max);
    let hits = rows
        .iter()
        .filter(|r| r.controller == c.controller && r.variant == c.variant && r.collision)
        .count();
    Some(format!(
        "{}: e {mean:.2} ± {sd:.2} mm, max {max:.2} mm, {hits}/{} with contact",
        c.controller,
        e.len()
    ))
}

/// Evaluates every controller of `job`'s scenario on its episodes and writes the results.
pub(super) fn run_eval(job: &Job, progress: &dyn Progress) -> Result<Option<String>, String> {
    let sc = &job.scenario;
    let mut status = Status {
        job: job.name(),
        progress,
        last: std::time::Instant::now(),
    };
    let episodes = sc.episodes(&job.file).map_err(|e| e.to_string())?;
    let variants = variants(sc.eval.without_obstacle, &episodes);
    let mut rows = Vec::new();
    let mut steps = Vec::new();
    let mut hardware: Option<Box<dyn Backend>> = None;
    for (k, controller) in sc.eval.controllers.iter().enumerate() {
        let feed = control::rrt_connect::EpisodeFeed::default();
        let seed = derive_seed(&[
            &sc.name,
            &job.cell.stream(),
            &job.seed.to_string(),
            "controller",
        ]);
        let mut ctrl = sc.controller(&job.file, &job.dir, controller, &feed, seed)?;
        let env_cfg = EnvConfig {
            observation: controller.observation_for(&sc.env.observation),
            ..sc.env.clone()
        };
        let controller = sc.controller_label(controller);
        for (variant, eps) in &variants {
            let mut st = Vec::new();
            let rec = sc.eval.record_steps.then_some(&mut st);
            let mut finished = |n: usize| {
                status.tell(|| {
                    format!(
                        "controller {}/{} {controller}, {variant}: episode {n}/{}",
                        k + 1,
                        sc.eval.controllers.len(),
                        eps.len()
                    )
                })
            };
            let pass = Pass {
                job,
                env: &env_cfg,
                episodes: eps,
                feed: &feed,
            };
            let res = pass.run(ctrl.as_mut(), rec, &mut finished, &mut hardware)?;
            for r in &res {
                rows.push(episode_row(job, &controller, *variant, &eps[r.id], r));
            }
            for s in st {
                steps.push((controller.clone(), *variant, s));
            }
        }
    }
    if let Some(mut b) = hardware {
        b.stop().map_err(|e| e.to_string())?;
    }
    write_results(job, &episodes, &rows, &steps).map_err(|e| e.to_string())?;
    Ok(headline_note(&rows, job.report_spec().headline.as_deref()))
}

/// The passes over the episodes: with and without the obstacles (`eval.without_obstacle`),
/// else the episodes as given.
fn variants(without_obstacle: bool, episodes: &[EpisodeSpec]) -> Vec<(Variant, Vec<EpisodeSpec>)> {
    if !without_obstacle {
        return vec![(Variant::AsGiven, episodes.to_vec())];
    }
    let free = episodes
        .iter()
        .map(|e| EpisodeSpec {
            obstacles: vec![],
            ..e.clone()
        })
        .collect();
    vec![
        (Variant::WithObstacle, episodes.to_vec()),
        (Variant::WithoutObstacle, free),
    ]
}

/// Where a running eval job tells the sweep's display how far it is, at most once per
/// `status_every`.
struct Status<'a> {
    job: String,
    progress: &'a dyn Progress,
    last: std::time::Instant,
}

impl Status<'_> {
    fn tell(&mut self, line: impl FnOnce() -> String) {
        if self.last.elapsed() >= self.progress.status_every() {
            self.last = std::time::Instant::now();
            self.progress.job_status(&self.job, &line());
        }
    }
}

/// One controller's pass over one variant of the episodes.
struct Pass<'a> {
    job: &'a Job,
    /// The environment with the controller's observation.
    env: &'a EnvConfig,
    episodes: &'a [EpisodeSpec],
    /// Where a planner learns each episode before it starts.
    feed: &'a control::rrt_connect::EpisodeFeed,
}

impl Pass<'_> {
    /// Runs the pass in the simulator or on the scenario's backend; one hardware session
    /// serves the whole job (`hardware`), because a real controller's program runs once.
    fn run(
        &self,
        ctrl: &mut dyn control::Policy,
        rec: Option<&mut Vec<StepRow>>,
        finished: &mut dyn FnMut(usize),
        hardware: &mut Option<Box<dyn Backend>>,
    ) -> Result<Vec<EpisodeResult>, String> {
        let (sc, seed) = (&self.job.scenario, self.job.seed);
        if sc.backend.kind == BackendKind::Sim {
            let mut env = ReachAvoidEnv::new(self.env.clone(), seed).map_err(|e| e.to_string())?;
            return self.on(&mut env, ctrl, rec, finished);
        }
        // Reseeded per pass so each pass sees the noise a fresh session would.
        let model = Arc::new(load_robot(&sc.env.robot).map_err(|e| e.to_string())?);
        let backend = match hardware.take() {
            Some(mut b) => {
                b.reseed(seed).map_err(|e| e.to_string())?;
                b
            }
            None => {
                let (home, _) = home_and_tool(&sc.env, &model).map_err(|e| e.to_string())?;
                backend::build(&sc.backend, &sc.env, Arc::clone(&model), &home, seed)
                    .map_err(|e| e.to_string())?
            }
        };
        let mut env = ReachAvoidEnv::with_backend(self.env.clone(), model, backend, seed)
            .map_err(|e| e.to_string())?;
        let r = self.on(&mut env, ctrl, rec, finished);
        *hardware = Some(env.into_backend());
        r
    }

    /// The pass on `env`: the one episode loop ([`evaluate_observed`]).
    fn on<B: Backend>(
        &self,
        env: &mut ReachAvoidEnv<B>,
        ctrl: &mut dyn control::Policy,
        rec: Option<&mut Vec<StepRow>>,
        finished: &mut dyn FnMut(usize),
    ) -> Result<Vec<EpisodeResult>, String> {
        evaluate_observed(env, self.episodes, ctrl, rec, Some(self.feed), finished)
            .map_err(|e| e.to_string())
    }
}

/// What `robot.json` says of `model`.
fn robot_record(model: &crate::sim::robot::RobotModel) -> crate::results::record::RobotRecord {
    let mut checked: Vec<[String; 2]> = Vec::new();
    for &[i, j] in &model.self_pairs {
        let links = [model.shapes[i].link.clone(), model.shapes[j].link.clone()];
        if !checked.contains(&links) {
            checked.push(links);
        }
    }
    crate::results::record::RobotRecord {
        robot: model.name.clone(),
        joints: model.joints.iter().map(|j| j.name.clone()).collect(),
        held_joints: model.held_joints.clone(),
        colliders: model.shapes.len(),
        self_collision_checked: checked,
        self_collision_unchecked: model
            .self_excluded
            .iter()
            .map(|e| crate::results::record::UncheckedPair {
                links: e.links.clone(),
                reason: e.reason.clone(),
            })
            .collect(),
    }
}

/// Writes an eval job's episode rows, the obstacles' outlines, the arm's record and
/// (`eval.record_steps`) its
/// step rows and the scene a replay draws into the job's folder.
fn write_results(
    job: &Job,
    episodes: &[EpisodeSpec],
    rows: &[EpisodeRow],
    steps: &[TaggedStep],
) -> Result<(), ResultsError> {
    let sc = &job.scenario;
    write_episodes(&job.dir, rows)?;
    let outlines = obstacles_file(
        episodes,
        sc.env.control.control_dt_s,
        sc.env.episode.max_steps,
    );
    write_json(&job.dir.join("obstacles.json"), &outlines)?;
    let model = load_robot(&sc.env.robot).map_err(|e| ResultsError::format(&job.dir, e))?;
    write_json(&job.dir.join("robot.json"), &robot_record(&model))?;
    if sc.eval.record_steps {
        let scene = super::scene::scene_file(
            &model,
            Some(&sc.env.sensor_head),
            episodes,
            sc.env.control.control_dt_s,
        )
        .map_err(|e| ResultsError::format(&job.dir.join("scene.json"), e))?;
        // One line: the episodes' obstacles make a benchmark job's scene long when indented.
        let path = job.dir.join("scene.json");
        let text = serde_json::to_string(&scene).map_err(|e| ResultsError::format(&path, e))?;
        crate::results::write_atomic(&path, text)?;
        let key = JobKey {
            scenario: &sc.name,
            cell: &job.cell.id,
            seed: job.seed,
        };
        write_steps(&job.dir, &key, steps)?;
    }
    Ok(())
}

/// The result row of one evaluated episode.
fn episode_row(
    job: &Job,
    controller: &str,
    variant: Variant,
    ep: &EpisodeSpec,
    r: &EpisodeResult,
) -> EpisodeRow {
    let o = ep.obstacles.first().map_or([0.0; 3], |o| o.position_m);
    EpisodeRow {
        scenario: job.scenario.name.clone(),
        cell: job.cell.id.clone(),
        cell_label: job.cell.label.clone(),
        controller: controller.into(),
        variant,
        seed: job.seed,
        episode: r.id,
        obstacle: r.obstacle,
        start_x_m: ep.start_m[0],
        start_y_m: ep.start_m[1],
        start_z_m: ep.start_m[2],
        goal_x_m: ep.goal_m[0],
        goal_y_m: ep.goal_m[1],
        goal_z_m: ep.goal_m[2],
        obstacle_x_m: o[0],
        obstacle_y_m: o[1],
        obstacle_z_m: o[2],
        final_x_m: r.final_tcp_m[0],
        final_y_m: r.final_tcp_m[1],
        final_z_m: r.final_tcp_m[2],
        e_m: r.final_error_m,
        ex_m: r.final_offset_m[0].abs(),
        ey_m: r.final_offset_m[1].abs(),
        ez_m: r.final_offset_m[2].abs(),
        reached: r.final_error_m < SUCCESS_M,
        success: r.final_error_m < SUCCESS_M && !r.contact && r.self_collision.is_none(),
        collision: r.contact,
        self_collision: r.self_collision.is_some(),
        self_collision_links: r
            .self_collision
            .as_ref()
            .map_or(String::new(), |l| l.join("|")),
        min_clearance_m: r.min_clearance_m,
        min_d_obs_m: r.min_d_obs_m,
        path_length_m: r.path_length_m,
        steps: r.steps,
        diverged: r.diverged,
        agent1_steps: r.agent_steps[0],
        agent2_steps: r.agent_steps[1],
        mean_d_tr_m: r.mean_d_tr_m,
        steps_to_goal: r.steps_to_goal.map_or(-1, i64::from),
        first_appeared_step: r.appeared_steps.first().map_or(-1, |&t| i64::from(t)),
        never_appeared: r.never_appeared,
        wall_s: r.wall_s,
    }
}

/// The top-view outlines of every episode's obstacles where they enter and at the end
/// (control period `dt_s`, `max_steps` steps).
fn obstacles_file(episodes: &[EpisodeSpec], dt_s: f64, max_steps: u32) -> ObstaclesFile {
    let outline = |parts: Vec<crate::sim::obstacle::PartFootprint>| -> Vec<Footprint> {
        parts
            .into_iter()
            .map(|p| Footprint {
                xy_m: p.xy_m,
                z_m: p.z_m,
            })
            .collect()
    };
    ObstaclesFile {
        episodes: episodes
            .iter()
            .enumerate()
            .filter(|(_, e)| !e.obstacles.is_empty())
            .map(|(id, e)| EpisodeObstacles {
                episode: id,
                obstacles: e
                    .obstacles
                    .iter()
                    .map(|o| {
                        let moving = o.move_steps.unwrap_or(max_steps).min(max_steps);
                        ObstacleOutline {
                            kind: o.shape.kind_name().into(),
                            appear_step: o.appear_step,
                            appear_after: o.appear_after,
                            start: outline(o.footprint_xy(0.0, 48)),
                            end: outline(o.footprint_xy(f64::from(moving) * dt_s, 48)),
                        }
                    })
                    .collect(),
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::results::rows::test_row as row;

    /// Regression: the sweep's status line took the first `agent:` row where the scenario's
    /// `report.headline` named a system.
    #[test]
    fn the_status_line_shows_the_controller_report_headline_names() {
        let rows = [row("agent:x", 0.02), row("suite", 0.001)];
        let note = headline_note(&rows, Some("suite")).unwrap();
        assert!(note.starts_with("suite: e 1.00 ± 0.00 mm"), "{note}");
        let note = headline_note(&rows, None).unwrap();
        assert!(note.starts_with("agent:x: e 20.00"), "{note}");
    }
}
