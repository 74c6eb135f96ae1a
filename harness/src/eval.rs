//! Evaluation of a controller on fixed episodes, and test-set generation. Until the learned
//! agents land, the controllers here are scripted baselines.

use agents::{EnvError, GoalEnv};
use serde::Serialize;

use crate::env::config::EnvConfig;
use crate::env::{BuildError, EpisodeSpec, ReachAvoidEnv};

/// Anything that maps an observation to an action in [-1, 1]³.
pub trait Controller {
    /// Chooses the action for observation `obs` (the environment's 11 values).
    fn act(&mut self, obs: &[f32]) -> [f32; 3];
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
pub struct LearnedPolicy {
    actor: agents::nn::Mlp,
    tape: agents::nn::Tape,
}

impl LearnedPolicy {
    /// Wraps an actor network (input 11, output 3).
    pub fn new(actor: agents::nn::Mlp) -> Self {
        Self {
            actor,
            tape: Default::default(),
        }
    }
}

impl Controller for LearnedPolicy {
    fn act(&mut self, obs: &[f32]) -> [f32; 3] {
        self.actor.forward(obs, 1, &mut self.tape);
        let o = self.tape.output();
        [o[0], o[1], o[2]]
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
    /// Smallest TCP–obstacle distance during the episode (m).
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
    /// Ground-truth `d_obs` (m).
    pub d_obs_m: f64,
    /// Contact flag.
    pub contact: bool,
    /// Smallest link–obstacle distance (m).
    pub min_link_dist_m: f64,
    /// Reward of the step.
    pub reward: f32,
}

/// Runs `ctrl` on every episode; per-step rows are appended to `steps` when given.
pub fn evaluate(
    env: &mut ReachAvoidEnv,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Controller,
) -> Result<Vec<EpisodeResult>, EnvError> {
    evaluate_recording(env, episodes, ctrl, None)
}

/// [`evaluate`] with optional per-step recording.
pub fn evaluate_recording(
    env: &mut ReachAvoidEnv,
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
        loop {
            let a = ctrl.act(&obs.observation);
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
            min_d = min_d.min(r.meas.d_obs_m);
            min_l = min_l.min(r.meas.min_link_dist_m);
            path += (0..3)
                .map(|i| (r.tcp_m[i] - prev[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            prev = r.tcp_m;
            if let Some(rows) = steps_out.as_deref_mut() {
                rows.push(StepRow {
                    episode: id,
                    t: r.t,
                    action: a,
                    tcp_m: r.tcp_m,
                    d_obs_m: r.meas.d_obs_m,
                    contact: r.meas.contact,
                    min_link_dist_m: r.meas.min_link_dist_m,
                    reward: s.reward,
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
