//! The external-policy protocol: JSON lines between the harness and a process that picks the
//! actions (`process:<command…>` controllers and `[[agents]] process = [...]` agents). One
//! reply line per request line. Documented for policy authors in `docs/plugins.md`; version
//! [`VERSION`]. Observations and actions are the vectors the learned agents see: the
//! observation in the scenario's `env.observation` layout (positions in m, velocity in m/s,
//! the contact flag 0/1, the goal delta in steps), the action in [-1, 1] per axis
//! (× `env.control.max_step_m` = the TCP displacement in m).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Protocol version.
pub const VERSION: u32 = 1;

/// A request, tagged by `op`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    /// First message: what the policy will be asked.
    Hello {
        /// Protocol version of the harness.
        version: u32,
        /// Length of every `obs`.
        obs_dim: usize,
        /// Length of every `action` expected back.
        act_dim: usize,
        /// Where each named part sits in `obs`: name → `[start, end)` (e.g. `"tcp": [0, 3]`,
        /// `"d_obs": [6, 7]`).
        layout: BTreeMap<String, [usize; 2]>,
        /// Metres of TCP displacement per unit action (`env.control.max_step_m`).
        max_step_m: f64,
    },
    /// An episode starts: forget any state carried between steps.
    Reset,
    /// Pick the action for `obs`.
    Act {
        /// The observation.
        obs: Vec<f32>,
    },
    /// The evaluation is over; the process replies and exits.
    Stop,
}

/// A reply. `ok: false` is a fault: the run stops with `error`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reply {
    /// Whether the request was served.
    pub ok: bool,
    /// Protocol version (the reply to `hello`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<u32>,
    /// The action (the reply to `act`), `act_dim` values in [-1, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action: Option<Vec<f32>>,
    /// For a policy that combines several (a two-agent system of its own): which acted,
    /// 1-based, counted in the results as Agent#1 / Agent#2 steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acting: Option<u8>,
    /// What went wrong (with `ok: false`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl Reply {
    /// A reply without payload.
    pub fn ok() -> Self {
        Self {
            ok: true,
            version: None,
            action: None,
            acting: None,
            error: None,
        }
    }

    /// A fault reply.
    pub fn error(why: impl Into<String>) -> Self {
        Self {
            ok: false,
            error: Some(why.into()),
            ..Self::ok()
        }
    }
}
