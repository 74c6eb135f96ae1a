//! A Mitsubishi MELFA controller driven through real-time external control (`Mxt`, UDP, the
//! 196-byte packet of [`crate::protocol::mxt`]).
//!
//! Sequence: a first packet without motion (NULL, `CCount` 0) whose reply gives the current
//! joints; then one MOVE packet per controller cycle carrying the **absolute** joint target of
//! that cycle; END when the session stops (normal stop, fault, Ctrl-C, drop). Each control step
//! of the environment is planned with the simulator's IK and speed limits ([`plan_step`]) and
//! spread over `ceil(control_dt_s / period_s)` cycles. Before any packet leaves, the cycle's
//! target is checked against the joint limits, the per-cycle joint increment (clamped, direction
//! kept) and the safety box (the workspace grown by a margin, on the TCP of the target); a target
//! that fails is never sent: the session ends with a fault.
//!
//! Absolute targets make a resend idempotent, so a missing reply (timeout) is answered by
//! sending the same target again; `max_consecutive_losses` missing replies in a row stop the
//! run. Replies are matched to requests by `CCount` (this implementation's reading: the
//! controller echoes the PC's counter; with `ccount_echo = false` any reply is accepted).

use nalgebra::{Isometry3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::head_link::{HeadLink, HeadLinkKind};
use super::{
    Backend, BackendConfig, BackendError, BackendState, EpisodeStart, Health, ObstacleSource,
};
use crate::config::{Aabb, EnvConfig, FieldError};
use crate::protocol::mxt::{self, data_type, Dat, Packet};
use crate::sim::robot::RobotModel;
use crate::sim::tof::ArmPose;
use crate::sim::world::World;
use crate::sim::{plan_step, pose_links};

const NAME: &str = "melfa";

/// Set by the CLI's Ctrl-C handler: every MELFA session sends END and stops at its next cycle.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// How a control step's joint motion is spread over its controller cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Constant joint velocity within the step (continuous between similar steps).
    #[default]
    Linear,
    /// Smoothstep 3s² − 2s³ (zero velocity at both ends of every step; peak 1.5× the mean).
    Smoothstep,
}

/// Which monitor the client reads the arm's joints from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feedback {
    /// Encoder feedback joints (`FB_JOINT`, H7A software or later).
    #[default]
    FbJoint,
    /// Joints after the Mxt filter (`FJOINT`).
    Fjoint,
    /// Command joints (`JOINT`).
    Joint,
}

impl Feedback {
    fn monitor(self) -> u16 {
        match self {
            Self::FbJoint => data_type::FB_JOINT,
            Self::Fjoint => data_type::FJOINT,
            Self::Joint => data_type::JOINT,
        }
    }
}

/// `[backend.melfa]`: the controller link and its limits. Every value here is an assumption
/// about a controller not at hand where `docs/hardware.md` says so.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MelfaConfig {
    /// Controller address `host:port` (the robot's `Open "ENET:…"` peer). Default loopback
    /// `127.0.0.1:10000` (the emulator).
    pub address: String,
    /// Local address to bind `host:port` (port 0: any free port).
    pub bind: String,
    /// Controller cycle (s). Default 0.0071 (CR750/CR751; the SD series' is an assumption).
    pub period_s: f64,
    /// How long to wait for each reply before sending the same target again (s).
    pub recv_timeout_s: f64,
    /// Missing replies in a row that stop the run.
    pub max_consecutive_losses: u32,
    /// Corrupt replies (wrong size, invalid fields, non-finite joints) tolerated per session
    /// before the run stops (0: the first one stops it).
    pub max_corrupt_replies: u32,
    /// NULL packets sent at the start before giving up.
    pub handshake_retries: u32,
    /// Fraction of each joint's URDF speed limit that one cycle's increment may use; larger
    /// increments are clamped (direction kept).
    pub cycle_speed_fraction: f64,
    /// The safety box is the workspace grown by this margin (m) on every side; no target whose
    /// TCP lies outside it is ever sent.
    pub workspace_margin_m: f64,
    /// Fraction of the speed limits used by reset moves to an episode's start.
    pub reset_speed_scale: f64,
    /// A reset ends when every measured joint is within this of the start (rad).
    pub settle_tol_rad: f64,
    /// Cycles a reset may wait for the arm to settle before the run stops.
    pub settle_max_cycles: u32,
    /// Measured joints further than this from the last sent target stop the run (rad).
    pub max_tracking_error_rad: f64,
    /// Interpolation within a control step.
    pub interpolation: Interpolation,
    /// Monitor the joints are read from.
    pub feedback: Feedback,
    /// Whether the controller echoes the PC's `CCount` (replies are then matched to requests).
    pub ccount_echo: bool,
}

