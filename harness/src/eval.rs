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

/// Prefix of `eval.controllers` entries that run inside the shield ([`Shielded`]).
pub const SHIELDED_PREFIX: &str = "shielded:";

/// Settings of the approach limit wrapped round a controller by `shielded:<controller>` (the
/// `[shield]` table of a scenario). It is a safety filter, not part of the paper: each step, the
/// part of the action that moves the TCP towards the nearest obstacle (direction n, from the
/// observation's obstacle vector) is cut so that the arm closes at most `gain` × (estimated
/// clearance − `margin_m`) per step, less what the obstacle itself closes; moving sideways or
/// away is never limited. The clearance estimate is `d_obs` minus what arm and obstacle closed
/// over the last `lag_steps` control periods (a sensor-head reading is one period old). A
/// discrete control-barrier condition on the clearance: h_{k+1} ≥ (1 − gain) h_k.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShieldConfig {
    /// Clearance (m) the filter lets the arm approach to, at a vanishing speed.
    pub margin_m: f64,
    /// Share of the clearance above the margin the arm may close per step, in (0, 1].
    pub gain: f64,
    /// How many control periods old `d_obs` may be (≥ 0; 1 for the sensor head's frame latency).
    pub lag_steps: f64,
    /// Also make room for an approaching obstacle: the part of the last step's drop in `d_obs`
    /// that the arm did not cause is taken as the obstacle's approach, subtracted from the
    /// allowance (which may then push the arm away) and assumed to go on over the lag.
    pub obstacle_motion: bool,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self {
            margin_m: 0.03,
            gain: 0.5,
            lag_steps: 1.0,
            obstacle_motion: true,
        }
    }
}

impl ShieldConfig {
    /// Whether these are the defaults (then not written into frozen configurations).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// The approach limit of [`ShieldConfig`] round any controller.
pub struct Shielded {
    inner: Box<dyn Controller>,
    cfg: ShieldConfig,
    /// Offset of the TCP → obstacle vector (m) in the observation.
    vec_index: usize,
    /// The environment's `max_step_m` (m per unit action).
    max_step_m: f64,
    /// The environment's control period (s).
    control_dt_s: f64,
    /// `d_obs` at the previous step of the episode (m).
    prev_d_obs: Option<f64>,
}

impl Shielded {
    /// Wraps `inner`; `vec_index` is where the observation's obstacle vector starts.
    pub fn new(
        inner: Box<dyn Controller>,
        cfg: ShieldConfig,
        vec_index: usize,
        max_step_m: f64,
        control_dt_s: f64,
    ) -> Self {
        Self {
            inner,
            cfg,
            vec_index,
            max_step_m,
            control_dt_s,
            prev_d_obs: None,
        }
    }
}

impl Controller for Shielded {
    fn act(&mut self, obs: &[f32]) -> [f32; 3] {
        let mut a = self.inner.act(obs);
        let v: [f64; 3] = [0, 1, 2].map(|i| f64::from(obs[self.vec_index + i]));
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm < 1e-9 {
            self.prev_d_obs = None;
            return a; // no obstacle in sight
        }
        let n = v.map(|x| x / norm);
        let dot = |u: [f64; 3]| u[0] * n[0] + u[1] * n[1] + u[2] * n[2];
        // Velocity (entries 3–5, m/s): what the arm closed since the reading was taken.
        let vel = [3, 4, 5].map(|i| f64::from(obs[i]));
        let arm_m = dot(vel).max(0.0) * self.control_dt_s;
        let d = f64::from(obs[OBS_D_OBS]);
        // What `d_obs` lost over the last step beyond the arm's own closing: the obstacle's
        // approach (a walking person), which the arm must also make room for.
        let obstacle_m = match self.prev_d_obs {
            // At most one full arm step: a reading that jumps (a new obstacle, another sensor
            // taking over) is not a fast obstacle.
            Some(p) if self.cfg.obstacle_motion => (p - d - arm_m).clamp(0.0, self.max_step_m),
            _ => 0.0,
        };
        self.prev_d_obs = Some(d);
        let clearance = d - (arm_m + obstacle_m) * self.cfg.lag_steps;
        let allowed_m = (self.cfg.gain * (clearance - self.cfg.margin_m)).max(0.0) - obstacle_m;
        let toward_m = dot(a.map(f64::from)) * self.max_step_m;
        if toward_m > allowed_m {
            // Remove the excess along n only; the sideways part is the policy's detour.
            let cut = (toward_m - allowed_m) / self.max_step_m;
            for (ai, ni) in a.iter_mut().zip(n) {
                *ai = (f64::from(*ai) - cut * ni).clamp(-1.0, 1.0) as f32;
            }
            // Clamping to the action box can give some approach back: then shrink the whole
            // action, which keeps it in the box and scales the approach linearly. (A required
            // retreat the box cannot fully give is left at what the box allows.)
            let toward_m = dot(a.map(f64::from)) * self.max_step_m;
            if allowed_m >= 0.0 && toward_m > allowed_m + 1e-12 {
                let k = (allowed_m / toward_m) as f32; // in [0, 1): toward_m > allowed_m ≥ 0
                a = a.map(|x| x * k);
            }
        }
        a
    }

