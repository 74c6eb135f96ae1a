//! The sweep runner: expands scenario files × grid × zip × seeds into jobs, runs train jobs
//! before the eval jobs that need them (rayon across jobs, one thread inside each), and writes
//! every result atomically into `runs/<sweep>/<scenario>/<cell>/seed-<k>/`.
//!
//! Resume: every job leaves `job-<kind>.json` with its status and the hash of its resolved
//! configuration. A restarted sweep skips jobs marked done with the same hash, reruns unfinished
//! ones, and refuses to run when a finished job's configuration changed.

pub mod results;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::backend::{self, Backend, BackendKind};
use crate::env::{home_and_tool, load_robot, ReachAvoidEnv};
use crate::eval::{
    evaluate_recording, Controller, LearnedPolicy, Shielded, StraightLine, TwoAgent,
    SHIELDED_PREFIX,
};
use crate::scenario::{self, Scenario, ScenarioError};
use agents::seed::derive_seed;
use results::{write_atomic, EpisodeRow};
use std::sync::Arc;

/// One point of the sweep's grid × zip product.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Directory name, `cell-<index>`.
    pub id: String,
    /// Human-readable assignments, `path=value,…` (empty for the single default cell).
    pub label: String,
    /// The assignments applied to the scenario.
    pub assignments: Vec<(String, toml::Value)>,
}

/// What a job does.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobKind {
    /// Train the named agent.
    Train {
        /// Agent name.
        agent: String,
    },
    /// Evaluate every controller on the test set.
    Eval,
}

/// One unit of work.
#[derive(Debug, Clone)]
pub struct Job {
    /// Scenario file.
    pub file: PathBuf,
    /// Resolved scenario of this cell.
    pub scenario: Scenario,
    /// Cell.
    pub cell: Cell,
    /// Seed.
    pub seed: u64,
    /// Kind.
    pub kind: JobKind,
    /// Output directory.
    pub dir: PathBuf,
    /// Hash of the resolved configuration, seed and kind.
    pub config_hash: String,
}

impl Job {
    /// Short name for logs.
    pub fn name(&self) -> String {
        let k = match &self.kind {
            JobKind::Train { agent } => format!("train {agent}"),
            JobKind::Eval => "eval".into(),
        };
        format!(
            "{}/{}/seed-{} {k}",
            self.scenario.name, self.cell.id, self.seed
        )
    }

    fn status_path(&self) -> PathBuf {
        match &self.kind {
            JobKind::Train { agent } => self.dir.join(format!("job-train-{agent}.json")),
            JobKind::Eval => self.dir.join("job-eval.json"),
        }
    }
}

/// Errors of planning or running a sweep.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A scenario is invalid.
    #[error("{0}")]
    Scenario(#[from] ScenarioError),
    /// Results on disk were produced by a different configuration.
    #[error("{dir}: finished results were produced by a different configuration (hash {old}, now {new}); use another --name or delete the directory")]
    Changed {
        /// Job directory.
        dir: PathBuf,
        /// Hash on disk.
        old: String,
        /// Hash now.
        new: String,
    },
    /// A job failed.
    #[error("job {job} failed: {why}")]
    Job {
        /// Job name.
        job: String,
        /// Cause.
        why: String,
    },
    /// File system.
    #[error("{0}")]
    Io(String),
}

/// Expands the sweep axes of a scenario value into cells.
pub fn cells(sweep: &scenario::SweepSpec) -> Vec<Cell> {
    let mut axes: Vec<Vec<Vec<(String, toml::Value)>>> = Vec::new();
    for (path, values) in &sweep.grid {
        axes.push(
            values
                .iter()
                .map(|v| vec![(path.clone(), v.clone())])
                .collect(),
        );
    }
    for paths in sweep.zip.values() {
        let n = paths.values().next().map_or(0, |v| v.len());
        axes.push(
            (0..n)
                .map(|i| {
                    paths
                        .iter()
                        .map(|(p, v)| (p.clone(), v[i].clone()))
                        .collect()
                })
                .collect(),
        );
    }
    let mut combos: Vec<Vec<(String, toml::Value)>> = vec![vec![]];
    for axis in axes {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                axis.iter().map(move |a| {
                    let mut c = c.clone();
                    c.extend(a.iter().cloned());
                    c
                })
            })
            .collect();
    }
    combos
        .into_iter()
        .enumerate()
        .map(|(i, a)| Cell {
            id: format!("cell-{i}"),
            label: a
                .iter()
                .map(|(p, v)| format!("{p}={v}"))
                .collect::<Vec<_>>()
                .join(","),
            assignments: a,
        })
        .collect()
}