impl Default for MelfaConfig {
    fn default() -> Self {
        Self {
            address: "127.0.0.1:10000".into(),
            bind: "127.0.0.1:0".into(),
            period_s: 0.0071,
            recv_timeout_s: 0.0142,
            max_consecutive_losses: 100,
            max_corrupt_replies: 0,
            handshake_retries: 100,
            cycle_speed_fraction: 1.0,
            workspace_margin_m: 0.02,
            reset_speed_scale: 0.5,
            settle_tol_rad: 1e-4,
            settle_max_cycles: 400,
            max_tracking_error_rad: 0.2,
            interpolation: Interpolation::Linear,
            feedback: Feedback::FbJoint,
            ccount_echo: true,
        }
    }
}

impl MelfaConfig {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        let pos = |field: &str, v: f64| {
            crate::sim::check::positive(v)
                .map_err(|e| FieldError::new(format!("backend.melfa.{field}"), e, v))
        };
        pos("period_s", self.period_s)?;
        pos("recv_timeout_s", self.recv_timeout_s)?;
        pos("settle_tol_rad", self.settle_tol_rad)?;
        pos("max_tracking_error_rad", self.max_tracking_error_rad)?;
        for (f, v) in [
            ("cycle_speed_fraction", self.cycle_speed_fraction),
            ("reset_speed_scale", self.reset_speed_scale),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(FieldError::new(
                    format!("backend.melfa.{f}"),
                    "a fraction in (0, 1]",
                    v,
                ));
            }
        }
        if !(self.workspace_margin_m >= 0.0 && self.workspace_margin_m.is_finite()) {
            return Err(FieldError::new(
                "backend.melfa.workspace_margin_m",
                "a finite margin ≥ 0 (m)",
                self.workspace_margin_m,
            ));
        }
        if self.max_consecutive_losses == 0 {
            return Err(FieldError::new(
                "backend.melfa.max_consecutive_losses",
                "at least 1",
                0,
            ));
        }
        for (f, v) in [("address", &self.address), ("bind", &self.bind)] {
            if v.rsplit_once(':')
                .is_none_or(|(_, p)| p.parse::<u16>().is_err())
            {
                return Err(FieldError::new(
                    format!("backend.melfa.{f}"),
                    "host:port (e.g. 192.168.0.20:10000)",
                    format!("{v:?}"),
                ));
            }
        }
        Ok(())
    }
}

/// What the client enforces on every target before it is sent.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Lower joint limits (rad).
    pub lower: Vec<f64>,
    /// Upper joint limits (rad).
    pub upper: Vec<f64>,
    /// Largest per-cycle increment per joint (rad).
    pub cycle_step: Vec<f64>,
    /// Box the TCP of every target must lie in (m).
    pub safety_box: Aabb,
}

impl Limits {
    /// The limits of `model` under `env` and `cfg`.
    pub fn new(model: &RobotModel, env: &EnvConfig, cfg: &MelfaConfig) -> Self {
        let w = env.episode.workspace;
        let m = cfg.workspace_margin_m;
        Self {
            lower: model.joints.iter().map(|j| j.lower).collect(),
            upper: model.joints.iter().map(|j| j.upper).collect(),
            cycle_step: model
                .joints
                .iter()
                .map(|j| j.max_velocity * cfg.cycle_speed_fraction * cfg.period_s)
                .collect(),
            safety_box: Aabb {
                min_m: w.min_m.map(|v| v - m),
                max_m: w.max_m.map(|v| v + m),
            },
        }
    }

    /// `q` moved from `from` by at most one cycle's increment (the whole increment scaled so
    /// the direction is kept).
    pub fn clamp_cycle(&self, from: &[f64], q: &[f64]) -> Vec<f64> {
        let ratio = q
            .iter()
            .zip(from)
            .zip(&self.cycle_step)
            .map(|((a, b), s)| (a - b).abs() / s)
            .fold(1.0, f64::max);
        q.iter()
            .zip(from)
            .map(|(a, b)| b + (a - b) / ratio)
            .collect()
    }

