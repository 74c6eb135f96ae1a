//! Helpers the cluster tests share.

use std::path::{Path, PathBuf};

use harness::results::io::{files_named, read_frame};

/// Every eval directory's episodes without the wall-time column, by path relative to `run`.
pub fn episodes(run: &Path) -> Vec<(PathBuf, polars::prelude::DataFrame)> {
    files_named(run, "episodes.csv")
        .unwrap()
        .into_iter()
        .map(|f| {
            let df = read_frame(&f).unwrap();
            (
                f.strip_prefix(run).unwrap().to_path_buf(),
                df.drop("wall_s").unwrap(),
            )
        })
        .collect()
}
