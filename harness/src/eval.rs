//! Evaluation of a controller on fixed episodes, and test-set generation. Until the learned
//! agents land, the controllers here are scripted baselines.

use agents::{EnvError, GoalEnv};
use serde::Serialize;

use crate::backend::Backend;
use crate::env::config::EnvConfig;
use crate::env::{BuildError, EpisodeSpec, ReachAvoidEnv};

/// Anything that maps an observation to an action in [-1, 1]³.
pub trait Controller {
    /// Chooses the action for observation `obs` (the environment's 11 values).
    fn act(&mut self, obs: &[f32]) -> [f32; 3];

    /// Called at every episode start.
    fn reset(&mut self) {}

    /// Which agent produced the last action (1 = Agent#1, 2 = Agent#2), for combinators.
    fn acting(&self) -> Option<u8> {
        None
    }
}

/// Index of `d_obs` in the observation (the decision block's signal).
pub const OBS_D_OBS: usize = 9;

/// The paper's two-agent system: Agent#1 (avoider) below the decision threshold on `d_obs`,
/// Agent#2 otherwise.
pub struct TwoAgent {
    block: agents::decision::DecisionBlock<
        agents::decision::ActorPolicy,
        agents::decision::ActorPolicy,
    >,
}

impl TwoAgent {
    /// Combines the avoider and the reacher.
    pub fn new(
        cfg: agents::decision::DecisionConfig,
        avoider: agents::nn::Mlp,
        reacher: agents::nn::Mlp,
    ) -> Self {
        use agents::decision::{ActorPolicy, DecisionBlock, Release};
        Self {
            block: DecisionBlock::new(
                cfg,
                OBS_D_OBS,
                ActorPolicy::new(avoider),
                ActorPolicy::new(reacher),
            )
            // Goal (entries 6–8) against the TCP (0–2): the distance to the goal (m).
            .with_release(Release { a: 6, b: 0, len: 3 }),
        }
    }
}

impl Controller for TwoAgent {
    fn act(&mut self, obs: &[f32]) -> [f32; 3] {
        use agents::decision::Policy;
        let mut a = [0.0; 3];
        self.block.act(obs, &mut a);
        a
    }

    fn reset(&mut self) {
        self.block.reset();
    }

    fn acting(&self) -> Option<u8> {
        self.block.last_choice().map(|c| match c {
            agents::decision::Choice::First => 1,
            agents::decision::Choice::Second => 2,
        })
    }
}

/// Scripted baseline: straight at the goal, full speed until close, no avoidance.
#[derive(Debug, Clone, Copy)]
pub struct StraightLine {
    /// The environment's `max_step_m` (m).
    pub max_step_m: f32,
}

impl Controller for StraightLine {
    fn act(&mut self, obs: &[f32]) -> [f32; 3] {
        [0, 1, 2].map(|i| ((obs[6 + i] - obs[i]) / self.max_step_m).clamp(-1.0, 1.0))
    }
}

/// A learned deterministic policy μ(s) (the actor of a checkpoint).
pub struct LearnedPolicy(agents::decision::ActorPolicy);

impl LearnedPolicy {
    /// Wraps an actor network (input 11, output 3).
    pub fn new(actor: agents::nn::Mlp) -> Self {
        Self(agents::decision::ActorPolicy::new(actor))
    }
}

impl Controller for LearnedPolicy {
    fn act(&mut self, obs: &[f32]) -> [f32; 3] {
        use agents::decision::Policy;
        let mut a = [0.0; 3];
        self.0.act(obs, &mut a);
        a
    }
}

/// Outcome of one evaluation episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeResult {
    /// Index in the episode list.
    pub id: usize,
    /// Whether an obstacle was part of the episode.
    pub obstacle: bool,
    /// Final TCP position (m).
    pub final_tcp_m: [f64; 3],
    /// Final TCP position minus goal (m).
    pub final_offset_m: [f64; 3],
    /// Final error ‖p_T − g‖ (m).
    pub final_error_m: f64,
    /// Any link contact during the episode.
    pub contact: bool,
    /// Smallest ground-truth `d_obs` during the episode (m).
    pub min_d_obs_m: f64,
    /// Smallest link–obstacle distance during the episode (m).
    pub min_link_dist_m: f64,
    /// TCP path length (m).
    pub path_length_m: f64,
    /// Steps run.
    pub steps: u32,
    /// The simulation diverged (non-finite state); the episode ended early.
    pub diverged: bool,
    /// Wall time of the episode (s).
    pub wall_s: f64,
    /// Steps taken by Agent#1 / Agent#2 (two-agent controllers only).
    pub agent_steps: [u32; 2],
    /// Mean distance of the TCP from the start–goal line over the steps (m).
    pub mean_d_tr_m: f64,
    /// First step with ‖p − g‖ < 10 mm, if any.
    pub steps_to_goal: Option<u32>,
}

/// One recorded step of an evaluation episode.
#[derive(Debug, Clone, Serialize)]
pub struct StepRow {
    /// Episode index.
    pub episode: usize,
    /// Step index after the action (1-based).
    pub t: u32,
    /// Action applied.
    pub action: [f32; 3],
    /// TCP position (m).
    pub tcp_m: [f64; 3],
    /// `d_obs` the controller saw (m), from `observation.d_obs_source`.
    pub d_obs_m: f64,
    /// Ground-truth `d_obs` (m).
    pub d_obs_truth_m: f64,
    /// The sensor head's held readings: range (m), status and implied obstacle point (m, base
    /// frame); empty without a head.
    pub head: Vec<(f64, u8, [f64; 3])>,
    /// Contact flag.
    pub contact: bool,
    /// Smallest link–obstacle distance (m).
    pub min_link_dist_m: f64,
    /// Reward of the step.
    pub reward: f32,
    /// Agent that acted (1 or 2; 0 for single controllers).
    pub acting: u8,
    /// Obstacles present after the step.
    pub obstacles_present: u32,
}