    /// Why `q` must not be sent after `from`, if it must not.
    pub fn violation(&self, model: &RobotModel, from: &[f64], q: &[f64]) -> Option<String> {
        const EPS: f64 = 1e-9;
        for (i, v) in q.iter().enumerate() {
            if !v.is_finite() || *v < self.lower[i] - EPS || *v > self.upper[i] + EPS {
                return Some(format!(
                    "joint {} target {v:.5} rad outside its limits [{:.5}, {:.5}]",
                    i + 1,
                    self.lower[i],
                    self.upper[i]
                ));
            }
            let d = (v - from[i]).abs();
            if d > self.cycle_step[i] * (1.0 + 1e-6) + EPS {
                return Some(format!(
                    "joint {} increment {d:.6} rad exceeds the per-cycle limit {:.6} rad",
                    i + 1,
                    self.cycle_step[i]
                ));
            }
        }
        let p: [f64; 3] = model.fk(q).translation.vector.into();
        if !self.safety_box.contains(p) {
            return Some(format!(
                "target TCP ({:.4}, {:.4}, {:.4}) m outside the safety box {:?}–{:?} m",
                p[0], p[1], p[2], self.safety_box.min_m, self.safety_box.max_m
            ));
        }
        None
    }
}

/// Counters of a session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Packets sent (END included).
    pub sent: u64,
    /// Replies accepted.
    pub received: u64,
    /// Reply timeouts (each answered by a resend).
    pub losses: u64,
    /// Replies rejected as corrupt.
    pub corrupt: u64,
    /// Replies discarded as stale or duplicate (`CCount` of an earlier packet).
    pub stale: u64,
    /// The controller's missed-communication count (`TCount`) in the latest reply.
    pub controller_tcount: u16,
}

/// The UDP link to one controller: one session from the NULL handshake to END.
pub struct MelfaClient {
    sock: UdpSocket,
    cfg: MelfaConfig,
    dof: usize,
    ccount: u32,
    ended: bool,
    stats: LinkStats,
    buf: Vec<u8>,
}

impl MelfaClient {
    /// Opens the socket and performs the handshake; returns the client and the arm's joints.
    pub fn connect(cfg: &MelfaConfig, dof: usize) -> Result<(Self, Vec<f64>), BackendError> {
        let io = |what: &str, e: std::io::Error| BackendError::fault(NAME, format!("{what}: {e}"));
        let sock = UdpSocket::bind(&cfg.bind).map_err(|e| io(&format!("bind {}", cfg.bind), e))?;
        sock.connect(&cfg.address)
            .map_err(|e| io(&format!("connect {}", cfg.address), e))?;
        sock.set_read_timeout(Some(Duration::from_secs_f64(cfg.recv_timeout_s)))
            .map_err(|e| io("socket timeout", e))?;
        let mut c = Self {
            sock,
            cfg: cfg.clone(),
            dof,
            ccount: 0,
            ended: false,
            stats: LinkStats::default(),
            buf: vec![0u8; 2048],
        };
        let mut last = String::new();
        for _ in 0..cfg.handshake_retries.max(1) {
            match c.exchange(None) {
                Ok(q) => return Ok((c, q)),
                Err(e) => last = e,
            }
        }
        let why = format!(
            "no reply from the controller at {} to {} start packets ({last}); is the Mxt program running?",
            cfg.address,
            cfg.handshake_retries.max(1)
        );
        c.end();
        Err(BackendError::fault(NAME, why))
    }

