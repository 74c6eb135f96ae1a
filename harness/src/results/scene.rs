//! `scene.json` of an eval job that records its steps: the geometry a replay draws, kept as
//! plain data so that a replay reads result files only. The arm is its kinematic chain and
//! collider shapes (the step rows' joint angles place them), the sensor head its mounts (the
//! step rows' hit points end its rays), and every episode's obstacles their parts and motion
//! (the step rows' presence mask says which stand). Metres, radians and seconds; base frame.

use serde::{Deserialize, Serialize};

/// A rigid pose: translation (m) and unit quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Translation (m).
    pub xyz_m: [f64; 3],
    /// Rotation as a unit quaternion, vector part first.
    pub quat_xyzw: [f64; 4],
}

impl Pose {
    /// No translation, no rotation.
    pub const IDENTITY: Pose = Pose {
        xyz_m: [0.0; 3],
        quat_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
}

/// A collider's shape in its own frame (parry's conventions: a cylinder stands along its local
/// y axis, a capsule between two points).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// A ball about the origin.
    Ball {
        /// Radius (m).
        radius_m: f64,
    },
    /// A box about the origin.
    Cuboid {
        /// Half edge lengths along x, y, z (m).
        half_m: [f64; 3],
    },
    /// A capsule: the points within `radius_m` of the segment a–b.
    Capsule {
        /// One end of the segment (m).
        a_m: [f64; 3],
        /// The other end (m).
        b_m: [f64; 3],
        /// Radius (m).
        radius_m: f64,
    },
    /// A cylinder along local y about the origin.
    Cylinder {
        /// Half its height (m).
        half_height_m: f64,
        /// Radius (m).
        radius_m: f64,
    },
    /// A convex polyhedron (a mesh collider's hull): its corners and triangles.
    Hull {
        /// Corners (m).
        points_m: Vec<[f64; 3]>,
        /// Triangles as corner indices, counter-clockwise seen from outside.
        triangles: Vec<[u32; 3]>,
    },
    /// A triangle mesh as it is (a mesh collider kept non-convex).
    Mesh {
        /// Vertices (m).
        points_m: Vec<[f64; 3]>,
        /// Triangles as vertex indices.
        triangles: Vec<[u32; 3]>,
    },
}

/// One revolute joint of the chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Pose of the joint frame in the previous chain frame at zero angle.
    pub origin: Pose,
    /// Unit rotation axis in the joint frame.
    pub axis: [f64; 3],
}

/// One collider of the arm, fixed to a chain frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collider {
    /// URDF link it belongs to.
    pub link: String,
    /// Chain frame it moves with (0 = base, k = after joint k).
    pub frame: usize,
    /// Its pose in that frame.
    pub local: Pose,
    /// Its shape.
    pub shape: Shape,
}

/// The arm: a chain frame k is the product of joints 1..k, each `origin · rot(axis, q_k)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arm {
    /// Robot name from the URDF.
    pub name: String,
    /// Joints, base to tip (the step rows' `q1_rad` … in this order).
    pub joints: Vec<Joint>,
    /// Pose of the TCP in the last chain frame.
    pub tool: Pose,
    /// Collision shapes.
    pub colliders: Vec<Collider>,
}

/// One sensor of the head: the step rows' `s{i}_…` columns, in this order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// Chain frame the sensor is fixed to; `None` = the TCP frame.
    pub frame: Option<usize>,
    /// Its aperture in that frame (m).
    pub position_m: [f64; 3],
    /// Its unit viewing direction in that frame.
    pub direction: [f64; 3],
}

/// The sensor head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Head {
    /// The sensors.
    pub sensors: Vec<Sensor>,
    /// Largest range a reading reports (m): how long a ray without a target is drawn.
    pub max_range_m: f64,
}

/// One obstacle of an episode: rigid parts moving together at a constant velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Shape kind as in the scenario (`cuboid`, `cylinder`, `human`, `set`).
    pub kind: String,
    /// Its parts: pose relative to the reference point at zero yaw, and shape.
    pub parts: Vec<(Pose, Shape)>,
    /// Reference point at step 0 (m).
    pub position_m: [f64; 3],
    /// Rotation about z (rad).
    pub yaw_rad: f64,
    /// Velocity (m/s), applied from step 0.
    pub velocity_mps: [f64; 3],
    /// Steps of motion, after which it stands; `None` = the whole episode.
    pub move_steps: Option<u32>,
}

impl Obstacle {
    /// The reference point (m) at step `t`, `dt_s` seconds a step: where the simulator put it.
    pub fn position_at(&self, t: u32, dt_s: f64) -> [f64; 3] {
        let moving = f64::from(self.move_steps.map_or(t, |m| t.min(m))) * dt_s;
        [0, 1, 2].map(|i| self.position_m[i] + self.velocity_mps[i] * moving)
    }
}

/// One episode's start, goal and obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Episode id in the test set.
    pub episode: usize,
    /// Start TCP position (m).
    pub start_m: [f64; 3],
    /// Goal (m).
    pub goal_m: [f64; 3],
    /// Obstacles in spec order (bit i of the steps' `obstacles_present_mask` is obstacle i).
    pub obstacles: Vec<Obstacle>,
}

/// `scene.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneFile {
    /// The arm.
    pub arm: Arm,
    /// The sensor head, when one is simulated.
    pub head: Option<Head>,
    /// Control period (s): step t is at t × `control_dt_s`.
    pub control_dt_s: f64,
    /// Every episode of the job's test set.
    pub episodes: Vec<Episode>,
}
