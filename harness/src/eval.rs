//! Evaluation: any controller on fixed episodes, with per-episode outcomes and, optionally,
//! per-step rows. Controllers themselves live in [`crate::control`].

use agents::EnvError;
use agents::GoalEnv;
use serde::Serialize;

use crate::backend::Backend;
use crate::control::rrt_connect::EpisodeFeed;
use crate::control::Policy;
use crate::env::{EpisodeSpec, ReachAvoidEnv, StepRecord};
use crate::results::rows::{mask_of_first, HeadReading, StepRow};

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
    /// Smallest link–obstacle distance during the episode, the episode's clearance (m).
    pub min_clearance_m: f64,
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
    /// The steps at which the episode's obstacles appeared, in order (0 = present from the
    /// start); one entry per obstacle that appeared.
    pub appeared_steps: Vec<u32>,
    /// Obstacles of the episode that never appeared (a run-time gate held them back).
    pub never_appeared: u32,
    /// The first two links of the arm found touching each other (URDF names), if any did.
    pub self_collision: Option<[String; 2]>,
}

/// Runs `ctrl` on every episode; per-step rows are appended to `steps` when given.
pub fn evaluate<B: Backend>(
    env: &mut ReachAvoidEnv<B>,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Policy,
) -> Result<Vec<EpisodeResult>, EnvError> {
    evaluate_recording(env, episodes, ctrl, None)
}

/// [`evaluate`] with optional per-step recording.
pub fn evaluate_recording<B: Backend>(
    env: &mut ReachAvoidEnv<B>,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Policy,
    steps_out: Option<&mut Vec<StepRow>>,
) -> Result<Vec<EpisodeResult>, EnvError> {
    evaluate_fed(env, episodes, ctrl, steps_out, None)
}

/// [`evaluate_recording`] that also puts each episode into `feed` before the controller's
/// reset, for planners that know the obstacles ([`crate::control::rrt_connect`]).
pub fn evaluate_fed<B: Backend>(
    env: &mut ReachAvoidEnv<B>,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Policy,
    steps_out: Option<&mut Vec<StepRow>>,
    feed: Option<&EpisodeFeed>,
) -> Result<Vec<EpisodeResult>, EnvError> {
    evaluate_observed(env, episodes, ctrl, steps_out, feed, &mut |_| {})
}

