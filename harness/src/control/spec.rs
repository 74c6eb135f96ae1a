//! The names of controllers in `eval.controllers`, parsed once: the schema deserialises them,
//! the scenario check validates them against the agents and the observation, and the runner
//! builds them.

use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

use crate::config::ObservationConfig;

/// Prefix of a controller that runs inside the shield ([`super::shield::Shielded`]).
pub const SHIELDED_PREFIX: &str = "shielded:";

/// A controller of `eval.controllers`, written as in the scenario file.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum ControllerSpec {
    /// `straight_line`: the scripted baseline, straight at the goal, no avoidance.
    StraightLine,
    /// `potential_field`: the classical reactive baseline ([`super::potential_field`]).
    PotentialField,
    /// `rrt_connect`: the sampling-based planner with knowledge of the obstacles
    /// ([`super::rrt_connect`]).
    RrtConnect,
    /// `agent:<name>`: the actor of the agent called `name`.
    Agent(String),
    /// `two_agent:<avoider>,<reacher>`: the paper's decision block over two agents.
    TwoAgent {
        /// Agent#1, acting below the decision threshold.
        avoider: String,
        /// Agent#2.
        reacher: String,
    },
    /// `process:<command…>`: an external policy, the command split at spaces
    /// ([`super::process`]).
    Process(Vec<String>),
    /// `shielded:<controller>`: any other controller inside the approach limit.
    Shielded(Box<ControllerSpec>),
}

/// What a controller name may be, for error messages.
pub const EXPECTED: &str = "straight_line, potential_field, rrt_connect, agent:<name> or \
                            two_agent:<avoider>,<reacher> naming [[agents]] entries, or \
                            process:<command>, optionally prefixed by shielded:";

impl std::str::FromStr for ControllerSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if let Some(inner) = s.strip_prefix(SHIELDED_PREFIX) {
            return match inner.parse()? {
                ControllerSpec::Shielded(_) => Err(format!("{s:?}: shielded twice")),
                c => Ok(Self::Shielded(Box::new(c))),
            };
        }
        let name_ok = |n: &str| {
            !n.is_empty()
                && n.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        };
        if s == "straight_line" {
            Ok(Self::StraightLine)
        } else if s == "potential_field" {
            Ok(Self::PotentialField)
        } else if s == "rrt_connect" {
            Ok(Self::RrtConnect)
        } else if let Some(cmd) = s.strip_prefix("process:") {
            let argv: Vec<String> = cmd.split_whitespace().map(String::from).collect();
            if argv.is_empty() {
                return Err(format!(
                    "{s:?}: process: needs a command, e.g. process:python3 policy.py"
                ));
            }
            Ok(Self::Process(argv))
        } else if let Some(n) = s.strip_prefix("agent:").filter(|n| name_ok(n)) {
            Ok(Self::Agent(n.into()))
        } else if let Some((a, b)) = s
            .strip_prefix("two_agent:")
            .and_then(|p| p.split_once(','))
            .filter(|(a, b)| name_ok(a) && name_ok(b))
        {
            Ok(Self::TwoAgent {
                avoider: a.into(),
                reacher: b.into(),
            })
        } else {
            Err(format!("{s:?} is not a controller: expected {EXPECTED}"))
        }
    }
}

impl TryFrom<String> for ControllerSpec {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::fmt::Display for ControllerSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::StraightLine => write!(f, "straight_line"),
            Self::PotentialField => write!(f, "potential_field"),
            Self::RrtConnect => write!(f, "rrt_connect"),
            Self::Agent(n) => write!(f, "agent:{n}"),
            Self::TwoAgent { avoider, reacher } => write!(f, "two_agent:{avoider},{reacher}"),
            Self::Process(argv) => write!(f, "process:{}", argv.join(" ")),
            Self::Shielded(c) => write!(f, "{SHIELDED_PREFIX}{c}"),
        }
    }
}

impl From<ControllerSpec> for String {
    fn from(c: ControllerSpec) -> String {
        c.to_string()
    }
}

impl ControllerSpec {
    /// The agents the controller uses, in order.
    pub fn agents(&self) -> Vec<&str> {
        match self {
            Self::StraightLine | Self::PotentialField | Self::RrtConnect | Self::Process(_) => {
                vec![]
            }
            Self::Agent(n) => vec![n],
            Self::TwoAgent { avoider, reacher } => vec![avoider, reacher],
            Self::Shielded(c) => c.agents(),
        }
    }

