//! Physics mode: the URDF loaded into a rapier multibody (via `rapier3d-urdf`) whose joints are
//! driven by position motors. Obstacles are not inserted into the rapier world: they are sensed,
//! not collided with (see `docs/faithfulness.md`), so the world holds the arm only.

use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};
use serde::{Deserialize, Serialize};

use super::robot::RobotModel;

/// Settings of the physics mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Physics substep (s). Default 1/120 s: 8 substeps per 1/15 s control period.
    pub dt_s: f64,
    /// Motor stiffness (rapier acceleration-based model, 1/s²). The default 1e7 with zero damping
    /// makes each motor a near-rigid position servo (rapier's soft constraint then corrects the
    /// whole position error within a substep), as an industrial servo loop is; softer gains lag
    /// by millimetres at the end of a control period (see `harness bench env`).
    pub stiffness: f64,
    /// Motor damping (rapier acceleration-based model, 1/s).
    pub damping: f64,
    /// Gravity along −z (m/s²). Default 0: the robot controller compensates gravity.
    pub gravity_mps2: f64,
    /// Solver iterations per substep.
    pub solver_iterations: usize,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            dt_s: 1.0 / 120.0,
            stiffness: 1.0e7,
            damping: 0.0,
            gravity_mps2: 0.0,
            solver_iterations: 3,
        }
    }
}

/// Why the physics world could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PhysicsError {
    /// The rapier loader rejected the URDF or a joint did not map.
    #[error("physics: {0}")]
    Build(String),
}

/// A rapier world holding the arm as one multibody.
pub struct PhysicsArm {
    world: PhysicsWorld,
    /// Per model joint: the multibody joint handle.
    handles: Vec<MultibodyJointHandle>,
    cfg: PhysicsConfig,
    substeps: usize,
}

