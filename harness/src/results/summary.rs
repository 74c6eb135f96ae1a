//! The statistics of a report (`summary.json`, `summary.csv`, `harness eval --json`, the
//! tables on the page): one flat record per (scenario, cell, controller, variant) group, with
//! one set of names everywhere. Lengths in mm, shares in [0, 1].

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::io::{read_json, records_frame, write_frame, write_json, ResultsError};

/// What a group is: the episodes of one controller and variant in one cell of a scenario,
/// pooled across seeds, or of every scenario of a pool (`report.pool`).
#[derive(Debug, Clone, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct GroupKey {
    /// Scenario name, or `pooled:<pool>` for the episodes of every scenario of a pool.
    pub scenario: String,
    /// Cell id: the `[[cells]]` name, or `cell-<index>` for an unnamed cell.
    pub cell: String,
    /// Cell label: a named cell's name (with its grid/zip values `path=value,…` after it where
    /// it has any), an unnamed cell's assignments `path=value,…`.
    pub cell_label: String,
    /// Controller.
    pub controller: String,
    /// Variant (`as_given`, `with_obstacle`, `without_obstacle`).
    pub variant: super::Variant,
}

/// The numeric fields of a group's record (what a `[tune]` objective can name), in record
/// order: every field but the group's key.
pub fn numeric_fields() -> Vec<String> {
    let keys = serde_json::to_value(GroupKey::default()).unwrap_or_default();
    match serde_json::to_value(GroupStats::default()) {
        Ok(serde_json::Value::Object(m)) => m
            .keys()
            .filter(|k| keys.get(k.as_str()).is_none())
            .cloned()
            .collect(),
        _ => Vec::new(),
    }
}

