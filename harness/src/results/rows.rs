//! Per-episode and per-step rows of an eval job (`episodes.{csv,parquet}`,
//! `steps.{csv,parquet}`): metres, seconds, radians; one table each, written in both formats
//! from the same columns.

use polars::prelude::{Column, DataFrame};
use serde::{Deserialize, Serialize};
use std::path::Path;

use super::io::{write_frame, ResultsError};

/// One evaluation episode, as stored in `episodes.csv` (metres, seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Scenario name.
    pub scenario: String,
    /// Cell id (`cell-<k>`).
    pub cell: String,
    /// Cell assignments, `path=value,…` (TOML values; empty for the single default cell).
    pub cell_label: String,
    /// Controller, as in `eval.controllers`.
    pub controller: String,
    /// `as_given`, `with_obstacle` or `without_obstacle`.
    pub variant: String,
    /// Seed of the job.
    pub seed: u64,
    /// Episode id in the test set (0-based).
    pub episode: usize,
    /// Whether the episode had an obstacle.
    pub obstacle: bool,
    /// Start TCP position, x (m).
    pub start_x: f64,
    /// Start TCP position, y (m).
    pub start_y: f64,
    /// Start TCP position, z (m).
    pub start_z: f64,
    /// Goal, x (m).
    pub goal_x: f64,
    /// Goal, y (m).
    pub goal_y: f64,
    /// Goal, z (m).
    pub goal_z: f64,
    /// First obstacle's reference point, x (m); 0 without obstacle.
    pub obstacle_x: f64,
    /// First obstacle's reference point, y (m).
    pub obstacle_y: f64,
    /// First obstacle's reference point, z (m).
    pub obstacle_z: f64,
    /// Final TCP position, x (m).
    pub final_x: f64,
    /// Final TCP position, y (m).
    pub final_y: f64,
    /// Final TCP position, z (m).
    pub final_z: f64,
    /// Final error e = ‖p_T − g‖ (m).
    pub e_m: f64,
    /// |Δx| at the end (m).
    pub ex_m: f64,
    /// |Δy| at the end (m).
    pub ey_m: f64,
    /// |Δz| at the end (m).
    pub ez_m: f64,
    /// e < [`super::SUCCESS_M`], contact or not.
    pub reached: bool,
    /// Success: reached and no link–obstacle contact during the episode.
    pub success: bool,
    /// Any link–obstacle contact during the episode.
    pub collision: bool,
    /// Smallest link–obstacle distance (m).
    pub min_clearance_m: f64,
    /// Smallest ground-truth TCP–obstacle distance `d_obs` (m).
    pub min_d_obs_m: f64,
    /// TCP path length (m).
    pub path_length_m: f64,
    /// Control steps run.
    pub steps: u32,
    /// The simulation diverged (non-finite state); the episode ended early.
    pub diverged: bool,
    /// Steps taken by Agent#1 (two-agent controllers; else 0).
    pub agent1_steps: u32,
    /// Steps taken by Agent#2 (two-agent controllers; else 0).
    pub agent2_steps: u32,
    /// Mean distance of the TCP from the start–goal line (m).
    pub mean_d_tr_m: f64,
    /// First step within 10 mm of the goal; −1 when never.
    pub steps_to_goal: i64,
    /// Step at which the first obstacle appeared (0 = from the start); −1 when none did.
    pub first_appeared_step: i64,
    /// Obstacles of the episode that never appeared.
    pub never_appeared: u32,
    /// Wall time of the episode (s).
    pub wall_s: f64,
}

macro_rules! col {
    ($rows:expr, $name:expr, $f:expr) => {
        Column::new($name.into(), $rows.iter().map($f).collect::<Vec<_>>())
    };
}

