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
        ["results", "stats"],
        "report imports {:?}",
        imports_of(&g, "report")
    );
    for alone in ["results", "stats"] {
        assert!(
            imports_of(&g, alone).is_empty(),
            "{alone} imports {:?}",
            imports_of(&g, alone)
        );
    }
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

/// Source text with comments, string and character literals blanked (newlines kept, so line
/// numbers hold): what is left is code, whose braces and paths can be counted.
fn code_only(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let keep = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    let mut i = 0;
    let rest = |i: usize, k: usize| c.get(i + k).copied().unwrap_or('\0');
    while i < c.len() {
        if c[i] == '/' && rest(i, 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && rest(i, 1) == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && rest(i, 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && rest(i, 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    keep(&mut out, c[i]);
                    i += 1;
                }
            }
        } else if c[i] == 'r'
            && (rest(i, 1) == '"' || rest(i, 1) == '#')
            && !c
                .get(i.wrapping_sub(1))
                .is_some_and(|p| p.is_alphanumeric() || *p == '_')
        {
            // A raw string r#"…"#: it ends at a quote followed by as many hashes.
            let mut k = 1;
            while rest(i, k) == '#' {
                k += 1;
            }
            if rest(i, k) != '"' {
                out.push(c[i]);
                i += 1;
                continue;
            }
            let hashes = k - 1;
            i += k + 1;
            while i < c.len() {
                if c[i] == '"' && (1..=hashes).all(|h| rest(i, h) == '#') {
                    i += hashes + 1;
                    break;
                }
                keep(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '"' {
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                if let Some(&ch) = c.get(i) {
                    keep(&mut out, ch);
                }
                i += 1;
            }
            i += 1;
        } else if c[i] == '\''
            && (rest(i, 2) == '\''
                || (rest(i, 1) == '\\' && c[i + 2..].iter().take(10).any(|&x| x == '\'')))
        {
            // A character literal ('{', '\n', '\u{7b}'); a lifetime ('a) has no closing quote.
            i += 1;
            if c[i] == '\\' {
                i += 1;
            }
            i += 1;
            while i < c.len() && c[i] != '\'' {
                i += 1;
            }
            i += 1;
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// Every function of a source text: (name, first line, number of lines from `fn` to its
/// closing brace). Declarations without a body are left out.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(text);
    let b = code.as_bytes();
    let line_of = |i: usize| code[..i].matches('\n').count() + 1;
    let word = |i: usize| i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(k) = code[from..].find("fn ") {
        let i = from + k;
        from = i + 3;
        if !word(i) {
            continue;
        }
        let name: String = code[i + 3..]
            .trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            continue; // `fn(` types
        }
        // The body opens at the first `{` outside brackets; a `;` there first ends a
        // declaration (`[f64; 3]` in a signature does not).
        let mut depth = 0i32;
        let Some(open) = (i..b.len()).find(|&j| {
            match b[j] {
                b'(' | b'[' => depth += 1,
                b')' | b']' => depth -= 1,
                b'{' | b';' if depth == 0 => return true,
                _ => {}
            }
            false
        }) else {
            continue;
        };
        if b[open] == b';' {
            continue;
        }
        let mut depth = 0;
        let mut end = open;
        for (j, &ch) in b.iter().enumerate().skip(open) {
            match ch {
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = j;
                        break;
                    }
                }
                _ => {}
            }
        }
        let first = line_of(i);
        out.push((name, first, line_of(end) - first + 1));
    }
    out
}

/// The longest a function may be (lines from `fn` to its closing brace).
const MAX_FUNCTION_LINES: usize = 80;

/// Functions that read best whole, each with why (at most five).
const LONG_BY_DESIGN: &[(&str, &str, &str)] = &[
    (
        "agents/src/train.rs",
        "train_from",
        "Algorithm 1 of the paper top to bottom: episode draw, actions, HER storage, updates, \
         periodic evaluation",
    ),
    (
        "harness/src/env/episode.rs",
        "sample",
        "Algorithm 1's episode draw (lines 4-13) in the paper's order: the sequence of random \
         draws is the test sets' definition, and the rejection loop reads as one",
    ),
];

/// (file relative to the repository, function, lines) of every function in `harness/src` and
/// `agents/src` over [`MAX_FUNCTION_LINES`].
fn long_functions() -> Vec<(String, String, usize)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    rust_files(&root.join("harness/src"), &mut files);
    rust_files(&root.join("agents/src"), &mut files);
    let mut out = Vec::new();
    for f in files {
        let rel = f
            .strip_prefix(&root)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let text = std::fs::read_to_string(&f).unwrap();
        for (name, _, lines) in functions(&text) {
            if lines > MAX_FUNCTION_LINES {
                out.push((rel.clone(), name, lines));
            }
        }
    }
    out
}

