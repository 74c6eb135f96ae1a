//! Numbers quoted in prose, checked against the committed artifacts they come from.
//!
//! A Markdown document marks a quoted number with an HTML comment right after it, invisible
//! when rendered:
//!
//! - `<!--q-from reports/benchmark/summary.json scenario=pooled:benchmark;variant=with_obstacle-->`
//!   sets the artifact (a JSON array of records or one object, a CSV table, or a Markdown
//!   file's first table; path from the repository root)
//!   and the record fields every following marker matches, until the next `q-from`;
//! - `98.2 %<!--q cell=head-arm;controller=straight_line success_rate%-->` says the number
//!   before it is the `success_rate` (× 100 for `%`) of the one record whose fields match the
//!   `q-from` fields and these (`key=value`, `;` between them; a value may hold commas; a
//!   value ending in `*` matches by prefix). A
//!   marker may name its own artifact first: `<!--q reports/zoo/summary.json cell=head e_max_mm-->`.
//!
//! Markers inside fenced code blocks are examples and are not checked.
//!
//! The quoted number is the last number before the marker on its line, written with the
//! decimals it has (thousands separated by commas allowed); it must equal the artifact's value
//! rounded to those decimals.
//!
//! A table may be generated instead, between `<!--generated: suites-table FILE` … `-->` and
//! `<!--end generated-->`: the comment's lines `cell = NAME`, `column LABEL = SCENARIO` and
//! `row LABEL = CONTROLLER` (a column `SCENARIO@CELL` names its own cell) give
//! [`suites_table`]'s arguments, and the block must equal what
//! it writes from FILE.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::results::thousands;

/// One quoted number or generated block that does not match its artifact (or cannot be read).
#[derive(Debug, Clone, PartialEq)]
pub struct Drift {
    /// The document.
    pub file: PathBuf,
    /// 1-based line of the marker.
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for Drift {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}: {}", self.file.display(), self.line, self.message)
    }
}

/// What a document's markers found: the numbers checked and those that drifted.
#[derive(Debug, Default)]
pub struct QuoteCheck {
    /// Numbers checked, a generated table's entries included.
    pub checked: usize,
    /// Mismatches.
    pub drifts: Vec<Drift>,
    /// The document with every generated block rewritten from its artifact.
    pub regenerated: String,
}

type Where = BTreeMap<String, String>;

fn parse_where(s: &str) -> Result<Where, String> {
    let mut w = Where::new();
    // A value may hold commas (`two_agent:avoid,reach`), so fields split on `;` only.
    for part in s.split(';').filter(|p| !p.is_empty()) {
        let (k, v) = part
            .split_once('=')
            .ok_or_else(|| format!("expected key=value, found {part:?}"))?;
        w.insert(k.to_string(), v.to_string());
    }
    Ok(w)
}

/// The one record of `records` whose fields equal `w`'s (a value ending in `*` matches the
/// fields that start with the rest: a Markdown table's cell with spaces in it).
fn select<'a>(
    records: &'a [serde_json::Value],
    w: &Where,
) -> Result<&'a serde_json::Value, String> {
    let text = |v: &serde_json::Value| match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    let found: Vec<&serde_json::Value> = records
        .iter()
        .filter(|r| {
            w.iter().all(|(k, v)| {
                let field = r.get(k).map(text);
                match v.strip_suffix('*') {
                    Some(prefix) => field.is_some_and(|f| f.starts_with(prefix)),
                    None => field.as_deref() == Some(v),
                }
            })
        })
        .collect();
    match found.as_slice() {
        [one] => Ok(one),
        [] => Err(format!("no record with {w:?}")),
        many => Err(format!("{} records with {w:?}", many.len())),
    }
}

