//! The one policy interface: anything that maps an observation to an action. Learned actors,
//! the decision block and (in the harness) scripted controllers and safety filters all
//! implement it, so that any of them can be evaluated, combined or wrapped.

use crate::nn::{Mlp, Tape};

/// Anything that maps an observation to an action.
pub trait Policy {
    /// Writes the action for `obs` into `out`.
    fn act(&mut self, obs: &[f32], out: &mut [f32]);

    /// Called at every episode start: forget state carried between steps.
    fn reset(&mut self) {}

    /// For combinators, which of their policies produced the last action (1-based: 1 = the
    /// first, the paper's Agent#1); `None` for a single policy.
    fn acting(&self) -> Option<u8> {
        None
    }

    /// Why the policy cannot act any more (an external process that exited, timed out or
    /// answered garbage), once it happened; `None` while it works. The action it wrote then is
    /// zero, and whoever runs it must stop rather than go on with made-up actions.
    fn fault(&self) -> Option<String> {
        None
    }
}

impl<P: Policy + ?Sized> Policy for Box<P> {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        (**self).act(obs, out)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn acting(&self) -> Option<u8> {
        (**self).acting()
    }
    fn fault(&self) -> Option<String> {
        (**self).fault()
    }
}

/// A deterministic actor network μ(s) as a policy.
#[derive(Debug, Clone)]
pub struct ActorPolicy {
    actor: Mlp,
    tape: Tape,
}

impl ActorPolicy {
    /// Wraps an actor network.
    pub fn new(actor: Mlp) -> Self {
        Self {
            actor,
            tape: Tape::default(),
        }
    }

    /// Number of observation values the actor takes.
    pub fn input_dim(&self) -> usize {
        self.actor.input_dim()
    }
}

impl Policy for ActorPolicy {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        self.actor.forward(obs, 1, &mut self.tape);
        out.copy_from_slice(self.tape.output());
    }
}

/// The mean of several policies' actions: an ensemble of actors (e.g. one recipe's seeds),
/// whose independent mistakes average out where the members disagree.
pub struct MeanPolicy<P> {
    members: Vec<P>,
    buf: Vec<f32>,
}

impl<P: Policy> MeanPolicy<P> {
    /// The ensemble of `members`; `None` when there are none.
    pub fn new(members: Vec<P>) -> Option<Self> {
        (!members.is_empty()).then(|| Self {
            members,
            buf: Vec::new(),
        })
    }
}

impl<P: Policy> Policy for MeanPolicy<P> {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        out.fill(0.0);
        self.buf.resize(out.len(), 0.0);
        for m in &mut self.members {
            m.act(obs, &mut self.buf);
            out.iter_mut().zip(&self.buf).for_each(|(o, b)| *o += b);
        }
        let n = self.members.len() as f32;
        out.iter_mut().for_each(|o| *o /= n);
    }

    fn reset(&mut self) {
        self.members.iter_mut().for_each(Policy::reset);
    }

    fn fault(&self) -> Option<String> {
        self.members.iter().find_map(Policy::fault)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Acts with a constant, and counts its resets.
    struct Constant(f32, usize);

    impl Policy for Constant {
        fn act(&mut self, _obs: &[f32], out: &mut [f32]) {
            out.fill(self.0);
        }
        fn reset(&mut self) {
            self.1 += 1;
        }
    }

    #[test]
    fn an_ensemble_acts_with_the_mean_of_its_members_actions_and_resets_each() {
        let mut e = MeanPolicy::new(vec![Constant(1.0, 0), Constant(-0.5, 0), Constant(0.1, 0)])
            .expect("three members");
        let mut out = [9.0f32; 3];
        e.act(&[0.0; 4], &mut out);
        for o in out {
            assert!((o - 0.2).abs() < 1e-6, "{o}");
        }
        e.reset();
        assert!(e.members.iter().all(|m| m.1 == 1));
        // Control: one member acts as itself.
        let mut one = MeanPolicy::new(vec![Constant(-0.5, 0)]).expect("one member");
        one.act(&[0.0; 4], &mut out);
        assert_eq!(out, [-0.5; 3]);
        assert!(MeanPolicy::<Constant>::new(vec![]).is_none());
    }
}
