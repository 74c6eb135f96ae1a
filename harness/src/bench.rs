//! Benchmarks printed as JSON by `harness bench …`. Medians over repeated runs, with a reference
//! measured in the same invocation where a ratio is reported.

use agents::GoalEnv;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

use crate::config::{BuildError, DObsSource, EnvConfig, SimMode};
use crate::env::ReachAvoidEnv;
use crate::scenario::ScenarioError;

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The environment could not be built.
    #[error(transparent)]
    Build(#[from] BuildError),
    /// The environment failed while running.
    #[error(transparent)]
    Env(#[from] agents::EnvError),
    /// The scenario named by `--scenario` is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// `--out` could not be written.
    #[error("{0}: {1}")]
    Write(std::path::PathBuf, String),
    /// A result could not be turned into JSON.
    #[error("benchmark result as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Simulation modes a benchmark covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModeArg {
    /// Kinematic mode only.
    Kinematic,
    /// Physics mode only.
    Physics,
    /// Both, kinematic first.
    All,
}

/// `harness bench …`: what to measure.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum BenchCmd {
    /// Environment steps per second, single thread, paper scenario, obstacle present, random
    /// actions; both `d_obs` sources, interleaved, with their step-time ratio.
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
        scenario: Option<std::path::PathBuf>,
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
        /// The PyTorch reference script (`bench/ddpg_update_torch.py` of the reference
        /// material); without it, or without PyTorch, the comparison is skipped with a message.
        #[arg(long)]
        torch_script: Option<std::path::PathBuf>,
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
    /// The `rrt_connect` planner with each collision check (`spheres`, `exact`) on the same
    /// episodes, the scenarios' test sets in kinematic mode: how often it finds a path, its
    /// planning time per plan (median, p95, max), poses checked and the executed paths'
    /// contacts and arrivals, and the median-time ratio.
    Rrt {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Scenarios whose environment, test set and `[rrt_connect]` settings are used
        /// (repeatable; default: the benchmark's suites that run the planner).
        #[arg(long)]
        scenario: Vec<std::path::PathBuf>,
        /// Also write the results as a JSON array of flat records, one per suite and check and
        /// one pooled per check (`suite`, `collision`, the [`RrtBench`] fields), atomically.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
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

/// Runs one benchmark and returns the JSON `harness bench` prints.
pub fn run(cmd: &BenchCmd) -> Result<serde_json::Value, BenchError> {
    Ok(match cmd {
        BenchCmd::Env {
            steps,
            repeats,
            mode,
            scenario,
            ..
        } => {
            let base = match scenario {
                Some(p) => crate::scenario::load(p, &[])?.env,
                None => EnvConfig::paper(),
            };
            let modes = match mode {
                ModeArg::Kinematic => vec![SimMode::Kinematic],
                ModeArg::Physics => vec![SimMode::Physics],
                ModeArg::All => vec![SimMode::Kinematic, SimMode::Physics],
            };
            let (mut results, mut ratios, mut arms) = (Vec::new(), Vec::new(), Vec::new());
            for m in modes {
                let (gt, sh, cmp) = bench_env_sources(&base, m, *steps, (*repeats).max(1), 7)?;
                results.push(gt);
                results.push(sh);
                ratios.push(cmp);
                if scenario.is_some() {
                    arms.push(bench_env_against_paper_arm(
                        &base,
                        m,
                        *steps,
                        (*repeats).max(1),
                        7,
                    )?);
                }
            }
            let mut out = serde_json::json!({
                "bench": "env",
                "threads": 1,
                "results": results,
                "sensor_head_vs_ground_truth": ratios,
            });
            if scenario.is_some() {
                out["scenario_arm_vs_paper_arm"] = serde_json::json!(arms);
            }
            out
        }
        BenchCmd::Learner {
            rounds,
            iters,
            torch_script,
            ..
        } => {
            let b = bench_learner(*rounds, *iters, torch_script.as_deref());
            serde_json::json!({ "bench": "learner", "threads": 1, "result": b })
        }
        BenchCmd::Train { steps, .. } => {
            let b = bench_train(*steps, 3)?;
            serde_json::json!({ "bench": "train", "threads": 1, "result": b })
        }
        BenchCmd::Rrt { scenario, out, .. } => {
            let scenarios = if scenario.is_empty() {
                RRT_SUITES.iter().map(std::path::PathBuf::from).collect()
            } else {
                scenario.clone()
            };
            let cmp = bench_rrt(&scenarios)?;
            if let Some(path) = out {
                let text = serde_json::to_string_pretty(&cmp.records())?;
                crate::results::io::write_atomic(path, text)
                    .map_err(|e| BenchError::Write(path.clone(), e.to_string()))?;
            }
            serde_json::to_value(cmp)?
        }
        BenchCmd::Ik { targets, .. } => {
            let b = bench_ik(*targets, 11)?;
            serde_json::json!({ "bench": "ik", "result": b })
        }
    })
}

/// Result of `harness bench env` for one simulation mode and `d_obs` source.
#[derive(Debug, Clone, Serialize)]
pub struct EnvBench {
    /// `kinematic` or `physics`.
    pub mode: String,
    /// `ground_truth` or `sensor_head`.
    pub d_obs_source: String,
    /// Sensors × rays per sample of the head (0 for ground truth).
    pub head_rays_per_sample: usize,
    /// Median environment steps per second over the repeats (single thread).
    pub env_steps_per_s: f64,
    /// Steps per second of every repeat.
    pub repeats_steps_per_s: Vec<f64>,
    /// Steps per repeat.
    pub steps: u64,
    /// Episodes per repeat.
    pub episodes: u64,
    /// Median microseconds per step.
    pub us_per_step: f64,
    /// Median microseconds per reset (episode sampling included).
    pub us_per_reset: f64,
    /// Physics substeps per control step (0 in kinematic mode).
    pub substeps: usize,
    /// Largest TCP tracking error at the end of a control step (m): distance between the TCP and
    /// the forward kinematics of the commanded joints.
    pub max_tracking_err_m: f64,
    /// Fraction of steps with an obstacle present.
    pub obstacle_present_fraction: f64,
}

fn median(v: &mut [f64]) -> f64 {
    crate::stats::median(v).unwrap_or(f64::NAN)
}

/// Runs random actions in the paper scenario with the obstacle always present.
pub fn bench_env(
    base: &EnvConfig,
    mode: SimMode,
    steps: u64,
    repeats: usize,
    seed: u64,
) -> Result<EnvBench, BenchError> {
    let mut cfg = base.clone();
    cfg.control.mode = mode;
    cfg.episode.p_obs = 1.0;
    let mut env = ReachAvoidEnv::new(cfg, seed)?;
    let substeps = env.arm().physics().map_or(0, |p| p.substeps());
    let mut rates = Vec::new();
    let mut step_us = Vec::new();
    let mut reset_us = Vec::new();
    let mut episodes = 0;
    let mut max_track: f64 = 0.0;
    let mut present = 0u64;
    let mut total = 0u64;
    for r in 0..repeats {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (r as u64 + 1));
        let mut reset_time = 0.0;
        let mut n_resets = 0u64;
        let t0 = Instant::now();
        let tr = Instant::now();
        env.reset(Some(seed + r as u64))?;
        reset_time += tr.elapsed().as_secs_f64();
        n_resets += 1;
        let mut done = 0;
        while done < steps {
            let a: [f32; 3] = [
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ];
            let s = env.step(&a)?;
            done += 1;
            let rec = env.record();
            present += u64::from(rec.meas.present > 0);
            total += 1;
            if mode == SimMode::Physics && r == 0 {
                let p = env.arm().model().fk(env.arm().q_cmd()).translation.vector;
                max_track = max_track.max((p - env.arm().tcp().translation.vector).norm());
            }
            if s.truncated || s.terminated {
                let tr = Instant::now();
                env.reset(None)?;
                reset_time += tr.elapsed().as_secs_f64();
                n_resets += 1;
            }
        }
        let el = t0.elapsed().as_secs_f64();
        rates.push(steps as f64 / el);
        step_us.push((el - reset_time) / steps as f64 * 1e6);
        reset_us.push(reset_time / n_resets as f64 * 1e6);
        episodes = n_resets;
    }
    let repeats_steps_per_s = rates.clone();
    let head_rays_per_sample = env.sensor_head().map_or(0, |h| h.count() * h.config().rays);
    Ok(EnvBench {
        mode: format!("{mode:?}").to_lowercase(),
        d_obs_source: match base.observation.d_obs_source {
            DObsSource::GroundTruth => "ground_truth".into(),
            DObsSource::SensorHead => "sensor_head".into(),
        },
        head_rays_per_sample,
        env_steps_per_s: median(&mut rates),
        repeats_steps_per_s,
        steps,
        episodes,
        us_per_step: median(&mut step_us),
        us_per_reset: median(&mut reset_us),
        substeps,
        max_tracking_err_m: max_track,
        obstacle_present_fraction: present as f64 / total.max(1) as f64,
    })
}

/// Ground truth against the sensor head in one simulation mode, repeats interleaved (ABAB…) so
/// that machine noise hits both alike.
#[derive(Debug, Clone, Serialize)]
pub struct SourceComparison {
    /// `kinematic` or `physics`.
    pub mode: String,
    /// Median over the repeats of (sensor-head µs per step) / (ground-truth µs per step).
    pub sensor_head_step_time_ratio: f64,
    /// The per-repeat ratios.
    pub repeats_ratio: Vec<f64>,
}

/// A scenario's arm against the paper's RV-12SDL in one simulation mode, ground-truth `d_obs`,
/// repeats interleaved (ABAB…).
#[derive(Debug, Clone, Serialize)]
pub struct ArmComparison {
    /// `kinematic` or `physics`.
    pub mode: String,
    /// The scenario's robot (URDF name).
    pub robot: String,
    /// Median environment steps per second of the scenario's environment.
    pub scenario_steps_per_s: f64,
    /// Median environment steps per second of the same environment with the RV-12SDL.
    pub paper_arm_steps_per_s: f64,
    /// Median over the repeats of (scenario steps/s) / (paper arm steps/s).
    pub steps_per_s_ratio: f64,
    /// The per-repeat ratios.
    pub repeats_ratio: Vec<f64>,
}

/// Runs [`bench_env`] on `base` and on `base` with the RV-12SDL in place of its arm (the
/// paper's robot section, workspace and obstacle region), interleaved, ground-truth `d_obs` in
/// both: how fast the scenario's arm simulates against the RV-12SDL.
pub fn bench_env_against_paper_arm(
    base: &EnvConfig,
    mode: SimMode,
    steps: u64,
    repeats: usize,
    seed: u64,
) -> Result<ArmComparison, BenchError> {
    let mut cfg = base.clone();
    cfg.observation.d_obs_source = DObsSource::GroundTruth;
    // The RV-12SDL in the scenario's own environment (observation, episode rules, control),
    // with the paper's robot section and the regions its reach needs: only the arm differs.
    let mut paper = cfg.clone();
    let p = EnvConfig::paper();
    paper.robot = p.robot;
    paper.episode.workspace = p.episode.workspace;
    paper.episode.obstacle_region = p.episode.obstacle_region;
    paper.episode.obstacle_shape = p.episode.obstacle_shape;
    let (mut ours, mut theirs, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..repeats.max(1) {
        let a = bench_env(&cfg, mode, steps, 1, seed + r as u64)?.env_steps_per_s;
        let b = bench_env(&paper, mode, steps, 1, seed + r as u64)?.env_steps_per_s;
        ours.push(a);
        theirs.push(b);
        ratios.push(a / b);
    }
    let robot = crate::config::load_robot(&cfg.robot)?.name;
    let repeats_ratio = ratios.clone();
    Ok(ArmComparison {
        mode: format!("{mode:?}").to_lowercase(),
        robot,
        scenario_steps_per_s: median(&mut ours),
        paper_arm_steps_per_s: median(&mut theirs),
        steps_per_s_ratio: median(&mut ratios),
        repeats_ratio,
    })
}

/// Runs [`bench_env`] for both `d_obs` sources, interleaved, and returns both (ground truth
/// first) with their step-time ratio.
pub fn bench_env_sources(
    base: &EnvConfig,
    mode: SimMode,
    steps: u64,
    repeats: usize,
    seed: u64,
) -> Result<(EnvBench, EnvBench, SourceComparison), BenchError> {
    let with = |src| {
        let mut c = base.clone();
        c.observation.d_obs_source = src;
        c
    };
    let (gt_cfg, sh_cfg) = (with(DObsSource::GroundTruth), with(DObsSource::SensorHead));
    let mut gt: Vec<EnvBench> = Vec::new();
    let mut sh: Vec<EnvBench> = Vec::new();
    for r in 0..repeats.max(1) {
        gt.push(bench_env(&gt_cfg, mode, steps, 1, seed + r as u64)?);
        sh.push(bench_env(&sh_cfg, mode, steps, 1, seed + r as u64)?);
    }
    let mut ratios: Vec<f64> = gt
        .iter()
        .zip(&sh)
        .map(|(g, s)| s.us_per_step / g.us_per_step)
        .collect();
    let repeats_ratio = ratios.clone();
    let merge = |runs: Vec<EnvBench>| {
        let mut rates: Vec<f64> = runs.iter().map(|b| b.env_steps_per_s).collect();
        let mut step: Vec<f64> = runs.iter().map(|b| b.us_per_step).collect();
        let mut reset: Vec<f64> = runs.iter().map(|b| b.us_per_reset).collect();
        let mut out = runs[0].clone();
        out.repeats_steps_per_s = rates.clone();
        out.env_steps_per_s = median(&mut rates);
        out.us_per_step = median(&mut step);
        out.us_per_reset = median(&mut reset);
        out.max_tracking_err_m = runs
            .iter()
            .map(|b| b.max_tracking_err_m)
            .fold(0.0, f64::max);
        out
    };
    let cmp = SourceComparison {
        mode: format!("{mode:?}").to_lowercase(),
        sensor_head_step_time_ratio: median(&mut ratios),
        repeats_ratio,
    };
    Ok((merge(gt), merge(sh), cmp))
}

/// Result of `harness bench ik`: our damped least squares against rapier's multibody IK on the
/// same random workspace targets (fixed tool orientation), both warm-started from home.
#[derive(Debug, Clone, Serialize)]
pub struct IkBench {
    /// Targets tried.
    pub targets: usize,
    /// Our DLS: targets within 0.1 mm and 1e-3 rad.
    pub dls_reached: usize,
    /// Our DLS: median microseconds per solve.
    pub dls_us_median: f64,
    /// Our DLS: largest position error among reached targets (m).
    pub dls_max_err_m: f64,
    /// Our DLS: median position error (m).
    pub dls_median_err_m: f64,
    /// rapier `Multibody::inverse_kinematics`: targets within 0.1 mm and 1e-3 rad.
    pub rapier_reached: usize,
    /// rapier: median microseconds per solve.
    pub rapier_us_median: f64,
    /// rapier: median position error (m).
    pub rapier_median_err_m: f64,
    /// rapier: joint-limit violations among its solutions (it does not enforce limits).
    pub rapier_limit_violations: usize,
}

/// Compares the two IK solvers on `n` random targets of the paper workspace.
pub fn bench_ik(n: usize, seed: u64) -> Result<IkBench, BenchError> {
    let cfg = EnvConfig::paper();
    let env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    let model = env.arm().model().clone();
    let mut phys =
        crate::sim::physics::PhysicsArm::new(&model, cfg.control.physics, cfg.control.control_dt_s)
            .map_err(BuildError::from)?;
    let home = env.home().to_vec();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ws = cfg.episode.workspace;
    let (mut d_us, mut r_us, mut d_err, mut r_err) = (vec![], vec![], vec![], vec![]);
    let (mut d_ok, mut r_ok, mut viol) = (0, 0, 0);
    let mut d_max: f64 = 0.0;
    for _ in 0..n {
        let p = [0, 1, 2].map(|i| rng.random_range(ws.min_m[i]..ws.max_m[i]));
        let target = env.tcp_pose_at(p);
        let t = Instant::now();
        let sol = model.ik(&target, &home, &home, &cfg.robot.ik);
        d_us.push(t.elapsed().as_secs_f64() * 1e6);
        let rot_ok = |q: &[f64]| (model.fk(q).rotation.inverse() * target.rotation).angle() < 1e-3;
        let err = (model.fk(&sol.q).translation.vector - target.translation.vector).norm();
        d_err.push(err);
        if err < 1e-4 && rot_ok(&sol.q) {
            d_ok += 1;
            d_max = d_max.max(err);
        }
        let t = Instant::now();
        let q = phys.rapier_ik(&model, &target, &home, 60);
        r_us.push(t.elapsed().as_secs_f64() * 1e6);
        let err = (model.fk(&q).translation.vector - target.translation.vector).norm();
        r_err.push(err);
        if err < 1e-4 && rot_ok(&q) {
            r_ok += 1;
        }
        if q.iter()
            .zip(&model.joints)
            .any(|(v, j)| *v < j.lower || *v > j.upper)
        {
            viol += 1;
        }
    }
    Ok(IkBench {
        targets: n,
        dls_reached: d_ok,
        dls_us_median: median(&mut d_us),
        dls_max_err_m: d_max,
        dls_median_err_m: median(&mut d_err),
        rapier_reached: r_ok,
        rapier_us_median: median(&mut r_us),
        rapier_median_err_m: median(&mut r_err),
        rapier_limit_violations: viol,
    })
}

/// Result of `harness bench learner`.
#[derive(Debug, Clone, Serialize)]
pub struct LearnerBench {
    /// Median DDPG updates per second (Table A1 shapes, batch 256, one thread).
    pub updates_per_s: f64,
    /// Updates per second of every round.
    pub rounds_updates_per_s: Vec<f64>,
    /// GEMM floating-point operations per update.
    pub flops_per_update: f64,
    /// Achieved GFLOP/s of the update (GEMM work only).
    pub achieved_gflops: f64,
    /// Single-core sgemm peak measured now: median GFLOP/s of a 1024³ product.
    pub sgemm_peak_gflops: f64,
    /// Median GFLOP/s of a 256³ product (the update's dominant shape).
    pub sgemm_256_gflops: f64,
    /// `achieved_gflops / sgemm_peak_gflops`.
    pub fraction_of_peak: f64,
    /// The PyTorch reference's JSON, when it ran.
    pub torch: Option<serde_json::Value>,
    /// Why the reference did not run, when it did not.
    pub torch_skipped: Option<String>,
    /// `updates_per_s / torch.updates_per_s`, when the reference ran.
    pub speedup_vs_torch: Option<f64>,
}

fn sgemm_gflops(n: usize, reps: usize) -> f64 {
    let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.1).collect();
    let b: Vec<f32> = (0..n * n).map(|i| (i % 5) as f32 * 0.1).collect();
    let mut c = vec![0.0f32; n * n];
    let mut rates = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        for _ in 0..reps {
            agents::nn::gemm::matmul(&mut c, &a, false, &b, false, n, n, n, false);
        }
        rates.push(2.0 * (n * n * n * reps) as f64 / t.elapsed().as_secs_f64() / 1e9);
    }
    median(&mut rates)
}

