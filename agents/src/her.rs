//! Replay buffer with Hindsight Experience Replay (Andrychowicz et al. 2017; paper §2.2.2 and
//! Algorithm 1 lines 18–24), relabelling at sample time.
//!
//! A ring of transitions with per-slot episode bookkeeping (start, length). A slot is sampleable
//! only once its episode has ended, and when the ring overwrites the first slot of an old
//! episode, the rest of that episode is invalidated too, so a relabelled goal can never come from
//! a different episode that happens to occupy the same slots.
//!
//! The paper's modification of HER: besides `(s_t‖g, a_t, r_t, s_{t+1}‖g)` every transition
//! stores goal-independent info columns (`d_obs ‖ c`, and for the trajectory reward the episode
//! start), and relabelled rewards **and** termination flags are recomputed from them by the
//! environment's batched `compute_reward` / `compute_terminated`.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::ddpg::Batch;
use crate::env::{EnvError, EnvSpec, GoalEnv};

/// Where relabelled goals come from (all from the same episode, as next-achieved goals).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GoalStrategy {
    /// Achieved at a uniformly drawn step `j ∈ [t, T)` of the same episode: the transition's own
    /// next achieved goal is included (Stable-Baselines3's convention).
    #[default]
    Future,
    /// Achieved at the last step of the episode.
    Final,
    /// Achieved at a uniformly drawn step of the episode.
    Episode,
}

/// HER settings; defaults are the paper's Table A1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HerConfig {
    /// Transitions kept (Table A1: 100,000).
    pub buffer_size: usize,
    /// Relabelled goals per real one, k (Table A1: 8): a fraction k/(k+1) of each batch is
    /// relabelled; 0 disables HER.
    pub n_sampled_goal: usize,
    /// Goal selection strategy (Table A1: future).
    pub strategy: GoalStrategy,
}

impl Default for HerConfig {
    fn default() -> Self {
        Self {
            buffer_size: 100_000,
            n_sampled_goal: 8,
            strategy: GoalStrategy::Future,
        }
    }
}

/// One transition as the training loop hands it to the buffer.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    /// Policy input `s_t ‖ g`.
    pub input: &'a [f32],
    /// Action taken.
    pub action: &'a [f32],
    /// Reward received.
    pub reward: f32,
    /// Policy input `s_{t+1} ‖ g`.
    pub next_input: &'a [f32],
    /// Goal achieved after the action.
    pub next_achieved: &'a [f32],
    /// Info columns of the transition.
    pub info: &'a [f32],
    /// Whether the task terminated.
    pub terminated: bool,
}

/// The ring buffer.
#[derive(Debug, Clone)]
pub struct HerBuffer {
    cfg: HerConfig,
    in_dim: usize,
    act_dim: usize,
    goal_dim: usize,
    info_dim: usize,
    goal_offset: usize,
    goal_delta: Option<crate::env::GoalDelta>,
    input: Vec<f32>,
    next_input: Vec<f32>,
    action: Vec<f32>,
    next_achieved: Vec<f32>,
    info: Vec<f32>,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    ep_start: Vec<usize>,
    ep_len: Vec<usize>,
    pos: usize,
    size: usize,
    cur_start: usize,
    cur_len: usize,
    // Sampling scratch.
    achieved: Vec<f32>,
    desired: Vec<f32>,
    infos: Vec<f32>,
    term: Vec<bool>,
}

/// Errors of the buffer.
#[derive(Debug, thiserror::Error)]
pub enum BufferError {
    /// Sampling before any episode was completed.
    #[error("no completed episode in the replay buffer yet")]
    Empty,
    /// An episode would be longer than the buffer.
    #[error("an episode of {0} steps does not fit in a buffer of {1}")]
    EpisodeTooLong(usize, usize),
    /// A transition has the wrong vector lengths.
    #[error("transition shape: {0}")]
    Shape(String),
    /// The environment rejected the relabelled batch.
    #[error(transparent)]
    Env(#[from] EnvError),
}

impl HerBuffer {
    /// An empty buffer for an environment of this spec. The policy input is the observation
    /// when the spec embeds the goal in it, else observation ‖ goal.
    pub fn new(cfg: HerConfig, spec: &EnvSpec) -> Self {
        let (in_dim, goal_offset) = policy_input_layout(spec);
        let n = cfg.buffer_size.max(1);
        Self {
            cfg,
            in_dim,
            act_dim: spec.action_dim,
            goal_dim: spec.goal_dim,
            info_dim: spec.info_dim(),
            goal_offset,
            goal_delta: spec.desired_goal_offset.and(spec.goal_delta),
            input: vec![0.0; n * in_dim],
            next_input: vec![0.0; n * in_dim],
            action: vec![0.0; n * spec.action_dim],
            next_achieved: vec![0.0; n * spec.goal_dim],
            info: vec![0.0; n * spec.info_dim()],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            ep_start: vec![0; n],
            ep_len: vec![0; n],
            pos: 0,
            size: 0,
            cur_start: 0,
            cur_len: 0,
            achieved: Vec::new(),
            desired: Vec::new(),
            infos: Vec::new(),
            term: Vec::new(),
        }
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.ep_len.len()
    }

