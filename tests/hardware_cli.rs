//! End-to-end: `harness eval` of the Table 2 scenario on the hardware code paths, nothing
//! changed but `-s backend.…`: against `harness emulate melfa` (a clean run that writes the Table 2
//! report, a controller that stops replying, Ctrl-C) and through the process plugin with the
//! reference driver `harness emulate driver`, compared with the simulator's own run.

#[path = "../harness/tests/common/mod.rs"]
mod common;
use common::{command as harness, repo, tmpdir};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The first `n` rows of the Table 2 points.
fn small_testset(dir: &Path, n: usize) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("scenarios/paper/testsets/table2.csv")).unwrap();
    let p = dir.join("points.csv");
    let head: Vec<&str> = text.lines().take(n + 1).collect();
    std::fs::write(&p, head.join("\n") + "\n").unwrap();
    p
}

/// Starts `harness emulate ARGS…` and returns it with the address of its first stdout line
/// (`listening on ADDR`).
fn listening(args: &[&str]) -> (Child, String) {
    let mut child = harness()
        .current_dir(repo())
        .arg("emulate")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap()
        .to_string();
    (child, addr)
}

/// Starts `harness emulate melfa` on a free port; returns the process and its address.
fn emulator(log: &Path, extra: &[&str]) -> (Child, String) {
    let log = log.to_str().unwrap();
    let mut args = vec![
        "melfa",
        "--bind",
        "127.0.0.1:0",
        "--scenario",
        "scenarios/paper/table2.toml",
        "--log",
        log,
    ];
    args.extend_from_slice(extra);
    listening(&args)
}

/// The `-s` overrides that send a run to the MELFA emulator at `addr`.
fn melfa_at(addr: &str) -> Vec<String> {
    vec![
        "backend.kind=\"melfa\"".into(),
        format!("backend.melfa.address=\"{addr}\""),
    ]
}

/// Lets a just-sent END arrive, then stops an emulator process.
fn finish(mut child: Child) {
    std::thread::sleep(Duration::from_millis(300));
    let _ = child.kill();
    let _ = child.wait();
}

fn eval(out: &Path, name: &str, points: &Path, sets: &[String]) -> Command {
    let mut c = harness();
    c.current_dir(repo())
        .args([
            "eval",
            "scenarios/paper/table2.toml",
            "--no-figures",
            "--json",
        ])
        .arg("--out")
        .arg(out)
        .args(["--name", name])
        .arg("--test-set")
        .arg(points);
    for s in sets {
        c.args(["-s", s]);
    }
    c
}

