//! The controller side of MELFA real-time external control, for tests and demos over loopback
//! (`harness emulate melfa`). It answers each 196-byte datagram with one reply; its joints
//! follow the MOVE targets within the joint speed limits (and an optional first-order Mxt
//! filter); it replies with the requested monitors (JOINT, FJOINT, FB_JOINT and the POSE kinds
//! by forward kinematics); and it checks every target it receives against the joint limits, the
//! per-cycle increment and the safety box with its own code, independent of the client's, so
//! tests can assert that no command ever exceeded them. Faults can be injected.
//!
//! Session policy (an emulator choice, not documented controller behaviour): END is answered
//! once and ends the session; a NULL packet with `CCount` 0 starts a new one (as restarting the
//! robot program would). Replies echo the PC's `CCount`.

use serde::{Deserialize, Serialize};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::config::Aabb;
use crate::protocol::mxt::{self, data_type, Dat, Packet, Pose};
use crate::sim::robot::RobotModel;

/// Injected faults, by the number `k` (1-based) of the packet received in the session.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// Do not answer every n-th packet (0: never).
    #[arg(long, default_value_t = 0)]
    pub drop_every: u64,
    /// Do not answer packets `drop_from ..= drop_from + drop_count − 1` (0: never).
    #[arg(long, default_value_t = 0)]
    pub drop_from: u64,
    /// Length of that burst.
    #[arg(long, default_value_t = 0)]
    pub drop_count: u64,
    /// Stop answering for good after this many packets (0: never).
    #[arg(long, default_value_t = 0)]
    pub stop_after: u64,
    /// Answer every n-th packet with a corrupt datagram (0: never).
    #[arg(long, default_value_t = 0)]
    pub corrupt_every: u64,
    /// Answer every n-th packet twice (0: never).
    #[arg(long, default_value_t = 0)]
    pub duplicate_every: u64,
    /// Delay the answer to every n-th packet by `delay_s` (0: never).
    #[arg(long, default_value_t = 0)]
    pub delay_every: u64,
    /// The delay (s; on the command line `--delay-ms`).
    #[arg(skip)]
    pub delay_s: f64,
}

/// Emulator settings.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// The robot (joint limits, speed limits, forward kinematics).
    pub model: Arc<RobotModel>,
    /// Joints at power-up (rad).
    pub initial_q: Vec<f64>,
    /// Controller cycle (s).
    pub period_s: f64,
    /// Pace replies at the cycle like a real controller; otherwise answer at once.
    pub realtime: bool,
    /// Time constant of the first-order Mxt filter (s; 0: none).
    pub filter_s: f64,
    /// The box every target's TCP must lie in (m), for the violation check.
    pub safety_box: Aabb,
    /// Per-cycle joint increment allowed (fraction of the URDF speed limit × period).
    pub cycle_speed_fraction: f64,
    /// Injected faults.
    pub faults: Faults,
    /// Keep every MOVE target in the log (tests); counts and violations are always kept.
    pub keep_moves: bool,
}

/// One MOVE target received.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Received {
    /// The PC's `CCount`.
    pub ccount: u32,
    /// Target joints (rad).
    pub q: Vec<f64>,
}

/// What the emulator saw; shared while it runs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EmulatorLog {
    /// Sessions started (NULL with `CCount` 0).
    pub sessions: u64,
    /// Datagrams received.
    pub datagrams: u64,
    /// Datagrams rejected (wrong size or fields).
    pub rejected: u64,
    /// NULL packets.
    pub nulls: u64,
    /// Replies sent.
    pub replies: u64,
    /// END packets received.
    pub ends: u64,
    /// Every MOVE target, in order (with `keep_moves`, up to `Self::MAX_KEPT`).
    pub moves: Vec<Received>,
    /// MOVE packets received.
    pub move_count: u64,
    /// Every limit violation found in a received target (empty is the safety assertion).
    pub violations: Vec<String>,
    /// Packets left unanswered by injected faults.
    pub dropped: u64,
}

impl EmulatorLog {
    /// Most MOVE targets kept in `moves`.
    pub const MAX_KEPT: usize = 2_000_000;
}

struct State {
    q_cmd: Vec<f64>,
    q_f: Vec<f64>,
    k: u64,
    active: bool,
    stopped: bool,
    /// Missed-communication count (`TCount`): cycles without a packet from the PC (paced
    /// mode only; wraps).
    tcount: u16,
    last_rx: Instant,
}

