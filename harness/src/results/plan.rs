//! `plan.json`: the jobs a run directory was planned with, so that shards of one sweep can be
//! merged and the jobs that are missing found again (`harness merge`, `docs/cluster.md`).

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::io::{read_json, write_json};
use super::ResultsError;

/// The file name of the plan in a run directory.
pub const PLAN_FILE: &str = "plan.json";

/// The plan of a run directory: every job of every sweep that wrote into it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PlanFile {
    /// Version of this file's layout.
    pub version: u32,
    /// The jobs, sorted by `dir` then `job`.
    pub jobs: Vec<PlannedJob>,
}

/// One job of a plan.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedJob {
    /// Job directory relative to the run directory (`<scenario>/<cell>/seed-<k>`, `/`-separated).
    pub dir: String,
    /// Job name (`<scenario>/<cell>/seed-<k> train <agent>` or `… eval`).
    pub job: String,
    /// The job's identity: the hash of its resolved configuration, seed and kind (the
    /// `config_hash` of its record).
    pub id: String,
    /// The job record's file name inside `dir` (`job-train-<agent>.json`, `job-eval.json`).
    pub record: String,
    /// The shard (0-based) the job belongs to, of `shards`.
    pub shard: usize,
    /// Number of shards the sweep was split into (1: not sharded).
    pub shards: usize,
}

impl PlanFile {
    /// Current layout version.
    pub const VERSION: u32 = 1;

    /// A plan of `jobs`, sorted.
    pub fn new(mut jobs: Vec<PlannedJob>) -> Self {
        jobs.sort();
        Self {
            version: Self::VERSION,
            jobs,
        }
    }

    /// This plan with `other`'s jobs added; a job of `other` with the same directory and name
    /// replaces this plan's.
    pub fn union(&self, other: &PlanFile) -> PlanFile {
        let mut jobs: Vec<PlannedJob> = self
            .jobs
            .iter()
            .filter(|j| !other.jobs.iter().any(|o| o.dir == j.dir && o.job == j.job))
            .cloned()
            .collect();
        jobs.extend(other.jobs.iter().cloned());
        PlanFile::new(jobs)
    }

    /// Reads `dir/plan.json`.
    pub fn read(dir: &Path) -> Result<Self, ResultsError> {
        let plan: PlanFile = read_json(&dir.join(PLAN_FILE))?;
        if plan.version != Self::VERSION {
            return Err(ResultsError::format(
                &dir.join(PLAN_FILE),
                format!(
                    "version {} (this harness reads {})",
                    plan.version,
                    Self::VERSION
                ),
            ));
        }
        Ok(plan)
    }

    /// Writes `dir/plan.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), ResultsError> {
        write_json(&dir.join(PLAN_FILE), self)
    }
}
