//! The sweep runner: expands scenario files × grid × zip × seeds into jobs ([`plan`]), runs
//! train jobs before the eval jobs that need them ([`run`]: rayon across jobs, one thread inside
//! each), and writes every result atomically into `runs/<sweep>/<scenario>/<cell>/seed-<k>/`.
//! One file per concept: the [`plan`](plan()) and its jobs, a [`train_job`], an [`eval_job`], the
//! [`schedule`] that runs them and keeps their records.
//!
//! Resume: every job leaves `job-<kind>.json` with its status and the hash of its resolved
//! configuration. A restarted sweep skips jobs marked done with the same hash, reruns unfinished
//! ones, and refuses to run when a finished job's configuration changed.

pub mod cluster;
pub mod estimate;
mod eval_job;
mod plan;
pub mod provenance;
pub mod scene;
mod schedule;
pub mod sweep;
mod train_job;

pub use plan::{cells, plan, scenario_files, Cell, Job, JobKind};
pub(crate) use schedule::run_each;
pub use schedule::{run, Progress, SweepSummary};
pub(crate) use train_job::reached_share;

use crate::scenario::ScenarioError;
use std::path::PathBuf;

/// Errors of planning or running a sweep.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Results on disk were produced by a different configuration.
    #[error("{dir}: finished results were produced by a different configuration (hash {old}, now {new}); use another --name or delete the directory")]
    Changed {
        /// Job directory.
        dir: PathBuf,
        /// Hash on disk.
        old: String,
        /// Hash now.
        new: String,
    },
    /// A job failed.
    #[error("job {job} failed: {why}")]
    Job {
        /// Job name.
        job: String,
        /// Cause.
        why: String,
    },
    /// File system.
    #[error("{0}")]
    Io(String),
}