    /// Slots written so far (at most the capacity).
    pub fn len(&self) -> usize {
        self.size
    }

    /// Whether nothing was written yet.
    pub fn is_empty(&self) -> bool {
        self.size == 0
    }

    /// Slots that can be sampled now (completed, not invalidated).
    pub fn sampleable(&self) -> usize {
        self.ep_len[..self.size].iter().filter(|l| **l > 0).count()
    }

    /// Episode (start slot, length) of `slot`; length 0 when not sampleable.
    pub fn episode_of(&self, slot: usize) -> (usize, usize) {
        (self.ep_start[slot], self.ep_len[slot])
    }

    /// Appends a transition of the running episode.
    pub fn add(&mut self, t: Transition<'_>) -> Result<(), BufferError> {
        let (i, a, g, f) = (self.in_dim, self.act_dim, self.goal_dim, self.info_dim);
        if t.input.len() != i
            || t.next_input.len() != i
            || t.action.len() != a
            || t.next_achieved.len() != g
            || t.info.len() != f
        {
            return Err(BufferError::Shape(format!(
                "expected input {i}, action {a}, achieved {g}, info {f}; found {}, {}, {}, {}",
                t.input.len(),
                t.action.len(),
                t.next_achieved.len(),
                t.info.len()
            )));
        }
        let cap = self.capacity();
        if self.cur_len + 1 >= cap {
            return Err(BufferError::EpisodeTooLong(self.cur_len + 1, cap));
        }
        let p = self.pos;
        // Overwriting the first remaining slot of an old episode invalidates all of it.
        if self.ep_len[p] > 0 {
            let (start, len) = (self.ep_start[p], self.ep_len[p]);
            let end = start + len;
            let mut s = p;
            while (s + cap - start) % cap < end - start {
                self.ep_len[s] = 0;
                s = (s + 1) % cap;
                if s == p {
                    break;
                }
            }
        }
        if self.cur_len == 0 {
            self.cur_start = p;
        }
        self.input[p * i..(p + 1) * i].copy_from_slice(t.input);
        self.next_input[p * i..(p + 1) * i].copy_from_slice(t.next_input);
        self.action[p * a..(p + 1) * a].copy_from_slice(t.action);
        self.next_achieved[p * g..(p + 1) * g].copy_from_slice(t.next_achieved);
        self.info[p * f..(p + 1) * f].copy_from_slice(t.info);
        self.reward[p] = t.reward;
        self.terminated[p] = t.terminated;
        self.ep_start[p] = self.cur_start;
        self.ep_len[p] = 0; // not sampleable until the episode ends
        self.cur_len += 1;
        self.pos = (p + 1) % cap;
        self.size = (self.size + 1).min(cap);
        Ok(())
    }

    /// Closes the running episode: its transitions become sampleable.
    pub fn end_episode(&mut self) {
        let cap = self.capacity();
        for j in 0..self.cur_len {
            let s = (self.cur_start + j) % cap;
            self.ep_start[s] = self.cur_start;
            self.ep_len[s] = self.cur_len;
        }
        self.cur_len = 0;
    }

    fn random_valid_slot(&self, rng: &mut impl Rng) -> Option<usize> {
        for _ in 0..64 {
            let s = rng.random_range(0..self.size);
            if self.ep_len[s] > 0 {
                return Some(s);
            }
        }
        // Mostly-invalid buffer (just after start-up): draw among the valid slots exactly.
        let valid = self.sampleable();
        if valid == 0 {
            return None;
        }
        let k = rng.random_range(0..valid);
        (0..self.size).filter(|s| self.ep_len[*s] > 0).nth(k)
    }

