//! The HER replay buffer: episode bookkeeping under wrap-around, goal selection, and reward
//! recomputation.

mod common;

use agents::ddpg::Batch;
use agents::her::{GoalStrategy, HerBuffer, HerConfig, Transition};
use agents::GoalEnv;
use common::PointEnv;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Episode `e`, step `t`: achieved goal encodes (e, t) so that its origin is recognisable.
fn goal(e: usize, t: usize) -> [f32; 3] {
    [e as f32, t as f32, 0.5]
}

fn fill(buf: &mut HerBuffer, episodes: &[usize], first: usize) {
    for (k, &len) in episodes.iter().enumerate() {
        let e = first + k;
        for t in 0..len {
            let input = [0.0, 0.0, 0.0, 9.0, 9.0, 9.0];
            let g = goal(e, t);
            buf.add(Transition {
                input: &input,
                action: &[0.1, 0.2, 0.3],
                reward: -1.0,
                next_input: &input,
                next_achieved: &g,
                info: &[e as f32],
                terminated: false,
            })
            .unwrap();
        }
        buf.end_episode();
    }
}

fn buffer(size: usize, k: usize, strategy: GoalStrategy) -> HerBuffer {
    let env = PointEnv::new(0);
    HerBuffer::new(
        HerConfig {
            buffer_size: size,
            n_sampled_goal: k,
            strategy,
        },
        &env.spec(),
    )
}

#[test]
fn wrap_around_invalidates_exactly_the_overwritten_episode() {
    let mut b = buffer(20, 4, GoalStrategy::Future);
    fill(&mut b, &[6, 6, 6], 0); // episodes 0..2 in slots 0..18
    assert_eq!(b.sampleable(), 18);
    fill(&mut b, &[4], 3); // episode 3: slots 18, 19, 0, 1 → overwrites the start of episode 0
                           // Episode 0 (slots 0..6) is gone entirely; episodes 1, 2 and 3 remain.
    for s in 0..20 {
        let (start, len) = b.episode_of(s);
        match s {
            2..=5 => assert_eq!(
                len, 0,
                "slot {s} of the overwritten episode still sampleable"
            ),
            6..=11 => assert_eq!((start, len), (6, 6)),
            12..=17 => assert_eq!((start, len), (12, 6)),
            18 | 19 | 0 | 1 => assert_eq!((start, len), (18, 4)),
            _ => unreachable!(),
        }
    }
    assert_eq!(b.sampleable(), 16);
}

