//! Result files of a job: per-episode and per-step rows (SI units), written atomically.

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::Job;
use crate::env::EpisodeSpec;
use crate::eval::{EpisodeResult, StepRow};
use crate::sim::obstacle::PartFootprint;

/// Writes `data` to `path` through a temporary file and a rename, so that readers never see a
/// partial file.
pub fn write_atomic(path: &Path, data: &str) -> Result<(), String> {
    write_atomic_bytes(path, data.as_bytes())
}

/// Byte version of [`write_atomic`].
pub fn write_atomic_bytes(path: &Path, data: &[u8]) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    // A temp name unique per process and call: jobs sharing a directory (the train jobs of one
    // seed) write the same file names concurrently.
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_extension(format!(
        "{}.{}-{n}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        std::process::id()
    ));
    std::fs::write(&tmp, data).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// One evaluation episode, as stored in `episodes.csv` (metres, seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Scenario name.
    pub scenario: String,
    /// Cell id.
    pub cell: String,
    /// Cell assignments.
    pub cell_label: String,
    /// Controller (`straight_line`, `agent:<name>`).
    pub controller: String,
    /// `as_given`, `with_obstacle` or `without_obstacle`.
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// Episode id in the test set.
    pub episode: usize,
    /// Whether the episode had an obstacle.
    pub obstacle: bool,
    /// Start (m).
    pub start_x: f64,
    /// Start (m).
    pub start_y: f64,
    /// Start (m).
    pub start_z: f64,
    /// Goal (m).
    pub goal_x: f64,
    /// Goal (m).
    pub goal_y: f64,
    /// Goal (m).
    pub goal_z: f64,
    /// Obstacle reference point (m); 0 without obstacle.
    pub obstacle_x: f64,
    /// Obstacle reference point (m).
    pub obstacle_y: f64,
    /// Obstacle reference point (m).
    pub obstacle_z: f64,
    /// Final TCP (m).
    pub final_x: f64,
    /// Final TCP (m).
    pub final_y: f64,
    /// Final TCP (m).
    pub final_z: f64,
    /// Final error e (m).
    pub e_m: f64,
    /// |Δx| at the end (m).
    pub ex_m: f64,
    /// |Δy| at the end (m).
    pub ey_m: f64,
    /// |Δz| at the end (m).
    pub ez_m: f64,
    /// e < 10 mm.
    pub success: bool,
    /// Any link contact.
    pub collision: bool,
    /// Smallest link–obstacle distance (m).
    pub min_clearance_m: f64,
    /// Smallest TCP–obstacle distance (m).
    pub min_d_obs_m: f64,
    /// TCP path length (m).
    pub path_length_m: f64,
    /// Steps run.
    pub steps: u32,
    /// Simulation diverged.
    pub diverged: bool,
    /// Steps taken by Agent#1 (two-agent controllers; else 0).
    pub agent1_steps: u32,
    /// Steps taken by Agent#2 (two-agent controllers; else 0).
    pub agent2_steps: u32,
    /// Mean distance of the TCP from the start–goal line (m).
    pub mean_d_tr_m: f64,
    /// First step within 10 mm of the goal; −1 when never.
    pub steps_to_goal: i64,
    /// Wall time (s).
    pub wall_s: f64,
}

/// Success threshold on e (m) used in the results (the paper's "over 8 mm" worst case sits
/// under it).
pub const SUCCESS_M: f64 = 0.01;

impl EpisodeRow {
    /// Builds a row.
    pub fn new(
        job: &Job,
        controller: &str,
        variant: &str,
        ep: &EpisodeSpec,
        r: &EpisodeResult,
    ) -> Self {
        let o = ep.obstacles.first().map_or([0.0; 3], |o| o.position_m);
        Self {
            scenario: job.scenario.name.clone(),
            cell: job.cell.id.clone(),
            cell_label: job.cell.label.clone(),
            controller: controller.into(),
            variant: variant.into(),
            seed: job.seed,
            episode: r.id,
            obstacle: r.obstacle,
            start_x: ep.start_m[0],
            start_y: ep.start_m[1],
            start_z: ep.start_m[2],
            goal_x: ep.goal_m[0],
            goal_y: ep.goal_m[1],
            goal_z: ep.goal_m[2],
            obstacle_x: o[0],
            obstacle_y: o[1],
            obstacle_z: o[2],
            final_x: r.final_tcp_m[0],
            final_y: r.final_tcp_m[1],
            final_z: r.final_tcp_m[2],
            e_m: r.final_error_m,
            ex_m: r.final_offset_m[0].abs(),
            ey_m: r.final_offset_m[1].abs(),
            ez_m: r.final_offset_m[2].abs(),
            success: r.final_error_m < SUCCESS_M,
            collision: r.contact,
            min_clearance_m: r.min_link_dist_m,
            min_d_obs_m: r.min_d_obs_m,
            path_length_m: r.path_length_m,
            steps: r.steps,
            diverged: r.diverged,
            agent1_steps: r.agent_steps[0],
            agent2_steps: r.agent_steps[1],
            mean_d_tr_m: r.mean_d_tr_m,
            steps_to_goal: r.steps_to_goal.map_or(-1, i64::from),
            wall_s: r.wall_s,
        }
    }
}

