//! `harness`: the command-line front end, a thin layer over the library: it parses arguments,
//! calls one library function per command and maps errors to exit codes.
//!
//! Exit codes: 0 ok; 96 configuration error (bad file, field or value); 100 regression found by
//! `check`; 101 a job failed while running; 2 bad command line (clap); 1 anything else.

use anyhow::anyhow;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

use harness::bench::{BenchCmd, BenchError};
use harness::emulate::serve::EmulateCmd;
use harness::report::figures::select::{plot_episode, FigureOptions};
use harness::report::tables;
use harness::runner::cluster::{self, SlurmArgs, SlurmError};
use harness::runner::sweep::{self, Phase, SweepArgs};
use harness::runner::RunError;
use harness::scenario::testset::{self, TestsetArgs};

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
    /// Check scenario files or folders without running anything (every sweep cell included).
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
    Report(harness::report::ReportArgs),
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
    /// Write one episode as a self-contained 3D replay page (HTML, works offline from file://).
    Replay(harness::report::replay::ReplayArgs),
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
    Testset(TestsetArgs),
    /// Combine run directories (the shards of a sweep) into one run; list the jobs that are
    /// missing or failed and the --array= list to resubmit (exit 101 when any are missing).
    Merge {
        /// Run directories to combine.
        #[arg(required = true)]
        run_dirs: Vec<PathBuf>,
        /// The merged run directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write a Slurm array script of a sweep's shards and a merge-and-report script
    /// (docs/cluster.md); --submit submits them.
    Slurm(SlurmArgs),
    /// JSON-lines servers on stdin/stdout: the environment (for Python) or an agent's policy.
    #[command(subcommand)]
    Serve(harness::serve::ServeCmd),
    /// Hyperparameter search over the scenario's [tune] table (TPE or random; an Optuna journal).
    Tune(harness::tune::TuneArgs),
}

/// How a command failed, which decides the exit code.
enum Failure {
    Config(anyhow::Error),
    Run(anyhow::Error),
    Regression,
}

fn config(e: impl Into<anyhow::Error>) -> Failure {
    Failure::Config(e.into())
}

fn run_failed(e: impl Into<anyhow::Error>) -> Failure {
    Failure::Run(e.into())
}

fn failure(is_config: bool, e: impl Into<anyhow::Error>) -> Failure {
    [run_failed, config][usize::from(is_config)](e.into())
}

/// Planning errors are the user's; a job that breaks while running is not.
fn sweep_failure(e: RunError) -> Failure {
    let is_config = matches!(e, RunError::Changed { .. } | RunError::Scenario(_));
    failure(is_config, e)
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.cmd {
        Cmd::Validate { paths, set } => validate(&paths, &set),
        Cmd::Sweep(a) => sweep(a, Phase::All),
        Cmd::Train(a) => sweep(a, Phase::Train),
        Cmd::Eval(a) => sweep(a, Phase::Eval),
        Cmd::Report(a) => report(&a),
        Cmd::Plot {
            run_dir,
            episode,
            scenario,
            cell,
            controller,
            out,
        } => {
            let fig = plot_episode(
                &run_dir,
                scenario.as_deref(),
                cell.as_deref(),
                episode,
                controller.as_deref(),
                &out,
            )
            .map_err(config)?;
            println!("{}", fig.svg.display());
            if let Some(png) = &fig.png {
                println!("{}", png.display());
            }
            Ok(())
        }
        Cmd::Replay(a) => {
            let page = harness::report::replay::write_replay(&a).map_err(config)?;
            println!("{}", page.display());
            Ok(())
        }
        Cmd::Check { run_dir, baseline } => check(&run_dir, &baseline),
        Cmd::Baseline { run_dir, to } => {
            let n = harness::report::save_baseline(&run_dir, &to).map_err(config)?;
            println!("saved {n} groups to {}/summary.json", to.display());
            Ok(())
        }
        Cmd::Explain => {
            print!("{}", include_str!("../../../docs/scenario.md"));
            Ok(())
        }
        Cmd::Bench { what } => {
            let v = harness::bench::run(&what).map_err(|e| match e {
                BenchError::Scenario(_) => config(e),
                other => run_failed(other),
            })?;
            println!("{}", serde_json::to_string_pretty(&v).map_err(run_failed)?);
            Ok(())
        }
        Cmd::Emulate { what } => harness::emulate::serve::run(&what, &mut std::io::stdout())
            .map_err(|e| failure(e.is_config(), e)),
        Cmd::Merge { run_dirs, out } => merge(&run_dirs, &out),
        Cmd::Slurm(a) => slurm(a),
        Cmd::Serve(c) => harness::serve::run(&c).map_err(|e| failure(e.is_config(), e)),
        Cmd::Tune(a) => harness::tune::run(&a, &|line| eprintln!("{line}"))
            .map(|o| print!("{}", harness::tune::report(&o)))
            .map_err(|e| failure(e.is_config(), e)),
        Cmd::Testset(a) => write_testset(&a),
    }
}

