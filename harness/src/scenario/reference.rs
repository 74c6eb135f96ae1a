//! The reference arm of a benchmark episode: the scripted straight line from start to goal,
//! run in the same robot model (kinematic mode, no obstacle), and its clearance to the
//! episode's obstacles at every step. Whether an episode is valid, whether it needs avoidance
//! and when its obstacle may appear are all decided against this arm when the test set is
//! generated, before any controller runs, so every controller faces the same episode.

use agents::GoalEnv;
use std::sync::Arc;

use crate::config::{load_robot, BuildError, EnvConfig, SimMode};
use crate::control::straight_line::StraightLine;
use crate::control::Policy;
use crate::env::{EpisodeSpec, ReachAvoidEnv};
use crate::sim::measure_pose;
use crate::sim::obstacle::{ObstacleSpec, Scene};
use crate::sim::robot::RobotModel;

/// The reference arm's joint angles (rad) at every step of the straight line, the start pose
/// first (index = step).
#[derive(Debug, Clone)]
pub struct ReferenceArm {
    /// Joint angles per step.
    pub poses: Vec<Vec<f64>>,
    /// Joint angles of the arm posed at the goal (IK from home, the fixed tool orientation).
    pub goal_pose: Option<Vec<f64>>,
}

/// Builds reference arms for one environment configuration (the robot is loaded once).
pub struct ReferenceModel {
    env: ReachAvoidEnv,
    cfg: EnvConfig,
}

/// The clearance of the reference arm to the obstacles at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepClearance {
    /// Smallest link–obstacle distance (m) over the obstacles present at that step.
    pub clearance_m: f64,
    /// Whether a link touches an obstacle.
    pub contact: bool,
}

impl ReferenceModel {
    /// The reference for `cfg` (its episode rules, robot, control period and step limit; the
    /// simulation mode is forced to kinematic).
    pub fn new(cfg: &EnvConfig) -> Result<Self, BuildError> {
        let mut cfg = cfg.clone();
        cfg.control.mode = SimMode::Kinematic;
        cfg.episode.appear_clearance_m = 0.0;
        let model = Arc::new(load_robot(&cfg.robot)?);
        Ok(Self {
            env: ReachAvoidEnv::with_model(cfg.clone(), model, 0)?,
            cfg,
        })
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        self.env.model()
    }

    /// Joint angles (rad) that put the TCP at `p` (m) with the fixed tool orientation, solved
    /// from home; `None` when IK does not converge.
    pub fn pose_at(&self, p: [f64; 3]) -> Option<Vec<f64>> {
        self.solve_at(p).ok()
    }

    /// [`Self::pose_at`], or the IK's remaining position (m) and orientation (rad) error where
    /// it does not converge.
    pub fn solve_at(&self, p: [f64; 3]) -> Result<Vec<f64>, (f64, f64)> {
        let home = self.env.home().to_vec();
        let tool = self.env.tool_rotation();
        let sol = (self.env.model()).ik_at(p, &tool, &home, &home, &self.cfg.robot.ik);
        if sol.converged {
            Ok(sol.q)
        } else {
            Err((sol.pos_err_m, sol.rot_err_rad))
        }
    }

    /// Runs the straight line from the episode's start to its goal without obstacles.
    pub fn arm(&mut self, ep: &EpisodeSpec) -> Result<ReferenceArm, agents::EnvError> {
        let free = EpisodeSpec {
            obstacles: Vec::new(),
            ..ep.clone()
        };
        let mut obs = self.env.reset_to(free)?;
        let mut line = StraightLine {
            max_step_m: self.cfg.control.max_step_m as f32,
            layout: self.cfg.observation.layout(),
        };
        let mut poses = vec![self.env.record().q.clone()];
        loop {
            let mut a = [0.0f32; 3];
            line.act(&obs.observation, &mut a);
            let s = self.env.step(&a)?;
            poses.push(self.env.record().q.clone());
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        Ok(ReferenceArm {
            poses,
            goal_pose: self.pose_at(ep.goal_m),
        })
    }

    /// The clearance of joint angles `q` to `obstacles`, all taken as present and placed where
    /// they stand at `step`.
    pub fn clearance(&self, q: &[f64], obstacles: &[ObstacleSpec], step: u32) -> StepClearance {
        let scene = Scene::all_present(obstacles, step, self.cfg.control.control_dt_s);
        let m = measure_pose(self.env.model(), &scene, q, self.cfg.absent_distance_m);
        StepClearance {
            clearance_m: m.clearance_m,
            contact: m.contact,
        }
    }

    /// The clearance at every step of `arm` to the obstacles (each step against the obstacles
    /// where they stand then).
    pub fn along(&self, arm: &ReferenceArm, obstacles: &[ObstacleSpec]) -> Vec<StepClearance> {
        arm.poses
            .iter()
            .enumerate()
            .map(|(t, q)| self.clearance(q, obstacles, t as u32))
            .collect()
    }

    /// The number of control steps of an episode.
    pub fn max_steps(&self) -> u32 {
        self.cfg.episode.max_steps
    }
}
