//! An external driver process as a backend: the harness spawns `command` and speaks the JSON
//! lines protocol of [`crate::protocol::plugin`] (`docs/plugins.md`) over its stdin/stdout, so
//! a ROS node or a Python script can drive any robot. Every reply must arrive within
//! `timeout_s`; a missing reply, a driver that exits, a malformed line or an `ok: false` reply
//! stops the run with a fault naming it.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Duration;

use super::{Backend, BackendConfig, BackendError, BackendState, EpisodeStart, Health};
use crate::config::{EnvConfig, FieldError};
use crate::protocol::pipe::{LineProcess, PipeError};
use crate::protocol::plugin::{Reply, Request, WireState, VERSION};
use crate::sim::obstacle::Measurement;
use crate::sim::robot::RobotModel;
use crate::sim::tof::Reading;

const NAME: &str = "process";

/// `[backend.process]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessConfig {
    /// Program and arguments, e.g. `["python3", "my_driver.py"]`; the program `harness` means
    /// this executable (so `["harness", "emulate", "driver"]` is the reference driver).
    pub command: Vec<String>,
    /// Longest wait for one reply (s).
    pub timeout_s: f64,
}

impl Default for ProcessConfig {
    fn default() -> Self {
        Self {
            command: Vec::new(),
            timeout_s: 10.0,
        }
    }
}

impl ProcessConfig {
    /// Checks the values (`command` is required when `active`).
    pub fn validate(&self, active: bool) -> Result<(), FieldError> {
        if active && self.command.is_empty() {
            return Err(FieldError::new(
                "backend.process.command",
                "the driver's program and arguments, e.g. [\"python3\", \"driver.py\"]",
                "[]",
            ));
        }
        if !(self.timeout_s > 0.0 && self.timeout_s.is_finite()) {
            return Err(FieldError::new(
                "backend.process.timeout_s",
                "a positive finite time (s)",
                self.timeout_s,
            ));
        }
        Ok(())
    }
}

/// The process backend.
pub struct ProcessBackend {
    env: EnvConfig,
    cfg: ProcessConfig,
    dof: usize,
    child: Option<LineProcess>,
    seed: Option<u64>,
    last_tcp: [f64; 3],
    fault: Option<String>,
    stopped: bool,
}

impl ProcessBackend {
    /// A backend that will spawn `backend.process.command` at the first reset.
    pub fn new(
        env: &EnvConfig,
        backend: &BackendConfig,
        model: Arc<RobotModel>,
    ) -> Result<Self, FieldError> {
        backend.process.validate(true)?;
        Ok(Self {
            env: env.clone(),
            cfg: backend.process.clone(),
            dof: model.dof(),
            child: None,
            seed: None,
            last_tcp: [0.0; 3],
            fault: None,
            stopped: false,
        })
    }

    fn spawn(&mut self) -> Result<(), BackendError> {
        self.child =
            Some(LineProcess::spawn(&self.cfg.command).map_err(|e| BackendError::fault(NAME, e))?);
        self.stopped = false;
        let env = serde_json::to_value(&self.env)
            .map_err(|e| BackendError::fault(NAME, format!("env as JSON: {e}")))?;
        let hello = self.call(&Request::Hello {
            version: VERSION,
            dof: self.dof,
            control_dt_s: self.env.control.control_dt_s,
            env,
            seed: self.seed.unwrap_or(0),
        })?;
        if hello.version != Some(VERSION) {
            return Err(BackendError::fault(
                NAME,
                format!(
                    "driver speaks protocol version {:?}, the harness {VERSION}",
                    hello.version
                ),
            ));
        }
        Ok(())
    }

    /// Sends one request and waits for its reply.
    fn call(&mut self, req: &Request) -> Result<Reply, BackendError> {
        let op = serde_json::to_value(req)
            .ok()
            .and_then(|v| v.get("op").and_then(|o| o.as_str().map(String::from)))
            .unwrap_or_default();
        let Some(child) = &mut self.child else {
            return Err(BackendError::fault(NAME, "driver not running"));
        };
        let line = serde_json::to_string(req)
            .map_err(|e| BackendError::fault(NAME, format!("encoding {op}: {e}")))?;
        let timeout = Duration::from_secs_f64(self.cfg.timeout_s);
        let text = child.call(&op, &line, timeout).map_err(|e| {
            let hint = match e {
                PipeError::Timeout { .. } => " (backend.process.timeout_s)",
                _ => "",
            };
            BackendError::fault(NAME, format!("driver {e}{hint}"))
        })?;
        let reply: Reply = serde_json::from_str(&text).map_err(|e| {
            BackendError::fault(NAME, format!("malformed reply to `{op}`: {e}: {text:.200}"))
        })?;
        if !reply.ok {
            let why = reply.error.unwrap_or_else(|| "no reason given".into());
            return Err(if reply.episode {
                BackendError::Episode(why)
            } else {
                BackendError::fault(NAME, format!("driver reported on `{op}`: {why}"))
            });
        }
        Ok(reply)
    }

