//! A train job: one agent of a scenario trained with DDPG + HER (the learning crate's
//! `train_from`), its progress reported, its checkpoints written into the job's folder.

use std::path::Path;

use super::{provenance, Job, Progress};
use crate::control::agent::actor_and_critic;
use crate::env::ReachAvoidEnv;
use crate::results::io::write_json;
use crate::results::layout::{checkpoint_path, intermediate_checkpoint_path};
use crate::results::rows::{write_progress, ProgressRow};
use crate::results::SUCCESS_M;
use crate::scenario;
use agents::seed::derive_seed;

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
pub(super) enum Trained {
    /// The full budget; the checkpoint is written.
    Done,
    /// Stopped by the pruner at this step; no checkpoint.
    Pruned,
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

/// Trains `agent` of `job`'s scenario and writes its checkpoint and its progress rows.
pub(super) fn run_train(
    job: &Job,
    agent: &str,
    progress: &dyn Progress,
) -> Result<Trained, String> {
    let spec = job
        .scenario
        .agents
        .iter()
        .find(|a| a.name == agent)
        .ok_or_else(|| format!("agent {agent} not in scenario"))?;
    let seed = |component: &str| {
        let s = job.seed.to_string();
        derive_seed(&[&job.scenario.name, &job.cell.stream(), &s, agent, component])
    };
    let plain = ReachAvoidEnv::new(spec.env.clone(), seed("env")).map_err(|e| e.to_string())?;
    let mut env: Box<dyn agents::GoalEnv> = if spec.train_episodes.is_plain() {
        Box::new(plain)
    } else {
        Box::new(
            crate::scenario::benchmark::FilteredEnv::new(plain, &spec.train_episodes)
                .map_err(|e| e.to_string())?,
        )
    };
    let mut eval_env =
        ReachAvoidEnv::new(spec.env.clone(), seed("eval-env")).map_err(|e| e.to_string())?;
    let train_seed = seed("train");
    let warm = match spec.warm_start_file(&job.file) {
        Some(path) => Some(load_warm_start(&path)?),
        None => None,
    };
    let mut watch = Watch::new(job, spec, train_seed, progress);
    let r = agents::train::train_from(
        env.as_mut(),
        &mut eval_env,
        &spec.train,
        train_seed,
        warm,
        &mut |p| watch.observe(p),
    )
    .map_err(|e| e.to_string())?;
    if let Some(e) = watch.write_error {
        return Err(e.to_string());
    }
    if let Some(e) = watch.checkpoint_error {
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

/// What a train job does at each report of training: asks the pruner, keeps checkpoints,
/// appends to `progress-<agent>.csv` (one row per logging interval, rewritten while the job
/// runs) and tells the sweep's display where it stands (at most once per `status_every`).
struct Watch<'a> {
    job: &'a Job,
    spec: &'a scenario::AgentSpec,
    train_seed: u64,
    progress: &'a dyn Progress,
    t0: std::time::Instant,
    last_status: std::time::Instant,
    /// (step, wall time in s) of the last progress row.
    last_row: (u64, f64),
    rows: Vec<ProgressRow>,
    write_error: Option<crate::results::ResultsError>,
    checkpoint_error: Option<String>,
}

impl<'a> Watch<'a> {
    fn new(
        job: &'a Job,
        spec: &'a scenario::AgentSpec,
        train_seed: u64,
        progress: &'a dyn Progress,
    ) -> Self {
        let t0 = std::time::Instant::now();
        Watch {
            job,
            spec,
            train_seed,
            progress,
            t0,
            last_status: t0,
            last_row: (0, 0.0),
            rows: Vec::new(),
            write_error: None,
            checkpoint_error: None,
        }
    }

    fn observe(&mut self, p: &agents::train::TrainProgress) -> agents::train::Flow {
        let (job, agent) = (self.job, self.spec.name.as_str());
        let wall_s = self.t0.elapsed().as_secs_f64();
        let flow = match p.eval {
            Some(e) if self.progress.prune(job, agent, e) => agents::train::Flow::Stop,
            _ => agents::train::Flow::Continue,
        };
        if let (true, Some(e), None) = (self.spec.keep_checkpoints, p.eval, &self.checkpoint_error)
        {
            self.checkpoint_error = save_checkpoint(
                &intermediate_checkpoint_path(&job.dir, agent, p.step),
                job,
                self.spec,
                self.train_seed,
                p.learner,
                p.step,
                serde_json::json!({ "eval": e }),
            )
            .err();
        }
        if let (true, Some(iv)) = (p.interval_closed, p.last_interval) {
            let steps_per_s =
                (iv.step - self.last_row.0) as f64 / (wall_s - self.last_row.1).max(1e-9);
            self.last_row = (iv.step, wall_s);
            self.rows.push(ProgressRow {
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
            if self.write_error.is_none() {
                self.write_error = write_progress(&job.dir, agent, &self.rows).err();
            }
        }
        if self.last_status.elapsed() >= self.progress.status_every() {
            self.last_status = std::time::Instant::now();
            self.progress
                .job_status(&job.name(), &train_status(p, wall_s));
        }
        flow
    }
}

/// The actor and critic of the checkpoint at `path`, for a warm start.
fn load_warm_start(path: &Path) -> Result<agents::train::WarmStart, String> {
    let (actor, critic) = actor_and_critic(path).map_err(|e| format!("warm_start {e}"))?;
    Ok(agents::train::WarmStart { actor, critic })
}
