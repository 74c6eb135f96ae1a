//! End-to-end tests of the figures and the report page: a small sweep (a tiny training over a
//! two-value grid, plus the committed agents on three walking-person episodes with ground truth
//! and the sensor head) must produce valid PNG and SVG files of the documented sizes, and an
//! `index.html` that references only local files that exist.

#[path = "../harness/tests/common/mod.rs"]
mod common;
use common::{command as harness, repo};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const TRAIN: &str = r#"
schema = 1
name = "figs-train"
[testset]
generate = { n = 4, seed = 3, appear_step = 2 }
[[agents]]
name = "reach"
env = { reward = { kind = "dtr" } }
train = { total_steps = 600, learning_starts = 50, batch_size = 32, eval_every = 200, eval_episodes = 1, log_every = 200, ddpg = { actor_hidden = [32, 32], critic_hidden = [32, 32] } }
[eval]
controllers = ["straight_line", "agent:reach"]
without_obstacle = true
[sweep]
seeds = [0, 1]
grid = { "env.control.max_step_m" = [0.05, 0.04] }
"#;

/// Runs both scenarios once (shared by the tests) and returns the runs directory.
fn runs() -> &'static Path {
    static RUNS: OnceLock<PathBuf> = OnceLock::new();
    RUNS.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("harness-figures-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("train.toml"), TRAIN).unwrap();
        let human = repo().join("scenarios/zoo/human.toml");
        // Checkpoint paths resolve against the extending file: give it the repository's layout
        // (scenarios/zoo/ two levels below agents/).
        std::fs::create_dir_all(d.join("scenarios/zoo")).unwrap();
        let agents = repo().join("agents").canonicalize().unwrap();
        let link = d.join("agents");
        if !link.exists() {
            std::os::unix::fs::symlink(agents, &link).unwrap();
        }
        std::fs::write(
            d.join("scenarios/zoo/head.toml"),
            format!(
                "schema = 1\nextends = {:?}\nname = \"figs-head\"\n[testset]\ngenerate = {{ n = 3, seed = 605 }}\n",
                human.canonicalize().unwrap()
            ),
        )
        .unwrap();
        for (file, name) in [("train.toml", "train"), ("scenarios/zoo/head.toml", "head")] {
            let out = harness()
                .arg("sweep")
                .arg(d.join(file))
                .args(["--jobs", "2", "--name", name, "--out"])
                .arg(d.join("runs"))
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{file}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        d.join("runs")
    })
}

fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    v.sort();
    v
}

/// Width and height of a PNG from its IHDR chunk; `None` unless the file is a PNG.
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    const SIG: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    if bytes.len() < 33 || bytes[..8] != SIG || &bytes[12..16] != b"IHDR" {
        return None;
    }
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    // The last chunk must be IEND: a truncated file fails here.
    (bytes.ends_with(&[0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82])).then(|| (be(16), be(20)))
}

/// Width and height of an SVG root element; `None` unless the text is a closed SVG document.
fn svg_size(text: &str) -> Option<(u32, u32)> {
    let start = text.find("<svg")?;
    if !text.trim_end().ends_with("</svg>") {
        return None;
    }
    let head = &text[start..start + text[start..].find('>')?];
    let attr = |name: &str| -> Option<u32> {
        let i = head.find(&format!("{name}=\""))? + name.len() + 2;
        head[i..].split('"').next()?.parse().ok()
    };
    Some((attr("width")?, attr("height")?))
}