    /// Session counters.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    fn packet(&self, target: Option<&[f64]>) -> Packet {
        let fb = self.cfg.feedback.monitor();
        Packet {
            command: if target.is_some() {
                mxt::CMD_MOVE
            } else {
                mxt::CMD_NULL
            },
            send_type: if target.is_some() {
                data_type::JOINT
            } else {
                data_type::NULL
            },
            recv_type: fb,
            dat: target.map_or_else(Dat::default, Dat::joints),
            ccount: self.ccount,
            recv_type_n: [data_type::JOINT, data_type::FJOINT, data_type::FB_POSE],
            ..Packet::default()
        }
    }

    /// One request/reply: sends (and resends after each timeout) until an accepted reply;
    /// `Err` only from [`MelfaClient::cycle`]'s fault conditions (as text).
    fn exchange(&mut self, target: Option<&[f64]>) -> Result<Vec<f64>, String> {
        let pkt = self.packet(target).encode();
        let mut misses = 0u32;
        loop {
            if INTERRUPTED.load(Ordering::SeqCst) {
                return Err("interrupted (Ctrl-C)".into());
            }
            self.sock
                .send(&pkt)
                .map_err(|e| format!("send to {}: {e}", self.cfg.address))?;
            self.stats.sent += 1;
            let deadline = Instant::now() + Duration::from_secs_f64(self.cfg.recv_timeout_s);
            let got = self.await_reply(deadline)?;
            match got {
                Some(q) => {
                    self.stats.received += 1;
                    self.ccount = self.ccount.wrapping_add(1);
                    return Ok(q);
                }
                None => {
                    self.stats.losses += 1;
                    misses += 1;
                    if misses >= self.cfg.max_consecutive_losses {
                        return Err(format!(
                            "link lost: {misses} replies in a row missing (timeout {:.1} ms each, \
                             limit backend.melfa.max_consecutive_losses = {})",
                            self.cfg.recv_timeout_s * 1e3,
                            self.cfg.max_consecutive_losses
                        ));
                    }
                }
            }
        }
    }

    /// Waits until `deadline` for a reply to the packet sent: its joints, `None` when it is
    /// lost (a timeout, or a reply to another packet at the deadline); corrupt replies count
    /// against their limit.
    fn await_reply(&mut self, deadline: Instant) -> Result<Option<Vec<f64>>, String> {
        Ok(loop {
            match self.sock.recv(&mut self.buf) {
                Ok(n) => {
                    let reply = match Packet::decode(&self.buf[..n]) {
                        Ok(r) => r,
                        Err(e) => {
                            self.corrupt(&e.to_string())?;
                            continue;
                        }
                    };
                    if self.cfg.ccount_echo && reply.ccount != self.ccount {
                        self.stats.stale += 1;
                        if Instant::now() >= deadline {
                            break None;
                        }
                        continue;
                    }
                    let Some(dat) = reply.monitor(self.cfg.feedback.monitor()) else {
                        self.corrupt("reply without the requested joint monitor")?;
                        continue;
                    };
                    let j = dat.as_joints();
                    let q: Vec<f64> = j[..self.dof].iter().map(|&v| f64::from(v)).collect();
                    if q.iter().any(|v| !v.is_finite()) {
                        self.corrupt("non-finite joints in the reply")?;
                        continue;
                    }
                    self.stats.controller_tcount = reply.tcount;
                    break Some(q);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    break None
                }
                // A signal (Ctrl-C) interrupts the wait: stop if it asked to, else wait on.
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {
                    if INTERRUPTED.load(Ordering::SeqCst) {
                        return Err("interrupted (Ctrl-C)".into());
                    }
                    continue;
                }
                // ICMP "port unreachable" on loopback surfaces here: a lost reply.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                    std::thread::sleep(Duration::from_secs_f64(self.cfg.recv_timeout_s));
                    break None;
                }
                Err(e) => return Err(format!("receive from {}: {e}", self.cfg.address)),
            }
        })
    }

    fn corrupt(&mut self, what: &str) -> Result<(), String> {
        self.stats.corrupt += 1;
        if self.stats.corrupt > u64::from(self.cfg.max_corrupt_replies) {
            return Err(format!(
                "corrupt reply from the controller: {what} ({} corrupt replies, limit \
                 backend.melfa.max_corrupt_replies = {})",
                self.stats.corrupt, self.cfg.max_corrupt_replies
            ));
        }
        Ok(())
    }

    /// One controller cycle: sends `target` (absolute joints, rad; `None`: no motion) and
    /// returns the joints read back. On a fault the session is ended (END sent) first.
    pub fn cycle(&mut self, target: Option<&[f64]>) -> Result<Vec<f64>, BackendError> {
        if self.ended {
            return Err(BackendError::fault(NAME, "the session has ended"));
        }
        self.exchange(target).map_err(|why| {
            self.end();
            BackendError::fault(NAME, why)
        })
    }

    /// Sends END (once); the controller's `Mxt` returns. Best effort: no reply is awaited.
    pub fn end(&mut self) {
        if self.ended {
            return;
        }
        self.ended = true;
        let pkt = Packet {
            command: mxt::CMD_END,
            ccount: self.ccount,
            ..Packet::default()
        };
        if self.sock.send(&pkt.encode()).is_ok() {
            self.stats.sent += 1;
        }
    }

    /// Whether END has been sent.
    pub fn ended(&self) -> bool {
        self.ended
    }
}

