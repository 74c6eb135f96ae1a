//! External policies: a process that picks the actions, spoken to in the JSON lines of
//! [`crate::protocol::policy`] (`docs/plugins.md`). `process:<command…>` in `eval.controllers`,
//! or an `[[agents]]` entry with `process = [...]` (then usable inside `two_agent:` as either
//! agent), so an SB3 or PyTorch policy is scored on the same episodes as the committed agents.
//!
//! A process that cannot start, exits, stays silent beyond `timeout_s`, answers garbage or
//! `ok: false` is a fault ([`Policy::fault`]): the run stops naming it (exit 101), it never
//! goes on with made-up actions. [`serve`] is the other end for a committed checkpoint
//! (`harness serve-policy`), the reference a policy author can compare against.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::Path;
use std::time::Duration;

use crate::config::ObservationLayout;
use crate::protocol::pipe::LineProcess;
use crate::protocol::policy::{Reply, Request, VERSION};
use agents::policy::{ActorPolicy, Policy};

/// `[process_policy]`: waits for external policies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessPolicyConfig {
    /// Longest wait for the reply to `hello` (s): start-up, e.g. importing PyTorch.
    pub start_timeout_s: f64,
    /// Longest wait for any other reply (s).
    pub timeout_s: f64,
}

impl Default for ProcessPolicyConfig {
    fn default() -> Self {
        Self {
            start_timeout_s: 60.0,
            timeout_s: 5.0,
        }
    }
}

impl ProcessPolicyConfig {
    /// Whether every value is the default (then not written into frozen configurations).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks that both waits are positive finite times: `(field, expected, found)`.
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        for (f, t) in [
            ("start_timeout_s", self.start_timeout_s),
            ("timeout_s", self.timeout_s),
        ] {
            if !(t > 0.0 && t.is_finite()) {
                return Err((
                    format!("process_policy.{f}"),
                    "a positive finite time (s)".into(),
                    t.to_string(),
                ));
            }
        }
        Ok(())
    }
}

/// The named parts of an observation layout, as `hello` sends them.
pub fn named_layout(l: &ObservationLayout) -> BTreeMap<String, [usize; 2]> {
    let mut m = BTreeMap::new();
    let mut put = |n: &str, r: &std::ops::Range<usize>| {
        m.insert(n.to_string(), [r.start, r.end]);
    };
    put("tcp", &l.tcp);
    put("velocity", &l.velocity);
    put("goal", &l.goal);
    put("d_obs", &(l.d_obs..l.d_obs + 1));
    put("contact", &(l.contact..l.contact + 1));
    if let Some(r) = &l.goal_delta {
        put("goal_delta", r);
    }
    if let Some(r) = &l.obstacle_vector {
        put("obstacle_vector", r);
    }
    if let Some(i) = l.obstacle_approach {
        put("obstacle_approach", &(i..i + 1));
    }
    if let Some(r) = &l.obstacle_extent {
        put("obstacle_extent", r);
    }
    if let Some(r) = &l.clearance_gradient {
        put("clearance_gradient", r);
    }
    m
}

/// A policy served by a child process.
pub struct ProcessPolicy {
    command: Vec<String>,
    child: Option<LineProcess>,
    timeout: Duration,
    act_dim: usize,
    acting: Option<u8>,
    fault: Option<String>,
}

impl ProcessPolicy {
    /// Starts `command` in the folder `cwd` (the scenario file's, so that relative paths in it
    /// mean what they mean for checkpoints) and greets it; an error names the command.
    pub fn start(
        command: &[String],
        cwd: &Path,
        layout: &ObservationLayout,
        act_dim: usize,
        max_step_m: f64,
        cfg: ProcessPolicyConfig,
    ) -> Result<Self, String> {
        let child = LineProcess::spawn_in(command, Some(cwd))?;
        let mut p = Self {
            command: command.to_vec(),
            child: Some(child),
            timeout: Duration::from_secs_f64(cfg.start_timeout_s),
            act_dim,
            acting: None,
            fault: None,
        };
        let hello = p.call(&Request::Hello {
            version: VERSION,
            obs_dim: layout.len,
            act_dim,
            layout: named_layout(layout),
            max_step_m,
        })?;
        if hello.version != Some(VERSION) {
            return Err(p.named(format!(
                "speaks policy protocol version {:?}, the harness {VERSION}",
                hello.version
            )));
        }
        p.timeout = Duration::from_secs_f64(cfg.timeout_s);
        Ok(p)
    }

    fn named(&self, what: String) -> String {
        format!("policy process {:?} {what}", self.command.join(" "))
    }

