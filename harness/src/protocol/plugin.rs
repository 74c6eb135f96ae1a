//! The external-process plugin protocol: JSON lines over the driver's stdin (requests from the
//! harness) and stdout (one reply per request). Documented for driver authors in
//! `docs/plugins.md`; version [`VERSION`]. Units: m, m/s, rad; base frame.

use serde::{Deserialize, Serialize};

/// Protocol version.
pub const VERSION: u32 = 1;

/// A request, tagged by `op`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    /// First message: versions and the setting (a driver may ignore `env`).
    Hello {
        /// Protocol version of the harness.
        version: u32,
        /// Joints of the robot model the harness plans with.
        dof: usize,
        /// Control period (s).
        control_dt_s: f64,
        /// The harness's environment configuration (JSON of the scenario's `env` table).
        env: serde_json::Value,
        /// Seed for the driver's own random draws.
        seed: u64,
    },
    /// Bring the arm to rest at `start_m` with the tool orientation given; start the episode.
    Reset {
        /// Start TCP position (m).
        start_m: [f64; 3],
        /// Goal TCP position (m), for drivers that simulate obstacles appearing "after".
        goal_m: [f64; 3],
        /// Tool orientation as a unit quaternion (x, y, z, w).
        tool_xyzw: [f64; 4],
        /// Obstacles (the scenario's shapes; drivers of real arms may ignore them).
        obstacles: serde_json::Value,
        /// New seed for the driver's random draws, when the harness reseeded.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
    },
    /// Move towards `target_m` for one control period.
    Step {
        /// TCP target (m): current TCP + the action's displacement, inside the workspace.
        target_m: [f64; 3],
        /// The displacement (m) relative to the last reported TCP.
        delta_m: [f64; 3],
    },
    /// Report the current state without moving.
    State,
    /// End the session; the driver replies and exits.
    Stop,
}

/// Ground truth a driver may report (it knows the obstacles).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireTruth {
    /// TCP–obstacle distance (m).
    pub d_obs_m: f64,
    /// Whether any link touches an obstacle.
    pub contact: bool,
    /// Smallest link–obstacle distance, the clearance (m); `clearance_m` is read as
    /// the same (its name before 2026-12-24).
    #[serde(alias = "clearance_m")]
    pub clearance_m: f64,
    /// Obstacles present.
    pub present: usize,
    /// TCP → nearest obstacle point (m).
    pub obstacle_vec_m: [f64; 3],
}

/// One sensor reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireReading {
    /// Range (m).
    pub range_m: f64,
    /// VL53L1X range status (0 valid).
    pub status: u8,
    /// Sensor aperture (m).
    pub origin_m: [f64; 3],
    /// Unit viewing direction.
    pub direction: [f64; 3],
}

/// The measured state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireState {
    /// TCP position (m).
    pub tcp_m: [f64; 3],
    /// TCP orientation (x, y, z, w).
    pub tcp_xyzw: [f64; 4],
    /// TCP velocity (m/s).
    pub vel_mps: [f64; 3],
    /// Joints (rad).
    pub q: Vec<f64>,
    /// Ground truth, when the driver knows the obstacles.
    #[serde(default)]
    pub truth: Option<WireTruth>,
    /// Head readings, when the driver has a head.
    #[serde(default)]
    pub head: Option<Vec<WireReading>>,
    /// IK error of the step (m).
    #[serde(default)]
    pub ik_err_m: f64,
    /// Whether speed limits shortened the step.
    #[serde(default)]
    pub speed_limited: bool,
}

/// A reply: `ok` with the state (or the hello fields), or a fault.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reply {
    /// Whether the request succeeded.
    pub ok: bool,
    /// Hello: the driver's protocol version.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<u32>,
    /// Hello: the driver's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Reset, step, state: the state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<WireState>,
    /// `ok = false`: what failed. `episode = true` marks a refused episode (e.g. unreachable
    /// start; the arm did not move) rather than a fault.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// See `error`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub episode: bool,
}
