//! Benchmark test sets: Algorithm 1's episodes kept only when the reference arm
//! ([`super::reference`]) says they are fair and, on request, that they need avoidance. Every
//! candidate Algorithm 1 draws is either kept or rejected for exactly one reason, and the
//! counts are reported beside the test set.
//!
//! The rules, in order (the first that fails names the rejection):
//! 1. an obstacle (when avoidance is required);
//! 2. the straight line runs and the goal is reachable with the fixed tool orientation;
//! 3. the arm posed at the goal touches no obstacle (wherever a moving one ends);
//! 4. the start pose is at least `appear_margin_m` from every obstacle;
//! 5. with avoidance required: the straight line touches an obstacle, first at step
//!    `min_contact_step` or later;
//! 6. the appearance step: as drawn, where the reference arm must be at least `appear_margin_m`
//!    from the obstacle; or, `sudden`, the largest step from `min_appear_step` on, before the
//!    first contact, at which it still is (then every obstacle of the episode appears there).

use serde::Serialize;
use std::collections::BTreeMap;

use super::reference::{ReferenceModel, StepClearance};
use crate::config::EnvConfig;
use crate::env::{EpisodeSpec, ReachAvoidEnv};

/// What a benchmark test set requires of its episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeFilter {
    /// Clearance (m) between the obstacle and every link of the reference arm at the
    /// obstacle's appearance step, and of the start pose.
    pub appear_margin_m: f64,
    /// Keep only episodes in which the straight line touches an obstacle.
    pub require_avoidance: bool,
    /// Earliest step of the straight line's first contact (a contact within a step or two of
    /// the start leaves no room to avoid).
    pub min_contact_step: u32,
    /// The obstacle appears mid-path: at the largest step at which the reference arm is still
    /// `appear_margin_m` away.
    pub sudden: bool,
    /// Earliest appearance step of a sudden obstacle.
    pub min_appear_step: u32,
}

impl Default for EpisodeFilter {
    fn default() -> Self {
        Self {
            appear_margin_m: 0.10,
            require_avoidance: false,
            min_contact_step: 3,
            sudden: false,
            min_appear_step: 2,
        }
    }
}

/// Why a candidate was rejected (one reason per candidate).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Rejection {
    /// Avoidance is required but the episode has no obstacle.
    NoObstacle,
    /// The straight line could not be run, or the goal pose has no IK solution.
    Unreachable,
    /// The arm posed at the goal touches an obstacle: no controller can end clear.
    GoalPoseTouches,
    /// The start pose is closer to an obstacle than the margin.
    StartTooClose,
    /// The straight line never touches an obstacle.
    LineClear,
    /// The straight line touches before `min_contact_step`.
    ContactTooEarly,
    /// The reference arm is within the margin at the appearance step (or, sudden, at every
    /// step from `min_appear_step` to the first contact).
    NoFairAppearance,
}

impl Rejection {
    /// The name used in the draw report.
    pub fn name(self) -> &'static str {
        match self {
            Self::NoObstacle => "no_obstacle",
            Self::Unreachable => "unreachable",
            Self::GoalPoseTouches => "goal_pose_touches_obstacle",
            Self::StartTooClose => "start_within_margin",
            Self::LineClear => "straight_line_does_not_touch",
            Self::ContactTooEarly => "straight_line_touches_too_early",
            Self::NoFairAppearance => "no_appearance_step_with_margin",
        }
    }
}

/// How a filtered test set was drawn: written beside it as `<name>.draws.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawReport {
    /// Generator seed.
    pub seed: u64,
    /// The rules applied.
    pub filter: EpisodeFilter,
    /// Episodes Algorithm 1 drew.
    pub candidates: usize,
    /// Episodes kept.
    pub kept: usize,
    /// Episodes rejected (`candidates − kept`).
    pub rejected: usize,
    /// Rejections per reason; they add up to `rejected`.
    pub reasons: BTreeMap<String, usize>,
}