/// Scenario files under `paths` (files as given, folders searched recursively for `*.toml`),
/// sorted.
pub fn scenario_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, RunError> {
    let mut out = Vec::new();
    fn walk(p: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
        if p.is_dir() {
            let mut entries: Vec<_> = std::fs::read_dir(p)?.collect::<Result<_, _>>()?;
            entries.sort_by_key(|e| e.path());
            for e in entries {
                walk(&e.path(), out)?;
            }
        } else if p.extension().is_some_and(|e| e == "toml") {
            out.push(p.to_path_buf());
        }
        Ok(())
    }
    for p in paths {
        if !p.exists() {
            return Err(RunError::Scenario(ScenarioError {
                file: p.clone(),
                line: None,
                field: "<path>".into(),
                expected: "an existing scenario file or folder".into(),
                found: "nothing there".into(),
            }));
        }
        walk(p, &mut out).map_err(|e| RunError::Io(format!("{}: {e}", p.display())))?;
    }
    Ok(out)
}

/// Whether a file is a scenario (has `schema`) rather than a fragment used through `extends`
/// or an environment file.
fn is_scenario(path: &Path) -> bool {
    scenario::load_value(path).is_ok_and(|v| v.get("schema").is_some())
}

fn hash_hex(parts: &[&str]) -> String {
    format!("{:016x}", derive_seed(parts))
}

/// Plans every job of the sweep.
pub fn plan(
    paths: &[PathBuf],
    overrides: &[(String, toml::Value)],
    out_root: &Path,
    sweep_name: &str,
) -> Result<Vec<Job>, RunError> {
    let mut jobs = Vec::new();
    for file in scenario_files(paths)? {
        if !is_scenario(&file) {
            // Validate fragments for unknown fields, but they are not run.
            scenario::load_value(&file)?;
            continue;
        }
        let base = scenario::load(&file, overrides)?;
        for cell in cells(&base.sweep) {
            let mut all = overrides.to_vec();
            all.extend(cell.assignments.iter().cloned());
            let sc = scenario::load(&file, &all)?;
            // The test set is checked (read or generated) before any work starts.
            sc.episodes(&file)?;
            let frozen = toml::to_string(&sc).map_err(|e| RunError::Io(e.to_string()))?;
            for &seed in &sc.sweep.seeds {
                let dir = out_root
                    .join(sweep_name)
                    .join(&sc.name)
                    .join(&cell.id)
                    .join(format!("seed-{seed}"));
                for a in sc.agents.iter().filter(|a| a.checkpoint.is_none()) {
                    // A train job depends on its agent only: changing the test set or the
                    // evaluation does not invalidate (or redo) training.
                    let agent = toml::to_string(a).map_err(|e| RunError::Io(e.to_string()))?;
                    jobs.push(Job {
                        file: file.clone(),
                        scenario: sc.clone(),
                        cell: cell.clone(),
                        seed,
                        kind: JobKind::Train {
                            agent: a.name.clone(),
                        },
                        dir: dir.clone(),
                        config_hash: hash_hex(&[
                            &sc.name,
                            &cell.id,
                            &agent,
                            &seed.to_string(),
                            "train",
                        ]),
                    });
                }
                jobs.push(Job {
                    file: file.clone(),
                    scenario: sc.clone(),
                    cell: cell.clone(),
                    seed,
                    kind: JobKind::Eval,
                    dir,
                    config_hash: hash_hex(&[&frozen, &seed.to_string(), "eval"]),
                });
            }
        }
    }
    Ok(jobs)
}

/// Status file of a job.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobStatus {
    /// `running`, `done` or `failed`.
    pub status: String,
    /// Hash of the resolved configuration.
    pub config_hash: String,
    /// Job description.
    pub job: String,
    /// Harness version.
    pub harness_version: String,
    /// Git commit of the working tree (or `unknown`).
    pub git_commit: String,
    /// Whether the working tree had uncommitted changes.
    pub git_dirty: bool,
    /// Wall time (s).
    pub wall_s: f64,
    /// Failure cause.
    #[serde(default)]
    pub error: Option<String>,
}