/// Random cached batches like the PyTorch reference: s, s' ~ N(0,1), a ~ U(−1,1), r = −Σa².
fn cached_batches(seed: u64) -> Vec<agents::ddpg::Batch> {
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..16)
        .map(|_| {
            let n = 256;
            let mut normal = |k: usize| -> Vec<f32> {
                (0..k).map(|_| StandardNormal.sample(&mut rng)).collect()
            };
            let obs = normal(n * 11);
            let next_obs = normal(n * 11);
            let actions: Vec<f32> = (0..n * 3)
                .map(|i| ((i * 7919) % 2000) as f32 / 1000.0 - 1.0)
                .collect();
            let rewards = actions
                .chunks(3)
                .map(|a| -a.iter().map(|x| x * x).sum::<f32>())
                .collect();
            agents::ddpg::Batch {
                len: n,
                obs,
                actions,
                rewards,
                next_obs,
                terminated: vec![0.0; n],
            }
        })
        .collect()
}

/// Measures the Table A1 DDPG update and, when PyTorch is importable, the reference script.
pub fn bench_learner(
    rounds: usize,
    iters: usize,
    torch_script: Option<&std::path::Path>,
) -> LearnerBench {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut ddpg = agents::ddpg::Ddpg::new(agents::ddpg::DdpgConfig::default(), 11, 3, &mut rng);
    let batches = cached_batches(5);
    for b in batches.iter().take(10) {
        ddpg.update(b);
    }
    // Sandwich the reference between two halves of our rounds so that both see the same
    // machine conditions as far as possible (these machines are noisy).
    let mut k = 0;
    let mut timed_round = |ddpg: &mut agents::ddpg::Ddpg| {
        let t = Instant::now();
        for _ in 0..iters.max(1) {
            k += 1;
            std::hint::black_box(ddpg.update(&batches[k % 16]));
        }
        iters.max(1) as f64 / t.elapsed().as_secs_f64()
    };
    let rounds = rounds.max(2);
    let mut rates: Vec<f64> = (0..rounds / 2).map(|_| timed_round(&mut ddpg)).collect();
    let (torch, torch_skipped) = run_torch(torch_script);
    rates.extend((rounds / 2..rounds).map(|_| timed_round(&mut ddpg)));
    let rounds_updates_per_s = rates.clone();
    let ups = median(&mut rates);
    let flops = ddpg.flops_per_update(256);
    let peak = sgemm_gflops(1024, 3);
    let s256 = sgemm_gflops(256, 100);
    let speedup = torch
        .as_ref()
        .and_then(|t| t["updates_per_s"].as_f64())
        .map(|t| ups / t);
    LearnerBench {
        updates_per_s: ups,
        rounds_updates_per_s,
        flops_per_update: flops,
        achieved_gflops: flops * ups / 1e9,
        sgemm_peak_gflops: peak,
        sgemm_256_gflops: s256,
        fraction_of_peak: flops * ups / 1e9 / peak,
        torch,
        torch_skipped,
        speedup_vs_torch: speedup,
    }
}

