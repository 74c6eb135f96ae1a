//! Per-episode and per-step rows of an eval job (`episodes.{csv,parquet}`,
//! `steps.{csv,parquet}`): metres, seconds, radians; one table each, written in both formats
//! from the same columns.

use crate::results::polars::prelude::{Column, DataFrame};
use serde::{Deserialize, Serialize};
use std::path::Path;

use super::io::{write_frame, ResultsError};

/// A value as it goes into a table column: the same number or string, an index as `u64`.
pub trait ColumnValue {
    /// The column's element type.
    type Out;
    /// The value in that type.
    fn column_value(&self) -> Self::Out;
}

macro_rules! column_value_as_is {
    ($($t:ty),*) => {$(
        impl ColumnValue for $t {
            type Out = $t;
            fn column_value(&self) -> $t {
                *self
            }
        }
    )*};
}
column_value_as_is!(f64, u64, u32, i64, bool);

impl ColumnValue for usize {
    type Out = u64;
    fn column_value(&self) -> u64 {
        *self as u64
    }
}

impl ColumnValue for super::Variant {
    type Out = &'static str;
    fn column_value(&self) -> &'static str {
        self.as_str()
    }
}

impl ColumnValue for String {
    type Out = String;
    fn column_value(&self) -> String {
        self.clone()
    }
}

