//! The harness as the other end of a pipe, for learners and policies outside it
//! (`docs/python.md`, `docs/plugins.md`):
//! - `harness serve env SCENARIO`: the reach-avoid environment in JSON lines, what the Python
//!   Gymnasium environment (`python/reach_avoid_gym`) wraps;
//! - `harness serve policy CHECKPOINT`: a committed agent's actor in the external-policy
//!   protocol, the reference for `process:` controllers.
//!
//! Both read one request per line on stdin and write one reply per line on stdout; a request
//! they cannot serve gets `{"ok": false, "error": …}` and the session goes on.

use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::PathBuf;

use crate::config::EnvConfig;
use crate::env::{EpisodeSpec, ReachAvoidEnv};
use crate::scenario;
use agents::{GoalEnv, GoalObs};

/// Version of the environment protocol.
pub const ENV_VERSION: u32 = 1;

/// The servers.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ServeCmd {
    /// The scenario's environment (its `env`, or an agent's training env with --agent) in
    /// JSON lines on stdin/stdout, with its test set as fixed episodes.
    Env {
        /// Scenario file.
        scenario: PathBuf,
        /// Use this `[[agents]]` entry's environment (its reward, its observation).
        #[arg(long)]
        agent: Option<String>,
        /// Overrides (`key.path=value`).
        #[arg(short = 's', long = "set")]
        set: Vec<String>,
    },
    /// A checkpoint's actor as an external policy (the `process:` protocol).
    Policy {
        /// Checkpoint written by `harness train` (`.safetensors`).
        checkpoint: PathBuf,
    },
}

/// Why a server could not start or went down.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The scenario, agent or checkpoint is not usable (exit 96).
    #[error("{0}")]
    Config(String),
    /// The pipe failed (exit 101).
    #[error("{0}")]
    Io(String),
}

impl ServeError {
    /// Whether the user's input is at fault (exit 96), not the run (exit 101).
    pub fn is_config(&self) -> bool {
        matches!(self, Self::Config(_))
    }
}

/// Runs the server `cmd` names over stdin and stdout until `stop` or the end of stdin.
pub fn run(cmd: &ServeCmd) -> Result<(), ServeError> {
    let (stdin, stdout) = (std::io::stdin(), std::io::stdout());
    match cmd {
        ServeCmd::Policy { checkpoint } => {
            let actor =
                crate::control::process::load_actor(checkpoint).map_err(ServeError::Config)?;
            crate::control::process::serve(actor, checkpoint, stdin.lock(), stdout.lock())
                .map_err(ServeError::Io)
        }
        ServeCmd::Env {
            scenario: file,
            agent,
            set,
        } => {
            let cfg = |e: &dyn std::fmt::Display| ServeError::Config(e.to_string());
            let overrides = scenario::parse_overrides(set).map_err(|e| cfg(&e))?;
            let sc = scenario::load(file, &overrides).map_err(|e| cfg(&e))?;
            let env = match agent {
                None => sc.env.clone(),
                Some(a) => match sc.agents.iter().find(|s| &s.name == a) {
                    Some(s) => s.env.clone(),
                    None => {
                        let names: Vec<_> = sc.agents.iter().map(|s| s.name.as_str()).collect();
                        return Err(cfg(&format!(
                            "{}: --agent {a:?}: expected one of {names:?}",
                            file.display()
                        )));
                    }
                },
            };
            let episodes = sc.episodes(file).map_err(|e| cfg(&e))?;
            let seed = agents::seed::derive_seed(&[&sc.name, "serve-env"]);
            let mut server = EnvServer::new(env, episodes, seed).map_err(|e| cfg(&e))?;
            server.serve(stdin.lock(), stdout.lock())
        }
    }
}

