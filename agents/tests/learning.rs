//! Learning controls: DDPG + HER must learn a sparse-reward reach task in a small budget, and the
//! same learner without relabelling (k = 0) must do markedly worse.

mod common;

use agents::ddpg::DdpgConfig;
use agents::her::HerConfig;
use agents::noise::NoiseConfig;
use agents::train::{train, TrainConfig};
use common::PointEnv;

fn cfg(k: usize) -> TrainConfig {
    TrainConfig {
        total_steps: 6_000,
        learning_starts: 250,
        batch_size: 128,
        log_every: 1_000,
        eval_every: 0,
        eval_episodes: 100,
        ddpg: DdpgConfig {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            actor_adam: agents::nn::adam::AdamConfig {
                lr: 1e-3,
                ..Default::default()
            },
            critic_adam: agents::nn::adam::AdamConfig {
                lr: 1e-3,
                ..Default::default()
            },
            gamma: 0.95,
            rho: 0.95,
            ..Default::default()
        },
        her: HerConfig {
            buffer_size: 100_000,
            n_sampled_goal: k,
            ..Default::default()
        },
        noise: NoiseConfig::Gaussian { sigma: 0.2 },
        ..Default::default()
    }
}

fn success_rate(k: usize, seed: u64) -> f64 {
    let mut env = PointEnv::new(1);
    let mut eval = PointEnv::new(2);
    let r = train(&mut env, &mut eval, &cfg(k), seed).expect("training runs");
    let e = r.evals.last().expect("final evaluation");
    e.final_distances.iter().filter(|d| **d < 0.05).count() as f64 / e.final_distances.len() as f64
}

#[test]
fn her_learns_sparse_reach_and_k0_does_markedly_worse() {
    let with_her = success_rate(4, 3);
    let without = success_rate(0, 3);
    eprintln!("success: HER k=4 {with_her:.2}, k=0 {without:.2}");
    assert!(with_her >= 0.9, "HER reached only {with_her}");
    assert!(
        without <= with_her - 0.3,
        "k = 0 reached {without}, HER {with_her}"
    );
}
