//! The cluster path on a real Slurm: `harness slurm --submit` runs a sweep as an array of three
//! tasks and a merge job; the merged run equals a one-machine sweep; a task killed mid-run is
//! found missing by `harness merge`, resubmitted by its index, and the run is again equal.
//!
//! Needs a running Slurm (`scripts/slurm-local.sh start`, as `.ci/run` does). Without one the
//! test says so and passes, unless `HARNESS_REQUIRE_SLURM=1` (set by `.ci/run`) makes it fail.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::{episodes, harness};
use harness::results::io::files_named;

const SCENARIO: &str = "scenarios/cluster/demo.toml";

fn sh(cmd: &str, args: &[&str]) -> String {
    let out = Command::new(cmd).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{cmd} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn slurm_is_up() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%t"])
        .output()
        .is_ok_and(|o| {
            o.status.success()
                && String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .any(|l| ["idle", "mix", "alloc"].contains(&l.trim()))
        })
}

/// Waits until none of `jobs` (job ids, or `id_index`) is queued or running.
fn wait_for(jobs: &[String]) {
    let t0 = Instant::now();
    let list = jobs.join(",");
    loop {
        let q = Command::new("squeue")
            .args(["-h", "-j", &list, "-o", "%i %T"])
            .output()
            .unwrap();
        if String::from_utf8_lossy(&q.stdout).trim().is_empty() {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "Slurm jobs {list} still queued after 10 min"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn assert_same_episodes(a: &Path, b: &Path) {
    let (x, y) = (episodes(a), episodes(b));
    assert_eq!(x.len(), 4, "{}: expected 4 eval directories", a.display());
    assert_eq!(
        x.iter().map(|e| &e.0).collect::<Vec<_>>(),
        y.iter().map(|e| &e.0).collect::<Vec<_>>()
    );
    for ((p, dx), (_, dy)) in x.iter().zip(&y) {
        assert!(dx.equals_missing(dy), "{}: episodes differ", p.display());
    }
}

/// `harness slurm … --submit` into `out`: (array job id, merge job id).
fn submit(out: &Path) -> (String, String) {
    let (code, stdout, err) = harness(&[
        "slurm",
        SCENARIO,
        "--out",
        out.to_str().unwrap(),
        "--tasks",
        "3",
        "--max-concurrent",
        "2",
        "--submit",
    ]);
    assert_eq!(code, 0, "{err}");
    let ids: Vec<String> = stdout.split_whitespace().map(String::from).collect();
    assert_eq!(ids.len(), 2, "{stdout}");
    (ids[0].clone(), ids[1].clone())
}

#[test]
fn a_sweep_through_slurm_equals_one_machine_and_a_killed_task_resubmitted_completes_it() {
    if !slurm_is_up() {
        let required = std::env::var("HARNESS_REQUIRE_SLURM").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "HARNESS_REQUIRE_SLURM=1 but no Slurm node is up (scripts/slurm-local.sh start)"
        );
        eprintln!("skipped: no Slurm node is up (scripts/slurm-local.sh start runs one)");
        return;
    }
    // The one-node cluster's tasks run on this machine: a temporary folder is shared.
    let tmp = tempfile::Builder::new()
        .prefix("harness-slurm-")
        .tempdir()
        .unwrap();
    let local = tmp.path().join("local");
    let (code, _, err) = harness(&[
        "sweep",
        SCENARIO,
        "--out",
        local.to_str().unwrap(),
        "--name",
        "demo",
        "--no-figures",
    ]);
    assert_eq!(code, 0, "{err}");
    let local_run = local.join("demo");

    // 1. The array of three tasks and the merge job after it.
    let out = tmp.path().join("slurm");
    let (array, merge) = submit(&out);
    wait_for(&[array.clone(), merge.clone()]);
    let merged = out.join("runs/demo");
    assert!(
        merged.join("report.md").is_file(),
        "the merge job wrote no report: {}",
        std::fs::read_to_string(out.join(format!("logs/merge-{merge}.out"))).unwrap_or_default()
    );
    assert_same_episodes(&local_run, &merged);

    // 2. Kill task 1 while it trains; tell task 0, after its first finished job, that its time
    // limit is near (the USR1 Slurm sends `--grace-s` before it): it requeues itself and
    // resumes. Then resubmit index 1 alone.
    let out = tmp.path().join("killed");
    let (array, merge) = submit(&out);
    let shard = |i: usize| out.join(format!("runs/demo-shard-{i}-of-3"));
    let until = |what: &str, done: &dyn Fn() -> bool| {
        let t0 = Instant::now();
        while !done() {
            assert!(t0.elapsed() < Duration::from_secs(300), "{what}");
            std::thread::sleep(Duration::from_millis(200));
        }
    };
    until("task 1 never started", &|| {
        files_named(&shard(1), "job-train-reach.json").is_ok_and(|f| !f.is_empty())
    });
    sh("scancel", &[&format!("{array}_1")]);
    until("task 0 finished no job", &|| {
        files_named(&shard(0), "job-train-reach.json").is_ok_and(|f| {
            f.iter().any(|p| {
                harness::results::io::read_json::<harness::results::record::JobRecord>(p)
                    .is_ok_and(|r| r.status == harness::results::record::JobState::Done)
            })
        })
    });
    sh(
        "scancel",
        &["--signal=USR1", "--batch", &format!("{array}_0")],
    );
    wait_for(&[array.clone(), merge.clone()]);
    let log0 = std::fs::read_to_string(out.join(format!("logs/{array}_0.out"))).unwrap();
    assert!(
        log0.contains("requeueing") && log0.contains("skipped (already done)"),
        "task 0 was not requeued and resumed: {log0}"
    );
    let shard1 = shard(1);
    // Nothing half written: every record reads, and no eval of the killed shard finished.
    for f in files_named(&shard1, "job-eval.json").unwrap_or_default() {
        let r: harness::results::record::JobRecord = harness::results::io::read_json(&f).unwrap();
        assert_ne!(
            r.status,
            harness::results::record::JobState::Done,
            "{}",
            f.display()
        );
    }
    let shards: Vec<String> = (0..3)
        .map(|i| {
            out.join(format!("runs/demo-shard-{i}-of-3"))
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let mut args = vec!["merge"];
    args.extend(shards.iter().map(String::as_str));
    let merged = out.join("runs/demo");
    args.extend(["--out", merged.to_str().unwrap()]);
    let (code, _, err) = harness(&args);
    assert_eq!(code, 101, "{err}");
    let script = out.join("array.sbatch");
    let resubmit = format!("sbatch --array=1 {}", script.display());
    assert!(err.contains(&resubmit), "{err}");
    let again = sh(
        "sbatch",
        &["--parsable", "--array=1", script.to_str().unwrap()],
    );
    let again = again.trim().split(';').next().unwrap().to_string();
    let merge_again = sh(
        "sbatch",
        &[
            "--parsable",
            &format!("--dependency=afterany:{again}"),
            out.join("merge.sbatch").to_str().unwrap(),
        ],
    );
    wait_for(&[again, merge_again.trim().to_string()]);
    let (code, _, err) = harness(&args);
    assert_eq!(code, 0, "{err}");
    assert_same_episodes(&local_run, &merged);
}
