//! Backends: whatever moves the arm. The environment talks to one [`Backend`] and has no
//! branch on which: the simulator ([`sim::SimBackend`]), a Mitsubishi controller over MELFA
//! real-time external control ([`melfa::MelfaBackend`]), or an external driver process speaking
//! JSON lines ([`process::ProcessBackend`]). Backends know nothing of rewards, runs or reports.
//!
//! The contract of one control step: the environment hands the backend the TCP target of the
//! step (current TCP + the action's displacement, clipped to the workspace, m, base frame, tool
//! orientation fixed); the backend moves the arm for one control period and returns the measured
//! state. A backend that can no longer move the arm safely returns [`BackendError::Fault`]; the
//! run then stops (it never goes on to the next episode).

pub mod head_link;
pub mod melfa;
pub mod process;
pub mod sim;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::sim::obstacle::Measurement;
use crate::sim::tof::Reading;
pub use crate::sim::world::EpisodeStart;

/// The measured state after a reset or a step.
#[derive(Debug, Clone, PartialEq)]
pub struct BackendState {
    /// Measured TCP pose (m, base frame).
    pub tcp: Isometry3<f64>,
    /// Measured TCP velocity (m/s): the displacement over the last control step divided by the
    /// control period (zero after a reset).
    pub vel_mps: [f64; 3],
    /// Measured joint angles (rad).
    pub q: Vec<f64>,
    /// Ground truth where the backend knows the obstacles (the simulator; hardware with
    /// virtual obstacles): TCP distance, contact, arm clearance. `None` on real obstacles.
    pub truth: Option<Measurement>,
    /// The sensor head's held readings, when the backend has a head (simulated or serial).
    pub head: Option<Vec<Reading>>,
    /// The head's `d_obs`: smallest usable reading (m) and the vector to that point (m); `None`
    /// without a head or when no sensor sees a target.
    pub head_nearest: Option<(f64, [f64; 3])>,
    /// Remaining IK position error of the step's target (m).
    pub ik_err_m: f64,
    /// Whether the joint speed limits shortened the step.
    pub speed_limited: bool,
}

/// Why a backend stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The backend can no longer move the arm safely (lost link, limit, stale or too-close
    /// sensor, driver error); it has stopped the arm (sent END where it could).
    #[error("{backend} fault: {what}")]
    Fault {
        /// Backend name (`sim`, `melfa`, `process`).
        backend: &'static str,
        /// What happened, naming the fault.
        what: String,
    },
    /// The episode cannot start (e.g. the start is unreachable); the arm was not moved.
    #[error("{0}")]
    Episode(String),
}

impl BackendError {
    /// A fault of `backend`.
    pub fn fault(backend: &'static str, what: impl Into<String>) -> Self {
        Self::Fault {
            backend,
            what: what.into(),
        }
    }
}

/// Health of a backend.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Health {
    /// Ready to move.
    Ok,
    /// Stopped after a fault (the message names it); no further motion is possible.
    Faulted(String),
}

/// Whatever moves the arm.
pub trait Backend: Send {
    /// Short name (`sim`, `melfa`, `process`).
    fn name(&self) -> &'static str;

    /// Whether runs must be exclusive: one episode at a time through this backend kind (a
    /// real robot). The runner then runs such jobs one after another.
    fn exclusive(&self) -> bool {
        false
    }

    /// Seeds the backend's own random draws (simulated sensor noise), from the environment's
    /// seed.
    fn reseed(&mut self, _seed: u64) -> Result<(), BackendError> {
        Ok(())
    }

    /// Brings the arm to rest at the episode's start with the tool orientation given, and
    /// starts the episode's obstacles (where the backend simulates them).
    fn reset(
        &mut self,
        ep: &EpisodeStart,
        tool: &nalgebra::UnitQuaternion<f64>,
    ) -> Result<BackendState, BackendError>;

    /// Moves the TCP towards `target` (m, base frame; already inside the workspace) for one
    /// control period.
    fn step(&mut self, target: &Isometry3<f64>) -> Result<BackendState, BackendError>;

    /// Ends the session (the MELFA END packet, the driver's `stop`). Idempotent.
    fn stop(&mut self) -> Result<(), BackendError>;

    /// Current health.
    fn health(&self) -> Health;

    /// Which of the episode's obstacles are present now, bit i for obstacle i (spec order, the
    /// first 64), where the backend simulates them; `None` where it reports a count only.
    fn present_mask(&self) -> Option<u64> {
        None
    }
}