/// Runs `ctrl` on every episode; per-step rows are appended to `steps` when given.
pub fn evaluate<B: Backend>(
    env: &mut ReachAvoidEnv<B>,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Controller,
) -> Result<Vec<EpisodeResult>, EnvError> {
    evaluate_recording(env, episodes, ctrl, None)
}

/// [`evaluate`] with optional per-step recording.
pub fn evaluate_recording<B: Backend>(
    env: &mut ReachAvoidEnv<B>,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Controller,
    mut steps_out: Option<&mut Vec<StepRow>>,
) -> Result<Vec<EpisodeResult>, EnvError> {
    let mut out = Vec::with_capacity(episodes.len());
    for (id, ep) in episodes.iter().enumerate() {
        let t0 = std::time::Instant::now();
        let mut obs = env.reset_to(ep.clone())?;
        let mut contact = false;
        let mut min_d = f64::INFINITY;
        let mut min_l = f64::INFINITY;
        let mut path = 0.0;
        let mut prev = env.record().tcp_m;
        let mut steps = 0;
        let mut diverged = false;
        let mut agent_steps = [0u32; 2];
        let mut d_tr_sum = 0.0;
        let mut steps_to_goal = None;
        let start = env.record().tcp_m;
        ctrl.reset();
        loop {
            let a = ctrl.act(&obs.observation);
            let acting = ctrl.acting().unwrap_or(0);
            if (1..=2).contains(&acting) {
                agent_steps[acting as usize - 1] += 1;
            }
            let s = match env.step(&a) {
                Ok(s) => s,
                Err(EnvError::Failed(_)) | Err(EnvError::InvalidAction(_)) => {
                    // A non-finite action or state marks the episode, never the whole run.
                    diverged = true;
                    break;
                }
                Err(e) => return Err(e),
            };
            steps += 1;
            let r = env.record();
            contact |= r.meas.contact;
            min_d = min_d.min(r.d_obs_truth_m);
            min_l = min_l.min(r.meas.min_link_dist_m);
            path += (0..3)
                .map(|i| (r.tcp_m[i] - prev[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            prev = r.tcp_m;
            let f = |v: [f64; 3]| v.map(|x| x as f32);
            d_tr_sum += f64::from(crate::env::reward::d_tr(
                &f(start),
                &f(ep.goal_m),
                &f(r.tcp_m),
            ));
            let dist = (0..3)
                .map(|i| (r.tcp_m[i] - ep.goal_m[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            if steps_to_goal.is_none() && dist < 0.01 {
                steps_to_goal = Some(r.t);
            }
            if let Some(rows) = steps_out.as_deref_mut() {
                rows.push(StepRow {
                    episode: id,
                    t: r.t,
                    action: a,
                    tcp_m: r.tcp_m,
                    d_obs_m: r.meas.d_obs_m,
                    d_obs_truth_m: r.d_obs_truth_m,
                    head: r
                        .head
                        .iter()
                        .map(|h| (h.range_m, h.status, h.point_m()))
                        .collect(),
                    contact: r.meas.contact,
                    min_link_dist_m: r.meas.min_link_dist_m,
                    reward: s.reward,
                    acting,
                    obstacles_present: r.meas.present as u32,
                });
            }
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        let p = env.record().tcp_m;
        let off = [0, 1, 2].map(|i| p[i] - ep.goal_m[i]);
        out.push(EpisodeResult {
            id,
            obstacle: !ep.obstacles.is_empty(),
            final_tcp_m: p,
            final_offset_m: off,
            final_error_m: (off[0] * off[0] + off[1] * off[1] + off[2] * off[2]).sqrt(),
            contact,
            min_d_obs_m: min_d,
            min_link_dist_m: min_l,
            path_length_m: path,
            steps,
            diverged,
            wall_s: t0.elapsed().as_secs_f64(),
            agent_steps,
            mean_d_tr_m: d_tr_sum / f64::from(steps.max(1)),
            steps_to_goal,
        });
    }
    Ok(out)
}

/// Generates `n` episodes with Algorithm 1 from `seed` (a fixed test set).
pub fn generate_testset(
    cfg: &EnvConfig,
    n: usize,
    seed: u64,
) -> Result<Vec<EpisodeSpec>, TestsetError> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    (0..n)
        .map(|_| env.sample_episode().map_err(TestsetError::from))
        .collect()
}

/// `set` with every obstacle moved to a new position drawn from `seed` (starts and goals kept).
pub fn redraw_testset_obstacles(
    cfg: &EnvConfig,
    set: &[EpisodeSpec],
    seed: u64,
) -> Result<Vec<EpisodeSpec>, TestsetError> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    set.iter()
        .map(|e| env.redraw_obstacles(e).map_err(TestsetError::from))
        .collect()
}

/// Why a test set could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum TestsetError {
    /// The environment could not be built.
    #[error("{0}")]
    Build(#[from] BuildError),
    /// Sampling failed.
    #[error("{0}")]
    Env(#[from] EnvError),
}
