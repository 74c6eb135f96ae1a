//! Learned controllers: one agent's actor (`agent:<name>`) and the paper's two-agent system
//! (`two_agent:<avoider>,<reacher>`, §2.3.2), whose decision block reads `d_obs` and the
//! distance to the goal from the observation layout.

use agents::decision::{ActorPolicy, DecisionBlock, DecisionConfig, Release};
use agents::nn::Mlp;
use agents::policy::Policy;

use crate::config::ObservationLayout;

/// The paper's two-agent system: Agent#1 (avoider) below the decision threshold on `d_obs`,
/// Agent#2 otherwise, and Agent#2 whenever the goal is nearer than `release_below` (or, with
/// `stall_steps`, for the rest of an episode in which Agent#1 stopped making progress, with
/// `stall_within` only near the goal).
pub type TwoAgent = DecisionBlock<ActorPolicy, ActorPolicy>;

/// A policy that reads the observation without the entries `skip` (e.g. an agent trained
/// before `observation.obstacle_extent` existed, evaluated beside one that reads it).
pub struct Without<P> {
    inner: P,
    skip: std::ops::Range<usize>,
    buf: Vec<f32>,
}

impl<P: Policy> Without<P> {
    /// `inner` fed observations without the entries `skip`.
    pub fn new(inner: P, skip: std::ops::Range<usize>) -> Self {
        Self {
            inner,
            skip,
            buf: Vec::new(),
        }
    }
}

impl<P: Policy> Policy for Without<P> {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        self.buf.clear();
        self.buf.extend(
            obs.iter()
                .enumerate()
                .filter(|(i, _)| !self.skip.contains(i))
                .map(|(_, v)| *v),
        );
        self.inner.act(&self.buf, out);
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    fn acting(&self) -> Option<u8> {
        self.inner.acting()
    }

    fn fault(&self) -> Option<String> {
        self.inner.fault()
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// Acts with the sum of what it was given, and remembers it.
    struct Echo(Vec<f32>);

    impl Policy for Echo {
        fn act(&mut self, obs: &[f32], out: &mut [f32]) {
            self.0 = obs.to_vec();
            out.fill(obs.iter().sum());
        }
    }

    #[test]
    fn a_policy_without_some_entries_reads_the_observation_around_them() {
        let mut p = Without::new(Echo(Vec::new()), 2..4);
        let mut out = [0.0; 3];
        p.act(&[1.0, 2.0, 30.0, 40.0, 5.0], &mut out);
        assert_eq!(p.inner.0, vec![1.0, 2.0, 5.0]);
        assert_eq!(out, [8.0; 3]);
        // Control: with nothing skipped the inner policy sees everything.
        let mut all = Without::new(Echo(Vec::new()), 0..0);
        all.act(&[1.0, 2.0, 30.0, 40.0, 5.0], &mut out);
        assert_eq!(out, [78.0; 3]);
    }
}
