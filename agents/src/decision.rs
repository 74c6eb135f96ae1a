//! The paper's decision block (§2.3.2, Figure 4): a combinator of two policies switched on a
//! scalar distance signal read from the observation. Below the threshold the first policy (the
//! avoider, Agent#1) acts, otherwise the second (Agent#2). Optional hysteresis: once the avoider
//! has taken over, it keeps control until the signal exceeds threshold + hysteresis. Optional
//! stall release: once the first policy has acted for `stall_steps` steps without bringing the
//! release distance (to the goal) below its best by `stall_progress` — and, with `stall_within`,
//! while that distance is below it — the second policy acts for the rest of the episode.

use serde::{Deserialize, Serialize};

pub use crate::policy::{ActorPolicy, Policy};

/// Decision-block settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionConfig {
    /// Threshold on the signal (paper: d_obs < 0.25 m → Agent#1).
    pub threshold: f32,
    /// Hysteresis added to the threshold for handing control back (0 = the paper's plain `if`).
    pub hysteresis: f32,
    /// The second policy acts whenever the release distance (see [`Release`]) is below this,
    /// whatever the signal says; 0 = never (the paper's block).
    pub release_below: f32,
    /// Steps the first policy may act without progress before the second takes over for the
    /// rest of the episode (see [`DecisionConfig::stall_progress`]); 0 = never (the paper's
    /// block).
    #[serde(skip_serializing_if = "is_default")]
    pub stall_steps: u32,
    /// Progress (m) that counts: the release distance falling below its best so far by at
    /// least this much restarts the stall count.
    #[serde(skip_serializing_if = "is_default")]
    pub stall_progress: f32,
    /// The stall release fires only while the release distance is below this (m); 0 =
    /// anywhere. A first policy parked past the obstacle, near the goal, leaves the second a
    /// clear way; one parked in front of it does not.
    #[serde(skip_serializing_if = "is_default")]
    pub stall_within: f32,
}

/// Whether a setting is at its off value (then not written into frozen configurations).
fn is_default<T: Default + PartialEq>(x: &T) -> bool {
    *x == T::default()
}

impl Default for DecisionConfig {
    fn default() -> Self {
        Self {
            threshold: 0.25,
            hysteresis: 0.0,
            release_below: 0.0,
            stall_steps: 0,
            stall_progress: 0.0,
            stall_within: 0.0,
        }
    }
}

/// A distance between two equal-length slices of the observation, `‖obs[a..a+len] − obs[b..b+len]‖`
/// (e.g. goal and achieved position: the distance to the goal).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Release {
    /// Offset of the first vector.
    pub a: usize,
    /// Offset of the second vector.
    pub b: usize,
    /// Length of both.
    pub len: usize,
}

impl Release {
    /// The distance for one observation.
    pub fn distance(&self, obs: &[f32]) -> f32 {
        (0..self.len)
            .map(|i| (obs[self.a + i] - obs[self.b + i]).powi(2))
            .sum::<f32>()
            .sqrt()
    }
}

/// Which policy acted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Choice {
    /// The first policy (below the threshold; the paper's Agent#1).
    First,
    /// The second policy (the paper's Agent#2).
    Second,
}

/// Two policies and the switch between them.
pub struct DecisionBlock<A, B> {
    /// Settings.
    pub cfg: DecisionConfig,
    /// Index of the signal in the observation.
    pub signal_index: usize,
    /// The release distance, used when `cfg.release_below > 0`.
    pub release: Option<Release>,
    first: A,
    second: B,
    last: Option<Choice>,
    stall: Stall,
}

/// The stall release's state over one episode.
#[derive(Debug, Clone, Copy, Default)]
struct Stall {
    /// Smallest release distance so far (m); none before the first step.
    best: Option<f32>,
    /// Steps the first policy acted since `best` last improved by the progress.
    idle: u32,
    /// The second policy has taken over for the rest of the episode.
    released: bool,
}