/// The episode table (the columns of [`EpisodeRow`], in field order).
pub fn episodes_frame(rows: &[EpisodeRow]) -> Result<DataFrame, String> {
    DataFrame::new_infer_height(vec![
        col!(rows, "scenario", |r| r.scenario.clone()),
        col!(rows, "cell", |r| r.cell.clone()),
        col!(rows, "cell_label", |r| r.cell_label.clone()),
        col!(rows, "controller", |r| r.controller.clone()),
        col!(rows, "variant", |r| r.variant.clone()),
        col!(rows, "seed", |r| r.seed),
        col!(rows, "episode", |r| r.episode as u64),
        col!(rows, "obstacle", |r| r.obstacle),
        col!(rows, "start_x", |r| r.start_x),
        col!(rows, "start_y", |r| r.start_y),
        col!(rows, "start_z", |r| r.start_z),
        col!(rows, "goal_x", |r| r.goal_x),
        col!(rows, "goal_y", |r| r.goal_y),
        col!(rows, "goal_z", |r| r.goal_z),
        col!(rows, "obstacle_x", |r| r.obstacle_x),
        col!(rows, "obstacle_y", |r| r.obstacle_y),
        col!(rows, "obstacle_z", |r| r.obstacle_z),
        col!(rows, "final_x", |r| r.final_x),
        col!(rows, "final_y", |r| r.final_y),
        col!(rows, "final_z", |r| r.final_z),
        col!(rows, "e_m", |r| r.e_m),
        col!(rows, "ex_m", |r| r.ex_m),
        col!(rows, "ey_m", |r| r.ey_m),
        col!(rows, "ez_m", |r| r.ez_m),
        col!(rows, "reached", |r| r.reached),
        col!(rows, "success", |r| r.success),
        col!(rows, "collision", |r| r.collision),
        col!(rows, "min_clearance_m", |r| r.min_clearance_m),
        col!(rows, "min_d_obs_m", |r| r.min_d_obs_m),
        col!(rows, "path_length_m", |r| r.path_length_m),
        col!(rows, "steps", |r| r.steps),
        col!(rows, "diverged", |r| r.diverged),
        col!(rows, "agent1_steps", |r| r.agent1_steps),
        col!(rows, "agent2_steps", |r| r.agent2_steps),
        col!(rows, "mean_d_tr_m", |r| r.mean_d_tr_m),
        col!(rows, "steps_to_goal", |r| r.steps_to_goal),
        col!(rows, "first_appeared_step", |r| r.first_appeared_step),
        col!(rows, "never_appeared", |r| r.never_appeared),
        col!(rows, "wall_s", |r| r.wall_s),
    ])
    .map_err(|e| e.to_string())
}

/// Writes `episodes.parquet` and `episodes.csv` into `dir`.
pub fn write_episodes(dir: &Path, rows: &[EpisodeRow]) -> Result<(), ResultsError> {
    let path = dir.join("episodes.parquet");
    let mut df = episodes_frame(rows).map_err(|e| ResultsError::format(&path, e))?;
    write_frame(&path, &mut df)?;
    write_frame(&dir.join("episodes.csv"), &mut df)
}

/// One reading of the sensor head as recorded with a step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadReading {
    /// Range (m).
    pub range_m: f64,
    /// VL53L1X range status (0 = valid).
    pub status: u8,
    /// The obstacle point the reading implies (m, base frame).
    pub point_m: [f64; 3],
}

/// One recorded step of an evaluation episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepRow {
    /// Episode id in the test set.
    pub episode: usize,
    /// Step index after the action (1-based).
    pub t: u32,
    /// Time at the end of the step (s): `t × env.control.control_dt_s`.
    pub time_s: f64,
    /// Action the controller gave (normalised, [-1, 1] per axis before clamping).
    pub action: [f32; 3],
    /// TCP displacement commanded by the action (m): the clamped action × `max_step_m`,
    /// after the workspace clip (the target minus the TCP before the step).
    pub command_m: [f64; 3],
    /// Joint angles after the step (rad), joint 1 first.
    pub q_rad: Vec<f64>,
    /// TCP position after the step (m).
    pub tcp_m: [f64; 3],
    /// `d_obs` the controller saw (m), from `observation.d_obs_source`.
    pub d_obs_m: f64,
    /// Ground-truth `d_obs` (m).
    pub d_obs_truth_m: f64,
    /// The sensor head's held readings; empty without a head.
    pub head: Vec<HeadReading>,
    /// Any link contact after the step.
    pub contact: bool,
    /// Smallest link–obstacle distance (m).
    pub min_link_dist_m: f64,
    /// Reward of the step.
    pub reward: f32,
    /// Agent that acted (1 or 2; 0 for single controllers).
    pub acting: u8,
    /// Obstacles present after the step.
    pub obstacles_present: u32,
}

/// What identifies the steps of one job: scenario, cell id and seed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobKey<'a> {
    /// Scenario name.
    pub scenario: &'a str,
    /// Cell id.
    pub cell: &'a str,
    /// Seed.
    pub seed: u64,
}

/// A step with the controller and variant it belongs to.
pub type TaggedStep = (String, String, StepRow);

