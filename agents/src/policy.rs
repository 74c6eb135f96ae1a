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

/// An ensemble whose critics vote: every member's actor proposes an action, the mean of the
/// proposals is a candidate too, and the candidate the members' critics value most is taken.
/// A candidate's value is the mean over the critics of Q(s, a) (DDPG's critic: the return
/// expected from taking a in s, then acting as trained), or with `pessimistic` the smallest:
/// a proposal one critic expects to end badly loses even where the others like it. The last
/// step's winner (the mean at an episode's start) stays unless another proposal's value
/// exceeds its own by more than `margin`, so that a near-tie does not switch plans each step.
pub struct CriticVotePolicy {
    actors: Vec<ActorPolicy>,
    critics: Vec<Mlp>,
    pessimistic: bool,
    margin: f32,
    last: Option<usize>,
    tape: Tape,
    proposals: Vec<f32>,
    x: Vec<f32>,
    scores: Vec<f32>,
}

impl CriticVotePolicy {
    /// The ensemble of `members` (actor, critic); an error naming the member whose critic does
    /// not take its actor's input and action, or whose sizes differ from the first member's.
    pub fn new(members: Vec<(Mlp, Mlp)>, pessimistic: bool, margin: f32) -> Result<Self, String> {
        let Some((first, _)) = members.first() else {
            return Err("a critic vote needs at least one member".into());
        };
        let (od, ad) = (first.input_dim(), first.output_dim());
        for (k, (a, c)) in members.iter().enumerate() {
            if a.input_dim() != od || a.output_dim() != ad {
                return Err(format!(
                    "member {k}: its actor maps {} inputs to {} actions, the first member's {od} to {ad}",
                    a.input_dim(),
                    a.output_dim()
                ));
            }
            if c.input_dim() != od + ad || c.output_dim() != 1 {
                return Err(format!(
                    "member {k}: its critic takes {} inputs to {} outputs, not the {od} observation values and {ad} actions to one value",
                    c.input_dim(),
                    c.output_dim()
                ));
            }
        }
        let (actors, critics) = members
            .into_iter()
            .map(|(a, c)| (ActorPolicy::new(a), c))
            .unzip();
        Ok(Self {
            actors,
            critics,
            pessimistic,
            margin,
            last: None,
            tape: Tape::default(),
            proposals: Vec::new(),
            x: Vec::new(),
            scores: Vec::new(),
        })
    }
}

impl Policy for CriticVotePolicy {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        let (k, ad) = (self.actors.len(), out.len());
        // Rows 0..k: each actor's proposal; row k: their mean.
        self.proposals.clear();
        self.proposals.resize((k + 1) * ad, 0.0);
        for (i, a) in self.actors.iter_mut().enumerate() {
            a.act(obs, &mut self.proposals[i * ad..(i + 1) * ad]);
        }
        for j in 0..ad {
            let sum: f32 = (0..k).map(|i| self.proposals[i * ad + j]).sum();
            self.proposals[k * ad + j] = sum / k as f32;
        }
        self.x.clear();
        for row in self.proposals.chunks(ad) {
            self.x.extend_from_slice(obs);
            self.x.extend_from_slice(row);
        }
        let init = if self.pessimistic { f32::INFINITY } else { 0.0 };
        self.scores.clear();
        self.scores.resize(k + 1, init);
        for c in &self.critics {
            c.forward(&self.x, k + 1, &mut self.tape);
            for (s, q) in self.scores.iter_mut().zip(self.tape.output()) {
                *s = if self.pessimistic { s.min(*q) } else { *s + q };
            }
        }
        if !self.pessimistic {
            let n = self.critics.len() as f32;
            self.scores.iter_mut().for_each(|s| *s /= n);
        }
        // The first best in row order: ties go to the earlier member.
        let mut best = (0..=k).fold(0, |b, i| {
            if self.scores[i] > self.scores[b] {
                i
            } else {
                b
            }
        });
        let kept = self.last.unwrap_or(k);
        if self.scores[best] - self.scores[kept] <= self.margin {
            best = kept;
        }
        self.last = Some(best);
        out.copy_from_slice(&self.proposals[best * ad..(best + 1) * ad]);
    }

    fn reset(&mut self) {
        self.last = None;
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

    /// A one-layer network: `weights` (in × out, one output) and a bias.
    fn linear(weights: &[f32], bias: f32) -> Mlp {
        let spec = crate::nn::MlpSpec {
            sizes: vec![weights.len(), 1],
            hidden: crate::nn::Activation::Identity,
            output: crate::nn::Activation::Identity,
        };
        Mlp::from_params(spec, [weights, &[bias]].concat()).expect("sizes match")
    }

    /// Member A proposes +1 and its critic says Q = a; member B proposes −1 and its critic
    /// says Q = −3a. Mean of the critics: −a (B's −1 wins); smallest: 0 for the mean's 0,
    /// −1 for B's, −3 for A's (the mean wins).
    fn two_members() -> Vec<(Mlp, Mlp)> {
        vec![
            (linear(&[0.0, 0.0], 1.0), linear(&[0.0, 0.0, 1.0], 0.0)),
            (linear(&[0.0, 0.0], -1.0), linear(&[0.0, 0.0, -3.0], 0.0)),
        ]
    }

    #[test]
    fn a_critic_vote_takes_the_proposal_its_critics_value_most_on_average_or_at_worst() {
        let mut out = [9.0f32];
        let mut by_mean = CriticVotePolicy::new(two_members(), false, 0.0).expect("fits");
        by_mean.act(&[0.5, -0.5], &mut out);
        assert_eq!(out, [-1.0]);
        let mut by_min = CriticVotePolicy::new(two_members(), true, 0.0).expect("fits");
        by_min.act(&[0.5, -0.5], &mut out);
        assert_eq!(out, [0.0]);
    }

    #[test]
    fn a_critic_vote_keeps_the_last_winner_within_its_margin_until_the_episode_ends() {
        // By the mean of the critics B's −1 scores 1, the mean action 0, A's +1 −1: B leads
        // the mean by 1. With a margin of 1.5 the mean, where an episode starts, stays...
        let mut out = [9.0f32];
        let mut v = CriticVotePolicy::new(two_members(), false, 1.5).expect("fits");
        v.act(&[0.0, 0.0], &mut out);
        assert_eq!(out, [0.0]);
        // ...and at a margin of 0.5 it does, and stays, until reset brings back the mean.
        let mut v = CriticVotePolicy::new(two_members(), false, 0.5).expect("fits");
        v.act(&[0.0, 0.0], &mut out);
        assert_eq!(out, [-1.0]);
        assert_eq!(v.last, Some(1));
        v.reset();
        assert_eq!(v.last, None);
    }

    #[test]
    fn a_critic_vote_refuses_a_critic_that_does_not_take_its_actors_input_and_action() {
        let bad = vec![(linear(&[0.0, 0.0], 1.0), linear(&[0.0, 0.0], 0.0))];
        let e = CriticVotePolicy::new(bad, false, 0.0)
            .err()
            .expect("refused");
        assert!(
            e.contains("member 0") && e.contains("critic takes 2 inputs"),
            "{e}"
        );
        assert!(CriticVotePolicy::new(vec![], true, 0.0).is_err());
    }
}
