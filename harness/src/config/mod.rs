//! Configuration of the reach-avoid environment. Every field has a default (the paper's setting
//! where the paper gives one) and a unit. Validation names the offending field.

pub mod robot;

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use crate::sim::check;
use crate::sim::mesh::MeshColliders;
use crate::sim::obstacle::ShapeSpec;
use crate::sim::physics::PhysicsConfig;
use crate::sim::robot::IkOptions;
use crate::sim::tof::SensorHeadConfig;

/// Length of the paper's observation (extras from `env.observation` follow it).
pub const OBS_DIM: usize = 11;

/// An invalid configuration value.
pub use crate::sim::check::FieldError;

pub use crate::sim::SimMode;
pub use robot::{home_and_tool, load_robot, workspace_reach, BuildError};

/// The robot: a URDF and how it is used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Built-in model name (`rv12sdl`, `offset6`), used when `urdf` is not set.
    pub model: String,
    /// Path of a URDF file (relative to the scenario file that names it); overrides `model`.
    pub urdf: Option<PathBuf>,
    /// Folders searched for a mesh named `package://PKG/rest`, as `PKG/rest` (or `rest` in a
    /// folder named `PKG`), before `ROS_PACKAGE_PATH`; relative to the scenario file. Empty
    /// (default): the URDF's folder and its parents.
    pub package_paths: Vec<PathBuf>,
    /// What a mesh collider becomes: `convex_hull` (default), `convex_decomposition` (VHACD,
    /// cached by content hash) or `trimesh`.
    pub mesh_colliders: MeshColliders,
    /// Values of joints off the base-to-TCP chain, such as a gripper's fingers, by URDF joint
    /// name (rad for revolute, m for prismatic joints). A joint not named is held at 0, or at its
    /// nearer limit when 0 is outside its limits; a mimic joint follows its leader.
    pub hold_joints: std::collections::BTreeMap<String, f64>,
    /// Name of the tool-centre-point link.
    pub tcp_link: String,
    /// Home joint angles (degrees): IK seed and restart point. Default (0, 0, 90, 0, 90, 0).
    pub home_deg: Vec<f64>,
    /// Fixed tool orientation as roll, pitch, yaw (rad) in the base frame; default: the TCP
    /// orientation at the home pose (tool pointing down, −z, for the RV-12SDL).
    pub tool_rpy_rad: Option<[f64; 3]>,
    /// Fraction of each joint's URDF speed limit that may be used (0, 1].
    pub speed_scale: f64,
    /// Inverse-kinematics solver settings.
    pub ik: IkOptions,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            model: "rv12sdl".into(),
            urdf: None,
            package_paths: Vec::new(),
            mesh_colliders: MeshColliders::ConvexHull,
            hold_joints: Default::default(),
            tcp_link: "tcp".into(),
            home_deg: vec![0.0, 0.0, 90.0, 0.0, 90.0, 0.0],
            tool_rpy_rad: None,
            speed_scale: 1.0,
            ik: IkOptions::default(),
        }
    }
}

/// Cartesian TCP control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Simulation mode.
    pub mode: SimMode,
    /// Largest TCP displacement per step along each axis (m): action `a ∈ [-1,1]³` times this.
    pub max_step_m: f64,
    /// Control period (s). Default 1/15 s, the sensor head's 15 Hz sampling rate, so that every
    /// decision sees a fresh obstacle distance.
    pub control_dt_s: f64,
    /// Physics-mode settings.
    pub physics: PhysicsConfig,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            mode: SimMode::Kinematic,
            max_step_m: 0.05,
            control_dt_s: 1.0 / 15.0,
            physics: PhysicsConfig::default(),
        }
    }
}

/// An axis-aligned box in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aabb {
    /// Lower corner x, y, z (m).
    pub min_m: [f64; 3],
    /// Upper corner x, y, z (m).
    pub max_m: [f64; 3],
}