impl PhysicsArm {
    /// Builds the world for `model`, with control period `control_dt_s`.
    pub fn new(
        model: &RobotModel,
        cfg: PhysicsConfig,
        control_dt_s: f64,
    ) -> Result<Self, PhysicsError> {
        let options = UrdfLoaderOptions {
            create_colliders_from_collision_shapes: false,
            make_roots_fixed: true,
            // A sleeping island ignores new motor targets (rapier#344): never let the arm sleep.
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..Default::default()
        };
        let robot = UrdfRobot::from_robot(&model.urdf, options, std::path::Path::new("."));
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -(cfg.gravity_mps2 as Real));
        world.integration_parameters.dt = cfg.dt_s as Real;
        world.integration_parameters.num_solver_iterations = cfg.solver_iterations.max(1);
        let urdf_joint_names: Vec<String> = robot
            .joints
            .iter()
            .map(|j| model.urdf.joints[j.urdf_joint_index].name.clone())
            .collect();
        let handles = robot.insert_using_multibody_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let mut map = Vec::new();
        for j in &model.joints {
            let idx = urdf_joint_names
                .iter()
                .position(|n| *n == j.name)
                .ok_or_else(|| {
                    PhysicsError::Build(format!("joint {:?} not in multibody", j.name))
                })?;
            let h = handles.joints[idx]
                .joint
                .ok_or_else(|| PhysicsError::Build(format!("joint {:?} not inserted", j.name)))?;
            map.push(h);
        }
        let substeps = ((control_dt_s / cfg.dt_s).round() as usize).max(1);
        world.integration_parameters.dt = (control_dt_s / substeps as f64) as Real;
        let mut arm = Self {
            world,
            handles: map,
            cfg,
            substeps,
        };
        for (k, &h) in arm.handles.iter().enumerate() {
            let effort = model.joints[k].effort;
            if let Some((mb, link)) = arm.world.multibody_joints.get_mut(h) {
                if let Some(l) = mb.link_mut(link) {
                    l.joint
                        .data
                        .set_motor_model(JointAxis::AngX, MotorModel::AccelerationBased);
                    // Effort limits are not applied: acceleration-based gains are mass-scaled,
                    // so a torque cap in N·m would not mean what the URDF says.
                    let _ = effort;
                }
            }
        }
        Ok(arm)
    }

    /// Physics substeps per control period.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Joint angles (rad) read from the multibody.
    pub fn joint_positions(&self, out: &mut Vec<f64>) {
        out.clear();
        for &h in &self.handles {
            let q = self
                .world
                .multibody_joints
                .get(h)
                .and_then(|(mb, l)| mb.link(l))
                .map_or(0.0, |l| l.joint.coords()[3] as f64);
            out.push(q);
        }
    }

    /// Teleports the arm to `q` (rad) at rest and aims the motors there.
    pub fn reset(&mut self, q: &[f64]) {
        let mut current = Vec::new();
        self.joint_positions(&mut current);
        let PhysicsWorld {
            multibody_joints,
            bodies,
            ..
        } = &mut self.world;
        let mut root = None;
        for ((&h, &qt), &qc) in self.handles.iter().zip(q).zip(&current) {
            if let Some((mb, link)) = multibody_joints.get_mut(h) {
                if let Some(l) = mb.link_mut(link) {
                    l.joint.apply_displacement(&[(qt - qc) as Real]);
                    l.joint.data.set_motor(
                        JointAxis::AngX,
                        qt as Real,
                        0.0,
                        self.cfg.stiffness as Real,
                        self.cfg.damping as Real,
                    );
                }
                root = Some(h);
            }
        }
        if let Some(h) = root {
            if let Some((mb, _)) = multibody_joints.get_mut(h) {
                mb.generalized_velocity_mut().fill(0.0);
                mb.forward_kinematics(bodies, true);
                mb.update_rigid_bodies(bodies, false);
            }
        }
    }

    /// Drives the joints from their current targets to `q_target` (rad) over one control period.
    /// The motor set-point follows a smoothstep profile `s(τ) = 3τ² − 2τ³` with its velocity as
    /// feed-forward, so the set-point starts and ends at rest and the arm does not lag at the end
    /// of the period as it would behind a linear ramp.
    pub fn drive(&mut self, q_from: &[f64], q_target: &[f64], control_dt_s: f64) {
        let n = self.substeps;
        for k in 0..n {
            let tau = (k + 1) as f64 / n as f64;
            let s = tau * tau * (3.0 - 2.0 * tau);
            let ds = 6.0 * tau * (1.0 - tau) / control_dt_s;
            for (i, &h) in self.handles.iter().enumerate() {
                let dq = q_target[i] - q_from[i];
                let sp = q_from[i] + dq * s;
                let v = dq * ds;
                if let Some((mb, link)) = self.world.multibody_joints.get_mut(h) {
                    if let Some(l) = mb.link_mut(link) {
                        l.joint.data.set_motor(
                            JointAxis::AngX,
                            sp as Real,
                            v as Real,
                            self.cfg.stiffness as Real,
                            self.cfg.damping as Real,
                        );
                    }
                }
            }
            self.world.step();
        }
    }

    /// Runs `n` substeps holding the current motor targets (for settling tests).
    pub fn hold(&mut self, n: usize) {
        for _ in 0..n {
            self.world.step();
        }
    }

    /// Pose of the multibody link driven by joint `k` (0-based), for cross-checking kinematics.
    pub fn link_pose(&self, k: usize) -> Option<parry3d::math::Pose> {
        let (mb, l) = self.world.multibody_joints.get(*self.handles.get(k)?)?;
        Some(*mb.link(l)?.local_to_world())
    }
}

impl PhysicsArm {
    /// rapier's own multibody IK (`Multibody::inverse_kinematics`, f32, no joint limits) for the
    /// TCP pose `target`, starting at `q0`; used by `harness bench ik` to compare solvers.
    pub fn rapier_ik(
        &mut self,
        model: &RobotModel,
        target: &nalgebra::Isometry3<f64>,
        q0: &[f64],
        max_iters: usize,
    ) -> Vec<f64> {
        self.reset(q0);
        let Some(&last) = self.handles.last() else {
            return q0.to_vec();
        };
        // The squeezed URDF has no TCP body: aim the last link at target · tool⁻¹.
        let flange = super::robot::to_parry(&(target * model.tool.inverse()));
        let Some((mb, link)) = self.world.multibody_joints.get(last) else {
            return q0.to_vec();
        };
        let opts = InverseKinematicsOption {
            max_iters,
            epsilon_linear: 1e-6,
            epsilon_angular: 1e-5,
            damping: 1e-3,
            ..Default::default()
        };
        let mut disp = rapier3d::math::DVector::zeros(mb.ndofs());
        mb.inverse_kinematics(
            &self.world.bodies,
            link,
            &opts,
            &flange,
            |_| true,
            &mut disp,
        );
        // Map generalized coordinates back to model joints.
        let mut q = Vec::with_capacity(self.handles.len());
        for (i, &h) in self.handles.iter().enumerate() {
            let d = self
                .world
                .multibody_joints
                .get(h)
                .and_then(|(mb, l)| mb.link(l))
                .map_or(0.0, |l| disp[l.assembly_id()] as f64);
            q.push(q0[i] + d);
        }
        q
    }
}