/// The last number on `text`, with its decimals: `"… 1,200 · 98.2"` gives (98.2, 1).
fn last_number(text: &str) -> Option<(f64, usize, String)> {
    let chars: Vec<char> = text.chars().collect();
    let end = chars.iter().rposition(|c| c.is_ascii_digit())? + 1;
    let mut start = end;
    while start > 0 {
        let c = chars[start - 1];
        let digit_before = start >= 2 && chars[start - 2].is_ascii_digit();
        if c.is_ascii_digit() || ((c == '.' || c == ',') && digit_before) {
            start -= 1;
        } else {
            break;
        }
    }
    let written: String = chars[start..end].iter().collect();
    let plain = written.replace(',', "");
    let decimals = plain.split_once('.').map_or(0, |(_, d)| d.len());
    let negative = start > 0 && matches!(chars[start - 1], '-' | '−');
    let value: f64 = plain.parse().ok()?;
    Some((if negative { -value } else { value }, decimals, written))
}

/// Whether a marker's token names an artifact (a file quotes can be read from).
fn is_artifact(token: &str) -> bool {
    [".json", ".csv", ".md"].iter().any(|x| token.ends_with(x))
}

/// Reads an artifact's records once per path: a JSON array of records (an object is one
/// record), a CSV table's rows, or the rows of a Markdown file's first table (a cell that is a
/// number is a number; the header names the fields).
fn records<'a>(
    cache: &'a mut BTreeMap<PathBuf, Result<Vec<serde_json::Value>, String>>,
    root: &Path,
    file: &str,
) -> Result<&'a [serde_json::Value], String> {
    let path = root.join(file);
    cache
        .entry(path.clone())
        .or_insert_with(|| {
            if file.ends_with(".csv") {
                let df = crate::results::io::read_frame(&path).map_err(|e| e.to_string())?;
                let rows = crate::results::io::frame_records(&df);
                return Ok(rows.into_iter().map(serde_json::Value::Object).collect());
            }
            let text = std::fs::read_to_string(&path).map_err(|e| format!("{file}: {e}"))?;
            if file.ends_with(".md") {
                return markdown_table(&text).ok_or_else(|| format!("{file}: no table"));
            }
            match serde_json::from_str(&text) {
                Ok(serde_json::Value::Array(records)) => Ok(records),
                Ok(record @ serde_json::Value::Object(_)) => Ok(vec![record]),
                Ok(_) => Err(format!("{file}: neither a JSON array nor an object")),
                Err(e) => Err(format!("{file}: not JSON: {e}")),
            }
        })
        .as_deref()
        .map_err(|e| e.clone())
}

/// The rows of the first pipe table of a Markdown text as records keyed by its header (`\|`
/// is a literal bar); `None` without a table.
fn markdown_table(text: &str) -> Option<Vec<serde_json::Value>> {
    let cells = |line: &str| -> Vec<String> {
        let inner = line.trim().trim_start_matches('|').trim_end_matches('|');
        inner
            .replace("\\|", "\u{1}")
            .split('|')
            .map(|c| c.trim().replace('\u{1}', "|"))
            .collect()
    };
    let mut lines = text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with('|'));
    let header = cells(lines.next()?);
    lines.next()?;
    let rows = lines
        .take_while(|l| l.trim_start().starts_with('|'))
        .map(|l| {
            let record: serde_json::Map<String, serde_json::Value> = header
                .iter()
                .zip(cells(l))
                .map(|(k, v)| {
                    let value = match v.parse::<f64>() {
                        Ok(x) if x.is_finite() => serde_json::json!(x),
                        _ => serde_json::Value::String(v),
                    };
                    (k.clone(), value)
                })
                .collect();
            serde_json::Value::Object(record)
        })
        .collect();
    Some(rows)
}

/// Artifacts read so far: file → its records, or why it could not be read.
type Cache = BTreeMap<PathBuf, Result<Vec<serde_json::Value>, String>>;