#[test]
fn the_function_reader_skips_strings_comments_and_characters_and_counts_whole_bodies() {
    let text = "fn a() {\n    let s = \"}\";\n    let r = r#\"{ \"# ;\n    // }\n    let c = '{';\n}\n\nfn b<'x>(v: &'x str) -> fn() { f }\nfn c();\nfn d(p: [f64; 3]) {\n}\n";
    let got = functions(text);
    assert_eq!(
        got,
        [
            ("a".to_string(), 1, 6),
            ("b".to_string(), 8, 1),
            ("d".to_string(), 10, 2)
        ],
        "{text}"
    );
}

#[test]
fn no_function_is_over_eighty_lines_but_the_named_exceptions() {
    assert!(
        LONG_BY_DESIGN.len() <= 5,
        "at most five functions read best whole"
    );
    let long = long_functions();
    let listed = |f: &str, n: &str| {
        LONG_BY_DESIGN
            .iter()
            .any(|(lf, ln, _)| (*lf, *ln) == (f, n))
    };
    let new: Vec<String> = long
        .iter()
        .filter(|(f, n, _)| !listed(f, n))
        .map(|(f, n, l)| format!("{f}: {n} ({l} lines)"))
        .collect();
    assert!(
        new.is_empty(),
        "functions over {MAX_FUNCTION_LINES} lines: {new:?} (split them, or say in \
         LONG_BY_DESIGN why one reads best whole)"
    );
    let gone: Vec<String> = LONG_BY_DESIGN
        .iter()
        .map(|(f, n, _)| (*f, *n))
        .filter(|(f, n)| {
            !long
                .iter()
                .any(|(lf, ln, _)| (lf.as_str(), ln.as_str()) == (*f, *n))
        })
        .map(|(f, n)| format!("{f}: {n}"))
        .collect();
    assert!(
        gone.is_empty(),
        "listed as long but no longer over {MAX_FUNCTION_LINES} lines: {gone:?} (take them off \
         the list)"
    );
}

/// The module path of a source file under `src` (`runner/plan.rs` → `runner::plan`,
/// `runner/mod.rs` → `runner`).
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts
}

/// The paths a source text names from `crate::`, `super::` or `self::` (groups expanded),
/// as absolute module paths of the crate, given the module `here` the text is.
fn named_paths(code: &str, here: &[String]) -> Vec<Vec<String>> {
    fn tree(s: &[u8], i: &mut usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
        let mut path = prefix;
        loop {
            while *i < s.len() && s[*i].is_ascii_whitespace() {
                *i += 1;
            }
            if *i < s.len() && s[*i] == b'{' {
                *i += 1;
                loop {
                    tree(s, i, path.clone(), out);
                    while *i < s.len() && s[*i].is_ascii_whitespace() {
                        *i += 1;
                    }
                    match s.get(*i) {
                        Some(b',') => *i += 1,
                        Some(b'}') => {
                            *i += 1;
                            break;
                        }
                        _ => break,
                    }
                    while *i < s.len() && s[*i].is_ascii_whitespace() {
                        *i += 1;
                    }
                    if s.get(*i) == Some(&b'}') {
                        *i += 1;
                        break;
                    }
                }
                return;
            }
            let start = *i;
            while *i < s.len() && (s[*i].is_ascii_alphanumeric() || s[*i] == b'_') {
                *i += 1;
            }
            if start == *i {
                out.push(path);
                return;
            }
            path.push(String::from_utf8_lossy(&s[start..*i]).into_owned());
            if s[*i..].starts_with(b"::") {
                *i += 2;
            } else {
                out.push(path);
                return;
            }
        }
    }
    let s = code.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let boundary = i == 0
            || !(s[i - 1].is_ascii_alphanumeric()
                || s[i - 1] == b'_'
                || s[i - 1] == b'$'
                || s[i - 1] == b':');
        let at = |w: &str| s[i..].starts_with(w.as_bytes());
        if boundary && (at("crate::") || at("super::") || at("self::")) {
            let mut base: Vec<String> = here.to_vec();
            if at("crate::") {
                base.clear();
                i += "crate::".len();
            } else if at("self::") {
                i += "self::".len();
            } else {
                while s[i..].starts_with(b"super::") {
                    base.pop();
                    i += "super::".len();
                }
            }
            tree(s, &mut i, base, &mut out);
        } else {
            i += 1;
        }
    }
    out
}