/// Checks one candidate against the rules; returns it with its appearance step fixed.
pub fn admit(
    reference: &mut ReferenceModel,
    filter: &EpisodeFilter,
    ep: &EpisodeSpec,
) -> Result<EpisodeSpec, Rejection> {
    if ep.obstacles.is_empty() {
        return if filter.require_avoidance {
            Err(Rejection::NoObstacle)
        } else {
            Ok(ep.clone())
        };
    }
    let arm = reference.arm(ep).map_err(|_| Rejection::Unreachable)?;
    let goal_pose = arm.goal_pose.as_ref().ok_or(Rejection::Unreachable)?;
    let end = reference.max_steps();
    if reference.clearance(goal_pose, &ep.obstacles, end).contact {
        return Err(Rejection::GoalPoseTouches);
    }
    let clear: Vec<StepClearance> = reference.along(&arm, &ep.obstacles);
    let fair = |t: usize| clear[t].clearance_m >= filter.appear_margin_m;
    if !fair(0) {
        return Err(Rejection::StartTooClose);
    }
    let first_contact = clear.iter().position(|c| c.contact);
    if filter.require_avoidance {
        match first_contact {
            None => return Err(Rejection::LineClear),
            Some(c) if (c as u32) < filter.min_contact_step => {
                return Err(Rejection::ContactTooEarly)
            }
            Some(_) => {}
        }
    }
    let mut out = ep.clone();
    if filter.sudden {
        let until = first_contact.unwrap_or(clear.len());
        let from = filter.min_appear_step as usize;
        let k = (from..until)
            .rev()
            .find(|&t| fair(t))
            .ok_or(Rejection::NoFairAppearance)?;
        for o in &mut out.obstacles {
            o.appear_step = k as u32;
        }
    } else {
        for o in &ep.obstacles {
            let k = (o.appear_step as usize).min(clear.len() - 1);
            if !fair(k) {
                return Err(Rejection::NoFairAppearance);
            }
        }
    }
    Ok(out)
}

/// Errors of drawing episodes (a test set, a filtered benchmark draw).
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    /// The environment could not be built.
    #[error(transparent)]
    Build(#[from] crate::config::BuildError),
    /// Sampling failed.
    #[error(transparent)]
    Env(#[from] agents::EnvError),
}

/// Draws episodes with Algorithm 1 from `seed` until `n` pass the filter.
pub fn generate(
    cfg: &EnvConfig,
    n: usize,
    seed: u64,
    filter: &EpisodeFilter,
) -> Result<(Vec<EpisodeSpec>, DrawReport), DrawError> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    let mut reference = ReferenceModel::new(cfg)?;
    let mut kept = Vec::with_capacity(n);
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    let mut candidates = 0;
    // A generous bound: a filter that keeps almost nothing is a configuration error, not a
    // loop that never ends.
    let limit = 1000 * n.max(1);
    while kept.len() < n {
        if candidates >= limit {
            return Err(DrawError::Env(agents::EnvError::Failed(format!(
                "only {} of {n} episodes passed the filter in {candidates} candidates \
                     ({reasons:?}); relax the filter or the episode rules",
                kept.len()
            ))));
        }
        let ep = env.sample_episode()?;
        candidates += 1;
        match admit(&mut reference, filter, &ep) {
            Ok(e) => kept.push(e),
            Err(r) => *reasons.entry(r.name().to_string()).or_default() += 1,
        }
    }
    let report = DrawReport {
        seed,
        filter: *filter,
        candidates,
        kept: kept.len(),
        rejected: candidates - kept.len(),
        reasons,
    };
    Ok((kept, report))
}

/// How an agent's training episodes are drawn (its `train_episodes`): from a mixture of episode
/// rules, and a share of them by the benchmark's own rules with avoidance required (the
/// straight line would touch). On the walking person only about 1 in 20 of Algorithm 1's
/// episodes puts the person in the arm's way, so without the share the avoider meets the case
/// it is for a few dozen times in 5 × 10⁴ steps; without the mixture it meets one kind of
/// obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TrainEpisodes {
    /// Share of training episodes (0–1) kept only when the straight line touches an obstacle,
    /// first at step 3 or later, with the start 0.10 m clear (the `--require-avoidance` rules).
    pub require_avoidance: f64,
    /// Further episode rules to draw from beside the agent's own `env.episode` (weight 1): each
    /// episode picks one rule set with probability proportional to its weight. Each entry's
    /// `episode` table is merged onto the agent's `env.episode` when the scenario loads.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub mix: Vec<EpisodeMix>,
}

/// One further set of episode rules of a training mixture.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeMix {
    /// Relative weight (> 0; the agent's own rules weigh 1).
    pub weight: f64,
    /// The episode rules (the agent's `env.episode` with this entry's fields merged on top).
    #[serde(default)]
    pub episode: crate::config::EpisodeConfig,
}

impl TrainEpisodes {
    /// Whether every episode is drawn as Algorithm 1 draws it from the agent's own rules.
    pub fn is_plain(&self) -> bool {
        self.require_avoidance == 0.0 && self.mix.is_empty()
    }