/// CSV header of `episodes.csv`.
pub const EPISODE_COLUMNS: &str = "scenario,cell,cell_label,controller,variant,seed,episode,obstacle,start_x,start_y,start_z,goal_x,goal_y,goal_z,obstacle_x,obstacle_y,obstacle_z,final_x,final_y,final_z,e_m,ex_m,ey_m,ez_m,success,collision,min_clearance_m,min_d_obs_m,path_length_m,steps,diverged,agent1_steps,agent2_steps,mean_d_tr_m,steps_to_goal,wall_s";

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Writes a DataFrame as Parquet, atomically.
fn write_parquet(path: &Path, mut df: polars::prelude::DataFrame) -> Result<(), String> {
    use polars::prelude::ParquetWriter;
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_extension(format!("parquet.{}-{n}.tmp", std::process::id()));
    let f = std::fs::File::create(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    ParquetWriter::new(f)
        .finish(&mut df)
        .map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

macro_rules! col {
    ($rows:expr, $name:literal, $f:expr) => {
        polars::prelude::Column::new($name.into(), $rows.iter().map($f).collect::<Vec<_>>())
    };
    ($rows:expr, ($name:expr), $f:expr) => {
        polars::prelude::Column::new($name.into(), $rows.iter().map($f).collect::<Vec<_>>())
    };
}

/// `episodes.parquet`: the same rows and columns as `episodes.csv`.
pub fn episodes_frame(rows: &[EpisodeRow]) -> Result<polars::prelude::DataFrame, String> {
    polars::prelude::DataFrame::new_infer_height(vec![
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
        col!(rows, "wall_s", |r| r.wall_s),
    ])
    .map_err(|e| e.to_string())
}

/// Writes `episodes.csv` (full precision, `{:?}` float formatting so values round-trip) and
/// `episodes.parquet`.
pub fn write_episodes(dir: &Path, rows: &[EpisodeRow]) -> Result<(), String> {
    write_parquet(&dir.join("episodes.parquet"), episodes_frame(rows)?)?;
    let mut s = String::from(EPISODE_COLUMNS);
    s.push('\n');
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{},{:?},{:?},{:?},{},{},{},{},{:?},{},{:?}\n",
            quote(&r.scenario), quote(&r.cell), quote(&r.cell_label), quote(&r.controller), quote(&r.variant),
            r.seed, r.episode, r.obstacle,
            r.start_x, r.start_y, r.start_z, r.goal_x, r.goal_y, r.goal_z,
            r.obstacle_x, r.obstacle_y, r.obstacle_z, r.final_x, r.final_y, r.final_z,
            r.e_m, r.ex_m, r.ey_m, r.ez_m, r.success, r.collision,
            r.min_clearance_m, r.min_d_obs_m, r.path_length_m, r.steps, r.diverged,
            r.agent1_steps, r.agent2_steps, r.mean_d_tr_m, r.steps_to_goal, r.wall_s
        ));
    }
    write_atomic(&dir.join("episodes.csv"), &s)
}