fn run_torch(script: Option<&std::path::Path>) -> (Option<serde_json::Value>, Option<String>) {
    let Some(script) = script else {
        return (
            None,
            Some("no --torch-script given (the PyTorch reference ddpg_update_torch.py)".into()),
        );
    };
    if !script.exists() {
        return (None, Some(format!("{} not found", script.display())));
    }
    let probe = std::process::Command::new("python3")
        .args(["-c", "import torch"])
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        _ => return (None, Some("PyTorch is not installed (python3 -c 'import torch' failed); `pip install torch numpy` to compare".into())),
    }
    let out = std::process::Command::new("python3")
        .arg(script)
        .args(["--json", "--threads", "1"])
        .output();
    match out {
        Ok(o) if o.status.success() => match serde_json::from_slice(&o.stdout) {
            Ok(v) => (Some(v), None),
            Err(e) => (None, Some(format!("reference printed no JSON: {e}"))),
        },
        Ok(o) => (
            None,
            Some(format!(
                "reference failed: {}",
                String::from_utf8_lossy(&o.stderr)
            )),
        ),
        Err(e) => (None, Some(format!("cannot run python3: {e}"))),
    }
}

/// Result of `harness bench train`.
#[derive(Debug, Clone, Serialize)]
pub struct TrainBench {
    /// Environment steps run (real training, one update per step after warm-up).
    pub steps: u64,
    /// Warm-up steps without updates.
    pub learning_starts: u64,
    /// Updates performed.
    pub updates: u64,
    /// Environment steps per second, wall clock, training loop only.
    pub env_steps_per_s: f64,
    /// Seconds of the run.
    pub seconds: f64,
    /// Stable-Baselines3's figure on this machine kind (the reference notes, `peer-baseline.md`):
    /// about 50 steps/s; quoted, not measured here.
    pub sb3_reference_steps_per_s: f64,
}

