//! What a reader meets (issue 43): scenario files that fit a screen's width, cells named in every
//! report, one meaning of `success`, a dry run that is a readable plan with its cost, and
//! refusals that say what to do.

use std::path::{Path, PathBuf};

mod common;
use common::{harness, repo};
use harness::results::summary::{read_summary, GroupStats};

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
    read_summary(&repo().join(rel)).unwrap()
}

#[test]
fn no_committed_scenario_line_is_longer_than_120_characters() {
    let mut files = Vec::new();
    files_under(&repo().join("scenarios"), "toml", &mut files);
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
fn every_committed_summary_names_its_cells_in_at_most_80_characters() {
    let mut files = Vec::new();
    files_under(&repo().join("reports"), "json", &mut files);
    let summaries: Vec<&PathBuf> = files
        .iter()
        .filter(|f| f.file_name().is_some_and(|n| n == "summary.json"))
        .collect();
    assert!(summaries.len() > 20, "{} summaries", summaries.len());
    // Measurements made before their scenario named its cells carry names given after the fact
    // by a legend beside them (`cells.toml`, scripts/migrate-cells.py --legend), which also keeps
    // the override labels they were written with.
    for f in summaries {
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
    let report = std::fs::read_to_string(repo().join("reports/benchmark/report.md")).unwrap();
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
        .filter(|g| {
            g.key.controller == "straight_line"
                && g.key.variant == harness::results::Variant::WithObstacle
        })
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
            && err.contains("about \"paper-system\" dropped"),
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

#[test]
fn a_system_name_labels_results_and_reports_and_changes_no_number() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let run = |name: &str, sets: &[&str]| {
        let mut args = vec!["eval", "scenarios/paper/table1.toml"];
        for s in sets {
            args.extend(["-s", s]);
        }
        args.extend(["--out", out, "--name", name, "--no-figures"]);
        let (code, stdout, err) = harness(&args);
        assert_eq!(code, 0, "{err}");
        stdout
    };
    let specs = run(
        "specs",
        &[
            r#"eval.controllers=["two_agent:avoid,reach", "shielded:two_agent:avoid,reach", "straight_line"]"#,
        ],
    );
    let named = run(
        "named",
        &[
            r#"systems={ paper = "two_agent:avoid,reach" }"#,
            r#"eval.controllers=["paper", "shielded:paper", "straight_line"]"#,
        ],
    );
    assert!(specs.contains("| two_agent:avoid,reach |"), "{specs}");
    assert!(
        named.contains("| paper |"),
        "the CLI's headline names it: {named}"
    );
    let report = std::fs::read_to_string(tmp.path().join("named/report.md")).unwrap();
    assert!(
        report.contains("`paper` = `two_agent:avoid,reach`"),
        "the legend: {report}"
    );
    assert!(
        report.contains("| shielded:paper | with_obstacle |"),
        "{report}"
    );
    let a = read_summary(&tmp.path().join("specs/summary.json")).unwrap();
    let b = read_summary(&tmp.path().join("named/summary.json")).unwrap();
    assert_eq!(a.len(), b.len());
    let as_name = |c: &str| c.replace("two_agent:avoid,reach", "paper");
    for x in &a {
        let y = b
            .iter()
            .find(|y| {
                y.key.controller == as_name(&x.key.controller) && y.key.variant == x.key.variant
            })
            .unwrap_or_else(|| panic!("{:?} has no named twin", x.key));
        let (mut x, mut y) = (x.clone(), y.clone());
        x.key.controller.clear();
        y.key.controller.clear();
        x.step_time_us = None;
        y.step_time_us = None;
        assert_eq!(
            format!("{x:?}"),
            format!("{y:?}"),
            "the same episodes, the same numbers"
        );
    }
}

#[test]
fn a_system_named_like_a_controller_or_with_a_bad_spec_is_refused_by_field() {
    for (set, field) in [
        (
            r#"systems={ rrt_connect = "two_agent:avoid,reach" }"#,
            "systems.rrt_connect",
        ),
        (r#"systems={ paper = "two_agent:avoid" }"#, "systems.paper"),
    ] {
        let (code, _, err) = harness(&["validate", "scenarios/paper/table1.toml", "-s", set]);
        assert_eq!(code, 96, "{err}");
        assert!(err.contains(field), "{err}");
    }
}

#[test]
fn every_committed_report_table_names_its_cells_in_at_most_80_characters() {
    let mut files = Vec::new();
    files_under(&repo().join("reports"), "md", &mut files);
    let reports: Vec<&PathBuf> = files
        .iter()
        .filter(|f| {
            f.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("report") || n == "pooled.md")
        })
        .collect();
    assert!(reports.len() > 20, "{} reports", reports.len());
    let mut long = Vec::new();
    for f in reports {
        let text = std::fs::read_to_string(f).unwrap();
        let mut cell_column = false;
        for (i, line) in text.lines().enumerate() {
            let cols: Vec<&str> = line.split(" | ").collect();
            if line.starts_with("|---") {
                continue;
            } else if !line.starts_with("| ") {
                cell_column = false;
            } else if line.starts_with("| scenario | ") {
                cell_column = cols.get(1) == Some(&"cell");
            } else if cell_column && cols.len() > 2 && cols[1].chars().count() > 80 {
                long.push(format!("{}:{}: {}", f.display(), i + 1, cols[1]));
            }
        }
    }
    assert!(long.is_empty(), "{}", long.join("\n"));
}