impl Aabb {
    /// Whether `p` lies inside (boundary included).
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.min_m[i] && p[i] <= self.max_m[i])
    }

    /// Clips `p` into the box.
    pub fn clip(&self, p: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| p[i].clamp(self.min_m[i], self.max_m[i]))
    }

    fn validate(&self, field: &str, allow_flat: bool) -> Result<(), FieldError> {
        for i in 0..3 {
            for (name, v) in [("min_m", self.min_m[i]), ("max_m", self.max_m[i])] {
                if !v.is_finite() {
                    return Err(FieldError::new(
                        format!("{field}.{name}[{i}]"),
                        "a finite number (m)",
                        v,
                    ));
                }
            }
            let bad = if allow_flat {
                self.min_m[i] > self.max_m[i]
            } else {
                self.min_m[i] >= self.max_m[i]
            };
            if bad {
                return Err(FieldError::new(
                    format!("{field}.min_m[{i}]"),
                    format!("a value below {field}.max_m[{i}] = {}", self.max_m[i]),
                    self.min_m[i],
                ));
            }
        }
        Ok(())
    }
}

/// Which reading of the paper's `p_gptp` to use (the text and Algorithm 1 disagree).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GptpReading {
    /// §2.3.2 text: `p_gptp` is the probability that the start is on the **same** side as the goal.
    #[default]
    Text,
    /// Algorithm 1 lines 10–13: same side when `uniform > p_gptp`, i.e. with probability `1 − p_gptp`.
    Algorithm,
}

/// Episode generation (Algorithm 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpisodeConfig {
    /// Steps per episode (time limit; truncation, not termination).
    pub max_steps: u32,
    /// Probability that the obstacle is present (paper: 0.9).
    pub p_obs: f64,
    /// Start/goal side probability (paper: 0.1); meaning set by `gptp_reading`.
    pub p_gptp: f64,
    /// Reading of `p_gptp`.
    pub gptp_reading: GptpReading,
    /// Where start and goal are drawn uniformly (m). Paper: x 0.7–1.05, y ±0.45, z 0.6–0.9.
    pub workspace: Aabb,
    /// Where the obstacle reference point is drawn uniformly (m); a flat axis is constant.
    /// Paper: x 0.85–1.05, y ±0.1, z constant (0.6 here: the 1.2 m box spans z 0–1.2).
    pub obstacle_region: Aabb,
    /// Shape of the sampled obstacle (paper: 0.07 × 0.1 × 1.2 m cuboid).
    pub obstacle_shape: ShapeSpec,
    /// Step at which a sampled obstacle appears (0 = present from the start).
    pub appear_step: u32,
    /// An obstacle due to appear after the start appears only once every arm collider is at
    /// least this far from it (m); 0 = exactly at its step, even around the arm.
    pub appear_clearance_m: f64,
    /// Goals closer than this to the obstacle surface (m) are rejected (the "forbidden zone").
    pub goal_margin_m: f64,
    /// Starts closer than this to the obstacle surface (m) are rejected.
    pub start_margin_m: f64,
    /// Whether a start must also leave every arm link clear of the obstacle.
    pub start_link_clearance: bool,
    /// Whether the arm posed at the goal must leave every link clear of the obstacle: a goal
    /// the arm cannot occupy without touching the obstacle is in the "forbidden zone".
    pub goal_link_clearance: bool,
    /// With `goal_link_clearance`: the smallest distance (m) every arm collider at the goal pose
    /// keeps from the obstacle (0 = not touching).
    pub goal_link_margin_m: f64,
    /// Draws before episode generation gives up.
    pub max_draws: u32,
    /// Velocity of the sampled obstacle (m/s), e.g. a person walking in.
    #[serde(skip_serializing_if = "is_zero3")]
    pub obstacle_velocity_mps: [f64; 3],
    /// With a velocity: the steps the obstacle moves before it stands still; `obstacle_region`
    /// then gives where it stands (its start is that point minus the travel), and the sampling
    /// rules are checked there. `None`: it moves all episode from the drawn point.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obstacle_move_steps: Option<u32>,
    /// Draw the sampled obstacle's appearance step uniformly from `appear_step ..= this` (training
    /// with sudden appearances); `None`: always `appear_step`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub appear_step_max: Option<u32>,
    /// Draw the obstacle's shape at random (the stress set) instead of `obstacle_shape`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_shape: Option<RandomShape>,
    /// Further obstacles drawn after the first, each from its own region.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub extra_obstacles: Vec<ExtraObstacle>,
}

fn is_zero3(v: &[f64; 3]) -> bool {
    *v == [0.0; 3]
}