/// The step table: key columns, the step's values, and for a simulated head five columns per
/// sensor `i` — `s{i}_range_m`, `s{i}_status`, and the implied obstacle point `s{i}_hit_{x,y,z}`
/// (m; NaN when the reading is not valid).
pub fn steps_frame(job: &JobKey, steps: &[TaggedStep]) -> Result<DataFrame, String> {
    let n_head = steps.iter().map(|s| s.2.head.len()).max().unwrap_or(0);
    let mut cols = vec![
        col!(steps, "scenario", |_| job.scenario.to_string()),
        col!(steps, "cell", |_| job.cell.to_string()),
        col!(steps, "controller", |s| s.0.clone()),
        col!(steps, "variant", |s| s.1.clone()),
        col!(steps, "seed", |_| job.seed),
        col!(steps, "episode", |s| s.2.episode as u64),
        col!(steps, "t", |s| s.2.t),
        col!(steps, "time_s", |s| s.2.time_s),
        col!(steps, "action_x", |s| s.2.action[0]),
        col!(steps, "action_y", |s| s.2.action[1]),
        col!(steps, "action_z", |s| s.2.action[2]),
        col!(steps, "command_x_m", |s| s.2.command_m[0]),
        col!(steps, "command_y_m", |s| s.2.command_m[1]),
        col!(steps, "command_z_m", |s| s.2.command_m[2]),
        col!(steps, "tcp_x", |s| s.2.tcp_m[0]),
        col!(steps, "tcp_y", |s| s.2.tcp_m[1]),
        col!(steps, "tcp_z", |s| s.2.tcp_m[2]),
        col!(steps, "d_obs_m", |s| s.2.d_obs_m),
        col!(steps, "d_obs_truth_m", |s| s.2.d_obs_truth_m),
        col!(steps, "contact", |s| s.2.contact),
        col!(steps, "min_link_dist_m", |s| s.2.min_link_dist_m),
        col!(steps, "reward", |s| s.2.reward),
        col!(steps, "acting", |s| u32::from(s.2.acting)),
        col!(steps, "obstacles_present", |s| s.2.obstacles_present),
    ];
    let n_q = steps.iter().map(|s| s.2.q_rad.len()).max().unwrap_or(0);
    for j in 0..n_q {
        cols.push(col!(steps, format!("q{}_rad", j + 1), |s| s
            .2
            .q_rad
            .get(j)
            .copied()
            .unwrap_or(f64::NAN)));
    }
    let none = HeadReading {
        range_m: f64::NAN,
        status: 255,
        point_m: [f64::NAN; 3],
    };
    let head = |r: &StepRow, i: usize| r.head.get(i).copied().unwrap_or(none);
    let point = |r: &StepRow, i: usize, k: usize| {
        let h = head(r, i);
        if h.status == 0 {
            h.point_m[k]
        } else {
            f64::NAN
        }
    };
    for i in 0..n_head {
        cols.push(col!(steps, format!("s{i}_range_m"), |s| head(&s.2, i).range_m));
        cols.push(col!(steps, format!("s{i}_status"), |s| u32::from(
            head(&s.2, i).status
        )));
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            cols.push(col!(steps, format!("s{i}_hit_{axis}"), |s| point(
                &s.2, i, k
            )));
        }
    }
    DataFrame::new_infer_height(cols).map_err(|e| e.to_string())
}

/// Writes `steps.parquet` and `steps.csv` into `dir`.
pub fn write_steps(dir: &Path, job: &JobKey, steps: &[TaggedStep]) -> Result<(), ResultsError> {
    let path = dir.join("steps.parquet");
    let mut df = steps_frame(job, steps).map_err(|e| ResultsError::format(&path, e))?;
    write_frame(&path, &mut df)?;
    write_frame(&dir.join("steps.csv"), &mut df)
}

/// One row of `progress-<agent>.csv`: a training job's logging interval
/// (`agents.NAME.train.log_every` steps), written while the job runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProgressRow {
    /// Environment steps at the end of the interval.
    pub step: u64,
    /// Episodes finished in the interval.
    pub episodes: u64,
    /// Mean undiscounted return of those episodes (NaN when none finished).
    pub episode_reward: f64,
    /// Mean final distance of those episodes to their goal (m).
    pub final_distance_m: f64,
    /// Share of those episodes that ended within [`super::SUCCESS_M`] of the goal (training
    /// does not count contacts here: reaching, not success).
    pub reached_rate: f64,
    /// Mean critic loss of the interval's updates.
    pub critic_loss: f64,
    /// Mean actor loss (−Q of the actor's actions).
    pub actor_loss: f64,
    /// Mean Q(s, a) over the sampled batches.
    pub q_mean: f64,
    /// Gradient updates in the interval.
    pub updates: u64,
    /// Wall time since the job started (s).
    pub wall_s: f64,
    /// Environment steps per second over the interval (steps/s, updates included).
    pub steps_per_s: f64,
}

/// Writes `progress-<agent>.csv` (the rows so far) into `dir`, atomically.
pub fn write_progress(dir: &Path, agent: &str, rows: &[ProgressRow]) -> Result<(), ResultsError> {
    let path = dir.join(format!("progress-{agent}.csv"));
    let mut df = super::io::records_frame(rows).map_err(|e| ResultsError::format(&path, e))?;
    write_frame(&path, &mut df)
}