    fn state_of(&mut self, reply: Reply, op: &str) -> Result<BackendState, BackendError> {
        let s: WireState = reply
            .state
            .ok_or_else(|| BackendError::fault(NAME, format!("reply to `{op}` without a state")))?;
        if s.q.len() != self.dof || s.tcp_m.iter().chain(&s.q).any(|v| !v.is_finite()) {
            return Err(BackendError::fault(
                NAME,
                format!(
                    "reply to `{op}`: expected {} finite joints and a finite TCP",
                    self.dof
                ),
            ));
        }
        let [x, y, z, w] = s.tcp_xyzw;
        let tcp = Isometry3::from_parts(
            Translation3::new(s.tcp_m[0], s.tcp_m[1], s.tcp_m[2]),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        );
        self.last_tcp = s.tcp_m;
        let head: Option<Vec<Reading>> = s.head.map(|h| {
            h.into_iter()
                .map(|r| Reading {
                    range_m: r.range_m,
                    status: r.status,
                    origin_m: r.origin_m,
                    direction: r.direction,
                })
                .collect()
        });
        let max = self.env.sensor_head.max_range_m;
        let head_nearest = head.as_ref().and_then(|h| {
            h.iter()
                .filter(|r| r.usable(max))
                .min_by(|a, b| a.range_m.total_cmp(&b.range_m))
                .map(|r| (r.range_m, r.direction.map(|d| d * r.range_m)))
        });
        Ok(BackendState {
            tcp,
            vel_mps: s.vel_mps,
            q: s.q,
            truth: s.truth.map(|t| Measurement {
                d_obs_m: t.d_obs_m,
                contact: t.contact,
                clearance_m: t.clearance_m,
                present: t.present,
                obstacle_vec_m: t.obstacle_vec_m,
                nearest_pair: None,
                nearest_box_m: None,
            }),
            head,
            head_nearest,
            ik_err_m: s.ik_err_m,
            speed_limited: s.speed_limited,
        })
    }

    fn guard(
        &mut self,
        r: Result<BackendState, BackendError>,
    ) -> Result<BackendState, BackendError> {
        if let Err(BackendError::Fault { what, .. }) = &r {
            self.fault.get_or_insert_with(|| what.clone());
            self.kill();
        }
        r
    }

    fn kill(&mut self) {
        if let Some(child) = self.child.take() {
            child.close();
        }
    }
}

impl Backend for ProcessBackend {
    fn name(&self) -> &'static str {
        NAME
    }

    fn exclusive(&self) -> bool {
        true
    }

    fn reseed(&mut self, seed: u64) -> Result<(), BackendError> {
        self.seed = Some(seed);
        Ok(())
    }

    fn reset(
        &mut self,
        ep: &EpisodeStart,
        tool: &UnitQuaternion<f64>,
    ) -> Result<BackendState, BackendError> {
        if let Some(f) = &self.fault {
            return Err(BackendError::fault(NAME, format!("stopped after: {f}")));
        }
        if self.child.is_none() {
            if let Err(e) = self.spawn() {
                return self.guard(Err(e));
            }
        }
        let q = tool.quaternion();
        let obstacles = serde_json::to_value(&ep.obstacles)
            .map_err(|e| BackendError::fault(NAME, format!("obstacles as JSON: {e}")))?;
        let req = Request::Reset {
            start_m: ep.start_m,
            goal_m: ep.goal_m,
            tool_xyzw: [q.i, q.j, q.k, q.w],
            obstacles,
            seed: self.seed.take(),
        };
        let r = self.call(&req).and_then(|rep| self.state_of(rep, "reset"));
        self.guard(r)
    }

    fn step(&mut self, target: &Isometry3<f64>) -> Result<BackendState, BackendError> {
        if let Some(f) = &self.fault {
            return Err(BackendError::fault(NAME, format!("stopped after: {f}")));
        }
        let t: [f64; 3] = target.translation.vector.into();
        let req = Request::Step {
            target_m: t,
            delta_m: [0, 1, 2].map(|i| t[i] - self.last_tcp[i]),
        };
        let r = self.call(&req).and_then(|rep| self.state_of(rep, "step"));
        self.guard(r)
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        if self.stopped || self.child.is_none() {
            return Ok(());
        }
        self.stopped = true;
        let r = self.call(&Request::Stop).map(|_| ());
        self.kill();
        r
    }

    fn health(&self) -> Health {
        match &self.fault {
            Some(f) => Health::Faulted(f.clone()),
            None => Health::Ok,
        }
    }
}

impl Drop for ProcessBackend {
    fn drop(&mut self) {
        let _ = self.stop();
        self.kill();
    }
}
