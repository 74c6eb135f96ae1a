//! The shield: a safety filter round any controller (`shielded:<controller>`), not part of
//! the paper. See [`ShieldConfig`].

use serde::{Deserialize, Serialize};
use std::ops::Range;

use super::Policy;
use crate::config::{Aabb, ObservationLayout};

/// Settings of the approach limit wrapped round a controller by `shielded:<controller>` (the
/// `[shield]` table of a scenario). It is a safety filter, not part of the paper: each step, the
/// part of the action along the direction n in which the clearance falls is cut so that the
/// clearance falls by at most `gain` × (estimated clearance − `margin_m`) in this step, less what
/// the obstacle itself closes; motion across n or away is never limited. n and the rate k at
/// which the clearance falls along it come from the observation's clearance gradient
/// (∂d_obs/∂p, appended for the shield): with `d_obs` the whole arm's clearance, a TCP step that
/// swings the forearm or the wrist towards the obstacle counts as an approach. Without a
/// gradient (nothing sensed, or contact) n is the obstacle vector's direction at rate 1. The
/// clearance estimate is `d_obs` minus what arm and obstacle closed over the last `lag_steps`
/// control periods (a sensor-head reading is one period old). A discrete control-barrier
/// condition on the clearance, h_{k+1} ≥ (1 − gain) h_k, to first order in the step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
    /// Limit the step the environment will make after clipping the TCP target to the workspace
    /// box, rather than the action as given (a detour the box cuts off can become an approach).
    /// Off by default: on the validation draws it changed no contact and left more episodes
    /// stuck at the box (experiment 9).
    pub clip_to_workspace: bool,
    /// Where the direction n and the rate k come from.
    pub direction: ShieldDirection,
}

/// Which direction of TCP motion the shield limits (`shield.direction`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ShieldDirection {
    /// Along the clearance's gradient at its rate (the observation's `clearance_gradient`),
    /// the obstacle vector where there is none.
    #[default]
    Gradient,
    /// Along the TCP → obstacle vector at rate 1 (the shield before the gradient): with the
    /// sensor head read as the arm's distance, where the gradient rests on a few noisy points,
    /// it touched less often on the validation draws, kinematic and physics (experiment 9).
    ObstacleVector,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self {
            margin_m: 0.03,
            gain: 0.5,
            lag_steps: 1.0,
            obstacle_motion: true,
            clip_to_workspace: false,
            direction: ShieldDirection::Gradient,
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
    inner: Box<dyn Policy>,
    cfg: ShieldConfig,
    /// Where the TCP → obstacle vector (m) sits in the observation.
    obstacle_vector: Range<usize>,
    /// Where the TCP velocity (m/s) sits.
    velocity: Range<usize>,
    /// Where `d_obs` (m) sits.
    d_obs: usize,
    /// Where ∂d_obs/∂p (dimensionless) sits, when the observation has it.
    gradient: Option<Range<usize>>,
    /// How many leading entries of the observation the inner controller reads.
    inner_len: usize,
    /// The environment's `max_step_m` (m per unit action).
    max_step_m: f64,
    /// The environment's control period (s).
    control_dt_s: f64,
    /// The box the environment clips every TCP target to (m, robot base frame).
    workspace: Aabb,
    /// Where the TCP position (m) sits.
    tcp: Range<usize>,
    /// `d_obs` at the previous step of the episode (m).
    prev_d_obs: Option<f64>,
}