    /// `Err((field, expected))` for a share outside [0, 1] or a weight that is not positive.
    pub fn validate(&self) -> Result<(), (String, &'static str)> {
        if !(0.0..=1.0).contains(&self.require_avoidance) {
            return Err(("require_avoidance".into(), "a share in [0, 1]"));
        }
        for (j, m) in self.mix.iter().enumerate() {
            if !(m.weight > 0.0 && m.weight.is_finite()) {
                return Err((format!("mix[{j}].weight"), "a positive finite weight"));
            }
        }
        Ok(())
    }
}

/// A training environment whose episodes follow [`TrainEpisodes`]: one simulated environment
/// per set of episode rules (the same robot, observation and reward), each episode drawn from
/// one of them and filtered by [`admit`] where required. Steps go to the environment that
/// drew the running episode.
pub struct FilteredEnv {
    envs: Vec<ReachAvoidEnv>,
    weights: Vec<f64>,
    current: usize,
    reference: ReferenceModel,
    share: f64,
    filter: EpisodeFilter,
    rng: rand_chacha::ChaCha8Rng,
}

impl FilteredEnv {
    /// Wraps `inner` (whose configuration gives the agent's own episode rules) with `rules`,
    /// building an environment per mixture entry around the same robot.
    pub fn new(
        inner: ReachAvoidEnv,
        rules: &TrainEpisodes,
    ) -> Result<Self, crate::config::BuildError> {
        use rand::SeedableRng;
        let reference = ReferenceModel::new(inner.config())?;
        let mut envs = Vec::with_capacity(1 + rules.mix.len());
        let mut weights = vec![1.0];
        for m in &rules.mix {
            let mut cfg = inner.config().clone();
            cfg.episode = m.episode.clone();
            envs.push(ReachAvoidEnv::with_model(cfg, inner.model().clone(), 0)?);
            weights.push(m.weight);
        }
        envs.insert(0, inner);
        Ok(Self {
            envs,
            weights,
            current: 0,
            reference,
            share: rules.require_avoidance,
            filter: EpisodeFilter {
                require_avoidance: true,
                ..EpisodeFilter::default()
            },
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(0),
        })
    }

    /// The running episode's specification.
    pub fn episode(&self) -> Option<&EpisodeSpec> {
        self.envs[self.current].episode()
    }
}

/// Candidates tried for one filtered episode before the draw counts as a configuration error.
const MAX_CANDIDATES: usize = 10_000;

impl agents::GoalEnv for FilteredEnv {
    fn spec(&self) -> agents::EnvSpec {
        self.envs[0].spec()
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<agents::GoalObs, agents::EnvError> {
        use rand::{Rng, SeedableRng};
        if let Some(s) = seed {
            // The mixture's and the share's draws get their own stream, and the agent's own
            // rules keep the seed itself, so with neither the episodes are the plain
            // environment's.
            self.rng = rand_chacha::ChaCha8Rng::seed_from_u64(s ^ 0x9e37_79b9_7f4a_7c15);
            for (i, e) in self.envs.iter_mut().enumerate() {
                e.reseed(s.wrapping_add((i as u64).wrapping_mul(0x2545_f491_4f6c_dd1d)))?;
            }
        }
        if self.envs.len() > 1 {
            let total: f64 = self.weights.iter().sum();
            let mut u = self.rng.random::<f64>() * total;
            self.current = self.weights.len() - 1;
            for (i, w) in self.weights.iter().enumerate() {
                if u < *w {
                    self.current = i;
                    break;
                }
                u -= w;
            }
        }
        let env = &mut self.envs[self.current];
        if self.share == 0.0 || self.rng.random::<f64>() >= self.share {
            return env.reset(None);
        }
        for _ in 0..MAX_CANDIDATES {
            let ep = env.sample_episode()?;
            if let Ok(ep) = admit(&mut self.reference, &self.filter, &ep) {
                return env.reset_to(ep);
            }
        }
        Err(agents::EnvError::Failed(format!(
            "train_episodes.require_avoidance: no episode of {MAX_CANDIDATES} candidates needs \
             avoidance under these episode rules"
        )))
    }

    fn step(&mut self, action: &[f32]) -> Result<agents::StepResult, agents::EnvError> {
        self.envs[self.current].step(action)
    }

    fn compute_reward(
        &self,
        achieved: &[f32],
        desired: &[f32],
        info: &[f32],
        out: &mut [f32],
    ) -> Result<(), agents::EnvError> {
        self.envs[0].compute_reward(achieved, desired, info, out)
    }

    fn compute_terminated(
        &self,
        achieved: &[f32],
        desired: &[f32],
        info: &[f32],
        out: &mut [bool],
    ) -> Result<(), agents::EnvError> {
        self.envs[0].compute_terminated(achieved, desired, info, out)
    }
}