/// The statistics of one group.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GroupStats {
    /// The group.
    #[serde(flatten)]
    pub key: GroupKey,
    /// Episodes.
    pub episodes: usize,
    /// Distinct seeds.
    pub seeds: usize,
    /// Mean final error e (mm).
    pub e_mean_mm: f64,
    /// Sample standard deviation (n − 1) of e (mm).
    pub e_std_mm: f64,
    /// Lower end of the 95 % percentile-bootstrap interval of mean e (mm).
    pub e_ci95_lo_mm: f64,
    /// Upper end of that interval (mm).
    pub e_ci95_hi_mm: f64,
    /// Largest e (mm).
    pub e_max_mm: f64,
    /// Mean |ex| (mm).
    pub ex_mean_mm: f64,
    /// σ of |ex| (mm).
    pub ex_std_mm: f64,
    /// Mean |ey| (mm).
    pub ey_mean_mm: f64,
    /// σ of |ey| (mm).
    pub ey_std_mm: f64,
    /// Mean |ez| (mm).
    pub ez_mean_mm: f64,
    /// σ of |ez| (mm).
    pub ez_std_mm: f64,
    /// Share of episodes that end with e < 10 mm, contact or not (reaching alone; not
    /// success).
    pub reached_rate: f64,
    /// Episodes with any link–obstacle contact.
    pub collisions: usize,
    /// Share of episodes with contact.
    pub collision_rate: f64,
    /// Lower end of the Wilson 95 % interval of the collision rate.
    #[serde(default)]
    pub collision_ci95_lo: f64,
    /// Upper end of that interval.
    #[serde(default)]
    pub collision_ci95_hi: f64,
    /// Success: the share of episodes that end within 10 mm of the goal without any contact
    /// (null in summaries written before it was counted, as for the other fields below that
    /// older summaries lack).
    #[serde(default)]
    pub success_rate: Option<f64>,
    /// Share of episodes that end more than 50 mm from the goal (stuck or lost).
    #[serde(default)]
    pub stuck_rate: Option<f64>,
    /// Mean e over the episodes without contact (mm); null when every episode had one.
    #[serde(default)]
    pub e_mean_clear_mm: Option<f64>,
    /// Max e over the episodes without contact (mm); null when every episode had one.
    #[serde(default)]
    pub e_max_clear_mm: Option<f64>,
    /// Smallest link clearance over the episodes with an obstacle (mm); null when none had one.
    pub min_clearance_mm: Option<f64>,
    /// Mean over episodes of the mean TCP distance from the start–goal line (mm).
    pub mean_d_tr_mm: f64,
    /// Mean TCP path length (mm).
    pub path_length_mm: f64,
    /// Mean first step within 10 mm of the goal, over the episodes that got there (steps);
    /// null when none did.
    pub steps_to_goal: Option<f64>,
    /// Episodes in which an obstacle of the test set never appeared (a run-time appearance
    /// gate held it back, so nothing was avoided); null for result files that predate the
    /// count.
    #[serde(default)]
    pub never_appeared: Option<usize>,
    /// Share of steps taken by Agent#1 (two-agent controllers; 0 otherwise).
    pub agent1_share: f64,
    /// Mean wall time per control step (µs): the controller and the environment together, on
    /// the machine that ran it (not deterministic; never a regression metric).
    #[serde(default)]
    pub step_time_us: Option<f64>,
    /// Across seeds (null with fewer than two): mean over seeds of each seed's mean e (mm).
    pub seeds_e_mean_mm: Option<f64>,
    /// 95 % Student-t half-width of that mean (mm).
    pub seeds_e_mean_hw_mm: Option<f64>,
    /// Mean over seeds of each seed's max e (mm).
    pub seeds_e_max_mm: Option<f64>,
    /// 95 % half-width of that mean (mm).
    pub seeds_e_max_hw_mm: Option<f64>,
    /// Mean over seeds of each seed's collision episodes (episodes).
    pub seeds_collisions: Option<f64>,
    /// 95 % half-width of that mean (episodes).
    pub seeds_collisions_hw: Option<f64>,
    /// Mean over seeds of each seed's mean d_tr (mm).
    pub seeds_mean_d_tr_mm: Option<f64>,
    /// 95 % half-width of that mean (mm).
    pub seeds_mean_d_tr_hw_mm: Option<f64>,
    /// Mean over seeds of each seed's success rate (share: e < 10 mm and no contact).
    #[serde(default)]
    pub seeds_success_rate: Option<f64>,
    /// 95 % half-width of that mean (share).
    #[serde(default)]
    pub seeds_success_hw: Option<f64>,
    /// How many scenarios a `pooled:<pool>` group joins (`report.pool`); null for a scenario's
    /// own group.
    #[serde(default)]
    pub pooled_scenarios: Option<usize>,
}

/// Writes `summary.json` and `summary.csv` (the same records and names) into `dir`.
pub fn write_summary(dir: &Path, stats: &[GroupStats]) -> Result<(), ResultsError> {
    write_json(&dir.join("summary.json"), &stats)?;
    let csv = dir.join("summary.csv");
    let mut df = records_frame(stats).map_err(|e| ResultsError::format(&csv, e))?;
    write_frame(&csv, &mut df)
}

/// Reads a `summary.json` (a run's or a baseline's). One written before `success` meant
/// e < 10 mm and no contact (it has `clean_success_rate` and no `reached_rate`) is refused with
/// the command that migrates it, rather than read with `success_rate` meaning the e-only rate.
pub fn read_summary(path: &Path) -> Result<Vec<GroupStats>, ResultsError> {
    let raw: serde_json::Value = read_json(path)?;
    let old = raw
        .as_array()
        .and_then(|a| a.first())
        .is_some_and(|g| g.get("reached_rate").is_none());
    if old {
        return Err(ResultsError::format(
            path,
            "a summary of the layout before `success_rate` meant e < 10 mm and no contact \
             (no `reached_rate`): migrate it with python3 scripts/migrate-summary.py FILE",
        ));
    }
    serde_json::from_value(raw).map_err(|e| ResultsError::format(path, e))
}