/// Random obstacle shapes: a cuboid or a vertical cylinder with uniformly drawn sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomShape {
    /// Probability of a cylinder (else a cuboid).
    pub p_cylinder: f64,
    /// Smallest cuboid edge lengths x, y, z (m).
    pub cuboid_min_m: [f64; 3],
    /// Largest cuboid edge lengths x, y, z (m).
    pub cuboid_max_m: [f64; 3],
    /// Cylinder radius range (m).
    pub cylinder_radius_m: [f64; 2],
    /// Cylinder height range (m).
    pub cylinder_height_m: [f64; 2],
    /// Stand the shape on the floor (reference z = half its height) instead of using the
    /// region's z.
    pub on_floor: bool,
    /// Draw the yaw uniformly in [0, π).
    pub random_yaw: bool,
}

impl Default for RandomShape {
    fn default() -> Self {
        Self {
            p_cylinder: 0.5,
            cuboid_min_m: [0.03, 0.03, 0.4],
            cuboid_max_m: [0.25, 0.3, 1.4],
            cylinder_radius_m: [0.015, 0.15],
            cylinder_height_m: [0.4, 1.4],
            on_floor: true,
            random_yaw: true,
        }
    }
}

impl RandomShape {
    /// Draws one shape.
    pub fn draw(&self, rng: &mut rand_chacha::ChaCha8Rng) -> ShapeSpec {
        use rand::Rng;
        let u = |rng: &mut rand_chacha::ChaCha8Rng, lo: f64, hi: f64| {
            if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            }
        };
        if rng.random::<f64>() < self.p_cylinder {
            ShapeSpec::Cylinder {
                radius_m: u(rng, self.cylinder_radius_m[0], self.cylinder_radius_m[1]),
                height_m: u(rng, self.cylinder_height_m[0], self.cylinder_height_m[1]),
            }
        } else {
            ShapeSpec::Cuboid {
                size_m: [0, 1, 2].map(|i| u(rng, self.cuboid_min_m[i], self.cuboid_max_m[i])),
            }
        }
    }

    fn validate(&self, field: &str) -> Result<(), FieldError> {
        if !(0.0..=1.0).contains(&self.p_cylinder) {
            return Err(FieldError::new(
                format!("{field}.p_cylinder"),
                "a probability in [0, 1]",
                self.p_cylinder,
            ));
        }
        let ranges = [
            (
                "cuboid_min_m[0]",
                self.cuboid_min_m[0],
                self.cuboid_max_m[0],
            ),
            (
                "cuboid_min_m[1]",
                self.cuboid_min_m[1],
                self.cuboid_max_m[1],
            ),
            (
                "cuboid_min_m[2]",
                self.cuboid_min_m[2],
                self.cuboid_max_m[2],
            ),
            (
                "cylinder_radius_m[0]",
                self.cylinder_radius_m[0],
                self.cylinder_radius_m[1],
            ),
            (
                "cylinder_height_m[0]",
                self.cylinder_height_m[0],
                self.cylinder_height_m[1],
            ),
        ];
        for (name, lo, hi) in ranges {
            if !(lo > 0.0 && lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(FieldError::new(
                    format!("{field}.{name}"),
                    "a positive length no larger than its maximum (m)",
                    format!("{lo}..{hi}"),
                ));
            }
        }
        Ok(())
    }
}

/// A further obstacle of every sampled episode with an obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtraObstacle {
    /// Its shape.
    pub shape: ShapeSpec,
    /// Where its reference point is drawn uniformly (m).
    pub region: Aabb,
    /// Mirror the drawn y to the goal's side (the obstacle waits on the way to the goal).
    #[serde(default)]
    pub mirror_y_to_goal: bool,
    /// Earliest step it appears.
    #[serde(default)]
    pub appear_step: u32,
    /// Appear only once the TCP has passed the first obstacle (paper §3.2: "a cylinder placed
    /// after the first was avoided").
    #[serde(default)]
    pub appear_after_first: bool,
    /// Smallest gap to the obstacles drawn before it (m).
    #[serde(default = "default_gap")]
    pub min_gap_m: f64,
}

fn default_gap() -> f64 {
    0.15
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            max_steps: 50,
            p_obs: 0.9,
            p_gptp: 0.1,
            gptp_reading: GptpReading::Text,
            workspace: Aabb {
                min_m: [0.7, -0.45, 0.6],
                max_m: [1.05, 0.45, 0.9],
            },
            obstacle_region: Aabb {
                min_m: [0.85, -0.1, 0.6],
                max_m: [1.05, 0.1, 0.6],
            },
            obstacle_shape: ShapeSpec::paper_cuboid(),
            appear_step: 0,
            appear_clearance_m: 0.05,
            goal_margin_m: 0.05,
            start_margin_m: 0.05,
            start_link_clearance: true,
            goal_link_clearance: true,
            goal_link_margin_m: 0.0,
            max_draws: 10_000,
            obstacle_velocity_mps: [0.0; 3],
            obstacle_move_steps: None,
            appear_step_max: None,
            random_shape: None,
            extra_obstacles: Vec::new(),
        }
    }
}

