//! Helpers the integration tests share (each test file compiles this module on its own and
//! uses a part of it, hence the allowance).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use harness::results::io::{files_named, read_frame};

/// Every eval directory's episodes without the wall-time column, by path relative to `run`.
pub fn episodes(run: &Path) -> Vec<(PathBuf, harness::results::polars::prelude::DataFrame)> {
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

/// The repository root, where the tests run the binary.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The harness binary as a command, for tests that set its arguments, directory and streams
/// themselves.
pub fn command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_harness"))
}

/// A fresh, empty scratch folder for this test process, named `name`.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("harness-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Fails the test with the command's stderr unless it exited 0.
pub fn assert_success(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs the harness binary in the repository root under `CI=true`: (exit code, stdout, stderr).
pub fn harness(args: &[&str]) -> (i32, String, String) {
    let out = command()
        .current_dir(repo())
        .env("CI", "true")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
