//! `harness`: the command-line front end. A thin layer over the library.
//!
//! Exit codes: 0 ok; 96 configuration error (bad file, field or value); 100 regression found by
//! `check`; 101 a job failed while running; 2 bad command line (clap); 1 anything else.

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

use harness::env::config::{EnvConfig, SimMode};
use harness::eval::generate_testset;
use harness::{runner, scenario};
use std::io::IsTerminal;
use std::path::Path;

/// Exit code for configuration errors.
const EXIT_CONFIG: u8 = 96;
/// Exit code for a regression found by `check`.
const EXIT_REGRESSION: u8 = 100;
/// Exit code for a job that failed while running.
const EXIT_RUN: u8 = 101;

#[derive(Parser)]
#[command(
    name = "harness",
    version,
    about = "Train, evaluate and benchmark reach-avoid agents for a 6-DOF arm (Lindner & Milecki 2022)."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Check scenario files or folders without running anything.
    Validate {
        /// Files or folders (searched recursively for *.toml).
        #[arg(required = true)]
        paths: Vec<PathBuf>,
        /// Overrides `key.path=value` (after `extends` and the file; before sweep cells).
        #[arg(short = 's', long = "set")]
        set: Vec<String>,
    },
    /// Run every train and eval job of the scenarios (train jobs first), then print the report.
    /// Without paths: the embedded quick-start scenario (a small real sweep).
    Sweep(SweepArgs),
    /// Run only the train jobs of the scenarios.
    Train(SweepArgs),
    /// Run only the eval jobs (checkpoints of finished train jobs are reused).
    Eval(SweepArgs),
    /// Aggregate run directories into report.md, summary.csv, summary.json, figures (SVG and
    /// PNG) and a self-contained index.html.
    Report {
        /// Run directories (e.g. runs/quickstart); several make one page with a section each.
        #[arg(required = true)]
        run_dirs: Vec<PathBuf>,
        /// Output directory (default: the run directory; required with several runs).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Trajectory figures per scenario and cell (plus the first episode with a contact).
        #[arg(long, default_value_t = 2)]
        trajectories: usize,
        /// Write SVG figures only (smaller, for committed reports).
        #[arg(long)]
        no_png: bool,
    },
    /// Draw one episode's trajectory figure (SVG and PNG) from a run with recorded steps.
    Plot {
        /// Run directory.
        run_dir: PathBuf,
        /// Episode id in the test set.
        #[arg(long)]
        episode: usize,
        /// Scenario name (default: the first with recorded steps).
        #[arg(long)]
        scenario: Option<String>,
        /// Cell id, e.g. cell-1 (default: the first).
        #[arg(long)]
        cell: Option<String>,
        /// Controller, e.g. `two_agent:avoid,reach` (default: the first two-agent one).
        #[arg(long)]
        controller: Option<String>,
        /// Output directory.
        #[arg(long, default_value = ".")]
        out: PathBuf,
    },
    /// Compare a run with a baseline using the scenarios' [[regress]] rules; exit 100 on a regression.
    Check {
        /// Run directory.
        run_dir: PathBuf,
        /// Baseline directory (holding summary.json).
        #[arg(long)]
        baseline: PathBuf,
    },
    /// Save a run's statistics as a baseline (explicit; `check` never writes one).
    Baseline {
        /// Run directory.
        run_dir: PathBuf,
        /// Baseline directory to write.
        #[arg(long)]
        to: PathBuf,
    },
    /// Print the scenario file reference (the same text as docs/scenario.md).
    Explain,
    /// Benchmarks (JSON on stdout).
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
    /// Emulators of the hardware behind the hardware backends, for tests and demos over
    /// loopback.
    Emulate {
        #[command(subcommand)]
        what: EmulateCmd,
    },
    /// Generate a fixed test set with Algorithm 1 as CSV (metres).
    Testset {
        /// Scenario whose env.episode rules are used; the paper defaults when absent.
        scenario: Option<PathBuf>,
        /// Seed of the generator.
        #[arg(long, default_value_t = 2022)]
        seed: u64,
        /// Number of episodes.
        #[arg(long, default_value_t = 50)]
        n: usize,
        /// Step at which the obstacle appears.
        #[arg(long, default_value_t = 0)]
        appear_step: u32,
        /// Output file (written atomically); stdout when absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Keep the starts and goals of this test set (CSV) and draw new obstacle positions
        /// (the paper's Table 2 protocol); `--n` is then ignored.
        #[arg(long)]
        keep_start_goal: Option<PathBuf>,
    },
}

