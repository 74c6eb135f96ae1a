//! End-to-end tests: run the `harness` binary as a user would and check its output and exit codes.

#[path = "../harness/tests/common/mod.rs"]
mod common;
use common::{assert_success, command as harness, repo, tmpdir};
use std::process::Command;

#[test]
fn bench_env_json_reports_steps_per_second_for_both_modes_and_both_d_obs_sources() {
    let out = harness()
        .args(["bench", "env", "--json", "--steps", "300", "--repeats", "1"])
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    let res = v["results"].as_array().unwrap();
    let modes: Vec<(&str, &str)> = res
        .iter()
        .map(|r| {
            (
                r["mode"].as_str().unwrap(),
                r["d_obs_source"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        modes,
        [
            ("kinematic", "ground_truth"),
            ("kinematic", "sensor_head"),
            ("physics", "ground_truth"),
            ("physics", "sensor_head")
        ]
    );
    for r in res {
        assert!(r["env_steps_per_s"].as_f64().unwrap() > 0.0);
        assert_eq!(r["obstacle_present_fraction"].as_f64().unwrap(), 1.0);
        let rays = r["head_rays_per_sample"].as_u64().unwrap();
        assert_eq!(
            rays,
            if r["d_obs_source"] == "sensor_head" {
                160
            } else {
                0
            }
        );
    }
    let cmp = v["sensor_head_vs_ground_truth"].as_array().unwrap();
    assert_eq!(cmp.len(), 2);
    assert!(cmp
        .iter()
        .all(|c| c["sensor_head_step_time_ratio"].as_f64().unwrap() > 0.0));
}

#[test]
fn testset_writes_a_csv_with_the_documented_columns_deterministically() {
    let d = tmpdir("testset");
    let p = d.join("set.csv");
    let run = || {
        let out = harness()
            .args(["testset", "--n", "50", "--seed", "7", "--out"])
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read_to_string(&p).unwrap()
    };
    let a = run();
    assert_eq!(a, run(), "same seed, same file");
    let mut lines = a.lines();
    assert_eq!(
        lines.next().unwrap(),
        "id,start_x,start_y,start_z,goal_x,goal_y,goal_z,obstacle_x,obstacle_y,obstacle_z,obstacle_present,appear_step"
    );
    assert_eq!(lines.count(), 50);
}

#[test]
fn bench_learner_reports_updates_gflops_and_skips_a_missing_reference_with_a_message() {
    let out = harness()
        .args([
            "bench",
            "learner",
            "--json",
            "--rounds",
            "2",
            "--iters",
            "2",
            "--torch-script",
            "/nonexistent/ddpg_update_torch.py",
        ])
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &v["result"];
    assert!(r["updates_per_s"].as_f64().unwrap() > 0.0);
    assert!(r["sgemm_peak_gflops"].as_f64().unwrap() > 0.0);
    assert!(r["fraction_of_peak"].as_f64().unwrap() > 0.0);
    assert!(r["torch"].is_null());
    assert!(r["torch_skipped"].as_str().unwrap().contains("not found"));
}

#[test]
fn bench_train_runs_real_training_and_reports_env_steps_per_second() {
    let out = harness()
        .args(["bench", "train", "--json", "--steps", "150"])
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &v["result"];
    assert_eq!(r["steps"].as_u64(), Some(150));
    assert_eq!(
        r["updates"].as_u64(),
        Some(50),
        "one update per step after 100 warm-up steps"
    );
    assert!(r["env_steps_per_s"].as_f64().unwrap() > 0.0);
}

/// A scenario small enough for tests: two tiny agents, 6 test episodes.
const SMOKE: &str = r#"
schema = 1
name = "smoke"
[testset]
generate = { n = 6, seed = 1, appear_step = 2 }
[[agents]]
name = "reach"
env = { reward = { kind = "dtr" }, episode = { p_obs = 0.0 } }
train = { total_steps = 400, learning_starts = 50, batch_size = 32, eval_every = 0, eval_episodes = 1, log_every = 200, ddpg = { actor_hidden = [32, 32], critic_hidden = [32, 32] } }
[eval]
controllers = ["straight_line", "agent:reach"]
[sweep]
seeds = [0, 1]
grid = { "env.control.max_step_m" = [0.05, 0.04] }
[[regress]]
controller = "straight_line"
metric = "collision"
stat = "mean"
direction = "lower_is_better"
tolerance = { abs = 0.0 }
[[regress]]
controller = "agent:reach"
metric = "e_mm"
stat = "mean"
direction = "lower_is_better"
tolerance = { rel = 0.01 }
"#;

fn write_smoke(dir: &std::path::Path) -> std::path::PathBuf {
    let p = dir.join("smoke.toml");
    std::fs::write(&p, SMOKE).unwrap();
    p
}

fn files_named(dir: &std::path::Path, name: &str) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().is_some_and(|n| n == name) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_shipped_scenarios_validate() {
    let out = harness()
        .arg("validate")
        .arg(repo().join("scenarios"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(
        s.contains(
            "quickstart.toml (1 cells × 2 seeds, 1 agents, 50 test episodes; the arm reaches \
             100 % of env.episode.workspace, 125 of 125 grid points)"
        ),
        "{s}"
    );
}

#[test]
fn every_class_of_bad_input_is_rejected_naming_the_field_without_a_panic() {
    let d = tmpdir("bad");
    let base = SMOKE.to_string();
    let csv_ok = "id,start_x,start_y,start_z,goal_x,goal_y,goal_z,obstacle_x,obstacle_y,obstacle_z,obstacle_present,appear_step\n0,0.8,-0.2,0.7,0.9,0.2,0.7,0.9,0.0,0.6,1,0\n";
    std::fs::write(d.join("wrongcols.csv"), "id,start_x\n0,0.8\n").unwrap();
    std::fs::write(d.join("short.csv"), format!("{csv_ok}1,0.8,0.1\n")).unwrap();
    std::fs::write(
        d.join("nan.csv"),
        csv_ok.replace("0.9,0.2,0.7", "0.9,abc,0.7"),
    )
    .unwrap();
    std::fs::write(
        d.join("outside.csv"),
        csv_ok.replace("0.9,0.2,0.7", "2.9,0.2,0.7"),
    )
    .unwrap();
    let file_ts = |f: &str| {
        base.replace(
            "generate = { n = 6, seed = 1, appear_step = 2 }",
            &format!("file = \"{f}\""),
        )
    };
    let cases: Vec<(&str, String, &str)> = vec![
        ("unknown field", base.replace("name = \"smoke\"", "name = \"smoke\"\ncolour = 3"), "colour"),
        ("wrong type", base.replace("seeds = [0, 1]", "seeds = \"many\""), "sweep.seeds"),
        ("negative size", format!("{base}\n[env.episode]\nobstacle_shape = {{ kind = \"cuboid\", size_m = [-0.07, 0.1, 1.2] }}\n"), "env.episode.obstacle_shape.size_m[0]"),
        ("min > max", format!("{base}\n[env.episode]\nworkspace = {{ min_m = [1.1, -0.45, 0.6], max_m = [1.05, 0.45, 0.9] }}\n"), "env.episode.workspace.min_m[0]"),
        ("obstacle never in the workspace", format!("{base}\n[env.episode]\nobstacle_region = {{ min_m = [5.0, 5.0, 5.0], max_m = [6.0, 6.0, 6.0] }}\n"), "env.episode.obstacle_region"),
        ("out of range", format!("{base}\n[env.episode]\np_obs = 1.5\n"), "env.episode.p_obs"),
        ("unknown controller", base.replace("\"agent:reach\"]", "\"agent:nobody\"]"), "eval.controllers[1]"),
        ("bad schema", base.replace("schema = 1", "schema = 2"), "schema"),
        ("csv wrong columns", file_ts("wrongcols.csv"), "header"),
        ("csv wrong count", file_ts("short.csv"), "row"),
        ("csv malformed number", file_ts("nan.csv"), "goal_y"),
        ("csv goal outside workspace", file_ts("outside.csv"), "goal_x/y/z"),
        ("csv unreadable", file_ts("missing.csv"), "testset.file"),
        ("toml syntax", base.replace("[eval]", "[eval"), "smoke.toml:"),
        // Regression: validate said ok for a sweep axis naming an unknown field.
        ("unknown field in a sweep axis", base.replace("\"env.control.max_step_m\"", "\"env.control.max_step_mm\""), "max_step_mm"),
    ];
    for (what, text, field) in cases {
        let p = d.join("smoke.toml");
        std::fs::write(&p, text).unwrap();
        for cmd in ["validate", "sweep"] {
            let out = harness()
                .arg(cmd)
                .arg(&p)
                .args(["--out"].iter().filter(|_| cmd == "sweep"))
                .args([d.join("runs")].iter().filter(|_| cmd == "sweep"))
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(96), "{what} ({cmd}): {err}");
            assert!(
                err.contains(field),
                "{what} ({cmd}): message does not name {field}: {err}"
            );
            assert!(
                err.contains("smoke.toml") || err.contains(".csv"),
                "{what}: no file named: {err}"
            );
            assert!(!err.contains("panicked"), "{what}: {err}");
        }
    }
    assert!(!d.join("runs").exists(), "a rejected sweep started work");
}

#[test]
fn a_test_set_row_whose_goal_lies_in_the_obstacle_is_refused_naming_file_row_and_field() {
    let d = tmpdir("goalinside");
    let sc = write_smoke(&d);
    // Row 3: the obstacle stands on the goal.
    let csv = "id,start_x,start_y,start_z,goal_x,goal_y,goal_z,obstacle_x,obstacle_y,obstacle_z,obstacle_present,appear_step\n\
               0,0.8,-0.2,0.7,0.9,0.2,0.7,0.9,0.0,0.6,1,0\n\
               1,0.8,-0.2,0.7,0.95,0.25,0.75,0.95,0.25,0.6,1,0\n";
    let file = d.join("inside.csv");
    std::fs::write(&file, csv).unwrap();
    let out = harness()
        .arg("eval")
        .arg(&sc)
        .arg("--test-set")
        .arg(&file)
        .arg("--out")
        .arg(d.join("runs"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(96), "{err}");
    assert!(err.contains("inside.csv:3:1: goal_x/y/z"), "{err}");
    assert!(
        !d.join("runs").exists(),
        "work started on a refused test set"
    );
}

#[test]
fn testset_require_avoidance_writes_the_draw_counts_beside_the_set_and_is_reproducible() {
    let d = tmpdir("reqavoid");
    let sc = repo().join("scenarios/benchmark/static.toml");
    let draw = |name: &str| {
        let out = d.join(name);
        let r = harness()
            .arg("testset")
            .arg(&sc)
            .args(["--require-avoidance", "--n", "8", "--seed", "5", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert_success(&r);
        out
    };
    let (a, b) = (draw("a.csv"), draw("b.csv"));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("a.draws.json")).unwrap()).unwrap();
    let reasons: u64 = report["reasons"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(report["kept"].as_u64(), Some(8));
    assert_eq!(reasons, report["rejected"].as_u64().unwrap(), "{report}");
    assert_eq!(
        report["candidates"].as_u64().unwrap(),
        8 + report["rejected"].as_u64().unwrap()
    );
}

/// Regressions: a bad `env` field given on the command line was named after the first agent's
/// copy (`agents.env.…`), and wrapped errors printed their message twice (`X: X`).
#[test]
fn a_bad_env_override_is_named_once_and_after_the_scenarios_env() {
    let d = tmpdir("envfield");
    let sc = write_smoke(&d);
    let out = harness()
        .arg("validate")
        .arg(&sc)
        .args(["-s", "env.bogus=1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(96), "{err}");
    assert!(
        err.contains(": env.bogus:") && !err.contains("agents"),
        "{err}"
    );
    assert_eq!(err.matches("unknown field `bogus`").count(), 1, "{err}");
    let sweep = harness()
        .arg("sweep")
        .arg(&sc)
        .args(["-s", "env.bogus=1", "--out"])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&sweep.stderr);
    assert_eq!(sweep.status.code(), Some(96), "{err}");
    assert_eq!(err.matches("unknown field `bogus`").count(), 1, "{err}");
}

#[test]
fn a_smoke_sweep_with_two_seeds_and_a_two_value_grid_writes_every_job_and_a_report() {
    let d = tmpdir("smoke");
    let sc = write_smoke(&d);
    let dry = harness()
        .arg("sweep")
        .arg(&sc)
        .args(["--dry-run", "--verbose", "--no-estimate"])
        .arg("--out")
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert!(dry.status.success());
    let s = String::from_utf8(dry.stdout).unwrap();
    assert!(
        s.contains("8 jobs (dry run"),
        "2 cells × 2 seeds × (1 train + 1 eval): {s}"
    );
    assert!(s.contains("    env.control.max_step_m = 0.04\n"), "{s}");
    assert!(!d.join("runs").exists(), "--dry-run did work");
    let out = harness()
        .arg("sweep")
        .arg(&sc)
        .args(["--jobs", "2", "--out"])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    let run = d.join("runs/smoke");
    assert_eq!(files_named(&run, "episodes.csv").len(), 4);
    assert_eq!(files_named(&run, "steps.csv").len(), 4);
    assert_eq!(files_named(&run, "episodes.parquet").len(), 4);
    assert_eq!(files_named(&run, "steps.parquet").len(), 4);
    assert_eq!(files_named(&run, "agent-reach.safetensors").len(), 4);
    assert_eq!(files_named(&run, "config.toml").len(), 4);
    let status = std::fs::read_to_string(run.join("smoke/cell-1/seed-0/job-eval.json")).unwrap();
    assert!(
        status.contains("\"status\": \"done\"") && status.contains("git_commit"),
        "{status}"
    );
    let ep = std::fs::read_to_string(run.join("smoke/cell-0/seed-1/episodes.csv")).unwrap();
    assert_eq!(
        ep.lines().count(),
        1 + 2 * 6,
        "two controllers × six episodes"
    );
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        report.contains("| smoke | cell-1 (max_step_m=0.04) | agent:reach | as_given | 12 (2) |"),
        "{report}"
    );
    assert!(report.contains("paper Table 1"));
    // Two seeds: the across-seed table (per-seed statistic, then mean ± t half-width).
    assert!(
        report.contains("Across seeds")
            && report.contains("| smoke | cell-1 | agent:reach | as_given | 2 |"),
        "{report}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let g = &summary[0];
    assert_eq!(g["seeds"].as_u64(), Some(2), "{g}");
    assert!(g["seeds_e_mean_hw_mm"].as_f64().unwrap() >= 0.0, "{g}");
    // The report is byte-stable for the same data.
    let again = harness().arg("report").arg(&run).output().unwrap();
    assert!(again.status.success());
    assert_eq!(
        std::fs::read_to_string(run.join("report.md")).unwrap(),
        report
    );
}

fn without_wall_time(csv: &str) -> String {
    csv.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn a_killed_sweep_resumes_without_redoing_finished_jobs_and_ends_identical() {
    let d = tmpdir("resume");
    let sc = write_smoke(&d);
    let bigger = SMOKE.replace("total_steps = 400", "total_steps = 1500");
    std::fs::write(&sc, &bigger).unwrap();
    // Reference: an uninterrupted run.
    let r = harness()
        .arg("sweep")
        .arg(&sc)
        .args(["--jobs", "1", "--out"])
        .arg(d.join("ref"))
        .output()
        .unwrap();
    assert_success(&r);
    // Interrupted run: kill it once some but not all train jobs are done.
    let mut child = harness()
        .arg("sweep")
        .arg(&sc)
        .args(["--jobs", "1", "--out"])
        .arg(d.join("cut"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    loop {
        let done = files_named(&d.join("cut"), "agent-reach.safetensors").len();
        if done >= 1 {
            break;
        }
        assert!(t0.elapsed().as_secs() < 120, "no job finished");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let finished_before = files_named(&d.join("cut"), "agent-reach.safetensors").len();
    assert!(
        finished_before < 4,
        "the sweep finished before it could be killed"
    );
    let r2 = harness()
        .arg("sweep")
        .arg(&sc)
        .args(["--jobs", "1", "--out"])
        .arg(d.join("cut"))
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&r2.stderr);
    assert!(r2.status.success(), "{log}");
    assert!(
        log.contains(&format!("{finished_before} skipped"))
            || log.matches("skipped (already done)").count() >= finished_before,
        "{log}"
    );
    for (a, b) in files_named(&d.join("ref"), "episodes.csv")
        .iter()
        .zip(files_named(&d.join("cut"), "episodes.csv"))
    {
        let (x, y) = (
            std::fs::read_to_string(a).unwrap(),
            std::fs::read_to_string(&b).unwrap(),
        );
        assert_eq!(
            without_wall_time(&x),
            without_wall_time(&y),
            "{} differs after resume",
            b.display()
        );
    }
    // A changed configuration is refused, not mixed in.
    let changed = harness()
        .arg("sweep")
        .arg(&sc)
        .args([
            "--jobs",
            "1",
            "-s",
            "agents.reach.train.batch_size=16",
            "--out",
        ])
        .arg(d.join("cut"))
        .output()
        .unwrap();
    assert_eq!(changed.status.code(), Some(96));
    assert!(String::from_utf8_lossy(&changed.stderr).contains("different configuration"));
}

#[test]
fn check_passes_against_its_own_baseline_and_exits_100_against_a_doctored_one() {
    let d = tmpdir("check");
    let sc = write_smoke(&d);
    let out = harness()
        .arg("sweep")
        .arg(&sc)
        .args(["-s", "sweep.seeds=[0]", "-s", "sweep.grid={}", "--out"])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    let run = d.join("runs/smoke");
    let base = d.join("baseline");
    assert!(harness()
        .arg("baseline")
        .arg(&run)
        .arg("--to")
        .arg(&base)
        .status()
        .unwrap()
        .success());
    let ok = harness()
        .arg("check")
        .arg(&run)
        .arg("--baseline")
        .arg(&base)
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("| ok |"));
    // Doctor the baseline: claim the agent was 10× more accurate.
    let text = std::fs::read_to_string(base.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for g in v.as_array_mut().unwrap() {
        if g["controller"] == "agent:reach" {
            let m = g["e_mean_mm"].as_f64().unwrap();
            g["e_mean_mm"] = serde_json::json!(m / 10.0);
        }
    }
    std::fs::write(
        base.join("summary.json"),
        serde_json::to_string(&v).unwrap(),
    )
    .unwrap();
    let bad = harness()
        .arg("check")
        .arg(&run)
        .arg("--baseline")
        .arg(&base)
        .output()
        .unwrap();
    assert_eq!(
        bad.status.code(),
        Some(100),
        "{}",
        String::from_utf8_lossy(&bad.stdout)
    );
    assert!(String::from_utf8_lossy(&bad.stdout).contains("REGRESSION"));
}

#[test]
fn the_embedded_default_sweep_runs_and_prints_a_table1_style_result() {
    let d = tmpdir("embedded");
    let out = harness()
        .args([
            "sweep",
            "-s",
            "agents.reach.train.total_steps=200",
            "-s",
            "agents.reach.train.ddpg.actor_hidden=[32,32]",
            "-s",
            "agents.reach.train.ddpg.critic_hidden=[32,32]",
            "--out",
        ])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    // The terminal gets the headline table: the learned agent with the obstacle.
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(s.starts_with("| scenario | cell | system |"), "{s}");
    assert!(s.contains("| quickstart | cell-0 | agent:reach | "), "{s}");
    assert!(s.contains("quickstart/report.md (or --wide)"), "{s}");
    let rows = s.lines().filter(|l| l.starts_with('|'));
    assert!(rows.into_iter().all(|l| l.chars().count() <= 100), "{s}");
    // report.md has every controller and variant, with the paper's tables beside them.
    let md = std::fs::read_to_string(d.join("runs/quickstart/report.md")).unwrap();
    assert!(
        md.contains("| quickstart | cell-0 | straight_line | with_obstacle | 100 (2) |"),
        "{md}"
    );
    assert!(
        md.contains("| quickstart | cell-0 | agent:reach | without_obstacle | 100 (2) |"),
        "{md}"
    );
    assert!(
        md.contains("paper Table 1 (simulation)") && md.contains("3.84 ± 1.83"),
        "{md}"
    );
}

#[test]
fn a_two_agent_controller_records_which_agent_acted_at_every_step() {
    let d = tmpdir("two");
    let sc = d.join("two.toml");
    std::fs::write(
        &sc,
        r#"
schema = 1
name = "two"
[testset]
generate = { n = 4, seed = 3, appear_step = 0 }
[[agents]]
name = "avoid"
train = { total_steps = 150, learning_starts = 50, batch_size = 16, eval_episodes = 0, eval_every = 0, log_every = 150, ddpg = { actor_hidden = [16], critic_hidden = [16] } }
[[agents]]
name = "reach"
env = { reward = { kind = "dtr" }, episode = { p_obs = 0.0 } }
train = { total_steps = 150, learning_starts = 50, batch_size = 16, eval_episodes = 0, eval_every = 0, log_every = 150, ddpg = { actor_hidden = [16], critic_hidden = [16] } }
[decision]
threshold = 0.25
[eval]
controllers = ["two_agent:avoid,reach"]
"#,
    )
    .unwrap();
    let out = harness()
        .arg("sweep")
        .arg(&sc)
        .arg("--out")
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    // The new summary.csv reads back with the comma inside the controller name quoted.
    let summary = harness::results::io::read_frame(&d.join("runs/two/summary.csv")).unwrap();
    let ctrl = summary.column("controller").unwrap().str().unwrap().clone();
    assert!(ctrl.into_iter().all(|c| c == Some("two_agent:avoid,reach")));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("runs/two/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary.width(), json[0].as_object().unwrap().len());
    let dir = d.join("runs/two/two/cell-0/seed-0");
    let steps = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
    let mut lines = steps.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    // The controller name is quoted (it contains a comma): index columns from the end.
    let from_end = |name: &str| header.len() - header.iter().rposition(|c| *c == name).unwrap();
    let at = |l: &str, k: usize| -> String { l.rsplit(',').nth(k - 1).unwrap().to_string() };
    let ia = from_end("acting");
    let mut seen = [0; 3];
    for l in lines {
        let acting: usize = at(l, ia).parse().unwrap();
        assert!(acting == 1 || acting == 2, "{l}");
        seen[acting] += 1;
    }
    let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    let eh: Vec<&str> = episodes.lines().next().unwrap().split(',').collect();
    let end = |name: &str| eh.len() - eh.iter().rposition(|c| *c == name).unwrap();
    let (c1, c2, cs) = (end("agent1_steps"), end("agent2_steps"), end("steps"));
    let (mut a1, mut a2) = (0, 0);
    for l in episodes.lines().skip(1) {
        let num = |k: usize| -> u32 { at(l, k).parse().unwrap() };
        let (x, y, n) = (num(c1), num(c2), num(cs));
        assert_eq!(x + y, n, "every step is attributed to one agent");
        a1 += x;
        a2 += y;
    }
    assert_eq!((a1 as usize, a2 as usize), (seen[1], seen[2]));
}

#[test]
fn eval_json_prints_the_summary_and_test_set_replaces_the_episodes() {
    let d = tmpdir("evaljson");
    let sc = write_smoke(&d);
    let base = ["-s", "sweep.seeds=[0]", "-s", "sweep.grid={}"];
    // Run from a folder outside the repository: the provenance comes from the build.
    let out = harness()
        .current_dir(&d)
        .arg("sweep")
        .arg(&sc)
        .args(base)
        .arg("--out")
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    let record: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("runs/smoke/smoke/cell-0/seed-0/job-eval.json")).unwrap(),
    )
    .unwrap();
    let head = Command::new("git")
        .arg("-C")
        .arg(repo())
        .args(["rev-parse", "HEAD"])
        .output();
    match head {
        Ok(h) if h.status.success() => {
            assert_eq!(record["git_source"], "build", "{record}");
            assert_eq!(
                record["git_commit"].as_str().unwrap(),
                String::from_utf8_lossy(&h.stdout).trim(),
                "{record}"
            );
        }
        _ => eprintln!("skipped the provenance check: no git repository around the sources"),
    }
    assert_eq!(record["status"], "done");
    assert_eq!(
        record["regress"].as_array().map(Vec::len),
        Some(2),
        "{record}"
    );
    let ev = harness()
        .arg("eval")
        .arg(&sc)
        .args(base)
        .args(["--json", "--out"])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&ev);
    let v: serde_json::Value = serde_json::from_slice(&ev.stdout).expect("JSON on stdout");
    let g = &v.as_array().unwrap()[0];
    for k in [
        "e_mean_mm",
        "e_std_mm",
        "e_max_mm",
        "collisions",
        "success_rate",
        "episodes",
    ] {
        assert!(!g[k].is_null(), "{k} missing in {g}");
    }
    assert_eq!(g["episodes"].as_u64(), Some(6));
    // One set of names: --json prints exactly the records of summary.json, and summary.csv
    // has the same columns in the same order.
    let run = d.join("runs").join("smoke");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(v, summary);
    let csv = std::fs::read_to_string(run.join("summary.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let keys: Vec<&str> = g.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    assert_eq!(header, keys);
    // A fresh test set from another seed, evaluated under another name.
    let csv = d.join("fresh.csv");
    assert!(harness()
        .arg("testset")
        .arg(&sc)
        .args(["--seed", "99", "--n", "3", "--out"])
        .arg(&csv)
        .status()
        .unwrap()
        .success());
    let fresh = harness()
        .arg("sweep")
        .arg(&sc)
        .args(base)
        .arg("--test-set")
        .arg(&csv)
        .args(["--name", "fresh", "--json", "--out"])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&fresh);
    let v: serde_json::Value = serde_json::from_slice(&fresh.stdout).unwrap();
    assert_eq!(v[0]["episodes"].as_u64(), Some(3));
}

#[test]
fn agents_with_a_checkpoint_are_evaluated_without_training_and_a_missing_one_is_a_config_error() {
    let d = tmpdir("ckpt");
    let tiny = r#"train = { total_steps = 120, learning_starts = 50, batch_size = 16, eval_episodes = 0, eval_every = 0, log_every = 120, ddpg = { actor_hidden = [16], critic_hidden = [16] } }"#;
    let train = d.join("train.toml");
    let common = r#"
[env.observation]
goal_delta = true
obstacle_vector = true
[testset]
generate = { n = 3, seed = 5, appear_step = 0 }
"#;
    std::fs::write(
        &train,
        format!("schema = 1\nname = \"train\"\n{common}[[agents]]\nname = \"a\"\n{tiny}\n[eval]\ncontrollers = [\"agent:a\"]\n"),
    )
    .unwrap();
    let out = harness()
        .arg("train")
        .arg(&train)
        .arg("--out")
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    let ckpt = d.join("runs/train/train/cell-0/seed-0/agent-a.safetensors");
    assert!(ckpt.is_file());
    std::fs::copy(&ckpt, d.join("a.safetensors")).unwrap();
    let eval = d.join("eval.toml");
    std::fs::write(
        &eval,
        format!("schema = 1\nname = \"eval\"\n{common}[[agents]]\nname = \"a\"\ncheckpoint = \"a.safetensors\"\n[eval]\ncontrollers = [\"agent:a\", \"two_agent:a,a\"]\n"),
    )
    .unwrap();
    let out = harness()
        .arg("sweep")
        .arg(&eval)
        .args(["--json", "--out"])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    let job = d.join("runs/eval/eval/cell-0/seed-0");
    assert!(job.join("episodes.csv").is_file());
    assert!(
        !job.join("job-train-a.json").exists() && !job.join("agent-a.safetensors").exists(),
        "no training for an agent with a checkpoint"
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v.as_array().unwrap().len(), 2);
    // A missing file is named before any work starts.
    std::fs::write(
        &eval,
        std::fs::read_to_string(&eval)
            .unwrap()
            .replace("a.safetensors", "missing.safetensors"),
    )
    .unwrap();
    let out = harness().arg("validate").arg(&eval).output().unwrap();
    assert_eq!(out.status.code(), Some(96));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("agents[0].checkpoint") && err.contains("missing.safetensors"),
        "{err}"
    );
    // The observation the actor was trained on is enforced at evaluation.
    std::fs::write(
        &eval,
        "schema = 1\nname = \"eval2\"\n[testset]\ngenerate = { n = 3, seed = 5 }\n[[agents]]\nname = \"a\"\ncheckpoint = \"a.safetensors\"\n[eval]\ncontrollers = [\"agent:a\"]\n",
    )
    .unwrap();
    let out = harness()
        .arg("sweep")
        .arg(&eval)
        .arg("--out")
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(101));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("17 inputs") && err.contains("gives 11"),
        "{err}"
    );
}

#[test]
fn agents_must_share_the_scenarios_observation() {
    let d = tmpdir("obsmismatch");
    let sc = d.join("m.toml");
    std::fs::write(
        &sc,
        r#"
schema = 1
name = "m"
[testset]
generate = { n = 3, seed = 5 }
[[agents]]
name = "a"
env = { observation = { goal_delta = true } }
[eval]
controllers = ["agent:a"]
"#,
    )
    .unwrap();
    let out = harness().arg("validate").arg(&sc).output().unwrap();
    assert_eq!(out.status.code(), Some(96));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("agents[0].env.observation"), "{err}");
}

#[test]
fn a_training_job_reports_step_reward_and_speed_while_it_runs_and_logs_progress_csv() {
    let out = tmpdir("live-progress");
    let run = |every: &str| {
        let _ = std::fs::remove_dir_all(&out);
        harness()
            .args(["train", "../scenarios/smoke.toml", "--jobs", "1", "--out"])
            .arg(&out)
            .args(["-s", "sweep.seeds=[0]"])
            .env("CI", "true")
            .env("HARNESS_PROGRESS_S", every)
            .output()
            .unwrap()
    };
    let o = run("0.05");
    assert_success(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    let status: Vec<&str> = err.lines().filter(|l| l.contains(": step ")).collect();
    assert!(status.len() >= 3, "status lines while training:\n{err}");
    for l in &status {
        assert!(
            l.contains("/6000 (") && l.contains("reward") && l.contains("steps/s, ETA"),
            "{l}"
        );
    }
    assert!(
        status
            .iter()
            .any(|l| l.contains("reached ") && !l.contains("reward –")),
        "a status after the first logging interval shows its reward:\n{err}"
    );
    let csv =
        std::fs::read_to_string(out.join("smoke/smoke/cell-0/seed-0/progress-reach.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "step,episodes,episode_reward,final_distance_m,reached_rate,critic_loss,actor_loss,q_mean,updates,wall_s,steps_per_s"
    );
    let steps: Vec<u64> = lines
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(
        steps,
        [1000, 2000, 3000, 4000, 5000, 6000],
        "one row per log_every"
    );
    // The control: with a long interval the same job prints no status line.
    let o = run("1000");
    assert_success(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains(": step "), "{err}");
}

/// A straight-line scenario of `n` generated episodes, in `pool` where given.
fn pool_member(name: &str, n: usize, seed: u64, pool: Option<&str>) -> String {
    let report = pool.map_or(String::new(), |p| format!("[report]\npool = \"{p}\"\n"));
    format!(
        "schema = 1\nname = \"{name}\"\n{report}[testset]\ngenerate = {{ n = {n}, seed = {seed}, appear_step = 2 }}\n\
         [eval]\ncontrollers = [\"straight_line\"]\nwithout_obstacle = false\n"
    )
}

#[test]
fn scenarios_that_name_one_pool_are_reported_together_and_a_renamed_pool_redoes_no_job() {
    let d = tmpdir("pools");
    let dir = d.join("scenarios");
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, n: usize, seed: u64, pool: Option<&str>| {
        std::fs::write(
            dir.join(format!("{name}.toml")),
            pool_member(name, n, seed, pool),
        )
        .unwrap()
    };
    write("a", 4, 1, Some("suites"));
    write("b", 6, 2, Some("suites"));
    write("c", 3, 3, None);
    let eval = || {
        let out = harness()
            .arg("eval")
            .arg(&dir)
            .args(["--json", "--no-figures", "--name", "pools", "--out"])
            .arg(d.join("runs"))
            .output()
            .unwrap();
        assert_success(&out);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
        (v, String::from_utf8_lossy(&out.stderr).to_string())
    };
    let (v, _) = eval();
    let groups = v.as_array().unwrap();
    let of = |s: &str| groups.iter().find(|g| g["scenario"] == s).cloned();
    let (a, b) = (of("a").unwrap(), of("b").unwrap());
    let pooled = of("pooled:suites").expect("a pooled group");
    assert_eq!(pooled["episodes"].as_u64(), Some(10), "{pooled}");
    assert_eq!(pooled["pooled_scenarios"].as_u64(), Some(2));
    assert!(a["pooled_scenarios"].is_null());
    let k = a["collisions"].as_u64().unwrap() + b["collisions"].as_u64().unwrap();
    assert_eq!(pooled["collisions"].as_u64(), Some(k));
    let (_, hi) = harness::stats::wilson95(k as usize, 10);
    assert_eq!(pooled["collision_ci95_hi"].as_f64(), Some(hi));
    let max_e = a["e_max_mm"]
        .as_f64()
        .unwrap()
        .max(b["e_max_mm"].as_f64().unwrap());
    assert_eq!(pooled["e_max_mm"].as_f64(), Some(max_e));
    // c names no pool: it stands alone, and no pool of one scenario is made.
    assert_eq!(groups.len(), 4, "{v}");
    // Renamed: every job is skipped as done, and the report regroups.
    write("b", 6, 2, Some("other"));
    let (v, stderr) = eval();
    assert!(stderr.contains("0 run, 3 skipped"), "{stderr}");
    let groups = v.as_array().unwrap();
    assert!(
        groups.iter().all(|g| g["pooled_scenarios"].is_null()),
        "{v}"
    );
    assert_eq!(groups.len(), 3);
}

#[test]
fn a_pool_name_that_is_not_a_plain_name_is_refused_naming_the_field() {
    let d = tmpdir("badpool");
    let sc = d.join("bad.toml");
    std::fs::write(&sc, pool_member("bad", 2, 1, Some("two words"))).unwrap();
    let out = harness().arg("validate").arg(&sc).output().unwrap();
    assert_eq!(out.status.code(), Some(96));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("report.pool") && err.contains("bad.toml"),
        "{err}"
    );
}

#[test]
fn a_headline_that_names_no_controller_is_refused_and_one_not_run_leaves_the_default() {
    let d = tmpdir("headline");
    let sc = d.join("h.toml");
    let with = |h: &str| {
        format!(
            "{}[report]\nheadline = \"{h}\"\n",
            pool_member("h", 2, 1, None)
        )
    };
    std::fs::write(&sc, with("no_such_controller")).unwrap();
    let out = harness().arg("validate").arg(&sc).output().unwrap();
    assert_eq!(out.status.code(), Some(96));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("report.headline") && err.contains("h.toml"),
        "{err}"
    );
    // A real controller this scenario does not run: valid, and the headline keeps its rule.
    std::fs::write(&sc, with("two_agent:avoid,reach")).unwrap();
    let out = harness().arg("validate").arg(&sc).output().unwrap();
    assert_success(&out);
}

#[test]
fn the_pooling_script_does_not_count_the_harness_pool_a_second_time() {
    let d = tmpdir("poolscript");
    let dir = d.join("scenarios");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, n, seed) in [("a", 4, 1), ("b", 6, 2)] {
        let text = pool_member(name, n, seed, Some("suites"));
        std::fs::write(dir.join(format!("{name}.toml")), text).unwrap();
    }
    let out = harness()
        .arg("eval")
        .arg(&dir)
        .args(["--no-figures", "--name", "pools", "--out"])
        .arg(d.join("runs"))
        .output()
        .unwrap();
    assert_success(&out);
    let script = repo().join("scripts/pool-suites.py");
    let Ok(py) = Command::new("python3")
        .arg(&script)
        .arg(d.join("runs/pools"))
        .output()
    else {
        eprintln!("skipped: python3 is not installed");
        return;
    };
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let table = String::from_utf8_lossy(&py.stdout);
    // One row for the straight line: the 10 episodes of a and b, not 20 with `pooled:suites`.
    let row = table
        .lines()
        .find(|l| l.contains("| straight_line |"))
        .unwrap_or_else(|| panic!("no straight_line row:\n{table}"));
    assert!(row.contains("| 10 |"), "{row}");
}
