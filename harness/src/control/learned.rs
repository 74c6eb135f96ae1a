//! Learned controllers: one agent's actor (`agent:<name>`) and the paper's two-agent system
//! (`two_agent:<avoider>,<reacher>`, §2.3.2), whose decision block reads `d_obs` and the
//! distance to the goal from the observation layout.

use agents::decision::{ActorPolicy, DecisionBlock, DecisionConfig, Release};
use agents::nn::Mlp;
use agents::policy::Policy;

use crate::config::ObservationLayout;

/// The paper's two-agent system: Agent#1 (avoider) below the decision threshold on `d_obs`,
/// Agent#2 otherwise, and Agent#2 whenever the goal is nearer than `release_below` (or, with
/// `stall_steps`, for the rest of an episode in which Agent#1 stopped making progress).
pub type TwoAgent = DecisionBlock<ActorPolicy, ActorPolicy>;

/// Combines the avoider and the reacher actors for observations of `layout`.
pub fn two_agent(
    cfg: DecisionConfig,
    layout: &ObservationLayout,
    avoider: Mlp,
    reacher: Mlp,
) -> TwoAgent {
    decision_block(
        cfg,
        layout,
        ActorPolicy::new(avoider),
        ActorPolicy::new(reacher),
    )
}

/// The decision block over any two policies (actors, external processes) for observations of
/// `layout`.
pub fn decision_block<A: Policy, B: Policy>(
    cfg: DecisionConfig,
    layout: &ObservationLayout,
    avoider: A,
    reacher: B,
) -> DecisionBlock<A, B> {
    DecisionBlock::new(cfg, layout.d_obs, avoider, reacher).with_release(Release {
        a: layout.goal.start,
        b: layout.tcp.start,
        len: 3,
    })
}