/// A request of the environment protocol, tagged by `op`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum EnvRequest {
    /// Shapes and settings; `encoding` chooses how the vectors of later replies travel.
    Hello {
        /// `json` (default): lists of numbers; `hex_f32`: the f32 values' little-endian bytes
        /// in hex, exact and about 10 µs a step faster to read in Python.
        #[serde(default)]
        encoding: Encoding,
    },
    /// Start an episode: the test set's `episode` (0-based) when given, else one drawn by
    /// Algorithm 1 from the environment's generator, reseeded with `seed` when given.
    Reset {
        /// Reseed the generator first.
        #[serde(default)]
        seed: Option<u64>,
        /// Index into the scenario's test set.
        #[serde(default)]
        episode: Option<usize>,
    },
    /// One control step with `action` (3 values in [-1, 1]); the reply's `info` is the vector
    /// of info columns in `hello`'s `info_names` order.
    Step {
        /// The normalised action.
        action: Vec<f32>,
    },
    /// Rewards of a batch (HER relabelling): rows of goals and of info columns.
    ComputeReward {
        /// `[B][goal_dim]` achieved goals (m).
        achieved: Vec<Vec<f32>>,
        /// `[B][goal_dim]` desired goals (m).
        desired: Vec<Vec<f32>>,
        /// `[B][info_dim]` info columns, in `info_names` order.
        info: Vec<Vec<f32>>,
    },
    /// Termination flags of a batch (same rows as `compute_reward`).
    ComputeTerminated {
        /// `[B][goal_dim]` achieved goals (m).
        achieved: Vec<Vec<f32>>,
        /// `[B][goal_dim]` desired goals (m).
        desired: Vec<Vec<f32>>,
        /// `[B][info_dim]` info columns.
        info: Vec<Vec<f32>>,
    },
    /// End the session.
    Stop,
}

/// How observation vectors travel in replies.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// Lists of numbers (each f32 written as the f64 of equal value, so it reads back exactly).
    #[default]
    Json,
    /// A hex string of the f32 values' little-endian bytes (8 characters a value).
    HexF32,
}

impl Encoding {
    fn vector(self, v: &[f32]) -> serde_json::Value {
        match self {
            Self::Json => v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>().into(),
            // Hand-written: eight hex digits a value are all it takes; no crate for that.
            Self::HexF32 => {
                const DIGITS: &[u8; 16] = b"0123456789abcdef";
                let mut s = String::with_capacity(v.len() * 8);
                for b in v.iter().flat_map(|x| x.to_le_bytes()) {
                    s.push(DIGITS[usize::from(b >> 4)].into());
                    s.push(DIGITS[usize::from(b & 15)].into());
                }
                s.into()
            }
        }
    }
}

/// The environment behind `harness serve env`.
pub struct EnvServer {
    env: ReachAvoidEnv,
    episodes: Vec<EpisodeSpec>,
    layout: crate::config::ObservationLayout,
    encoding: Encoding,
}

/// An observation on the wire: the vector, and the goals only where they are not the
/// observation's `tcp` and `goal` entries (as they are in this environment, so that a step's
/// reply stays short).
fn obs_json(
    o: &GoalObs,
    layout: &crate::config::ObservationLayout,
    enc: Encoding,
) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("observation".into(), enc.vector(&o.observation));
    if o.observation.get(layout.tcp.clone()) != Some(&o.achieved_goal[..]) {
        m.insert("achieved_goal".into(), enc.vector(&o.achieved_goal));
    }
    if o.observation.get(layout.goal.clone()) != Some(&o.desired_goal[..]) {
        m.insert("desired_goal".into(), enc.vector(&o.desired_goal));
    }
    m.into()
}

/// The reply to `step`, typed: no intermediate JSON tree on the hot path.
#[derive(Serialize)]
struct StepReply {
    ok: bool,
    obs: serde_json::Value,
    reward: f64,
    terminated: bool,
    truncated: bool,
    /// The info columns in `info_names` order.
    info: serde_json::Value,
}