fn log_of(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Mean final error of the two-agent system per cell, from `--json` output.
fn two_agent_means(stdout: &[u8]) -> Vec<(String, String, f64)> {
    let v: serde_json::Value = serde_json::from_slice(stdout).expect("JSON on stdout");
    let groups = v.as_array().unwrap().clone();
    groups
        .iter()
        .filter(|g| g["controller"] == "two_agent:avoid,reach")
        .map(|g| {
            (
                g["cell"].as_str().unwrap().to_string(),
                g["variant"].as_str().unwrap().to_string(),
                g["e_mean_mm"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn table2_runs_through_the_melfa_client_and_emulator_and_matches_the_simulator() {
    let dir = tmpdir("melfa");
    let points = small_testset(&dir, 4);
    let log = dir.join("emulator.json");
    let (emu, addr) = emulator(&log, &[]);
    let hw = eval(&dir, "hw", &points, &melfa_at(&addr))
        .output()
        .unwrap();
    let sim = eval(&dir, "sim", &points, &[]).output().unwrap();
    finish(emu);
    assert!(
        hw.status.success(),
        "{}",
        String::from_utf8_lossy(&hw.stderr)
    );
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let (a, b) = (two_agent_means(&hw.stdout), two_agent_means(&sim.stdout));
    assert_eq!(a.len(), 4, "two cells × two variants: {a:?}");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((&x.0, &x.1), (&y.0, &y.1));
        assert!((x.2 - y.2).abs() < 1.0, "{x:?} vs {y:?}");
    }
    // The Table 2 report from the hardware path, with the paper's numbers beside it.
    let report = std::fs::read_to_string(dir.join("hw/report.md")).unwrap();
    assert!(report.contains("| table2 | head"), "{report}");
    assert!(report.contains("paper Table 2 (real robot)"));
    // One session per job, each ended with END; nothing beyond a limit was ever received.
    let l = log_of(&log);
    assert_eq!(l["sessions"], 2, "{l}");
    assert_eq!(l["ends"], 2, "{l}");
    assert!(l["move_count"].as_u64().unwrap() > 1000, "{l}");
    assert_eq!(l["violations"].as_array().unwrap().len(), 0, "{l}");
}

#[test]
fn every_injected_controller_fault_fails_the_eval_with_exit_101_naming_it_after_end() {
    for (k, (flags, names)) in [
        (&["--stop-after", "700"][..], "melfa fault: link lost"),
        (
            &["--drop-from", "500", "--drop-count", "1000000"][..],
            "melfa fault: link lost",
        ),
        (
            &["--corrupt-every", "600"][..],
            "melfa fault: corrupt reply",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let dir = tmpdir(&format!("fault{k}"));
        let points = small_testset(&dir, 2);
        let log = dir.join("emulator.json");
        let (emu, addr) = emulator(&log, flags);
        let t0 = Instant::now();
        let out = eval(&dir, "hw", &points, &melfa_at(&addr))
            .output()
            .unwrap();
        let took = t0.elapsed();
        finish(emu);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(101), "{flags:?}: {err}");
        assert!(err.contains(names), "{flags:?}: {err}");
        // The second (hardware) job is not started after the first failed.
        assert!(
            err.contains("not started after an earlier hardware job failed"),
            "{err}"
        );
        // Loss bound 100 × 14.2 ms, plus the episodes before the fault.
        assert!(took < Duration::from_secs(20), "{flags:?} took {took:?}");
        let l = log_of(&log);
        assert_eq!(l["ends"], 1, "{flags:?}: END after the fault: {l}");
        assert_eq!(l["violations"].as_array().unwrap().len(), 0, "{l}");
    }
}

#[test]
fn a_sensor_head_that_goes_silent_fails_the_eval_as_stale() {
    let dir = tmpdir("stale");
    let points = small_testset(&dir, 2);
    let (mut head, port) = listening(&[
        "head",
        "--bind",
        "127.0.0.1:0",
        "--scenario",
        "scenarios/paper/table2.toml",
        "--frames",
        "8",
        // Looking from far off the obstacle (at the episode start it would be 45 mm away:
        // an emergency stop, not a stale head).
        "--tcp-m",
        "0.72,0.4,0.85",
    ]);
    let log = dir.join("emulator.json");
    let (emu, addr) = emulator(&log, &["--realtime"]);
    // The sensor-head cell alone, physical obstacles: the serial head is the only sensor.
    let mut sets = melfa_at(&addr);
    sets.extend([
        "backend.obstacles=\"real\"".into(),
        "backend.head.kind=\"serial\"".into(),
        format!("backend.head.port=\"{port}\""),
        "sweep.zip={}".into(),
        "env.observation.d_obs_source=\"sensor_head\"".into(),
        "agents.avoid.checkpoint=\"../../agents/pretrained/avoid-head.safetensors\"".into(),
    ]);
    let out = eval(&dir, "hw", &points, &sets).output().unwrap();
    finish(emu);
    let _ = head.kill();
    let _ = head.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(101), "{err}");
    assert!(err.contains("sensor head fault: stale"), "{err}");
    let l = log_of(&log);
    assert_eq!(l["ends"], 1, "{l}");
    assert_eq!(l["violations"].as_array().unwrap().len(), 0, "{l}");
}

#[test]
fn ctrl_c_ends_the_melfa_session_with_end_and_a_non_zero_exit() {
    let dir = tmpdir("sigint");
    let points = small_testset(&dir, 10);
    let log = dir.join("emulator.json");
    let (emu, addr) = emulator(&log, &["--realtime"]);
    let run = eval(&dir, "hw", &points, &melfa_at(&addr))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let st = Command::new("kill")
        .args(["-INT", &run.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let t0 = Instant::now();
    let out = run.wait_with_output().unwrap();
    let took = t0.elapsed();
    finish(emu);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(101), "{err}");
    assert!(err.contains("interrupted (Ctrl-C)"), "{err}");
    assert!(took < Duration::from_secs(2), "took {took:?} after Ctrl-C");
    let l = log_of(&log);
    assert!(l["ends"].as_u64().unwrap() >= 1, "{l}");
    assert_eq!(l["violations"].as_array().unwrap().len(), 0, "{l}");
}

#[test]
fn table2_through_the_process_plugin_matches_the_simulator() {
    let dir = tmpdir("process");
    let points = small_testset(&dir, 3);
    let hw = eval(
        &dir,
        "hw",
        &points,
        &[
            "backend.kind=\"process\"".into(),
            "backend.process.command=[\"harness\", \"emulate\", \"driver\"]".into(),
        ],
    )
    .output()
    .unwrap();
    let sim = eval(&dir, "sim", &points, &[]).output().unwrap();
    assert!(
        hw.status.success(),
        "{}",
        String::from_utf8_lossy(&hw.stderr)
    );
    assert!(sim.status.success());
    let (a, b) = (two_agent_means(&hw.stdout), two_agent_means(&sim.stdout));
    assert_eq!(a.len(), 4);
    for (x, y) in a.iter().zip(&b) {
        assert!((x.2 - y.2).abs() < 1e-9, "{x:?} vs {y:?}");
    }
}

#[test]
fn the_python_point_mass_driver_runs_and_a_missing_sensor_head_is_a_named_fault() {
    let dir = tmpdir("python");
    let points = small_testset(&dir, 2);
    let driver = [
        "backend.kind=\"process\"".to_string(),
        "backend.process.command=[\"python3\", \"scripts/point_mass_driver.py\"]".to_string(),
    ];
    // Table 1 (ground truth): the point mass goes where it is sent, so the straight line ends
    // on the goal.
    let sets = driver.to_vec();
    let ok = harness()
        .current_dir(repo())
        .args([
            "eval",
            "scenarios/paper/table1.toml",
            "--no-figures",
            "--json",
        ])
        .arg("--out")
        .arg(&dir)
        .args(["--name", "py", "--test-set"])
        .arg(&points)
        .args(sets.iter().flat_map(|s| ["-s", s.as_str()]))
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&ok.stdout).unwrap();
    let line: Vec<&serde_json::Value> = v
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["controller"] == "straight_line")
        .collect();
    assert!(!line.is_empty());
    for g in line {
        assert!(g["e_max_mm"].as_f64().unwrap() < 1e-3, "{g}");
    }
    // Table 2's sensor-head cell needs a head the point mass does not have.
    let bad = eval(&dir, "py2", &points, &driver).output().unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(101), "{err}");
    assert!(
        err.contains("the process backend reports no sensor head"),
        "{err}"
    );
}
