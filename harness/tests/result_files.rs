//! Every committed `summary.csv` is a well-formed table: polars reads it with the header's
//! columns, and every row has as many fields as the header (quoted fields counted as one).

use std::path::{Path, PathBuf};

/// Fields of one CSV record (RFC 4180 quoting; the records here have no line breaks).
fn field_count(line: &str) -> usize {
    let (mut n, mut quoted) = (1, false);
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => n += 1,
            _ => {}
        }
    }
    n
}

fn summaries(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            summaries(&p, out);
        } else if p.file_name().is_some_and(|n| n == "summary.csv") {
            out.push(p);
        }
    }
}

/// Checks one summary.csv; returns the number of rows.
pub fn check_summary_csv(path: &Path) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or_else(|| panic!("{}: empty", path.display()));
    let width = field_count(header);
    let mut rows = 0;
    for (i, l) in lines.enumerate() {
        assert_eq!(
            field_count(l),
            width,
            "{}:{}: {} fields, the header has {width}",
            path.display(),
            i + 2,
            field_count(l)
        );
        rows += 1;
    }
    let df = harness::results::io::read_frame(path).unwrap();
    assert_eq!(df.shape(), (rows, width), "{}", path.display());
    rows
}

#[test]
fn the_field_counter_sees_a_quoted_comma_as_one_field_and_an_unquoted_one_as_two() {
    assert_eq!(field_count("a,\"two_agent:avoid,reach\",b"), 3);
    assert_eq!(field_count("a,two_agent:avoid,reach,b"), 4);
}

#[test]
fn every_committed_summary_csv_has_one_field_count_per_row_and_reads_with_polars() {
    let reports = Path::new(env!("CARGO_MANIFEST_DIR")).join("../reports");
    let mut files = Vec::new();
    summaries(&reports, &mut files);
    assert!(files.len() >= 5, "{files:?}");
    let mut two_agent_rows = 0;
    for f in &files {
        check_summary_csv(f);
        let text = std::fs::read_to_string(f).unwrap();
        two_agent_rows += text.lines().filter(|l| l.contains("\"two_agent:")).count();
    }
    assert!(
        two_agent_rows > 0,
        "no two-agent rows: the quoting case is not covered"
    );
}

#[test]
fn every_column_of_a_summary_has_a_row_with_its_unit_in_the_results_reference() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("reports/benchmark/summary.json")).unwrap();
    let groups: Vec<harness::results::summary::GroupStats> = serde_json::from_str(&text).unwrap();
    let serde_json::Value::Object(columns) = serde_json::to_value(&groups[0]).unwrap() else {
        panic!("a group is not a JSON object");
    };
    let docs = std::fs::read_to_string(root.join("docs/results.md")).unwrap();
    // A reference row: | `a`, `b` | unit | meaning |, the unit cell not empty.
    let rows: Vec<(String, String)> = docs
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            (cells.len() >= 4 && cells[1].starts_with('`'))
                .then(|| (cells[1].to_string(), cells[2].to_string()))
        })
        .collect();
    let undocumented: Vec<&String> = columns
        .keys()
        .filter(|c| {
            !rows
                .iter()
                .any(|(names, unit)| names.contains(&format!("`{c}`")) && !unit.is_empty())
        })
        .collect();
    assert!(
        undocumented.is_empty(),
        "summary columns without a row in docs/results.md: {undocumented:?}"
    );
    assert!(columns.len() > 40, "{}", columns.len());
}