/// Git commit and dirty flag of the current directory's repository.
pub fn git_state() -> (String, bool) {
    let commit = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let dirty = std::process::Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .is_some_and(|o| !o.stdout.is_empty());
    (commit, dirty)
}

/// What happened to a job in this invocation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Ran and finished.
    Done,
    /// Already finished with the same configuration.
    Skipped,
}

/// Returns `Some(())` when the job is already done with the same configuration, an error when
/// done with another one.
fn already_done(job: &Job) -> Result<bool, RunError> {
    let Ok(text) = std::fs::read_to_string(job.status_path()) else {
        return Ok(false);
    };
    let Ok(st) = serde_json::from_str::<JobStatus>(&text) else {
        return Ok(false); // unreadable status: redo the job
    };
    if st.status != "done" {
        return Ok(false);
    }
    if st.config_hash != job.config_hash {
        return Err(RunError::Changed {
            dir: job.dir.clone(),
            old: st.config_hash,
            new: job.config_hash.clone(),
        });
    }
    Ok(true)
}

fn checkpoint_path(dir: &Path, agent: &str) -> PathBuf {
    dir.join(format!("agent-{agent}.safetensors"))
}

fn run_train(job: &Job, agent: &str) -> Result<(), String> {
    let spec = job
        .scenario
        .agents
        .iter()
        .find(|a| a.name == agent)
        .ok_or_else(|| format!("agent {agent} not in scenario"))?;
    let s = job.seed.to_string();
    let mut env = ReachAvoidEnv::new(
        spec.env.clone(),
        derive_seed(&[&job.scenario.name, &job.cell.id, &s, agent, "env"]),
    )
    .map_err(|e| e.to_string())?;
    let mut eval_env = ReachAvoidEnv::new(
        spec.env.clone(),
        derive_seed(&[&job.scenario.name, &job.cell.id, &s, agent, "eval-env"]),
    )
    .map_err(|e| e.to_string())?;
    let train_seed = derive_seed(&[&job.scenario.name, &job.cell.id, &s, agent, "train"]);
    let r = agents::train::train(&mut env, &mut eval_env, &spec.train, train_seed)
        .map_err(|e| e.to_string())?;
    let metrics = serde_json::json!({ "intervals": r.intervals, "evals": r.evals });
    let manifest = agents::checkpoint::Manifest {
        format_version: agents::checkpoint::FORMAT_VERSION,
        networks: vec![
            ("actor".into(), r.ddpg.actor.spec().clone()),
            ("critic".into(), r.ddpg.critic.spec().clone()),
        ],
        config: serde_json::json!({
            "scenario": job.scenario.name,
            "cell": job.cell.label,
            "agent": agent,
            "env": spec.env,
            "train": spec.train,
            "git_commit": git_state().0,
        }),
        seed: train_seed,
        steps: r.steps,
        metrics: metrics.clone(),
    };
    agents::checkpoint::save(
        &checkpoint_path(&job.dir, agent),
        &[("actor", &r.ddpg.actor), ("critic", &r.ddpg.critic)],
        &manifest,
    )
    .map_err(|e| e.to_string())?;
    write_atomic(
        &job.dir.join(format!("train-{agent}.json")),
        &serde_json::to_string_pretty(&metrics).map_err(|e| e.to_string())?,
    )
}