fn report(a: &harness::report::ReportArgs) -> Result<(), Failure> {
    let out = match (a.out.clone(), a.run_dirs.as_slice()) {
        (Some(o), _) => o,
        (None, [one]) => one.clone(),
        (None, _) => {
            return Err(config(anyhow!(
                "several run directories need --out DIR for the combined page"
            )))
        }
    };
    let opts = FigureOptions {
        trajectories: a.trajectories,
        png: !a.no_png,
    };
    let page = harness::report::write_page(&a.run_dirs, &out, opts).map_err(config)?;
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

fn write_testset(a: &testset::TestsetArgs) -> Result<(), Failure> {
    let (set, draws) = testset::generate(a).map_err(config)?;
    let csv = testset::render(&set, a.out.as_deref()).map_err(config)?;
    match &a.out {
        Some(p) => {
            harness::results::write_atomic(p, csv).map_err(run_failed)?;
            if let Some(d) = &draws {
                let path = testset::draws_path(p);
                harness::results::io::write_json(&path, d).map_err(run_failed)?;
            }
        }
        None => print!("{csv}"),
    }
    if let Some(d) = &draws {
        eprintln!(
            "{} kept of {} candidates; rejected: {:?}",
            d.kept, d.candidates, d.reasons
        );
    }
    Ok(())
}

fn validate(paths: &[PathBuf], set: &[String]) -> Result<(), Failure> {
    let checks = harness::tune::validate_files(paths, set).map_err(config)?;
    if checks.is_empty() {
        return Err(config(anyhow!("no *.toml files under the given paths")));
    }
    let bad = checks.iter().filter(|c| c.is_err()).count();
    checks.iter().flatten().for_each(|l| println!("{l}"));
    checks
        .iter()
        .filter_map(|c| c.as_ref().err())
        .for_each(|l| eprintln!("{l}"));
    if bad > 0 {
        return Err(config(anyhow!("{bad} of {} files invalid", checks.len())));
    }
    Ok(())
}

fn sweep(a: SweepArgs, phase: Phase) -> Result<(), Failure> {
    let req = a.request(phase).map_err(|e| config(anyhow!(e)))?;
    let shard = req.shard;
    let planned = sweep::prepare(&req).map_err(sweep_failure)?;
    for n in &planned.notes {
        eprintln!("warning: {n}");
    }
    let threads = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if a.dry_run {
        print!(
            "{}",
            sweep::dry_run_listing(&planned.jobs, a.verbose, threads, !a.no_estimate)
        );
        return Ok(());
    }
    let summary = sweep::run_planned(&planned, threads).map_err(sweep_failure)?;
    if shard.is_some() {
        // A shard's report would cover its share only: the merged run gets the report.
        eprintln!(
            "shard {} done: combine the shards' run directories with `harness merge DIR… --out RUN`",
            planned.name
        );
    } else if phase != Phase::Train {
        let after = harness::report::after_sweep(&planned.run_dir, !a.no_figures);
        match after.page {
            Some(Ok(p)) => eprintln!(
                "report page: {} ({} figures)",
                p.index.display(),
                p.figures.len()
            ),
            Some(Err(e)) => eprintln!("no figures: {e}"),
            None => {}
        }
        match after.report {
            Ok(w) if !a.json => {
                let report_md = planned.run_dir.join("report.md");
                print!(
                    "{}",
                    tables::terminal(&w.stats, &w.headlines, &w.markdown, a.wide, &report_md)
                );
            }
            Ok(w) => println!(
                "{}",
                serde_json::to_string_pretty(&w.stats).map_err(run_failed)?
            ),
            Err(e) => eprintln!("no report: {e}"),
        }
    }
    if !summary.failed.is_empty() {
        return Err(run_failed(anyhow!("{} jobs failed", summary.failed.len())));
    }
    Ok(())
}

fn merge(run_dirs: &[PathBuf], out: &std::path::Path) -> Result<(), Failure> {
    let r = cluster::merge(run_dirs, out).map_err(config)?;
    eprint!("{}", r.describe(run_dirs, out));
    if r.missing.is_empty() {
        return Ok(());
    }
    let (missing, planned) = (r.missing.len(), r.planned);
    Err(run_failed(anyhow!("{missing} of {planned} jobs missing")))
}

fn slurm(a: SlurmArgs) -> Result<(), Failure> {
    let o = cluster::slurm_command(a).map_err(|e| match e {
        SlurmError::Plan(e) => sweep_failure(e),
        SlurmError::Argument(_) => config(e),
        SlurmError::Io(_) => run_failed(e),
    })?;
    eprint!("{}", o.describe());
    match &o.submitted {
        Some((array, merge)) => println!("{array} {merge}"),
        None => println!("{}", o.scripts.array.display()),
    }
    Ok(())
}

fn check(run_dir: &std::path::Path, baseline: &std::path::Path) -> Result<(), Failure> {
    let v = harness::report::check_run(run_dir, baseline).map_err(|e| config(anyhow!(e)))?;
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
    match run(Cli::parse()) {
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
