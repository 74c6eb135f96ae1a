//! Readers of the per-job result files that figures need: `steps.parquet`, `episodes.parquet`,
//! `obstacles.json` and `train-<agent>.json`. Nothing here touches the simulator.

use crate::results::polars::prelude::DataFrame;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::ReportError;
use crate::results::io::{files_named, files_where, read_frame, Columns};
use crate::results::obstacles::ObstaclesFile;
use crate::results::record::{Assignment, JobRecord};

/// One recorded step (metres; the start is not a step, see [`EpisodeInfo::start_m`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StepRec {
    /// Controller.
    pub controller: String,
    /// Variant (`as_given`, `with_obstacle`, `without_obstacle`).
    pub variant: String,
    /// Episode id.
    pub episode: usize,
    /// Step index after the action (1-based).
    pub t: u32,
    /// TCP position after the step (m).
    pub tcp_m: [f64; 3],
    /// Agent that acted (1, 2; 0 for single controllers).
    pub acting: u8,
    /// Obstacles present after the step.
    pub present: u32,
    /// Contact after the step.
    pub contact: bool,
    /// Per sensor of the head: the obstacle point it implies (m), when its reading is valid.
    pub hits: Vec<Option<[f64; 3]>>,
    /// Joint angles after the step (rad), joint 1 first.
    pub q_rad: Vec<f64>,
    /// `d_obs` the controller saw (m).
    pub d_obs_m: f64,
    /// Ground-truth `d_obs` (m).
    pub d_obs_truth_m: f64,
    /// Smallest link–obstacle distance after the step (m).
    pub clearance_m: f64,
    /// Which obstacles are present, bit i for obstacle i (runs written before the mask: the
    /// first `present`).
    pub present_mask: u64,
}

/// Start, goal and outcome of one episode row.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// Controller.
    pub controller: String,
    /// Variant.
    pub variant: String,
    /// Episode id.
    pub episode: usize,
    /// Start TCP (m).
    pub start_m: [f64; 3],
    /// Goal (m).
    pub goal_m: [f64; 3],
    /// Final error (m).
    pub e_m: f64,
    /// Any contact.
    pub collision: bool,
    /// Steps of Agent#1.
    pub agent1_steps: u32,
}

/// Everything figures read from one eval job directory (one scenario, cell and seed).
#[derive(Debug, Clone)]
pub struct JobData {
    /// The job directory.
    pub dir: PathBuf,
    /// Scenario name.
    pub scenario: String,
    /// Cell id.
    pub cell: String,
    /// Cell assignments, as in the result rows.
    pub cell_label: String,
    /// The cell's assignments as data (from the job record; empty when it has none).
    pub assignments: Vec<Assignment>,
    /// Seed.
    pub seed: u64,
    /// Episode rows.
    pub episodes: Vec<EpisodeInfo>,
    /// Step rows (empty when the scenario did not record steps).
    pub steps: Vec<StepRec>,
    /// Obstacle outlines (absent in runs written before they existed).
    pub obstacles: Option<ObstaclesFile>,
}

fn bad(file: &Path, what: String) -> ReportError {
    ReportError::bad(file, what)
}

fn read_parquet(file: &Path) -> Result<DataFrame, ReportError> {
    Ok(read_frame(file)?)
}

/// Every directory below `dir` (itself included) that holds `file_name`, sorted.
pub fn dirs_with(dir: &Path, file_name: &str) -> Result<Vec<PathBuf>, ReportError> {
    Ok(files_named(dir, file_name)?
        .into_iter()
        .filter_map(|f| f.parent().map(Path::to_path_buf))
        .collect())
}

/// Reads one eval job directory.
pub fn read_job(dir: &Path) -> Result<JobData, ReportError> {
    let file = dir.join("episodes.parquet");
    let df = read_parquet(&file)?;
    let c = Columns::new(&df, &file);
    let (ctrl, var) = (c.str("controller")?, c.str("variant")?);
    let (scen, cell, label) = (c.str("scenario")?, c.str("cell")?, c.str("cell_label")?);
    let seeds = c.u64("seed")?;
    let ids = c.u64("episode")?;
    let xyz = |p: &str| -> Result<[Vec<f64>; 3], ReportError> {
        Ok([
            c.f64(&format!("{p}_x_m"))?,
            c.f64(&format!("{p}_y_m"))?,
            c.f64(&format!("{p}_z_m"))?,
        ])
    };
    let (start, goal) = (xyz("start")?, xyz("goal")?);
    let (e, coll, a1) = (c.f64("e_m")?, c.bool("collision")?, c.u32("agent1_steps")?);
    let episodes = (0..df.height())
        .map(|i| EpisodeInfo {
            controller: ctrl[i].clone(),
            variant: var[i].clone(),
            episode: ids[i] as usize,
            start_m: [start[0][i], start[1][i], start[2][i]],
            goal_m: [goal[0][i], goal[1][i], goal[2][i]],
            e_m: e[i],
            collision: coll[i],
            agent1_steps: a1[i],
        })
        .collect();
    let steps_file = dir.join("steps.parquet");
    let steps = if steps_file.exists() {
        read_steps(&steps_file)?
    } else {
        Vec::new()
    };
    let obs_file = dir.join("obstacles.json");
    let obstacles = if obs_file.exists() {
        let text = std::fs::read_to_string(&obs_file).map_err(|e| bad(&obs_file, e.to_string()))?;
        Some(
            serde_json::from_str(&text)
                .map_err(|e| bad(&obs_file, format!("not an obstacles file: {e}")))?,
        )
    } else {
        None
    };
    let record = dir.join("job-eval.json");
    let assignments = if record.exists() {
        crate::results::io::read_json::<JobRecord>(&record)?.assignments
    } else {
        Vec::new()
    };
    let first = |v: &[String]| v.first().cloned().unwrap_or_default();
    Ok(JobData {
        dir: dir.to_path_buf(),
        scenario: first(&scen),
        cell: first(&cell),
        cell_label: first(&label),
        assignments,
        seed: seeds.first().copied().unwrap_or(0),
        episodes,
        steps,
        obstacles,
    })
}