    /// Samples `n` transitions into `out`; a fraction k/(k+1) gets a relabelled goal (the first
    /// ⌊n·k/(k+1)⌉ rows). Rewards and termination of the whole batch are recomputed by the
    /// environment in one batched call each.
    pub fn sample<E: GoalEnv + ?Sized>(
        &mut self,
        n: usize,
        env: &E,
        rng: &mut impl Rng,
        out: &mut Batch,
    ) -> Result<(), BufferError> {
        let (i, a, g, f) = (self.in_dim, self.act_dim, self.goal_dim, self.info_dim);
        let cap = self.capacity();
        let k = self.cfg.n_sampled_goal;
        let n_her = ((n * k) as f64 / (k + 1) as f64).round() as usize;
        out.len = n;
        for v in [&mut out.obs, &mut out.next_obs] {
            v.clear();
            v.reserve(n * i);
        }
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        self.achieved.clear();
        self.desired.clear();
        self.infos.clear();
        for row in 0..n {
            let s = self.random_valid_slot(rng).ok_or(BufferError::Empty)?;
            out.obs.extend_from_slice(&self.input[s * i..(s + 1) * i]);
            out.next_obs
                .extend_from_slice(&self.next_input[s * i..(s + 1) * i]);
            out.actions
                .extend_from_slice(&self.action[s * a..(s + 1) * a]);
            self.achieved
                .extend_from_slice(&self.next_achieved[s * g..(s + 1) * g]);
            self.infos.extend_from_slice(&self.info[s * f..(s + 1) * f]);
            if row < n_her {
                let (start, len) = (self.ep_start[s], self.ep_len[s]);
                let t = (s + cap - start) % cap;
                let j = match self.cfg.strategy {
                    GoalStrategy::Future => rng.random_range(t..len),
                    GoalStrategy::Final => len - 1,
                    GoalStrategy::Episode => rng.random_range(0..len),
                };
                let gs = (start + j) % cap;
                let goal = &self.next_achieved[gs * g..(gs + 1) * g];
                self.desired.extend_from_slice(goal);
                let o = self.goal_offset;
                for v in [&mut out.obs, &mut out.next_obs] {
                    let x = &mut v[row * i..(row + 1) * i];
                    x[o..o + g].copy_from_slice(goal);
                    if let Some(d) = self.goal_delta {
                        for k in 0..g {
                            x[d.delta_offset + k] = (goal[k] - x[d.achieved_offset + k]) * d.scale;
                        }
                    }
                }
            } else {
                let o = self.goal_offset;
                self.desired
                    .extend_from_slice(&self.input[s * i + o..s * i + o + g]);
            }
        }
        out.rewards.resize(n, 0.0);
        env.compute_reward(&self.achieved, &self.desired, &self.infos, &mut out.rewards)?;
        self.term.clear();
        self.term.resize(n, false);
        env.compute_terminated(&self.achieved, &self.desired, &self.infos, &mut self.term)?;
        out.terminated
            .extend(self.term.iter().map(|t| if *t { 1.0 } else { 0.0 }));
        Ok(())
    }

    /// The stored (original) reward of a slot.
    pub fn stored_reward(&self, slot: usize) -> f32 {
        self.reward[slot]
    }

    /// The next achieved goal stored in a slot.
    pub fn next_achieved(&self, slot: usize) -> &[f32] {
        &self.next_achieved[slot * self.goal_dim..(slot + 1) * self.goal_dim]
    }
}

/// `(policy input width, offset of the desired goal in it)` for an environment spec.
pub fn policy_input_layout(spec: &EnvSpec) -> (usize, usize) {
    match spec.desired_goal_offset {
        Some(o) => (spec.obs_dim, o),
        None => (spec.obs_dim + spec.goal_dim, spec.obs_dim),
    }
}

/// Builds the policy input from an observation.
pub fn policy_input(spec: &EnvSpec, obs: &crate::env::GoalObs, out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(&obs.observation);
    if spec.desired_goal_offset.is_none() {
        out.extend_from_slice(&obs.desired_goal);
    }
}