impl EnvServer {
    /// The simulator on `env`, with `episodes` as the fixed episodes, its generator seeded
    /// with `seed` until a reset reseeds it.
    pub fn new(env: EnvConfig, episodes: Vec<EpisodeSpec>, seed: u64) -> Result<Self, String> {
        let layout = env.observation.layout();
        let env = ReachAvoidEnv::new(env, seed).map_err(|e| e.to_string())?;
        Ok(Self {
            env,
            episodes,
            layout,
            encoding: Encoding::Json,
        })
    }

    /// The reply line to one request, without its newline (`Err`: the `error` of a refusal).
    pub fn handle(&mut self, req: EnvRequest) -> Result<String, String> {
        let e = |e: agents::EnvError| e.to_string();
        let ok = |mut v: serde_json::Value| {
            if let Some(m) = v.as_object_mut() {
                m.insert("ok".into(), true.into());
            }
            v.to_string()
        };
        Ok(match req {
            EnvRequest::Hello { encoding } => ok(self.hello(encoding)),
            EnvRequest::Reset { seed, episode } => {
                let obs = match episode {
                    Some(i) => {
                        let ep = self.episodes.get(i).cloned().ok_or_else(|| {
                            format!("episode {i}: the test set has {}", self.episodes.len())
                        })?;
                        self.env.reset_to(ep).map_err(e)?
                    }
                    None => self.env.reset(seed).map_err(e)?,
                };
                let ep = self.env.episode().map(|s| serde_json::to_value(s).ok());
                let obs = obs_json(&obs, &self.layout, self.encoding);
                ok(serde_json::json!({"obs": obs, "episode": ep}))
            }
            EnvRequest::Step { action } => {
                let r = self.env.step(&action).map_err(e)?;
                let reply = StepReply {
                    ok: true,
                    obs: obs_json(&r.obs, &self.layout, self.encoding),
                    reward: r.reward.into(),
                    terminated: r.terminated,
                    truncated: r.truncated,
                    info: self.encoding.vector(&r.info),
                };
                serde_json::to_string(&reply).map_err(|e| e.to_string())?
            }
            EnvRequest::ComputeReward {
                achieved,
                desired,
                info,
            } => {
                let mut out = vec![0.0f32; achieved.len()];
                self.env
                    .compute_reward(
                        &achieved.concat(),
                        &desired.concat(),
                        &info.concat(),
                        &mut out,
                    )
                    .map_err(e)?;
                // As f64 of equal value: the f32s read back exactly.
                let out: Vec<f64> = out.into_iter().map(f64::from).collect();
                ok(serde_json::json!({ "reward": out }))
            }
            EnvRequest::ComputeTerminated {
                achieved,
                desired,
                info,
            } => {
                let mut out = vec![false; achieved.len()];
                self.env
                    .compute_terminated(
                        &achieved.concat(),
                        &desired.concat(),
                        &info.concat(),
                        &mut out,
                    )
                    .map_err(e)?;
                ok(serde_json::json!({ "terminated": out }))
            }
            EnvRequest::Stop => ok(serde_json::json!({})),
        })
    }

    /// `hello`: takes the client's `encoding`; what the environment is (dimensions, layout,
    /// limits, test-set size).
    fn hello(&mut self, encoding: Encoding) -> serde_json::Value {
        self.encoding = encoding;
        let s = self.env.spec();
        let c = self.env.config();
        serde_json::json!({
            "version": ENV_VERSION,
            "obs_dim": s.obs_dim,
            "goal_dim": s.goal_dim,
            "action_dim": s.action_dim,
            "info_names": s.info_names,
            "layout": crate::control::process::named_layout(&self.layout),
            "max_steps": c.episode.max_steps,
            "max_step_m": c.control.max_step_m,
            "control_dt_s": c.control.control_dt_s,
            "episodes": self.episodes.len(),
            "success_m": crate::results::SUCCESS_M,
            "encoding": encoding,
        })
    }