#[test]
fn a_sweep_writes_every_kind_of_figure_as_valid_png_and_svg_of_the_same_size() {
    let runs = runs();
    let train = files(&runs.join("train/figures"), "png");
    let head = files(&runs.join("head/figures"), "png");
    let names = |v: &[PathBuf]| -> Vec<String> {
        v.iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect()
    };
    let (tn, hn) = (names(&train), names(&head));
    for (what, list, pat) in [
        ("trajectory", &tn, "-traj-ep"),
        ("learning curves", &tn, "-learning"),
        ("error distribution", &tn, "-errors"),
        (
            "metric against the swept max_step_m",
            &tn,
            "-sweep-env-control-max-step-m",
        ),
        ("leaderboard", &tn, "-leaderboard"),
        ("trajectory with the head", &hn, "-traj-ep"),
        ("sensor point cloud", &hn, "-cloud-ep"),
    ] {
        assert!(
            list.iter().any(|n| n.contains(pat)),
            "no {what} figure ({pat}) in {list:?}"
        );
    }
    for png in train.iter().chain(&head) {
        let bytes = std::fs::read(png).unwrap();
        let size = png_size(&bytes).unwrap_or_else(|| panic!("{}: not a whole PNG", png.display()));
        let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
        assert_eq!(
            svg_size(&svg),
            Some(size),
            "{}: SVG and PNG sizes differ",
            png.display()
        );
        assert!(
            bytes.len() > 10_000,
            "{}: {} bytes, nearly empty",
            png.display(),
            bytes.len()
        );
        if png.to_string_lossy().contains("-traj-ep") {
            assert_eq!(size, (1400, 1350), "{}", png.display());
            // Titles, axis labels and legends are text in the SVG.
            for text in ["x (mm)", "z (mm)", "step", "start", "goal", "with obstacle"] {
                assert!(svg.contains(text), "{}: no {text:?}", png.display());
            }
        }
    }
    // The leaderboard names its rows by cell values and controller, with intervals.
    let board = train
        .iter()
        .find(|p| p.to_string_lossy().contains("-leaderboard"))
        .unwrap();
    let svg = std::fs::read_to_string(board.with_extension("svg")).unwrap();
    for text in [
        "Wilson 95 %",
        "env.control.max_step_m=0.05 · agent:reach",
        "straight_line",
    ] {
        assert!(svg.contains(text), "{}: no {text:?}", board.display());
    }
    // The sweep figure's legend sits in its own column, right of both panels.
    let sweep = train
        .iter()
        .find(|p| p.to_string_lossy().contains("-sweep-"))
        .unwrap();
    let svg = std::fs::read_to_string(sweep.with_extension("svg")).unwrap();
    let legend_x: Vec<f64> = svg
        .split("<text")
        .filter(|t| t.contains("agent:reach · with_obstacle"))
        .filter_map(|t| t.split("x=\"").nth(1)?.split('"').next()?.parse().ok())
        .collect();
    assert!(!legend_x.is_empty(), "{}: no legend entry", sweep.display());
    assert!(legend_x.iter().all(|&x| x >= 1400.0), "{legend_x:?}");
    // The checkers themselves reject broken files.
    let bytes = std::fs::read(&train[0]).unwrap();
    assert_eq!(
        png_size(&bytes[..bytes.len() / 2]),
        None,
        "a truncated PNG passed"
    );
    assert_eq!(
        svg_size("<svg width=\"10\" height=\"10\">"),
        None,
        "an unclosed SVG passed"
    );
}

/// Every `src="…"` and `href="…"` target of an HTML page.
fn references(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            if let Some(end) = rest.find('"') {
                out.push(rest[..end].to_string());
                rest = &rest[end..];
            }
        }
    }
    out
}

/// The references of the page at `index` that are remote or missing.
fn bad_references(index: &Path) -> Vec<String> {
    let html = std::fs::read_to_string(index).unwrap();
    let base = index.parent().unwrap();
    references(&html)
        .into_iter()
        .filter(|r| !r.starts_with('#'))
        .filter(|r| r.contains("://") || r.starts_with("//") || !base.join(r).is_file())
        .collect()
}