/// A running emulator (a thread); stop it with [`Emulator::stop`].
pub struct Emulator {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    log: Arc<Mutex<EmulatorLog>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Emulator {
    /// Binds `bind` (port 0: any free port) and serves on a thread.
    pub fn start(bind: &str, cfg: EmulatorConfig) -> std::io::Result<Self> {
        let sock = UdpSocket::bind(bind)?;
        sock.set_read_timeout(Some(Duration::from_millis(20)))?;
        let addr = sock.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let log = Arc::new(Mutex::new(EmulatorLog::default()));
        let (s2, l2) = (Arc::clone(&stop), Arc::clone(&log));
        let thread = std::thread::spawn(move || serve(&sock, &cfg, &s2, &l2));
        Ok(Self {
            addr,
            stop,
            log,
            thread: Some(thread),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// A copy of the log so far.
    pub fn log(&self) -> EmulatorLog {
        self.log.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// Stops the thread and returns the log.
    pub fn stop(mut self) -> EmulatorLog {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.log()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn every(n: u64, k: u64) -> bool {
    n > 0 && k % n == 0
}

impl State {
    /// Takes packet `pkt` into the session: a NULL with count 0 opens one; the missed
    /// cycles since the last packet count (paced mode). The packet's number in the session, or
    /// `None` outside a session.
    fn take(&mut self, pkt: &Packet, cfg: &EmulatorConfig, lg: &mut EmulatorLog) -> Option<u64> {
        if pkt.command == mxt::CMD_NULL && pkt.ccount == 0 && !self.active {
            self.active = true;
            self.stopped = false;
            self.k = 0;
            self.tcount = 0;
            self.last_rx = Instant::now();
            lg.sessions += 1;
        }
        if !self.active {
            return None;
        }
        self.k += 1;
        if cfg.realtime {
            // A cycle that passed without a packet counts as a missed communication.
            let gap = self.last_rx.elapsed().as_secs_f64() / cfg.period_s;
            if gap >= 2.0 {
                self.tcount = self.tcount.wrapping_add((gap - 1.0) as u16);
            }
        }
        self.last_rx = Instant::now();
        Some(self.k)
    }
}

/// Sleeps until one period (s) after `tick`, the controller's cycle; the next tick (now, when
/// the cycle is already over).
fn pace(tick: Instant, period_s: f64) -> Instant {
    let next = tick + Duration::from_secs_f64(period_s);
    let now = Instant::now();
    if next > now {
        std::thread::sleep(next - now);
        next
    } else {
        now
    }
}

/// Each joint's largest step in one cycle (rad) and the first-order filter's gain per cycle
/// by which the actual joints follow the commanded ones.
fn motion_limits(cfg: &EmulatorConfig) -> (Vec<f64>, f64) {
    let step_lim = cfg
        .model
        .joints
        .iter()
        .map(|j| j.max_velocity * cfg.cycle_speed_fraction * cfg.period_s)
        .collect();
    let alpha = if cfg.filter_s > 0.0 {
        1.0 - (-cfg.period_s / cfg.filter_s).exp()
    } else {
        1.0
    };
    (step_lim, alpha)
}

/// Serves until `stop` is set (used by [`Emulator`] and the CLI).
pub fn serve(sock: &UdpSocket, cfg: &EmulatorConfig, stop: &AtomicBool, log: &Mutex<EmulatorLog>) {
    let model = &cfg.model;
    let dof = model.dof();
    let mut st = State {
        q_cmd: cfg.initial_q.clone(),
        q_f: cfg.initial_q.clone(),
        k: 0,
        active: false,
        stopped: false,
        tcount: 0,
        last_rx: Instant::now(),
    };
    let (step_lim, alpha) = motion_limits(cfg);
    let mut buf = [0u8; 2048];
    let mut next_tick = Instant::now();
    loop {
        let (n, peer) = match sock.recv_from(&mut buf) {
            Ok(x) => x,
            // Stop only when idle, so datagrams already sent (END) are still taken in.
            Err(_) if stop.load(Ordering::SeqCst) => return,
            Err(_) => continue,
        };
        let Ok(mut lg) = log.lock() else { return };
        lg.datagrams += 1;
        let pkt = match Packet::decode(&buf[..n]) {
            Ok(p) => p,
            Err(_) => {
                lg.rejected += 1;
                continue;
            }
        };
        let Some(k) = st.take(&pkt, cfg, &mut lg) else {
            continue; // after END: silent until a new session starts
        };
        match pkt.command {
            mxt::CMD_END => {
                lg.ends += 1;
                st.active = false;
            }
            mxt::CMD_MOVE if pkt.send_type == data_type::JOINT => {
                on_move(&pkt, k, &mut st, cfg, &step_lim, &mut lg);
            }
            _ => lg.nulls += 1,
        }
        for i in 0..dof {
            st.q_f[i] += alpha * (st.q_cmd[i] - st.q_f[i]);
        }
        // Faults decide whether and how to answer.
        let f = &cfg.faults;
        if f.stop_after > 0 && k > f.stop_after {
            st.stopped = true;
        }
        let in_burst = f.drop_from > 0 && k >= f.drop_from && k < f.drop_from + f.drop_count;
        if st.stopped || every(f.drop_every, k) || in_burst {
            lg.dropped += 1;
            continue;
        }
        let reply = reply_for(&pkt, &st, model);
        let mut bytes = reply.encode();
        if every(f.corrupt_every, k) {
            bytes[0] = 0x77; // Command 0x??77: not a command
            bytes[1] = 0x77;
        }
        drop(lg);
        if cfg.realtime {
            next_tick = pace(next_tick, cfg.period_s);
        }
        if every(f.delay_every, k) && f.delay_s > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(f.delay_s));
        }
        let copies = if every(f.duplicate_every, k) { 2 } else { 1 };
        for _ in 0..copies {
            if sock.send_to(&bytes, peer).is_ok() {
                if let Ok(mut l) = log.lock() {
                    l.replies += 1;
                }
            }
        }
    }
}

/// A joint move `pkt` (packet `k`): checked against the joint limits, the per-cycle step
/// and the safety box on its own (violations go to the log), then followed as the controller
/// does, at most one cycle's step per joint.
fn on_move(
    pkt: &Packet,
    k: u64,
    st: &mut State,
    cfg: &EmulatorConfig,
    step_lim: &[f64],
    lg: &mut EmulatorLog,
) {
    let model = &cfg.model;
    let dof = model.dof();
    lg.move_count += 1;
    let j = pkt.dat.as_joints();
    let q: Vec<f64> = j[..dof].iter().map(|&v| f64::from(v)).collect();
    // Independent limit checks on what arrived (f32 on the wire: small slack).
    const SLACK: f64 = 1e-5;
    for (i, (v, jt)) in q.iter().zip(&model.joints).enumerate() {
        if !v.is_finite() || *v < jt.lower - SLACK || *v > jt.upper + SLACK {
            lg.violations
                .push(format!("packet {k}: joint {} = {v} outside limits", i + 1));
        }
        let d = (v - st.q_cmd[i]).abs();
        if d > step_lim[i] + SLACK {
            lg.violations.push(format!(
                "packet {k}: joint {} step {d:.6} rad > per-cycle limit {:.6}",
                i + 1,
                step_lim[i]
            ));
        }
    }
    let p: [f64; 3] = model.fk(&q).translation.vector.into();
    let b = &cfg.safety_box;
    if (0..3).any(|i| p[i] < b.min_m[i] - SLACK || p[i] > b.max_m[i] + SLACK) {
        lg.violations
            .push(format!("packet {k}: TCP {p:?} m outside the safety box"));
    }
    if cfg.keep_moves && lg.moves.len() < EmulatorLog::MAX_KEPT {
        lg.moves.push(Received {
            ccount: pkt.ccount,
            q: q.clone(),
        });
    }
    // Like the controller: the commanded joints move at most one cycle's step.
    for i in 0..dof {
        let d = (q[i] - st.q_cmd[i]).clamp(-step_lim[i], step_lim[i]);
        st.q_cmd[i] += d;
    }
}

fn monitor(t: u16, st: &State, model: &RobotModel) -> Dat {
    let pose = |q: &[f64]| {
        let p = model.fk(q);
        let (a, b, c) = p.rotation.euler_angles();
        let t = p.translation.vector * 1e3;
        Dat::pose(&Pose {
            xyzabc: [t.x, t.y, t.z, a, b, c].map(|v| v as f32),
            l: [0.0; 2],
            sflg: [0; 2],
        })
    };
    match t {
        data_type::JOINT => Dat::joints(&st.q_cmd),
        data_type::FJOINT | data_type::FB_JOINT => Dat::joints(&st.q_f),
        data_type::POSE => pose(&st.q_cmd),
        data_type::FPOSE | data_type::FB_POSE => pose(&st.q_f),
        _ => Dat::default(),
    }
}

fn reply_for(pkt: &Packet, st: &State, model: &RobotModel) -> Packet {
    Packet {
        command: pkt.command,
        send_type: pkt.recv_type,
        recv_type: pkt.recv_type,
        dat: monitor(pkt.recv_type, st, model),
        tcount: st.tcount,
        ccount: pkt.ccount,
        recv_type_n: pkt.recv_type_n,
        dat_n: pkt.recv_type_n.map(|t| monitor(t, st, model)),
        ..Packet::default()
    }
}
