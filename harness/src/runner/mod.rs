//! The sweep runner: expands scenario files × grid × zip × seeds into jobs, runs train jobs
//! before the eval jobs that need them (rayon across jobs, one thread inside each), and writes
//! every result atomically into `runs/<sweep>/<scenario>/<cell>/seed-<k>/`.
//!
//! Resume: every job leaves `job-<kind>.json` with its status and the hash of its resolved
//! configuration. A restarted sweep skips jobs marked done with the same hash, reruns unfinished
//! ones, and refuses to run when a finished job's configuration changed.

pub mod cluster;
pub mod estimate;
pub mod provenance;
pub mod sweep;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::backend::{self, Backend, BackendKind};
use crate::config::{home_and_tool, load_robot, EnvConfig};
use crate::control::{self, ControllerSpec, Policy};
use crate::env::{EpisodeSpec, ReachAvoidEnv};
use crate::eval::{evaluate_observed, EpisodeResult};
use crate::results::io::{read_json, write_atomic, write_json};
use crate::results::obstacles::{EpisodeObstacles, Footprint, ObstacleOutline, ObstaclesFile};
use crate::results::record::{Assignment, JobRecord, JobState, Provenance};
use crate::results::rows::{
    write_episodes, write_progress, write_steps, EpisodeRow, JobKey, ProgressRow,
};
use crate::results::SUCCESS_M;
use crate::scenario::{self, ReportSpec, Scenario, ScenarioError};
use agents::seed::derive_seed;
use std::sync::Arc;

/// One point of the sweep's grid × zip product.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// The cell's name: its directory, its records' `cell` and its label in reports. The
    /// `[[cells]]` name (`<name>-<k>` for the k-th grid/zip combination when the scenario has
    /// both), else `cell-<index>`.
    pub id: String,
    /// Position in the scenario's expansion (named cells in file order, each times the grid and
    /// zip combinations). The cell's random draws derive from `cell-<index>`
    /// ([`Cell::stream`]), so naming the cells of a sweep changes no number.
    pub index: usize,
    /// Human-readable label: the name, with the grid/zip assignments `path=value,…` after
    /// it where there are any (empty for the single default cell).
    pub label: String,
    /// One line saying what a named cell is (`[[cells]] about`); empty otherwise.
    pub about: String,
    /// The assignments applied to the scenario: the presets', the named cell's, then the
    /// grid's and zip's.
    pub assignments: Vec<(String, toml::Value)>,
    /// The field paths that are numeric sweep axes (grid and zip); a report plots metrics
    /// against these only, never against what merely differs between named cells.
    pub axes: Vec<String>,
}

impl Cell {
    /// `e` with the cell named after its field: an error that only this cell's settings cause.
    pub fn context(&self, mut e: ScenarioError) -> ScenarioError {
        e.field = if self.label == self.id || self.label.is_empty() {
            format!("{} (cell {})", e.field, self.id)
        } else {
            format!("{} (cell {}: {})", e.field, self.id, self.label)
        };
        e
    }

    /// The key the cell's random draws derive from (with scenario, seed and component).
    pub fn stream(&self) -> String {
        format!("cell-{}", self.index)
    }

    /// The assignments as they are recorded (TOML literals).
    pub fn recorded(&self) -> Vec<Assignment> {
        self.assignments
            .iter()
            .map(|(p, v)| Assignment {
                path: p.clone(),
                value: v.to_string(),
            })
            .collect()
    }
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

    /// The job's identity: the hash of its resolved configuration, seed and kind.
    pub fn id(&self) -> &str {
        &self.config_hash
    }