impl Drop for MelfaClient {
    fn drop(&mut self) {
        self.end();
    }
}

/// The MELFA backend: episodes on a controller, planned with the simulator's robot model.
pub struct MelfaBackend {
    env: EnvConfig,
    cfg: MelfaConfig,
    model: Arc<RobotModel>,
    home: Vec<f64>,
    limits: Limits,
    client: Option<MelfaClient>,
    /// Last target sent (rad).
    q_sent: Vec<f64>,
    /// Target at the end of the latest control step (rad): the IK warm start, as in the
    /// simulator.
    q_cmd: Vec<f64>,
    q_meas: Vec<f64>,
    world: Option<World>,
    head: Option<HeadLink>,
    frames: Vec<Isometry3<f64>>,
    link_poses: Vec<parry3d::math::Pose>,
    fault: Option<String>,
}

impl MelfaBackend {
    /// A backend for `env` on `model` (not connected until the first reset).
    pub fn new(
        env: &EnvConfig,
        backend: &BackendConfig,
        model: Arc<RobotModel>,
        home: &[f64],
        env_seed: u64,
    ) -> Result<Self, FieldError> {
        let world = match backend.obstacles {
            ObstacleSource::Virtual => Some(World::new(
                env.control.control_dt_s,
                env.episode.appear_clearance_m,
                if backend.head.kind == HeadLinkKind::Simulated {
                    super::sim::simulated_head(env, env_seed, &model)?
                } else {
                    None
                },
            )),
            ObstacleSource::Real => None,
        };
        let head = match backend.head.kind {
            HeadLinkKind::Serial => Some(HeadLink::new(&backend.head, &env.sensor_head)?),
            HeadLinkKind::Simulated => None,
        };
        if backend.obstacles == ObstacleSource::Real && head.is_none() {
            return Err(FieldError::new(
                "backend.head.kind",
                "\"serial\" when backend.obstacles = \"real\" (the head is the only obstacle sensor)",
                "\"simulated\"",
            ));
        }
        Ok(Self {
            env: env.clone(),
            cfg: backend.melfa.clone(),
            limits: Limits::new(&model, env, &backend.melfa),
            model,
            home: home.to_vec(),
            client: None,
            q_sent: Vec::new(),
            q_cmd: Vec::new(),
            q_meas: Vec::new(),
            world,
            head,
            frames: Vec::new(),
            link_poses: Vec::new(),
            fault: None,
        })
    }

    /// Link counters of the current session.
    pub fn link_stats(&self) -> Option<LinkStats> {
        self.client.as_ref().map(MelfaClient::stats)
    }

    fn faulted(&mut self, e: BackendError) -> BackendError {
        if let Some(c) = &mut self.client {
            c.end();
        }
        if let BackendError::Fault { what, .. } = &e {
            self.fault.get_or_insert_with(|| what.clone());
        }
        e
    }

    fn check(&self) -> Result<(), BackendError> {
        match &self.fault {
            Some(f) => Err(BackendError::fault(
                NAME,
                format!("stopped after an earlier fault: {f}"),
            )),
            None => Ok(()),
        }
    }

