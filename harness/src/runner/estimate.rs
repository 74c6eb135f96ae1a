//! The dry run's plan: the jobs in a stable order, one short line each, and what running them
//! would cost — environment steps, episodes, and a wall time estimated from rates measured on
//! this machine by a calibration of about a second (an environment step with ground truth and
//! with the sensor head, a DDPG update, an `rrt_connect` plan where the plan has one).

use std::collections::BTreeMap;
use std::time::Instant;

use agents::GoalEnv;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Job, JobKind};
use crate::config::{DObsSource, EnvConfig, SimMode};
use crate::control::ControllerSpec;
use crate::env::ReachAvoidEnv;
use crate::results::thousands;

/// Rates measured on this machine, single thread (s per unit).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rates {
    /// A kinematic environment step with ground-truth `d_obs` (s).
    pub step_s: f64,
    /// The extra cost of the paper's ten-sensor head on a kinematic step (s; scaled by the
    /// number of sensors of a job's head).
    pub head_step_s: f64,
    /// A physics-mode step (s), measured only when a job simulates physics.
    pub physics_step_s: Option<f64>,
    /// One Table A1 DDPG update, batch 256 (s).
    pub update_s: f64,
    /// Seconds of one `rrt_connect` episode (its plans and replans, and its steps) per scenario
    /// that runs the planner, measured on the first three episodes of its first cell.
    pub planner_episode_s: BTreeMap<String, f64>,
    /// How long the calibration took (s).
    pub calibration_s: f64,
}

/// What one job would cost.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JobCost {
    /// Environment steps of training (train jobs; periodic evaluations included).
    pub train_steps: u64,
    /// Episodes evaluated: test episodes × controllers × variants (eval jobs).
    pub episodes: u64,
    /// Estimated single-thread seconds.
    pub seconds: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    crate::stats::median(&mut v).unwrap_or(0.0)
}

/// Seconds per step of `steps` random actions in `cfg` (obstacle present), the median of three.
fn step_seconds(cfg: &EnvConfig, steps: u32) -> Result<f64, String> {
    let mut cfg = cfg.clone();
    cfg.episode.p_obs = 1.0;
    let mut env = ReachAvoidEnv::new(cfg, 7).map_err(|e| e.to_string())?;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut rounds = Vec::new();
    for r in 0..3 {
        env.reset(Some(r)).map_err(|e| e.to_string())?;
        let t = Instant::now();
        for _ in 0..steps {
            use rand::Rng;
            let a = [0; 3].map(|_| rng.random_range(-1.0f32..1.0));
            let s = env.step(&a).map_err(|e| e.to_string())?;
            if s.terminated || s.truncated {
                env.reset(None).map_err(|e| e.to_string())?;
            }
        }
        rounds.push(t.elapsed().as_secs_f64() / f64::from(steps));
    }
    Ok(median(rounds))
}

fn update_seconds() -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut ddpg = agents::ddpg::Ddpg::new(agents::ddpg::DdpgConfig::default(), 11, 3, &mut rng);
    let n = 256;
    let batch = agents::ddpg::Batch {
        len: n,
        obs: (0..n * 11).map(|i| (i % 17) as f32 / 17.0).collect(),
        actions: (0..n * 3).map(|i| (i % 5) as f32 / 5.0 - 0.4).collect(),
        rewards: vec![-1.0; n],
        next_obs: (0..n * 11).map(|i| (i % 13) as f32 / 13.0).collect(),
        terminated: vec![0.0; n],
    };
    ddpg.update(&batch);
    let rounds = (0..3)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..8 {
                std::hint::black_box(ddpg.update(&batch));
            }
            t.elapsed().as_secs_f64() / 8.0
        })
        .collect();
    median(rounds)
}

fn runs_planner(job: &Job) -> bool {
    fn is_rrt(c: &ControllerSpec) -> bool {
        match c {
            ControllerSpec::RrtConnect => true,
            ControllerSpec::Shielded(inner) => is_rrt(inner),
            _ => false,
        }
    }
    job.kind == JobKind::Eval && job.scenario.eval.controllers.iter().any(is_rrt)
}

/// Mean seconds per episode of `rrt_connect` (planning, replanning and stepping) on the first
/// three episodes of `job`'s test set.
fn planner_episode_seconds(job: &Job) -> Result<f64, String> {
    let episodes = job
        .scenario
        .episodes(&job.file)
        .map_err(|e| e.to_string())?;
    let first = &episodes[..episodes.len().min(3)];
    let b = crate::bench::bench_rrt_on(&job.scenario, first).map_err(|e| e.to_string())?;
    Ok(b.s_per_episode)
}