/// Checks every marker of the Markdown document `doc` (its text `text`), artifacts read from
/// `root`.
pub fn check_document(root: &Path, doc: &Path, text: &str) -> QuoteCheck {
    let mut out = QuoteCheck::default();
    let mut cache = BTreeMap::new();
    let mut from: Option<(String, Where)> = None;
    let lines: Vec<&str> = text.lines().collect();
    let mut regenerated: Vec<String> = Vec::new();
    let mut i = 0;
    let mut in_code = false;
    while i < lines.len() {
        let line = lines[i];
        // Markers shown as examples in a fenced code block are not checked.
        if line.trim_start().starts_with("```") {
            in_code = !in_code;
        }
        if in_code || line.trim_start().starts_with("```") {
            regenerated.push(line.to_string());
            i += 1;
            continue;
        }
        let at = i + 1;
        let drift = |message: String| Drift {
            file: doc.to_path_buf(),
            line: at,
            message,
        };
        if let Some(rest) = line
            .trim_start()
            .strip_prefix("<!--generated: suites-table ")
        {
            match regenerate_table(root, &lines, i, rest, &mut cache) {
                Ok((end, new, checked, differs)) => {
                    out.checked += checked;
                    if let Some(table) = differs {
                        out.drifts.push(drift(format!(
                            "the generated table differs from its artifact; it is now:\n{table}"
                        )));
                    }
                    regenerated.push(new);
                    regenerated.push(lines[end].to_string());
                    i = end + 1;
                    continue;
                }
                Err(e) => out.drifts.push(drift(e)),
            }
        }
        let mut rest = line;
        while let Some(open) = rest.find("<!--q") {
            // The quoted number stands between the previous marker and this one.
            let before = rest[..open].to_string();
            let Some(close) = rest[open..].find("-->") else {
                out.drifts
                    .push(drift("a `<!--q` marker without `-->`".into()));
                break;
            };
            let body = &rest[open + 5..open + close];
            rest = &rest[open + close + 3..];
            if let Some(args) = body.strip_prefix("-from ") {
                let mut t = args.split_whitespace();
                let file = t.next().unwrap_or_default().to_string();
                match parse_where(t.next().unwrap_or_default()) {
                    Ok(w) => from = Some((file, w)),
                    Err(e) => out.drifts.push(drift(e)),
                }
                continue;
            }
            out.checked += 1;
            if let Err(e) = check_marker(root, body, &before, from.as_ref(), &mut cache) {
                out.drifts.push(drift(e));
            }
        }
        regenerated.push(line.to_string());
        i += 1;
    }
    out.regenerated = regenerated.join("\n") + if text.ends_with('\n') { "\n" } else { "" };
    out
}

/// The generated table whose marker opens line `i` (after the marker's name: `rest`),
/// rebuilt from its artifact: (its last line, the block as it should read, the numbers it
/// holds, the new table where the document's differs).
fn regenerate_table(
    root: &Path,
    lines: &[&str],
    i: usize,
    rest: &str,
    cache: &mut Cache,
) -> Result<(usize, String, usize, Option<String>), String> {
    let (end, table) = generated_block(root, lines, i, rest, cache)?;
    let old = lines[i..end].join("\n");
    let header: Vec<&str> = lines[i..end]
        .iter()
        .take_while(|l| !l.starts_with('|'))
        .copied()
        .collect();
    let new = format!("{}\n{}", header.join("\n"), table.trim_end());
    // Each entry holds two numbers, contacts and success.
    let checked = 2 * table.matches(" · ").count();
    Ok((end, new.clone(), checked, (old != new).then_some(table)))
}

/// Checks one `<!--q …-->` marker (`body` after `q`) against the number ending `before`.
fn check_marker(
    root: &Path,
    body: &str,
    before: &str,
    from: Option<&(String, Where)>,
    cache: &mut Cache,
) -> Result<(), String> {
    let mut tokens: Vec<&str> = body.split_whitespace().collect();
    let field = tokens.pop().ok_or("a marker without a field")?;
    let file = match tokens.first() {
        Some(t) if is_artifact(t) => tokens.remove(0).to_string(),
        _ => from
            .map(|f| f.0.clone())
            .ok_or("no artifact: add a `<!--q-from FILE-->`")?,
    };
    let mut w = from.map(|f| f.1.clone()).unwrap_or_default();
    if let Some(t) = tokens.first() {
        w.extend(parse_where(t)?);
    }
    let (name, scale) = match field.strip_suffix('%') {
        Some(n) => (n, 100.0),
        None => (field, 1.0),
    };
    let all = records(cache, root, &file)?;
    let record = select(all, &w).map_err(|e| format!("{file}: {e}"))?;
    let value = record
        .get(name)
        .and_then(serde_json::Value::as_f64)
        .ok_or_else(|| format!("{file}: the record has no number {name:?}"))?
        * scale;
    let (quoted, decimals, written) =
        last_number(before).ok_or_else(|| format!("no number before the marker for {name}"))?;
    let rounded = format!("{value:.decimals$}");
    if format!("{quoted:.decimals$}") != rounded {
        return Err(format!(
            "quotes {written} where {file} gives {name} = {rounded} ({value}) for {w:?}"
        ));
    }
    Ok(())
}