    fn call(&mut self, req: &Request) -> Result<Reply, String> {
        let op = match req {
            Request::Hello { .. } => "hello",
            Request::Reset => "reset",
            Request::Act { .. } => "act",
            Request::Stop => "stop",
        };
        let line = serde_json::to_string(req).map_err(|e| format!("encoding {op}: {e}"))?;
        let Some(child) = &mut self.child else {
            return Err(self.named("is not running".into()));
        };
        let text = child
            .call(op, &line, self.timeout)
            .map_err(|e| e.to_string())
            .and_then(|t| {
                serde_json::from_str::<Reply>(&t)
                    .map_err(|e| format!("sent a malformed reply to `{op}`: {e}: {t:.200}"))
            });
        let reply = text.map_err(|e| self.named(e))?;
        if !reply.ok {
            let why = reply.error.unwrap_or_else(|| "no reason given".into());
            return Err(self.named(format!("reported on `{op}`: {why}")));
        }
        Ok(reply)
    }

    fn fail(&mut self, why: String) {
        if self.fault.is_none() {
            self.fault = Some(why);
        }
        if let Some(c) = self.child.take() {
            c.close();
        }
    }
}

impl Policy for ProcessPolicy {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        out.fill(0.0);
        if self.fault.is_some() {
            return;
        }
        let r = self
            .call(&Request::Act { obs: obs.to_vec() })
            .and_then(|r| {
                let a = r.action.unwrap_or_default();
                if a.len() != self.act_dim || a.iter().any(|x| !x.is_finite()) {
                    return Err(self.named(format!(
                        "answered `act` with {a:?}: expected {} finite values in [-1, 1]",
                        self.act_dim
                    )));
                }
                Ok((a, r.acting))
            });
        match r {
            Ok((a, acting)) => {
                // Out-of-range values are clipped as the environment clips any action.
                for (o, x) in out.iter_mut().zip(a) {
                    *o = x.clamp(-1.0, 1.0);
                }
                self.acting = acting;
            }
            Err(e) => self.fail(e),
        }
    }

    fn reset(&mut self) {
        self.acting = None;
        if self.fault.is_none() {
            if let Err(e) = self.call(&Request::Reset) {
                self.fail(e);
            }
        }
    }

    fn acting(&self) -> Option<u8> {
        self.acting
    }

    fn fault(&self) -> Option<String> {
        self.fault.clone()
    }
}

impl Drop for ProcessPolicy {
    fn drop(&mut self) {
        if self.fault.is_none() && self.child.is_some() {
            let _ = self.call(&Request::Stop);
        }
        if let Some(c) = self.child.take() {
            c.close();
        }
    }
}

/// The actor network of the checkpoint `path`.
pub fn load_actor(path: &Path) -> Result<agents::nn::Mlp, String> {
    let (_, nets) = agents::checkpoint::load(path).map_err(|e| e.to_string())?;
    nets.into_iter()
        .find(|(n, _)| n == "actor")
        .map(|(_, a)| a)
        .ok_or_else(|| format!("{}: checkpoint has no actor", path.display()))
}

/// Serves `actor` (read from `path`, named in errors) over `input`/`output` until `stop` or
/// the end of `input` (`harness serve policy`). A request it cannot serve gets `ok: false`
/// naming why.
pub fn serve(
    actor: agents::nn::Mlp,
    path: &Path,
    input: impl BufRead,
    mut output: impl Write,
) -> Result<(), String> {
    let inputs = actor.input_dim();
    let mut policy = ActorPolicy::new(actor);
    let mut action = vec![0.0f32; 3];
    for line in input.lines() {
        let line = line.map_err(|e| format!("reading stdin: {e}"))?;
        let (reply, stop) = match serde_json::from_str::<Request>(&line) {
            Err(e) => (Reply::error(format!("not a request: {e}")), false),
            Ok(Request::Hello {
                version,
                obs_dim,
                act_dim,
                ..
            }) => {
                if version != VERSION {
                    (
                        Reply::error(format!("protocol {version}, this server {VERSION}")),
                        false,
                    )
                } else if obs_dim != inputs || act_dim != 3 {
                    let why = format!(
                        "{}: the actor takes {inputs} inputs and gives 3 actions; \
                         asked for {obs_dim} and {act_dim}",
                        path.display()
                    );
                    (Reply::error(why), false)
                } else {
                    action = vec![0.0; act_dim];
                    let r = Reply {
                        version: Some(VERSION),
                        ..Reply::ok()
                    };
                    (r, false)
                }
            }
            Ok(Request::Reset) => (Reply::ok(), false),
            Ok(Request::Act { obs }) if obs.len() == inputs => {
                policy.act(&obs, &mut action);
                let r = Reply {
                    action: Some(action.clone()),
                    ..Reply::ok()
                };
                (r, false)
            }
            Ok(Request::Act { obs }) => (
                Reply::error(format!("obs has {} values, the actor {inputs}", obs.len())),
                false,
            ),
            Ok(Request::Stop) => (Reply::ok(), true),
        };
        let text = serde_json::to_string(&reply).map_err(|e| e.to_string())?;
        writeln!(output, "{text}")
            .and_then(|()| output.flush())
            .map_err(|e| format!("writing stdout: {e}"))?;
        if stop {
            break;
        }
    }
    Ok(())
}