/// Which of the paper's rewards (§2.3.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RewardKind {
    /// Agent#1: `R = −‖a − g‖ + R_obs`.
    #[default]
    Dobs,
    /// Agent#2: `R = −‖a − g‖ − w_dtr · d_tr`.
    Dtr,
    /// Both terms in one reward, `R = −‖a − g‖ + R_obs − w_dtr · d_tr`: the single agent the
    /// paper says cannot serve both goals (§2.3.4), for the ablation.
    Combined,
}

/// Reward weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Reward kind.
    pub kind: RewardKind,
    /// `w_obs` (paper 0.5).
    pub w_obs: f64,
    /// `d_robs` (m): R_obs is zero beyond this distance (paper 0.115).
    pub d_robs_m: f64,
    /// ε inside the logarithm (m) (paper 1e-5).
    pub log_eps_m: f64,
    /// `w_dtr` (paper 20).
    pub w_dtr: f64,
    /// Penalty per step with contact `c = 1` (paper's formulas: 0).
    pub w_contact: f64,
    /// Compute `R_obs` from the ground-truth `d_obs` even when the observation's `d_obs` comes
    /// from the sensor head: a training-time privilege of simulation (the reward is not needed
    /// on the robot), so that an agent that sees only the head learns to keep the whole arm clear.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub privileged_d_obs: bool,
    /// Look-ahead for a moving obstacle (s; 0 = the paper's `R_obs`): `R_obs` is evaluated on
    /// `d_obs − approach_lead_s · max(0, v_a)`, `v_a` the obstacle's own approach speed towards
    /// the TCP (m/s, info column `obstacle_approach`), the clearance it would leave this much
    /// later if it kept coming, so a narrow margin `d_robs_m` still gives a walking person room
    /// in proportion to its speed, and a standing obstacle none.
    #[serde(skip_serializing_if = "is_zero")]
    pub approach_lead_s: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            kind: RewardKind::Dobs,
            w_obs: 0.5,
            d_robs_m: 0.115,
            log_eps_m: 1e-5,
            w_dtr: 20.0,
            w_contact: 0.0,
            privileged_d_obs: false,
            approach_lead_s: 0.0,
        }
    }
}

/// Where `d_obs` (observation entry 9, `R_obs`, the decision block's signal) is measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleDistance {
    /// From the TCP to the nearest obstacle surface (paper §2.3.3).
    #[default]
    Tcp,
    /// The smallest distance from any arm collider (links and sensor head) to any obstacle.
    Arm,
}

/// Where `d_obs` comes from: the simulator's exact geometry or the simulated wrist sensor head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DObsSource {
    /// Exact distances from the scene (the paper's simulation, Table 1), as chosen by
    /// `obstacle_distance`.
    #[default]
    GroundTruth,
    /// The smallest valid reading of the simulated time-of-flight head (the paper's lab, Table
    /// 2), configured by `env.sensor_head`; `obstacle_distance` is then ignored, and the
    /// obstacle vector runs from the nearest-reading sensor to the point it implies.
    SensorHead,
}

/// How the sensor head's readings become `d_obs` (with `d_obs_source = "sensor_head"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeadDistance {
    /// The smallest usable reading: the range from a sensor's aperture (the paper's host).
    #[default]
    Range,
    /// The smallest distance from any point a usable reading implies (aperture + range along
    /// the axis) to any arm collider, the arm posed at the measured joint angles: the head's
    /// estimate of what `obstacle_distance = "arm"` gives with ground truth. A ring reads the
    /// range along its axes, so an obstacle beside the wrist or below the flange reads far
    /// while it is close to the arm; the host knows its own pose and geometry.
    Arm,
}

fn is_range(h: &HeadDistance) -> bool {
    *h == HeadDistance::Range
}

fn is_ground_truth(s: &DObsSource) -> bool {
    *s == DObsSource::GroundTruth
}

fn is_default_head(h: &SensorHeadConfig) -> bool {
    *h == SensorHeadConfig::default()
}