/// Parses the generated block starting at `lines[start]` and writes its table: the index of
/// its `<!--end generated-->` line and the table.
fn generated_block(
    root: &Path,
    lines: &[&str],
    start: usize,
    rest: &str,
    cache: &mut Cache,
) -> Result<(usize, String), String> {
    let file = rest.trim().trim_end_matches("-->").trim().to_string();
    let mut cell = String::new();
    let (mut columns, mut rows) = (Vec::new(), Vec::new());
    let mut j = start + 1;
    while j < lines.len() && !lines[j].trim_start().starts_with("-->") {
        let l = lines[j].trim();
        let (k, v) = l
            .split_once(" = ")
            .ok_or_else(|| format!("expected `cell = …`, `column L = …` or `row L = …`: {l:?}"))?;
        match k.split_once(' ') {
            Some(("column", label)) => columns.push((label.to_string(), v.to_string())),
            Some(("row", label)) => rows.push((label.to_string(), v.to_string())),
            _ if k == "cell" => cell = v.to_string(),
            _ => return Err(format!("unknown line {l:?}")),
        }
        j += 1;
    }
    let end = (j..lines.len())
        .find(|&k| lines[k].trim() == "<!--end generated-->")
        .ok_or("a generated block without `<!--end generated-->`")?;
    let all = records(cache, root, &file)?;
    let table = suites_table(all, &cell, &columns, &rows).map_err(|e| format!("{file}: {e}"))?;
    Ok((end, table))
}

/// One cell's systems across suites: a Markdown table with a row per (label, controller) and a
/// column per (label, scenario) — `scenario@cell` for another cell than `cell` — each entry
/// "contacts · success %" of the episodes with the obstacle.
pub fn suites_table(
    records: &[serde_json::Value],
    cell: &str,
    columns: &[(String, String)],
    rows: &[(String, String)],
) -> Result<String, String> {
    let mut s = String::from("| controller |");
    for (label, _) in columns {
        s.push_str(&format!(" {label} |"));
    }
    s.push_str(&format!("\n|---|{}\n", "---|".repeat(columns.len())));
    for (label, controller) in rows {
        s.push_str(&format!("| {label} |"));
        for (_, column) in columns {
            let (scenario, cell) = column.split_once('@').unwrap_or((column, cell));
            let w: Where = [
                ("scenario", scenario),
                ("cell", cell),
                ("controller", controller.as_str()),
                ("variant", "with_obstacle"),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
            let r = select(records, &w)?;
            let contacts = r.get("collisions").and_then(serde_json::Value::as_u64);
            let success = r.get("success_rate").and_then(serde_json::Value::as_f64);
            let (Some(c), Some(p)) = (contacts, success) else {
                return Err(format!("{w:?}: no collisions or success_rate"));
            };
            s.push_str(&format!(" {} · {:.1} % |", thousands(c), 100.0 * p));
        }
        s.push('\n');
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_number_keeps_its_decimals_and_thousands() {
        assert_eq!(
            last_number("reaches **18 · 98.0"),
            Some((98.0, 1, "98.0".into()))
        );
        assert_eq!(last_number("in 1,200 "), Some((1200.0, 0, "1,200".into())));
        assert_eq!(last_number("no digits"), None);
    }
}