impl Shielded {
    /// Wraps `inner` for observations of `layout`; `None` when the layout has no obstacle
    /// vector (the shield needs the obstacle's direction). `max_step_m`, `control_dt_s` and
    /// `workspace` are the environment's (`env.control`, `env.episode.workspace`); `inner`
    /// reads the first `inner_layout.len` entries of observations of `layout` (all but a
    /// clearance gradient the shield asked for).
    pub fn new(
        (inner, inner_layout): (Box<dyn Policy>, &ObservationLayout),
        cfg: ShieldConfig,
        layout: &ObservationLayout,
        max_step_m: f64,
        control_dt_s: f64,
        workspace: Aabb,
    ) -> Option<Self> {
        Some(Self {
            inner,
            cfg,
            obstacle_vector: layout.obstacle_vector.clone()?,
            velocity: layout.velocity.clone(),
            d_obs: layout.d_obs,
            gradient: layout.clearance_gradient.clone(),
            inner_len: inner_layout.len.min(layout.len),
            max_step_m,
            control_dt_s,
            workspace,
            tcp: layout.tcp.clone(),
            prev_d_obs: None,
        })
    }
}

impl Policy for Shielded {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        let mut a = [0.0f32; 3];
        self.inner
            .act(&obs[..self.inner_len.min(obs.len())], &mut a);
        out.copy_from_slice(&self.filter(obs, a));
    }

    fn reset(&mut self) {
        self.prev_d_obs = None;
        self.inner.reset();
    }

    fn acting(&self) -> Option<u8> {
        self.inner.acting()
    }

    fn fault(&self) -> Option<String> {
        self.inner.fault()
    }
}

impl Shielded {
    /// The action the environment will execute for `a` from the TCP position `p` (m): clamped
    /// to the action box, then the target clipped to the workspace; `a` itself unless
    /// `clip_to_workspace`.
    fn executed(&self, p: [f64; 3], a: [f32; 3]) -> [f32; 3] {
        if !self.cfg.clip_to_workspace {
            return a;
        }
        let target = self
            .workspace
            .clip([0, 1, 2].map(|i| p[i] + f64::from(a[i].clamp(-1.0, 1.0)) * self.max_step_m));
        [0, 1, 2].map(|i| ((target[i] - p[i]) / self.max_step_m) as f32)
    }

