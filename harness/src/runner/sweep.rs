//! What `harness sweep|train|eval` and `harness validate` do, as library functions: resolve
//! the paths, name the sweep, plan the jobs (the embedded quick-start scenario when no path is
//! given), run them with a progress display, and check scenario files the way a sweep would.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use super::cluster::{self, Shard};
use super::{cells, plan, run, scenario_files, Job, JobKind, RunError, SweepSummary};
use crate::results::io::write_atomic;
use crate::results::plan::PlanFile;
use crate::scenario::{self, ScenarioError};

/// What the sweep runs without paths: the committed agents on the paper's Table 1 points
/// (seconds), then the quick-start training sweep. The files keep their places in the
/// checkout, so their relative paths (fragments, test set, checkpoints) hold unchanged where
/// they are written: `OUT/quickstart/embedded/`.
pub const QUICKSTART: &[(&str, &[u8])] = &[
    (
        "scenarios/paper/table1.toml",
        include_bytes!("../../../scenarios/paper/table1.toml"),
    ),
    (
        "scenarios/quickstart.toml",
        include_bytes!("../../../scenarios/quickstart.toml"),
    ),
    (
        "scenarios/base/ours.toml",
        include_bytes!("../../../scenarios/base/ours.toml"),
    ),
    (
        "scenarios/base/paper-env.toml",
        include_bytes!("../../../scenarios/base/paper-env.toml"),
    ),
    (
        "scenarios/paper/testsets/table1.csv",
        include_bytes!("../../../scenarios/paper/testsets/table1.csv"),
    ),
    (
        "agents/pretrained/avoid.safetensors",
        include_bytes!("../../../agents/pretrained/avoid.safetensors"),
    ),
    (
        "agents/pretrained/reach.safetensors",
        include_bytes!("../../../agents/pretrained/reach.safetensors"),
    ),
];

/// The scenario files of [`QUICKSTART`], in the order they are listed.
const QUICKSTART_SCENARIOS: [&str; 2] =
    ["scenarios/paper/table1.toml", "scenarios/quickstart.toml"];

/// Which jobs of the plan run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Train and eval jobs (train first).
    All,
    /// Train jobs only.
    Train,
    /// Eval jobs only (checkpoints of finished train jobs are reused).
    Eval,
}

/// A sweep as the command line states it.
#[derive(Debug, Clone)]
pub struct SweepRequest {
    /// Scenario files or folders; empty = the embedded quick-start scenario.
    pub paths: Vec<PathBuf>,
    /// Overrides `key.path=value`, as typed.
    pub set: Vec<String>,
    /// A test-set CSV that replaces every scenario's test set.
    pub test_set: Option<PathBuf>,
    /// Sweep name (default: the single scenario file's stem, else `sweep`).
    pub name: Option<String>,
    /// Results root.
    pub out: PathBuf,
    /// Which jobs run.
    pub phase: Phase,
    /// Run only this shard's job directories, into `OUT/NAME-shard-I-of-N`.
    pub shard: Option<Shard>,
}

/// `harness sweep|train|eval`'s arguments.
#[derive(clap::Args, Clone, Debug)]
pub struct SweepArgs {
    /// Scenario files or folders; none = the embedded quick-start scenario.
    pub paths: Vec<PathBuf>,
    /// Overrides `key.path=value` (after `extends` and the file; before sweep cells).
    /// `agents.NAME.key` addresses the agent called NAME.
    #[arg(short = 's', long = "set")]
    pub set: Vec<String>,
    /// List the plan and do nothing else: one line per job (scenario, cell, seed, kind), then
    /// the train steps, evaluated episodes and an estimated wall time for `--jobs` from rates
    /// calibrated on this machine (about a second).
    #[arg(long)]
    pub dry_run: bool,
    /// With `--dry-run`: each cell's resolved assignments and job folder under its line.
    #[arg(long, requires = "dry_run")]
    pub verbose: bool,
    /// With `--dry-run`: no calibration and no time estimate.
    #[arg(long, requires = "dry_run")]
    pub no_estimate: bool,
    /// Parallel jobs (each single-threaded); default = the number of cores.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Sweep name: results go to OUT/NAME (default: the single scenario's name, else "sweep").
    #[arg(long)]
    pub name: Option<String>,
    /// Results root.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// Replace every scenario's test set by this CSV file (columns as `harness testset` writes).
    #[arg(long)]
    pub test_set: Option<PathBuf>,
    /// Print the statistics as JSON on stdout (the records of summary.json, docs/results.md)
    /// instead of the Markdown table.
    #[arg(long)]
    pub json: bool,
    /// Skip the figures and index.html (the tables are always written).
    #[arg(long)]
    pub no_figures: bool,
    /// Print every table (all controllers and variants, seeds, leaderboards), not only the
    /// headline table; report.md always has them all.
    #[arg(long)]
    pub wide: bool,
    /// Run only shard I of N (0-based) of the sweep's job directories, into
    /// OUT/NAME-shard-I-of-N (combine the shards with `harness merge`).
    #[arg(long, conflicts_with = "shard_from_env")]
    pub shard: Option<Shard>,
    /// Take the shard from the environment: SLURM_ARRAY_TASK_ID/MIN/COUNT, or
    /// JOB_COMPLETION_INDEX (Kubernetes), with HARNESS_SHARD_COUNT fixing the count.
    #[arg(long)]
    pub shard_from_env: bool,
}

