//! What a reader meets (issue 43): scenario files that fit a screen's width, cells named in every
//! report, one meaning of `success`, a dry run that is a readable plan with its cost, and
//! refusals that say what to do.

use std::path::{Path, PathBuf};

mod common;
use common::harness;
use harness::results::summary::{read_summary, GroupStats};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn files_under(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files_under(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

fn committed(rel: &str) -> Vec<GroupStats> {
    read_summary(&root().join(rel)).unwrap()
}

#[test]
fn no_committed_scenario_line_is_longer_than_120_characters() {
    let mut files = Vec::new();
    files_under(&root().join("scenarios"), "toml", &mut files);
    assert!(files.len() > 50, "{} scenario files", files.len());
    let long: Vec<String> = files
        .iter()
        .flat_map(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            text.lines()
                .enumerate()
                .filter(|(_, l)| l.chars().count() > 120)
                .map(|(i, l)| format!("{}:{}: {} characters", f.display(), i + 1, l.len()))
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(long.is_empty(), "{}", long.join("\n"));
}

#[test]
fn every_summary_of_a_current_scenario_names_its_cells_in_at_most_80_characters() {
    let mut files = Vec::new();
    files_under(&root().join("reports"), "json", &mut files);
    let summaries: Vec<&PathBuf> = files
        .iter()
        .filter(|f| f.file_name().is_some_and(|n| n == "summary.json"))
        .collect();
    assert!(summaries.len() > 20, "{} summaries", summaries.len());
    // Measurements of scenario versions before named cells keep the labels they were written
    // with (their cells are not the current files' cells, so no name is given to them).
    const HISTORICAL: [&str; 3] = [
        "reports/benchmark/physics/",
        "reports/suite-agents/head-arm/",
        "reports/suite-agents/validation/",
    ];
    let current: Vec<&PathBuf> = summaries
        .into_iter()
        .filter(|f| {
            let rel = f
                .strip_prefix(root())
                .unwrap_or(f)
                .to_string_lossy()
                .replace('\\', "/");
            !HISTORICAL.iter().any(|h| rel.starts_with(h))
        })
        .collect();
    assert!(current.len() >= 14, "{} current summaries", current.len());
    for f in current {
        for g in read_summary(f).unwrap() {
            for label in [&g.key.cell, &g.key.cell_label] {
                assert!(
                    label.chars().count() <= 80,
                    "{}: {} characters: {label}",
                    f.display(),
                    label.chars().count()
                );
            }
        }
    }
    // The benchmark's cells by name, in summary and report.
    let bench = committed("reports/benchmark/summary.json");
    let cells: std::collections::BTreeSet<&str> =
        bench.iter().map(|g| g.key.cell.as_str()).collect();
    for name in [
        "ground-truth",
        "head",
        "head-arm",
        "head-three-rings",
        "head-three-rings-ensemble",
    ] {
        assert!(cells.contains(name), "{cells:?}");
    }
    let report = std::fs::read_to_string(root().join("reports/benchmark/report.md")).unwrap();
    assert!(report.contains("### benchmark-static · head-three-rings"));
    assert!(report
        .lines()
        .all(|l| !l.starts_with('#') || l.chars().count() <= 100));
}

#[test]
fn success_means_reached_without_contact_so_the_straight_line_never_succeeds_on_a_suite() {
    let bench = committed("reports/benchmark/summary.json");
    let line: Vec<&GroupStats> = bench
        .iter()
        .filter(|g| g.key.controller == "straight_line" && g.key.variant == "with_obstacle")
        .filter(|g| g.key.scenario != "benchmark-paper-strict")
        .collect();
    assert!(line.len() >= 30, "six suites and their pool, five cells");
    for g in line {
        assert_eq!(
            g.collisions, g.episodes,
            "{:?}: touches in every episode",
            g.key
        );
        assert_eq!(g.success_rate, Some(0.0), "{:?}", g.key);
        assert!(
            g.reached_rate > 0.9,
            "{:?}: it does reach: {}",
            g.key,
            g.reached_rate
        );
    }
}

#[test]
fn a_summary_of_the_layout_before_success_meant_no_contact_is_refused_with_the_migration() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("summary.json");
    std::fs::write(
        &f,
        r#"[{"scenario": "s", "cell": "cell-0", "success_rate": 1.0, "clean_success_rate": 0.0}]"#,
    )
    .unwrap();
    let e = read_summary(&f).unwrap_err().to_string();
    assert!(
        e.contains("summary.json") && e.contains("scripts/migrate-summary.py"),
        "{e}"
    );
}

#[test]
fn the_dry_run_lists_jobs_by_scenario_cell_seed_and_kind_and_ends_with_their_cost() {
    let (code, out, err) = harness(&[
        "sweep",
        "scenarios/benchmark",
        "scenarios/quickstart.toml",
        "--dry-run",
        "--no-estimate",
    ]);
    assert_eq!(code, 0, "{err}");
    let jobs: Vec<Vec<&str>> = out
        .lines()
        .take_while(|l| !l.is_empty())
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(jobs.len(), 32 + 4, "{out}");
    assert!(out.lines().all(|l| l.chars().count() <= 120), "{out}");
    // Sorted: scenarios by name, cells in their file's order, train before eval.
    let static_cells: Vec<&str> = jobs
        .iter()
        .filter(|j| j[0] == "benchmark-static")
        .map(|j| j[1])
        .collect();
    assert_eq!(
        static_cells,
        [
            "ground-truth",
            "head",
            "head-arm",
            "head-three-rings",
            "head-three-rings-ensemble"
        ]
    );
    let scenarios: Vec<&str> = jobs.iter().map(|j| j[0]).collect();
    let mut sorted = scenarios.clone();
    sorted.sort();
    assert_eq!(scenarios, sorted);
    let quick: Vec<String> = jobs
        .iter()
        .filter(|j| j[0] == "quickstart")
        .map(|j| j[2..4].join(" "))
        .collect();
    assert_eq!(
        quick,
        [
            "seed-0 train",
            "seed-0 eval:",
            "seed-1 train",
            "seed-1 eval:"
        ]
    );
    assert!(
        out.contains("\n36 jobs (dry run: nothing was run)\n"),
        "{out}"
    );
    assert!(out.contains("  train: 2 jobs, 8,000 env steps\n"), "{out}");
    // 30 suite jobs of 8 controllers × 2 variants × 200 episodes, 2 of paper-strict's 6
    // controllers, 2 of the quick start's 2 controllers × 2 variants × 50 episodes.
    let episodes = 30 * 8 * 2 * 200 + 2 * 6 * 2 * 200 + 2 * 2 * 2 * 50;
    assert!(
        out.contains(&format!(
            "  eval:  34 jobs, {} episodes\n",
            thousands(episodes)
        )),
        "{out}"
    );
    assert!(!out.contains("estimated"), "--no-estimate: {out}");
}

fn thousands(n: usize) -> String {
    harness::results::thousands(n as u64)
}

#[test]
fn the_dry_run_estimates_the_wall_time_from_rates_measured_here_and_verbose_shows_the_cells() {
    let (code, out, err) = harness(&[
        "sweep",
        "scenarios/paper/table2.toml",
        "--dry-run",
        "--verbose",
        "--jobs",
        "2",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("estimated wall time on 2 threads: ") && out.contains("measured here in"),
        "{out}"
    );
    assert!(
        out.contains("    env.observation.d_obs_source = \"sensor_head\"\n"),
        "the head cell's settings: {out}"
    );
}

#[test]
fn restricting_a_suite_to_some_controllers_drops_the_other_controllers_rules_with_a_warning() {
    let (code, out, err) = harness(&[
        "sweep",
        "scenarios/benchmark/static.toml",
        "-s",
        r#"eval.controllers=["straight_line", "potential_field"]"#,
        "--dry-run",
        "--no-estimate",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("eval: 2 controllers"), "{out}");
    assert!(
        err.contains("warning: benchmark-static: ")
            && err.contains("about \"two_agent:avoid,reach\" dropped"),
        "{err}"
    );
    assert!(
        !err.contains("about \"straight_line\""),
        "the kept controllers keep their rules: {err}"
    );
    // The file's own mistakes are still refused: a rule naming a controller the file lacks.
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("bad.toml");
    std::fs::write(
        &f,
        "schema = 1\n[testset]\ngenerate = { n = 1, seed = 1 }\n[[regress]]\n\
         controller = \"potential_field\"\nmetric = \"e_mm\"\nstat = \"mean\"\n\
         direction = \"lower_is_better\"\n",
    )
    .unwrap();
    let (code, _, err) = harness(&["validate", f.to_str().unwrap()]);
    assert_eq!(code, 96, "{err}");
    assert!(err.contains("regress[0].controller"), "{err}");
}