    /// Sends one cycle's target (clamped to the per-cycle limit, checked against every limit).
    fn send(&mut self, q: &[f64]) -> Result<(), BackendError> {
        let q = self.limits.clamp_cycle(&self.q_sent, q);
        if let Some(why) = self.limits.violation(&self.model, &self.q_sent, &q) {
            return Err(BackendError::fault(NAME, format!("refused to send: {why}")));
        }
        let client = self
            .client
            .as_mut()
            .ok_or_else(|| BackendError::fault(NAME, "not connected"))?;
        let meas = client.cycle(Some(&q))?;
        let err = meas
            .iter()
            .zip(&q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if err > self.cfg.max_tracking_error_rad {
            return Err(BackendError::fault(
                NAME,
                format!(
                    "tracking error {err:.4} rad between the measured joints and the target \
                     (limit backend.melfa.max_tracking_error_rad = {})",
                    self.cfg.max_tracking_error_rad
                ),
            ));
        }
        self.q_sent = q;
        self.q_meas = meas;
        if let Some(h) = &mut self.head {
            h.poll()?;
        }
        Ok(())
    }

    /// A joint move from the last target to `q` at `speed_scale` of the speed limits.
    fn joint_move(&mut self, q: &[f64], speed_scale: f64) -> Result<(), BackendError> {
        let from = self.q_sent.clone();
        let n = q
            .iter()
            .zip(&from)
            .zip(&self.model.joints)
            .map(|((a, b), j)| (a - b).abs() / (j.max_velocity * speed_scale * self.cfg.period_s))
            .fold(1.0, f64::max)
            .ceil() as usize;
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let qk: Vec<f64> = from.iter().zip(q).map(|(a, b)| a + (b - a) * s).collect();
            self.send(&qk)?;
        }
        Ok(())
    }

    fn state(&mut self, p0: Option<[f64; 3]>, ik_err_m: f64, speed_limited: bool) -> BackendState {
        let tcp = pose_links(
            &self.model,
            &self.q_meas,
            &mut self.frames,
            &mut self.link_poses,
        );
        let p1: [f64; 3] = tcp.translation.vector.into();
        let dt = self.env.control.control_dt_s;
        let truth = self.world.as_ref().map(|w| {
            w.measure(
                &tcp,
                &self.model.shapes,
                &self.link_poses,
                self.env.absent_distance_m,
                self.env.observation.clearance_gradient,
            )
        });
        let (head, head_nearest) = match (&self.head, &self.world) {
            (Some(h), _) => (Some(h.readings(&tcp)), h.nearest(&tcp)),
            (None, Some(w)) => (
                w.head().map(|h| h.readings().to_vec()),
                w.head().and_then(|h| h.nearest()),
            ),
            (None, None) => (None, None),
        };
        BackendState {
            tcp,
            vel_mps: p0.map_or([0.0; 3], |p0| [0, 1, 2].map(|i| (p1[i] - p0[i]) / dt)),
            q: self.q_meas.clone(),
            truth,
            head,
            head_nearest,
            ik_err_m,
            speed_limited,
        }
    }

    /// Connects to the controller on the first reset; refused when the arm's TCP is outside
    /// the safety box.
    fn connect(&mut self) -> Result<(), BackendError> {
        if self.client.is_none() {
            let (client, q) = MelfaClient::connect(&self.cfg, self.model.dof())?;
            self.client = Some(client);
            let p: [f64; 3] = self.model.fk(&q).translation.vector.into();
            if !self.limits.safety_box.contains(p) {
                return Err(BackendError::fault(
                    NAME,
                    format!(
                    "the arm's TCP ({:.4}, {:.4}, {:.4}) m is outside the safety box {:?}–{:?} m; \
                     jog it inside before starting",
                    p[0], p[1], p[2], self.limits.safety_box.min_m, self.limits.safety_box.max_m
                ),
                ));
            }
            self.q_sent = q.clone();
            self.q_meas = q;
        }
        Ok(())
    }

