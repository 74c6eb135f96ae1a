//! The off-policy training loop (Algorithm 1 lines 3–35, one environment), with
//! Stable-Baselines3's schedule by default: uniform random actions during warm-up, then one
//! gradient step per environment step.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::ddpg::{Batch, Ddpg, DdpgConfig, UpdateStats};
use crate::env::{EnvError, GoalEnv};
use crate::her::{policy_input, BufferError, HerBuffer, HerConfig, Transition};
use crate::nn::Mlp;
use crate::noise::{Noise, NoiseConfig};
use crate::seed::derive_seed;

/// Training settings; defaults: the paper's Table A1 and 5 × 10⁴ steps, Stable-Baselines3's
/// schedule (100 warm-up steps, one update per step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Environment steps (paper: 5 × 10⁴).
    pub total_steps: u64,
    /// Steps of uniform random actions before learning starts.
    pub learning_starts: u64,
    /// Update every this many environment steps.
    pub train_freq: u64,
    /// Gradient steps per update.
    pub gradient_steps: u64,
    /// Minibatch size (Table A1: 256).
    pub batch_size: usize,
    /// Steps between training-metric records.
    pub log_every: u64,
    /// Steps between deterministic evaluations (0 = only at the end).
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Learner.
    pub ddpg: DdpgConfig,
    /// Replay and relabelling.
    pub her: HerConfig,
    /// Exploration noise.
    pub noise: NoiseConfig,
    /// Both learning rates at the last step as a share of `ddpg.*_adam.lr`, reached linearly
    /// from the first update (1 = constant, the paper's; 0 = decayed to nothing): a run that
    /// settles instead of wandering between policies to its last step.
    #[serde(skip_serializing_if = "is_one")]
    pub lr_final_share: f32,
}

fn is_one(x: &f32) -> bool {
    *x == 1.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            total_steps: 50_000,
            learning_starts: 100,
            train_freq: 1,
            gradient_steps: 1,
            batch_size: 256,
            log_every: 1_000,
            eval_every: 5_000,
            eval_episodes: 10,
            ddpg: DdpgConfig::default(),
            her: HerConfig::default(),
            noise: NoiseConfig::default(),
            lr_final_share: 1.0,
        }
    }
}

/// Training metrics of one logging interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntervalMetrics {
    /// Environment steps at the end of the interval.
    pub step: u64,
    /// Episodes finished in the interval.
    pub episodes: usize,
    /// Mean undiscounted return of those episodes.
    pub episode_reward: f64,
    /// Mean final ‖achieved − desired‖ of those episodes.
    pub final_distance: f64,
    /// Mean critic loss of the interval's updates.
    pub critic_loss: f64,
    /// Mean actor loss.
    pub actor_loss: f64,
    /// Mean Q(s, a) over the sampled batches.
    pub q_mean: f64,
    /// Updates in the interval.
    pub updates: u64,
}

/// One deterministic evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalMetrics {
    /// Environment steps when it ran.
    pub step: u64,
    /// Mean undiscounted return.
    pub episode_reward: f64,
    /// Mean final ‖achieved − desired‖.
    pub final_distance: f64,
    /// Per-episode final distances.
    pub final_distances: Vec<f64>,
}

/// What training returns.
#[derive(Debug, Clone)]
pub struct TrainResult {
    /// The trained learner.
    pub ddpg: Ddpg,
    /// Metrics per logging interval.
    pub intervals: Vec<IntervalMetrics>,
    /// Evaluations.
    pub evals: Vec<EvalMetrics>,
    /// Environment steps run (fewer than `total_steps` when the observer stopped the run).
    pub steps: u64,
    /// Whether the observer stopped the run before `total_steps` (a pruned trial); such a run
    /// has no final evaluation.
    pub stopped: bool,
}

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The buffer failed.
    #[error(transparent)]
    Buffer(#[from] BufferError),
    /// A setting is unusable.
    #[error("train.{field}: {what}")]
    Config {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        what: String,
    },
}