/// The controller named `spec` (an entry of `eval.controllers`) for scenario `sc` loaded from
/// `file`; agents without a `checkpoint` are read from the train job directory `dir`. The
/// actors must take `obs_dim` inputs.
pub fn build_controller(
    sc: &scenario::Scenario,
    file: &Path,
    dir: &Path,
    spec: &str,
    obs_dim: usize,
) -> Result<Box<dyn Controller>, String> {
    let actor = |name: &str| -> Result<agents::nn::Mlp, String> {
        let path = sc
            .agents
            .iter()
            .find(|a| a.name == name)
            .and_then(|a| a.checkpoint_file(file))
            .unwrap_or_else(|| checkpoint_path(dir, name));
        let (_, nets) = agents::checkpoint::load(&path).map_err(|e| e.to_string())?;
        let actor = nets
            .into_iter()
            .find(|(n, _)| n == "actor")
            .ok_or_else(|| format!("{}: checkpoint has no actor", path.display()))?
            .1;
        if actor.input_dim() != obs_dim {
            return Err(format!(
                "{}: the actor takes {} inputs but env.observation gives {obs_dim}; \
                 evaluate it with the env.observation it was trained with",
                path.display(),
                actor.input_dim()
            ));
        }
        Ok(actor)
    };
    let inner = spec.strip_prefix(SHIELDED_PREFIX).unwrap_or(spec);
    let mut ctrl: Box<dyn Controller> = if let Some(name) = inner.strip_prefix("agent:") {
        Box::new(LearnedPolicy::new(actor(name)?))
    } else if let Some((a, b)) = inner
        .strip_prefix("two_agent:")
        .and_then(|p| p.split_once(','))
    {
        Box::new(TwoAgent::new(sc.decision, actor(a)?, actor(b)?))
    } else {
        Box::new(StraightLine {
            max_step_m: sc.env.control.max_step_m as f32,
        })
    };
    if inner != spec {
        let vec_index = sc.env.observation.obstacle_vector_index().ok_or_else(|| {
            format!("{spec}: shielded controllers need env.observation.obstacle_vector = true")
        })?;
        ctrl = Box::new(Shielded::new(
            ctrl,
            sc.shield,
            vec_index,
            sc.env.control.max_step_m,
            sc.env.control.control_dt_s,
        ));
    }
    Ok(ctrl)
}

fn run_eval(job: &Job) -> Result<(), String> {
    let sc = &job.scenario;
    let episodes = sc.episodes(&job.file).map_err(|e| e.to_string())?;
    let variants: Vec<(&str, Vec<crate::env::EpisodeSpec>)> = if sc.eval.without_obstacle {
        let free = episodes
            .iter()
            .map(|e| crate::env::EpisodeSpec {
                obstacles: vec![],
                ..e.clone()
            })
            .collect();
        vec![
            ("with_obstacle", episodes.clone()),
            ("without_obstacle", free),
        ]
    } else {
        vec![("as_given", episodes.clone())]
    };
    let mut rows = Vec::new();
    let mut steps = Vec::new();
    let obs_dim = ReachAvoidEnv::new(sc.env.clone(), job.seed)
        .map_err(|e| e.to_string())?
        .obs_dim();
    let mut hardware: Option<Box<dyn Backend>> = None;
    for controller in &sc.eval.controllers {
        let mut ctrl = build_controller(sc, &job.file, &job.dir, controller, obs_dim)?;
        for (variant, eps) in &variants {
            let mut st = Vec::new();
            let rec = sc.eval.record_steps.then_some(&mut st);
            let res = if sc.backend.kind == BackendKind::Sim {
                let mut env =
                    ReachAvoidEnv::new(sc.env.clone(), job.seed).map_err(|e| e.to_string())?;
                evaluate_recording(&mut env, eps, ctrl.as_mut(), rec)
            } else {
                // One hardware session for the whole job (a real controller's program runs
                // once); reseeded per pass so each pass sees the noise a fresh one would.
                let model = Arc::new(load_robot(&sc.env.robot).map_err(|e| e.to_string())?);
                let backend = match hardware.take() {
                    Some(mut b) => {
                        b.reseed(job.seed).map_err(|e| e.to_string())?;
                        b
                    }
                    None => {
                        let model = Arc::new(load_robot(&sc.env.robot).map_err(|e| e.to_string())?);
                        let (home, _) =
                            home_and_tool(&sc.env, &model).map_err(|e| e.to_string())?;
                        backend::build(&sc.backend, &sc.env, model, &home, job.seed)
                            .map_err(|e| e.to_string())?
                    }
                };
                let mut env = ReachAvoidEnv::with_backend(sc.env.clone(), model, backend, job.seed)
                    .map_err(|e| e.to_string())?;
                let r = evaluate_recording(&mut env, eps, ctrl.as_mut(), rec);
                hardware = Some(env.into_backend());
                r
            }
            .map_err(|e| e.to_string())?;
            for r in &res {
                rows.push(EpisodeRow::new(job, controller, variant, &eps[r.id], r));
            }
            for s in st {
                steps.push((controller.clone(), variant.to_string(), s));
            }
        }
    }
    if let Some(mut b) = hardware {
        b.stop().map_err(|e| e.to_string())?;
    }
    results::write_episodes(&job.dir, &rows)?;
    results::write_obstacles(
        &job.dir,
        &episodes,
        sc.env.control.control_dt_s,
        sc.env.episode.max_steps,
    )?;
    if sc.eval.record_steps {
        results::write_steps(&job.dir, job, &steps)?;
    }
    Ok(())
}