impl SweepArgs {
    /// The request these arguments make for `phase` (`--shard-from-env` read from the
    /// environment here).
    pub fn request(&self, phase: Phase) -> Result<SweepRequest, String> {
        let shard = if self.shard_from_env {
            Some(Shard::from_env(&|k| std::env::var(k).ok())?)
        } else {
            self.shard
        };
        Ok(SweepRequest {
            paths: self.paths.clone(),
            set: self.set.clone(),
            test_set: self.test_set.clone(),
            name: self.name.clone(),
            out: self.out.clone(),
            phase,
            shard,
        })
    }
}

/// A planned sweep.
#[derive(Debug, Clone)]
pub struct PlannedSweep {
    /// Sweep name.
    pub name: String,
    /// Its run directory (`out/name`).
    pub run_dir: PathBuf,
    /// The jobs of the requested phase (and shard).
    pub jobs: Vec<Job>,
    /// Every job of the sweep (all phases and shards), for `plan.json`.
    pub plan: PlanFile,
    /// Warnings for the user, one per scenario and note (`<scenario>: <note>`), e.g. the
    /// `[[regress]]` rules a `-s eval.controllers=…` dropped.
    pub notes: Vec<String>,
}

/// Resolves and plans a sweep; every configuration error surfaces here, before any work.
pub fn prepare(req: &SweepRequest) -> Result<PlannedSweep, RunError> {
    let mut overrides = scenario::parse_overrides(&req.set)?;
    if let Some(ts) = &req.test_set {
        let abs = std::path::absolute(ts)
            .map_err(|e| ScenarioError::new(ts, "--test-set", "a usable path", e))?;
        let mut t = toml::Table::new();
        t.insert(
            "file".into(),
            toml::Value::String(abs.to_string_lossy().into_owned()),
        );
        overrides.push(("testset".into(), toml::Value::Table(t)));
    }
    let mut paths = req.paths.clone();
    let name = match (&req.name, paths.as_slice()) {
        (Some(n), _) => n.clone(),
        (None, []) => "quickstart".into(),
        (None, [p]) if p.is_file() => p
            .file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned()),
        _ => "sweep".into(),
    };
    if paths.is_empty() {
        // Beside the run (not inside a shard's), so that every shard plans the same jobs.
        let root = req.out.join(&name).join("embedded");
        for (rel, bytes) in QUICKSTART {
            write_atomic(&root.join(rel), bytes).map_err(|e| RunError::Io(e.to_string()))?;
        }
        paths.extend(QUICKSTART_SCENARIOS.iter().map(|rel| root.join(rel)));
    }
    let name = match req.shard {
        Some(s) => s.run_name(&name),
        None => name,
    };
    let run_dir = req.out.join(&name);
    let mut jobs = plan(&paths, &overrides, &req.out, &name)?;
    let notes: std::collections::BTreeSet<String> = jobs
        .iter()
        .flat_map(|j| {
            j.scenario
                .notes
                .iter()
                .map(|n| format!("{}: {n}", j.scenario.name))
        })
        .collect();
    let count = req.shard.map_or(1, |s| s.count);
    let shards = cluster::assign(&jobs, count);
    let plan = PlanFile::new(cluster::plan_entries(&jobs, &shards, count, &run_dir));
    if let Some(s) = req.shard {
        let mut mine = shards.iter().map(|&k| k == s.index);
        jobs.retain(|_| mine.next().unwrap_or(false));
    }
    match req.phase {
        Phase::All => {}
        Phase::Train => jobs.retain(|j| matches!(j.kind, JobKind::Train { .. })),
        Phase::Eval => jobs.retain(|j| matches!(j.kind, JobKind::Eval)),
    }
    if jobs.is_empty() && req.shard.is_none() {
        return Err(RunError::Scenario(ScenarioError::new(
            paths.first().map_or(Path::new("."), |p| p.as_path()),
            "<paths>",
            "at least one scenario (a file with `schema = 1`) with jobs of this phase",
            "no jobs",
        )));
    }
    Ok(PlannedSweep {
        name,
        run_dir,
        jobs,
        plan,
        notes: notes.into_iter().collect(),
    })
}