/// Measures the rates the plan's jobs need (about a second; more with physics or the planner).
pub fn calibrate(jobs: &[Job]) -> Result<Rates, String> {
    let t = Instant::now();
    let paper = EnvConfig::paper();
    let step_s = step_seconds(&paper, 300)?;
    let mut head = paper.clone();
    head.observation.d_obs_source = DObsSource::SensorHead;
    let head_step_s = (step_seconds(&head, 300)? - step_s).max(0.0);
    let physics_step_s = match jobs
        .iter()
        .any(|j| j.scenario.env.control.mode == SimMode::Physics)
    {
        true => {
            let mut p = paper.clone();
            p.control.mode = SimMode::Physics;
            Some(step_seconds(&p, 60)?)
        }
        false => None,
    };
    let update_s = update_seconds();
    let mut planner_episode_s = BTreeMap::new();
    for j in jobs.iter().filter(|j| runs_planner(j)) {
        if !planner_episode_s.contains_key(&j.scenario.name) {
            planner_episode_s.insert(j.scenario.name.clone(), planner_episode_seconds(j)?);
        }
    }
    Ok(Rates {
        step_s,
        head_step_s,
        physics_step_s,
        update_s,
        planner_episode_s,
        calibration_s: t.elapsed().as_secs_f64(),
    })
}

/// Seconds of one environment step of `env` at `rates`.
fn env_step_s(env: &EnvConfig, rates: &Rates) -> f64 {
    let base = match (env.control.mode, rates.physics_step_s) {
        (SimMode::Physics, Some(p)) => p,
        _ => rates.step_s,
    };
    let head = &env.sensor_head;
    let sensors = head.count + head.rings.iter().map(|r| r.count).sum::<usize>();
    match env.observation.d_obs_source {
        DObsSource::SensorHead => base + rates.head_step_s * sensors as f64 / 10.0,
        DObsSource::GroundTruth => base,
    }
}

/// What `job` would cost at `rates`. An evaluated episode is counted at its full `max_steps`
/// (an upper bound: an episode may end earlier), an `rrt_connect` episode at its scenario's
/// measured cost.
pub fn job_cost(job: &Job, rates: &Rates) -> JobCost {
    let sc = &job.scenario;
    match &job.kind {
        JobKind::Train { agent } => {
            let Some(a) = sc.agents.iter().find(|a| &a.name == agent) else {
                return JobCost::default();
            };
            let t = &a.train;
            let max_steps = u64::from(a.env.episode.max_steps);
            let evals = match t.eval_every {
                0 => 0,
                k => t.total_steps / k * t.eval_episodes as u64 * max_steps,
            };
            let learning = t.total_steps.saturating_sub(t.learning_starts);
            let updates = learning / t.train_freq.max(1) * t.gradient_steps;
            let step = env_step_s(&a.env, rates);
            JobCost {
                train_steps: t.total_steps + evals,
                episodes: 0,
                seconds: (t.total_steps + evals) as f64 * step + updates as f64 * rates.update_s,
            }
        }
        JobKind::Eval => {
            let n = sc.episodes(&job.file).map_or(0, |e| e.len()) as u64;
            let variants = if sc.eval.without_obstacle { 2 } else { 1 };
            let controllers = sc.eval.controllers.len() as u64;
            let per_episode = f64::from(sc.env.episode.max_steps) * env_step_s(&sc.env, rates);
            let planner = rates.planner_episode_s.get(&sc.name).copied();
            let planned = if planner.is_some() { n * variants } else { 0 };
            let episodes = n * controllers * variants;
            JobCost {
                train_steps: 0,
                episodes,
                seconds: (episodes - planned) as f64 * per_episode
                    + planned as f64 * planner.unwrap_or(0.0),
            }
        }
    }
}

/// The wall time of jobs of single-thread `costs` (s) on `threads` threads: the larger of the
/// work per thread and the longest job folder (its train jobs, then its eval job).
fn wall_seconds(jobs: &[&Job], costs: &[JobCost], threads: usize) -> f64 {
    let total: f64 = costs.iter().map(|c| c.seconds).sum();
    let mut chains: BTreeMap<&std::path::Path, (f64, f64)> = BTreeMap::new();
    for (j, c) in jobs.iter().zip(costs) {
        let e = chains.entry(j.dir.as_path()).or_default();
        match j.kind {
            JobKind::Train { .. } => e.0 = e.0.max(c.seconds),
            JobKind::Eval => e.1 += c.seconds,
        }
    }
    let chain = chains.values().map(|(t, e)| t + e).fold(0.0, f64::max);
    (total / threads.max(1) as f64).max(chain)
}

fn duration(s: f64) -> String {
    match s {
        s if s < 60.0 => format!("{s:.0} s"),
        s if s < 3600.0 => format!("{:.0} min {:.0} s", (s / 60.0).floor(), s % 60.0),
        s => format!(
            "{:.0} h {:.0} min",
            (s / 3600.0).floor(),
            (s % 3600.0) / 60.0
        ),
    }
}