/// What the observation holds beyond the paper's 11 values. Extras are appended in the order of
/// the fields below, so entries 0–10 keep the paper's meaning whatever is enabled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationConfig {
    /// Where `d_obs` is measured from in ground-truth mode (default: the TCP, as the paper).
    pub obstacle_distance: ObstacleDistance,
    /// Where `d_obs` (and the obstacle vector) come from: observations, rewards and the decision
    /// block all use this source; step records keep the ground truth too.
    #[serde(skip_serializing_if = "is_ground_truth")]
    pub d_obs_source: DObsSource,
    /// How the head's readings become `d_obs` with `d_obs_source = "sensor_head"` (default:
    /// the smallest range, as the paper); ignored with ground truth.
    #[serde(skip_serializing_if = "is_range")]
    pub head_distance: HeadDistance,
    /// How long the host keeps the points the head's readings imply (s, base frame; default 0:
    /// this step's readings only), with `head_distance = "arm"` (ignored otherwise): `d_obs` is
    /// then the arm's distance to every point seen within this time. A radial ring stops
    /// seeing a surface once the wrist is beside it, which is when the wrist touches; a point
    /// seen a moment earlier is still there unless the obstacle moves.
    #[serde(skip_serializing_if = "is_zero")]
    pub head_memory_s: f64,
    /// Append `(goal − TCP) / control.max_step_m` (3 values, in steps): goal-relative inputs
    /// resolve millimetres that the raw coordinates (~1 m) bury.
    pub goal_delta: bool,
    /// Append the vector from the TCP to the nearest point of the nearest present obstacle (m,
    /// 3 values; zeros when none is present or it is beyond `absent_distance_m`): the direction a
    /// ring of range sensors gives, which a single distance does not.
    pub obstacle_vector: bool,
    /// Append the nearest obstacle point's approach speed towards the TCP (m/s, 1 value;
    /// positive when it closes in): `−(ḋ + n·v)` from the change of the obstacle vector over
    /// the last control period (`ḋ`, its length's rate; `n`, its direction) and the TCP
    /// velocity `v`, so the arm's own motion cancels and a static obstacle reads 0. A range
    /// sensor's range rate gives the same, which a single snapshot cannot: a person walking in
    /// and a pillar look alike without it. 0 at reset and when no obstacle is in range at
    /// either end of the period.
    pub obstacle_approach: bool,
    /// Append the extent of the obstacle nearest to the arm: its axis-aligned bounding box's
    /// min and max corners relative to the TCP (m, base frame, 6 values: min x, y, z, then max
    /// x, y, z; zeros when no obstacle is in range). With the sensor head, the box around the
    /// points this step's valid readings imply. The nearest point alone does not say which way
    /// around an obstacle is shorter or leaves room inside the workspace.
    #[serde(skip_serializing_if = "is_false")]
    pub obstacle_extent: bool,
    /// Append the gradient of `d_obs` with respect to the TCP position at the fixed tool
    /// orientation (∂d_obs/∂p, dimensionless, 3 values): where `d_obs` is the arm's clearance
    /// (`obstacle_distance = "arm"`, or the head read as the arm's distance) it comes from the
    /// nearest arm–obstacle point pair and the arm's Jacobians (`RobotModel::clearance_gradient`),
    /// so a TCP step that swings another link towards the obstacle shows; otherwise it is
    /// minus the obstacle vector's direction. Zeros when no obstacle is in range or the arm
    /// touches. Meant for the shield (which asks for it); agents trained without it are
    /// given the observation without these values.
    #[serde(skip_serializing_if = "is_false")]
    pub clearance_gradient: bool,
}

/// Whether a flag is off (serde's `skip_serializing_if` for flags that default to off).
pub(crate) fn is_false(b: &bool) -> bool {
    !*b
}

impl ObservationConfig {
    /// Where each quantity sits in the observation this configuration gives.
    pub fn layout(&self) -> ObservationLayout {
        let mut next = OBS_DIM;
        let mut take = |on: bool, n: usize| {
            on.then(|| {
                next += n;
                next - n..next
            })
        };
        let goal_delta = take(self.goal_delta, 3);
        let obstacle_vector = take(self.obstacle_vector, 3);
        let obstacle_approach = take(self.obstacle_approach, 1).map(|r| r.start);
        let obstacle_extent = take(self.obstacle_extent, 6);
        let clearance_gradient = take(self.clearance_gradient, 3);
        ObservationLayout {
            tcp: 0..3,
            velocity: 3..6,
            goal: 6..9,
            d_obs: 9,
            contact: 10,
            goal_delta,
            obstacle_vector,
            obstacle_approach,
            obstacle_extent,
            clearance_gradient,
            len: next,
        }
    }