fn read_steps(file: &Path) -> Result<Vec<StepRec>, ReportError> {
    let df = read_parquet(file)?;
    let c = Columns::new(&df, file);
    let (ctrl, var) = (c.str("controller")?, c.str("variant")?);
    let ids = c.u64("episode")?;
    let t = c.u32("t")?;
    let tcp = [c.f64("tcp_x_m")?, c.f64("tcp_y_m")?, c.f64("tcp_z_m")?];
    let acting = c.u32("acting")?;
    let contact = c.bool("contact")?;
    // Older runs lack the presence column: treat every obstacle as present throughout.
    let present = if c.has("obstacles_present") {
        c.u32("obstacles_present")?
    } else {
        vec![u32::MAX; df.height()]
    };
    let mask = if c.has("obstacles_present_mask") {
        c.u64("obstacles_present_mask")?
    } else {
        present
            .iter()
            .map(|&n| crate::results::rows::mask_of_first(n as usize))
            .collect()
    };
    let (d_obs, d_truth) = (c.f64("d_obs_m")?, c.f64("d_obs_truth_m")?);
    let clearance = c.f64("clearance_m")?;
    let mut q = Vec::new();
    while c.has(&format!("q{}_rad", q.len() + 1)) {
        q.push(c.f64(&format!("q{}_rad", q.len() + 1))?);
    }
    let mut sensors = Vec::new();
    for i in 0.. {
        if !c.has(&format!("s{i}_hit_x_m")) {
            break;
        }
        sensors.push([
            c.f64(&format!("s{i}_hit_x_m"))?,
            c.f64(&format!("s{i}_hit_y_m"))?,
            c.f64(&format!("s{i}_hit_z_m"))?,
        ]);
    }
    Ok((0..df.height())
        .map(|r| StepRec {
            controller: ctrl[r].clone(),
            variant: var[r].clone(),
            episode: ids[r] as usize,
            t: t[r],
            tcp_m: [tcp[0][r], tcp[1][r], tcp[2][r]],
            acting: acting[r] as u8,
            present: present[r],
            contact: contact[r],
            hits: sensors
                .iter()
                .map(|s| {
                    let p = [s[0][r], s[1][r], s[2][r]];
                    p.iter().all(|v| v.is_finite()).then_some(p)
                })
                .collect(),
            q_rad: q.iter().map(|j| j[r]).collect(),
            d_obs_m: d_obs[r],
            d_obs_truth_m: d_truth[r],
            clearance_m: clearance[r],
            present_mask: mask[r],
        })
        .collect())
}

/// One evaluation point of a training curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Environment steps so far.
    pub step: f64,
    /// Mean episode reward.
    pub episode_reward: f64,
    /// Mean final TCP–goal distance (m).
    pub final_distance_m: f64,
}

/// The training curves of one agent in one seed: interval means of the training episodes and
/// the deterministic evaluations.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainCurves {
    /// Seed directory it came from.
    pub seed_dir: PathBuf,
    /// Training-episode means per logging interval.
    pub intervals: Vec<CurvePoint>,
    /// Deterministic evaluations.
    pub evals: Vec<CurvePoint>,
}

fn curve(v: Option<&serde_json::Value>) -> Vec<CurvePoint> {
    v.and_then(|v| v.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|p| {
                    Some(CurvePoint {
                        step: p.get("step")?.as_f64()?,
                        episode_reward: p.get("episode_reward")?.as_f64()?,
                        final_distance_m: p.get("final_distance")?.as_f64()?,
                    })
                })
                .collect()
        })
        .unwrap_or_default()
}

/// (scenario directory, cell directory, agent) of a training curve.
pub type CurveKey = (String, String, String);

/// Every `train-<agent>.json` below `run_dir`, grouped by (scenario directory, cell, agent);
/// each group holds one entry per seed.
pub fn read_train_curves(
    run_dir: &Path,
) -> Result<BTreeMap<CurveKey, Vec<TrainCurves>>, ReportError> {
    let mut out: BTreeMap<_, Vec<TrainCurves>> = BTreeMap::new();
    let files = files_where(run_dir, &|n| {
        n.starts_with("train-") && n.ends_with(".json")
    })?;
    for f in files {
        let text = std::fs::read_to_string(&f).map_err(|e| bad(&f, e.to_string()))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(&f, format!("not JSON: {e}")))?;
        let agent = f
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.strip_prefix("train-"))
            .unwrap_or("")
            .to_string();
        // Layout: <run>/<scenario>/<cell>/<seed>/train-<agent>.json.
        let seed_dir = f.parent().unwrap_or(run_dir).to_path_buf();
        let cell_dir = seed_dir.parent().unwrap_or(run_dir);
        let name = |p: &Path| {
            p.file_name()
                .and_then(|n| n.to_str())
                .unwrap_or("")
                .to_string()
        };
        let scenario = cell_dir.parent().map(name).unwrap_or_default();
        out.entry((scenario, name(cell_dir), agent))
            .or_default()
            .push(TrainCurves {
                seed_dir,
                intervals: curve(v.get("intervals")),
                evals: curve(v.get("evals")),
            });
    }
    Ok(out)
}
