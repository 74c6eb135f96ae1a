//! Controllers: everything an evaluation can put in charge of the arm, behind the one policy
//! interface ([`Policy`], from the learning crate). A controller is named in
//! `eval.controllers` ([`ControllerSpec`]) and built here from the scenario's settings; each
//! kind lives in its own file: the scripted [`straight_line`], the [`learned`] agents and the
//! two-agent system, external policies in another [`process`], the classical
//! [`potential_field`], the [`rrt_connect`] planner, and the [`shield`] that wraps any of them;
//! [`agent`] loads an agent's networks (an ensemble's too) or starts its process. Controllers
//! read observations through [`ObservationLayout`], never by literal index.

pub mod agent;
pub mod learned;
pub mod potential_field;
pub mod process;
pub mod rrt_connect;
pub mod shield;
pub mod spec;
pub mod straight_line;

pub use agents::policy::Policy;
pub use spec::{ControllerSpec, SHIELDED_PREFIX};

use crate::config::ObservationLayout;
use agents::decision::DecisionConfig;

/// What building a controller needs from the scenario.
pub struct BuildContext<'a> {
    /// The observation's layout (from `env.observation`).
    pub layout: ObservationLayout,
    /// `env.control.max_step_m` (m per unit action).
    pub max_step_m: f64,
    /// `env.control.control_dt_s` (s).
    pub control_dt_s: f64,
    /// The decision block of `two_agent:`.
    pub decision: DecisionConfig,
    /// The approach limit of `shielded:`.
    pub shield: shield::ShieldConfig,
    /// The gains of `potential_field`.
    pub potential_field: potential_field::PotentialFieldConfig,
    /// The settings of `rrt_connect`.
    pub rrt: rrt_connect::RrtConfig,
    /// The environment (robot, workspace, control period) a planner plans in.
    pub env: &'a crate::config::EnvConfig,
    /// Where the evaluation loop puts each episode before it starts (read by planners).
    pub feed: rrt_connect::EpisodeFeed,
    /// Seed of the controllers' own random draws.
    pub seed: u64,
    /// Where each `[[agents]]` entry's policy comes from, by name.
    pub agents: &'a [(String, agent::AgentSource)],
    /// The observation agents read: the scenario's, without the clearance gradient a shield
    /// adds (an actor's input length is checked against it).
    pub agent_layout: &'a ObservationLayout,
    /// How long external policies may take to answer.
    pub process: process::ProcessPolicyConfig,
    /// The folder external policies start in (the scenario file's).
    pub cwd: &'a std::path::Path,
}

impl BuildContext<'_> {
    /// The policy of the agent `name`.
    fn agent(&self, name: &str) -> Result<Box<dyn Policy>, String> {
        let (_, source) = self
            .agents
            .iter()
            .find(|(n, _)| n == name)
            .ok_or_else(|| format!("no agent named {name:?}"))?;
        let setting = agent::AgentSetting {
            layout: self.agent_layout,
            max_step_m: self.max_step_m,
            process: self.process,
            cwd: self.cwd,
        };
        agent::agent_policy(name, source, &setting)
    }
}

/// Builds the controller `spec` names.
pub fn build(spec: &ControllerSpec, ctx: &BuildContext) -> Result<Box<dyn Policy>, String> {
    Ok(match spec {
        ControllerSpec::StraightLine => Box::new(straight_line::StraightLine {
            max_step_m: ctx.max_step_m as f32,
            layout: ctx.layout.clone(),
        }),
        ControllerSpec::PotentialField => Box::new(
            potential_field::PotentialField::new(ctx.potential_field, &ctx.layout, ctx.max_step_m)
                .ok_or_else(|| format!("{spec}: needs env.observation.obstacle_vector = true"))?,
        ),
        ControllerSpec::RrtConnect => {
            let setting = rrt_connect::RrtSetting::from_env(ctx.env).map_err(|e| e.to_string())?;
            Box::new(rrt_connect::RrtConnect::new(
                ctx.rrt,
                setting,
                &ctx.layout,
                ctx.feed.clone(),
                ctx.seed,
                Default::default(),
            ))
        }
        ControllerSpec::Agent(name) => ctx.agent(name)?,
        ControllerSpec::TwoAgent { avoider, reacher } => Box::new(learned::decision_block(
            ctx.decision,
            &ctx.layout,
            ctx.agent(avoider)?,
            ctx.agent(reacher)?,
        )),
        ControllerSpec::Process(argv) => Box::new(process::ProcessPolicy::start(
            argv,
            ctx.cwd,
            &ctx.layout,
            3,
            ctx.max_step_m,
            ctx.process,
        )?),
        ControllerSpec::Shielded(inner) => {
            // The controller inside reads the scenario's observation, without the clearance
            // gradient the shield asks for (`ControllerSpec::observation_for`).
            let inner_ctx = BuildContext {
                layout: if ctx.env.observation.clearance_gradient {
                    ctx.layout.clone()
                } else {
                    ctx.layout.without_clearance_gradient()
                },
                feed: ctx.feed.clone(),
                ..*ctx
            };
            Box::new(
                shield::Shielded::new(
                    (build(inner, &inner_ctx)?, &inner_ctx.layout),
                    ctx.shield,
                    &ctx.layout,
                    ctx.max_step_m,
                    ctx.control_dt_s,
                    ctx.env.episode.workspace,
                )
                .ok_or_else(|| {
                    format!(
                        "{spec}: shielded controllers need env.observation.obstacle_vector = true"
                    )
                })?,
            )
        }
    })
}