/// Jobs in plan order: scenario, cell (in its file's order), seed, train jobs (by agent)
/// before the eval job.
pub fn sorted(jobs: &[Job]) -> Vec<&Job> {
    let mut v: Vec<&Job> = jobs.iter().collect();
    v.sort_by(|a, b| {
        let kind = |j: &Job| match &j.kind {
            JobKind::Train { agent } => (0, agent.clone()),
            JobKind::Eval => (1, String::new()),
        };
        (&a.scenario.name, a.cell.index, a.seed, kind(a)).cmp(&(
            &b.scenario.name,
            b.cell.index,
            b.seed,
            kind(b),
        ))
    });
    v
}

/// The dry run's listing: one line per job in plan order (`verbose`: the cell's resolved
/// assignments under it), then the totals and, with `rates`, the estimated wall time on
/// `threads` threads.
pub fn plan_listing(jobs: &[Job], verbose: bool, threads: usize, rates: Option<&Rates>) -> String {
    let order = sorted(jobs);
    // Counts need no rates: without them every second is zero and goes unprinted.
    let zero = Rates::default();
    let costs: Vec<JobCost> = order
        .iter()
        .map(|j| job_cost(j, rates.unwrap_or(&zero)))
        .collect();
    let width = |f: &dyn Fn(&Job) -> usize| order.iter().map(|j| f(j)).max().unwrap_or(0);
    let (ws, wc) = (
        width(&|j| j.scenario.name.len()),
        width(&|j| j.cell.id.len()),
    );
    let mut s = String::new();
    for (j, c) in order.iter().zip(&costs) {
        let what = match &j.kind {
            JobKind::Train { agent } => {
                format!("train {agent}: {} env steps", thousands(c.train_steps))
            }
            JobKind::Eval => format!(
                "eval: {} controllers × {} episodes{}",
                j.scenario.eval.controllers.len(),
                thousands(j.scenario.episodes(&j.file).map_or(0, |e| e.len()) as u64),
                if j.scenario.eval.without_obstacle {
                    " × 2 variants"
                } else {
                    ""
                }
            ),
        };
        s.push_str(&format!(
            "{:ws$}  {:wc$}  seed-{:<3} {what}\n",
            j.scenario.name, j.cell.id, j.seed
        ));
        if verbose {
            for (p, v) in &j.cell.assignments {
                s.push_str(&format!("    {p} = {v}\n"));
            }
            s.push_str(&format!("    -> {}\n", j.dir.display()));
        }
    }
    let trains: Vec<&JobCost> = order
        .iter()
        .zip(&costs)
        .filter(|(j, _)| j.kind != JobKind::Eval)
        .map(|(_, c)| c)
        .collect();
    let evals = order.len() - trains.len();
    s.push_str(&format!(
        "\n{} jobs (dry run: nothing was run)\n  train: {} jobs, {} env steps\n",
        order.len(),
        trains.len(),
        thousands(trains.iter().map(|c| c.train_steps).sum::<u64>())
    ));
    s.push_str(&format!(
        "  eval:  {evals} jobs, {} episodes\n",
        thousands(costs.iter().map(|c| c.episodes).sum::<u64>())
    ));
    if let Some(r) = rates {
        s.push_str(&time_estimate(
            r,
            wall_seconds(&order, &costs, threads),
            threads,
        ));
    }
    s
}

/// The dry run's estimate of the wall time `wall` (s) on `threads` threads, with the rates
/// measured here it rests on.
fn time_estimate(r: &Rates, wall: f64, threads: usize) -> String {
    format!(
        "  estimated wall time on {threads} thread{}: {} (an upper bound: every episode \
         runs its max_steps)\n  rates measured here in {:.1} s: step {:.1} µs, head +{:.1} µs, \
         DDPG update {:.2} ms{}{}\n",
        if threads == 1 { "" } else { "s" },
        duration(wall),
        r.calibration_s,
        r.step_s * 1e6,
        r.head_step_s * 1e6,
        r.update_s * 1e3,
        r.physics_step_s
            .map(|p| format!(",\n    physics step {:.0} µs", p * 1e6))
            .unwrap_or_default(),
        match r.planner_episode_s.len() {
            0 => String::new(),
            n => format!(
                ",\n    an rrt_connect episode {:.0}–{:.0} ms (in {n} scenarios)",
                r.planner_episode_s
                    .values()
                    .fold(f64::INFINITY, |a, &b| a.min(b))
                    * 1e3,
                r.planner_episode_s
                    .values()
                    .fold(0.0, |a: f64, &b| a.max(b))
                    * 1e3,
            ),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thousands_groups_digits_by_three() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1000), "1,000");
        assert_eq!(thousands(2_496_000), "2,496,000");
    }

    #[test]
    fn a_duration_reads_in_the_largest_sensible_unit() {
        assert_eq!(duration(42.4), "42 s");
        assert_eq!(duration(199.0), "3 min 19 s");
        assert_eq!(duration(12_960.0), "3 h 36 min");
    }
}