    /// Holds `q` until the measured joints are within `settle_tol_rad` of it, for at most
    /// `settle_max_cycles` cycles.
    fn settle_at(&mut self, q: &[f64]) -> Result<(), BackendError> {
        let mut settled = false;
        for _ in 0..self.cfg.settle_max_cycles {
            let off = self
                .q_meas
                .iter()
                .zip(q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if off <= self.cfg.settle_tol_rad {
                settled = true;
                break;
            }
            self.send(q)?;
        }
        if !settled {
            return Err(BackendError::fault(
                NAME,
                format!(
                    "the arm did not settle at the start within {} cycles (tolerance {} rad)",
                    self.cfg.settle_max_cycles, self.cfg.settle_tol_rad
                ),
            ));
        }
        Ok(())
    }

    fn do_reset(
        &mut self,
        ep: &EpisodeStart,
        tool: &UnitQuaternion<f64>,
    ) -> Result<BackendState, BackendError> {
        // The same start configuration as the simulator's (IK from home).
        let sol =
            super::start_configuration(&self.model, ep, tool, &self.home, &self.env.robot.ik)?;
        self.connect()?;
        // A straight Cartesian path to the start (it stays inside the convex safety box), in
        // pieces no longer than one control step, each a slow joint move.
        let p0 = self.model.fk(&self.q_sent).translation.vector;
        let p1 = nalgebra::Vector3::from(ep.start_m);
        let pieces = ((p1 - p0).norm() / self.env.control.max_step_m)
            .ceil()
            .max(1.0) as usize;
        for k in 1..=pieces {
            let q = if k == pieces {
                sol.q.clone()
            } else {
                let p = p0 + (p1 - p0) * (k as f64 / pieces as f64);
                let ik = &self.env.robot.ik;
                (self
                    .model
                    .ik_at(p.into(), tool, &self.q_sent, &self.home, ik))
                .q
            };
            self.joint_move(&q, self.cfg.reset_speed_scale)?;
        }
        self.settle_at(&sol.q)?;
        self.q_cmd = sol.q.clone();
        let tcp = pose_links(
            &self.model,
            &self.q_meas,
            &mut self.frames,
            &mut self.link_poses,
        );
        if let Some(w) = &mut self.world {
            w.reset(
                ep,
                ArmPose {
                    tcp: &tcp,
                    chain: &self.frames,
                },
            );
        }
        if let Some(h) = &mut self.head {
            h.poll()?;
            h.check_clearance()?;
        }
        Ok(self.state(None, sol.pos_err_m, false))
    }

    fn do_step(&mut self, target: &Isometry3<f64>) -> Result<BackendState, BackendError> {
        let dt = self.env.control.control_dt_s;
        let p0: [f64; 3] = self.model.fk(&self.q_meas).translation.vector.into();
        let plan = plan_step(
            &self.model,
            target,
            &self.q_cmd,
            &self.home,
            &self.env.robot.ik,
            self.env.robot.speed_scale,
            dt,
        );
        if let Some(w) = &mut self.world {
            let tcp = pose_links(
                &self.model,
                &self.q_meas,
                &mut self.frames,
                &mut self.link_poses,
            );
            w.before_motion(ArmPose {
                tcp: &tcp,
                chain: &self.frames,
            });
        }
        let n = (dt / self.cfg.period_s - 1e-9).ceil().max(1.0) as usize;
        let from = self.q_cmd.clone();
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let s = match self.cfg.interpolation {
                Interpolation::Linear => s,
                Interpolation::Smoothstep => s * s * (3.0 - 2.0 * s),
            };
            let qk: Vec<f64> = from
                .iter()
                .zip(&plan.q_next)
                .map(|(a, b)| a + (b - a) * s)
                .collect();
            self.send(&qk)?;
        }
        self.q_cmd = plan.q_next;
        let tcp = pose_links(
            &self.model,
            &self.q_meas,
            &mut self.frames,
            &mut self.link_poses,
        );
        if let Some(w) = &mut self.world {
            w.after_motion(&tcp, &self.model.shapes, &self.link_poses);
        }
        if let Some(h) = &mut self.head {
            h.check_clearance()?;
        }
        Ok(self.state(Some(p0), plan.ik_err_m, plan.speed_limited))
    }
}

impl Backend for MelfaBackend {
    fn name(&self) -> &'static str {
        NAME
    }

    fn exclusive(&self) -> bool {
        true
    }

    fn reseed(&mut self, seed: u64) -> Result<(), BackendError> {
        if let Some(w) = &mut self.world {
            if w.head().is_some() {
                let head = super::sim::simulated_head(&self.env, seed, &self.model)
                    .map_err(|e| BackendError::Episode(e.to_string()))?;
                w.set_head(head);
            }
        }
        Ok(())
    }

    fn reset(
        &mut self,
        ep: &EpisodeStart,
        tool: &UnitQuaternion<f64>,
    ) -> Result<BackendState, BackendError> {
        self.check()?;
        self.do_reset(ep, tool).map_err(|e| match e {
            BackendError::Fault { .. } => self.faulted(e),
            other => other,
        })
    }

    fn step(&mut self, target: &Isometry3<f64>) -> Result<BackendState, BackendError> {
        self.check()?;
        self.do_step(target).map_err(|e| self.faulted(e))
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        if let Some(c) = &mut self.client {
            c.end();
        }
        Ok(())
    }

    fn health(&self) -> Health {
        match &self.fault {
            Some(f) => Health::Faulted(f.clone()),
            None => Health::Ok,
        }
    }
}