    /// Length of the observation: the paper's 11 values, then the goal delta, the obstacle
    /// vector, the approach speed, the obstacle's extent and the clearance gradient when
    /// enabled (in that order, as `ReachAvoidEnv` writes them).
    pub fn obs_dim(&self) -> usize {
        self.layout().len
    }
}

/// The observation's entries by name (f32 values, SI units): the paper's 11 values first —
/// TCP position (m), TCP velocity (m/s), goal (m), `d_obs` (m), contact `c` (0/1) — then the
/// enabled extras. Controllers read observations through this, never by literal index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObservationLayout {
    /// TCP position x, y, z (m).
    pub tcp: std::ops::Range<usize>,
    /// TCP linear velocity (m/s, mean over the last control period).
    pub velocity: std::ops::Range<usize>,
    /// Goal x, y, z (m).
    pub goal: std::ops::Range<usize>,
    /// `d_obs` (m), the decision block's signal.
    pub d_obs: usize,
    /// Contact flag `c` (0/1).
    pub contact: usize,
    /// (goal − TCP) / `control.max_step_m` (steps), when enabled.
    pub goal_delta: Option<std::ops::Range<usize>>,
    /// TCP → nearest obstacle point (m), when enabled.
    pub obstacle_vector: Option<std::ops::Range<usize>>,
    /// The nearest obstacle point's approach speed (m/s), when enabled.
    pub obstacle_approach: Option<usize>,
    /// The nearest obstacle's bounding box corners relative to the TCP (m, min then max),
    /// when enabled.
    pub obstacle_extent: Option<std::ops::Range<usize>>,
    /// ∂d_obs/∂p (dimensionless), when enabled; always last.
    pub clearance_gradient: Option<std::ops::Range<usize>>,
    /// Number of entries.
    pub len: usize,
}

impl ObservationLayout {
    /// This layout without the clearance gradient (which is always last): what a controller
    /// inside the shield reads.
    pub fn without_clearance_gradient(&self) -> Self {
        let mut l = self.clone();
        if let Some(r) = l.clearance_gradient.take() {
            l.len = r.start;
        }
        l
    }

    /// The entries an agent trained without them can be fed an observation without, each a
    /// contiguous range: the approach speed with the obstacle's extent after it, the extent
    /// alone, the approach speed alone (whichever are enabled). An Agent#2 trained without them
    /// thus drives beside an Agent#1 that reads them.
    pub fn droppable_extras(&self) -> Vec<std::ops::Range<usize>> {
        let approach = self.obstacle_approach.map(|i| i..i + 1);
        let mut out = Vec::new();
        if let (Some(a), Some(e)) = (&approach, &self.obstacle_extent) {
            out.push(a.start..e.end);
        }
        out.extend(self.obstacle_extent.clone());
        out.extend(approach);
        out
    }

    /// The three values of `part` in `obs`.
    pub fn xyz(obs: &[f32], part: &std::ops::Range<usize>) -> [f32; 3] {
        [obs[part.start], obs[part.start + 1], obs[part.start + 2]]
    }
}

/// When an episode terminates before the time limit (paper: never).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TerminationConfig {
    /// Terminate when ‖a − g‖ is below this (m); `None` = never.
    pub success_m: Option<f64>,
    /// Terminate on contact.
    pub on_contact: bool,
}

/// The whole environment configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Robot.
    pub robot: RobotConfig,
    /// Control.
    pub control: ControlConfig,
    /// Episode generation.
    pub episode: EpisodeConfig,
    /// Reward.
    pub reward: RewardConfig,
    /// Termination.
    pub termination: TerminationConfig,
    /// Observation layout and `d_obs` source.
    pub observation: ObservationConfig,
    /// `d_obs` reported when no obstacle is present, and the cap on `d_obs` (m). Default 1.5,
    /// the sensor head's range.
    pub absent_distance_m: f64,
    /// The simulated wrist sensor head (used when `observation.d_obs_source = "sensor_head"`).
    #[serde(skip_serializing_if = "is_default_head")]
    pub sensor_head: SensorHeadConfig,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            robot: RobotConfig::default(),
            control: ControlConfig::default(),
            episode: EpisodeConfig::default(),
            reward: RewardConfig::default(),
            termination: TerminationConfig::default(),
            observation: ObservationConfig::default(),
            absent_distance_m: 1.5,
            sensor_head: SensorHeadConfig::default(),
        }
    }
}