fn dist(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Runs `cfg.eval_episodes` episodes with the deterministic policy μ(s).
pub fn evaluate<E: GoalEnv + ?Sized>(
    ddpg: &mut Ddpg,
    env: &mut E,
    episodes: usize,
    seed: u64,
    step: u64,
) -> Result<EvalMetrics, TrainError> {
    let spec = env.spec();
    let mut input = Vec::new();
    let mut action = vec![0.0; spec.action_dim];
    let mut rewards = 0.0;
    let mut finals = Vec::with_capacity(episodes);
    for e in 0..episodes {
        let mut obs = env.reset(Some(derive_seed(&[
            &seed.to_string(),
            "eval",
            &e.to_string(),
        ])))?;
        loop {
            policy_input(&spec, &obs, &mut input);
            ddpg.act(&input, &mut action);
            let s = env.step(&action)?;
            rewards += f64::from(s.reward);
            obs = s.obs;
            if s.terminated || s.truncated {
                finals.push(dist(&obs.achieved_goal, &obs.desired_goal));
                break;
            }
        }
    }
    Ok(EvalMetrics {
        step,
        episode_reward: rewards / episodes.max(1) as f64,
        final_distance: finals.iter().sum::<f64>() / finals.len().max(1) as f64,
        final_distances: finals,
    })
}

/// Steps between calls of a [`train_observed`] observer (besides the calls when a logging
/// interval closes).
pub const OBSERVE_EVERY: u64 = 100;

/// Where a training run stands, for an observer of [`train_observed`].
#[derive(Debug, Clone, Copy)]
pub struct TrainProgress<'a> {
    /// Environment steps run.
    pub step: u64,
    /// Environment steps the run will take.
    pub total_steps: u64,
    /// The latest closed logging interval, if any.
    pub last_interval: Option<&'a IntervalMetrics>,
    /// Final ‖achieved − desired‖ of each episode of that interval, in order.
    pub last_finals: &'a [f64],
    /// Whether this call is the one that closed `last_interval`.
    pub interval_closed: bool,
    /// The deterministic evaluation run at this step (every `eval_every` steps), if any: what
    /// a pruner reads as the run's intermediate value.
    pub eval: Option<&'a EvalMetrics>,
    /// The learner as it stands after `step` steps: what a checkpoint of this step would hold.
    pub learner: &'a Ddpg,
}

/// What a [`train_observed`] observer wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on training.
    Continue,
    /// End the run now (e.g. a pruner judged it hopeless): no further steps, no final
    /// evaluation.
    Stop,
}

/// Trains a fresh learner on `env`, evaluating on `eval_env`. Every random draw comes from a
/// generator derived from `seed` and its component name ("init", "noise", "sampling", "env",
/// "eval"), so one seed gives the same bits.
pub fn train<E: GoalEnv + ?Sized, V: GoalEnv + ?Sized>(
    env: &mut E,
    eval_env: &mut V,
    cfg: &TrainConfig,
    seed: u64,
) -> Result<TrainResult, TrainError> {
    train_observed(env, eval_env, cfg, seed, &mut |_| Flow::Continue)
}

/// Trained networks a run starts from instead of fresh ones (fine-tuning an agent, e.g. one
/// trained on exact distances, on a noisier observation). The optimizers' moments and the
/// replay buffer still start empty.
#[derive(Debug, Clone)]
pub struct WarmStart {
    /// Initial policy μ; its input and output widths must be the environment's.
    pub actor: Mlp,
    /// Initial critic Q; its input width must be the actor's input plus its output.
    pub critic: Mlp,
}

/// [`train`], calling `observe` every [`OBSERVE_EVERY`] steps, whenever a logging interval
/// closes and after every periodic evaluation (for progress displays, live logs and pruners).
/// The observer cannot change the run's draws, only end it early with [`Flow::Stop`].
pub fn train_observed<E: GoalEnv + ?Sized, V: GoalEnv + ?Sized>(
    env: &mut E,
    eval_env: &mut V,
    cfg: &TrainConfig,
    seed: u64,
    observe: &mut dyn FnMut(&TrainProgress) -> Flow,
) -> Result<TrainResult, TrainError> {
    train_from(env, eval_env, cfg, seed, None, observe)
}

