//! `harness tune`: trials are ordinary runs, the study is an Optuna journal the harness reads
//! back, and a study resumes after its worker died (docs/tune.md). The sampler's own claims
//! (TPE beats random search; determinism) are unit tests in `harness/src/tune/sampler.rs`.

use std::path::Path;

mod common;
use common::harness;
use harness::tune::journal::{self, Direction, TrialState};

const STUDY: &str = "tune-potential-field";

fn tune(out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "tune",
        "scenarios/tune/potential-field.toml",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let (code, stdout, err) = harness(&args);
    assert_eq!(code, 0, "harness {args:?}: {err}");
    stdout
}

#[test]
fn trials_are_ordinary_runs_and_the_journal_reads_back_their_values() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tune(tmp.path(), &["--trials", "4"]);
    let dir = tmp.path().join(STUDY);
    let (studies, _) = journal::read(&dir.join("study.log")).unwrap();
    assert_eq!(studies.len(), 1);
    let s = &studies[0];
    assert_eq!((s.name.as_str(), s.direction), (STUDY, Direction::Maximize));
    assert_eq!(s.trials.len(), 4);
    for t in &s.trials {
        assert_eq!(t.state, TrialState::Complete, "trial {}", t.number);
        assert_eq!(t.params.len(), 4);
        // The value is the run's own statistic: its summary, averaged over the two cells.
        let run = dir.join(format!("trial-{:03}", t.number));
        let stats = harness::report::summarize(&run).unwrap();
        let want = harness::tune::objective_value(
            &stats,
            &harness::tune::Objective {
                metric: "success_rate".into(),
                controller: "potential_field".into(),
                variant: None,
            },
        );
        assert_eq!(t.value, want, "trial {}", t.number);
        assert_eq!(
            t.user_attrs["run_dir"].as_str(),
            Some(run.to_str().unwrap())
        );
    }
    assert!(out.contains("(best)") && out.contains("best.toml"), "{out}");
    // The study's page: the printed table, and its figures.
    let table = std::fs::read_to_string(dir.join("trials.md")).unwrap();
    assert!(
        table.contains("| 3 ") && table.contains("(best)"),
        "{table}"
    );
    for f in ["study-history", "study-params"] {
        let svg = std::fs::read_to_string(dir.join(format!("{f}.svg"))).unwrap();
        assert!(
            svg.contains("<svg") && dir.join(format!("{f}.png")).exists(),
            "{f}"
        );
    }
    // The best configuration is a scenario that validates as it is.
    let (code, _, err) = harness(&["validate", dir.join("best.toml").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn a_resumed_study_marks_a_dead_worker_s_trial_fail_and_continues_the_numbering() {
    let tmp = tempfile::tempdir().unwrap();
    tune(tmp.path(), &["--trials", "2"]);
    let log = tmp.path().join(STUDY).join("study.log");
    // A worker that died while trial 2 ran: its CREATE_TRIAL, and nothing after it.
    let (studies, _) = journal::read(&log).unwrap();
    let mut dead = studies[0].trials[0].clone();
    dead.number = 2;
    dead.state = TrialState::Running;
    dead.value = None;
    dead.datetime_complete = None;
    journal::Journal::new(&log)
        .append(&[journal::create_trial(0, &dead)])
        .unwrap();
    let out = tune(tmp.path(), &["--trials", "4"]);
    assert!(out.contains("[2]") && out.contains("marked FAIL"), "{out}");
    let (studies, _) = journal::read(&log).unwrap();
    let states: Vec<TrialState> = studies[0].trials.iter().map(|t| t.state).collect();
    use TrialState::*;
    assert_eq!(states, vec![Complete, Complete, Fail, Complete]);
    assert_eq!(studies[0].trials[3].number, 3);
    // Done: a further run with the same target adds nothing.
    tune(tmp.path(), &["--trials", "4"]);
    assert_eq!(journal::read(&log).unwrap().0[0].trials.len(), 4);
}

#[test]
fn a_search_space_path_the_scenario_does_not_have_is_refused_before_any_trial() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("bad.toml");
    std::fs::write(
        &file,
        r#"schema = 1
name = "bad"
[testset]
generate = { n = 2, seed = 1 }
[eval]
controllers = ["straight_line"]
[tune]
n_trials = 2
objective = { metric = "success_rate", controller = "straight_line" }
direction = "maximize"
[tune.space]
"potential_field.influence" = { float = [0.1, 0.2] }
"#,
    )
    .unwrap();
    let out = tmp.path().to_str().unwrap();
    let (code, _, err) = harness(&["tune", file.to_str().unwrap(), "--out", out]);
    assert_eq!(code, 96, "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("influence"),
        "{err}"
    );
    assert!(!tmp.path().join("bad").exists(), "nothing ran");
}

/// A study over a short Agent#2 training (600 steps, evaluated every 200) with the median
/// pruner, after a complete trial 0 whose intermediate values at every step are `prior` (put in
/// the journal by hand, so that the verdict does not hang on what 600 steps learn).
fn pruned_study(tmp: &Path, prior: f64) -> (journal::Trial, std::path::PathBuf) {
    let file = tmp.join("prune.toml");
    std::fs::write(
        &file,
        r#"schema = 1
name = "prune"
[testset]
generate = { n = 2, seed = 11 }
[[agents]]
name = "reach"
env = { reward = { kind = "dtr" }, episode = { p_obs = 0.0 } }
train = { total_steps = 600, batch_size = 32, eval_every = 200, eval_episodes = 2, log_every = 100, ddpg = { actor_hidden = [32, 32], critic_hidden = [32, 32] } }
[eval]
controllers = ["agent:reach"]
without_obstacle = false
[tune]
n_trials = 2
objective = { metric = "success_rate", controller = "agent:reach" }
direction = "maximize"
pruner = { kind = "median", n_startup_trials = 1, metric = "episode_reward" }
[tune.space]
"agents.reach.train.ddpg.gamma" = { float = [0.9, 0.99] }
"#,
    )
    .unwrap();
    let log = tmp.join("prune").join("study.log");
    let mut t0 = journal::Trial {
        number: 0,
        state: TrialState::Complete,
        value: Some(1.0),
        params: Default::default(),
        intermediate: [(200, prior), (400, prior)].into_iter().collect(),
        user_attrs: Default::default(),
        datetime_start: None,
        datetime_complete: None,
    };
    t0.user_attrs
        .insert("note".into(), "put here by the test".into());
    let j = journal::Journal::new(&log);
    j.append(&[journal::create_study("prune", Direction::Maximize)])
        .unwrap();
    j.append(&[journal::create_trial(0, &t0)]).unwrap();
    let out = tmp.to_str().unwrap();
    let (code, _, err) = harness(&["tune", file.to_str().unwrap(), "--out", out]);
    assert_eq!(code, 0, "{err}");
    let (studies, _) = journal::read(&log).unwrap();
    assert_eq!(studies[0].trials.len(), 2);
    (
        studies[0].trials[1].clone(),
        tmp.join("prune").join("trial-001"),
    )
}

fn train_steps(run: &Path) -> (Vec<u64>, serde_json::Value) {
    let mut dirs: Vec<_> = std::fs::read_dir(run.join("prune"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    let job = dirs[0].join("seed-0");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(job.join("train-reach.json")).unwrap())
            .unwrap();
    let steps = m["intervals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["step"].as_u64().unwrap())
        .collect();
    (steps, m)
}

#[test]
fn a_trial_worse_than_the_median_at_a_training_evaluation_is_pruned_and_trains_no_further() {
    // No return can exceed 10⁹: the first evaluation (step 200) is below the median.
    let tmp = tempfile::tempdir().unwrap();
    let (t, run) = pruned_study(tmp.path(), 1e9);
    assert_eq!(t.state, TrialState::Pruned);
    assert_eq!(t.intermediate.keys().copied().collect::<Vec<_>>(), [200]);
    assert_eq!(t.value, t.intermediate.get(&200).copied(), "Optuna's rule");
    let (steps, m) = train_steps(&run);
    assert_eq!(steps, [100, 200], "training stopped at the pruning step");
    assert_eq!(m["pruned_at_step"], 200);
    let job = std::fs::read_dir(run.join("prune"))
        .unwrap()
        .map(|e| e.unwrap().path().join("seed-0"))
        .find(|p| p.exists())
        .unwrap();
    assert!(
        !job.join("agent-reach.safetensors").exists(),
        "no checkpoint"
    );
    assert!(
        !job.join("job-eval.json").exists(),
        "its evaluation did not run"
    );
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(job.join("job-train-reach.json")).unwrap())
            .unwrap();
    assert_eq!(rec["status"], "pruned");
}

#[test]
fn a_trial_better_than_the_median_trains_its_full_budget_and_completes() {
    // The control: no return is below −10⁹, so the same trial is never pruned.
    let tmp = tempfile::tempdir().unwrap();
    let (t, run) = pruned_study(tmp.path(), -1e9);
    assert_eq!(t.state, TrialState::Complete);
    assert_eq!(
        t.intermediate.keys().copied().collect::<Vec<_>>(),
        [200, 400],
        "an intermediate value at every evaluation before the last step"
    );
    let (steps, m) = train_steps(&run);
    assert_eq!(steps, [100, 200, 300, 400, 500, 600]);
    assert!(m.get("pruned_at_step").is_none());
}

#[test]
fn shard_journals_merge_into_one_study_that_a_later_tune_continues() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    tune(&a, &["--trials", "2"]);
    tune(&b, &["--trials", "3", "-s", "tune.seed=1"]);
    let merged = tmp.path().join("m");
    let shard = |d: &Path| d.join(STUDY).join("study.log").display().to_string();
    let out = tune(&merged, &["--merge", &shard(&a), &shard(&b)]);
    assert!(out.contains("| 4 "), "{out}");
    let log = merged.join(STUDY).join("study.log");
    let (studies, _) = journal::read(&log).unwrap();
    let values = |d: &Path| -> Vec<Option<f64>> {
        journal::read(&d.join(STUDY).join("study.log")).unwrap().0[0]
            .trials
            .iter()
            .map(|t| t.value)
            .collect()
    };
    let want: Vec<Option<f64>> = [values(&a), values(&b)].concat();
    let got: Vec<Option<f64>> = studies[0].trials.iter().map(|t| t.value).collect();
    assert_eq!(got, want, "every shard's trials, in order");
    // Merging again over an existing study is refused: it would count trials twice.
    let (code, _, err) = harness(&[
        "tune",
        "scenarios/tune/potential-field.toml",
        "--out",
        merged.to_str().unwrap(),
        "--merge",
        &shard(&a),
    ]);
    assert_eq!(code, 96, "{err}");
    assert!(err.contains("--merge"), "{err}");
    // The merged study continues its numbering.
    tune(&merged, &["--trials", "6"]);
    let (studies, _) = journal::read(&log).unwrap();
    assert_eq!(studies[0].trials.len(), 6);
    assert_eq!(studies[0].trials[5].number, 5);
}

#[test]
fn a_pruner_metric_that_improves_against_the_study_s_direction_is_refused_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("prune-bad.toml");
    let scenario = |pruner: &str| {
        format!(
            r#"schema = 1
name = "prune-bad"
[testset]
generate = {{ n = 2, seed = 11 }}
[[agents]]
name = "reach"
env = {{ reward = {{ kind = "dtr" }}, episode = {{ p_obs = 0.0 }} }}
train = {{ total_steps = 300, eval_every = 100 }}
[eval]
controllers = ["agent:reach"]
[tune]
n_trials = 2
objective = {{ metric = "success_rate", controller = "agent:reach" }}
direction = "maximize"
pruner = {pruner}
[tune.space]
"agents.reach.train.ddpg.gamma" = {{ float = [0.9, 0.99] }}
"#
        )
    };
    let out = tmp.path().to_str().unwrap();
    for (pruner, field) in [
        (
            r#"{ kind = "median", metric = "final_distance_mm" }"#,
            "tune.pruner.metric",
        ),
        (r#"{ kind = "median", agent = "avoid" }"#, "tune.pruner"),
    ] {
        std::fs::write(&file, scenario(pruner)).unwrap();
        let (code, _, err) = harness(&["tune", file.to_str().unwrap(), "--out", out]);
        assert_eq!(code, 96, "{err}");
        assert!(
            err.contains("prune-bad.toml") && err.contains(field),
            "{field}: {err}"
        );
        assert!(!tmp.path().join("prune-bad").exists(), "nothing ran");
    }
}

/// A scenario with one straight-line controller and a one-parameter space; `objective` is the
/// `[tune]` objective's inline table.
fn small_study(dir: &Path, name: &str, episode: &str, objective: &str) -> std::path::PathBuf {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(
        &file,
        format!(
            r#"schema = 1
name = "{name}"
[env.episode]
{episode}
[testset]
generate = {{ n = 2, seed = 1 }}
[eval]
controllers = ["straight_line"]
[tune]
n_trials = 1
objective = {objective}
direction = "maximize"
[tune.space]
"env.control.max_step_m" = {{ float = [0.03, 0.05] }}
"#
        ),
    )
    .unwrap();
    file
}

#[test]
fn an_objective_metric_that_is_no_summary_field_is_refused_before_any_trial_naming_the_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let file = small_study(
        tmp.path(),
        "happy",
        "p_obs = 1.0",
        r#"{ metric = "happiness", controller = "straight_line" }"#,
    );
    let out = tmp.path().to_str().unwrap();
    for cmd in [vec!["validate"], vec!["tune", "--dry-run"], vec!["tune"]] {
        let mut args = cmd.clone();
        args.push(file.to_str().unwrap());
        if cmd[0] == "tune" {
            args.extend(["--out", out]);
        }
        let (code, _, err) = harness(&args);
        assert_eq!(code, 96, "{args:?}: {err}");
        assert!(
            err.contains("tune.objective.metric")
                && err.contains("\"happiness\"")
                && err.contains("success_rate")
                && err.contains("reached_rate"),
            "{args:?}: {err}"
        );
    }
    assert!(!tmp.path().join("happy").exists(), "nothing ran");
}

#[test]
fn a_trial_that_has_no_value_fails_and_the_trial_table_and_the_journal_say_why() {
    let tmp = tempfile::tempdir().unwrap();
    // No obstacle in any episode: the smallest clearance has no value.
    let file = small_study(
        tmp.path(),
        "clear",
        "p_obs = 0.0",
        r#"{ metric = "min_clearance_mm", controller = "straight_line" }"#,
    );
    let out = tmp.path().to_str().unwrap();
    let (code, stdout, err) = harness(&["tune", file.to_str().unwrap(), "--out", out]);
    assert_eq!(code, 0, "{err}");
    let why = "no finite min_clearance_mm of straight_line";
    assert!(stdout.contains(why), "the trial table says why: {stdout}");
    let (studies, _) = journal::read(&tmp.path().join("clear").join("study.log")).unwrap();
    let t = &studies[0].trials[0];
    assert_eq!(t.state, TrialState::Fail);
    assert!(
        t.user_attrs["fail_reason"]
            .as_str()
            .is_some_and(|r| r.contains(why)),
        "{:?}",
        t.user_attrs
    );
}