    /// The observation this controller is evaluated on, in a scenario whose agents take
    /// `scenario`. Learned agents and external policies take exactly the scenario's
    /// observation (the one they were trained on). The
    /// classical controllers read their inputs by name, so one that needs the obstacle's
    /// direction (`potential_field`, or a shield round a classical controller) gets the
    /// obstacle vector appended where the scenario's observation lacks it — as in the
    /// paper's 11-value observation of `paper-strict`. The vector is the same measurement
    /// `d_obs` is the length of (no other draw, no other sensing), so the episodes and the
    /// head's noise stay those every other controller meets. Every shield also gets the
    /// clearance gradient appended last (for itself: the controller inside reads the
    /// observation without it).
    pub fn observation_for(&self, scenario: &ObservationConfig) -> ObservationConfig {
        let needs_direction = match self {
            Self::PotentialField => true,
            Self::Shielded(inner) => matches!(
                **inner,
                Self::StraightLine | Self::PotentialField | Self::RrtConnect
            ),
            _ => false,
        };
        ObservationConfig {
            obstacle_vector: scenario.obstacle_vector || needs_direction,
            clearance_gradient: scenario.clearance_gradient || matches!(self, Self::Shielded(_)),
            ..*scenario
        }
    }

    /// Checks the controller against the scenario: every agent it names exists, and a shield
    /// round learned agents has the obstacle direction it needs. The error says what was
    /// expected.
    pub fn validate(
        &self,
        agents: &BTreeSet<String>,
        observation: &ObservationConfig,
    ) -> Result<(), String> {
        if let Self::Shielded(_) = self {
            if self
                .observation_for(observation)
                .layout()
                .obstacle_vector
                .is_none()
            {
                return Err(
                    "shielded: round learned agents or external policies only with \
                     env.observation.obstacle_vector = true (the shield needs the obstacle's \
                     direction, and the agents' observation is the one they were trained on)"
                        .into(),
                );
            }
        }
        match self.agents().into_iter().find(|a| !agents.contains(*a)) {
            Some(missing) => Err(format!("{EXPECTED} (no agent named {missing:?})")),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_names_parse_and_print_back_unchanged() {
        for s in [
            "straight_line",
            "agent:reach",
            "two_agent:avoid,reach",
            "shielded:two_agent:avoid_head,reach",
            "shielded:straight_line",
            "potential_field",
            "shielded:potential_field",
            "rrt_connect",
            "process:python3 serve.py --net actor",
            "shielded:process:harness serve-policy a.safetensors",
        ] {
            let c: ControllerSpec = s.parse().unwrap();
            assert_eq!(c.to_string(), s);
        }
        for bad in [
            "",
            "agent:",
            "two_agent:a",
            "two_agent:a,",
            "shielded:shielded:agent:a",
            "walk",
            "process:",
            "process:   ",
        ] {
            assert!(bad.parse::<ControllerSpec>().is_err(), "{bad:?} parsed");
        }
    }

    #[test]
    fn validation_names_a_missing_agent_and_a_shield_without_obstacle_direction() {
        let agents: BTreeSet<String> = ["avoid".to_string()].into();
        let obs = ObservationConfig::default();
        let two: ControllerSpec = "two_agent:avoid,reach".parse().unwrap();
        assert!(two
            .validate(&agents, &obs)
            .unwrap_err()
            .contains("\"reach\""));
        let sh: ControllerSpec = "shielded:agent:avoid".parse().unwrap();
        assert!(sh
            .validate(&agents, &obs)
            .unwrap_err()
            .contains("obstacle_vector"));
        let with_vec = ObservationConfig {
            obstacle_vector: true,
            ..obs
        };
        assert_eq!(sh.validate(&agents, &with_vec), Ok(()));
        let classical: ControllerSpec = "shielded:potential_field".parse().unwrap();
        assert_eq!(classical.validate(&agents, &obs), Ok(()));
    }

    #[test]
    fn classical_controllers_that_need_the_obstacle_direction_get_it_and_agents_keep_theirs() {
        let paper = ObservationConfig::default();
        assert!(paper.layout().obstacle_vector.is_none());
        for s in [
            "potential_field",
            "shielded:potential_field",
            "shielded:straight_line",
        ] {
            let c: ControllerSpec = s.parse().unwrap();
            let o = c.observation_for(&paper);
            assert!(o.layout().obstacle_vector.is_some(), "{s}");
            assert_eq!(
                o.layout().tcp,
                paper.layout().tcp,
                "{s}: the paper's values first"
            );
        }
        for s in [
            "agent:avoid",
            "two_agent:avoid,reach",
            "straight_line",
            "rrt_connect",
            "process:python3 p.py",
        ] {
            let c: ControllerSpec = s.parse().unwrap();
            assert_eq!(c.observation_for(&paper), paper, "{s}");
        }
        // A shield asks for the clearance gradient (appended last) and nothing else for a
        // controller that reads the scenario's observation.
        let c: ControllerSpec = "shielded:process:python3 p.py".parse().unwrap();
        let o = c.observation_for(&paper);
        assert!(o.clearance_gradient);
        assert_eq!(o.layout().without_clearance_gradient(), paper.layout());
        assert_eq!(
            ObservationConfig {
                clearance_gradient: false,
                ..o
            },
            paper
        );
    }
}