/// The networks `warm` checked against the environment's widths and the configured hidden
/// layers, so that a warm start cannot silently train another architecture than the one named.
fn warm_learner(
    cfg: &DdpgConfig,
    warm: WarmStart,
    in_dim: usize,
    act_dim: usize,
) -> Result<Ddpg, TrainError> {
    let (want_actor, want_critic) = Ddpg::specs(cfg, in_dim, act_dim);
    let show = |s: &crate::nn::MlpSpec| format!("{:?} with {:?}", s.sizes, s.hidden);
    if warm.actor.spec() != &want_actor || warm.critic.spec() != &want_critic {
        return Err(TrainError::Config {
            field: "warm_start",
            what: format!(
                "the checkpoint's networks (actor {}, critic {}) differ from this run's (actor \
                 {}, critic {}: widths set by the observation and ddpg.*_hidden)",
                show(warm.actor.spec()),
                show(warm.critic.spec()),
                show(&want_actor),
                show(&want_critic),
            ),
        });
    }
    Ok(Ddpg::from_networks(cfg.clone(), warm.actor, warm.critic))
}

/// [`train_observed`] from the networks `warm` where given (fresh ones otherwise). A warm start
/// changes only the initial networks: the seed's noise, sampling and episode draws are the same.
pub fn train_from<E: GoalEnv + ?Sized, V: GoalEnv + ?Sized>(
    env: &mut E,
    eval_env: &mut V,
    cfg: &TrainConfig,
    seed: u64,
    warm: Option<WarmStart>,
    observe: &mut dyn FnMut(&TrainProgress) -> Flow,
) -> Result<TrainResult, TrainError> {
    if cfg.batch_size == 0 {
        return Err(TrainError::Config {
            field: "batch_size",
            what: "must be at least 1".into(),
        });
    }
    if cfg.train_freq == 0 {
        return Err(TrainError::Config {
            field: "train_freq",
            what: "must be at least 1".into(),
        });
    }
    if !(0.0..=1.0).contains(&cfg.lr_final_share) {
        return Err(TrainError::Config {
            field: "lr_final_share",
            what: format!("must be in [0, 1], not {}", cfg.lr_final_share),
        });
    }
    let spec = env.spec();
    let s = seed.to_string();
    let mut init_rng = ChaCha8Rng::seed_from_u64(derive_seed(&[&s, "init"]));
    let (in_dim, _) = crate::her::policy_input_layout(&spec);
    let mut ddpg = match warm {
        Some(w) => warm_learner(&cfg.ddpg, w, in_dim, spec.action_dim)?,
        None => Ddpg::new(cfg.ddpg.clone(), in_dim, spec.action_dim, &mut init_rng),
    };
    let mut noise = Noise::new(
        cfg.noise,
        spec.action_dim,
        ChaCha8Rng::seed_from_u64(derive_seed(&[&s, "noise"])),
    );
    let mut sample_rng = ChaCha8Rng::seed_from_u64(derive_seed(&[&s, "sampling"]));
    let mut buffer = HerBuffer::new(cfg.her, &spec);
    let mut batch = Batch::default();

    let mut obs = env.reset(Some(derive_seed(&[&s, "env"])))?;
    let mut input = Vec::with_capacity(in_dim);
    let mut next_input = Vec::with_capacity(in_dim);
    let mut action = vec![0.0f32; spec.action_dim];
    let mut ep_reward = 0.0;
    let mut intervals = Vec::new();
    let mut evals = Vec::new();
    let (mut iv_eps, mut iv_rew) = (0usize, 0.0f64);
    let mut iv_finals: Vec<f64> = Vec::new();
    let mut last_finals: Vec<f64> = Vec::new();
    let mut iv_stats = (0.0f64, 0.0f64, 0.0f64, 0u64);
    for step in 1..=cfg.total_steps {
        // Lines 15–17: act with the current policy plus exploration noise.
        policy_input(&spec, &obs, &mut input);
        if step <= cfg.learning_starts {
            noise.uniform(&mut action);
        } else {
            ddpg.act(&input, &mut action);
            noise.perturb(&mut action);
        }
        let res = env.step(&action)?;
        ep_reward += f64::from(res.reward);
        // Lines 19–20: store the transition with its info columns (d_obs ‖ c …).
        policy_input(&spec, &res.obs, &mut next_input);
        buffer.add(Transition {
            input: &input,
            action: &action,
            reward: res.reward,
            next_input: &next_input,
            next_achieved: &res.obs.achieved_goal,
            info: &res.info,
            terminated: res.terminated,
        })?;
        if res.terminated || res.truncated {
            buffer.end_episode();
            iv_eps += 1;
            iv_rew += ep_reward;
            iv_finals.push(dist(&res.obs.achieved_goal, &res.obs.desired_goal));
            ep_reward = 0.0;
            noise.reset();
            obs = env.reset(None)?;
        } else {
            obs = res.obs;
        }
        // Lines 25–35: update from HER-relabelled minibatches (lines 21–24 happen at sample time).
        if step > cfg.learning_starts && step % cfg.train_freq == 0 && buffer.sampleable() > 0 {
            let done = (step - cfg.learning_starts) as f32
                / (cfg.total_steps - cfg.learning_starts).max(1) as f32;
            ddpg.set_lr_scale(1.0 - (1.0 - cfg.lr_final_share) * done);
            for _ in 0..cfg.gradient_steps {
                buffer.sample(cfg.batch_size, &*env, &mut sample_rng, &mut batch)?;
                let UpdateStats {
                    critic_loss,
                    actor_loss,
                    q_mean,
                } = ddpg.update(&batch);
                iv_stats.0 += f64::from(critic_loss);
                iv_stats.1 += f64::from(actor_loss);
                iv_stats.2 += f64::from(q_mean);
                iv_stats.3 += 1;
            }
        }
        let closed = cfg.log_every > 0 && (step % cfg.log_every == 0 || step == cfg.total_steps);
        if closed {
            let u = iv_stats.3.max(1) as f64;
            let e = iv_eps.max(1) as f64;
            intervals.push(IntervalMetrics {
                step,
                episodes: iv_eps,
                episode_reward: if iv_eps > 0 { iv_rew / e } else { f64::NAN },
                final_distance: if iv_eps > 0 {
                    iv_finals.iter().sum::<f64>() / e
                } else {
                    f64::NAN
                },
                critic_loss: iv_stats.0 / u,
                actor_loss: iv_stats.1 / u,
                q_mean: iv_stats.2 / u,
                updates: iv_stats.3,
            });
            (iv_eps, iv_rew) = (0, 0.0);
            last_finals = std::mem::take(&mut iv_finals);
            iv_stats = (0.0, 0.0, 0.0, 0);
        }
        // The periodic evaluation runs before the observer hears of the step, so that a
        // pruner judges the evaluation of this very step.
        let evaluated = cfg.eval_every > 0 && step % cfg.eval_every == 0 && step != cfg.total_steps;
        if evaluated {
            evals.push(evaluate(
                &mut ddpg,
                eval_env,
                cfg.eval_episodes,
                seed,
                step,
            )?);
        }
        if closed || evaluated || step % OBSERVE_EVERY == 0 {
            let flow = observe(&TrainProgress {
                step,
                total_steps: cfg.total_steps,
                last_interval: intervals.last(),
                last_finals: &last_finals,
                interval_closed: closed,
                eval: evals.last().filter(|_| evaluated),
                learner: &ddpg,
            });
            if flow == Flow::Stop && step < cfg.total_steps {
                return Ok(TrainResult {
                    ddpg,
                    intervals,
                    evals,
                    steps: step,
                    stopped: true,
                });
            }
        }
    }
    if cfg.eval_episodes > 0 {
        evals.push(evaluate(
            &mut ddpg,
            eval_env,
            cfg.eval_episodes,
            seed,
            cfg.total_steps,
        )?);
    }
    Ok(TrainResult {
        ddpg,
        intervals,
        evals,
        steps: cfg.total_steps,
        stopped: false,
    })
}
