//! Agents as controllers: the policy of an `[[agents]]` entry, read from its checkpoint (alone or
//! with an ensemble that averages or votes) or spoken to as an external process.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::Policy;
use crate::config::ObservationLayout;

/// How an ensemble's members agree on one action (`agents.<name>.ensemble_vote`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnsembleVote {
    /// The mean of the members' actions.
    #[default]
    Mean,
    /// The proposal with the highest mean of the members' Q(s, a).
    CriticsMean,
    /// The proposal with the highest smallest Q(s, a) over the members.
    CriticsMin,
}

impl EnsembleVote {
    /// Whether this is the default vote (the mean), which a frozen scenario leaves out.
    pub fn is_mean(&self) -> bool {
        *self == EnsembleVote::Mean
    }
}

/// Where an agent's policy comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum AgentSource {
    /// An external process speaking the policy protocol: program and arguments.
    Process(Vec<String>),
    /// A checkpoint's actor, alone or with the actors of more checkpoints.
    Checkpoints {
        /// The agent's own checkpoint.
        path: PathBuf,
        /// More checkpoints acting beside it (an ensemble); empty for one actor.
        members: Vec<PathBuf>,
        /// How the members agree on one action.
        vote: EnsembleVote,
        /// A critic vote's margin for changing the winner (the critics' return units).
        margin: f32,
    },
}

/// What loading an agent needs besides its source.
pub struct AgentSetting<'a> {
    /// The observation agents read (the scenario's, without a shield's clearance gradient).
    pub layout: &'a ObservationLayout,
    /// `env.control.max_step_m` (m per unit action), which an external process is told.
    pub max_step_m: f64,
    /// How long an external policy may take to answer.
    pub process: super::process::ProcessPolicyConfig,
    /// The folder an external policy starts in (the scenario file's).
    pub cwd: &'a Path,
}

/// The policy of the agent `name` from `source`.
pub fn agent_policy(
    name: &str,
    source: &AgentSource,
    at: &AgentSetting,
) -> Result<Box<dyn Policy>, String> {
    let (path, members, vote, margin) = match source {
        AgentSource::Process(argv) => {
            let p = super::process::ProcessPolicy::start(
                argv,
                at.cwd,
                at.layout,
                3,
                at.max_step_m,
                at.process,
            )?;
            return Ok(Box::new(p));
        }
        AgentSource::Checkpoints {
            path,
            members,
            vote,
            margin,
        } => (path, members, *vote, *margin),
    };
    if members.is_empty() {
        return actor_policy(path, at.layout);
    }
    if vote != EnsembleVote::Mean {
        let nets = std::iter::once(path.as_path())
            .chain(members.iter().map(PathBuf::as_path))
            .map(actor_and_critic)
            .collect::<Result<Vec<_>, _>>()?;
        let inputs = nets[0].0.input_dim();
        let pessimistic = vote == EnsembleVote::CriticsMin;
        let ensemble = agents::policy::CriticVotePolicy::new(nets, pessimistic, margin)
            .map_err(|e| format!("agent {name}: {e}"))?;
        return fit_to_layout(ensemble, inputs, at.layout, path);
    }
    let policies = std::iter::once(path)
        .chain(members)
        .map(|p| actor_policy(p, at.layout))
        .collect::<Result<Vec<_>, _>>()?;
    let ensemble = agents::policy::MeanPolicy::new(policies)
        .ok_or_else(|| format!("agent {name}: an ensemble without members"))?;
    Ok(Box::new(ensemble))
}

/// The actor and the critic of the checkpoint `path` (a warm start, a critic vote).
pub fn actor_and_critic(path: &Path) -> Result<(agents::nn::Mlp, agents::nn::Mlp), String> {
    let (_, nets) =
        agents::checkpoint::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let take = |name: &str| {
        nets.iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m.clone())
            .ok_or_else(|| format!("{}: no network named {name}", path.display()))
    };
    Ok((take("actor")?, take("critic")?))
}

/// The actor of the checkpoint `path` as a policy reading observations of `layout`.
fn actor_policy(path: &Path, layout: &ObservationLayout) -> Result<Box<dyn Policy>, String> {
    let actor = super::process::load_actor(path)?;
    let inputs = actor.input_dim();
    fit_to_layout(
        agents::policy::ActorPolicy::new(actor),
        inputs,
        layout,
        path,
    )
}

/// `policy`, which takes `inputs` observation values, reading observations of `layout`; `path`
/// names its checkpoint in the error.
fn fit_to_layout(
    policy: impl Policy + 'static,
    inputs: usize,
    layout: &ObservationLayout,
    path: &Path,
) -> Result<Box<dyn Policy>, String> {
    let obs_dim = layout.len;
    // An agent trained without the obstacle's extent or approach speed (Agent#2, which
    // does not look at obstacles) reads the observation without them.
    if inputs == obs_dim {
        return Ok(Box::new(policy));
    }
    match layout
        .droppable_extras()
        .into_iter()
        .find(|r| inputs + r.len() == obs_dim)
    {
        Some(r) => Ok(Box::new(super::learned::Without::new(policy, r))),
        None => Err(format!(
            "{}: the actor takes {inputs} inputs but env.observation gives {obs_dim}; \
             evaluate it with the env.observation it was trained with",
            path.display(),
        )),
    }
}
