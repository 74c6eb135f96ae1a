//! `harness emulate …`: the emulators set up from a scenario (or the paper defaults) and run
//! until their stop condition. The CLI only parses the arguments and maps the errors.

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use crate::config::{home_and_tool, load_robot, EnvConfig};
use crate::results::io::write_json;
use crate::scenario::{self, Scenario};

/// Why an emulator could not run.
#[derive(Debug, thiserror::Error)]
pub enum EmulateError {
    /// The scenario, an override or an argument is invalid (exit 96).
    #[error("{0}")]
    Config(String),
    /// The emulator failed while running (exit 101).
    #[error("{0}")]
    Run(String),
}

impl EmulateError {
    /// Whether the user's input is at fault (exit 96), not the run (exit 101).
    pub fn is_config(&self) -> bool {
        matches!(self, Self::Config(_))
    }
}

fn config(e: impl std::fmt::Display) -> EmulateError {
    EmulateError::Config(e.to_string())
}

fn run_err(e: impl std::fmt::Display) -> EmulateError {
    EmulateError::Run(e.to_string())
}

/// The emulators.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum EmulateCmd {
    /// A MELFA controller in real-time external control mode (UDP). Prints `listening on
    /// ADDR` first; with --log, writes its counters and every limit violation it found.
    Melfa(MelfaArgs),
    /// The wrist sensor head: frames from the simulated head looking at a simulated scene, at
    /// 15 Hz, over a new pseudo-terminal (its path is printed) or a TCP socket.
    Head(HeadArgs),
    /// The reference driver of the external-process plugin protocol (JSON lines on
    /// stdin/stdout, docs/plugins.md), wrapping the simulator.
    Driver,
}

/// The setting of an emulator: a scenario file and overrides for it.
#[derive(Debug, Clone, clap::Args)]
pub struct Setting {
    /// Scenario giving the robot, its home pose, the workspace, `backend.melfa` and the test
    /// set; the paper defaults when absent.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Overrides for that scenario (`key.path=value`).
    #[arg(short = 's', long = "set")]
    pub set: Vec<String>,
}

impl Setting {
    /// The scenario (when given) and its `env`, else the paper defaults.
    pub fn load(&self) -> Result<(Option<Scenario>, EnvConfig), EmulateError> {
        let overrides = scenario::parse_overrides(&self.set).map_err(config)?;
        let sc = self
            .scenario
            .as_deref()
            .map(|f| scenario::load(f, &overrides).map_err(config))
            .transpose()?;
        let env = sc
            .as_ref()
            .map_or_else(EnvConfig::default, |s| s.env.clone());
        Ok((sc, env))
    }
}

/// `harness emulate melfa`.
#[derive(Debug, Clone, clap::Args)]
pub struct MelfaArgs {
    /// Address to listen on (port 0: any free port).
    #[arg(long, default_value = "127.0.0.1:10000")]
    pub bind: String,
    /// The robot and controller settings.
    #[command(flatten)]
    pub setting: Setting,
    /// Answer at the controller's period (otherwise at once).
    #[arg(long)]
    pub realtime: bool,
    /// Mxt filter time constant (ms; 0: none).
    #[arg(long, default_value_t = 0.0)]
    pub filter_ms: f64,
    /// Injected faults.
    #[command(flatten)]
    pub faults: super::melfa::Faults,
    /// ...the delay of every `--delay-every`-th reply (ms).
    #[arg(long, default_value_t = 0.0)]
    pub delay_ms: f64,
    /// Write the log (JSON, atomically) here after every session and at exit.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Exit after this many sessions have ended (0: run until killed).
    #[arg(long, default_value_t = 0)]
    pub sessions: u64,
}

/// Runs the MELFA controller emulator; `out` gets the `listening on ADDR` line first.
pub fn melfa(
    a: &MelfaArgs,
    out: &mut dyn Write,
) -> Result<super::melfa::EmulatorLog, EmulateError> {
    use super::melfa::{Emulator, EmulatorConfig, EmulatorLog};
    let (sc, env) = a.setting.load()?;
    let melfa = sc
        .as_ref()
        .map(|s| s.backend.melfa.clone())
        .unwrap_or_default();
    let model = Arc::new(load_robot(&env.robot).map_err(config)?);
    let (home, _) = home_and_tool(&env, &model).map_err(config)?;
    let limits = crate::backend::melfa::Limits::new(&model, &env, &melfa);
    let cfg = EmulatorConfig {
        model,
        initial_q: home,
        period_s: melfa.period_s,
        realtime: a.realtime,
        filter_s: a.filter_ms * 1e-3,
        safety_box: limits.safety_box,
        cycle_speed_fraction: melfa.cycle_speed_fraction,
        faults: super::melfa::Faults {
            delay_s: a.delay_ms * 1e-3,
            ..a.faults.clone()
        },
        keep_moves: false,
    };
    let emu =
        Emulator::start(&a.bind, cfg).map_err(|e| run_err(format!("bind {}: {e}", a.bind)))?;
    writeln!(out, "listening on {}", emu.addr()).map_err(run_err)?;
    out.flush().map_err(run_err)?;
    let write_log = |l: &EmulatorLog| match &a.log {
        Some(p) => write_json(p, l).map_err(run_err),
        None => Ok(()),
    };
    let mut ends = 0;
    loop {
        std::thread::sleep(std::time::Duration::from_millis(100));
        let l = emu.log();
        if l.ends != ends {
            ends = l.ends;
            write_log(&l)?;
        }
        if a.sessions > 0 && l.ends >= a.sessions {
            break;
        }
    }
    let l = emu.stop();
    write_log(&l)?;
    Ok(l)
}