/// File → files it names (by the deepest module file along each named path), for
/// `harness/src`, leaving out a module file's own ancestors and descendants (a parent declares
/// and re-exports its children; a child reads its parent's items).
fn file_graph() -> Graph {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let modules: BTreeMap<Vec<String>, String> = files
        .iter()
        .map(|f| {
            let rel = f.strip_prefix(&src).unwrap();
            (module_of(rel), rel.to_string_lossy().into_owned())
        })
        .collect();
    let mut g = Graph::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        if rel.starts_with("bin") {
            continue;
        }
        let here = module_of(rel);
        let name = rel.to_string_lossy().into_owned();
        let deps = g.entry(name.clone()).or_default();
        let code = code_only(&std::fs::read_to_string(f).unwrap());
        for path in named_paths(&code, &here) {
            let Some(target) = (1..=path.len())
                .rev()
                .find_map(|n| modules.get(&path[..n]).map(|t| (n, t)))
            else {
                continue;
            };
            let target_module = &path[..target.0];
            let related = here.starts_with(target_module) || target_module.starts_with(&here);
            if !related {
                deps.entry(target.1.clone())
                    .or_default()
                    .insert(rel.to_path_buf());
            }
        }
    }
    g
}

#[test]
fn the_path_reader_expands_groups_and_resolves_super_and_self() {
    let here: Vec<String> = vec!["runner".into(), "plan".into()];
    let code =
        "use crate::{env::x, sim::{a, b}};\nuse super::eval_job::run;\nlet p = self::inner::f();\n";
    let got = named_paths(code, &here);
    let want: Vec<Vec<&str>> = vec![
        vec!["env", "x"],
        vec!["sim", "a"],
        vec!["sim", "b"],
        vec!["runner", "eval_job", "run"],
        vec!["runner", "plan", "inner", "f"],
    ];
    assert_eq!(got, want);
}

#[test]
fn no_file_of_the_harness_library_takes_part_in_an_import_cycle() {
    let g = file_graph();
    assert!(
        g.get("scenario/testset.rs")
            .is_some_and(|d| d.contains_key("scenario/benchmark.rs")),
        "the reader sees testset.rs naming benchmark.rs: {:?}",
        g.get("scenario/testset.rs")
    );
    if let Some(c) = find_cycle(&g) {
        panic!("import cycle between files: {}", c.join(" → "));
    }
}

#[test]
fn the_runner_builds_no_controller() {
    let runner = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/runner");
    let mut files = Vec::new();
    rust_files(&runner, &mut files);
    // What building a controller takes: the builder's context and the policies it makes.
    let construction = [
        "control::build",
        "BuildContext",
        "agent_policy",
        "ProcessPolicy",
        "ActorPolicy",
        "MeanPolicy",
        "CriticVotePolicy",
        "decision_block",
        "Shielded::new",
        "PotentialField::new",
        "RrtConnect::new",
        "load_actor",
    ];
    for f in files {
        let code = code_only(&std::fs::read_to_string(&f).unwrap());
        for c in construction {
            assert!(
                !code.contains(c),
                "{} names {c}: controllers are built in control/ (through Scenario::controller)",
                f.display()
            );
        }
    }
}