    /// Serves requests from `input` until `stop` or its end.
    pub fn serve(&mut self, input: impl BufRead, mut output: impl Write) -> Result<(), ServeError> {
        for line in input.lines() {
            let line = line.map_err(|e| ServeError::Io(format!("reading stdin: {e}")))?;
            let req = serde_json::from_str::<EnvRequest>(&line);
            let stop = matches!(req, Ok(EnvRequest::Stop));
            let reply = req
                .map_err(|e| format!("not a request: {e}"))
                .and_then(|r| self.handle(r))
                .unwrap_or_else(|why| serde_json::json!({ "ok": false, "error": why }).to_string());
            writeln!(output, "{reply}")
                .and_then(|()| output.flush())
                .map_err(|e| ServeError::Io(format!("writing stdout: {e}")))?;
            if stop {
                break;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session(lines: &[&str]) -> Vec<serde_json::Value> {
        let episodes = crate::scenario::testset::generate_testset(&EnvConfig::paper(), 2, 5)
            .expect("two episodes");
        let mut server = EnvServer::new(EnvConfig::paper(), episodes, 1).unwrap();
        let mut out = Vec::new();
        server.serve(lines.join("\n").as_bytes(), &mut out).unwrap();
        String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    fn hex_floats(s: &str) -> Vec<f32> {
        (0..s.len() / 8)
            .map(|i| {
                let b: Vec<u8> = (0..4)
                    .map(|k| u8::from_str_radix(&s[i * 8 + k * 2..i * 8 + k * 2 + 2], 16).unwrap())
                    .collect();
                f32::from_le_bytes([b[0], b[1], b[2], b[3]])
            })
            .collect()
    }

    #[test]
    fn a_bad_request_is_refused_with_a_reason_and_the_session_goes_on() {
        let r = session(&[
            r#"{"op":"hello"}"#,
            r#"{"op":"jump"}"#,
            r#"{"op":"step","action":[0,0,0]}"#,
            r#"{"op":"reset","episode":7}"#,
            r#"{"op":"reset","episode":1}"#,
            r#"{"op":"step","action":[0.5,0,0]}"#,
            r#"{"op":"stop"}"#,
            r#"{"op":"hello"}"#,
        ]);
        assert_eq!(r.len(), 7, "nothing after stop");
        assert_eq!(r[0]["ok"], true);
        assert!(r[1]["error"].as_str().unwrap().contains("not a request"));
        assert!(
            r[2]["error"].as_str().unwrap().contains("reset"),
            "{}",
            r[2]
        );
        assert!(r[3]["error"]
            .as_str()
            .unwrap()
            .contains("the test set has 2"));
        assert_eq!(r[4]["ok"], true);
        assert_eq!(r[5]["ok"], true);
        assert_eq!(r[6]["ok"], true);
    }

    #[test]
    fn hex_and_json_encodings_carry_the_same_f32_values_exactly() {
        let script = |enc: &str| {
            let hello = format!(r#"{{"op":"hello","encoding":"{enc}"}}"#);
            session(&[
                &hello,
                r#"{"op":"reset","episode":0}"#,
                r#"{"op":"step","action":[0.3,-0.7,0.1]}"#,
            ])
        };
        let (j, h) = (script("json"), script("hex_f32"));
        for (k, key) in [(1, "obs"), (2, "obs")] {
            let nums: Vec<f32> = j[k][key]["observation"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
                .collect();
            assert_eq!(nums, hex_floats(h[k][key]["observation"].as_str().unwrap()));
        }
        let info: Vec<f32> = j[2]["info"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();
        assert_eq!(info, hex_floats(h[2]["info"].as_str().unwrap()));
        assert_eq!(j[2]["reward"], h[2]["reward"]);
        assert!(
            j[1]["obs"].get("achieved_goal").is_none(),
            "the goals ride in the observation"
        );
    }
}
