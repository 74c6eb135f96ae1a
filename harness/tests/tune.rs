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
                metric: "clean_success_rate".into(),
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