/// Trains Agent#1 (R_dobs) on the paper scenario for `steps` environment steps with Table A1
/// settings and Stable-Baselines3's schedule, and times it.
pub fn bench_train(steps: u64, seed: u64) -> Result<TrainBench, BenchError> {
    let cfg = EnvConfig::paper();
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    let mut eval_env = ReachAvoidEnv::new(cfg, seed + 1)?;
    let tc = agents::train::TrainConfig {
        total_steps: steps,
        eval_every: 0,
        eval_episodes: 0,
        log_every: steps,
        ..Default::default()
    };
    let t = Instant::now();
    let r = agents::train::train(&mut env, &mut eval_env, &tc, seed)
        .map_err(|e| agents::EnvError::Failed(e.to_string()))?;
    let el = t.elapsed().as_secs_f64();
    Ok(TrainBench {
        steps,
        learning_starts: tc.learning_starts,
        updates: r.intervals.iter().map(|i| i.updates).sum(),
        env_steps_per_s: steps as f64 / el,
        seconds: el,
        sb3_reference_steps_per_s: 50.0,
    })
}

/// Result of `harness bench rrt`.
#[derive(Debug, Clone, Serialize)]
pub struct RrtBench {
    /// Scenario name.
    pub scenario: String,
    /// Episodes run (the scenario's test set, kinematic mode).
    pub episodes: usize,
    /// Episodes whose first plan found a path.
    pub first_plan_found: usize,
    /// Share of episodes whose first plan found a path.
    pub found_rate: f64,
    /// Plans made (first plans and replans).
    pub plans: usize,
    /// Plans that found no path.
    pub failures: usize,
    /// The collision check (`spheres` or `exact`).
    pub collision: crate::control::rrt_connect::Collision,
    /// Replans that kept the path because it was still free.
    pub repairs: usize,
    /// Median planning time per plan (ms).
    pub plan_ms_median: f64,
    /// 95th percentile of the planning time per plan (ms).
    pub plan_ms_p95: f64,
    /// Largest planning time of a plan (ms).
    pub plan_ms_max: f64,
    /// Poses checked (IK and collision) per plan, mean.
    pub poses_per_plan: f64,
    /// Planning times of every plan (ms), in order (for the pooled statistics).
    #[serde(skip)]
    pub plan_ms: Vec<f64>,
    /// Episodes whose executed path touched an obstacle.
    pub contacts: usize,
    /// Episodes that ended within 10 mm of the goal without contact.
    pub successes: usize,
    /// Mean wall time per control step, planning included (µs).
    pub us_per_step: f64,
    /// Mean wall time per episode, planning included (s).
    pub s_per_episode: f64,
}