/// `Ok` when `v` is a positive finite number, else an error naming `field`.
fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    check::positive(v).map_err(|expected| FieldError::new(field, expected, v))
}

/// `Ok` when `v` is a probability in [0, 1], else an error naming `field`.
fn probability(field: &str, v: f64) -> Result<(), FieldError> {
    check::probability(v).map_err(|expected| FieldError::new(field, expected, v))
}

/// `Ok` when `v` is a non-negative finite number, else an error naming `field`.
fn non_negative(field: &str, v: f64) -> Result<(), FieldError> {
    check::non_negative(v).map_err(|expected| FieldError::new(field, expected, v))
}

impl EnvConfig {
    /// The paper's setting (the defaults).
    pub fn paper() -> Self {
        Self::default()
    }

    /// Checks every numeric field; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.validate_control()?;
        self.validate_robot()?;
        self.validate_episode()?;
        self.validate_reward_and_rest()
    }

    fn validate_control(&self) -> Result<(), FieldError> {
        let c = &self.control;
        positive("control.max_step_m", c.max_step_m)?;
        positive("control.control_dt_s", c.control_dt_s)?;
        positive("control.physics.dt_s", c.physics.dt_s)?;
        if c.physics.dt_s > c.control_dt_s {
            return Err(FieldError::new(
                "control.physics.dt_s",
                format!("at most control.control_dt_s = {}", c.control_dt_s),
                c.physics.dt_s,
            ));
        }
        positive("control.physics.stiffness", c.physics.stiffness)?;
        non_negative("control.physics.damping", c.physics.damping)?;
        non_negative("control.physics.gravity_mps2", c.physics.gravity_mps2)?;
        Ok(())
    }

    fn validate_robot(&self) -> Result<(), FieldError> {
        let r = &self.robot;
        if !(r.speed_scale > 0.0 && r.speed_scale <= 1.0) {
            return Err(FieldError::new(
                "robot.speed_scale",
                "a fraction in (0, 1]",
                r.speed_scale,
            ));
        }
        for (i, v) in r.home_deg.iter().enumerate() {
            if !v.is_finite() {
                return Err(FieldError::new(
                    format!("robot.home_deg[{i}]"),
                    "a finite angle (deg)",
                    v,
                ));
            }
        }
        if let Some(rpy) = r.tool_rpy_rad {
            if rpy.iter().any(|v| !v.is_finite()) {
                return Err(FieldError::new(
                    "robot.tool_rpy_rad",
                    "three finite angles (rad)",
                    format!("{rpy:?}"),
                ));
            }
        }
        if r.ik.max_iters == 0 {
            return Err(FieldError::new("robot.ik.max_iters", "at least 1", 0));
        }
        positive("robot.ik.tol_pos_m", r.ik.tol_pos_m)?;
        positive("robot.ik.tol_rot_rad", r.ik.tol_rot_rad)?;
        non_negative("robot.ik.damping", r.ik.damping)?;
        non_negative("robot.ik.rot_weight_m", r.ik.rot_weight_m)?;
        non_negative("observation.head_memory_s", self.observation.head_memory_s)?;
        Ok(())
    }

    fn validate_episode(&self) -> Result<(), FieldError> {
        let e = &self.episode;
        if e.max_steps == 0 {
            return Err(FieldError::new("episode.max_steps", "at least 1", 0));
        }
        probability("episode.p_obs", e.p_obs)?;
        probability("episode.p_gptp", e.p_gptp)?;
        e.workspace.validate("episode.workspace", false)?;
        e.obstacle_region
            .validate("episode.obstacle_region", true)?;
        non_negative("episode.goal_margin_m", e.goal_margin_m)?;
        non_negative("episode.goal_link_margin_m", e.goal_link_margin_m)?;
        non_negative("episode.appear_clearance_m", e.appear_clearance_m)?;
        non_negative("episode.start_margin_m", e.start_margin_m)?;
        if e.max_draws == 0 {
            return Err(FieldError::new("episode.max_draws", "at least 1", 0));
        }
        if let Some(m) = e.appear_step_max {
            if m < e.appear_step || m >= e.max_steps {
                return Err(FieldError::new(
                    "episode.appear_step_max",
                    format!(
                        "a step from appear_step ({}) to max_steps − 1 ({})",
                        e.appear_step,
                        e.max_steps.saturating_sub(1)
                    ),
                    m,
                ));
            }
        }
        e.obstacle_shape
            .validate("episode.obstacle_shape")
            .map_err(|s| FieldError::new(s.field, s.expected, s.found))?;
        if e.obstacle_velocity_mps.iter().any(|v| !v.is_finite()) {
            return Err(FieldError::new(
                "episode.obstacle_velocity_mps",
                "three finite numbers (m/s)",
                format!("{:?}", e.obstacle_velocity_mps),
            ));
        }
        if let Some(rs) = &e.random_shape {
            rs.validate("episode.random_shape")?;
        }
        for (i, x) in e.extra_obstacles.iter().enumerate() {
            let f = format!("episode.extra_obstacles[{i}]");
            x.shape
                .validate(&format!("{f}.shape"))
                .map_err(|s| FieldError::new(s.field, s.expected, s.found))?;
            x.region.validate(&format!("{f}.region"), true)?;
            non_negative(&format!("{f}.min_gap_m"), x.min_gap_m)?;
        }
        if e.p_obs > 0.0 {
            // The obstacle must be able to matter: the region swept by its reference point,
            // grown by the shape's extent, has to overlap the workspace box.
            let (lo, hi) = e.obstacle_shape.local_bounds();
            let overlaps = (0..3).all(|i| {
                e.obstacle_region.max_m[i] + hi[i] >= e.workspace.min_m[i]
                    && e.obstacle_region.min_m[i] + lo[i] <= e.workspace.max_m[i]
            });
            if !overlaps {
                return Err(FieldError::new(
                    "episode.obstacle_region",
                    "a region where the obstacle reaches into episode.workspace",
                    format!(
                        "{:?}..{:?}",
                        e.obstacle_region.min_m, e.obstacle_region.max_m
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validate_reward_and_rest(&self) -> Result<(), FieldError> {
        let w = &self.reward;
        non_negative("reward.w_obs", w.w_obs)?;
        non_negative("reward.d_robs_m", w.d_robs_m)?;
        positive("reward.log_eps_m", w.log_eps_m)?;
        non_negative("reward.w_dtr", w.w_dtr)?;
        non_negative("reward.w_contact", w.w_contact)?;
        non_negative("reward.approach_lead_s", w.approach_lead_s)?;
        if let Some(s) = self.termination.success_m {
            positive("termination.success_m", s)?;
        }
        positive("absent_distance_m", self.absent_distance_m)?;
        self.sensor_head.validate()?;
        Ok(())
    }

    /// Parses TOML text (unknown fields rejected) and validates it.
    pub fn from_toml(text: &str) -> Result<Self, FieldError> {
        // Start from the paper defaults so that omitted top-level fields keep them.
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Partial {
            #[serde(default)]
            robot: Option<RobotConfig>,
            #[serde(default)]
            control: Option<ControlConfig>,
            #[serde(default)]
            episode: Option<EpisodeConfig>,
            #[serde(default)]
            reward: Option<RewardConfig>,
            #[serde(default)]
            termination: Option<TerminationConfig>,
            #[serde(default)]
            observation: Option<ObservationConfig>,
            #[serde(default)]
            absent_distance_m: Option<f64>,
            #[serde(default)]
            sensor_head: Option<SensorHeadConfig>,
        }
        let p: Partial = toml::from_str(text).map_err(|e| {
            FieldError::new(
                e.span().map_or("<toml>".to_string(), |s| {
                    format!("byte {}..{}", s.start, s.end)
                }),
                "a valid environment table",
                e.message(),
            )
        })?;
        let d = Self::paper();
        let cfg = Self {
            robot: p.robot.unwrap_or(d.robot),
            control: p.control.unwrap_or(d.control),
            episode: p.episode.unwrap_or(d.episode),
            reward: p.reward.unwrap_or(d.reward),
            termination: p.termination.unwrap_or(d.termination),
            observation: p.observation.unwrap_or(d.observation),
            absent_distance_m: p.absent_distance_m.unwrap_or(d.absent_distance_m),
            sensor_head: p.sensor_head.unwrap_or(d.sensor_head),
        };
        cfg.validate()?;
        Ok(cfg)
    }
}