    /// What an eval job's scenario says of its report (`[report]`: pool, headline); nothing
    /// for training.
    fn report_spec(&self) -> ReportSpec {
        match self.kind {
            JobKind::Train { .. } => ReportSpec::default(),
            JobKind::Eval => {
                let mut r = self.scenario.report.clone();
                r.headline = r.headline.or_else(|| self.scenario.default_headline());
                r
            }
        }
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
    #[error(transparent)]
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

/// Expands a scenario's named cells and its grid and zip axes into cells: each named cell (or
/// one unnamed cell) times every grid × zip combination.
pub fn cells(sc: &Scenario) -> Vec<Cell> {
    let sweep = &sc.sweep;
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
    let axis_paths: Vec<String> = combos
        .first()
        .map(|c| c.iter().map(|(p, _)| p.clone()).collect())
        .unwrap_or_default();
    let label_of = |a: &[(String, toml::Value)]| {
        a.iter()
            .map(|(p, v)| format!("{p}={v}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut out = Vec::new();
    if sc.cells.is_empty() {
        for (i, a) in combos.into_iter().enumerate() {
            out.push(Cell {
                id: format!("cell-{i}"),
                index: i,
                label: label_of(&a),
                about: String::new(),
                assignments: a,
                axes: axis_paths.clone(),
            });
        }
        return out;
    }
    for spec in &sc.cells {
        let mut own = Vec::new();
        for p in &spec.presets {
            if let Some(t) = sc.presets.get(p) {
                own.extend(scenario::setting_paths(t));
            }
        }
        own.extend(scenario::setting_paths(&spec.settings));
        for (k, a) in combos.iter().enumerate() {
            let (id, label) = if a.is_empty() {
                (spec.name.clone(), spec.name.clone())
            } else {
                (
                    format!("{}-{k}", spec.name),
                    format!("{} {}", spec.name, label_of(a)),
                )
            };
            let mut assignments = own.clone();
            assignments.extend(a.iter().cloned());
            out.push(Cell {
                id,
                index: out.len(),
                label,
                about: spec.about.clone(),
                assignments,
                axes: axis_paths.clone(),
            });
        }
    }
    out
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

/// The text an eval job's id is the hash of: the resolved scenario with a test-set file
/// replaced by the episodes it holds. A file's path depends on where the checkout lies and how
/// the scenario was named on the command line (`scenarios/x.toml`, `./scenarios/x.toml`, an
/// absolute path); its content does not, and a changed file must not pass for the old one.
fn identity(sc: &scenario::Scenario, episodes: Vec<EpisodeSpec>) -> Result<String, RunError> {
    let mut sc = sc.clone();
    if sc.testset.file.take().is_some() {
        sc.testset.episodes = Some(episodes);
    }
    toml::to_string(&sc).map_err(|e| RunError::Io(e.to_string()))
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
        for cell in cells(&base) {
            let mut all = overrides.to_vec();
            all.extend(cell.assignments.iter().cloned());
            let sc = scenario::load(&file, &all).map_err(|e| cell.context(e))?;
            // The test set is checked (read or generated) before any work starts.
            let episodes = sc.episodes(&file)?;
            let frozen = identity(&sc, episodes)?;
            for &seed in &sc.sweep.seeds {
                let dir = out_root
                    .join(sweep_name)
                    .join(&sc.name)
                    .join(&cell.id)
                    .join(format!("seed-{seed}"));
                for a in sc.agents.iter().filter(|a| a.is_trained()) {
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
    // Sorted by identity: every process that expands the same scenarios lists the same jobs
    // in the same order (shards, resume, merge).
    jobs.sort_by(|a, b| a.config_hash.cmp(&b.config_hash));
    Ok(jobs)
}

/// What happened to a job in this invocation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Ran and finished; an eval job says its headline result in one line.
    Done(Option<String>),
    /// Already finished with the same configuration.
    Skipped,
    /// Ended early by the pruner of `harness tune` (a train job), or not run because its
    /// training was (an eval job).
    Pruned,
}

/// Whether the job is already done with the same configuration; an error when done with
/// another one.
fn already_done(job: &Job) -> Result<bool, RunError> {
    Ok(done_record(job)?.is_some())
}

/// The record of a job already done with the same configuration; an error when done with
/// another one.
fn done_record(job: &Job) -> Result<Option<JobRecord>, RunError> {
    let path = job.status_path();
    if !path.exists() {
        return Ok(None);
    }
    let Ok(st) = read_json::<JobRecord>(&path) else {
        return Ok(None); // unreadable record: redo the job
    };
    if st.status != JobState::Done {
        return Ok(None);
    }
    if st.config_hash != job.config_hash {
        return Err(RunError::Changed {
            dir: job.dir.clone(),
            old: st.config_hash,
            new: job.config_hash.clone(),
        });
    }
    Ok(Some(st))
}

fn checkpoint_path(dir: &Path, agent: &str) -> PathBuf {
    dir.join(format!("agent-{agent}.safetensors"))
}

/// Where a sweep tells what it is doing.
pub trait Progress: Sync {
    /// After each job: (jobs finished, jobs in all, the job's name, its outcome).
    fn job_done(&self, finished: usize, total: usize, job: &str, what: &str);
    /// While a job runs, at most once per [`Progress::status_every`]: where it stands.
    fn job_status(&self, job: &str, status: &str);
    /// How often a running job reports.
    fn status_every(&self) -> std::time::Duration;
    /// After each periodic evaluation of a training job (`train.eval_every`): whether to end
    /// the job now. `harness tune`'s pruner answers; a sweep never prunes.
    fn prune(&self, _job: &Job, _agent: &str, _eval: &agents::train::EvalMetrics) -> bool {
        false
    }
}

/// The status line of a training job: step, share, the last interval's mean episode reward and
/// success, environment steps per second and the time left at that rate.
fn train_status(p: &agents::train::TrainProgress, wall_s: f64) -> String {
    let rate = p.step as f64 / wall_s.max(1e-9);
    let left = p.total_steps.saturating_sub(p.step) as f64 / rate.max(1e-9);
    let mut s = format!(
        "step {}/{} ({:.0} %)",
        p.step,
        p.total_steps,
        100.0 * p.step as f64 / p.total_steps.max(1) as f64
    );
    match p.last_interval {
        Some(iv) if iv.episodes > 0 => s.push_str(&format!(
            ", reward {:.2}, reached {:.0} %",
            iv.episode_reward,
            100.0 * reached_share(p.last_finals)
        )),
        _ => s.push_str(", reward –, reached –"),
    }
    s.push_str(&format!(", {rate:.0} steps/s, ETA {left:.0} s"));
    s
}

/// Share of final distances (m) under the success threshold (reached; training does not
/// count contacts here); NaN for none.
pub(crate) fn reached_share(finals: &[f64]) -> f64 {
    if finals.is_empty() {
        return f64::NAN;
    }
    finals.iter().filter(|d| **d < SUCCESS_M).count() as f64 / finals.len() as f64
}

/// How a training job ended.
enum Trained {
    /// The full budget; the checkpoint is written.
    Done,
    /// Stopped by the pruner at this step; no checkpoint.
    Pruned,
}

/// Where [`AgentSpec::keep_checkpoints`](scenario::AgentSpec::keep_checkpoints) puts the
/// networks of `agent` after `step` training steps.
pub fn intermediate_checkpoint_path(dir: &Path, agent: &str, step: u64) -> PathBuf {
    dir.join("checkpoints")
        .join(format!("agent-{agent}-step-{step}.safetensors"))
}

/// Writes `ddpg`'s actor and critic to `path` with the manifest of `job`'s agent `spec`.
fn save_checkpoint(
    path: &Path,
    job: &Job,
    spec: &scenario::AgentSpec,
    train_seed: u64,
    ddpg: &agents::ddpg::Ddpg,
    steps: u64,
    metrics: serde_json::Value,
) -> Result<(), String> {
    let manifest = agents::checkpoint::Manifest {
        format_version: agents::checkpoint::FORMAT_VERSION,
        networks: vec![
            ("actor".into(), ddpg.actor.spec().clone()),
            ("critic".into(), ddpg.critic.spec().clone()),
        ],
        config: serde_json::json!({
            "scenario": job.scenario.name,
            "cell": job.cell.label,
            "agent": spec.name,
            "env": spec.env,
            "train": spec.train,
            "train_episodes": spec.train_episodes,
            "git_commit": provenance::provenance().git_commit,
        }),
        seed: train_seed,
        steps,
        metrics,
    };
    agents::checkpoint::save(
        path,
        &[("actor", &ddpg.actor), ("critic", &ddpg.critic)],
        &manifest,
    )
    .map_err(|e| e.to_string())
}

fn run_train(job: &Job, agent: &str, progress: &dyn Progress) -> Result<Trained, String> {
    let spec = job
        .scenario
        .agents
        .iter()
        .find(|a| a.name == agent)
        .ok_or_else(|| format!("agent {agent} not in scenario"))?;
    let s = job.seed.to_string();
    let plain = ReachAvoidEnv::new(
        spec.env.clone(),
        derive_seed(&[&job.scenario.name, &job.cell.stream(), &s, agent, "env"]),
    )
    .map_err(|e| e.to_string())?;
    let mut env: Box<dyn agents::GoalEnv> = if spec.train_episodes.is_plain() {
        Box::new(plain)
    } else {
        Box::new(
            crate::scenario::benchmark::FilteredEnv::new(plain, &spec.train_episodes)
                .map_err(|e| e.to_string())?,
        )
    };
    let mut eval_env = ReachAvoidEnv::new(
        spec.env.clone(),
        derive_seed(&[
            &job.scenario.name,
            &job.cell.stream(),
            &s,
            agent,
            "eval-env",
        ]),
    )
    .map_err(|e| e.to_string())?;
    let train_seed = derive_seed(&[&job.scenario.name, &job.cell.stream(), &s, agent, "train"]);
    // progress-<agent>.csv grows while the job runs, one row per logging interval; the status
    // line goes to the sweep's display at most once per status_every.
    let t0 = std::time::Instant::now();
    let every = progress.status_every();
    let mut last_status = t0;
    let mut last_row = (0u64, 0.0f64);
    let mut rows: Vec<ProgressRow> = Vec::new();
    let mut write_error = None;
    let mut checkpoint_error = None;
    let name = job.name();
    let mut observe = |p: &agents::train::TrainProgress| {
        let wall_s = t0.elapsed().as_secs_f64();
        let flow = match p.eval {
            Some(e) if progress.prune(job, agent, e) => agents::train::Flow::Stop,
            _ => agents::train::Flow::Continue,
        };
        if let (true, Some(e), None) = (spec.keep_checkpoints, p.eval, &checkpoint_error) {
            checkpoint_error = save_checkpoint(
                &intermediate_checkpoint_path(&job.dir, agent, p.step),
                job,
                spec,
                train_seed,
                p.learner,
                p.step,
                serde_json::json!({ "eval": e }),
            )
            .err();
        }
        if let (true, Some(iv)) = (p.interval_closed, p.last_interval) {
            let steps_per_s = (iv.step - last_row.0) as f64 / (wall_s - last_row.1).max(1e-9);
            last_row = (iv.step, wall_s);
            rows.push(ProgressRow {
                step: iv.step,
                episodes: iv.episodes as u64,
                episode_reward: iv.episode_reward,
                final_distance_m: iv.final_distance,
                reached_rate: reached_share(p.last_finals),
                critic_loss: iv.critic_loss,
                actor_loss: iv.actor_loss,
                q_mean: iv.q_mean,
                updates: iv.updates,
                wall_s,
                steps_per_s,
            });
            if write_error.is_none() {
                write_error = write_progress(&job.dir, agent, &rows).err();
            }
        }
        if last_status.elapsed() >= every {
            last_status = std::time::Instant::now();
            progress.job_status(&name, &train_status(p, wall_s));
        }
        flow
    };
    let warm = match spec.warm_start_file(&job.file) {
        Some(path) => Some(load_warm_start(&path)?),
        None => None,
    };
    let r = agents::train::train_from(
        env.as_mut(),
        &mut eval_env,
        &spec.train,
        train_seed,
        warm,
        &mut observe,
    )
    .map_err(|e| e.to_string())?;
    if let Some(e) = write_error {
        return Err(e.to_string());
    }
    if let Some(e) = checkpoint_error {
        return Err(e);
    }
    let mut metrics = serde_json::json!({ "intervals": r.intervals, "evals": r.evals });
    if r.stopped {
        metrics["pruned_at_step"] = r.steps.into();
        write_json(&job.dir.join(format!("train-{agent}.json")), &metrics)
            .map_err(|e| e.to_string())?;
        return Ok(Trained::Pruned);
    }
    save_checkpoint(
        &checkpoint_path(&job.dir, agent),
        job,
        spec,
        train_seed,
        &r.ddpg,
        r.steps,
        metrics.clone(),
    )?;
    write_json(&job.dir.join(format!("train-{agent}.json")), &metrics)
        .map_err(|e| e.to_string())?;
    Ok(Trained::Done)
}

/// The actor and critic of the checkpoint at `path`, for a warm start.
fn load_warm_start(path: &Path) -> Result<agents::train::WarmStart, String> {
    let (actor, critic) = actor_and_critic(path).map_err(|e| format!("warm_start {e}"))?;
    Ok(agents::train::WarmStart { actor, critic })
}

/// The controller `spec` (an entry of `eval.controllers`) for scenario `sc` loaded from
/// `file`; agents without a `checkpoint` are read from the train job directory `dir`. Their
/// actors must take the observation `sc.env.observation` gives; the controller reads the
/// observation [`ControllerSpec::observation_for`] gives, which its environment must write.
pub fn build_controller(
    sc: &scenario::Scenario,
    file: &Path,
    dir: &Path,
    spec: &ControllerSpec,
    feed: &control::rrt_connect::EpisodeFeed,
    seed: u64,
) -> Result<Box<dyn Policy>, String> {
    let layout = spec.observation_for(&sc.env.observation).layout();
    // Agents read the scenario's observation (without the clearance gradient a shield adds).
    let agent_layout = sc.env.observation.layout();
    let cwd = match file.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let agent = |name: &str| -> Result<Box<dyn Policy>, String> {
        let spec = sc.agents.iter().find(|a| a.name == name);
        if let Some(argv) = spec.and_then(|a| a.process.as_ref()) {
            let p = control::process::ProcessPolicy::start(
                argv,
                cwd,
                &agent_layout,
                3,
                sc.env.control.max_step_m,
                sc.process_policy,
            )?;
            return Ok(Box::new(p));
        }
        let path = spec
            .and_then(|a| a.checkpoint_file(file))
            .unwrap_or_else(|| checkpoint_path(dir, name));
        let members = spec.map(|a| a.ensemble_files(file)).unwrap_or_default();
        if members.is_empty() {
            return actor_policy(&path, &agent_layout);
        }
        let vote = spec.map(|a| a.ensemble_vote).unwrap_or_default();
        if vote != scenario::EnsembleVote::Mean {
            let nets = std::iter::once(path.as_path())
                .chain(members.iter().map(PathBuf::as_path))
                .map(actor_and_critic)
                .collect::<Result<Vec<_>, _>>()?;
            let inputs = nets[0].0.input_dim();
            let pessimistic = vote == scenario::EnsembleVote::CriticsMin;
            let margin = spec.map(|a| a.ensemble_vote_margin).unwrap_or_default();
            let ensemble = agents::policy::CriticVotePolicy::new(nets, pessimistic, margin)
                .map_err(|e| format!("agent {name}: {e}"))?;
            return fit_to_layout(ensemble, inputs, &agent_layout, &path);
        }
        let policies = std::iter::once(path)
            .chain(members)
            .map(|p| actor_policy(&p, &agent_layout))
            .collect::<Result<Vec<_>, _>>()?;
        let ensemble = agents::policy::MeanPolicy::new(policies)
            .ok_or_else(|| format!("agent {name}: an ensemble without members"))?;
        Ok(Box::new(ensemble))
    };
    let ctx = control::BuildContext {
        layout: layout.clone(),
        max_step_m: sc.env.control.max_step_m,
        control_dt_s: sc.env.control.control_dt_s,
        decision: sc.decision,
        shield: sc.shield,
        potential_field: sc.potential_field,
        rrt: sc.rrt_connect,
        env: &sc.env,
        feed: feed.clone(),
        seed,
        agent: &agent,
        process: sc.process_policy,
        cwd,
    };
    control::build(spec, &ctx)
}

/// The actor and the critic of the checkpoint `path` (a warm start, a critic vote).
fn actor_and_critic(path: &Path) -> Result<(agents::nn::Mlp, agents::nn::Mlp), String> {
    let (_, nets) =
        agents::checkpoint::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let take = |name: &str| {
        nets.iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m.clone())
            .ok_or_else(|| format!("{}: no network named {name}", path.display()))
    };
    Ok((take("actor")?, take("critic")?))
}

/// The actor of the checkpoint `path` as a policy reading observations of `layout`.
fn actor_policy(
    path: &Path,
    layout: &crate::config::ObservationLayout,
) -> Result<Box<dyn Policy>, String> {
    let actor = control::process::load_actor(path)?;
    let inputs = actor.input_dim();
    fit_to_layout(
        agents::policy::ActorPolicy::new(actor),
        inputs,
        layout,
        path,
    )
}

/// `policy`, which takes `inputs` observation values, reading observations of `layout`; `path`
/// names its checkpoint in the error.
fn fit_to_layout(
    policy: impl Policy + 'static,
    inputs: usize,
    layout: &crate::config::ObservationLayout,
    path: &Path,
) -> Result<Box<dyn Policy>, String> {
    let obs_dim = layout.len;
    // An agent trained without the obstacle's extent or approach speed (Agent#2, which
    // does not look at obstacles) reads the observation without them.
    if inputs == obs_dim {
        return Ok(Box::new(policy));
    }
    match layout
        .droppable_extras()
        .into_iter()
        .find(|r| inputs + r.len() == obs_dim)
    {
        Some(r) => Ok(Box::new(control::learned::Without::new(policy, r))),
        None => Err(format!(
            "{}: the actor takes {inputs} inputs but env.observation gives {obs_dim}; \
             evaluate it with the env.observation it was trained with",
            path.display(),
        )),
    }
}

/// One line on the learned system with the obstacle (two-agent, else shielded, else an agent,
/// else the first controller): what a user waiting on a sweep wants to see first.
fn headline_note(rows: &[EpisodeRow]) -> Option<String> {
    let pick = |p: &str| {
        rows.iter()
            .find(|r| r.controller.starts_with(p) && r.variant != "without_obstacle")
    };
    let c = pick("two_agent:")
        .or_else(|| pick("shielded:two_agent:"))
        .or_else(|| pick("agent:"))
        .or_else(|| rows.first())?;
    let e: Vec<f64> = rows
        .iter()
        .filter(|r| r.controller == c.controller && r.variant == c.variant)
        .map(|r| r.e_m * 1e3)
        .collect();
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    let max = e.iter().copied().fold(0.0, f64::max);
    let hits = rows
        .iter()
        .filter(|r| r.controller == c.controller && r.variant == c.variant && r.collision)
        .count();
    Some(format!(
        "{}: e {mean:.2} ± {sd:.2} mm, max {max:.2} mm, {hits}/{} with contact",
        c.controller,
        e.len()
    ))
}

fn run_eval(job: &Job, progress: &dyn Progress) -> Result<Option<String>, String> {
    let sc = &job.scenario;
    let every = progress.status_every();
    let mut last_status = std::time::Instant::now();
    let name = job.name();
    let n_controllers = sc.eval.controllers.len();
    let episodes = sc.episodes(&job.file).map_err(|e| e.to_string())?;
    let variants: Vec<(&str, Vec<EpisodeSpec>)> = if sc.eval.without_obstacle {
        let free = episodes
            .iter()
            .map(|e| EpisodeSpec {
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
    let mut hardware: Option<Box<dyn Backend>> = None;
    for (k, controller) in sc.eval.controllers.iter().enumerate() {
        let feed = control::rrt_connect::EpisodeFeed::default();
        let seed = derive_seed(&[
            &sc.name,
            &job.cell.stream(),
            &job.seed.to_string(),
            "controller",
        ]);
        let mut ctrl = build_controller(sc, &job.file, &job.dir, controller, &feed, seed)?;
        let env_cfg = EnvConfig {
            observation: controller.observation_for(&sc.env.observation),
            ..sc.env.clone()
        };
        let controller = sc.controller_label(controller);
        for (variant, eps) in &variants {
            let mut st = Vec::new();
            let rec = sc.eval.record_steps.then_some(&mut st);
            let mut finished = |n: usize| {
                if last_status.elapsed() >= every {
                    last_status = std::time::Instant::now();
                    let status = format!(
                        "controller {}/{n_controllers} {controller}, {variant}: episode {n}/{}",
                        k + 1,
                        eps.len()
                    );
                    progress.job_status(&name, &status);
                }
            };
            let res = if sc.backend.kind == BackendKind::Sim {
                let mut env =
                    ReachAvoidEnv::new(env_cfg.clone(), job.seed).map_err(|e| e.to_string())?;
                evaluate_observed(
                    &mut env,
                    eps,
                    ctrl.as_mut(),
                    rec,
                    Some(&feed),
                    &mut finished,
                )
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
                let mut env =
                    ReachAvoidEnv::with_backend(env_cfg.clone(), model, backend, job.seed)
                        .map_err(|e| e.to_string())?;
                let r = evaluate_observed(
                    &mut env,
                    eps,
                    ctrl.as_mut(),
                    rec,
                    Some(&feed),
                    &mut finished,
                );
                hardware = Some(env.into_backend());
                r
            }
            .map_err(|e| e.to_string())?;
            for r in &res {
                rows.push(episode_row(job, &controller, variant, &eps[r.id], r));
            }
            for s in st {
                steps.push((controller.clone(), variant.to_string(), s));
            }
        }
    }
    if let Some(mut b) = hardware {
        b.stop().map_err(|e| e.to_string())?;
    }
    let err = |e: crate::results::ResultsError| e.to_string();
    write_episodes(&job.dir, &rows).map_err(err)?;
    let outlines = obstacles_file(
        &episodes,
        sc.env.control.control_dt_s,
        sc.env.episode.max_steps,
    );
    write_json(&job.dir.join("obstacles.json"), &outlines).map_err(err)?;
    if sc.eval.record_steps {
        let key = JobKey {
            scenario: &sc.name,
            cell: &job.cell.id,
            seed: job.seed,
        };
        write_steps(&job.dir, &key, &steps).map_err(err)?;
    }
    Ok(headline_note(&rows))
}

/// The result row of one evaluated episode.
fn episode_row(
    job: &Job,
    controller: &str,
    variant: &str,
    ep: &EpisodeSpec,
    r: &EpisodeResult,
) -> EpisodeRow {
    let o = ep.obstacles.first().map_or([0.0; 3], |o| o.position_m);
    EpisodeRow {
        scenario: job.scenario.name.clone(),
        cell: job.cell.id.clone(),
        cell_label: job.cell.label.clone(),
        controller: controller.into(),
        variant: variant.into(),
        seed: job.seed,
        episode: r.id,
        obstacle: r.obstacle,
        start_x: ep.start_m[0],
        start_y: ep.start_m[1],
        start_z: ep.start_m[2],
        goal_x: ep.goal_m[0],
        goal_y: ep.goal_m[1],
        goal_z: ep.goal_m[2],
        obstacle_x: o[0],
        obstacle_y: o[1],
        obstacle_z: o[2],
        final_x: r.final_tcp_m[0],
        final_y: r.final_tcp_m[1],
        final_z: r.final_tcp_m[2],
        e_m: r.final_error_m,
        ex_m: r.final_offset_m[0].abs(),
        ey_m: r.final_offset_m[1].abs(),
        ez_m: r.final_offset_m[2].abs(),
        reached: r.final_error_m < SUCCESS_M,
        success: r.final_error_m < SUCCESS_M && !r.contact,
        collision: r.contact,
        min_clearance_m: r.min_link_dist_m,
        min_d_obs_m: r.min_d_obs_m,
        path_length_m: r.path_length_m,
        steps: r.steps,
        diverged: r.diverged,
        agent1_steps: r.agent_steps[0],
        agent2_steps: r.agent_steps[1],
        mean_d_tr_m: r.mean_d_tr_m,
        steps_to_goal: r.steps_to_goal.map_or(-1, i64::from),
        first_appeared_step: r.appeared_steps.first().map_or(-1, |&t| i64::from(t)),
        never_appeared: r.never_appeared,
        wall_s: r.wall_s,
    }
}

/// The top-view outlines of every episode's obstacles where they enter and at the end
/// (control period `dt_s`, `max_steps` steps).
fn obstacles_file(episodes: &[EpisodeSpec], dt_s: f64, max_steps: u32) -> ObstaclesFile {
    let outline = |parts: Vec<crate::sim::obstacle::PartFootprint>| -> Vec<Footprint> {
        parts
            .into_iter()
            .map(|p| Footprint {
                xy_m: p.xy_m,
                z_m: p.z_m,
            })
            .collect()
    };
    ObstaclesFile {
        episodes: episodes
            .iter()
            .enumerate()
            .filter(|(_, e)| !e.obstacles.is_empty())
            .map(|(id, e)| EpisodeObstacles {
                episode: id,
                obstacles: e
                    .obstacles
                    .iter()
                    .map(|o| {
                        let moving = o.move_steps.unwrap_or(max_steps).min(max_steps);
                        ObstacleOutline {
                            kind: o.shape.kind_name().into(),
                            appear_step: o.appear_step,
                            appear_after: o.appear_after,
                            start: outline(o.footprint_xy(0.0, 48)),
                            end: outline(o.footprint_xy(f64::from(moving) * dt_s, 48)),
                        }
                    })
                    .collect(),
            })
            .collect(),
    }
}

fn run_job(
    job: &Job,
    provenance: &Provenance,
    progress: &dyn Progress,
) -> Result<Outcome, RunError> {
    let io = |e: crate::results::ResultsError| RunError::Io(e.to_string());
    if let Some(mut done) = done_record(job)? {
        // `[report]` is not part of the configuration: a finished job takes the pool and
        // headline the scenario names now, so a regrouped report needs no rerun.
        let report = job.report_spec();
        if (&done.pool, &done.headline) != (&report.pool, &report.headline) {
            (done.pool, done.headline) = (report.pool, report.headline);
            write_json(&job.status_path(), &done).map_err(io)?;
        }
        return Ok(Outcome::Skipped);
    }
    let frozen = toml::to_string(&job.scenario).map_err(|e| RunError::Io(e.to_string()))?;
    write_atomic(&job.dir.join("config.toml"), &frozen).map_err(io)?;
    let report = job.report_spec();
    let mut record = JobRecord {
        status: JobState::Running,
        config_hash: job.config_hash.clone(),
        job: job.name(),
        scenario: job.scenario.name.clone(),
        cell: job.cell.id.clone(),
        assignments: job.cell.recorded(),
        axes: Some(job.cell.axes.clone()),
        cell_about: job.cell.about.clone(),
        seed: job.seed,
        kind: match job.kind {
            JobKind::Train { .. } => "train".into(),
            JobKind::Eval => "eval".into(),
        },
        regress: match job.kind {
            JobKind::Train { .. } => Vec::new(),
            JobKind::Eval => job.scenario.regress.clone(),
        },
        pool: report.pool,
        headline: report.headline,
        systems: match job.kind {
            JobKind::Train { .. } => Default::default(),
            JobKind::Eval => job.scenario.systems.clone(),
        },
        provenance: provenance.clone(),
        wall_s: 0.0,
        error: None,
    };
    write_json(&job.status_path(), &record).map_err(io)?;
    let t0 = std::time::Instant::now();
    let r = match &job.kind {
        JobKind::Train { agent } => match run_train(job, agent, progress) {
            Ok(Trained::Done) => Ok(None),
            Ok(Trained::Pruned) => {
                record.wall_s = t0.elapsed().as_secs_f64();
                record.status = JobState::Pruned;
                write_json(&job.status_path(), &record).map_err(io)?;
                return Ok(Outcome::Pruned);
            }
            Err(e) => Err(e),
        },
        JobKind::Eval => run_eval(job, progress),
    };
    record.wall_s = t0.elapsed().as_secs_f64();
    match r {
        Ok(note) => {
            record.status = JobState::Done;
            write_json(&job.status_path(), &record).map_err(io)?;
            Ok(Outcome::Done(note))
        }
        Err(why) => {
            record.status = JobState::Failed;
            record.error = Some(why.clone());
            write_json(&job.status_path(), &record).map_err(io)?;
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
    /// Jobs pruned by `harness tune` (train jobs stopped early and the eval jobs they fed).
    pub pruned: usize,
}

/// Runs `f` on every item on `pool`'s threads, each thread taking the next item once it is
/// free, and returns the results in item order. Not `par_iter`: a rayon worker that waits on
/// another pool (polars writes its CSV and Parquet files on its own) steals work from its own
/// pool meanwhile, so a job stalled for another job's whole length and more jobs ran at once
/// than there are threads. Here each thread runs one loop and there is nothing to steal.
pub(crate) fn run_each<T: Sync, R: Send>(
    pool: &rayon::ThreadPool,
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<R>>> =
        items.iter().map(|_| Default::default()).collect();
    pool.broadcast(|_| loop {
        let i = next.fetch_add(1, Ordering::SeqCst);
        let Some(item) = items.get(i) else { break };
        let r = f(item);
        if let Ok(mut slot) = slots[i].lock() {
            *slot = Some(r);
        }
    });
    // An item that panics re-panics out of `broadcast`, so here every slot is set.
    slots
        .into_iter()
        .filter_map(|s| s.into_inner().ok().flatten())
        .collect()
}

/// Runs the jobs in three phases, each in parallel on `threads`: eval jobs that need no
/// training of this sweep (committed agents, classical controllers: results within seconds),
/// then train jobs, then the eval jobs of what was trained.
/// `progress` hears of each finished job and, while one trains, of where it stands.
pub fn run(
    jobs: &[Job],
    threads: usize,
    progress: &dyn Progress,
) -> Result<SweepSummary, RunError> {
    // Refuse a changed configuration before doing any work.
    for j in jobs {
        already_done(j)?;
    }
    let provenance = provenance::provenance();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| RunError::Io(e.to_string()))?;
    let total = jobs.len();
    let finished = AtomicUsize::new(0);
    let mut summary = SweepSummary::default();
    let trained: std::collections::HashSet<&Path> = jobs
        .iter()
        .filter(|j| matches!(j.kind, JobKind::Train { .. }))
        .map(|j| j.dir.as_path())
        .collect();
    let phase_of = |j: &Job| match j.kind {
        JobKind::Eval if !trained.contains(j.dir.as_path()) => 0,
        JobKind::Train { .. } => 1,
        JobKind::Eval => 2,
    };
    // Run directories of train jobs the pruner stopped: their eval jobs do not run.
    let pruned_dirs = std::sync::Mutex::new(std::collections::HashSet::<PathBuf>::new());
    let was_pruned = |j: &Job| pruned_dirs.lock().is_ok_and(|s| s.contains(&j.dir));
    for phase in 0..3 {
        let phase_jobs: Vec<&Job> = jobs.iter().filter(|j| phase_of(j) == phase).collect();
        let one = |j: &Job| {
            let r = if matches!(j.kind, JobKind::Eval) && was_pruned(j) {
                Ok(Outcome::Pruned)
            } else {
                run_job(j, &provenance, progress)
            };
            if let (Ok(Outcome::Pruned), Ok(mut s)) = (&r, pruned_dirs.lock()) {
                s.insert(j.dir.clone());
            }
            let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
            let what = match &r {
                Ok(Outcome::Done(None)) => "done".to_string(),
                Ok(Outcome::Done(Some(note))) => format!("done: {note}"),
                Ok(Outcome::Skipped) => "skipped (already done)".to_string(),
                Ok(Outcome::Pruned) => "pruned".to_string(),
                Err(e) => format!("FAILED: {e}"),
            };
            progress.job_done(n, total, &j.name(), &what);
            r
        };
        // Jobs on hardware backends run one after another (one robot), and none starts after
        // one of them failed: a fault on a real arm wants a person, not the next job.
        let (exclusive, parallel): (Vec<&Job>, Vec<&Job>) = phase_jobs
            .into_iter()
            .partition(|j| j.scenario.backend.exclusive() && matches!(j.kind, JobKind::Eval));
        let mut outcomes: Vec<Result<Outcome, RunError>> = run_each(&pool, &parallel, |j| one(j));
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
                Ok(Outcome::Done(_)) => summary.done += 1,
                Ok(Outcome::Skipped) => summary.skipped += 1,
                Ok(Outcome::Pruned) => summary.pruned += 1,
                Err(RunError::Changed { .. }) => return o.map(|_| summary),
                Err(e) => summary.failed.push(e.to_string()),
            }
        }
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_waiting_on_another_pool_does_not_let_its_thread_start_the_next_job() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build();
        let other = rayon::ThreadPoolBuilder::new().num_threads(1).build();
        let (Ok(pool), Ok(other)) = (pool, other) else {
            panic!("thread pools")
        };
        let events = std::sync::Mutex::new(Vec::new());
        let log = |e: (&'static str, u32)| events.lock().map(|mut v| v.push(e)).is_ok();
        let out = run_each(&pool, &[0u32, 1, 2], |&k| {
            log(("start", k));
            // What polars' CSV writer does from inside a job.
            other.install(|| std::thread::sleep(std::time::Duration::from_millis(20)));
            log(("end", k));
            k * 10
        });
        assert_eq!(out, [0, 10, 20], "results in item order");
        let events = events.into_inner().unwrap_or_default();
        let want: Vec<_> = (0..3).flat_map(|k| [("start", k), ("end", k)]).collect();
        assert_eq!(events, want, "one job at a time on one thread");
    }

    /// A sweep display that shows nothing.
    struct Quiet;
    impl Progress for Quiet {
        fn job_done(&self, _: usize, _: usize, _: &str, _: &str) {}
        fn job_status(&self, _: &str, _: &str) {}
        fn status_every(&self) -> std::time::Duration {
            std::time::Duration::from_secs(3600)
        }
    }

    /// A scenario with one tiny Agent#2 (`reach`), trained in well under a second.
    const TINY_REACH: &str = r#"schema = 1
name = "keep"
[testset]
generate = { n = 1, seed = 1 }
[[agents]]
name = "reach"
env = { reward = { kind = "dtr" }, episode = { p_obs = 0.0 } }
train = { learning_starts = 20, batch_size = 8, eval_every = 60, eval_episodes = 1, log_every = 60, ddpg = { actor_hidden = [8], critic_hidden = [8] } }
[eval]
controllers = ["agent:reach"]
"#;

    /// Trains the tiny agent of `file` for `steps` steps into `out/name`; its job folder.
    fn train_tiny(file: &Path, out: &Path, name: &str, steps: i64) -> PathBuf {
        let over = [(
            "agents.reach.train.total_steps".to_string(),
            toml::Value::Integer(steps),
        )];
        let jobs = plan(&[file.to_path_buf()], &over, out, name).expect("plan");
        run(&jobs, 1, &Quiet).expect("run");
        let train = jobs
            .iter()
            .find(|j| matches!(j.kind, JobKind::Train { .. }));
        train.expect("a train job").dir.clone()
    }

    #[test]
    fn a_checkpoint_kept_at_an_evaluation_holds_the_networks_a_run_stopped_there_ends_with() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let file = tmp.path().join("keep.toml");
        let keep = TINY_REACH.replace(
            "name = \"reach\"\n",
            "name = \"reach\"\nkeep_checkpoints = true\n",
        );
        std::fs::write(&file, keep).expect("write scenario");
        let nets = |p: &Path| agents::checkpoint::load(p).expect("checkpoint").1;
        let long = train_tiny(&file, tmp.path(), "long", 180);
        let short = train_tiny(&file, tmp.path(), "short", 120);
        let kept = nets(&intermediate_checkpoint_path(&long, "reach", 120));
        assert_eq!(
            kept,
            nets(&checkpoint_path(&short, "reach")),
            "step 120 of 180 = 120 of 120"
        );
        assert_ne!(
            kept,
            nets(&checkpoint_path(&long, "reach")),
            "learning went on after it"
        );
        assert!(intermediate_checkpoint_path(&long, "reach", 60).exists());
        assert!(
            !intermediate_checkpoint_path(&long, "reach", 180).exists(),
            "the last step's networks are the final checkpoint, not kept twice"
        );
    }

    /// `TINY_REACH` written to `dir` and two checkpoints of it trained for 60 and 120 steps
    /// (so that their actors differ): (scenario file, first, second).
    fn two_tiny_members(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
        let file = dir.join("tiny.toml");
        std::fs::write(&file, TINY_REACH).expect("write scenario");
        let a = checkpoint_path(&train_tiny(&file, dir, "a", 60), "reach");
        let b = checkpoint_path(&train_tiny(&file, dir, "b", 120), "reach");
        (file, a, b)
    }

    #[test]
    fn an_agent_with_an_ensemble_acts_with_the_mean_of_its_members_actors() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let (file, a, b) = two_tiny_members(tmp.path());
        let q = |p: &Path| format!("{:?}", p.display().to_string());
        let over = [
            (
                "agents.reach.checkpoint".to_string(),
                scenario::parse_value(&q(&a)),
            ),
            (
                "agents.reach.ensemble".to_string(),
                scenario::parse_value(&format!("[{}]", q(&b))),
            ),
        ];
        let sc = scenario::load(&file, &over).expect("scenario with an ensemble");
        let spec: ControllerSpec = "agent:reach".parse().expect("spec");
        let feed = Default::default();
        let mut both = build_controller(&sc, &file, tmp.path(), &spec, &feed, 0).expect("built");
        let obs: Vec<f32> = (0..sc.env.observation.layout().len)
            .map(|i| (i as f32 * 0.37).sin())
            .collect();
        let act = |p: &Path| {
            let mut pol =
                agents::policy::ActorPolicy::new(control::process::load_actor(p).expect("actor"));
            let mut out = [0.0f32; 3];
            pol.act(&obs, &mut out);
            out
        };
        let (xa, xb) = (act(&a), act(&b));
        let mut out = [0.0f32; 3];
        both.act(&obs, &mut out);
        let mean: Vec<f32> = xa.iter().zip(&xb).map(|(p, q)| 0.5 * (p + q)).collect();
        for (o, m) in out.iter().zip(&mean) {
            assert!((o - m).abs() < 1e-6, "{out:?} against the mean {mean:?}");
        }
        // Control: the members disagree, so the mean is neither of them.
        assert_ne!(xa, xb);
        assert_ne!(out, xa);
    }

    #[test]
    fn an_agent_with_a_critic_vote_acts_with_the_proposal_its_critics_value_most_at_worst() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let (file, a, b) = two_tiny_members(tmp.path());
        let q = |p: &Path| format!("{:?}", p.display().to_string());
        let over = [
            ("agents.reach.checkpoint", q(&a)),
            ("agents.reach.ensemble", format!("[{}]", q(&b))),
            ("agents.reach.ensemble_vote", "\"critics_min\"".to_string()),
        ]
        .map(|(k, v)| (k.to_string(), scenario::parse_value(&v)));
        let sc = scenario::load(&file, &over).expect("scenario with a critic vote");
        let spec: ControllerSpec = "agent:reach".parse().expect("spec");
        let feed = Default::default();
        let mut vote = build_controller(&sc, &file, tmp.path(), &spec, &feed, 0).expect("built");
        let obs: Vec<f32> = (0..sc.env.observation.layout().len)
            .map(|i| (i as f32 * 0.37).cos())
            .collect();
        let nets = [
            actor_and_critic(&a).expect("a"),
            actor_and_critic(&b).expect("b"),
        ];
        let mut tape = agents::nn::Tape::default();
        let mut propose = |actor: &agents::nn::Mlp| {
            actor.forward(&obs, 1, &mut tape);
            tape.output().to_vec()
        };
        let (xa, xb) = (propose(&nets[0].0), propose(&nets[1].0));
        let mean: Vec<f32> = xa.iter().zip(&xb).map(|(p, q)| 0.5 * (p + q)).collect();
        let worst = |x: &[f32], tape: &mut agents::nn::Tape| {
            let input = [obs.as_slice(), x].concat();
            nets.iter()
                .map(|(_, critic)| {
                    critic.forward(&input, 1, tape);
                    tape.output()[0]
                })
                .fold(f32::INFINITY, f32::min)
        };
        let candidates = [xa.clone(), xb.clone(), mean.clone()];
        let scores: Vec<f32> = candidates.iter().map(|x| worst(x, &mut tape)).collect();
        let best = (0..3).fold(0, |b, i| if scores[i] > scores[b] { i } else { b });
        let mut out = [0.0f32; 3];
        vote.act(&obs, &mut out);
        assert_eq!(out.to_vec(), candidates[best], "scores {scores:?}");
        // Control: the proposals differ, so picking the wrong one would show.
        assert_ne!(xa, xb);
        assert_ne!(mean, xa);
    }
}