/// The benchmark suites whose controllers include `rrt_connect` (`harness bench rrt`'s default).
pub const RRT_SUITES: [&str; 7] = [
    "scenarios/benchmark/static.toml",
    "scenarios/benchmark/sudden.toml",
    "scenarios/benchmark/zoo-cylinder.toml",
    "scenarios/benchmark/zoo-two.toml",
    "scenarios/benchmark/zoo-random.toml",
    "scenarios/benchmark/zoo-human.toml",
    "scenarios/benchmark/paper-strict.toml",
];

/// `harness bench rrt`: both collision checks on every scenario's episodes.
#[derive(Debug, Clone, Serialize)]
pub struct RrtComparison {
    /// `"rrt"`.
    pub bench: &'static str,
    /// Threads (1).
    pub threads: usize,
    /// Per scenario: each check's run on its test set.
    pub results: Vec<RrtPair>,
    /// Median plan time (ms) over every plan of every scenario, `spheres`.
    pub spheres_plan_ms_median: f64,
    /// The same for `exact`.
    pub exact_plan_ms_median: f64,
    /// 95th percentile (ms) over every plan, `spheres`.
    pub spheres_plan_ms_p95: f64,
    /// The same for `exact`.
    pub exact_plan_ms_p95: f64,
    /// `exact_plan_ms_median / spheres_plan_ms_median`.
    pub median_speedup: f64,
    /// Episodes that arrived without contact, all scenarios: `spheres`.
    pub spheres_successes: usize,
    /// The same for `exact`.
    pub exact_successes: usize,
}

