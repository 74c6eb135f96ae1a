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
use std::collections::BTreeMap;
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
    /// Shapes and settings.
    Hello,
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
    /// One control step with `action` (3 values in [-1, 1]).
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

/// The environment behind `harness serve env`.
pub struct EnvServer {
    env: ReachAvoidEnv,
    episodes: Vec<EpisodeSpec>,
}

fn obs_json(o: &GoalObs) -> serde_json::Value {
    serde_json::json!({
        "observation": o.observation,
        "achieved_goal": o.achieved_goal,
        "desired_goal": o.desired_goal,
    })
}

impl EnvServer {
    /// The simulator on `env`, with `episodes` as the fixed episodes, its generator seeded
    /// with `seed` until a reset reseeds it.
    pub fn new(env: EnvConfig, episodes: Vec<EpisodeSpec>, seed: u64) -> Result<Self, String> {
        let env = ReachAvoidEnv::new(env, seed).map_err(|e| e.to_string())?;
        Ok(Self { env, episodes })
    }

    fn info(&self, values: &[f32]) -> BTreeMap<&'static str, f32> {
        self.env
            .spec()
            .info_names
            .into_iter()
            .zip(values.iter().copied())
            .collect()
    }

    /// The reply to one request (`Err`: its `error`).
    pub fn handle(&mut self, req: EnvRequest) -> Result<serde_json::Value, String> {
        let e = |e: agents::EnvError| e.to_string();
        Ok(match req {
            EnvRequest::Hello => {
                let s = self.env.spec();
                let c = self.env.config();
                let layout = crate::control::process::named_layout(&c.observation.layout());
                serde_json::json!({
                    "version": ENV_VERSION,
                    "obs_dim": s.obs_dim,
                    "goal_dim": s.goal_dim,
                    "action_dim": s.action_dim,
                    "info_names": s.info_names,
                    "layout": layout,
                    "max_steps": c.episode.max_steps,
                    "max_step_m": c.control.max_step_m,
                    "control_dt_s": c.control.control_dt_s,
                    "episodes": self.episodes.len(),
                    "success_m": crate::results::SUCCESS_M,
                })
            }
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
                serde_json::json!({"obs": obs_json(&obs), "episode": ep})
            }
            EnvRequest::Step { action } => {
                let r = self.env.step(&action).map_err(e)?;
                serde_json::json!({
                    "obs": obs_json(&r.obs),
                    "reward": r.reward,
                    "terminated": r.terminated,
                    "truncated": r.truncated,
                    "info": self.info(&r.info),
                })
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
                serde_json::json!({ "reward": out })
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
                serde_json::json!({ "terminated": out })
            }
            EnvRequest::Stop => serde_json::json!({}),
        })
    }

    /// Serves requests from `input` until `stop` or its end.
    pub fn serve(&mut self, input: impl BufRead, mut output: impl Write) -> Result<(), ServeError> {
        for line in input.lines() {
            let line = line.map_err(|e| ServeError::Io(format!("reading stdin: {e}")))?;
            let req = serde_json::from_str::<EnvRequest>(&line);
            let stop = matches!(req, Ok(EnvRequest::Stop));
            let reply = match req.map_err(|e| format!("not a request: {e}")) {
                Ok(r) => self.handle(r),
                Err(e) => Err(e),
            };
            let mut v = match reply {
                Ok(v) => v,
                Err(why) => serde_json::json!({ "error": why }),
            };
            let ok = v.get("error").is_none();
            if let Some(m) = v.as_object_mut() {
                m.insert("ok".into(), ok.into());
            }
            writeln!(output, "{v}")
                .and_then(|()| output.flush())
                .map_err(|e| ServeError::Io(format!("writing stdout: {e}")))?;
            if stop {
                break;
            }
        }
        Ok(())
    }
}
