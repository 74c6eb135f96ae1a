//! The simulator: robot model, obstacles, the arm in kinematic or physics mode, and the wrist
//! time-of-flight sensor head. It knows nothing of runs, rewards or reports.

pub mod check;
pub mod mesh;
pub mod obstacle;
pub mod physics;
pub mod robot;
pub mod spheres;
pub mod tof;
pub mod world;

use nalgebra::Isometry3;
use std::sync::Arc;

use physics::{PhysicsArm, PhysicsConfig, PhysicsError};
use robot::{to_parry, RobotModel};
use serde::{Deserialize, Serialize};
use tof::ArmPose;

/// How the arm is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SimMode {
    /// Joints reach the (speed-limited) IK solution at the end of each control period. Fast.
    #[default]
    Kinematic,
    /// rapier multibody with position motors tracking a smoothstep set-point over the period.
    Physics,
}

/// `d_obs`, contact and link clearance of `model` posed at joint angles `q` (rad) against the
/// present obstacles of `scene` (`absent_distance_m` when none is present).
pub fn measure_pose(
    model: &RobotModel,
    scene: &obstacle::Scene,
    q: &[f64],
    absent_distance_m: f64,
) -> obstacle::Measurement {
    let mut frames = Vec::new();
    let mut poses = Vec::new();
    let tcp = pose_links(model, q, &mut frames, &mut poses);
    scene.measure(
        &tcp.translation.vector,
        &model.shapes,
        &poses,
        absent_distance_m,
        false,
    )
}

/// URDF text of the built-in robots, by name.
pub fn builtin_robot(name: &str) -> Option<&'static str> {
    match name {
        "rv12sdl" => Some(include_str!("../../robots/rv12sdl.urdf")),
        "offset6" => Some(include_str!("../../robots/offset6.urdf")),
        _ => None,
    }
}

/// The smallest distance (m) from any of `points` (m, base frame) to any collider of `model`
/// posed at `q` (rad), with that point; `None` without points. A point inside a collider is at
/// distance 0.
pub fn arm_distance_to_points(
    model: &RobotModel,
    q: &[f64],
    points: impl IntoIterator<Item = [f64; 3]>,
) -> Option<(f64, [f64; 3])> {
    arm_pair_to_points(model, q, points).map(|(d, pair)| (d, pair.obstacle_m))
}

/// [`arm_distance_to_points`] with the collider's closest point and its chain frame (the pair
/// the clearance's gradient needs).
pub fn arm_pair_to_points(
    model: &RobotModel,
    q: &[f64],
    points: impl IntoIterator<Item = [f64; 3]>,
) -> Option<(f64, obstacle::ArmPair)> {
    let mut points = points.into_iter().peekable();
    // Most steps see nothing: pose the arm only for points to measure.
    points.peek()?;
    let mut frames = Vec::new();
    let mut poses = Vec::new();
    pose_links(model, q, &mut frames, &mut poses);
    let mut best: Option<(f64, obstacle::ArmPair)> = None;
    for p in points {
        let pt = parry3d::math::Vector::new(p[0] as f32, p[1] as f32, p[2] as f32);
        for (s, pose) in model.shapes.iter().zip(&poses) {
            let d = f64::from(s.shape.distance_to_point(pose, pt, true));
            if best.is_none_or(|(b, _)| d < b) {
                let a = s.shape.project_point(pose, pt, true).point;
                best = Some((
                    d,
                    obstacle::ArmPair {
                        frame: s.frame,
                        arm_m: [a.x, a.y, a.z].map(f64::from),
                        obstacle_m: p,
                    },
                ));
            }
        }
    }
    best
}

/// Names of the built-in robots.
pub const BUILTIN_ROBOTS: [&str; 2] = ["rv12sdl", "offset6"];

/// The arm's state and how it moves.
pub struct Arm {
    model: Arc<RobotModel>,
    physics: Option<PhysicsArm>,
    q: Vec<f64>,
    q_cmd: Vec<f64>,
    frames: Vec<Isometry3<f64>>,
    link_poses: Vec<parry3d::math::Pose>,
    tcp: Isometry3<f64>,
}

impl Arm {
    /// Builds an arm in `mode`.
    pub fn new(
        model: Arc<RobotModel>,
        mode: SimMode,
        physics: &PhysicsConfig,
        control_dt_s: f64,
    ) -> Result<Self, PhysicsError> {
        let physics = match mode {
            SimMode::Kinematic => None,
            SimMode::Physics => Some(PhysicsArm::new(&model, *physics, control_dt_s)?),
        };
        let n = model.dof();
        let mut arm = Self {
            model,
            physics,
            q: vec![0.0; n],
            q_cmd: vec![0.0; n],
            frames: Vec::with_capacity(n + 1),
            link_poses: Vec::new(),
            tcp: Isometry3::identity(),
        };
        arm.refresh();
        Ok(arm)
    }