impl Backend for Box<dyn Backend> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn exclusive(&self) -> bool {
        (**self).exclusive()
    }
    fn reseed(&mut self, seed: u64) -> Result<(), BackendError> {
        (**self).reseed(seed)
    }
    fn reset(
        &mut self,
        ep: &EpisodeStart,
        tool: &nalgebra::UnitQuaternion<f64>,
    ) -> Result<BackendState, BackendError> {
        (**self).reset(ep, tool)
    }
    fn step(&mut self, target: &Isometry3<f64>) -> Result<BackendState, BackendError> {
        (**self).step(target)
    }
    fn stop(&mut self) -> Result<(), BackendError> {
        (**self).stop()
    }
    fn health(&self) -> Health {
        (**self).health()
    }
    fn present_mask(&self) -> Option<u64> {
        (**self).present_mask()
    }
}

/// Which backend a scenario's evaluation uses (`[backend] kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The simulator (training always uses it).
    #[default]
    Sim,
    /// A Mitsubishi controller over MELFA real-time external control (UDP).
    Melfa,
    /// An external driver process speaking JSON lines ([`process`], `docs/plugins.md`).
    Process,
}

/// Where a hardware backend's obstacles are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleSource {
    /// The episode's obstacles exist only in the harness, placed into the simulator's scene
    /// around the measured arm: ground truth, contact and a simulated head come from it (an
    /// emulated run, or a dry run of a real arm in free space).
    #[default]
    Virtual,
    /// Physical obstacles: `d_obs` only from the serial sensor head (`backend.head.kind =
    /// "serial"`, `env.observation.d_obs_source = "sensor_head"`); no ground truth, no contact.
    Real,
}

/// The `[backend]` table of a scenario: what moves the arm during evaluation.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BackendConfig {
    /// Backend kind.
    pub kind: BackendKind,
    /// Obstacles of hardware backends.
    pub obstacles: ObstacleSource,
    /// MELFA real-time external control settings (`kind = "melfa"`).
    pub melfa: melfa::MelfaConfig,
    /// External process settings (`kind = "process"`).
    pub process: process::ProcessConfig,
    /// The sensor head of hardware backends.
    pub head: head_link::HeadLinkConfig,
}

impl BackendConfig {
    /// Whether this is the default (the simulator with default settings); such a table is not
    /// written into frozen configurations, so results keep their configuration hashes.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Whether jobs with this backend must run one at a time.
    pub fn exclusive(&self) -> bool {
        self.kind != BackendKind::Sim
    }

    /// Checks the values; the error names the field (relative to `backend`).
    pub fn validate(&self) -> Result<(), crate::config::FieldError> {
        self.melfa.validate()?;
        self.process.validate(self.kind == BackendKind::Process)?;
        self.head.validate()?;
        if self.kind == BackendKind::Melfa
            && self.obstacles == ObstacleSource::Real
            && self.head.kind != head_link::HeadLinkKind::Serial
        {
            return Err(crate::config::FieldError::new(
                "backend.head.kind",
                "\"serial\" when backend.obstacles = \"real\" (the head is the only obstacle sensor)",
                "\"simulated\"",
            ));
        }
        Ok(())
    }
}

/// The joint configuration an episode starts from, the same on every backend: IK of the start
/// position with the tool orientation `tool`, from the home pose `home` (rad).
pub fn start_configuration(
    model: &crate::sim::robot::RobotModel,
    ep: &EpisodeStart,
    tool: &nalgebra::UnitQuaternion<f64>,
    home: &[f64],
    ik: &crate::sim::robot::IkOptions,
) -> Result<crate::sim::robot::IkSolution, BackendError> {
    let sol = model.ik_at(ep.start_m, tool, home, home, ik);
    if !sol.converged {
        return Err(BackendError::Episode(format!(
            "start {:?} is unreachable with the fixed tool orientation (IK error {:.2} mm)",
            ep.start_m,
            sol.pos_err_m * 1e3
        )));
    }
    Ok(sol)
}

/// The backend of `cfg` for an environment `env` on `model` at rest at `home` (rad).
pub fn build(
    cfg: &BackendConfig,
    env: &crate::config::EnvConfig,
    model: std::sync::Arc<crate::sim::robot::RobotModel>,
    home: &[f64],
    env_seed: u64,
) -> Result<Box<dyn Backend>, crate::config::BuildError> {
    Ok(match cfg.kind {
        BackendKind::Sim => Box::new(sim::SimBackend::new(env, model, home, env_seed)?),
        BackendKind::Melfa => Box::new(melfa::MelfaBackend::new(env, cfg, model, home, env_seed)?),
        BackendKind::Process => Box::new(process::ProcessBackend::new(env, cfg, model)?),
    })
}