/// Writes `steps.csv` and `steps.parquet`.
pub fn write_steps(
    dir: &Path,
    job: &Job,
    steps: &[(String, String, StepRow)],
) -> Result<(), String> {
    // Sensor-head columns only when a head was simulated: range (m), status and the implied
    // obstacle point (m; NaN when the reading is not valid) per sensor.
    let n_head = steps.iter().map(|s| s.2.head.len()).max().unwrap_or(0);
    let mut cols = vec![
        col!(steps, "scenario", |_| job.scenario.name.clone()),
        col!(steps, "cell", |_| job.cell.id.clone()),
        col!(steps, "controller", |s| s.0.clone()),
        col!(steps, "variant", |s| s.1.clone()),
        col!(steps, "seed", |_| job.seed),
        col!(steps, "episode", |s| s.2.episode as u64),
        col!(steps, "t", |s| s.2.t),
        col!(steps, "action_x", |s| s.2.action[0]),
        col!(steps, "action_y", |s| s.2.action[1]),
        col!(steps, "action_z", |s| s.2.action[2]),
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
    let head = |r: &StepRow, i: usize| {
        r.head
            .get(i)
            .copied()
            .unwrap_or((f64::NAN, 255, [f64::NAN; 3]))
    };
    let point = |r: &StepRow, i: usize, k: usize| {
        let (_, status, p) = head(r, i);
        if status == 0 {
            p[k]
        } else {
            f64::NAN
        }
    };
    let mut header = String::from("scenario,cell,controller,variant,seed,episode,t,action_x,action_y,action_z,tcp_x,tcp_y,tcp_z,d_obs_m,d_obs_truth_m,contact,min_link_dist_m,reward,acting,obstacles_present");
    for i in 0..n_head {
        cols.push(col!(steps, (format!("s{i}_range_m")), |s| head(&s.2, i).0));
        cols.push(col!(steps, (format!("s{i}_status")), |s| u32::from(
            head(&s.2, i).1
        )));
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            cols.push(col!(steps, (format!("s{i}_hit_{axis}")), |s| point(
                &s.2, i, k
            )));
        }
        header.push_str(&format!(
            ",s{i}_range_m,s{i}_status,s{i}_hit_x,s{i}_hit_y,s{i}_hit_z"
        ));
    }
    let df = polars::prelude::DataFrame::new_infer_height(cols).map_err(|e| e.to_string())?;
    write_parquet(&dir.join("steps.parquet"), df)?;
    let mut s = header;
    s.push('\n');
    for (c, v, r) in steps {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{:?},{:?},{},{}",
            quote(&job.scenario.name),
            job.cell.id,
            quote(c),
            v,
            job.seed,
            r.episode,
            r.t,
            r.action[0],
            r.action[1],
            r.action[2],
            r.tcp_m[0],
            r.tcp_m[1],
            r.tcp_m[2],
            r.d_obs_m,
            r.d_obs_truth_m,
            r.contact,
            r.min_link_dist_m,
            r.reward,
            r.acting,
            r.obstacles_present
        ));
        for i in 0..n_head {
            let (range, status, _) = head(r, i);
            s.push_str(&format!(
                ",{range:?},{status},{:?},{:?},{:?}",
                point(r, i, 0),
                point(r, i, 1),
                point(r, i, 2)
            ));
        }
        s.push('\n');
    }
    write_atomic(&dir.join("steps.csv"), &s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: two train jobs of one seed wrote `config.toml` through the same temp name and
    /// one of them failed with "No such file or directory" on rename.
    #[test]
    fn concurrent_atomic_writes_to_one_path_all_succeed() {
        let dir = std::env::temp_dir().join(format!("harness-atomic-{}", std::process::id()));
        let path = dir.join("config.toml");
        std::thread::scope(|s| {
            for t in 0..8 {
                let path = path.clone();
                s.spawn(move || {
                    for i in 0..50 {
                        write_atomic(&path, &format!("writer {t} round {i}\n")).unwrap();
                    }
                });
            }
        });
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("writer "), "{text}");
        let leftovers = std::fs::read_dir(&dir).unwrap().count();
        assert_eq!(leftovers, 1, "temp files left behind");
    }
}

/// `obstacles.json` of an eval job: every episode's obstacles as top-view outlines, so that
/// figures can draw them without the simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstaclesFile {
    /// Episodes that have obstacles, in test-set order.
    pub episodes: Vec<EpisodeObstacles>,
}

/// The obstacles of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeObstacles {
    /// Episode id in the test set.
    pub episode: usize,
    /// Its obstacles, in spec order.
    pub obstacles: Vec<ObstacleOutline>,
}

/// One obstacle's outline where it enters and where it stands at the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleOutline {
    /// Shape kind (`cuboid`, `cylinder`, `human`, `set`).
    pub kind: String,
    /// First step at which it may be present.
    pub appear_step: u32,
    /// Index of the obstacle the TCP must pass first, if any.
    pub appear_after: Option<usize>,
    /// Outline at step 0 (m).
    pub start: Vec<PartFootprint>,
    /// Outline at the end of the episode (m); equal to `start` for a static obstacle.
    pub end: Vec<PartFootprint>,
}

/// Writes `obstacles.json` for the episodes given (control period `dt_s`, `max_steps` steps).
pub fn write_obstacles(
    dir: &Path,
    episodes: &[EpisodeSpec],
    dt_s: f64,
    max_steps: u32,
) -> Result<(), String> {
    let file = ObstaclesFile {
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
                            start: o.footprint_xy(0.0, 48),
                            end: o.footprint_xy(f64::from(moving) * dt_s, 48),
                        }
                    })
                    .collect(),
            })
            .collect(),
    };
    let json = serde_json::to_string(&file).map_err(|e| e.to_string())?;
    write_atomic(&dir.join("obstacles.json"), &json)
}