    /// The action `a` with its approach towards the obstacle limited.
    fn filter(&mut self, obs: &[f32], a: [f32; 3]) -> [f32; 3] {
        let p = ObservationLayout::xyz(obs, &self.tcp).map(f64::from);
        let mut a = self.executed(p, a);
        let v = ObservationLayout::xyz(obs, &self.obstacle_vector).map(f64::from);
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm < 1e-9 {
            self.prev_d_obs = None;
            return a; // no obstacle in sight
        }
        // The direction of TCP motion in which the clearance falls fastest (n) and how fast
        // it falls per metre along n (k): from the gradient where the observation has one
        // (the arm's clearance, whichever link is nearest), else — no gradient, or an
        // observation too short to hold one — towards the obstacle point at rate 1.
        let g = self
            .gradient
            .as_ref()
            .filter(|r| self.cfg.direction == ShieldDirection::Gradient && r.end <= obs.len())
            .map(|r| ObservationLayout::xyz(obs, r).map(f64::from))
            .unwrap_or_default();
        let k = g.iter().map(|x| x * x).sum::<f64>().sqrt();
        let (n, k) = if k > 1e-9 {
            (g.map(|x| -x / k), k)
        } else {
            (v.map(|x| x / norm), 1.0)
        };
        // Clearance lost when the TCP moves by u (first order; m for m, m/s for m/s).
        let dot = |u: [f64; 3]| k * (u[0] * n[0] + u[1] * n[1] + u[2] * n[2]);
        // Velocity (m/s): what the arm closed since the reading was taken.
        let vel = ObservationLayout::xyz(obs, &self.velocity).map(f64::from);
        let arm_m = dot(vel).max(0.0) * self.control_dt_s;
        let d = f64::from(obs[self.d_obs]);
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
            let cut = (toward_m - allowed_m) / (k * self.max_step_m);
            for (ai, ni) in a.iter_mut().zip(n) {
                *ai = (f64::from(*ai) - cut * ni).clamp(-1.0, 1.0) as f32;
            }
            a = self.executed(p, a);
            // Clamping to the action box (or the workspace) can give some approach back: then
            // shrink the whole action, which keeps it in both boxes (they are convex and hold
            // the TCP) and scales the approach linearly. (A required retreat the boxes cannot
            // fully give is left at what they allow.)
            let toward_m = dot(a.map(f64::from)) * self.max_step_m;
            if allowed_m >= 0.0 && toward_m > allowed_m + 1e-12 {
                let shrink = (allowed_m / toward_m) as f32; // in [0, 1): toward_m > allowed_m ≥ 0
                a = a.map(|x| x * shrink);
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Always the same action.
    struct Fixed([f32; 3]);
    impl Policy for Fixed {
        fn act(&mut self, _: &[f32], out: &mut [f32]) {
            out.copy_from_slice(&self.0);
        }
    }

    /// The paper's observation plus the obstacle vector (entries 11–13).
    fn layout() -> ObservationLayout {
        crate::config::ObservationConfig {
            obstacle_vector: true,
            ..Default::default()
        }
        .layout()
    }

    fn act(s: &mut Shielded, obs: &[f32]) -> [f32; 3] {
        let mut a = [0.0; 3];
        s.act(obs, &mut a);
        a
    }

    const STEP: f64 = 0.05;
    const DT: f64 = 1.0 / 15.0;
    /// A workspace that clips nothing the tests do.
    const OPEN: Aabb = Aabb {
        min_m: [-10.0; 3],
        max_m: [10.0; 3],
    };

    /// An observation with `d_obs`, TCP velocity `vel` (m/s) and obstacle vector `vec` (m) at
    /// offset 11.
    fn obs(d_obs: f32, vel: [f32; 3], vec: [f32; 3]) -> Vec<f32> {
        let mut o = vec![0.0; 14];
        o[3..6].copy_from_slice(&vel);
        o[9] = d_obs;
        o[11..14].copy_from_slice(&vec);
        o
    }

    fn shield(action: [f32; 3]) -> Shielded {
        Shielded::new(
            (Box::new(Fixed(action)), &layout()),
            ShieldConfig::default(),
            &layout(),
            STEP,
            DT,
            OPEN,
        )
        .unwrap()
    }

    fn close(a: [f32; 3], b: [f32; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
    }

    #[test]
    fn the_shield_cuts_only_the_approach_towards_the_obstacle() {
        // Obstacle along +y at 0.08 m: allowed approach 0.5 × (0.08 − 0.03) = 0.025 m = 0.5
        // action units; the sideways x and z parts pass untouched.
        let a = act(
            &mut shield([0.7, 1.0, -0.4]),
            &obs(0.08, [0.0; 3], [0.0, 0.08, 0.0]),
        );
        assert!(close(a, [0.7, 0.5, -0.4]), "{a:?}");
    }

    #[test]
    fn the_shield_leaves_moving_away_far_obstacles_and_no_obstacle_alone() {
        let away = [0.3, -1.0, 0.2];
        let a = act(&mut shield(away), &obs(0.04, [0.0; 3], [0.0, 0.04, 0.0]));
        assert!(close(a, away), "moving away: {a:?}");
        let toward = [0.0, 1.0, 0.0];
        let a = act(&mut shield(toward), &obs(0.5, [0.0; 3], [0.0, 0.5, 0.0]));
        assert!(close(a, toward), "0.5 m away a full step is allowed: {a:?}");
        let a = act(&mut shield(toward), &obs(0.02, [0.0; 3], [0.0; 3]));
        assert!(close(a, toward), "no obstacle in sight: {a:?}");
    }

    #[test]
    fn the_shield_counts_what_the_arm_closed_since_a_stale_reading() {
        // Reading 0.08 m, but the arm moved 0.75 m/s × 1/15 s = 0.05 m towards the obstacle
        // since: the estimate 0.03 m equals the margin, so no approach is left.
        let a = act(
            &mut shield([0.5, 1.0, 0.0]),
            &obs(0.08, [0.0, 0.75, 0.0], [0.0, 0.08, 0.0]),
        );
        assert!(close(a, [0.5, 0.0, 0.0]), "{a:?}");
        // The same motion away from the obstacle does not count.
        let a = act(
            &mut shield([0.5, 1.0, 0.0]),
            &obs(0.08, [0.0, -0.75, 0.0], [0.0, 0.08, 0.0]),
        );
        assert!(close(a, [0.5, 0.5, 0.0]), "{a:?}");
    }

    #[test]
    fn the_shielded_action_stays_in_the_box_and_within_the_allowed_approach() {
        // Obstacle diagonally ahead in x and against y: removing the approach along n would
        // push y beyond +1; the result stays in [-1, 1]³ and does not exceed the allowance.
        let n = [0.8f32, -0.6, 0.0];
        let d = 0.035f32;
        let a = act(
            &mut shield([1.0, 0.9, 0.0]),
            &obs(d, [0.0; 3], n.map(|x| x * d)),
        );
        assert!(a.iter().all(|x| x.abs() <= 1.0), "{a:?}");
        let toward = f64::from(a[0] * n[0] + a[1] * n[1]) * STEP;
        let allowed = 0.5 * (f64::from(d) - 0.03);
        assert!(toward <= allowed + 1e-6, "{toward} > {allowed}");
        // Regression: a retreat the box cannot fully give once scaled the action far out of
        // the box (and flipped it); it must stay in the box and head away.
        let mut s = shield([1.0, 0.9, 0.0]);
        act(&mut s, &obs(0.08, [0.0; 3], n.map(|x| x * 0.08)));
        let a = act(&mut s, &obs(0.035, [0.0; 3], n.map(|x| x * 0.035)));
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
        assert!(close(
            act(&mut s, &obs(0.10, still, n.map(|x| x * 0.10))),
            still
        ));
        let a = act(&mut s, &obs(0.06, still, n.map(|x| x * 0.06)));
        assert!(close(a, [0.0, -0.8, 0.0]), "{a:?}");
        // Off: only the arm's own approach is limited, standing still is allowed.
        let mut off = Shielded::new(
            (Box::new(Fixed(still)), &layout()),
            ShieldConfig {
                obstacle_motion: false,
                ..ShieldConfig::default()
            },
            &layout(),
            STEP,
            DT,
            OPEN,
        )
        .unwrap();
        act(&mut off, &obs(0.10, still, n.map(|x| x * 0.10)));
        assert!(close(
            act(&mut off, &obs(0.06, still, n.map(|x| x * 0.06))),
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
        act(&mut s, &obs(0.5, still, n.map(|x| x * 0.5)));
        assert!(close(
            act(&mut s, &obs(0.2, still, n.map(|x| x * 0.2))),
            still
        ));
        // Nothing in sight, then an obstacle at 0.06 m: no previous reading, no motion assumed.
        act(&mut s, &obs(1.5, still, [0.0; 3]));
        assert!(close(
            act(&mut s, &obs(0.06, still, n.map(|x| x * 0.06))),
            still
        ));
        // A new episode forgets the last one's reading.
        act(&mut s, &obs(0.10, still, n.map(|x| x * 0.10)));
        s.reset();
        assert!(close(
            act(&mut s, &obs(0.06, still, n.map(|x| x * 0.06))),
            still
        ));
    }

    #[test]
    fn a_detour_the_workspace_cuts_off_is_limited_as_the_approach_it_becomes() {
        // The TCP stands on the box's low-x face; the obstacle lies ahead in +x and +y. The
        // policy's action (−1, 1, 0) is sideways to it, but the box removes its −x part, so
        // the environment would move the TCP straight at the obstacle in +y.
        let wall = Aabb {
            min_m: [0.7, -1.0, 0.0],
            max_m: [1.2, 1.0, 1.0],
        };
        let p = [0.7f32, 0.0, 0.5];
        let n = [0.5f32.sqrt(), 0.5f32.sqrt(), 0.0];
        let d = 0.05f32;
        let mut o = obs(d, [0.0; 3], n.map(|x| x * d));
        o[0..3].copy_from_slice(&p);
        let sideways = [-1.0f32, 1.0, 0.0];
        let approach = |s: &Shielded, a: [f32; 3]| {
            let e = s.executed(p.map(f64::from), a);
            (e[0] * n[0] + e[1] * n[1] + e[2] * n[2]) as f64 * STEP
        };
        let allowed = 0.5 * (f64::from(d) - 0.03);
        let mut boxed = shield(sideways);
        boxed.workspace = wall;
        boxed.cfg.clip_to_workspace = true;
        assert!(
            approach(&boxed, sideways) > 3.0 * allowed,
            "unfiltered, the box turns the detour into an approach"
        );
        let a = act(&mut boxed, &o);
        assert!(
            approach(&boxed, a) <= allowed + 1e-6,
            "{a:?} closes {} m, allowed {allowed} m",
            approach(&boxed, a)
        );
        // The controls: without the box in the way, or with the setting off, the same sideways
        // action passes untouched.
        assert!(close(act(&mut shield(sideways), &o), sideways));
        let mut off = shield(sideways);
        off.workspace = wall;
        assert!(close(act(&mut off, &o), sideways));
    }

    /// Records the length of the observations it is given.
    struct Reads(std::rc::Rc<std::cell::Cell<usize>>);
    impl Policy for Reads {
        fn act(&mut self, obs: &[f32], out: &mut [f32]) {
            self.0.set(obs.len());
            out.copy_from_slice(&[0.0, 1.0, 0.0]);
        }
    }

    #[test]
    fn with_the_clearance_gradient_a_sideways_step_that_swings_a_link_closer_is_limited() {
        // The obstacle lies ahead of the TCP in +x, but the nearest link is the forearm: a TCP
        // step in +y closes the clearance at 0.8 m per metre (the gradient says so), although
        // it is sideways to the TCP → obstacle direction.
        let with = crate::config::ObservationConfig {
            obstacle_vector: true,
            clearance_gradient: true,
            ..Default::default()
        }
        .layout();
        let g = with.clearance_gradient.clone().unwrap();
        let d = 0.05f32;
        let mut o = obs(d, [0.0; 3], [d, 0.0, 0.0]);
        o.extend([0.0f32; 3]);
        o[g.start..g.end].copy_from_slice(&[0.0, -0.8, 0.0]);
        let seen = std::rc::Rc::new(std::cell::Cell::new(0));
        let mut s = Shielded::new(
            (Box::new(Reads(seen.clone())), &layout()),
            ShieldConfig::default(),
            &with,
            STEP,
            DT,
            OPEN,
        )
        .unwrap();
        let a = act(&mut s, &o);
        assert_eq!(
            seen.get(),
            layout().len,
            "the inner policy reads its own observation"
        );
        let allowed = 0.5 * (f64::from(d) - 0.03);
        let closes = 0.8 * f64::from(a[1]) * STEP;
        assert!(
            closes <= allowed + 1e-6,
            "{a:?} closes {closes} m, allowed {allowed} m"
        );
        assert!(a[1] > 0.0, "the step is shortened, not reversed: {a:?}");
        // The controls: without the gradient, or told to limit along the obstacle vector, the
        // same step is sideways to the obstacle vector and passes untouched.
        let mut plain = shield([0.0, 1.0, 0.0]);
        assert!(close(act(&mut plain, &o[..layout().len]), [0.0, 1.0, 0.0]));
        s.cfg.direction = ShieldDirection::ObstacleVector;
        assert!(close(act(&mut s, &o), [0.0, 1.0, 0.0]));
    }
}
