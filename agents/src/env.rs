//! The goal-conditioned environment interface, batch-first, in the spirit of
//! Gymnasium-Robotics' `GoalEnv`.
//!
//! Batches are row-major flat slices: `achieved` and `desired` are `[B, goal_dim]`, `info` is
//! `[B, info_dim]`. The info columns hold the goal-independent, per-transition quantities that a
//! reward needs besides the two goals (for the reach-avoid task: obstacle distance, contact, the
//! episode's start point), so that hindsight relabelling can recompute rewards **and**
//! termination for a new goal. The invariant every implementation must keep:
//! `step().reward == compute_reward(achieved_goal, desired_goal, info)` for the returned values.

/// Shapes of an environment's vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Length of `GoalObs::observation`.
    pub obs_dim: usize,
    /// Length of achieved and desired goals.
    pub goal_dim: usize,
    /// Length of an action; every action component lies in [-1, 1].
    pub action_dim: usize,
    /// Names of the info columns, in order.
    pub info_names: Vec<&'static str>,
    /// Where the desired goal sits inside `GoalObs::observation` (the policy input is then the
    /// observation itself, and relabelling overwrites those entries); `None` when the
    /// observation does not contain it and the policy input is observation ‖ desired goal.
    pub desired_goal_offset: Option<usize>,
    /// Observation entries derived from the desired goal, which relabelling must recompute
    /// (only used when `desired_goal_offset` is set); `None` when there are none.
    pub goal_delta: Option<GoalDelta>,
}

/// The observation holds `(desired − achieved) · scale` at `delta_offset`, with the achieved goal
/// at `achieved_offset` (both inside the observation). Goal-relative inputs let a network read
/// millimetre offsets directly instead of as a difference of two nearly equal inputs; HER
/// relabelling recomputes them for the new goal so that they never contradict it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalDelta {
    /// Offset of the achieved goal in the observation.
    pub achieved_offset: usize,
    /// Offset of the `goal_dim` delta entries in the observation.
    pub delta_offset: usize,
    /// Factor applied to `desired − achieved`.
    pub scale: f32,
}

impl EnvSpec {
    /// Number of info columns.
    pub fn info_dim(&self) -> usize {
        self.info_names.len()
    }
}

/// A goal-conditioned observation.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalObs {
    /// The full observation the policy sees (already containing the desired goal if the
    /// environment defines it so).
    pub observation: Vec<f32>,
    /// The goal actually achieved now.
    pub achieved_goal: Vec<f32>,
    /// The goal to reach.
    pub desired_goal: Vec<f32>,
}

/// What one step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// Observation after the action.
    pub obs: GoalObs,
    /// Reward of the transition.
    pub reward: f32,
    /// The task ended (bootstrapping stops).
    pub terminated: bool,
    /// The time limit was hit (bootstrapping continues).
    pub truncated: bool,
    /// Info columns of the transition (length `info_dim`).
    pub info: Vec<f32>,
}

/// Errors an environment reports instead of propagating bad values.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// An action had the wrong length or a non-finite component.
    #[error("invalid action: {0}")]
    InvalidAction(String),
    /// A batch had inconsistent lengths.
    #[error("batch shape: {0}")]
    Shape(String),
    /// `step` was called before `reset` or after the episode ended.
    #[error("episode not running: {0}")]
    NotRunning(String),
    /// The environment could not build an episode or its simulation failed.
    #[error("environment: {0}")]
    Failed(String),
    /// Whatever moves the arm (a robot controller, a driver process) stopped with a fault;
    /// the run must stop, not go on to the next episode.
    #[error("backend fault: {0}")]
    Fault(String),
}

/// A goal-conditioned environment with batched reward and termination.
pub trait GoalEnv {
    /// Vector shapes.
    fn spec(&self) -> EnvSpec;

    /// Starts a new episode; `Some(seed)` reseeds the environment's episode generator first.
    fn reset(&mut self, seed: Option<u64>) -> Result<GoalObs, EnvError>;

    /// Applies one action (length `action_dim`, components in [-1, 1]).
    fn step(&mut self, action: &[f32]) -> Result<StepResult, EnvError>;

    /// Rewards of a batch, written into `out` (length B).
    fn compute_reward(
        &self,
        achieved: &[f32],
        desired: &[f32],
        info: &[f32],
        out: &mut [f32],
    ) -> Result<(), EnvError>;

    /// Termination flags of a batch, written into `out` (length B).
    fn compute_terminated(
        &self,
        achieved: &[f32],
        desired: &[f32],
        info: &[f32],
        out: &mut [bool],
    ) -> Result<(), EnvError>;
}

/// Checks the lengths of a batch against `spec` and returns B.
pub fn check_batch(
    spec: &EnvSpec,
    achieved: &[f32],
    desired: &[f32],
    info: &[f32],
    out_len: usize,
) -> Result<usize, EnvError> {
    let b = out_len;
    let g = spec.goal_dim;
    let i = spec.info_dim();
    if achieved.len() != b * g || desired.len() != b * g || info.len() != b * i {
        return Err(EnvError::Shape(format!(
            "B = {b}: expected achieved {}, desired {}, info {} values; found {}, {}, {}",
            b * g,
            b * g,
            b * i,
            achieved.len(),
            desired.len(),
            info.len()
        )));
    }
    Ok(b)
}