/// `harness emulate head`.
#[derive(Debug, Clone, clap::Args)]
pub struct HeadArgs {
    /// The head (`env.sensor_head`) and the test set whose obstacles it sees.
    #[command(flatten)]
    pub setting: Setting,
    /// Test-set episode whose obstacles are shown (all present).
    #[arg(long, default_value_t = 0)]
    pub episode: usize,
    /// TCP position x,y,z (m); default the episode's start.
    #[arg(long, value_delimiter = ',')]
    pub tcp_m: Vec<f64>,
    /// Serve one TCP client at this address instead of a pseudo-terminal.
    #[arg(long)]
    pub bind: Option<String>,
    /// Stop sending after this many frames (the host must call the head stale).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
    /// Garbage bytes before every n-th frame (the host must resynchronise).
    #[arg(long, default_value_t = 0)]
    pub garbage_every: u64,
    /// Frame rate (Hz).
    #[arg(long, default_value_t = 15.0)]
    pub rate_hz: f64,
}

/// The head stream `a` describes: the episode's obstacles, all present, seen from the TCP.
pub fn head_stream(a: &HeadArgs) -> Result<super::head::HeadStream, EmulateError> {
    use crate::sim::obstacle::Scene;
    let (sc, env) = a.setting.load()?;
    let episode = match (&sc, &a.setting.scenario) {
        (Some(s), Some(f)) => s
            .episodes(f)
            .map_err(config)?
            .get(a.episode)
            .cloned()
            .ok_or_else(|| config(format!("--episode {}: not in the test set", a.episode)))?,
        _ => crate::env::EpisodeSpec {
            start_m: [0.9, 0.0, 0.75],
            goal_m: [0.9, 0.0, 0.75],
            obstacles: Vec::new(),
        },
    };
    let model = load_robot(&env.robot).map_err(config)?;
    let (_, tool) = home_and_tool(&env, &model).map_err(config)?;
    let p = match a.tcp_m.as_slice() {
        [x, y, z] => [*x, *y, *z],
        [] => episode.start_m,
        _ => return Err(config("--tcp-m: expected x,y,z (m)")),
    };
    let tcp = nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(p[0], p[1], p[2]), tool);
    let scene = Scene::all_present(&episode.obstacles, 0, 0.0);
    let head = crate::sim::tof::SensorHead::new(env.sensor_head.clone(), 1)
        .map_err(|e| config(format!("{}: {}", e.field, e.expected)))?;
    Ok(super::head::HeadStream {
        head,
        scene,
        tcp,
        rate_hz: a.rate_hz,
        max_frames: a.frames,
        garbage_every: a.garbage_every,
    })
}

/// Runs the head emulator over a TCP socket (`--bind`) or a new pseudo-terminal; `out` gets
/// `listening on tcp://ADDR` or `pty PATH` first. Returns the number of frames sent.
pub fn head(a: &HeadArgs, out: &mut dyn Write) -> Result<u64, EmulateError> {
    let mut stream = head_stream(a)?;
    let stop = AtomicBool::new(false);
    match &a.bind {
        Some(addr) => {
            let l = std::net::TcpListener::bind(addr)
                .map_err(|e| run_err(format!("bind {addr}: {e}")))?;
            let local = l.local_addr().map_err(run_err)?;
            writeln!(out, "listening on tcp://{local}").map_err(run_err)?;
            out.flush().map_err(run_err)?;
            let (mut sock, _) = l.accept().map_err(run_err)?;
            Ok(stream.run(&mut sock, &stop))
        }
        None => {
            let (mut master, slave) = serialport::TTYPort::pair()
                .map_err(|e| run_err(format!("pseudo-terminal: {e}")))?;
            let name = serialport::SerialPort::name(&slave).unwrap_or_default();
            writeln!(out, "pty {name}").map_err(run_err)?;
            out.flush().map_err(run_err)?;
            Ok(stream.run(&mut master, &stop))
        }
    }
}

/// Runs one emulator until its stop condition; progress lines go to `out`, the closing
/// summary to stderr.
pub fn run(cmd: &EmulateCmd, out: &mut dyn Write) -> Result<(), EmulateError> {
    match cmd {
        EmulateCmd::Driver => {
            let stdin = std::io::stdin();
            super::driver::serve(stdin.lock(), std::io::stdout().lock())
                .map_err(|e| run_err(format!("driver: {e}")))
        }
        EmulateCmd::Melfa(a) => {
            let l = melfa(a, out)?;
            eprintln!(
                "emulator: {} sessions, {} moves, {} violations",
                l.sessions,
                l.move_count,
                l.violations.len()
            );
            Ok(())
        }
        EmulateCmd::Head(a) => {
            let n = head(a, out)?;
            eprintln!("head: {n} frames sent");
            Ok(())
        }
    }
}
