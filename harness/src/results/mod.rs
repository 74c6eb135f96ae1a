//! The result schema as plain data, and the one place result files are read and written.
//!
//! Everything a run leaves on disk is defined here: per-episode and per-step rows
//! ([`rows`]), the obstacle outlines figures draw ([`obstacles`]), the job record with its
//! provenance, cell assignments and regression rules ([`record`]), the jobs a run was planned
//! with ([`plan`]), the geometry a replay draws ([`scene`]), where a job folder keeps its checkpoints ([`layout`]), and the statistics
//! of a report ([`summary`]). [`io`] writes them atomically as CSV, Parquet or JSON and reads them
//! back. This module imports nothing else of the crate, so that reports can depend on it alone.
//! Column names and units are listed in `docs/results.md`.

pub mod io;
pub mod layout;
pub mod obstacles;
pub mod plan;
pub mod record;
pub mod rows;
pub mod scene;
pub mod summary;
/// The table library the results and reports use: polars' core (frames, columns, partitioning)
/// and its CSV and Parquet I/O, without the umbrella crate's query engine.
pub mod polars {
    /// The core prelude and the readers and writers of the I/O crate.
    pub mod prelude {
        pub use polars_core::prelude::*;
        pub use polars_io::prelude::{
            CsvReadOptions, CsvWriter, ParquetReader, ParquetWriter, SerReader, SerWriter,
        };
    }
}

pub use io::{write_atomic, ResultsError};

/// Success threshold on the final error e (m): an episode succeeds when e < 10 mm (the
/// paper's worst case, 8.39 mm, sits under it).
pub const SUCCESS_M: f64 = 0.01;

/// Final error (m) above which an episode counts as stuck (or lost): `stuck_rate`.
pub const STUCK_M: f64 = 0.05;

/// Which pass over a job's episodes a row belongs to (`variant` in every result file).
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The episodes as the test set gives them (`eval.without_obstacle = false`).
    #[default]
    AsGiven,
    /// The episodes with their obstacles (`eval.without_obstacle = true`).
    WithObstacle,
    /// The same episodes with every obstacle removed.
    WithoutObstacle,
}

impl Variant {
    /// The name result files store.
    pub fn as_str(self) -> &'static str {
        match self {
            Variant::AsGiven => "as_given",
            Variant::WithObstacle => "with_obstacle",
            Variant::WithoutObstacle => "without_obstacle",
        }
    }

    /// The variant a stored name means; `None` for any other string.
    pub fn parse(name: &str) -> Option<Self> {
        [Self::AsGiven, Self::WithObstacle, Self::WithoutObstacle]
            .into_iter()
            .find(|v| v.as_str() == name)
    }

    /// Whether the episodes of this pass have their obstacles (every variant but
    /// `without_obstacle`): the pass a headline and a leaderboard show.
    pub fn has_obstacles(self) -> bool {
        self != Variant::WithoutObstacle
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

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