/// The dry-run listing: one short line per job in plan order (scenario, cell, seed, kind;
/// `verbose`: each cell's resolved assignments and job folder too), the totals, and the wall
/// time on `threads` threads estimated from rates calibrated here (unless `calibrate` is
/// false, or the calibration fails, which the listing says).
pub fn dry_run_listing(jobs: &[Job], verbose: bool, threads: usize, calibrate: bool) -> String {
    let rates = calibrate.then(|| super::estimate::calibrate(jobs));
    let mut s = super::estimate::plan_listing(
        jobs,
        verbose,
        threads,
        rates.as_ref().and_then(|r| r.as_ref().ok()),
    );
    if let Some(Err(e)) = rates {
        s.push_str(&format!("  no estimate: the calibration failed: {e}\n"));
    }
    s
}

/// Seconds between a running job's status lines when not set by [`PROGRESS_ENV`]: plain lines
/// (CI, pipes) and a terminal's bar message.
pub const STATUS_EVERY_S: [f64; 2] = [5.0, 0.25];

/// Environment variable that sets the seconds between a running job's status lines.
pub const PROGRESS_ENV: &str = "HARNESS_PROGRESS_S";

fn status_every(plain: bool) -> std::time::Duration {
    let default = STATUS_EVERY_S[usize::from(!plain)];
    let s = std::env::var(PROGRESS_ENV)
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .unwrap_or(default);
    std::time::Duration::from_secs_f64(s)
}

/// A pruner's verdict on a training job's periodic evaluation: true ends the job
/// ([`super::Progress::prune`]).
pub type Pruner<'a> = &'a (dyn Fn(&super::Job, &str, &agents::train::EvalMetrics) -> bool + Sync);

/// The sweep's display: a bar that ticks on a terminal, plain lines under CI or into a pipe.
struct SweepDisplay<'a> {
    bar: indicatif::ProgressBar,
    plain: bool,
    every: std::time::Duration,
    pruner: Option<Pruner<'a>>,
}

impl super::Progress for SweepDisplay<'_> {
    fn job_done(&self, n: usize, total: usize, job: &str, what: &str) {
        if self.plain {
            eprintln!("[{n}/{total}] {job}: {what}");
        } else {
            self.bar.set_position(n as u64);
            self.bar.set_message(format!("{job}: {what}"));
        }
    }

    fn job_status(&self, job: &str, status: &str) {
        if self.plain {
            eprintln!("  {job}: {status}");
        } else {
            self.bar.set_message(format!("{job}: {status}"));
        }
    }

    fn status_every(&self) -> std::time::Duration {
        self.every
    }

    fn prune(&self, job: &super::Job, agent: &str, eval: &agents::train::EvalMetrics) -> bool {
        self.pruner.is_some_and(|p| p(job, agent, eval))
    }
}

/// Runs the planned jobs on `threads` threads with a progress bar on a terminal (one line per
/// finished job under CI or into a pipe, and every few seconds a line per training job:
/// step, reward, success, steps/s, ETA). A sweep with hardware jobs installs a Ctrl-C handler
/// that ends the hardware session with END (a second Ctrl-C exits at once, code 130).
pub fn run_planned(sweep: &PlannedSweep, threads: usize) -> Result<SweepSummary, RunError> {
    run_planned_pruned(sweep, threads, None)
}

