//! Where a binary came from: the git commit and dirty flag embedded by `build.rs` when it was
//! built inside the repository, else read from the working directory's repository at run time.

use crate::results::record::Provenance;

/// The provenance of this binary.
pub fn provenance() -> Provenance {
    let version = env!("CARGO_PKG_VERSION").to_string();
    if let Some(commit) = option_env!("HARNESS_GIT_COMMIT").filter(|c| !c.is_empty()) {
        return Provenance {
            harness_version: version,
            git_commit: commit.to_string(),
            git_dirty: option_env!("HARNESS_GIT_DIRTY") == Some("true"),
            git_source: "build".into(),
        };
    }
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "HEAD"]) {
        Some(commit) => Provenance {
            harness_version: version,
            git_commit: commit,
            git_dirty: git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty()),
            git_source: "cwd".into(),
        },
        None => Provenance {
            harness_version: version,
            git_commit: "unknown".into(),
            git_dirty: false,
            git_source: "unknown".into(),
        },
    }
}