#[test]
fn the_running_episode_is_not_sampleable_until_it_ends() {
    let mut b = buffer(50, 4, GoalStrategy::Future);
    let env = PointEnv::new(0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut out = Batch::default();
    let input = [0.0; 6];
    b.add(Transition {
        input: &input,
        action: &[0.0; 3],
        reward: -1.0,
        next_input: &input,
        next_achieved: &[0.0; 3],
        info: &[0.0],
        terminated: false,
    })
    .unwrap();
    assert!(
        b.sample(8, &env, &mut rng, &mut out).is_err(),
        "sampled an unfinished episode"
    );
    b.end_episode();
    b.sample(8, &env, &mut rng, &mut out).unwrap();
}

#[test]
fn future_goals_come_from_the_same_episode_and_never_before_the_transition() {
    let mut b = buffer(1000, 4, GoalStrategy::Future);
    fill(&mut b, &[10, 7, 13, 9], 0);
    let env = PointEnv::new(0);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut out = Batch::default();
    let mut own_goal_seen = false;
    for _ in 0..50 {
        b.sample(64, &env, &mut rng, &mut out).unwrap();
        let n_her = 51; // round(64 · 4/5)
        for row in 0..64 {
            let g = &out.obs[row * 6 + 3..row * 6 + 6];
            if row < n_her {
                assert_ne!(g, [9.0, 9.0, 9.0], "row {row} should be relabelled");
                assert_eq!(
                    &out.next_obs[row * 6 + 3..row * 6 + 6],
                    g,
                    "obs and next_obs share the goal"
                );
            } else {
                assert_eq!(g, [9.0, 9.0, 9.0], "row {row} should keep its goal");
            }
        }
        // Check origins through the reward: reward 0 iff the goal is the transition's own
        // next achieved goal (all other goals differ by ≥ 1 m in x or y).
        own_goal_seen |= out.rewards.iter().take(n_her).any(|r| *r == 0.0);
    }
    assert!(
        own_goal_seen,
        "future includes the transition's own next achieved goal"
    );
    // Same episode, not before: check with a buffer whose info column names the episode.
    let v = origins(GoalStrategy::Future);
    for (e_own, t_own, e_goal, t_goal) in v {
        assert_eq!(e_own, e_goal, "goal from another episode");
        assert!(t_goal >= t_own, "goal from before the transition");
    }
}

/// (episode, step) of each relabelled transition and of its goal, recovered by sampling with a
/// buffer whose stored input encodes the transition's own (episode, step).
fn origins(strategy: GoalStrategy) -> Vec<(usize, usize, usize, usize)> {
    let env = PointEnv::new(0);
    let mut b = HerBuffer::new(
        HerConfig {
            buffer_size: 1000,
            n_sampled_goal: 8,
            strategy,
        },
        &env.spec(),
    );
    for (e, len) in [10usize, 7, 13, 9].into_iter().enumerate() {
        for t in 0..len {
            let input = [e as f32, t as f32, 0.0, 9.0, 9.0, 9.0];
            b.add(Transition {
                input: &input,
                action: &[0.0; 3],
                reward: -1.0,
                next_input: &input,
                next_achieved: &goal(e, t),
                info: &[0.0],
                terminated: false,
            })
            .unwrap();
        }
        b.end_episode();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut out = Batch::default();
    let mut v = Vec::new();
    for _ in 0..40 {
        b.sample(90, &env, &mut rng, &mut out).unwrap();
        for row in 0..80 {
            let o = &out.obs[row * 6..row * 6 + 6];
            v.push((o[0] as usize, o[1] as usize, o[3] as usize, o[4] as usize));
        }
    }
    v
}

#[test]
fn final_and_episode_strategies_pick_the_last_or_any_step_of_the_same_episode() {
    let lens = [10usize, 7, 13, 9];
    for (e_own, _, e_goal, t_goal) in origins(GoalStrategy::Final) {
        assert_eq!(e_own, e_goal);
        assert_eq!(t_goal, lens[e_own] - 1);
    }
    let v = origins(GoalStrategy::Episode);
    assert!(v.iter().all(|(e, _, eg, _)| e == eg));
    assert!(
        v.iter().any(|(_, t, _, tg)| tg < t),
        "episode strategy also draws earlier steps"
    );
}

#[test]
fn relabelled_rewards_equal_compute_reward_on_the_relabelled_goal() {
    let mut env = PointEnv::new(4);
    let mut b = HerBuffer::new(
        HerConfig {
            buffer_size: 5000,
            n_sampled_goal: 8,
            strategy: GoalStrategy::Future,
        },
        &env.spec(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for ep in 0..20 {
        let mut obs = env.reset(Some(ep)).unwrap();
        loop {
            let a = [0.7, -0.3, 0.2];
            let s = env.step(&a).unwrap();
            b.add(Transition {
                input: &obs.observation,
                action: &a,
                reward: s.reward,
                next_input: &s.obs.observation,
                next_achieved: &s.obs.achieved_goal,
                info: &s.info,
                terminated: s.terminated,
            })
            .unwrap();
            obs = s.obs;
            if s.truncated {
                b.end_episode();
                break;
            }
        }
    }
    let mut out = Batch::default();
    b.sample(256, &env, &mut rng, &mut out).unwrap();
    let mut successes = 0;
    for row in 0..256 {
        // achieved = position in next_obs, desired = goal in obs.
        let achieved = &out.next_obs[row * 6..row * 6 + 3];
        let desired = &out.obs[row * 6 + 3..row * 6 + 6];
        let mut r = [0.0];
        env.compute_reward(achieved, desired, &[0.0], &mut r)
            .unwrap();
        assert_eq!(out.rewards[row].to_bits(), r[0].to_bits(), "row {row}");
        successes += usize::from(r[0] == 0.0);
        assert_eq!(out.terminated[row], 0.0);
    }
    assert!(successes > 0, "relabelling produced no success at all");
}

#[test]
fn k_zero_relabels_nothing() {
    let mut b = buffer(100, 0, GoalStrategy::Future);
    fill(&mut b, &[10], 0);
    let env = PointEnv::new(0);
    let mut out = Batch::default();
    b.sample(32, &env, &mut ChaCha8Rng::seed_from_u64(6), &mut out)
        .unwrap();
    assert!(out.obs.chunks(6).all(|o| o[3..] == [9.0, 9.0, 9.0]));
}

#[test]
fn an_episode_longer_than_the_buffer_is_an_error_not_a_corruption() {
    let mut b = buffer(5, 4, GoalStrategy::Future);
    let input = [0.0; 6];
    let mut err = None;
    for _ in 0..6 {
        if let Err(e) = b.add(Transition {
            input: &input,
            action: &[0.0; 3],
            reward: -1.0,
            next_input: &input,
            next_achieved: &[0.0; 3],
            info: &[0.0],
            terminated: false,
        }) {
            err = Some(e);
            break;
        }
    }
    assert!(err.is_some());
}