fn run_job(job: &Job, git: &(String, bool)) -> Result<Outcome, RunError> {
    if already_done(job)? {
        return Ok(Outcome::Skipped);
    }
    std::fs::create_dir_all(&job.dir)
        .map_err(|e| RunError::Io(format!("{}: {e}", job.dir.display())))?;
    let frozen = toml::to_string(&job.scenario).map_err(|e| RunError::Io(e.to_string()))?;
    write_atomic(&job.dir.join("config.toml"), &frozen).map_err(RunError::Io)?;
    let mut status = JobStatus {
        status: "running".into(),
        config_hash: job.config_hash.clone(),
        job: job.name(),
        harness_version: env!("CARGO_PKG_VERSION").into(),
        git_commit: git.0.clone(),
        git_dirty: git.1,
        wall_s: 0.0,
        error: None,
    };
    let write_status = |s: &JobStatus| {
        write_atomic(
            &job.status_path(),
            &serde_json::to_string_pretty(s).unwrap_or_default(),
        )
        .map_err(RunError::Io)
    };
    write_status(&status)?;
    let t0 = std::time::Instant::now();
    let r = match &job.kind {
        JobKind::Train { agent } => run_train(job, agent),
        JobKind::Eval => run_eval(job),
    };
    status.wall_s = t0.elapsed().as_secs_f64();
    match r {
        Ok(()) => {
            status.status = "done".into();
            write_status(&status)?;
            Ok(Outcome::Done)
        }
        Err(why) => {
            status.status = "failed".into();
            status.error = Some(why.clone());
            write_status(&status)?;
            Err(RunError::Job {
                job: job.name(),
                why,
            })
        }
    }
}

/// Summary of a sweep.
#[derive(Debug, Clone, Default)]
pub struct SweepSummary {
    /// Jobs run now.
    pub done: usize,
    /// Jobs skipped as already finished.
    pub skipped: usize,
    /// Jobs that failed (their errors).
    pub failed: Vec<String>,
}

/// Runs the jobs: train jobs first, then eval jobs, each phase in parallel on `threads`.
/// `progress` is called after each job with (finished, total, job name, outcome text).
pub fn run(
    jobs: &[Job],
    threads: usize,
    progress: &(dyn Fn(usize, usize, &str, &str) + Sync),
) -> Result<SweepSummary, RunError> {
    // Refuse a changed configuration before doing any work.
    for j in jobs {
        already_done(j)?;
    }
    let git = git_state();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| RunError::Io(e.to_string()))?;
    let total = jobs.len();
    let finished = AtomicUsize::new(0);
    let mut summary = SweepSummary::default();
    for phase in [true, false] {
        let phase_jobs: Vec<&Job> = jobs
            .iter()
            .filter(|j| matches!(j.kind, JobKind::Train { .. }) == phase)
            .collect();
        let one = |j: &Job| {
            let r = run_job(j, &git);
            let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
            let what = match &r {
                Ok(Outcome::Done) => "done".to_string(),
                Ok(Outcome::Skipped) => "skipped (already done)".to_string(),
                Err(e) => format!("FAILED: {e}"),
            };
            progress(n, total, &j.name(), &what);
            r
        };
        // Jobs on hardware backends run one after another (one robot), and none starts after
        // one of them failed: a fault on a real arm wants a person, not the next job.
        let (exclusive, parallel): (Vec<&Job>, Vec<&Job>) = phase_jobs
            .into_iter()
            .partition(|j| j.scenario.backend.exclusive() && matches!(j.kind, JobKind::Eval));
        let mut outcomes: Vec<Result<Outcome, RunError>> =
            pool.install(|| parallel.par_iter().map(|j| one(j)).collect());
        let mut stopped = false;
        for j in exclusive {
            if stopped {
                outcomes.push(Err(RunError::Job {
                    job: j.name(),
                    why: "not started after an earlier hardware job failed".into(),
                }));
                continue;
            }
            let r = one(j);
            stopped = r.is_err();
            outcomes.push(r);
        }
        for o in outcomes {
            match o {
                Ok(Outcome::Done) => summary.done += 1,
                Ok(Outcome::Skipped) => summary.skipped += 1,
                Err(RunError::Changed { .. }) => return o.map(|_| summary),
                Err(e) => summary.failed.push(e.to_string()),
            }
        }
    }
    Ok(summary)
}
