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