    fn reset(&mut self) {
        self.prev_d_obs = None;
        self.inner.reset();
    }

    fn acting(&self) -> Option<u8> {
        self.inner.acting()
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Always the same action.
    struct Fixed([f32; 3]);
    impl Controller for Fixed {
        fn act(&mut self, _: &[f32]) -> [f32; 3] {
            self.0
        }
    }

    const STEP: f64 = 0.05;
    const DT: f64 = 1.0 / 15.0;

    /// An observation with `d_obs`, TCP velocity `vel` (m/s) and obstacle vector `vec` (m) at
    /// offset 11.
    fn obs(d_obs: f32, vel: [f32; 3], vec: [f32; 3]) -> Vec<f32> {
        let mut o = vec![0.0; 14];
        o[3..6].copy_from_slice(&vel);
        o[OBS_D_OBS] = d_obs;
        o[11..14].copy_from_slice(&vec);
        o
    }

    fn shield(action: [f32; 3]) -> Shielded {
        Shielded::new(
            Box::new(Fixed(action)),
            ShieldConfig::default(),
            11,
            STEP,
            DT,
        )
    }

    fn close(a: [f32; 3], b: [f32; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
    }

    #[test]
    fn the_shield_cuts_only_the_approach_towards_the_obstacle() {
        // Obstacle along +y at 0.08 m: allowed approach 0.5 × (0.08 − 0.03) = 0.025 m = 0.5
        // action units; the sideways x and z parts pass untouched.
        let a = shield([0.7, 1.0, -0.4]).act(&obs(0.08, [0.0; 3], [0.0, 0.08, 0.0]));
        assert!(close(a, [0.7, 0.5, -0.4]), "{a:?}");
    }

    #[test]
    fn the_shield_leaves_moving_away_far_obstacles_and_no_obstacle_alone() {
        let away = [0.3, -1.0, 0.2];
        let a = shield(away).act(&obs(0.04, [0.0; 3], [0.0, 0.04, 0.0]));
        assert!(close(a, away), "moving away: {a:?}");
        let toward = [0.0, 1.0, 0.0];
        let a = shield(toward).act(&obs(0.5, [0.0; 3], [0.0, 0.5, 0.0]));
        assert!(close(a, toward), "0.5 m away a full step is allowed: {a:?}");
        let a = shield(toward).act(&obs(0.02, [0.0; 3], [0.0; 3]));
        assert!(close(a, toward), "no obstacle in sight: {a:?}");
    }

    #[test]
    fn the_shield_counts_what_the_arm_closed_since_a_stale_reading() {
        // Reading 0.08 m, but the arm moved 0.75 m/s × 1/15 s = 0.05 m towards the obstacle
        // since: the estimate 0.03 m equals the margin, so no approach is left.
        let a = shield([0.5, 1.0, 0.0]).act(&obs(0.08, [0.0, 0.75, 0.0], [0.0, 0.08, 0.0]));
        assert!(close(a, [0.5, 0.0, 0.0]), "{a:?}");
        // The same motion away from the obstacle does not count.
        let a = shield([0.5, 1.0, 0.0]).act(&obs(0.08, [0.0, -0.75, 0.0], [0.0, 0.08, 0.0]));
        assert!(close(a, [0.5, 0.5, 0.0]), "{a:?}");
    }

    #[test]
    fn the_shielded_action_stays_in_the_box_and_within_the_allowed_approach() {
        // Obstacle diagonally ahead in x and against y: removing the approach along n would
        // push y beyond +1; the result stays in [-1, 1]³ and does not exceed the allowance.
        let n = [0.8f32, -0.6, 0.0];
        let d = 0.035f32;
        let a = shield([1.0, 0.9, 0.0]).act(&obs(d, [0.0; 3], n.map(|x| x * d)));
        assert!(a.iter().all(|x| x.abs() <= 1.0), "{a:?}");
        let toward = f64::from(a[0] * n[0] + a[1] * n[1]) * STEP;
        let allowed = 0.5 * (f64::from(d) - 0.03);
        assert!(toward <= allowed + 1e-6, "{toward} > {allowed}");
        // Regression: a retreat the box cannot fully give once scaled the action far out of
        // the box (and flipped it); it must stay in the box and head away.
        let mut s = shield([1.0, 0.9, 0.0]);
        s.act(&obs(0.08, [0.0; 3], n.map(|x| x * 0.08)));
        let a = s.act(&obs(0.035, [0.0; 3], n.map(|x| x * 0.035)));
        assert!(a.iter().all(|x| x.abs() <= 1.0), "{a:?}");
        assert!(a[0] * n[0] + a[1] * n[1] < 0.0, "not away: {a:?}");
    }

    #[test]
    fn the_shield_backs_away_from_an_obstacle_that_approaches_on_its_own() {
        // The arm stands still while d_obs drops 0.10 → 0.06 m: the obstacle closes 0.04 m per
        // step. Allowance 0.5 × max(0, 0.06 − 0.04 − 0.03) − 0.04 = −0.04 m: back off 0.8 units.
        let n = [0.0, 1.0, 0.0];
        let still = [0.0; 3];
        let mut s = shield(still);
        assert!(close(s.act(&obs(0.10, still, n.map(|x| x * 0.10))), still));
        let a = s.act(&obs(0.06, still, n.map(|x| x * 0.06)));
        assert!(close(a, [0.0, -0.8, 0.0]), "{a:?}");
        // Off: only the arm's own approach is limited, standing still is allowed.
        let mut off = Shielded::new(
            Box::new(Fixed(still)),
            ShieldConfig {
                obstacle_motion: false,
                ..ShieldConfig::default()
            },
            11,
            STEP,
            DT,
        );
        off.act(&obs(0.10, still, n.map(|x| x * 0.10)));
        assert!(close(
            off.act(&obs(0.06, still, n.map(|x| x * 0.06))),
            still
        ));
    }

    #[test]
    fn a_reading_that_jumps_or_a_new_episode_is_not_taken_for_a_fast_obstacle() {
        let n = [0.0, 1.0, 0.0];
        let still = [0.0; 3];
        let mut s = shield(still);
        // A nearer obstacle comes into sight: 0.5 → 0.2 m counts as at most one arm step
        // (0.05 m): allowance 0.5 × (0.2 − 0.05 − 0.03) − 0.05 = 0.01 ≥ 0, nothing to do.
        s.act(&obs(0.5, still, n.map(|x| x * 0.5)));
        assert!(close(s.act(&obs(0.2, still, n.map(|x| x * 0.2))), still));
        // Nothing in sight, then an obstacle at 0.06 m: no previous reading, no motion assumed.
        s.act(&obs(1.5, still, [0.0; 3]));
        assert!(close(s.act(&obs(0.06, still, n.map(|x| x * 0.06))), still));
        // A new episode forgets the last one's reading.
        s.act(&obs(0.10, still, n.map(|x| x * 0.10)));
        s.reset();
        assert!(close(s.act(&obs(0.06, still, n.map(|x| x * 0.06))), still));
    }
}