/// One scenario of [`RrtComparison`].
#[derive(Debug, Clone, Serialize)]
pub struct RrtPair {
    /// The scenario file.
    pub scenario: String,
    /// The `spheres` check.
    pub spheres: RrtBench,
    /// The `exact` check.
    pub exact: RrtBench,
}

impl RrtComparison {
    /// Flat records: per suite and check, then pooled per check (`suite = "pooled"`, the
    /// pooled medians and p95 and the summed counts).
    pub fn records(&self) -> Vec<serde_json::Value> {
        let mut out = Vec::new();
        for r in &self.results {
            let suite = std::path::Path::new(&r.scenario)
                .file_stem()
                .map_or(r.scenario.clone(), |s| s.to_string_lossy().into_owned());
            for b in [&r.spheres, &r.exact] {
                let mut v = serde_json::json!({ "suite": suite });
                if let (Some(m), Ok(serde_json::Value::Object(f))) =
                    (v.as_object_mut(), serde_json::to_value(b))
                {
                    m.extend(f);
                }
                out.push(v);
            }
        }
        for (name, median, p95, successes) in [
            (
                "spheres",
                self.spheres_plan_ms_median,
                self.spheres_plan_ms_p95,
                self.spheres_successes,
            ),
            (
                "exact",
                self.exact_plan_ms_median,
                self.exact_plan_ms_p95,
                self.exact_successes,
            ),
        ] {
            let plans: usize = self
                .results
                .iter()
                .map(|r| {
                    if name == "spheres" {
                        &r.spheres
                    } else {
                        &r.exact
                    }
                })
                .map(|b| b.plans)
                .sum();
            out.push(serde_json::json!({
                "suite": "pooled",
                "collision": name,
                "plans": plans,
                "plan_ms_median": median,
                "plan_ms_p95": p95,
                "successes": successes,
                "median_speedup": self.median_speedup,
            }));
        }
        out
    }
}