/// [`evaluate_fed`], calling `finished` with the number of episodes done after each one (for
/// progress displays).
pub fn evaluate_observed<B: Backend>(
    env: &mut ReachAvoidEnv<B>,
    episodes: &[EpisodeSpec],
    ctrl: &mut dyn Policy,
    mut steps_out: Option<&mut Vec<StepRow>>,
    feed: Option<&EpisodeFeed>,
    finished: &mut dyn FnMut(usize),
) -> Result<Vec<EpisodeResult>, EnvError> {
    let mut out = Vec::with_capacity(episodes.len());
    for (id, ep) in episodes.iter().enumerate() {
        let t0 = std::time::Instant::now();
        let mut obs = env.reset_to(ep.clone())?;
        let dt_s = env.config().control.control_dt_s;
        let mut tally = Tally::new(env.record());
        if let Some(f) = feed {
            *f.borrow_mut() = Some(ep.clone());
        }
        ctrl.reset();
        loop {
            let mut a = [0.0f32; 3];
            ctrl.act(&obs.observation, &mut a);
            if let Some(why) = ctrl.fault() {
                // An external policy that failed ends the run: its zero action is no result.
                return Err(EnvError::Fault(format!("controller: {why}")));
            }
            let acting = ctrl.acting().unwrap_or(0);
            if (1..=2).contains(&acting) {
                tally.agent_steps[acting as usize - 1] += 1;
            }
            let s = match env.step(&a) {
                Ok(s) => s,
                Err(EnvError::Failed(_)) | Err(EnvError::InvalidAction(_)) => {
                    // A non-finite action or state marks the episode, never the whole run.
                    tally.diverged = true;
                    break;
                }
                Err(e) => return Err(e),
            };
            let r = env.record();
            let before = tally.step(r, ep);
            if let Some(rows) = steps_out.as_deref_mut() {
                let mut row = step_row(id, r, a, before, dt_s, s.reward, acting);
                row.obstacles_present_mask = env
                    .backend()
                    .present_mask()
                    .unwrap_or_else(|| mask_of_first(r.meas.present));
                rows.push(row);
            }
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        let wall_s = t0.elapsed().as_secs_f64();
        out.push(tally.result(id, ep, &env.model().shapes, env.record().tcp_m, wall_s));
        finished(out.len());
    }
    Ok(out)
}

/// What an episode's steps add up to while it runs.
struct Tally {
    contact: bool,
    /// The first self-touching collider pair (indices into the model's shapes).
    self_contact: Option<[usize; 2]>,
    /// Smallest true distance to an obstacle (m).
    min_d: f64,
    /// Smallest clearance of the arm's links (m).
    min_l: f64,
    /// TCP path length (m).
    path: f64,
    /// TCP position at the step before (m).
    prev: [f64; 3],
    steps: u32,
    diverged: bool,
    agent_steps: [u32; 2],
    /// Sum of d_tr over the steps (m).
    d_tr_sum: f64,
    steps_to_goal: Option<u32>,
    /// Obstacles present now; obstacles never disappear, so each rise is one appearance.
    present: usize,
    appeared_steps: Vec<u32>,
    /// TCP position at the episode's start (m).
    start: [f64; 3],
}

impl Tally {
    fn new(r: &StepRecord) -> Self {
        Tally {
            contact: false,
            self_contact: None,
            min_d: f64::INFINITY,
            min_l: f64::INFINITY,
            path: 0.0,
            prev: r.tcp_m,
            steps: 0,
            diverged: false,
            agent_steps: [0; 2],
            d_tr_sum: 0.0,
            steps_to_goal: None,
            present: r.meas.present,
            appeared_steps: vec![0; r.meas.present],
            start: r.tcp_m,
        }
    }

    /// Adds the step that left the record `r` in episode `ep`; the TCP position before it.
    fn step(&mut self, r: &StepRecord, ep: &EpisodeSpec) -> [f64; 3] {
        self.steps += 1;
        self.contact |= r.meas.contact;
        self.self_contact = self.self_contact.or(r.self_contact);
        self.min_d = self.min_d.min(r.d_obs_truth_m);
        self.min_l = self.min_l.min(r.meas.clearance_m);
        self.path += (0..3)
            .map(|i| (r.tcp_m[i] - self.prev[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let before = self.prev;
        self.prev = r.tcp_m;
        let f = |v: [f64; 3]| v.map(|x| x as f32);
        self.d_tr_sum += f64::from(crate::env::reward::d_tr(
            &f(self.start),
            &f(ep.goal_m),
            &f(r.tcp_m),
        ));
        let dist = (0..3)
            .map(|i| (r.tcp_m[i] - ep.goal_m[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        if self.steps_to_goal.is_none() && dist < crate::results::SUCCESS_M {
            self.steps_to_goal = Some(r.t);
        }
        if r.meas.present > self.present {
            self.appeared_steps
                .extend(std::iter::repeat_n(r.t, r.meas.present - self.present));
            self.present = r.meas.present;
        }
        before
    }

    /// The result of episode `id` (`ep`) of an arm with `shapes`, ended with the TCP at `p` (m)
    /// after `wall_s` s.
    fn result(
        self,
        id: usize,
        ep: &EpisodeSpec,
        shapes: &[crate::sim::robot::LinkShape],
        p: [f64; 3],
        wall_s: f64,
    ) -> EpisodeResult {
        let off = [0, 1, 2].map(|i| p[i] - ep.goal_m[i]);
        EpisodeResult {
            id,
            obstacle: !ep.obstacles.is_empty(),
            final_tcp_m: p,
            final_offset_m: off,
            final_error_m: (off[0] * off[0] + off[1] * off[1] + off[2] * off[2]).sqrt(),
            contact: self.contact,
            min_d_obs_m: self.min_d,
            min_clearance_m: self.min_l,
            path_length_m: self.path,
            steps: self.steps,
            diverged: self.diverged,
            wall_s,
            agent_steps: self.agent_steps,
            mean_d_tr_m: self.d_tr_sum / f64::from(self.steps.max(1)),
            steps_to_goal: self.steps_to_goal,
            never_appeared: ep.obstacles.len().saturating_sub(self.appeared_steps.len()) as u32,
            appeared_steps: self.appeared_steps,
            self_collision: self
                .self_contact
                .map(|[i, j]| [shapes[i].link.clone(), shapes[j].link.clone()]),
        }
    }
}

/// The step row of the step of episode `id` that took action `a` from the TCP position
/// `before` (m) and left the record `r` (control period `dt_s`, s).
fn step_row(
    id: usize,
    r: &StepRecord,
    a: [f32; 3],
    before: [f64; 3],
    dt_s: f64,
    reward: f32,
    acting: u8,
) -> StepRow {
    StepRow {
        episode: id,
        t: r.t,
        time_s: f64::from(r.t) * dt_s,
        action: a,
        command_m: [0, 1, 2].map(|i| r.target_m[i] - before[i]),
        q_rad: r.q.clone(),
        tcp_m: r.tcp_m,
        d_obs_m: r.meas.d_obs_m,
        d_obs_truth_m: r.d_obs_truth_m,
        head: r
            .head
            .iter()
            .map(|h| HeadReading {
                range_m: h.range_m,
                status: h.status,
                point_m: h.point_m(),
            })
            .collect(),
        contact: r.meas.contact,
        self_contact: r.self_contact.is_some(),
        clearance_m: r.meas.clearance_m,
        reward,
        acting,
        obstacles_present: r.meas.present as u32,
        obstacles_present_mask: 0,
    }
}
