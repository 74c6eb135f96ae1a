//! The report's compact tables, on the committed statistics of the paper's tables and the
//! benchmark suites: short cell labels, a headline under 100 characters a row, the paper's
//! values only where the paper has that row.

use harness::report::tables::{headline, markdown, paper_row, short_labels, Headlines};
use harness::results::summary::GroupStats;

fn committed(dir: &str) -> Vec<GroupStats> {
    let path = format!(
        "{}/../reports/baseline/{dir}/summary.json",
        env!("CARGO_MANIFEST_DIR")
    );
    harness::results::summary::read_summary(std::path::Path::new(&path)).unwrap()
}

/// Groups of scenario `s` with the given (cell id, cell label) pairs, as a grid or zip writes
/// them.
fn unnamed(cells: &[(&str, &str)]) -> Vec<GroupStats> {
    cells
        .iter()
        .map(|(cell, label)| GroupStats {
            key: harness::results::summary::GroupKey {
                scenario: "s".into(),
                cell: cell.to_string(),
                cell_label: label.to_string(),
                controller: "straight_line".into(),
                variant: harness::results::Variant::AsGiven,
            },
            ..Default::default()
        })
        .collect()
}

#[test]
fn unnamed_cells_are_labelled_by_what_varies_with_file_paths_as_their_stem_and_one_per_zip() {
    let stats = unnamed(&[
        (
            "cell-0",
            r#"env.observation.d_obs_source="ground_truth",agents.avoid.checkpoint="../a/avoid.safetensors""#,
        ),
        (
            "cell-1",
            r#"env.observation.d_obs_source="sensor_head",agents.avoid.checkpoint="../a/avoid-head.safetensors""#,
        ),
    ]);
    let labels = short_labels(&stats);
    let get = |c: &str| labels[&("s".to_string(), c.to_string())].clone();
    // A zip of the checkpoint with the d_obs source: the source names both cells.
    assert_eq!(get("cell-0"), "d_obs_source=ground_truth");
    assert_eq!(get("cell-1"), "d_obs_source=sensor_head");
}

#[test]
fn named_cells_are_labelled_by_their_name_alone() {
    let stats = committed("tables");
    let labels = short_labels(&stats);
    let get = |s: &str, c: &str| labels[&(s.to_string(), c.to_string())].clone();
    assert_eq!(get("table1", "cell-0"), "", "one unnamed cell: no label");
    assert_eq!(get("table2", "ground-truth"), "");
    assert_eq!(get("table2", "head"), "");
    let md = markdown(&stats, &Headlines::new());
    assert!(
        md.contains("| table2 | head | two_agent:avoid,reach |"),
        "{md}"
    );
}

#[test]
fn the_headline_shows_the_two_agent_system_per_cell_under_100_characters_with_the_papers_values() {
    let stats = committed("tables");
    let h = headline(&stats, &Headlines::new());
    let rows: Vec<&str> = h.lines().skip(2).collect();
    assert_eq!(
        rows.len(),
        5,
        "table1, its paper row, table2's two cells, its paper row:\n{h}"
    );
    for r in h.lines() {
        assert!(
            r.chars().count() <= 100,
            "{} characters: {r}",
            r.chars().count()
        );
    }
    for i in [0, 2, 3] {
        assert!(rows[i].contains("| two_agent:avoid,reach |"), "{h}");
    }
    assert!(rows[0].starts_with("| table1 | cell-0 |") && rows[0].ends_with("| 0/50 | 100 % |"));
    assert!(
        rows[1].starts_with("| paper Table 1 (simulation) |")
            && rows[1].contains("| 3.84 ± 1.83 | 8.39 |")
    );
    assert!(
        rows[2].starts_with("| table2 | ground-truth |")
            && rows[3].starts_with("| table2 | head |"),
        "{h}"
    );
    assert!(
        rows[4].starts_with("| paper Table 2 (real robot) |")
            && rows[4].contains("| 3.91 ± 2.51 | 8.74 |")
    );
}

