//! End-to-end tests: run the `harness` binary as a user would and check its output and exit codes.

use std::process::Command;

fn harness() -> Command {
    Command::new(env!("CARGO_BIN_EXE_harness"))
}

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("harness-e2e-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn bench_env_json_reports_steps_per_second_for_both_modes() {
    let out = harness()
        .args(["bench", "env", "--json", "--steps", "300", "--repeats", "1"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    let res = v["results"].as_array().unwrap();
    let modes: Vec<&str> = res.iter().map(|r| r["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["kinematic", "physics"]);
    for r in res {
        assert!(r["env_steps_per_s"].as_f64().unwrap() > 0.0);
        assert_eq!(r["obstacle_present_fraction"].as_f64().unwrap(), 1.0);
    }
}

#[test]
fn sweep_on_embedded_defaults_prints_a_table1_style_result() {
    let out = harness()
        .args(["sweep", "--episodes", "6"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(s.contains("paper Table 1"), "{s}");
    assert!(
        s.contains("| 3.84 ± 1.83 | 8.39 |"),
        "paper numbers side by side: {s}"
    );
    assert!(
        s.contains("scripted straight line, kinematic mode | 6 |"),
        "{s}"
    );
    assert!(
        s.contains("scripted straight line, physics mode | 6 |"),
        "{s}"
    );
}

#[test]
fn a_bad_environment_file_exits_96_naming_file_and_field() {
    let d = tmpdir("badenv");
    let p = d.join("env.toml");
    std::fs::write(&p, "[episode]\np_obs = 1.7\n").unwrap();
    let out = harness()
        .args(["sweep", "--episodes", "2", "--env"])
        .arg(&p)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(96));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("env.toml") && err.contains("episode.p_obs"),
        "{err}"
    );
    std::fs::write(&p, "[episode]\np_obs = 0.5\nbogus = 1\n").unwrap();
    let out = harness()
        .args(["sweep", "--episodes", "2", "--env"])
        .arg(&p)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(96));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bogus"));
    let out = harness()
        .args(["sweep", "--env", "/nonexistent/env.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(96));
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
fn every_shipped_environment_file_is_valid_and_runs_in_its_own_mode() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/env");
    let mut n = 0;
    for f in std::fs::read_dir(&dir).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        let mode = if text.contains("mode = \"physics\"") {
            "physics"
        } else {
            "kinematic"
        };
        let out = harness()
            .args(["sweep", "--episodes", "2", "--env"])
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            p.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let s = String::from_utf8(out.stdout).unwrap();
        assert!(
            s.contains(&format!("{mode} mode | 2 |")),
            "{}: {s}",
            p.display()
        );
        n += 1;
    }
    assert!(n >= 2, "found {n} environment files");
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
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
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
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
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
