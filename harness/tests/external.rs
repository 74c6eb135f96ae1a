//! External learners and policies: agents served by another process give the results of the
//! agents the harness loads itself; a policy process that fails stops the run naming it; the
//! Python Gymnasium environment passes Gymnasium's checker and matches the harness step for
//! step (docs/python.md, docs/plugins.md). The Python tests need python3 with
//! python/requirements.txt (`HARNESS_PYTHON` names the interpreter); without it they say so
//! and pass.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{episodes, harness, repo};
use harness::env::ReachAvoidEnv;
use harness::results::polars::prelude::*;
use harness::scenario;

/// Episodes of a run keyed by controller, variant and episode, without the scenario's name.
fn by_cell(run: &Path) -> Vec<DataFrame> {
    let mut e = episodes(run);
    e.sort_by(|a, b| a.0.components().skip(1).cmp(b.0.components().skip(1)));
    assert!(!e.is_empty(), "{}: no episodes", run.display());
    e.into_iter()
        .map(|(_, df)| df.drop("scenario").unwrap())
        .collect()
}

fn eval(scenario: &str, out: &Path, name: &str, env: &[(&str, String)]) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_harness"));
    cmd.current_dir(repo()).env("CI", "true");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd
        .args(["eval", scenario, "--no-figures", "--name", name, "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "harness eval {scenario}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn agents_served_by_harness_serve_policy_give_the_loaded_agents_results_to_the_last_bit() {
    let tmp = tempfile::tempdir().unwrap();
    eval("scenarios/paper/table1.toml", tmp.path(), "loaded", &[]);
    eval(
        "scenarios/external/table1-served.toml",
        tmp.path(),
        "served",
        &[],
    );
    let (a, b) = (
        by_cell(&tmp.path().join("loaded")),
        by_cell(&tmp.path().join("served")),
    );
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!(x.equals_missing(y), "episodes differ:\n{x}\n{y}");
    }
}

/// `harness eval` of Table 1 with the one controller `process:sh SCRIPT`, whose script is
/// `body`: (exit code, stderr).
fn failing_policy(body: &str, set: &[&str]) -> (i32, String) {
    let tmp = tempfile::tempdir().unwrap();
    let script = tmp.path().join("policy.sh");
    std::fs::write(&script, body).unwrap();
    let ctl = format!("eval.controllers=[\"process:sh {}\"]", script.display());
    let out = tmp.path().join("out");
    let mut args = vec![
        "eval",
        "scenarios/paper/table1.toml",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
        "-s",
        &ctl,
        "-s",
        "eval.without_obstacle=false",
        "-s",
        "regress=[]",
    ];
    for s in set {
        args.extend(["-s", s]);
    }
    let (code, _, err) = harness(&args);
    (code, err)
}

const HELLO: &str =
    "read l; echo '{\"ok\": true, \"version\": 1}'; read l; echo '{\"ok\": true}'\n";

#[test]
fn a_policy_process_that_exits_hangs_or_answers_garbage_stops_the_run_with_exit_101_naming_it() {
    let cases = [
        (
            "read l; exit 3\n".to_string(),
            "exited before answering `hello`",
        ),
        (
            format!("{HELLO}read l; exec sleep 20\n"),
            "did not answer `act` within 0.5 s",
        ),
        (
            format!("{HELLO}read l; echo 'not json'; exec sleep 5\n"),
            "malformed reply to `act`",
        ),
        (
            format!("{HELLO}read l; echo '{{\"ok\": true, \"action\": [0.1]}}'; exec sleep 5\n"),
            "expected 3 finite values",
        ),
        (
            format!(
                "{HELLO}read l; echo '{{\"ok\": false, \"error\": \"no GPU\"}}'; exec sleep 5\n"
            ),
            "reported on `act`: no GPU",
        ),
    ];
    for (body, want) in cases {
        let t0 = std::time::Instant::now();
        let (code, err) = failing_policy(&body, &["process_policy.timeout_s=0.5"]);
        assert_eq!(code, 101, "{want}: {err}");
        assert!(
            err.contains(want) && err.contains("policy.sh"),
            "{want}: {err}"
        );
        assert!(
            t0.elapsed().as_secs_f64() < 15.0,
            "{want}: {:?}",
            t0.elapsed()
        );
    }
}

/// The Python interpreter with python/requirements.txt, or `None` (after saying why).
fn python() -> Option<String> {
    let py = std::env::var("HARNESS_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py)
        .args(["-c", "import gymnasium, numpy, safetensors"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!(
            "skipped: {py} lacks gymnasium, numpy or safetensors \
             (pip install -r python/requirements.txt, or set HARNESS_PYTHON)"
        );
    }
    ok.then_some(py)
}

/// Set (by `.ci/run`, after `pip install ./python`) when the package must be installed: the
/// package test then fails instead of skipping.
const REQUIRE_PACKAGE: &str = "HARNESS_REQUIRE_PYTHON_PACKAGE";

#[test]
fn the_installed_python_package_registers_reach_avoid_for_gymnasium_make_and_passes_check_env() {
    let Some(py) = python() else { return };
    // Outside the checkout: the installed package is imported, not python/.
    let away = tempfile::tempdir().unwrap();
    let installed = Command::new(&py)
        .current_dir(away.path())
        .args(["-c", "import reach_avoid_gym"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !installed {
        assert!(
            std::env::var_os(REQUIRE_PACKAGE).is_none(),
            "{REQUIRE_PACKAGE} is set but {py} cannot import reach_avoid_gym"
        );
        eprintln!("skipped: {py} has no reach_avoid_gym installed (pip install ./python)");
        return;
    }
    let file = repo().join("scenarios/paper/table1.toml");
    let o = Command::new(&py)
        .current_dir(away.path())
        .env("HARNESS_BIN", env!("CARGO_BIN_EXE_harness"))
        .arg(repo().join("python/tests/make_check.py"))
        .arg(&file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    let module = line["module"].as_str().unwrap();
    assert!(
        !module.starts_with(repo().join("python").to_str().unwrap()),
        "imported from the checkout, not the installed package: {module}"
    );
    let sc = scenario::load(&file, &[]).unwrap();
    let reach = sc.agents.iter().find(|a| a.name == "reach").unwrap();
    assert_eq!(
        line["obs_dim"].as_u64(),
        Some(reach.env.observation.obs_dim() as u64),
        "agent=reach gives that agent's observation"
    );
    assert!(line["reward"].as_f64().is_some_and(f64::is_finite));
}

#[test]
fn the_python_environment_passes_check_env_and_matches_the_harness_step_for_step() {
    let Some(py) = python() else { return };
    let (episode, steps) = (3usize, 40usize);
    let file = repo().join("scenarios/paper/table1.toml");
    let o = Command::new(&py)
        .current_dir(repo())
        .env("HARNESS_BIN", env!("CARGO_BIN_EXE_harness"))
        .args(["python/tests/env_check.py", file.to_str().unwrap()])
        .args([episode.to_string(), steps.to_string()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), steps + 1);

    // The same episode and actions in the harness itself.
    use agents::GoalEnv;
    let sc = scenario::load(&file, &[]).unwrap();
    let eps = sc.episodes(&file).unwrap();
    let seed = agents::seed::derive_seed(&[&sc.name, "serve-env"]);
    let mut env = ReachAvoidEnv::new(sc.env.clone(), seed).unwrap();
    let info_names = env.spec().info_names;
    let f32s = |v: &serde_json::Value| -> Vec<f32> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect()
    };
    let first = env.reset_to(eps[episode].clone()).unwrap();
    assert_eq!(f32s(&rows[0]["observation"]), first.observation);
    for (t, row) in rows[1..].iter().enumerate() {
        let t = t as f64;
        let a = [t.sin() / 2.0, t.cos() / 2.0, (2.0 * t).sin() / 2.0].map(|x| x as f32);
        let r = env.step(&a).unwrap();
        assert_eq!(f32s(&row["observation"]), r.obs.observation, "step {t}");
        assert_eq!(row["reward"].as_f64().unwrap() as f32, r.reward, "step {t}");
        assert_eq!(row["terminated"].as_bool(), Some(r.terminated));
        assert_eq!(row["truncated"].as_bool(), Some(r.truncated));
        for (n, v) in info_names.iter().zip(&r.info) {
            assert_eq!(row["info"][n].as_f64().unwrap() as f32, *v, "step {t}: {n}");
        }
    }
}

/// The summary rows of a run: (controller, variant) → the row's values by column.
fn summary(run: &Path) -> Vec<((String, String), DataFrame)> {
    let df = harness::results::io::read_frame(&run.join("summary.csv")).unwrap();
    let col = |n: &str| -> Vec<String> {
        let c = df.column(n).unwrap().str().unwrap().clone();
        c.into_iter()
            .map(|v| v.unwrap_or_default().to_string())
            .collect()
    };
    let (ctl, var) = (col("controller"), col("variant"));
    (0..df.height())
        .map(|i| ((ctl[i].clone(), var[i].clone()), df.slice(i as i64, 1)))
        .collect()
}

fn value(row: &DataFrame, n: &str) -> f64 {
    let c = row.column(n).unwrap().cast(&DataType::Float64).unwrap();
    c.f64().unwrap().get(0).unwrap()
}

#[test]
fn agents_served_by_python_reproduce_the_table1_results_within_1e4_mm() {
    let Some(py) = python() else { return };
    let tmp = tempfile::tempdir().unwrap();
    // `python3` in the scenario is the interpreter found above: its folder first on the PATH.
    let exe = Command::new(&py)
        .args(["-c", "import sys; print(sys.executable)"])
        .output()
        .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()))
        .unwrap();
    let path = format!(
        "{}:{}",
        exe.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    eval("scenarios/paper/table1.toml", tmp.path(), "loaded", &[]);
    let env = [
        ("PATH", path),
        ("SERVE_POLICY_BACKEND", "numpy".to_string()),
    ];
    eval(
        "python/examples/table1-python.toml",
        tmp.path(),
        "python",
        &env,
    );
    let (a, b) = (
        summary(&tmp.path().join("loaded")),
        summary(&tmp.path().join("python")),
    );
    assert_eq!(a.len(), b.len());
    for ((key, x), (key_py, y)) in a.iter().zip(&b) {
        assert_eq!(key, key_py);
        for n in ["collisions", "success_rate", "episodes"] {
            assert_eq!(value(x, n), value(y, n), "{key:?}: {n}");
        }
        // Table 1 is the two-agent system's: its statistics to 1e-4 mm. Float32 rounding
        // differs between numpy's BLAS and the harness' kernels; along the avoider's long
        // detours alone it grows to hundredths of a millimetre (docs/python.md).
        if key.0.starts_with("two_agent:") {
            for n in [
                "e_mean_mm",
                "e_std_mm",
                "e_max_mm",
                "ex_mean_mm",
                "ey_mean_mm",
                "ez_mean_mm",
            ] {
                let d = (value(x, n) - value(y, n)).abs();
                eprintln!(
                    "{key:?} {n}: {} vs {} (Δ {d:.1e} mm)",
                    value(x, n),
                    value(y, n)
                );
                assert!(d <= 1e-4, "{key:?} {n}: Δ {d:e} mm");
            }
        }
    }
}

#[test]
fn an_agent_with_both_a_checkpoint_and_a_process_is_refused_before_anything_runs() {
    let (code, _, err) = harness(&[
        "validate",
        "scenarios/paper/table1.toml",
        "-s",
        r#"agents.avoid.process=["python3", "p.py"]"#,
    ]);
    assert_eq!(code, 96, "{err}");
    assert!(
        err.contains("agents[0]") && err.contains("either checkpoint or process"),
        "{err}"
    );
    let (code, _, err) = harness(&[
        "validate",
        "scenarios/paper/table1.toml",
        "-s",
        "process_policy.timeout_s=0",
    ]);
    assert_eq!(code, 96, "{err}");
    assert!(err.contains("process_policy.timeout_s"), "{err}");
}
