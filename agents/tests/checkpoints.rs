//! Checkpoints: bitwise round trip, PyTorch layout, clear errors, and determinism of training.

mod common;

use agents::checkpoint::{self, Manifest, FORMAT_VERSION};
use agents::ddpg::{Ddpg, DdpgConfig};
use agents::train::{train, TrainConfig};
use common::PointEnv;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn manifest(d: &Ddpg) -> Manifest {
    Manifest {
        format_version: FORMAT_VERSION,
        networks: vec![
            ("actor".into(), d.actor.spec().clone()),
            ("critic".into(), d.critic.spec().clone()),
        ],
        config: serde_json::json!({"scenario": "test"}),
        seed: 7,
        steps: 123,
        metrics: serde_json::json!({"final_distance": 0.01}),
    }
}

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("agents-ckpt-{}-{name}", std::process::id()))
}

#[test]
fn checkpoint_round_trip_is_bitwise_and_the_policy_acts_identically() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut d = Ddpg::new(DdpgConfig::default(), 11, 3, &mut rng);
    let path = tmp("rt.safetensors");
    checkpoint::save(
        &path,
        &[("actor", &d.actor), ("critic", &d.critic)],
        &manifest(&d),
    )
    .unwrap();
    assert!(
        !path.with_extension("safetensors.tmp").exists(),
        "temp file left behind"
    );
    let (m, nets) = checkpoint::load(&path).unwrap();
    assert_eq!(m, manifest(&d));
    assert_eq!(nets[0].1, d.actor);
    assert_eq!(nets[1].1, d.critic);
    let mut loaded =
        Ddpg::from_networks(DdpgConfig::default(), nets[0].1.clone(), nets[1].1.clone());
    for _ in 0..100 {
        let obs: Vec<f32> = (0..11).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
        d.act(&obs, &mut a);
        loaded.act(&obs, &mut b);
        assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
    }
    std::fs::remove_file(&path).ok();
}

#[test]
fn weights_are_stored_in_pytorch_linear_layout() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let d = Ddpg::new(DdpgConfig::default(), 11, 3, &mut rng);
    let bytes = checkpoint::to_bytes(&[("actor", &d.actor)], &manifest(&d)).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let w = st.tensor("actor.0.weight").unwrap();
    assert_eq!(w.shape(), &[256, 11], "[out, in] like nn.Linear");
    assert_eq!(st.tensor("actor.3.bias").unwrap().shape(), &[3]);
    // Element (out = 5, in = 2) equals our W[in = 2, out = 5].
    let v = f32::from_le_bytes(
        w.data()[(5 * 11 + 2) * 4..(5 * 11 + 3) * 4]
            .try_into()
            .unwrap(),
    );
    assert_eq!(v, d.actor.layer(0).0[2 * 256 + 5]);
}

#[test]
fn corrupt_truncated_or_mismatched_files_give_clear_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let d = Ddpg::new(DdpgConfig::default(), 11, 3, &mut rng);
    let good =
        checkpoint::to_bytes(&[("actor", &d.actor), ("critic", &d.critic)], &manifest(&d)).unwrap();
    let e = checkpoint::from_bytes(&good[..good.len() / 2]).unwrap_err();
    assert!(e.contains("safetensors") || e.contains("tensors"), "{e}");
    assert!(checkpoint::from_bytes(b"garbage")
        .unwrap_err()
        .contains("not a safetensors file"));
    // A manifest claiming other shapes than the tensors hold.
    let mut m = manifest(&d);
    m.networks[0].1.sizes[1] = 128;
    let bad = checkpoint::to_bytes(&[("actor", &d.actor), ("critic", &d.critic)], &m).unwrap();
    let e = checkpoint::from_bytes(&bad).unwrap_err();
    assert!(
        e.contains("actor.0.weight") && e.contains("expected"),
        "{e}"
    );
    let mut m = manifest(&d);
    m.format_version = 99;
    let bad = checkpoint::to_bytes(&[("actor", &d.actor)], &m).unwrap();
    assert!(checkpoint::from_bytes(&bad)
        .unwrap_err()
        .contains("format_version"));
    let e = checkpoint::load(std::path::Path::new("/nonexistent/x.safetensors")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/x.safetensors"));
}

fn small() -> TrainConfig {
    let mut c = TrainConfig {
        total_steps: 600,
        learning_starts: 100,
        batch_size: 32,
        eval_every: 300,
        eval_episodes: 3,
        log_every: 200,
        ..Default::default()
    };
    c.ddpg.actor_hidden = vec![32, 32];
    c.ddpg.critic_hidden = vec![32, 32];
    c
}

#[test]
fn training_with_one_seed_gives_the_same_bits_and_another_seed_differs() {
    let run = |seed: u64| {
        let r = train(&mut PointEnv::new(1), &mut PointEnv::new(2), &small(), seed).unwrap();
        (
            r.ddpg
                .actor
                .params
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>(),
            r.intervals,
            r.evals,
        )
    };
    let a = run(11);
    let b = run(11);
    assert_eq!(a.0, b.0, "weights differ");
    assert_eq!(format!("{:?}", a.1), format!("{:?}", b.1), "metrics differ");
    assert_eq!(a.2, b.2);
    assert_ne!(a.0, run(12).0);
    assert_eq!(a.1.len(), 3, "one record per 200 steps");
    assert_eq!(a.2.len(), 2, "evaluation at 300 and at the end");
}