/// The `p` quantile of `v` ([`crate::stats::quantile`] of its sorted copy).
fn percentile(v: &[f64], p: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    crate::stats::quantile(&v, p)
}

/// Runs `rrt_connect` with each collision check on the test sets of `scenarios` in kinematic
/// mode (the rest of each scenario's `[rrt_connect]` as written).
pub fn bench_rrt(scenarios: &[std::path::PathBuf]) -> Result<RrtComparison, BenchError> {
    use crate::control::rrt_connect::Collision;
    let mut results = Vec::new();
    for path in scenarios {
        let mut sc = crate::scenario::load(path, &[])?;
        let episodes = sc.episodes(path)?;
        sc.rrt_connect.collision = Collision::Spheres;
        let spheres = bench_rrt_on(&sc, &episodes)?;
        sc.rrt_connect.collision = Collision::Exact;
        let exact = bench_rrt_on(&sc, &episodes)?;
        results.push(RrtPair {
            scenario: path.display().to_string(),
            spheres,
            exact,
        });
    }
    let pooled = |f: fn(&RrtPair) -> &RrtBench| -> Vec<f64> {
        results.iter().flat_map(|r| f(r).plan_ms.clone()).collect()
    };
    let (s, e) = (pooled(|r| &r.spheres), pooled(|r| &r.exact));
    let (sm, em) = (median(&mut s.clone()), median(&mut e.clone()));
    Ok(RrtComparison {
        bench: "rrt",
        threads: 1,
        spheres_plan_ms_median: sm,
        exact_plan_ms_median: em,
        spheres_plan_ms_p95: percentile(&s, 0.95),
        exact_plan_ms_p95: percentile(&e, 0.95),
        median_speedup: em / sm,
        spheres_successes: results.iter().map(|r| r.spheres.successes).sum(),
        exact_successes: results.iter().map(|r| r.exact.successes).sum(),
        results,
    })
}