/// [`run_planned`] with a pruner that may end training jobs at their periodic evaluations
/// (`harness tune`).
pub fn run_planned_pruned(
    sweep: &PlannedSweep,
    threads: usize,
    pruner: Option<Pruner>,
) -> Result<SweepSummary, RunError> {
    let jobs = &sweep.jobs;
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
        b.enable_steady_tick(std::time::Duration::from_millis(200));
        b
    };
    eprintln!(
        "sweep {}: {} jobs on {threads} threads -> {}",
        sweep.name,
        jobs.len(),
        sweep.run_dir.display()
    );
    let progress = SweepDisplay {
        bar: bar.clone(),
        plain,
        every: status_every(plain),
        pruner,
    };
    if jobs.iter().any(|j| j.scenario.backend.exclusive()) {
        use crate::backend::melfa::INTERRUPTED;
        use std::sync::atomic::Ordering;
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("interrupted: ending the hardware session (Ctrl-C again to exit at once)");
        });
    }
    // The plan goes first, so that a merge knows every job even if this process dies.
    let plan = match PlanFile::read(&sweep.run_dir) {
        Ok(old) => old.union(&sweep.plan),
        Err(_) => sweep.plan.clone(),
    };
    plan.write(&sweep.run_dir)
        .map_err(|e| RunError::Io(e.to_string()))?;
    let t0 = std::time::Instant::now();
    let summary = run(jobs, threads, &progress)?;
    bar.finish_and_clear();
    let pruned = if summary.pruned > 0 {
        format!(", {} pruned", summary.pruned)
    } else {
        String::new()
    };
    eprintln!(
        "sweep {}: {} run, {} skipped (already done){pruned}, {} failed in {:.1} s",
        sweep.name,
        summary.done,
        summary.skipped,
        summary.failed.len(),
        t0.elapsed().as_secs_f64()
    );
    for f in &summary.failed {
        eprintln!("  {f}");
    }
    Ok(summary)
}

/// How one file fared in [`validate_paths`].
#[derive(Debug)]
pub enum FileCheck {
    /// A scenario; every cell resolved, validated and found its test set.
    Scenario {
        /// File.
        file: PathBuf,
        /// Sweep cells.
        cells: usize,
        /// Seeds.
        seeds: usize,
        /// Agents.
        agents: usize,
        /// Test episodes (of the first cell).
        episodes: usize,
        /// Grid points of `env.episode.workspace` the arm reaches with the tool orientation,
        /// and the grid's size (the first cell).
        reach: (usize, usize),
    },
    /// A fragment used through `extends` (no `schema`); checked for unknown fields only.
    Fragment(PathBuf),
    /// Invalid.
    Invalid(ScenarioError),
}

impl std::fmt::Display for FileCheck {
    /// The line `harness validate` prints for the file.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FileCheck::Scenario {
                file,
                cells,
                seeds,
                agents,
                episodes,
                reach,
            } => write!(
                f,
                "ok   {} ({cells} cells × {seeds} seeds, {agents} agents, {episodes} test \
                 episodes; the arm reaches {:.0} % of env.episode.workspace, {} of {} grid points)",
                file.display(),
                100.0 * reach.0 as f64 / reach.1.max(1) as f64,
                reach.0,
                reach.1
            ),
            FileCheck::Fragment(p) => write!(
                f,
                "ok   {} (fragment: used through extends, not run)",
                p.display()
            ),
            FileCheck::Invalid(e) => write!(f, "error: {e}"),
        }
    }
}

/// Checks scenario files as a sweep would plan them: the file, the overrides, and every cell
/// of its grid and zip (an unknown field in a sweep axis is an error here too).
pub fn validate_paths(paths: &[PathBuf], set: &[String]) -> Result<Vec<FileCheck>, RunError> {
    let overrides = scenario::parse_overrides(set)?;
    let files = scenario_files(paths)?;
    let mut out = Vec::new();
    for f in files {
        let value = match scenario::load_value(&f) {
            Ok(v) => v,
            Err(e) => {
                out.push(FileCheck::Invalid(e));
                continue;
            }
        };
        if value.get("schema").is_none() {
            out.push(FileCheck::Fragment(f));
            continue;
        }
        out.push(match check_scenario(&f, &overrides) {
            Ok(c) => c,
            Err(e) => FileCheck::Invalid(e),
        });
    }
    Ok(out)
}

fn check_scenario(
    f: &Path,
    overrides: &[(String, toml::Value)],
) -> Result<FileCheck, ScenarioError> {
    let base = scenario::load(f, overrides)?;
    let all_cells = cells(&base);
    let mut episodes = None;
    for cell in &all_cells {
        let mut all = overrides.to_vec();
        all.extend(cell.assignments.iter().cloned());
        let sc = scenario::load(f, &all).map_err(|e| cell.context(e))?;
        let n = sc.episodes(f)?.len();
        episodes.get_or_insert(n);
    }
    let reach = crate::config::workspace_reach(&base.env)
        .map_err(|e| ScenarioError::new(f, "env.robot", "a robot the harness can load", e))?;
    Ok(FileCheck::Scenario {
        reach,
        file: f.to_path_buf(),
        cells: all_cells.len(),
        seeds: base.sweep.seeds.len(),
        agents: base.agents.len(),
        episodes: episodes.unwrap_or(0),
    })
}
