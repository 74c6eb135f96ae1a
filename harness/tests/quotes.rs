//! Numbers quoted in README.md, docs/ and the reports' READMEs against the committed artifacts
//! they are marked with (`harness::report::quotes`). `UPDATE_QUOTES=1` rewrites the generated
//! tables from their artifacts instead of failing on them.

mod common;
use common::repo;
use harness::report::quotes::check_document;
use std::path::{Path, PathBuf};

fn markdown_under(dir: &Path, only_readme: bool, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            markdown_under(&p, only_readme, out);
        } else if p.extension().is_some_and(|x| x == "md")
            && (!only_readme || p.file_name().is_some_and(|n| n == "README.md"))
        {
            out.push(p);
        }
    }
}

#[test]
fn every_marked_number_in_the_readme_docs_and_report_readmes_equals_its_artifact() {
    let root = repo();
    let mut docs = vec![root.join("README.md")];
    markdown_under(&root.join("docs"), false, &mut docs);
    markdown_under(&root.join("reports"), true, &mut docs);
    let update = std::env::var_os("UPDATE_QUOTES").is_some();
    let (mut checked, mut drifts) = (0, Vec::new());
    for d in &docs {
        let text = std::fs::read_to_string(d).unwrap();
        let c = check_document(&root, d, &text);
        checked += c.checked;
        if update && c.regenerated != text {
            std::fs::write(d, &c.regenerated).unwrap();
        }
        drifts.extend(c.drifts.iter().map(|x| x.to_string()));
    }
    assert!(drifts.is_empty(), "{}", drifts.join("\n"));
    assert!(checked >= 400, "only {checked} marked numbers");
}

#[test]
fn a_quoted_number_that_differs_from_its_artifact_or_a_stale_table_is_reported_with_its_line() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("s.json"),
        r#"[{"scenario": "a", "cell": "x", "controller": "c,d", "variant": "with_obstacle",
             "collisions": 3, "success_rate": 0.9815},
            {"scenario": "b", "cell": "x", "controller": "c,d", "variant": "with_obstacle",
             "collisions": 1200, "success_rate": 0.5}]"#,
    )
    .unwrap();
    let doc = Path::new("doc.md");
    let good = "<!--q-from s.json cell=x;controller=c,d;variant=with_obstacle-->\n\
                it reaches 98.2 %<!--q scenario=a success_rate%--> with \
                3<!--q scenario=a collisions--> contacts\n";
    let c = check_document(tmp.path(), doc, good);
    assert_eq!((c.checked, c.drifts.len()), (2, 0), "{:?}", c.drifts);
    // The control: the same text one digit off, and a marker matching no record.
    let bad = good
        .replace("98.2", "98.1")
        .replace("scenario=a collisions", "scenario=z collisions");
    let c = check_document(tmp.path(), doc, &bad);
    assert_eq!(c.drifts.len(), 2, "{:?}", c.drifts);
    assert!(c.drifts[0].message.contains("98.1") && c.drifts[0].message.contains("98.2"));
    assert_eq!(c.drifts[0].line, 2);
    assert!(c.drifts[1].message.contains("no record"), "{}", c.drifts[1]);

    let table = "<!--generated: suites-table s.json\ncell = x\ncolumn A = a\ncolumn B = b\n\
                 row sys = c,d\n-->\n| controller | A | B |\n|---|---|---|\n\
                 | sys | 3 · 98.2 % | 1,200 · 50.0 % |\n<!--end generated-->\n";
    let c = check_document(tmp.path(), doc, table);
    assert_eq!((c.checked, c.drifts.len()), (4, 0), "{:?}", c.drifts);
    let stale = table.replace("1,200 · 50.0", "1,100 · 50.0");
    let c = check_document(tmp.path(), doc, &stale);
    assert_eq!(c.drifts.len(), 1);
    assert_eq!(
        c.regenerated, table,
        "the regenerated text is the fresh table"
    );
}

#[test]
fn numbers_quote_csv_tables_and_markdown_tables_as_well_as_json() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("s.csv"),
        "scenario,cell,e_mean_mm,collisions\na,x,1.25,2\nb,x,3.5,0\n",
    )
    .unwrap();
    std::fs::write(
        tmp.path().join("t.md"),
        "Some prose.\n\n| scenario | cell | \\|ex\\| | collisions |\n|---|---|---|---|\n\
         | zoo-a | cell-1 (d_obs_source=\"sensor_head\") | 0.41 ± 0.30 | 4 |\n\
         | zoo-a | cell-0 (d_obs_source=\"ground_truth\") | 0.46 ± 1.21 | 0 |\n",
    )
    .unwrap();
    let doc = Path::new("doc.md");
    let good =
        "e 1.25<!--q s.csv scenario=a e_mean_mm--> mm, 2<!--q s.csv scenario=a collisions--> \
                contacts; the head touched 4<!--q t.md scenario=zoo-a;cell=cell-1* collisions-->\n";
    let c = check_document(tmp.path(), doc, good);
    assert_eq!((c.checked, c.drifts.len()), (3, 0), "{:?}", c.drifts);
    // The control: a drifted CSV number, a drifted table cell, and a prefix matching two rows.
    let bad = good
        .replace("2<!--q", "3<!--q")
        .replace("4<!--q", "5<!--q")
        .replace("cell=cell-1*", "cell=cell-*");
    let c = check_document(tmp.path(), doc, &bad);
    assert_eq!(c.drifts.len(), 2, "{:?}", c.drifts);
    assert!(
        c.drifts[0].message.contains("collisions = 2"),
        "{}",
        c.drifts[0]
    );
    assert!(c.drifts[1].message.contains("2 records"), "{}", c.drifts[1]);
}