/// Declares a row struct whose fields are its table's columns: the names, their order and
/// their types come from the struct alone, so the CSV and Parquet tables ([`Self::frame`]) and
/// the JSON (serde) cannot disagree with it.
macro_rules! table_row {
    ($(#[$m:meta])* pub struct $name:ident { $($(#[$fm:meta])* pub $field:ident : $ty:ty,)* }) => {
        $(#[$m])*
        pub struct $name { $($(#[$fm])* pub $field: $ty,)* }

        impl $name {
            /// The table's column names, in order: the fields' names.
            pub const COLUMNS: &'static [&'static str] = &[$(stringify!($field)),*];

            /// The table of `rows`, one column per field, in field order.
            pub fn frame(rows: &[Self]) -> Result<DataFrame, String> {
                DataFrame::new_infer_height(vec![$(
                    Column::new(
                        stringify!($field).into(),
                        rows.iter().map(|r| r.$field.column_value()).collect::<Vec<_>>(),
                    )
                ),*])
                .map_err(|e| e.to_string())
            }
        }
    };
}

table_row! {
/// One evaluation episode, as stored in `episodes.csv` and `episodes.parquet`: the columns are
/// these fields, in this order (metres, seconds; the unit ends each physical column's name).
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
    pub variant: super::Variant,
    /// Seed of the job.
    pub seed: u64,
    /// Episode id in the test set (0-based).
    pub episode: usize,
    /// Whether the episode had an obstacle.
    pub obstacle: bool,
    /// Start TCP position, x (m).
    pub start_x_m: f64,
    /// Start TCP position, y (m).
    pub start_y_m: f64,
    /// Start TCP position, z (m).
    pub start_z_m: f64,
    /// Goal, x (m).
    pub goal_x_m: f64,
    /// Goal, y (m).
    pub goal_y_m: f64,
    /// Goal, z (m).
    pub goal_z_m: f64,
    /// First obstacle's reference point, x (m); 0 without obstacle.
    pub obstacle_x_m: f64,
    /// First obstacle's reference point, y (m).
    pub obstacle_y_m: f64,
    /// First obstacle's reference point, z (m).
    pub obstacle_z_m: f64,
    /// Final TCP position, x (m).
    pub final_x_m: f64,
    /// Final TCP position, y (m).
    pub final_y_m: f64,
    /// Final TCP position, z (m).
    pub final_z_m: f64,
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
    /// Success: reached, no link–obstacle contact and no self-collision during the episode.
    pub success: bool,
    /// Any link–obstacle contact during the episode.
    pub collision: bool,
    /// Any contact of two of the arm's links with each other during the episode (pairs
    /// adjacent or touching at home are not checked).
    pub self_collision: bool,
    /// The first two links found touching each other, `link_a|link_b`; empty when none did.
    pub self_collision_links: String,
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
}

macro_rules! col {
    ($rows:expr, $name:expr, $f:expr) => {
        Column::new($name.into(), $rows.iter().map($f).collect::<Vec<_>>())
    };
}

/// Writes `episodes.parquet` and `episodes.csv` into `dir`.
pub fn write_episodes(dir: &Path, rows: &[EpisodeRow]) -> Result<(), ResultsError> {
    let path = dir.join("episodes.parquet");
    let mut df = EpisodeRow::frame(rows).map_err(|e| ResultsError::format(&path, e))?;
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
    /// Two of the arm's links touch each other after the step.
    pub self_contact: bool,
    /// Smallest link–obstacle distance (m).
    pub clearance_m: f64,
    /// Reward of the step.
    pub reward: f32,
    /// Agent that acted (1 or 2; 0 for single controllers).
    pub acting: u8,
    /// Obstacles present after the step.
    pub obstacles_present: u32,
    /// Which obstacles are present after the step: bit i = obstacle i of the episode (spec
    /// order; the first 64).
    pub obstacles_present_mask: u64,
}

/// The presence mask of the first `n` obstacles (of 64): what `obstacles_present_mask` holds
/// where only a count is known (a count-only backend, a run written before the column).
pub fn mask_of_first(n: usize) -> u64 {
    (0..n.min(64)).fold(0, |m, i| m | 1 << i)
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
pub type TaggedStep = (String, super::Variant, StepRow);

/// The step table: key columns, the step's values, and for a simulated head five columns per
/// sensor `i` — `s{i}_range_m`, `s{i}_status`, and the implied obstacle point `s{i}_hit_{x,y,z}_m`
/// (m; NaN when the reading is not valid).
pub fn steps_frame(job: &JobKey, steps: &[TaggedStep]) -> Result<DataFrame, String> {
    let n_head = steps.iter().map(|s| s.2.head.len()).max().unwrap_or(0);
    let mut cols = vec![
        col!(steps, "scenario", |_| job.scenario.to_string()),
        col!(steps, "cell", |_| job.cell.to_string()),
        col!(steps, "controller", |s| s.0.clone()),
        col!(steps, "variant", |s| s.1.as_str()),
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
        col!(steps, "tcp_x_m", |s| s.2.tcp_m[0]),
        col!(steps, "tcp_y_m", |s| s.2.tcp_m[1]),
        col!(steps, "tcp_z_m", |s| s.2.tcp_m[2]),
        col!(steps, "d_obs_m", |s| s.2.d_obs_m),
        col!(steps, "d_obs_truth_m", |s| s.2.d_obs_truth_m),
        col!(steps, "contact", |s| s.2.contact),
        col!(steps, "clearance_m", |s| s.2.clearance_m),
        col!(steps, "reward", |s| s.2.reward),
        col!(steps, "acting", |s| u32::from(s.2.acting)),
        col!(steps, "obstacles_present", |s| s.2.obstacles_present),
        col!(steps, "obstacles_present_mask", |s| s
            .2
            .obstacles_present_mask),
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
            cols.push(col!(steps, format!("s{i}_hit_{axis}_m"), |s| point(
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

/// An episode row for tests: every number 0, every flag false, the variant `with_obstacle`,
/// the other strings `x`, and the given controller and final error `e_m` (m).
#[cfg(test)]
pub(crate) fn test_row(controller: &str, e_m: f64) -> EpisodeRow {
    let mut v = serde_json::Map::new();
    for name in EpisodeRow::COLUMNS {
        v.insert(name.to_string(), serde_json::json!(0));
    }
    for name in ["scenario", "cell", "cell_label"] {
        v.insert(name.into(), serde_json::json!("x"));
    }
    v.insert("controller".into(), serde_json::json!(controller));
    v.insert("variant".into(), serde_json::json!("with_obstacle"));
    for name in [
        "obstacle",
        "reached",
        "success",
        "collision",
        "self_collision",
        "diverged",
    ] {
        v.insert(name.into(), serde_json::json!(false));
    }
    v.insert("self_collision_links".into(), serde_json::json!(""));
    v.insert("e_m".into(), serde_json::json!(e_m));
    serde_json::from_value(serde_json::Value::Object(v)).expect("every column is set")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row() -> EpisodeRow {
        test_row("x", 0.004)
    }

    #[test]
    fn the_episode_table_json_and_struct_name_the_same_columns_in_the_same_order() {
        let r = row();
        let df = EpisodeRow::frame(&[r.clone(), r.clone()]).unwrap();
        let names: Vec<&str> = df.get_column_names().iter().map(|n| n.as_str()).collect();
        assert_eq!(names, EpisodeRow::COLUMNS);
        let json = serde_json::to_value(&r).unwrap();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        assert_eq!(keys, EpisodeRow::COLUMNS);
        assert_eq!(df.height(), 2);
        assert_eq!(df.column("e_m").unwrap().f64().unwrap().get(0), Some(0.004));
    }

    #[test]
    fn every_float_column_of_the_episode_table_ends_in_its_unit() {
        let df = EpisodeRow::frame(&[row()]).unwrap();
        for c in df.columns() {
            if c.dtype().is_float() {
                let name = c.name().as_str();
                assert!(
                    name.ends_with("_m") || name.ends_with("_s"),
                    "float column {name} does not end in _m or _s"
                );
            }
        }
    }
}