    /// The robot model.
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }

    /// Measured joint angles (rad).
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Last commanded joint angles (rad).
    pub fn q_cmd(&self) -> &[f64] {
        &self.q_cmd
    }

    /// TCP pose (base frame, m).
    pub fn tcp(&self) -> &Isometry3<f64> {
        &self.tcp
    }

    /// The arm's pose for a sensor head: the TCP and the chain frames (base frame, m).
    pub fn pose(&self) -> ArmPose<'_> {
        ArmPose {
            tcp: &self.tcp,
            chain: &self.frames,
        }
    }

    /// World poses of the model's link shapes (same order as `model().shapes`).
    pub fn link_poses(&self) -> &[parry3d::math::Pose] {
        &self.link_poses
    }

    /// Places the arm at rest at `q` (rad).
    pub fn reset(&mut self, q: &[f64]) {
        self.q_cmd.copy_from_slice(q);
        match &mut self.physics {
            Some(p) => {
                p.reset(q);
                p.joint_positions(&mut self.q);
            }
            None => self.q.copy_from_slice(q),
        }
        self.refresh();
    }

    /// Drives the joints to `q_target` (rad) over one control period of `dt_s`.
    pub fn drive(&mut self, q_target: &[f64], dt_s: f64) {
        match &mut self.physics {
            Some(p) => {
                p.drive(&self.q_cmd, q_target, dt_s);
                p.joint_positions(&mut self.q);
            }
            None => self.q.copy_from_slice(q_target),
        }
        self.q_cmd.copy_from_slice(q_target);
        self.refresh();
    }

    /// Physics mode only: holds the current targets for `n` substeps.
    pub fn hold(&mut self, n: usize) {
        if let Some(p) = &mut self.physics {
            p.hold(n);
            p.joint_positions(&mut self.q);
        }
        self.refresh();
    }

    /// The physics backend, when in physics mode.
    pub fn physics(&self) -> Option<&PhysicsArm> {
        self.physics.as_ref()
    }

    fn refresh(&mut self) {
        self.tcp = pose_links(&self.model, &self.q, &mut self.frames, &mut self.link_poses);
    }
}

/// Forward kinematics of the whole arm at `q` (rad): the world poses of the model's link
/// shapes into `link_poses` (same order as `model.shapes`) and the TCP pose returned; `frames`
/// is scratch space.
pub fn pose_links(
    model: &RobotModel,
    q: &[f64],
    frames: &mut Vec<Isometry3<f64>>,
    link_poses: &mut Vec<parry3d::math::Pose>,
) -> Isometry3<f64> {
    model.frames(q, frames);
    link_poses.clear();
    for s in &model.shapes {
        link_poses.push(to_parry(&(frames[s.frame] * s.local)));
    }
    frames[model.dof()] * model.tool
}

/// One control step's joint target (see [`plan_step`]).
#[derive(Debug, Clone)]
pub struct StepPlan {
    /// Joint target at the end of the step (rad), within the joint and speed limits.
    pub q_next: Vec<f64>,
    /// Remaining IK position error of the Cartesian target (m).
    pub ik_err_m: f64,
    /// Whether the joint speed limits shortened the step.
    pub speed_limited: bool,
}

/// The joint target of one control step of `dt_s` (s) towards the TCP pose `target`: IK warm
/// started at the last command `q_cmd`, then the whole joint step scaled so that no joint
/// exceeds `speed_scale` of its URDF speed limit (the motion keeps its direction). The simulator
/// and every hardware backend plan steps with this one function, so they agree on where the arm
/// is sent.
pub fn plan_step(
    model: &RobotModel,
    target: &Isometry3<f64>,
    q_cmd: &[f64],
    home: &[f64],
    ik: &robot::IkOptions,
    speed_scale: f64,
    dt_s: f64,
) -> StepPlan {
    let sol = model.ik(target, q_cmd, home, ik);
    let mut ratio: f64 = 1.0;
    for ((qt, qc), j) in sol.q.iter().zip(q_cmd).zip(&model.joints) {
        let lim = j.max_velocity * speed_scale * dt_s;
        ratio = ratio.max((qt - qc).abs() / lim);
    }
    StepPlan {
        q_next: sol
            .q
            .iter()
            .zip(q_cmd)
            .map(|(qt, qc)| qc + (qt - qc) / ratio)
            .collect(),
        ik_err_m: sol.pos_err_m,
        speed_limited: ratio > 1.0,
    }
}
