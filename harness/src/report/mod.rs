//! Reports: read the result files of a run directory (never the simulator or a scenario),
//! aggregate them ([`stats`]), write Table 1/2-style Markdown ([`tables`]) and
//! `summary.{json,csv}`, compare with a baseline ([`check`]), and draw the page ([`page`],
//! [`figures`], [`html`]). Everything read and written is defined in [`crate::results`].

pub mod check;
pub mod figures;
pub mod html;
pub mod page;
pub mod quotes;
pub mod read;
pub mod replay;
pub mod stats;
pub mod tables;

use std::path::{Path, PathBuf};

use crate::results::io::{write_atomic, ResultsError};
use crate::results::summary::{write_summary, GroupStats};

pub use check::{check, check_run, Verdict};
pub use page::{write_page, PageOutput, ReportArgs};
pub use stats::summarize;
pub use tables::{markdown, verdict_table};

/// Errors of reading results or writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A results file is unreadable or malformed.
    #[error("{}: {what}", file.display())]
    Bad {
        /// File.
        file: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// Nothing to report.
    #[error("{}: no episodes.parquet below this directory", .0.display())]
    Empty(PathBuf),
    /// A result file could not be read or written.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// Anything else of the file system (figures).
    #[error("{0}")]
    Io(String),
}

impl ReportError {
    /// A malformed `file`.
    pub fn bad(file: &Path, what: impl Into<String>) -> Self {
        Self::Bad {
            file: file.to_path_buf(),
            what: what.into(),
        }
    }
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone)]
pub struct Written {
    /// The statistics (`summary.json`).
    pub stats: Vec<GroupStats>,
    /// The Markdown (`report.md`).
    pub markdown: String,
    /// The controller each scenario names for its headline (`report.headline`).
    pub headlines: tables::Headlines,
}

/// Writes `report.md`, `summary.csv` and `summary.json` into the run directory and returns
/// what it wrote.
pub fn write_report(run_dir: &Path) -> Result<Written, ReportError> {
    let stats = summarize(run_dir)?;
    let records: Vec<_> = crate::results::record::read_records(run_dir)?
        .into_iter()
        .map(|(_, r)| r)
        .collect();
    let headlines = crate::results::record::headlines_of(&records);
    let md = tables::with_legend(&records, markdown(&stats, &headlines));
    write_atomic(&run_dir.join("report.md"), &md)?;
    write_summary(run_dir, &stats)?;
    Ok(Written {
        stats,
        markdown: md,
        headlines,
    })
}

/// Saves the run's statistics as a baseline directory (`summary.json` and `summary.csv`);
/// returns the number of groups.
pub fn save_baseline(run_dir: &Path, baseline_dir: &Path) -> Result<usize, ReportError> {
    let stats = summarize(run_dir)?;
    write_summary(baseline_dir, &stats)?;
    Ok(stats.len())
}

/// What [`after_sweep`] produced.
#[derive(Debug)]
pub struct AfterSweep {
    /// The page, when figures were asked for (its error does not stop the tables).
    pub page: Option<Result<PageOutput, ReportError>>,
    /// The statistics and the Markdown tables.
    pub report: Result<Written, ReportError>,
}

/// The report a sweep ends with: the page with figures (unless `figures` is false), then
/// `report.md` and `summary.{json,csv}` in the run directory.
pub fn after_sweep(run_dir: &Path, figures: bool) -> AfterSweep {
    let page = figures.then(|| {
        let opts = figures::select::FigureOptions::default();
        write_page(std::slice::from_ref(&run_dir.to_path_buf()), run_dir, opts)
    });
    AfterSweep {
        page,
        report: write_report(run_dir),
    }
}
