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

/// Outcome of one evaluation episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeResult {
    /// Index in the episode list.
    pub id: usize,
    /// Whether an obstacle was part of the episode.
    pub obstacle: bool,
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
}

/// Runs `ctrl` on every episode.
pub fn evaluate(
    env: &mut ReachAvoidEnv,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Controller,
) -> Result<Vec<EpisodeResult>, EnvError> {
    let mut out = Vec::with_capacity(episodes.len());
    for (id, ep) in episodes.iter().enumerate() {
        let mut obs = env.reset_to(ep.clone())?;
        let mut contact = false;
        let mut min_d = f64::INFINITY;
        let mut min_l = f64::INFINITY;
        let mut path = 0.0;
        let mut prev = env.record().tcp_m;
        let mut steps = 0;
        loop {
            let a = ctrl.act(&obs.observation);
            let s = env.step(&a)?;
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
            final_offset_m: off,
            final_error_m: (off[0] * off[0] + off[1] * off[1] + off[2] * off[2]).sqrt(),
            contact,
            min_d_obs_m: min_d,
            min_link_dist_m: min_l,
            path_length_m: path,
            steps,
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
