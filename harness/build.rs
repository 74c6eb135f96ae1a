//! Embeds the git commit and dirty flag of the source tree (HARNESS_GIT_COMMIT,
//! HARNESS_GIT_DIRTY) so that results name the build they came from, wherever the binary runs.
//! Outside a repository (a packaged source) nothing is embedded and the binary falls back to
//! the working directory's repository at run time.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    Command::new("git")
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    // Re-run when the checked-out commit or the index moves, and when sources change.
    for dir in ["src", "../agents/src", "../Cargo.toml"] {
        println!("cargo:rerun-if-changed={dir}");
    }
    // Only files that exist: cargo takes a missing one as changed and rebuilds the crate on
    // every invocation (a repository without `packed-refs`, a branch whose ref is packed).
    let watch = |path: String| {
        if std::path::Path::new(&path).exists() {
            println!("cargo:rerun-if-changed={path}");
        }
    };
    if let Some(gitdir) = git(&["rev-parse", "--absolute-git-dir"]) {
        watch(format!("{gitdir}/HEAD"));
        watch(format!("{gitdir}/index"));
        if let (Some(common), Some(head_ref)) = (
            git(&["rev-parse", "--path-format=absolute", "--git-common-dir"]),
            git(&["symbolic-ref", "-q", "HEAD"]),
        ) {
            watch(format!("{common}/{head_ref}"));
            watch(format!("{common}/packed-refs"));
        }
    }
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_default();
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    println!("cargo:rustc-env=HARNESS_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=HARNESS_GIT_DIRTY={dirty}");
}