#[test]
fn an_observer_that_stops_at_an_evaluation_ends_the_run_there_with_the_same_bits_so_far() {
    use agents::train::{train_observed, Flow};
    let cfg = small();
    let mut heard = Vec::new();
    let stopped = train_observed(
        &mut PointEnv::new(1),
        &mut PointEnv::new(2),
        &cfg,
        11,
        &mut |p| {
            if let Some(e) = p.eval {
                heard.push(e.step);
                return Flow::Stop;
            }
            Flow::Continue
        },
    )
    .unwrap();
    assert_eq!(
        heard,
        [300],
        "the observer hears the evaluation of its step"
    );
    assert!(stopped.stopped);
    assert_eq!(stopped.steps, 300);
    assert_eq!(stopped.evals.len(), 1, "no final evaluation after a stop");
    assert_eq!(stopped.intervals.last().map(|i| i.step), Some(200));
    // Up to the stop, the run is the one an unobserved run makes.
    let full = train(&mut PointEnv::new(1), &mut PointEnv::new(2), &cfg, 11).unwrap();
    assert!(!full.stopped);
    assert_eq!(full.steps, 600);
    assert_eq!(stopped.evals[0], full.evals[0]);
    // The control: an observer that never stops changes nothing.
    let observed = train_observed(
        &mut PointEnv::new(1),
        &mut PointEnv::new(2),
        &cfg,
        11,
        &mut |_| Flow::Continue,
    )
    .unwrap();
    assert_eq!(observed.evals, full.evals);
    assert_eq!(observed.steps, 600);
}

#[test]
fn a_warm_start_begins_from_the_given_networks_and_refuses_other_widths() {
    use agents::train::{train_from, Flow, WarmStart};
    let cfg = small();
    let trained = train(&mut PointEnv::new(1), &mut PointEnv::new(2), &cfg, 11).unwrap();
    let warm = WarmStart {
        actor: trained.ddpg.actor.clone(),
        critic: trained.ddpg.critic.clone(),
    };
    // Without updates (every step before learning starts) a run ends with its initial networks.
    let mut idle = cfg.clone();
    idle.total_steps = idle.learning_starts;
    idle.eval_every = 0;
    let run = |warm: Option<WarmStart>| {
        let mut envs = (PointEnv::new(3), PointEnv::new(4));
        train_from(&mut envs.0, &mut envs.1, &idle, 5, warm, &mut |_| {
            Flow::Continue
        })
    };
    let from_warm = run(Some(warm.clone())).unwrap();
    assert_eq!(from_warm.ddpg.actor, trained.ddpg.actor);
    assert_eq!(from_warm.ddpg.critic, trained.ddpg.critic);
    assert_eq!(from_warm.ddpg.critic_target, trained.ddpg.critic);
    // The control: the same run without a warm start begins from fresh networks.
    assert_ne!(run(None).unwrap().ddpg.actor, trained.ddpg.actor);

    let mut wide = cfg.clone();
    wide.ddpg.actor_hidden = vec![64, 64];
    let err = train_from(
        &mut PointEnv::new(3),
        &mut PointEnv::new(4),
        &wide,
        5,
        Some(warm),
        &mut |_| Flow::Continue,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("train.warm_start") && err.contains("actor [6, 64, 64, 3]"),
        "{err}"
    );
}

#[test]
fn learning_rates_decayed_to_nothing_move_the_last_steps_networks_less_and_a_share_outside_0_1_is_refused(
) {
    use agents::train::{train_observed, Flow};
    // How far the actor moves over the last 100 steps of a run with `share`.
    let drift = |share: f32| {
        let cfg = TrainConfig {
            lr_final_share: share,
            ..small()
        };
        let mut at_500 = Vec::new();
        let r = train_observed(
            &mut PointEnv::new(1),
            &mut PointEnv::new(2),
            &cfg,
            11,
            &mut |p| {
                if p.step == 500 {
                    at_500 = p.learner.actor.params.clone();
                }
                Flow::Continue
            },
        )
        .unwrap();
        let sq: f32 = at_500
            .iter()
            .zip(&r.ddpg.actor.params)
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        sq.sqrt()
    };
    let (constant, decayed) = (drift(1.0), drift(0.0));
    assert!(constant > 0.0, "the constant rate still learns");
    assert!(
        decayed < 0.3 * constant,
        "rates at 17 % down to 0 over the last 100 steps: {decayed} against {constant}"
    );
    for bad in [-0.1, 1.5, f32::NAN] {
        let cfg = TrainConfig {
            lr_final_share: bad,
            ..small()
        };
        let e = train(&mut PointEnv::new(1), &mut PointEnv::new(2), &cfg, 11).unwrap_err();
        assert!(e.to_string().contains("lr_final_share"), "{e}");
    }
}