#[derive(clap::Args, Clone)]
struct SweepArgs {
    /// Scenario files or folders; none = the embedded quick-start scenario.
    paths: Vec<PathBuf>,
    /// Overrides `key.path=value` (after `extends` and the file; before sweep cells).
    /// `agents.NAME.key` addresses the agent called NAME.
    #[arg(short = 's', long = "set")]
    set: Vec<String>,
    /// List the jobs with their resolved configuration and do nothing else.
    #[arg(long)]
    dry_run: bool,
    /// Parallel jobs (each single-threaded); default = the number of cores.
    #[arg(long)]
    jobs: Option<usize>,
    /// Sweep name: results go to OUT/NAME (default: the single scenario's name, else "sweep").
    #[arg(long)]
    name: Option<String>,
    /// Results root.
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// Replace every scenario's test set by this CSV file (columns as `harness testset` writes).
    #[arg(long)]
    test_set: Option<PathBuf>,
    /// Print the summary as JSON on stdout (per group: avg_e_mm, std_e_mm, max_e_mm,
    /// collision_episodes, episodes, …) instead of the Markdown table.
    #[arg(long)]
    json: bool,
    /// Skip the figures and index.html (the tables are always written).
    #[arg(long)]
    no_figures: bool,
}

#[derive(Subcommand)]
enum EmulateCmd {
    /// A MELFA controller in real-time external control mode (UDP). Prints `listening on
    /// ADDR` first; with --log, writes its counters and every limit violation it found.
    Melfa {
        /// Address to listen on (port 0: any free port).
        #[arg(long, default_value = "127.0.0.1:10000")]
        bind: String,
        /// Scenario giving the robot, its home pose, the workspace and `backend.melfa`
        /// (period, margin, per-cycle limit); the paper defaults when absent.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Overrides for that scenario.
        #[arg(short = 's', long = "set")]
        set: Vec<String>,
        /// Answer at the controller's period (otherwise at once).
        #[arg(long)]
        realtime: bool,
        /// Mxt filter time constant (ms; 0: none).
        #[arg(long, default_value_t = 0.0)]
        filter_ms: f64,
        /// Injected fault: drop every n-th reply.
        #[arg(long, default_value_t = 0)]
        drop_every: u64,
        /// Injected fault: drop the replies from packet K on...
        #[arg(long, default_value_t = 0)]
        drop_from: u64,
        /// ...for this many packets.
        #[arg(long, default_value_t = 0)]
        drop_count: u64,
        /// Injected fault: stop replying after this many packets.
        #[arg(long, default_value_t = 0)]
        stop_after: u64,
        /// Injected fault: corrupt every n-th reply.
        #[arg(long, default_value_t = 0)]
        corrupt_every: u64,
        /// Injected fault: send every n-th reply twice.
        #[arg(long, default_value_t = 0)]
        duplicate_every: u64,
        /// Injected fault: delay every n-th reply...
        #[arg(long, default_value_t = 0)]
        delay_every: u64,
        /// ...by this long (ms).
        #[arg(long, default_value_t = 0.0)]
        delay_ms: f64,
        /// Write the log (JSON, atomically) here after every session and at exit.
        #[arg(long)]
        log: Option<PathBuf>,
        /// Exit after this many sessions have ended (0: run until killed).
        #[arg(long, default_value_t = 0)]
        sessions: u64,
    },
    /// The wrist sensor head: frames from the simulated head looking at a simulated scene, at
    /// 15 Hz, over a new pseudo-terminal (its path is printed) or a TCP socket.
    Head {
        /// Scenario whose env.sensor_head and test set are used; the paper defaults when absent.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Overrides for that scenario.
        #[arg(short = 's', long = "set")]
        set: Vec<String>,
        /// Test-set episode whose obstacles are shown (all present).
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// TCP position x,y,z (m); default the episode's start.
        #[arg(long, value_delimiter = ',')]
        tcp_m: Vec<f64>,
        /// Serve one TCP client at this address instead of a pseudo-terminal.
        #[arg(long)]
        bind: Option<String>,
        /// Stop sending after this many frames (the host must call the head stale).
        #[arg(long, default_value_t = 0)]
        frames: u64,
        /// Garbage bytes before every n-th frame (the host must resynchronise).
        #[arg(long, default_value_t = 0)]
        garbage_every: u64,
        /// Frame rate (Hz).
        #[arg(long, default_value_t = 15.0)]
        rate_hz: f64,
    },
    /// The reference driver of the external-process plugin protocol (JSON lines on
    /// stdin/stdout, docs/plugins.md), wrapping the simulator.
    Driver,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum ModeArg {
    Kinematic,
    Physics,
    All,
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Environment steps per second, single thread, paper scenario, obstacle present, random actions.
    Env {
        /// Print JSON (the only format; accepted for symmetry with other tools).
        #[arg(long)]
        json: bool,
        /// Steps per repeat.
        #[arg(long, default_value_t = 20_000)]
        steps: u64,
        /// Repeats (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Simulation mode(s).
        #[arg(long, value_enum, default_value_t = ModeArg::All)]
        mode: ModeArg,
        /// Scenario whose `env` is benchmarked; defaults to the paper environment.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// The Table A1 DDPG update (batch 256, one thread) against the PyTorch reference, plus the
    /// machine's single-core sgemm peak.
    Learner {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Timed rounds (the median is reported).
        #[arg(long, default_value_t = 7)]
        rounds: usize,
        /// Updates per round.
        #[arg(long, default_value_t = 30)]
        iters: usize,
        /// The PyTorch reference script; skipped with a message when PyTorch is missing.
        #[arg(long, default_value = "../shared/bench/ddpg_update_torch.py")]
        torch_script: PathBuf,
    },
    /// Real training throughput: Agent#1 on the paper scenario, Table A1, one update per step.
    Train {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Environment steps.
        #[arg(long, default_value_t = 5_000)]
        steps: u64,
    },
    /// Our damped-least-squares IK against rapier's multibody IK on random workspace targets.
    Ik {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Number of targets.
        #[arg(long, default_value_t = 1000)]
        targets: usize,
    },
}

enum Failure {
    Config(anyhow::Error),
    Run(anyhow::Error),
    Regression,
}

fn write_atomic(path: &Path, data: &str) -> Result<()> {
    harness::runner::results::write_atomic(path, data).map_err(|e| anyhow::anyhow!(e))
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.cmd {
        Cmd::Validate { paths, set } => validate(&paths, &set),
        Cmd::Emulate { what } => emulate(what),
        Cmd::Sweep(a) => sweep(a, None),
        Cmd::Train(a) => sweep(a, Some(true)),
        Cmd::Eval(a) => sweep(a, Some(false)),
        Cmd::Report {
            run_dirs,
            out,
            trajectories,
            no_png,
        } => {
            let out = match (out, run_dirs.as_slice()) {
                (Some(o), _) => o,
                (None, [one]) => one.clone(),
                (None, _) => {
                    return Err(Failure::Config(anyhow::anyhow!(
                        "several run directories need --out DIR for the combined page"
                    )))
                }
            };
            let opts = harness::report::figures::select::FigureOptions {
                trajectories,
                png: !no_png,
            };
            let page = harness::report::write_page(&run_dirs, &out, opts)
                .map_err(|e| Failure::Config(e.into()))?;
            print!("{}", page.markdown);
            eprintln!(
                "wrote {}/report.md, {} figures under {}/figures and {}",
                out.display(),
                page.figures.len(),
                out.display(),
                page.index.display()
            );
            Ok(())
        }
        Cmd::Plot {
            run_dir,
            episode,
            scenario,
            cell,
            controller,
            out,
        } => {
            let fig = harness::report::figures::select::plot_episode(
                &run_dir,
                scenario.as_deref(),
                cell.as_deref(),
                episode,
                controller.as_deref(),
                &out,
            )
            .map_err(|e| Failure::Config(e.into()))?;
            println!("{}", fig.svg.display());
            if let Some(png) = &fig.png {
                println!("{}", png.display());
            }
            Ok(())
        }
        Cmd::Check { run_dir, baseline } => check(&run_dir, &baseline),
        Cmd::Baseline { run_dir, to } => {
            let n = harness::report::save_baseline(&run_dir, &to)
                .map_err(|e| Failure::Config(e.into()))?;
            println!("saved {n} groups to {}/summary.json", to.display());
            Ok(())
        }
        Cmd::Explain => {
            print!("{}", include_str!("../../../docs/scenario.md"));
            Ok(())
        }
        Cmd::Bench { what } => match what {
            BenchCmd::Env {
                json: _,
                steps,
                repeats,
                mode,
                scenario,
            } => {
                let base = match &scenario {
                    Some(p) => {
                        scenario::load(p, &[])
                            .map_err(|e| Failure::Config(e.into()))?
                            .env
                    }
                    None => EnvConfig::paper(),
                };
                let modes: Vec<SimMode> = match mode {
                    ModeArg::Kinematic => vec![SimMode::Kinematic],
                    ModeArg::Physics => vec![SimMode::Physics],
                    ModeArg::All => vec![SimMode::Kinematic, SimMode::Physics],
                };
                let mut out = Vec::new();
                let mut ratios = Vec::new();
                for m in modes {
                    let (gt, sh, cmp) =
                        harness::bench::bench_env_sources(&base, m, steps, repeats.max(1), 7)
                            .map_err(|e| Failure::Run(anyhow::anyhow!("{e}")))?;
                    out.push(gt);
                    out.push(sh);
                    ratios.push(cmp);
                }
                let j = serde_json::json!({
                    "bench": "env",
                    "threads": 1,
                    "results": out,
                    "sensor_head_vs_ground_truth": ratios,
                });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
            BenchCmd::Learner {
                json: _,
                rounds,
                iters,
                torch_script,
            } => {
                let b = harness::bench::bench_learner(rounds, iters, &torch_script);
                let j = serde_json::json!({ "bench": "learner", "threads": 1, "result": b });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
            BenchCmd::Train { json: _, steps } => {
                let b = harness::bench::bench_train(steps, 3)
                    .map_err(|e| Failure::Run(anyhow::anyhow!("{e}")))?;
                let j = serde_json::json!({ "bench": "train", "threads": 1, "result": b });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
            BenchCmd::Ik { json: _, targets } => {
                let b = harness::bench::bench_ik(targets, 11)
                    .map_err(|e| Failure::Run(anyhow::anyhow!("{e}")))?;
                let j = serde_json::json!({ "bench": "ik", "result": b });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
        },
        Cmd::Testset {
            scenario,
            seed,
            n,
            appear_step,
            out,
            keep_start_goal,
        } => {
            let mut cfg = match &scenario {
                Some(p) => {
                    scenario::load(p, &[])
                        .map_err(|e| Failure::Config(e.into()))?
                        .env
                }
                None => EnvConfig::paper(),
            };
            cfg.episode.appear_step = appear_step;
            let set = match &keep_start_goal {
                Some(file) => {
                    let base = harness::scenario::testset::read_csv(file, &cfg)
                        .map_err(|e| Failure::Config(anyhow::anyhow!("{e}")))?;
                    harness::eval::redraw_testset_obstacles(&cfg, &base, seed)
                }
                None => generate_testset(&cfg, n, seed),
            }
            .map_err(|e| Failure::Config(anyhow::anyhow!("{e}")))?;
            let csv = harness::scenario::testset::to_csv(&set);
            match out {
                Some(p) => write_atomic(&p, &csv).map_err(Failure::Run)?,
                None => print!("{csv}"),
            }
            Ok(())
        }
    }
}

fn parse_sets(set: &[String]) -> Result<Vec<(String, toml::Value)>, Failure> {
    set.iter()
        .map(|kv| {
            let (k, v) = kv.split_once('=').ok_or_else(|| {
                Failure::Config(anyhow::anyhow!("-s {kv}: expected key.path=value"))
            })?;
            Ok((k.trim().to_string(), scenario::parse_value(v.trim())))
        })
        .collect()
}

fn validate(paths: &[PathBuf], set: &[String]) -> Result<(), Failure> {
    let overrides = parse_sets(set)?;
    let files = runner::scenario_files(paths).map_err(|e| Failure::Config(e.into()))?;
    if files.is_empty() {
        return Err(Failure::Config(anyhow::anyhow!(
            "no *.toml files under the given paths"
        )));
    }
    let mut bad = 0;
    for f in &files {
        let v = match scenario::load_value(f) {
            Ok(v) => v,
            Err(e) => {
                eprintln!("error: {e}");
                bad += 1;
                continue;
            }
        };
        if v.get("schema").is_none() {
            println!(
                "ok   {} (fragment: used through extends, not run)",
                f.display()
            );
            continue;
        }
        match scenario::load(f, &overrides).and_then(|sc| sc.episodes(f).map(|e| (sc, e))) {
            Ok((sc, eps)) => {
                let cells = runner::cells(&sc.sweep).len();
                println!(
                    "ok   {} ({} cells × {} seeds, {} agents, {} test episodes)",
                    f.display(),
                    cells,
                    sc.sweep.seeds.len(),
                    sc.agents.len(),
                    eps.len()
                );
            }
            Err(e) => {
                eprintln!("error: {e}");
                bad += 1;
            }
        }
    }
    if bad > 0 {
        return Err(Failure::Config(anyhow::anyhow!(
            "{bad} of {} files invalid",
            files.len()
        )));
    }
    Ok(())
}

const QUICKSTART: &str = include_str!("../../../scenarios/quickstart.toml");

fn sweep(a: SweepArgs, only_train: Option<bool>) -> Result<(), Failure> {
    let mut overrides = parse_sets(&a.set)?;
    if let Some(ts) = &a.test_set {
        let abs = std::path::absolute(ts)
            .map_err(|e| Failure::Config(anyhow::anyhow!("--test-set {}: {e}", ts.display())))?;
        let mut t = toml::Table::new();
        t.insert(
            "file".into(),
            toml::Value::String(abs.to_string_lossy().into_owned()),
        );
        overrides.push(("testset".into(), toml::Value::Table(t)));
    }
    let mut paths = a.paths.clone();
    let name = match (&a.name, paths.as_slice()) {
        (Some(n), _) => n.clone(),
        (None, []) => "quickstart".into(),
        (None, [p]) if p.is_file() => p
            .file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned()),
        _ => "sweep".into(),
    };
    if paths.is_empty() {
        let p = a.out.join(&name).join("quickstart.toml");
        write_atomic(&p, QUICKSTART).map_err(Failure::Run)?;
        paths.push(p);
    }
    let mut jobs =
        runner::plan(&paths, &overrides, &a.out, &name).map_err(|e| Failure::Config(e.into()))?;
    if let Some(train) = only_train {
        jobs.retain(|j| matches!(j.kind, runner::JobKind::Train { .. }) == train);
    }
    if jobs.is_empty() {
        return Err(Failure::Config(anyhow::anyhow!(
            "no jobs: the paths hold no scenario (files with `schema = 1`)"
        )));
    }
    if a.dry_run {
        for j in &jobs {
            println!("{}  [{}]  -> {}", j.name(), j.cell.label, j.dir.display());
        }
        println!("{} jobs (dry run: nothing was run)", jobs.len());
        if let Some(j) = jobs.first() {
            println!(
                "\nresolved configuration of {}:\n{}",
                j.name(),
                toml::to_string(&j.scenario).unwrap_or_default()
            );
        }
        return Ok(());
    }
    let threads = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let plain = std::env::var("CI").is_ok_and(|v| v == "true") || !std::io::stderr().is_terminal();
    let bar = if plain {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(jobs.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} jobs, {elapsed} elapsed, ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    eprintln!(
        "sweep {name}: {} jobs on {threads} threads -> {}",
        jobs.len(),
        a.out.join(&name).display()
    );
    let progress = |n: usize, total: usize, job: &str, what: &str| {
        if plain {
            eprintln!("[{n}/{total}] {job}: {what}");
        } else {
            bar.set_position(n as u64);
            bar.set_message(format!("{job}: {what}"));
        }
    };
    if jobs.iter().any(|j| j.scenario.backend.exclusive()) {
        // A hardware session ends with END on Ctrl-C (the job then fails naming it); a second
        // Ctrl-C exits at once.
        use harness::backend::melfa::INTERRUPTED;
        use std::sync::atomic::Ordering;
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("interrupted: ending the hardware session (Ctrl-C again to exit at once)");
        });
    }
    let t0 = std::time::Instant::now();
    let summary = runner::run(&jobs, threads, &progress).map_err(|e| match e {
        runner::RunError::Changed { .. } | runner::RunError::Scenario(_) => {
            Failure::Config(e.into())
        }
        other => Failure::Run(other.into()),
    })?;
    bar.finish_and_clear();
    eprintln!(
        "sweep {name}: {} run, {} skipped (already done), {} failed in {:.1} s",
        summary.done,
        summary.skipped,
        summary.failed.len(),
        t0.elapsed().as_secs_f64()
    );
    for f in &summary.failed {
        eprintln!("  {f}");
    }
    if only_train != Some(true) {
        let run_dir = a.out.join(&name);
        if !a.no_figures {
            let opts = harness::report::figures::select::FigureOptions::default();
            match harness::report::write_page(std::slice::from_ref(&run_dir), &run_dir, opts) {
                Ok(p) => eprintln!(
                    "report page: {} ({} figures)",
                    p.index.display(),
                    p.figures.len()
                ),
                Err(e) => eprintln!("no figures: {e}"),
            }
        }
        match harness::report::write_report(&run_dir) {
            Ok(md) if !a.json => print!("{md}"),
            Ok(_) => {
                let stats =
                    harness::report::summarize(&run_dir).map_err(|e| Failure::Run(e.into()))?;
                let v = harness::report::summary_json(&stats);
                println!(
                    "{}",
                    serde_json::to_string_pretty(&v).map_err(|e| Failure::Run(e.into()))?
                );
            }
            Err(e) => eprintln!("no report: {e}"),
        }
    }
    if !summary.failed.is_empty() {
        return Err(Failure::Run(anyhow::anyhow!(
            "{} jobs failed",
            summary.failed.len()
        )));
    }
    Ok(())
}

fn check(run_dir: &Path, baseline: &Path) -> Result<(), Failure> {
    // The rules come from the frozen configurations of the run's jobs.
    let rules = harness::report::rules_of_run(run_dir);
    if rules.is_empty() {
        return Err(Failure::Config(anyhow::anyhow!(
            "{}: no [[regress]] rules in the run's configurations",
            run_dir.display()
        )));
    }
    let v =
        harness::report::check(run_dir, baseline, &rules).map_err(|e| Failure::Config(e.into()))?;
    print!("{}", harness::report::verdict_table(&v));
    let bad = v.iter().filter(|x| !x.ok).count();
    if bad > 0 {
        eprintln!("{bad} of {} checks regressed", v.len());
        return Err(Failure::Regression);
    }
    eprintln!("all {} checks passed", v.len());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Config(e)) => {
            eprintln!("configuration error: {e:#}");
            ExitCode::from(EXIT_CONFIG)
        }
        Err(Failure::Run(e)) => {
            eprintln!("job failed: {e:#}");
            ExitCode::from(EXIT_RUN)
        }
        Err(Failure::Regression) => ExitCode::from(EXIT_REGRESSION),
    }
}

/// The emulators' setting: the scenario (when given) and its `env`, else the paper defaults.
fn emulation_setting(
    file: Option<&Path>,
    set: &[String],
) -> Result<(Option<scenario::Scenario>, EnvConfig), Failure> {
    let overrides = parse_sets(set)?;
    let sc = file
        .map(|f| scenario::load(f, &overrides).map_err(|e| Failure::Config(e.into())))
        .transpose()?;
    let env = sc
        .as_ref()
        .map_or_else(EnvConfig::default, |s| s.env.clone());
    Ok((sc, env))
}

fn emulate(what: EmulateCmd) -> Result<(), Failure> {
    use harness::emulate;
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let cfg_err = |e: &dyn std::fmt::Display| Failure::Config(anyhow::anyhow!("{e}"));
    match what {
        EmulateCmd::Driver => {
            let stdin = std::io::stdin();
            emulate::driver::serve(stdin.lock(), std::io::stdout().lock())
                .map_err(|e| Failure::Run(anyhow::anyhow!("driver: {e}")))
        }
        EmulateCmd::Melfa {
            bind,
            scenario,
            set,
            realtime,
            filter_ms,
            drop_every,
            drop_from,
            drop_count,
            stop_after,
            corrupt_every,
            duplicate_every,
            delay_every,
            delay_ms,
            log,
            sessions,
        } => {
            let (sc, env) = emulation_setting(scenario.as_deref(), &set)?;
            let melfa = sc
                .as_ref()
                .map(|s| s.backend.melfa.clone())
                .unwrap_or_default();
            let model = Arc::new(harness::env::load_robot(&env.robot).map_err(|e| cfg_err(&e))?);
            let (home, _) = harness::env::home_and_tool(&env, &model).map_err(|e| cfg_err(&e))?;
            let limits = harness::backend::melfa::Limits::new(&model, &env, &melfa);
            let cfg = emulate::melfa::EmulatorConfig {
                model,
                initial_q: home,
                period_s: melfa.period_s,
                realtime,
                filter_s: filter_ms * 1e-3,
                safety_box: limits.safety_box,
                cycle_speed_fraction: melfa.cycle_speed_fraction,
                faults: emulate::melfa::Faults {
                    drop_every,
                    drop_from,
                    drop_count,
                    stop_after,
                    corrupt_every,
                    duplicate_every,
                    delay_every,
                    delay_s: delay_ms * 1e-3,
                },
                keep_moves: false,
            };
            let emu = emulate::melfa::Emulator::start(&bind, cfg)
                .map_err(|e| Failure::Run(anyhow::anyhow!("bind {bind}: {e}")))?;
            println!("listening on {}", emu.addr());
            use std::io::Write as _;
            let _ = std::io::stdout().flush();
            let write_log = |l: &emulate::melfa::EmulatorLog| -> Result<(), Failure> {
                if let Some(p) = &log {
                    let text =
                        serde_json::to_string_pretty(&l).map_err(|e| Failure::Run(e.into()))?;
                    write_atomic(p, &text).map_err(Failure::Run)?;
                }
                Ok(())
            };
            let mut ends = 0;
            loop {
                std::thread::sleep(std::time::Duration::from_millis(100));
                let l = emu.log();
                if l.ends != ends {
                    ends = l.ends;
                    write_log(&l)?;
                }
                if sessions > 0 && l.ends >= sessions {
                    break;
                }
            }
            let l = emu.stop();
            write_log(&l)?;
            eprintln!(
                "emulator: {} sessions, {} moves, {} violations",
                l.sessions,
                l.move_count,
                l.violations.len()
            );
            Ok(())
        }
        EmulateCmd::Head {
            scenario,
            set,
            episode,
            tcp_m,
            bind,
            frames,
            garbage_every,
            rate_hz,
        } => {
            let (sc, env) = emulation_setting(scenario.as_deref(), &set)?;
            let obstacles = match (&sc, &scenario) {
                (Some(s), Some(f)) => s
                    .episodes(f)
                    .map_err(|e| cfg_err(&e))?
                    .get(episode)
                    .ok_or_else(|| cfg_err(&format!("--episode {episode}: not in the test set")))?
                    .clone(),
                _ => harness::env::EpisodeSpec {
                    start_m: [0.9, 0.0, 0.75],
                    goal_m: [0.9, 0.0, 0.75],
                    obstacles: Vec::new(),
                },
            };
            let model = harness::env::load_robot(&env.robot).map_err(|e| cfg_err(&e))?;
            let (_, tool) = harness::env::home_and_tool(&env, &model).map_err(|e| cfg_err(&e))?;
            let p = match tcp_m.as_slice() {
                [x, y, z] => [*x, *y, *z],
                [] => obstacles.start_m,
                _ => return Err(cfg_err(&"--tcp-m: expected x,y,z (m)")),
            };
            let tcp = nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(p[0], p[1], p[2]),
                tool,
            );
            let mut scene = harness::sim::obstacle::Scene::new(
                obstacles
                    .obstacles
                    .iter()
                    .map(|o| harness::sim::obstacle::ObstacleSpec {
                        appear_step: 0,
                        appear_after: None,
                        ..o.clone()
                    })
                    .collect(),
            );
            scene.update(0, 0.0);
            let head = harness::sim::tof::SensorHead::new(env.sensor_head.clone(), 1)
                .map_err(|e| cfg_err(&format!("sensor_head.{}: {}", e.field, e.expected)))?;
            let mut stream = emulate::head::HeadStream {
                head,
                scene,
                tcp,
                rate_hz,
                max_frames: frames,
                garbage_every,
            };
            let stop = AtomicBool::new(false);
            use std::io::Write as _;
            match bind {
                Some(addr) => {
                    let l = std::net::TcpListener::bind(&addr)
                        .map_err(|e| Failure::Run(anyhow::anyhow!("bind {addr}: {e}")))?;
                    let local = l.local_addr().map_err(|e| Failure::Run(e.into()))?;
                    println!("listening on tcp://{local}");
                    let _ = std::io::stdout().flush();
                    let (mut sock, _) = l.accept().map_err(|e| Failure::Run(e.into()))?;
                    let n = stream.run(&mut sock, &stop);
                    eprintln!("head: {n} frames sent");
                }
                None => {
                    let (mut master, slave) = serialport::TTYPort::pair()
                        .map_err(|e| Failure::Run(anyhow::anyhow!("pseudo-terminal: {e}")))?;
                    let name = serialport::SerialPort::name(&slave).unwrap_or_default();
                    println!("pty {name}");
                    let _ = std::io::stdout().flush();
                    let n = stream.run(&mut master, &stop);
                    eprintln!("head: {n} frames sent");
                }
            }
            Ok(())
        }
    }
}