#[test]
fn the_difference_to_the_paper_is_given_only_on_rows_the_paper_reports() {
    let stats = committed("tables");
    let with_paper: Vec<_> = stats.iter().filter(|g| paper_row(g).is_some()).collect();
    assert_eq!(
        with_paper.len(),
        3,
        "two-agent with the obstacle, three cells"
    );
    let md = markdown(&stats, &Headlines::new());
    let line = |controller: &str, variant: &str| {
        md.lines()
            .find(|l| {
                l.starts_with("| table1 |") && l.contains(&format!("| {controller} | {variant} |"))
            })
            .unwrap()
            .to_string()
    };
    assert!(line("straight_line", "with_obstacle").ends_with("| – | – |"));
    assert!(line("two_agent:avoid,reach", "without_obstacle").ends_with("| – | – |"));
    assert!(line("two_agent:avoid,reach", "with_obstacle").ends_with("| -2.29 | -4.62 |"));
    // The benchmark suites are not the paper's protocol: no paper row anywhere.
    let bench = committed("benchmark");
    assert!(bench.iter().all(|g| paper_row(g).is_none()));
    let h = headline(&bench, &Headlines::new());
    assert!(!h.is_empty() && !h.contains("| paper "), "{h}");
}

#[test]
fn a_scenario_that_names_its_headline_controller_gets_it_and_the_others_keep_the_default() {
    let bench = committed("benchmark");
    // The suites name their systems (`[systems]`): the suite system is `suite-system`.
    let suite = "suite-system";
    let named = Headlines::from([
        ("benchmark-static".to_string(), suite.to_string()),
        ("pooled:benchmark".to_string(), suite.to_string()),
    ]);
    let h = headline(&bench, &named);
    let rows = |scenario: &str| -> Vec<String> {
        h.lines()
            .filter(|l| l.starts_with(&format!("| {scenario} |")))
            .map(str::to_string)
            .collect()
    };
    for scenario in ["benchmark-static", "pooled:benchmark"] {
        let r = rows(scenario);
        assert_eq!(r.len(), 5, "five cells:\n{h}");
        assert!(r.iter().all(|l| l.contains(&format!("| {suite} |"))), "{h}");
    }
    // Not named: the first two-agent controller by its spec (a scenario with systems has its
    // default written into its records instead: `Scenario::default_headline`).
    let tables = committed("tables");
    let h2 = headline(&tables, &named);
    assert!(
        h2.lines()
            .filter(|l| l.starts_with("| table1 |"))
            .all(|l| l.contains("| two_agent:avoid,reach |")),
        "{h2}"
    );
    // The pooled headline is computed over the six suites: a cell's contacts are their sum.
    let pooled_cell0 = bench
        .iter()
        .find(|g| {
            g.key.scenario == "pooled:benchmark"
                && g.key.cell == "ground-truth"
                && g.key.controller == suite
                && g.key.variant == harness::results::Variant::WithObstacle
        })
        .unwrap();
    let sum: usize = bench
        .iter()
        .filter(|g| {
            g.key.scenario.starts_with("benchmark-")
                && g.key.scenario != "benchmark-paper-strict"
                && g.key.cell == "ground-truth"
                && g.key.controller == suite
                && g.key.variant == harness::results::Variant::WithObstacle
        })
        .map(|g| g.collisions)
        .sum();
    assert_eq!(pooled_cell0.collisions, sum);
    assert_eq!(pooled_cell0.episodes, 1200);
    assert_eq!(pooled_cell0.pooled_scenarios, Some(6));
}

#[test]
fn a_cell_label_shortens_a_list_item_by_item_and_never_names_one_file_for_several() {
    let ring = r#"{ link = "tcp", count = 10 }"#;
    let stats = unnamed(&[
        ("cell-0", r#"agents.a.ensemble=[],env.sensor_head.rings=[]"#),
        (
            "cell-1",
            &format!(r#"agents.a.ensemble=[],env.sensor_head.rings=[{ring}, {ring}]"#),
        ),
        (
            "cell-2",
            &format!(
                r#"agents.a.ensemble=["../p/avoid-suite-head-arm-seed0.safetensors", "../p/avoid-suite-head-arm-seed1.safetensors", "../p/avoid-suite-head-arm-seed2.safetensors", "../p/avoid-suite-head-arm-seed3.safetensors"],env.sensor_head.rings=[{ring}, {ring}]"#
            ),
        ),
    ]);
    let labels = short_labels(&stats);
    let get = |c: &str| labels[&("s".to_string(), c.to_string())].clone();
    assert!(get("cell-0").contains("ensemble=[],"), "{}", get("cell-0"));
    assert!(
        get("cell-1").contains("rings=[{…}, {…}]"),
        "{}",
        get("cell-1")
    );
    // Four checkpoints: the first and the count, not the last file's stem alone.
    assert!(
        get("cell-2").contains("ensemble=[avoid-suite-head-arm-seed0, … (4 items)]"),
        "{}",
        get("cell-2")
    );
}
