//! The result schema as plain data, and the one place result files are read and written.
//!
//! Everything a run leaves on disk is defined here: per-episode and per-step rows
//! ([`rows`]), the obstacle outlines figures draw ([`obstacles`]), the job record with its
//! provenance, cell assignments and regression rules ([`record`]), the jobs a run was planned
//! with ([`plan`]), where a job folder keeps its checkpoints ([`layout`]), and the statistics
//! of a report ([`summary`]). [`io`] writes them atomically as CSV, Parquet or JSON and reads them
//! back. This module imports nothing else of the crate, so that reports can depend on it alone.
//! Column names and units are listed in `docs/results.md`.

pub mod io;
pub mod layout;
pub mod obstacles;
pub mod plan;
pub mod record;
pub mod rows;
pub mod summary;

pub use io::{write_atomic, ResultsError};

/// Success threshold on the final error e (m): an episode succeeds when e < 10 mm (the
/// paper's worst case, 8.39 mm, sits under it).
pub const SUCCESS_M: f64 = 0.01;

/// Final error (m) above which an episode counts as stuck (or lost): `stuck_rate`.
pub const STUCK_M: f64 = 0.05;

/// `n` with a comma between groups of three digits (`2,496,000`).
pub fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}