impl<A: Policy, B: Policy> DecisionBlock<A, B> {
    /// A block reading `obs[signal_index]`.
    pub fn new(cfg: DecisionConfig, signal_index: usize, first: A, second: B) -> Self {
        Self {
            cfg,
            signal_index,
            release: None,
            first,
            second,
            last: None,
            stall: Stall::default(),
        }
    }

    /// Sets the release distance (see [`DecisionConfig::release_below`]).
    pub fn with_release(mut self, release: Release) -> Self {
        self.release = Some(release);
        self
    }

    /// The policy that acted at the last `act`.
    pub fn last_choice(&self) -> Option<Choice> {
        self.last
    }

    /// Chooses for a signal value, updating the hysteresis state.
    pub fn choose(&mut self, signal: f32) -> Choice {
        let limit = match self.last {
            Some(Choice::First) => self.cfg.threshold + self.cfg.hysteresis,
            _ => self.cfg.threshold,
        };
        let c = if signal < limit {
            Choice::First
        } else {
            Choice::Second
        };
        self.last = Some(c);
        c
    }

    /// Updates the stall count with this step's release distance and says whether the second
    /// policy has taken over: a first policy parked beside an obstacle (or pressing against
    /// the workspace box) never arrives, so the goal-seeking policy gets the rest of the
    /// episode.
    fn stalled(&mut self, distance: Option<f32>) -> bool {
        let (Some(d), true) = (distance, self.cfg.stall_steps > 0) else {
            return false;
        };
        let s = &mut self.stall;
        if s.released {
            return true;
        }
        match s.best {
            Some(b) if d > b - self.cfg.stall_progress => {
                if self.last == Some(Choice::First) {
                    s.idle += 1;
                }
            }
            _ => {
                s.best = Some(d);
                s.idle = 0;
            }
        }
        let near = self.cfg.stall_within <= 0.0 || d < self.cfg.stall_within;
        s.released = s.idle >= self.cfg.stall_steps && near;
        s.released
    }
}

