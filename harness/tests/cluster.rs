//! Shards of a sweep run as separate processes and merged give the one-process results; a
//! merge refuses a job that differs and names what is missing (`docs/cluster.md`).

use std::path::Path;

mod common;
use common::{episodes, harness};
use harness::results::io::files_named;

fn ok(args: &[&str]) {
    let (code, _, err) = harness(args);
    assert_eq!(code, 0, "harness {args:?}: {err}");
}

fn assert_same_episodes(a: &Path, b: &Path) {
    let (x, y) = (episodes(a), episodes(b));
    assert!(!x.is_empty(), "{}: no episodes", a.display());
    assert_eq!(
        x.iter().map(|e| &e.0).collect::<Vec<_>>(),
        y.iter().map(|e| &e.0).collect::<Vec<_>>()
    );
    for ((p, dx), (_, dy)) in x.iter().zip(&y) {
        assert!(dx.equals_missing(dy), "{}: episodes differ", p.display());
    }
}

/// The sweep of `scenario` (with `set`) in one process, then as N = 1, 2, 3 shards in separate
/// processes merged: the same episodes, every column but the wall time.
fn shards_equal_one_process(scenario: &str, set: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let with = |mut a: Vec<String>| {
        for s in set {
            a.push("-s".into());
            a.push(s.to_string());
        }
        a
    };
    let args = |a: Vec<String>| -> Vec<String> { with(a) };
    let run = |a: Vec<String>| ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    run(args(vec![
        "sweep".into(),
        scenario.into(),
        "--out".into(),
        out.into(),
        "--name".into(),
        "one".into(),
        "--no-figures".into(),
    ]));
    for n in 1..=3 {
        let mut dirs = Vec::new();
        for i in 0..n {
            run(args(vec![
                "sweep".into(),
                scenario.into(),
                "--out".into(),
                out.into(),
                "--name".into(),
                format!("sharded{n}"),
                "--shard".into(),
                format!("{i}/{n}"),
                "--jobs".into(),
                "1".into(),
                "--no-figures".into(),
            ]));
            dirs.push(format!("{out}/sharded{n}-shard-{i}-of-{n}"));
        }
        let merged = format!("{out}/merged{n}");
        let mut m = vec!["merge".to_string()];
        m.extend(dirs);
        m.extend(["--out".into(), merged.clone()]);
        run(m);
        assert_same_episodes(&tmp.path().join("one"), Path::new(&merged));
        // The merged run is a run: its report reads.
        ok(&["report", &merged, "--no-png"]);
    }
}

#[test]
fn smoke_sweep_shards_in_separate_processes_merge_into_the_one_process_results() {
    shards_equal_one_process("scenarios/smoke.toml", &[]);
}

#[test]
fn train_and_eval_shards_merge_into_the_one_process_results() {
    shards_equal_one_process(
        "scenarios/cluster/demo.toml",
        &["agents.reach.train.total_steps=2000"],
    );
}

#[test]
fn merge_refuses_a_job_that_differs_and_names_the_missing_jobs_with_their_resubmission() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let shard = |name: &str, i: usize, steps: &str| {
        ok(&[
            "sweep",
            "scenarios/cluster/demo.toml",
            "--out",
            out,
            "--name",
            name,
            "--shard",
            &format!("{i}/2"),
            "-s",
            &format!("agents.reach.train.total_steps={steps}"),
            "--no-figures",
        ])
    };
    shard("a", 0, "1000");
    shard("a", 1, "1000");
    let a0 = format!("{out}/a-shard-0-of-2");
    let a1 = format!("{out}/a-shard-1-of-2");
    // Shard 1 alone: the jobs of shard 0 are missing, with the --array list to resubmit.
    let (code, _, err) = harness(&["merge", &a1, "--out", &format!("{out}/m1")]);
    assert_eq!(code, 101, "{err}");
    assert!(err.contains("missing: cluster-demo/"), "{err}");
    assert!(err.contains("--array=0"), "{err}");
    // The same sweep with another training budget: its jobs have other ids.
    shard("b", 1, "1200");
    let b1 = format!("{out}/b-shard-1-of-2");
    let (code, _, err) = harness(&["merge", &a0, &a1, &b1, "--out", &format!("{out}/m2")]);
    assert_eq!(code, 96, "{err}");
    assert!(
        err.contains("different configuration") && err.contains("job cluster-demo/cell-"),
        "{err}"
    );
    assert!(
        !tmp.path().join("m2").exists(),
        "a refused merge wrote files"
    );
    // The same job with other results (an edited episode table).
    let copy = tmp.path().join("a1-copy");
    copy_dir(Path::new(&a1), &copy);
    let csv = files_named(&copy, "episodes.csv").unwrap().remove(0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[1] = lines[1].replacen(",0.", ",1.", 1);
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let (code, _, err) = harness(&[
        "merge",
        &a1,
        copy.to_str().unwrap(),
        "--out",
        &format!("{out}/m3"),
    ]);
    assert_eq!(code, 96, "{err}");
    assert!(
        err.contains("different results") && err.contains("eval"),
        "{err}"
    );
    // Both shards: complete.
    let (code, _, err) = harness(&["merge", &a0, &a1, "--out", &format!("{out}/m4")]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("merged 8 of 8 jobs"), "{err}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), t).unwrap();
        }
    }
}

/// The ids of `table2.toml`'s jobs as planned from `file`.
fn ids(file: &Path) -> Vec<String> {
    harness::runner::plan(&[file.to_path_buf()], &[], Path::new("/tmp"), "ids")
        .unwrap()
        .into_iter()
        .map(|j| j.config_hash)
        .collect()
}

#[test]
fn job_ids_do_not_depend_on_where_the_checkout_lies_but_on_the_test_set_s_content() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let here = ids(&root.join("scenarios/paper/table2.toml"));
    assert_eq!(here.len(), 2);
    assert_eq!(
        ids(&root.join("scenarios/base/../paper/table2.toml")),
        here,
        "another spelling of the same file"
    );
    // Shards planned in another checkout (another node's mount) list the same jobs.
    let tmp = tempfile::tempdir().unwrap();
    for d in ["scenarios/base", "scenarios/paper", "agents/pretrained"] {
        copy_dir(&root.join(d), &tmp.path().join(d));
    }
    let copy = tmp.path().join("scenarios/paper/table2.toml");
    assert_eq!(ids(&copy), here, "a copy of the checkout elsewhere");
    // A changed test set is another job, wherever it lies.
    let csv = tmp.path().join("scenarios/paper/testsets/table2.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    std::fs::write(&csv, text.replacen("0.913255", "0.913256", 1)).unwrap();
    let changed = ids(&copy);
    assert_eq!(changed.len(), 2);
    assert!(changed.iter().all(|id| !here.contains(id)), "{changed:?}");
}
