//! The layering of the crates and of `harness/src`, read from the source: which top-level
//! module names which (`crate::…` paths, in `use` lines and inline), checked against the rules
//! of the developers' guide. A new import that breaks a rule fails here, naming the file.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Graph = BTreeMap<String, BTreeMap<String, BTreeSet<PathBuf>>>;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The top-level modules a source text names through `crate::`, comments and strings aside.
fn crate_refs(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let before = rest[..i].chars().last();
            rest = &rest[i + "crate::".len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '"' || c == '$') {
                continue; // `$crate::`, `mycrate::` or text in a string
            }
            if let Some(group) = rest.strip_prefix('{') {
                // `crate::{a::x, b}`: the first segment of each top-level item.
                let mut depth = 0;
                let mut item = String::new();
                for c in group.chars() {
                    match c {
                        '{' => depth += 1,
                        '}' if depth == 0 => break,
                        '}' => depth -= 1,
                        ',' if depth == 0 => {
                            out.insert(first_ident(&item));
                            item.clear();
                            continue;
                        }
                        _ => {}
                    }
                    item.push(c);
                }
                out.insert(first_ident(&item));
            } else {
                out.insert(first_ident(rest));
            }
        }
    }
    out.remove("");
    out
}

fn first_ident(s: &str) -> String {
    s.trim()
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

/// Module → module it names → files that name it, for `harness/src` (the binary aside).
fn module_graph() -> Graph {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut g = Graph::new();
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let module = first.trim_end_matches(".rs").to_string();
        if module == "lib" || module == "bin" {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        let deps = g.entry(module.clone()).or_default();
        for m in crate_refs(&text) {
            if m != module && m != "self" && m != "super" {
                deps.entry(m).or_default().insert(rel.to_path_buf());
            }
        }
    }
    g
}

/// A cycle in the graph, as the modules along it, if there is one.
fn find_cycle(g: &Graph) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &Graph,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            let mut c = path[i..].to_vec();
            c.push(n.to_string());
            return Some(c);
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for d in g.get(n).into_iter().flat_map(|d| d.keys()) {
            if let Some(c) = visit(d, g, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    g.keys()
        .find_map(|n| visit(n, g, &mut Vec::new(), &mut done))
}

fn imports_of<'a>(g: &'a Graph, module: &str) -> &'a BTreeMap<String, BTreeSet<PathBuf>> {
    g.get(module)
        .unwrap_or_else(|| panic!("no module {module} in harness/src"))
}

#[test]
fn the_reader_sees_grouped_inline_and_nested_crate_paths_but_not_strings_or_comments() {
    let text = "use crate::{env::x, sim::{a, b}, report};\nlet p = crate::results::io::f();\n// crate::runner\nlet s = \"crate::scenario\";\nmacro $crate::bench";
    let got: Vec<String> = crate_refs(text).into_iter().collect();
    assert_eq!(got, ["env", "report", "results", "sim"]);
}

#[test]
fn the_cycle_finder_finds_a_planted_cycle_and_none_in_a_chain() {
    let mut g = Graph::new();
    let edge = |g: &mut Graph, a: &str, b: &str| {
        g.entry(a.into())
            .or_default()
            .insert(b.into(), BTreeSet::new());
    };
    edge(&mut g, "a", "b");
    edge(&mut g, "b", "c");
    assert_eq!(find_cycle(&g), None);
    edge(&mut g, "c", "a");
    assert_eq!(
        find_cycle(&g),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
}

#[test]
fn no_module_of_the_harness_library_takes_part_in_an_import_cycle() {
    let g = module_graph();
    assert!(g.contains_key("env") && g.contains_key("backend"), "{g:?}");
    if let Some(c) = find_cycle(&g) {
        let files: Vec<String> = c
            .windows(2)
            .map(|w| format!("{} → {}: {:?}", w[0], w[1], g[&w[0]][&w[1]]))
            .collect();
        panic!("import cycle {}:\n{}", c.join(" → "), files.join("\n"));
    }
}

#[test]
fn simulator_backends_and_wire_formats_know_nothing_of_runs_reports_or_results() {
    let g = module_graph();
    for low in ["sim", "backend", "protocol"] {
        for high in ["runner", "report", "scenario", "results"] {
            assert!(
                !imports_of(&g, low).contains_key(high),
                "{low} imports {high} in {:?}",
                imports_of(&g, low)[high]
            );
        }
    }
}

#[test]
fn reports_read_result_files_only_and_results_stand_alone() {
    let g = module_graph();
    let report: Vec<&String> = imports_of(&g, "report").keys().collect();
    assert_eq!(
        report,
        ["results"],
        "report imports {:?}",
        imports_of(&g, "report")
    );
    assert!(
        imports_of(&g, "results").is_empty(),
        "results imports {:?}",
        imports_of(&g, "results")
    );
}

#[test]
fn the_learning_crate_does_not_depend_on_the_harness() {
    let agents = Path::new(env!("CARGO_MANIFEST_DIR")).join("../agents");
    let manifest = std::fs::read_to_string(agents.join("Cargo.toml")).unwrap();
    assert!(
        !manifest
            .lines()
            .any(|l| l.trim_start().starts_with("harness")),
        "agents/Cargo.toml names harness"
    );
    let mut files = Vec::new();
    rust_files(&agents.join("src"), &mut files);
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        assert!(
            !text.contains("harness::"),
            "{} names harness::",
            f.display()
        );
    }
}

#[test]
fn the_command_line_front_end_stays_thin() {
    let bin = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/bin/harness.rs");
    let lines = std::fs::read_to_string(&bin).unwrap().lines().count();
    assert!(
        lines <= 400,
        "{} has {lines} lines (at most 400: put the work in the library)",
        bin.display()
    );
}