#[test]
fn the_report_page_references_only_local_files_that_exist_and_shows_every_figure() {
    let runs = runs();
    for run in ["train", "head"] {
        let index = runs.join(run).join("index.html");
        let html = std::fs::read_to_string(&index).unwrap();
        assert_eq!(bad_references(&index), Vec::<String>::new(), "{run}");
        let svgs = files(&runs.join(run).join("figures"), "svg");
        for svg in &svgs {
            let rel = format!("figures/{}", svg.file_name().unwrap().to_string_lossy());
            assert!(
                html.contains(&format!("src=\"{rel}\"")),
                "{run}: {rel} not on the page"
            );
        }
        assert!(
            html.contains("<table>"),
            "{run}: the Markdown tables were not rendered"
        );
    }
    // A combined page of both runs, written elsewhere, links into its own figures folder.
    let out = runs.join("combined");
    let r = harness()
        .arg("report")
        .arg(runs.join("train"))
        .arg(runs.join("head"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let index = out.join("index.html");
    assert_eq!(bad_references(&index), Vec::<String>::new());
    let html = std::fs::read_to_string(&index).unwrap();
    assert!(
        html.contains("figures/train-") && html.contains("figures/head-"),
        "sections missing"
    );
    // Control: a removed figure is reported by the same check.
    let victim = files(&out.join("figures"), "svg").remove(0);
    std::fs::remove_file(&victim).unwrap();
    assert_eq!(
        bad_references(&index).len(),
        1,
        "a missing file went unnoticed"
    );
}

#[test]
fn plot_draws_one_episode_and_names_a_missing_one() {
    let runs = runs();
    let out = runs.join("plot");
    let r = harness()
        .arg("plot")
        .arg(runs.join("head"))
        .args(["--episode", "1", "--cell", "head", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let png = files(&out, "png");
    assert_eq!(png.len(), 1, "{png:?}");
    assert_eq!(
        png_size(&std::fs::read(&png[0]).unwrap()),
        Some((1400, 1350))
    );
    let r = harness()
        .arg("plot")
        .arg(runs.join("head"))
        .args(["--episode", "99", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(96));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("episode 99"), "{err}");
}

/// The data a replay page embeds.
fn replay_data(page: &Path) -> serde_json::Value {
    let html = std::fs::read_to_string(page).unwrap();
    let start = html.find("application/json\">").unwrap() + "application/json\">".len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end].replace("<\\/", "</")).unwrap()
}

/// Writes the replay of `episode` of the head run's `cell` into `out`; the page's path.
fn replay(cell: &str, episode: usize, out: &Path, extra: &[&str]) -> std::process::Output {
    harness()
        .arg("replay")
        .arg(runs().join("head"))
        .args(["--episode", &episode.to_string(), "--cell", cell, "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_replay_shows_every_controller_on_the_same_episode_with_the_moving_person_and_the_rays() {
    let out = runs().join("replay");
    let r = replay("head", 1, &out, &[]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let page = PathBuf::from(String::from_utf8_lossy(&r.stdout).trim());
    let html = std::fs::read_to_string(&page).unwrap();
    for remote in ["http://", "https://", "src=\"//"] {
        assert!(!html.contains(remote), "the page names {remote}");
    }
    let d = replay_data(&page);
    let views = d["views"].as_array().unwrap();
    let names: Vec<&str> = views
        .iter()
        .map(|v| v["controller"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "two_agent:avoid,reach",
            "shielded:two_agent:avoid,reach",
            "agent:reach",
            "straight_line"
        ]
    );
    for v in views {
        let t = v["t"].as_array().unwrap();
        let n = t.len();
        assert!(n > 5, "{}: {n} steps", v["controller"]);
        for key in [
            "tcp_m",
            "e_m",
            "d_obs_m",
            "acting",
            "arm",
            "obstacles",
            "rays",
            "touching",
        ] {
            assert_eq!(v[key].as_array().unwrap().len(), n, "{key}");
        }
        // Ten sensors of the head, each with an aperture and an end.
        assert_eq!(v["rays"][0].as_array().unwrap().len(), 10);
        // The person walks for 12 steps and then stands.
        let at = |k: usize| {
            v["obstacles"][k][0][1][0].as_array().unwrap()[0]
                .as_f64()
                .unwrap()
        };
        assert!((at(0) - at(8)).abs() > 0.1, "the person did not move");
        assert_eq!(at(15), at(n - 1), "the person did not stop");
        // The walking person is there from step 0 (no appearance step) and stays.
        let present = |k: usize| v["obstacles"][k][0][0].as_bool().unwrap();
        assert!((0..n).all(present));
    }
    assert!(views.iter().any(|v| !v["nearest"].is_null()));
}

#[test]
fn a_replay_refuses_a_scene_of_another_arm_and_names_a_missing_episode() {
    let out = runs().join("replay-bad");
    let r = replay("head", 99, &out, &[]);
    assert_eq!(r.status.code(), Some(96));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("no recorded episode 99"), "{err}");
    assert!(
        err.contains("recorded there: ") && err.contains("episodes 0–2"),
        "{err}"
    );
    let r = replay("head", 1, &out, &["--controller", "nonexistent"]);
    assert_eq!(r.status.code(), Some(96));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("nonexistent") && err.contains("straight_line"),
        "{err}"
    );
    // The same steps against a scene whose second joint sits 5 cm higher.
    let job = runs().join("head/figs-head/head/seed-0");
    let copy = runs().join("tampered/figs-head/head/seed-0");
    std::fs::create_dir_all(&copy).unwrap();
    for f in ["episodes.parquet", "steps.parquet", "job-eval.json"] {
        std::fs::copy(job.join(f), copy.join(f)).unwrap();
    }
    let mut scene: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(job.join("scene.json")).unwrap()).unwrap();
    let z = scene["arm"]["joints"][1]["origin"]["xyz_m"][2]
        .as_f64()
        .unwrap();
    scene["arm"]["joints"][1]["origin"]["xyz_m"][2] = (z + 0.05).into();
    std::fs::write(copy.join("scene.json"), scene.to_string()).unwrap();
    let r = harness()
        .arg("replay")
        .arg(runs().join("tampered"))
        .args(["--episode", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(96));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("scene.json") && err.contains("not the arm that ran"),
        "{err}"
    );
    // The report of that run still writes its tables, and says why the job has no replay.
    let r = harness()
        .arg("report")
        .arg(runs().join("tampered"))
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let index = std::fs::read_to_string(runs().join("tampered/index.html")).unwrap();
    assert!(index.contains("no replay:") && index.contains("not the arm that ran"));
}

#[test]
fn the_report_page_links_replays_of_the_headline_systems_worst_episodes() {
    let index = std::fs::read_to_string(runs().join("head/index.html")).unwrap();
    assert!(index.contains("Replays of the worst episodes"));
    let links: Vec<String> = references(&index)
        .into_iter()
        .filter(|r| r.starts_with("replays/") && r.ends_with(".html"))
        .collect();
    // Two cells, each at least its largest-e episode.
    assert!(links.len() >= 2, "{links:?}");
    for l in &links {
        assert!(runs().join("head").join(l).exists(), "{l}");
    }
}

/// The replay page in Debian's Chromium through playwright-core (scripts/browser): renders
/// without a console error or a network request, and the slider, play and orbiting each change
/// the picture. Skips (saying so) without node, chromium or `npm ci` in scripts/browser, unless
/// `HARNESS_REQUIRE_BROWSER=1` (CI) makes that a failure.
#[test]
fn the_replay_page_renders_in_a_headless_browser_and_its_slider_changes_the_picture() {
    let script = repo().join("scripts/browser/replay-test.mjs");
    let module = repo().join("scripts/browser/node_modules/playwright-core");
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let node_ok = std::process::Command::new("node")
        .arg("--version")
        .output()
        .is_ok();
    let missing: Vec<&str> = [
        (!node_ok).then_some("node"),
        (!Path::new(&chromium).exists()).then_some("chromium (apt-get install chromium)"),
        (!module.exists()).then_some("playwright-core (npm ci in scripts/browser)"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if !missing.is_empty() {
        assert!(
            std::env::var("HARNESS_REQUIRE_BROWSER").is_err(),
            "HARNESS_REQUIRE_BROWSER is set but {missing:?} is missing"
        );
        eprintln!("skipped: no {}", missing.join(", no "));
        return;
    }
    let out = runs().join("replay-browser");
    std::fs::create_dir_all(&out).unwrap();
    let r = replay("head", 0, &out, &[]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let page = PathBuf::from(String::from_utf8_lossy(&r.stdout).trim());
    let b = std::process::Command::new("node")
        .arg(&script)
        .arg(&page)
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        b.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&b.stdout),
        String::from_utf8_lossy(&b.stderr)
    );
    for shot in ["replay-first.png", "replay-later.png"] {
        let bytes = std::fs::read(out.join(shot)).unwrap();
        assert!(png_size(&bytes).is_some(), "{shot} is not a PNG");
    }
}
