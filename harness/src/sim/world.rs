//! The simulated surroundings of the arm during an episode: the obstacles (when they appear,
//! where they move), the simulated wrist sensor head, and the ground-truth measurements. The
//! simulator backend owns one; a hardware backend in "virtual obstacles" mode owns one too and
//! feeds it the measured joint state, so an emulated or dry run sees the same obstacles as the
//! simulator.

use nalgebra::{Isometry3, Vector3};

use super::obstacle::{Measurement, ObstacleSpec, Scene};
use super::robot::LinkShape;
use super::tof::{ArmPose, Reading, SensorHead};

/// What an episode starts with.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeStart {
    /// Start TCP position (m, base frame).
    pub start_m: [f64; 3],
    /// Goal TCP position (m); the "passed" test of `appear_after` obstacles runs along
    /// start → goal.
    pub goal_m: [f64; 3],
    /// Obstacles of the episode.
    pub obstacles: Vec<ObstacleSpec>,
}

/// The obstacles and the simulated sensor head of a running episode.
pub struct World {
    scene: Scene,
    start: EpisodeStart,
    head: Option<SensorHead>,
    t: u32,
    dt_s: f64,
    appear_clearance_m: f64,
}

impl World {
    /// A world stepping at `dt_s` (s). A due obstacle appears only where no arm collider is
    /// within `appear_clearance_m` (m; 0 = anywhere).
    pub fn new(dt_s: f64, appear_clearance_m: f64, head: Option<SensorHead>) -> Self {
        Self {
            scene: Scene::new(Vec::new()),
            start: EpisodeStart {
                start_m: [0.0; 3],
                goal_m: [0.0; 3],
                obstacles: Vec::new(),
            },
            head,
            t: 0,
            dt_s,
            appear_clearance_m,
        }
    }

    /// Replaces the simulated head (a reseeded one).
    pub fn set_head(&mut self, head: Option<SensorHead>) {
        self.head = head;
    }

    /// Starts an episode with the arm at `at` (its TCP and chain frames).
    pub fn reset(&mut self, ep: &EpisodeStart, at: ArmPose) {
        self.scene = Scene::new(ep.obstacles.clone());
        self.start = ep.clone();
        self.t = 0;
        if let Some(h) = &mut self.head {
            h.reset(at, &self.scene);
        }
    }

    /// Steps taken in this episode.
    pub fn t(&self) -> u32 {
        self.t
    }

    /// The obstacles.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The simulated sensor head, if any.
    pub fn head(&self) -> Option<&SensorHead> {
        self.head.as_ref()
    }

    /// Before the arm moves in a control period: the head samples the state at the period's
    /// start (the latest simulated instant at or before its sampling times).
    pub fn before_motion(&mut self, at: ArmPose) {
        if let Some(h) = &mut self.head {
            let t0 = f64::from(self.t) * self.dt_s;
            h.sample_due(t0, t0 + self.dt_s, at, &self.scene);
        }
    }

    /// After the arm moved: advances time by one period, lets due obstacles appear and move,
    /// delivers the head's frames that have arrived.
    pub fn after_motion(
        &mut self,
        tcp: &Isometry3<f64>,
        shapes: &[LinkShape],
        link_poses: &[parry3d::math::Pose],
    ) {
        self.t += 1;
        let (t, dt) = (self.t, self.dt_s);
        // An obstacle due to appear waits until no arm collider is within the clearance: the
        // paper's operator puts obstacles into free space, not into the arm (an obstacle born
        // around a link is a collision no policy can avoid). One with `appear_after` also waits
        // until the TCP has passed that earlier obstacle.
        let after_ok: Vec<bool> = if self
            .start
            .obstacles
            .iter()
            .any(|o| o.appear_after.is_some())
        {
            let passed = passed_obstacles(&self.start, &self.scene, &tcp.translation.vector, t, dt);
            self.start
                .obstacles
                .iter()
                .map(|o| o.appear_after.is_none_or(|j| passed.get(j) == Some(&true)))
                .collect()
        } else {
            Vec::new()
        };
        let clearance = self.appear_clearance_m;
        self.scene.update_gated(t, dt, |i, parts| {
            after_ok.get(i).copied().unwrap_or(true)
                && (clearance <= 0.0
                    || Scene::link_clearance(shapes, link_poses, parts) >= clearance)
        });
        if let Some(h) = &mut self.head {
            h.deliver(f64::from(t) * dt);
        }
    }

    /// Ground truth at the arm state given (`absent_m` when no obstacle is present), with the
    /// nearest arm–obstacle point pair when `with_pair`.
    pub fn measure(
        &self,
        tcp: &Isometry3<f64>,
        shapes: &[LinkShape],
        link_poses: &[parry3d::math::Pose],
        absent_m: f64,
        with_pair: bool,
    ) -> Measurement {
        self.scene.measure(
            &tcp.translation.vector,
            shapes,
            link_poses,
            absent_m,
            with_pair,
        )
    }

    /// The head's held readings (empty without a head).
    pub fn head_readings(&self) -> Vec<Reading> {
        self.head
            .as_ref()
            .map_or_else(Vec::new, |h| h.readings().to_vec())
    }
}

/// Per obstacle: present and passed by the TCP at `tcp` (m), i.e. the TCP's progress along
/// start → goal is beyond the obstacle's reference point at `step`.
fn passed_obstacles(
    ep: &EpisodeStart,
    scene: &Scene,
    tcp: &Vector3<f64>,
    step: u32,
    dt_s: f64,
) -> Vec<bool> {
    let s = Vector3::from(ep.start_m);
    let u = Vector3::from(ep.goal_m) - s;
    ep.obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let moving = f64::from(o.move_steps.map_or(step, |m| step.min(m))) * dt_s;
            let p = Vector3::from(o.position_m) + Vector3::from(o.velocity_mps) * moving;
            scene.has_appeared(i) && (tcp - s).dot(&u) >= (p - s).dot(&u)
        })
        .collect()
}
