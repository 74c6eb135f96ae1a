//! `potential_field`: the reactive controller a robotics engineer writes instead of learning
//! one (Khatib's artificial potential field, 1986), on the same observation the agents get.
//! Each step the TCP moves along
//!
//!   v = k_att (g − p)  +  k_rep (1/d − 1/d₀) / d² · (−n)  +  k_tan (1/d − 1/d₀) / d² · t
//!
//! where d is `d_obs` (m), n the unit vector from the TCP towards the nearest obstacle point
//! (the observation's obstacle vector), d₀ the influence distance (no repulsion beyond it) and
//! t the part of the goal direction across n (the way round the obstacle; without it the
//! attraction and the repulsion cancel in front of an obstacle that blocks the straight path;
//! horizontal across n when the goal lies exactly behind the obstacle).
//! The step is capped at `env.control.max_step_m`, like the agents' actions.

use serde::{Deserialize, Serialize};
use std::ops::Range;

use super::Policy;
use crate::config::ObservationLayout;

/// Gains of the potential field (the `[potential_field]` table of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialFieldConfig {
    /// Attraction k_att (1/step: the share of the goal offset moved per step, before the cap).
    pub attraction_gain: f64,
    /// Repulsion k_rep (m³ per step).
    pub repulsion_gain: f64,
    /// Tangential gain k_tan (m³ per step): the push round the obstacle.
    pub tangential_gain: f64,
    /// Influence distance d₀ (m): no repulsion beyond it.
    pub influence_m: f64,
}

impl Default for PotentialFieldConfig {
    fn default() -> Self {
        // Chosen on the validation draw scenarios/validation/static.csv (seed 41101), never on
        // a suite's test set: reports/benchmark/potential-field-validation.md.
        Self {
            attraction_gain: 1.0,
            repulsion_gain: 1e-3,
            tangential_gain: 1e-3,
            influence_m: 0.10,
        }
    }
}

impl PotentialFieldConfig {
    /// Whether these are the defaults (then not written into frozen configurations).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the gains; the error names the field.
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        let bad = |f: &str, e: &str, v: f64| {
            Err((format!("potential_field.{f}"), e.into(), v.to_string()))
        };
        if !(self.attraction_gain > 0.0 && self.attraction_gain.is_finite()) {
            return bad("attraction_gain", "a positive gain", self.attraction_gain);
        }
        for (f, v) in [
            ("repulsion_gain", self.repulsion_gain),
            ("tangential_gain", self.tangential_gain),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(f, "a non-negative gain", v);
            }
        }
        if !(self.influence_m > 0.0 && self.influence_m.is_finite()) {
            return bad("influence_m", "a positive distance (m)", self.influence_m);
        }
        Ok(())
    }
}

/// The potential field over observations of one layout.
#[derive(Debug, Clone)]
pub struct PotentialField {
    cfg: PotentialFieldConfig,
    max_step_m: f64,
    tcp: Range<usize>,
    goal: Range<usize>,
    d_obs: usize,
    obstacle_vector: Range<usize>,
}

impl PotentialField {
    /// The field for observations of `layout`; `None` without an obstacle vector (the field
    /// needs the obstacle's direction).
    pub fn new(
        cfg: PotentialFieldConfig,
        layout: &ObservationLayout,
        max_step_m: f64,
    ) -> Option<Self> {
        Some(Self {
            cfg,
            max_step_m,
            tcp: layout.tcp.clone(),
            goal: layout.goal.clone(),
            d_obs: layout.d_obs,
            obstacle_vector: layout.obstacle_vector.clone()?,
        })
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl Policy for PotentialField {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        let p = ObservationLayout::xyz(obs, &self.tcp).map(f64::from);
        let g = ObservationLayout::xyz(obs, &self.goal).map(f64::from);
        let to_goal = [0, 1, 2].map(|i| g[i] - p[i]);
        let mut v = to_goal.map(|x| self.cfg.attraction_gain * x);
        let vec = ObservationLayout::xyz(obs, &self.obstacle_vector).map(f64::from);
        let (d, len) = (f64::from(obs[self.d_obs]).max(1e-3), norm(vec));
        if len > 1e-9 && d < self.cfg.influence_m {
            let n = vec.map(|x| x / len);
            let push = (1.0 / d - 1.0 / self.cfg.influence_m) / (d * d);
            // The goal direction with its part along n removed: round the obstacle, towards
            // the goal; sideways (horizontal, across n) when the goal lies exactly behind it,
            // since the workspace's obstacles stand on the floor.
            let along = to_goal[0] * n[0] + to_goal[1] * n[1] + to_goal[2] * n[2];
            let mut t = [0, 1, 2].map(|i| to_goal[i] - along * n[i]);
            if norm(t) < 1e-6 {
                t = [-n[1], n[0], 0.0];
            }
            let tl = norm(t).max(1e-9);
            for i in 0..3 {
                v[i] += -self.cfg.repulsion_gain * push * n[i]
                    + self.cfg.tangential_gain * push * t[i] / tl;
            }
        }
        let speed = norm(v);
        let scale = if speed > self.max_step_m {
            self.max_step_m / speed
        } else {
            1.0
        };
        for i in 0..3 {
            out[i] = (v[i] * scale / self.max_step_m).clamp(-1.0, 1.0) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(cfg: PotentialFieldConfig) -> PotentialField {
        let layout = crate::config::ObservationConfig {
            obstacle_vector: true,
            ..Default::default()
        }
        .layout();
        PotentialField::new(cfg, &layout, 0.05).unwrap()
    }

    /// TCP at the origin, goal at `g`, obstacle vector `v` (d_obs = |v|, or 1.5 m for none).
    fn obs(g: [f32; 3], v: [f32; 3]) -> Vec<f32> {
        let mut o = vec![0.0; 14];
        o[6..9].copy_from_slice(&g);
        let d = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        o[9] = if d > 0.0 { d } else { 1.5 };
        o[11..14].copy_from_slice(&v);
        o
    }

    fn act(f: &mut PotentialField, o: &[f32]) -> [f32; 3] {
        let mut a = [0.0; 3];
        f.act(o, &mut a);
        a
    }

    #[test]
    fn without_an_obstacle_nearby_the_field_heads_straight_for_the_goal_at_most_one_step() {
        let mut f = field(PotentialFieldConfig::default());
        let a = act(&mut f, &obs([0.3, 0.4, 0.0], [0.0; 3]));
        assert!(
            (a[0] - 0.6).abs() < 1e-5 && (a[1] - 0.8).abs() < 1e-5,
            "{a:?}"
        );
        let near = act(&mut f, &obs([0.01, 0.0, 0.0], [0.0; 3]));
        assert!((near[0] - 0.2).abs() < 1e-5, "{near:?}");
    }

    #[test]
    fn an_obstacle_in_the_way_turns_the_step_aside_and_zero_gains_do_not() {
        // Goal 0.4 m ahead in +x, obstacle 0.05 m ahead: the step leaves the x axis.
        let o = obs([0.4, 0.0, 0.0], [0.05, 0.0, 0.0]);
        let a = act(&mut field(PotentialFieldConfig::default()), &o);
        assert!(a[0] < 0.5 && a[1].abs() > 0.5 && a[2] == 0.0, "{a:?}");
        let crippled = PotentialFieldConfig {
            repulsion_gain: 0.0,
            tangential_gain: 0.0,
            ..Default::default()
        };
        let b = act(&mut field(crippled), &o);
        assert!(
            (b[0] - 1.0).abs() < 1e-5 && b[1] == 0.0 && b[2] == 0.0,
            "{b:?}"
        );
    }
}