impl<A: Policy, B: Policy> Policy for DecisionBlock<A, B> {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        // The goal distance only where a rule reads it: the paper's block never does.
        let distance = self
            .release
            .filter(|_| self.cfg.release_below > 0.0 || self.cfg.stall_steps > 0)
            .map(|r| r.distance(obs));
        let released =
            self.cfg.release_below > 0.0 && distance.is_some_and(|d| d < self.cfg.release_below);
        let stalled = self.stalled(distance);
        let choice = if released || stalled {
            self.last = Some(Choice::Second);
            Choice::Second
        } else {
            self.choose(obs[self.signal_index])
        };
        match choice {
            Choice::First => self.first.act(obs, out),
            Choice::Second => self.second.act(obs, out),
        }
    }

    fn reset(&mut self) {
        self.last = None;
        self.stall = Stall::default();
        self.first.reset();
        self.second.reset();
    }

    fn acting(&self) -> Option<u8> {
        self.last.map(|c| match c {
            Choice::First => 1,
            Choice::Second => 2,
        })
    }

    fn fault(&self) -> Option<String> {
        self.first.fault().or_else(|| self.second.fault())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Const(f32);
    impl Policy for Const {
        fn act(&mut self, _: &[f32], out: &mut [f32]) {
            out.fill(self.0);
        }
    }

    #[test]
    fn the_release_distance_hands_control_to_the_second_policy_only_when_enabled() {
        let r = Release { a: 1, b: 2, len: 1 };
        let mut out = [0.0];
        // Signal 0.1 < 0.25 → first, unless the release distance |0.5 − 0.45| < 0.1 releases.
        let obs = [0.1, 0.5, 0.45];
        let mut db = DecisionBlock::new(DecisionConfig::default(), 0, Const(1.0), Const(2.0))
            .with_release(r);
        db.act(&obs, &mut out);
        assert_eq!(out[0], 1.0, "release off by default");
        db.cfg.release_below = 0.1;
        db.act(&obs, &mut out);
        assert_eq!((out[0], db.last_choice()), (2.0, Some(Choice::Second)));
        db.act(&[0.1, 0.5, 0.3], &mut out);
        assert_eq!(out[0], 1.0, "farther than the release distance");
    }

    /// A block whose signal is always below the threshold (the first policy acts unless
    /// released) and whose release distance is `|obs[1] − obs[2]|`, the goal distance.
    fn stalling_block(cfg: DecisionConfig) -> DecisionBlock<Const, Const> {
        DecisionBlock::new(cfg, 0, Const(1.0), Const(2.0)).with_release(Release {
            a: 1,
            b: 2,
            len: 1,
        })
    }

    /// The policy that acted (1 or 2) at each of the goal distances `dists`.
    fn run(db: &mut DecisionBlock<Const, Const>, dists: &[f32]) -> Vec<f32> {
        let mut out = [0.0];
        dists
            .iter()
            .map(|d| {
                db.act(&[0.1, *d, 0.0], &mut out);
                out[0]
            })
            .collect()
    }

    #[test]
    fn a_first_policy_without_progress_hands_the_rest_of_the_episode_to_the_second() {
        let cfg = DecisionConfig {
            stall_steps: 3,
            stall_progress: 0.01,
            ..Default::default()
        };
        let mut db = stalling_block(cfg);
        // Progress of 2 cm a step keeps the first policy; 5 mm a step does not count, so the
        // third step without progress releases, and the second keeps control even when the
        // distance falls again.
        assert_eq!(run(&mut db, &[0.5, 0.48, 0.46, 0.44]), [1.0; 4]);
        assert_eq!(
            run(&mut db, &[0.436, 0.434, 0.432, 0.2, 0.1]),
            [1.0, 1.0, 2.0, 2.0, 2.0]
        );
        db.reset();
        assert_eq!(
            run(&mut db, &[0.5]),
            [1.0],
            "a new episode starts unreleased"
        );
        db.cfg.stall_steps = 0;
        assert_eq!(
            run(&mut db, &[0.5, 0.5, 0.5, 0.5, 0.5]),
            [1.0; 5],
            "off at 0"
        );
    }

    #[test]
    fn a_stalled_first_policy_is_released_only_within_the_stall_distance_of_the_goal() {
        let cfg = DecisionConfig {
            stall_steps: 2,
            stall_progress: 0.01,
            stall_within: 0.2,
            ..Default::default()
        };
        let mut db = stalling_block(cfg);
        // Parked 0.4 m from the goal: stalled, but not released.
        assert_eq!(run(&mut db, &[0.4, 0.4, 0.4, 0.4, 0.4]), [1.0; 5]);
        db.reset();
        // Parked 0.15 m from the goal: the second policy takes over after two idle steps.
        assert_eq!(
            run(&mut db, &[0.15, 0.15, 0.15, 0.15]),
            [1.0, 1.0, 2.0, 2.0]
        );
    }

    #[test]
    fn the_first_policy_acts_below_the_threshold_and_the_second_otherwise() {
        let mut db = DecisionBlock::new(DecisionConfig::default(), 1, Const(1.0), Const(2.0));
        let mut a = [0.0];
        for (d, want, who) in [
            (0.3, 2.0, Choice::Second),
            (0.2499, 1.0, Choice::First),
            (0.25, 2.0, Choice::Second),
        ] {
            db.act(&[9.0, d], &mut a);
            assert_eq!(a[0], want, "d = {d}");
            assert_eq!(db.last_choice(), Some(who));
        }
    }

    #[test]
    fn hysteresis_keeps_the_avoider_until_the_signal_clears_threshold_plus_margin() {
        let cfg = DecisionConfig {
            threshold: 0.25,
            hysteresis: 0.05,
            ..Default::default()
        };
        let mut db = DecisionBlock::new(cfg, 0, Const(1.0), Const(2.0));
        let seq = [0.3, 0.2, 0.27, 0.29, 0.31, 0.27];
        let got: Vec<Choice> = seq.iter().map(|d| db.choose(*d)).collect();
        use Choice::*;
        assert_eq!(got, [Second, First, First, First, Second, Second]);
    }
}