/// Runs `rrt_connect` with `sc`'s settings on `episodes` in kinematic mode (also the dry run's
/// calibration of a planner episode).
pub fn bench_rrt_on(
    sc: &crate::scenario::Scenario,
    episodes: &[crate::env::EpisodeSpec],
) -> Result<RrtBench, BenchError> {
    use crate::control::rrt_connect::{EpisodeFeed, RrtConnect, RrtSetting};
    let mut cfg = sc.env.clone();
    cfg.control.mode = SimMode::Kinematic;
    let mut env = ReachAvoidEnv::new(cfg.clone(), 0)?;
    let setting = RrtSetting::from_env(&cfg)?;
    let feed = EpisodeFeed::default();
    let stats = std::rc::Rc::new(std::cell::RefCell::new(Default::default()));
    let mut planner = RrtConnect::new(
        sc.rrt_connect,
        setting,
        &cfg.observation.layout(),
        feed.clone(),
        0,
        stats.clone(),
    );
    let t = Instant::now();
    let res = crate::eval::evaluate_fed(&mut env, episodes, &mut planner, None, Some(&feed))?;
    let wall = t.elapsed().as_secs_f64();
    let st = stats.borrow();
    let times: Vec<f64> = st.plan_times_s.iter().map(|s| s * 1e3).collect();
    let steps: u32 = res.iter().map(|r| r.steps).sum();
    Ok(RrtBench {
        scenario: sc.name.clone(),
        episodes: res.len(),
        first_plan_found: res.len() - st.first_plan_failures,
        found_rate: (res.len() - st.first_plan_failures) as f64 / res.len().max(1) as f64,
        plans: st.plans,
        failures: st.failures,
        collision: sc.rrt_connect.collision,
        repairs: st.repairs,
        plan_ms_max: times.iter().cloned().fold(0.0, f64::max),
        plan_ms_median: median(&mut times.clone()),
        plan_ms_p95: percentile(&times, 0.95),
        poses_per_plan: st.poses_checked as f64 / st.plans.max(1) as f64,
        plan_ms: times,
        contacts: res.iter().filter(|r| r.contact).count(),
        successes: res
            .iter()
            .filter(|r| !r.contact && r.final_error_m < crate::results::SUCCESS_M)
            .count(),
        us_per_step: wall * 1e6 / f64::from(steps.max(1)),
        s_per_episode: wall / res.len().max(1) as f64,
    })
}
