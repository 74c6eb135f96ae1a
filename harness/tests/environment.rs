//! The reach-avoid environment: control steps, measurements, rewards, Algorithm 1 statistics,
//! determinism and input validation.

use agents::{EnvError, GoalEnv};
use harness::config::{EnvConfig, GptpReading, RewardConfig, RewardKind, SimMode};
use harness::env::reward::{self, INFO_DIM};
use harness::env::{EpisodeSpec, ReachAvoidEnv};
use harness::sim::obstacle::{ObstacleSpec, Scene, ShapeSpec};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn env(mode: SimMode) -> ReachAvoidEnv {
    let mut cfg = EnvConfig::paper();
    cfg.control.mode = mode;
    ReachAvoidEnv::new(cfg, 42).expect("paper env builds")
}

fn cuboid_at(p: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec {
        shape: ShapeSpec::paper_cuboid(),
        position_m: p,
        yaw_rad: 0.0,
        appear_step: 0,
        velocity_mps: [0.0; 3],
        move_steps: None,
        appear_after: None,
    }
}

fn free_episode() -> EpisodeSpec {
    EpisodeSpec {
        start_m: [0.85, -0.2, 0.75],
        goal_m: [0.9, 0.3, 0.7],
        obstacles: vec![],
    }
}

#[test]
fn one_control_step_in_free_space_moves_the_tcp_by_the_commanded_displacement() {
    for mode in [SimMode::Kinematic, SimMode::Physics] {
        let mut e = env(mode);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..40 {
            e.reset_to(free_episode()).unwrap();
            let p0 = e.record().tcp_m;
            let a: [f32; 3] = [0, 1, 2].map(|_| rng.random_range(-1.0..1.0));
            e.step(&a).unwrap();
            let p1 = e.record().tcp_m;
            for i in 0..3 {
                let want = f64::from(a[i]) * 0.05;
                assert!(
                    ((p1[i] - p0[i]) - want).abs() < 1e-3,
                    "{mode:?} axis {i}: moved {} want {want}",
                    p1[i] - p0[i]
                );
            }
        }
    }
}

#[test]
fn targets_are_clipped_to_the_workspace_box() {
    let mut e = env(SimMode::Kinematic);
    e.reset_to(EpisodeSpec {
        start_m: [1.04, 0.44, 0.89],
        goal_m: [0.9, 0.0, 0.7],
        obstacles: vec![],
    })
    .unwrap();
    for _ in 0..5 {
        e.step(&[1.0, 1.0, 1.0]).unwrap();
    }
    let p = e.record().tcp_m;
    assert!(
        (p[0] - 1.05).abs() < 1e-6 && (p[1] - 0.45).abs() < 1e-6 && (p[2] - 0.9).abs() < 1e-6,
        "{p:?}"
    );
}

#[test]
fn actions_outside_minus_one_one_are_clipped() {
    let mut e = env(SimMode::Kinematic);
    e.reset_to(free_episode()).unwrap();
    let p0 = e.record().tcp_m;
    e.step(&[5.0, 0.0, -7.0]).unwrap();
    let p1 = e.record().tcp_m;
    assert!((p1[0] - p0[0] - 0.05).abs() < 1e-6 && (p1[2] - p0[2] + 0.05).abs() < 1e-6);
}

#[test]
fn joint_speed_limits_are_respected_every_step() {
    let mut cfg = EnvConfig::paper();
    cfg.robot.speed_scale = 0.05;
    let mut e = ReachAvoidEnv::new(cfg, 1).unwrap();
    let model = e.arm().model().clone();
    e.reset_to(free_episode()).unwrap();
    let mut limited = 0;
    for _ in 0..20 {
        let q0 = e.arm().q().to_vec();
        e.step(&[1.0, 1.0, -1.0]).unwrap();
        let q1 = e.arm().q();
        for ((a, b), j) in q0.iter().zip(q1).zip(&model.joints) {
            assert!(
                (b - a).abs() <= j.max_velocity * 0.05 / 15.0 + 1e-12,
                "joint {} too fast",
                j.name
            );
        }
        limited += usize::from(e.record().speed_limited);
    }
    assert!(limited > 0, "the slow arm was never speed limited");
}

#[test]
fn physics_mode_tracks_within_0_1_mm_at_step_end_and_rapier_agrees_with_our_fk() {
    let mut e = env(SimMode::Physics);
    e.reset_to(free_episode()).unwrap();
    let model = e.arm().model().clone();
    for a in [[1.0, 0.3, -0.5], [-0.4, 1.0, 0.2], [0.0, -1.0, 1.0]] {
        e.step(&a).unwrap();
        let commanded = model.fk(e.arm().q_cmd()).translation.vector;
        let err = (commanded - e.arm().tcp().translation.vector).norm();
        assert!(err < 1e-4, "end-of-step tracking error {err} m");
    }
    // rapier's pose of the last link equals our FK of the joints read back from rapier.
    let phys = e.arm().physics().expect("physics mode");
    let mut frames = Vec::new();
    model.frames(e.arm().q(), &mut frames);
    let rp = phys.link_pose(5).unwrap();
    let theirs = Vector3::new(
        rp.translation.x as f64,
        rp.translation.y as f64,
        rp.translation.z as f64,
    );
    assert!(
        (frames[6].translation.vector - theirs).norm() < 1e-4,
        "rapier {theirs} vs FK {}",
        frames[6].translation.vector
    );
}

/// Regression: rapier put the resting arm to sleep, after which motor targets were ignored and
/// the physics-mode sweep ended episodes hundreds of millimetres from the goal.
#[test]
fn physics_arm_still_follows_commands_after_resting_for_seconds() {
    let mut e = env(SimMode::Physics);
    e.reset_to(free_episode()).unwrap();
    for _ in 0..45 {
        e.step(&[0.0, 0.0, 0.0]).unwrap(); // 3 s at rest
    }
    let p0 = e.record().tcp_m;
    e.step(&[0.0, 0.0, 0.0]).unwrap();
    e.reset_to(free_episode()).unwrap();
    let p1 = e.record().tcp_m;
    e.step(&[1.0, 0.0, 0.0]).unwrap();
    let p2 = e.record().tcp_m;
    assert!(
        (p2[0] - p1[0] - 0.05).abs() < 1e-3,
        "moved {} after resting (was at {p0:?})",
        p2[0] - p1[0]
    );
}

#[test]
fn physics_mode_holding_a_target_settles_below_0_1_mm() {
    let mut cfg = EnvConfig::paper();
    cfg.control.mode = SimMode::Physics;
    let model = std::sync::Arc::new(harness::config::load_robot(&cfg.robot).unwrap());
    let mut arm = harness::sim::Arm::new(
        model.clone(),
        SimMode::Physics,
        &cfg.control.physics,
        cfg.control.control_dt_s,
    )
    .unwrap();
    let home: Vec<f64> = cfg.robot.home_deg.iter().map(|d| d.to_radians()).collect();
    arm.reset(&home);
    let target: Vec<f64> = home
        .iter()
        .enumerate()
        .map(|(i, h)| h + 0.05 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -1.0 })
        .collect();
    arm.drive(&target, cfg.control.control_dt_s);
    arm.hold(60);
    let err = (model.fk(&target).translation.vector - arm.tcp().translation.vector).norm();
    assert!(err < 1e-4, "settled tracking error {err} m");
}

#[test]
fn d_obs_matches_analytic_point_box_and_point_cylinder_distances() {
    let boxs = Scene::new(vec![cuboid_at([0.9, 0.0, 0.6])]);
    // Half extents 0.035, 0.05, 0.6.
    let cases = [
        ([0.9, 0.2, 0.7], 0.15),                                        // face +y
        ([1.0, 0.0, 0.7], 0.065),                                       // face +x
        ([1.0, 0.1, 0.7], (0.065f64.powi(2) + 0.05f64.powi(2)).sqrt()), // edge
        (
            [1.0, 0.1, 1.3],
            (0.065f64.powi(2) + 0.05f64.powi(2) + 0.1f64.powi(2)).sqrt(),
        ), // corner
        ([0.9, 0.0, 0.7], 0.0),                                         // inside
    ];
    for (p, want) in cases {
        let d = boxs.distance_to_point(&Vector3::from(p)).unwrap();
        assert!((d - want).abs() < 1e-6, "box {p:?}: {d} vs {want}");
    }
    let cyl = Scene::new(vec![ObstacleSpec {
        shape: ShapeSpec::Cylinder {
            radius_m: 0.05,
            height_m: 1.0,
        },
        ..cuboid_at([0.9, 0.1, 0.5])
    }]);
    let cases = [
        ([0.9, 0.3, 0.5], 0.15),                                      // side
        ([1.0, 0.2, 0.5], 2f64.sqrt() * 0.1 - 0.05),                  // side, diagonal
        ([0.9, 0.1, 1.2], 0.2),                                       // above the top disc
        ([0.9, 0.25, 1.1], (0.1f64.powi(2) + 0.1f64.powi(2)).sqrt()), // beyond the rim
    ];
    for (p, want) in cases {
        let d = cyl.distance_to_point(&Vector3::from(p)).unwrap();
        assert!((d - want).abs() < 1e-6, "cylinder {p:?}: {d} vs {want}");
    }
}

#[test]
fn obstacles_appear_at_their_step_and_move_with_their_velocity() {
    let mut s = Scene::new(vec![ObstacleSpec {
        appear_step: 3,
        velocity_mps: [0.0, 1.5, 0.0],
        move_steps: None,
        appear_after: None,
        ..cuboid_at([0.9, -1.0, 0.6])
    }]);
    assert!(!s.any_present());
    assert!(s.distance_to_point(&Vector3::new(0.9, 0.0, 0.7)).is_none());
    s.update(3, 0.1);
    assert!(s.any_present());
    // Centre now at y = −1.0 + 1.5 · 0.3 = −0.55; face at −0.5.
    let d = s.distance_to_point(&Vector3::new(0.9, 0.0, 0.7)).unwrap();
    assert!((d - 0.5).abs() < 1e-6, "{d}");
}

#[test]
fn the_presence_mask_names_which_obstacle_stands_not_only_how_many() {
    use harness::backend::Backend;
    let mut e = env(SimMode::Kinematic);
    // Obstacle 0 appears at step 4, obstacle 1 from the start: a count of one cannot say which.
    let ep = EpisodeSpec {
        obstacles: vec![
            ObstacleSpec {
                appear_step: 4,
                ..cuboid_at([0.4, -0.9, 0.6])
            },
            cuboid_at([0.4, 0.9, 0.6]),
        ],
        ..free_episode()
    };
    e.reset_to(ep).unwrap();
    let mut masks = Vec::new();
    for _ in 0..6 {
        e.step(&[0.0, 0.0, 0.0]).unwrap();
        masks.push(e.backend().present_mask());
    }
    assert_eq!(
        masks,
        [2, 2, 2, 3, 3, 3].map(Some),
        "bit 1 from the start, bit 0 from step 4"
    );
}

#[test]
fn human_and_set_obstacles_have_the_expected_extent() {
    let h = Scene::new(vec![ObstacleSpec {
        shape: ShapeSpec::Human { height_m: 1.7 },
        ..cuboid_at([0.0, 0.0, 0.0])
    }]);
    let top = h.distance_to_point(&Vector3::new(0.0, 0.0, 2.0)).unwrap();
    assert!((top - 0.3).abs() < 1e-5, "head top at 1.7 m: {top}");
    assert_eq!(
        h.distance_to_point(&Vector3::new(0.0, 0.0, 1.1)).unwrap(),
        0.0,
        "torso solid"
    );
    let set = Scene::new(vec![ObstacleSpec {
        shape: ShapeSpec::Set {
            parts: vec![
                harness::sim::obstacle::PartSpec {
                    offset_m: [0.0, -0.2, 0.0],
                    shape: ShapeSpec::paper_cuboid(),
                },
                harness::sim::obstacle::PartSpec {
                    offset_m: [0.0, 0.2, 0.0],
                    shape: ShapeSpec::Cylinder {
                        radius_m: 0.05,
                        height_m: 1.2,
                    },
                },
            ],
        },
        ..cuboid_at([0.9, 0.0, 0.6])
    }]);
    let d = set.distance_to_point(&Vector3::new(0.9, 0.0, 0.6)).unwrap();
    assert!((d - 0.15).abs() < 1e-6, "between the parts: {d}");
}

#[test]
fn contact_is_detected_when_a_link_is_driven_into_an_obstacle_and_not_otherwise() {
    let mut e = env(SimMode::Kinematic);
    // Obstacle in the TCP's path along +y.
    let ep = EpisodeSpec {
        start_m: [0.9, -0.3, 0.75],
        goal_m: [0.9, 0.3, 0.75],
        obstacles: vec![cuboid_at([0.9, 0.0, 0.6])],
    };
    e.reset_to(ep.clone()).unwrap();
    assert!(!e.record().meas.contact, "start is clear");
    let mut hit = false;
    for _ in 0..15 {
        let s = e.step(&[0.0, 1.0, 0.0]).unwrap();
        hit |= e.record().meas.contact;
        assert_eq!(
            s.obs.observation[10],
            if e.record().meas.contact { 1.0 } else { 0.0 }
        );
    }
    assert!(hit, "driving through the box never registered contact");
    // Same motion without the obstacle: no contact, and far from the obstacle no contact either.
    e.reset_to(EpisodeSpec {
        obstacles: vec![],
        ..ep.clone()
    })
    .unwrap();
    for _ in 0..15 {
        e.step(&[0.0, 1.0, 0.0]).unwrap();
        assert!(!e.record().meas.contact);
    }
    e.reset_to(EpisodeSpec {
        obstacles: vec![cuboid_at([0.9, 2.0, 0.6])],
        ..ep
    })
    .unwrap();
    for _ in 0..15 {
        e.step(&[0.0, 1.0, 0.0]).unwrap();
        assert!(!e.record().meas.contact);
        assert!(e.record().meas.clearance_m > 0.0);
    }
}

#[test]
fn the_forearm_touching_the_pillar_counts_as_contact_even_with_the_tcp_clear() {
    let mut e = env(SimMode::Kinematic);
    // TCP beyond the pillar in x: the forearm, reaching over from the base, crosses the box.
    e.reset_to(EpisodeSpec {
        start_m: [1.04, 0.0, 0.75],
        goal_m: [1.0, 0.3, 0.75],
        obstacles: vec![cuboid_at([0.85, 0.0, 0.6])],
    })
    .unwrap();
    let m = e.record().meas;
    assert!(m.d_obs_m > 0.1, "TCP clear: {}", m.d_obs_m);
    assert!(m.contact, "forearm crosses the pillar");
}

#[test]
fn rewards_match_hand_computed_values() {
    let dobs = RewardConfig::default();
    let dtr = RewardConfig {
        kind: RewardKind::Dtr,
        ..Default::default()
    };
    let a = [1.0f32, 0.0, 0.0];
    let g = [1.0f32, 0.3, 0.4]; // ‖a − g‖ = 0.5
    let info = |d: f32, c: f32, s: [f32; 3]| [d, c, s[0], s[1], s[2], 0.0];
    let mut r = [0.0f32];
    reward::compute_reward(&dobs, &a, &g, &info(0.2, 0.0, [0.0; 3]), &mut r);
    assert!((r[0] - -0.5).abs() < 1e-6, "beyond d_robs: {}", r[0]);
    reward::compute_reward(&dobs, &a, &g, &info(0.05, 0.0, [0.0; 3]), &mut r);
    let want = -0.5 + (0.05f32 + 1e-5).ln() * 0.5;
    assert!((r[0] - want).abs() < 1e-6, "{} vs {want}", r[0]);
    reward::compute_reward(&dobs, &a, &g, &info(0.0, 1.0, [0.0; 3]), &mut r);
    assert!((r[0] - (-0.5 + (1e-5f32).ln() * 0.5)).abs() < 1e-5);
    // d_tr: start (1, 0.3, 0) – goal (1, 0.3, 0.4) is the vertical line x = 1, y = 0.3; a is 0.3 off.
    reward::compute_reward(&dtr, &a, &g, &info(1.0, 0.0, [1.0, 0.3, 0.0]), &mut r);
    assert!((r[0] - (-0.5 - 20.0 * 0.3)).abs() < 1e-5, "{}", r[0]);
    // The contact weight enters only when set.
    let pen = RewardConfig {
        w_contact: 2.0,
        ..Default::default()
    };
    reward::compute_reward(&pen, &a, &g, &info(0.5, 1.0, [0.0; 3]), &mut r);
    assert!((r[0] - -2.5).abs() < 1e-6);
    // The combined reward (single-agent ablation) has both terms.
    let both = RewardConfig {
        kind: RewardKind::Combined,
        ..Default::default()
    };
    reward::compute_reward(&both, &a, &g, &info(0.05, 0.0, [1.0, 0.3, 0.0]), &mut r);
    let want = -0.5 + (0.05f32 + 1e-5).ln() * 0.5 - 20.0 * 0.3;
    assert!((r[0] - want).abs() < 1e-5, "{} vs {want}", r[0]);
}

#[test]
fn the_approach_look_ahead_charges_an_approaching_obstacle_and_not_a_standing_or_receding_one() {
    let lead = RewardConfig {
        d_robs_m: 0.01,
        approach_lead_s: 0.1,
        ..Default::default()
    };
    let a = [1.0f32, 0.0, 0.0];
    let g = [1.0f32, 0.3, 0.4]; // ‖a − g‖ = 0.5
    let info = |d: f32, v: f32| [d, 0.0, 0.0, 0.0, 0.0, v];
    let mut r = [0.0f32];
    // 50 mm from a person closing at 0.8 m/s: 80 mm closer in 0.1 s, so the clearance counts as 0.
    reward::compute_reward(&lead, &a, &g, &info(0.05, 0.8), &mut r);
    let want = -0.5 + (1e-5f32).ln() * 0.5;
    assert!((r[0] - want).abs() < 1e-5, "{} vs {want}", r[0]);
    // Closing at 0.3 m/s: 30 mm closer, 20 mm left, still beyond d_robs.
    reward::compute_reward(&lead, &a, &g, &info(0.05, 0.3), &mut r);
    assert!((r[0] - -0.5).abs() < 1e-6, "{}", r[0]);
    // Standing or receding: the paper's R_obs on d_obs itself.
    for v in [0.0, -0.8] {
        reward::compute_reward(&lead, &a, &g, &info(0.05, v), &mut r);
        assert!((r[0] - -0.5).abs() < 1e-6, "v {v}: {}", r[0]);
        reward::compute_reward(&lead, &a, &g, &info(0.005, v), &mut r);
        let want = -0.5 + (0.005f32 + 1e-5).ln() * 0.5;
        assert!((r[0] - want).abs() < 1e-5, "v {v}: {} vs {want}", r[0]);
    }
    // Control: without the look-ahead the approaching person at 50 mm costs nothing.
    let paper = RewardConfig {
        approach_lead_s: 0.0,
        ..lead
    };
    reward::compute_reward(&paper, &a, &g, &info(0.05, 0.8), &mut r);
    assert!((r[0] - -0.5).abs() < 1e-6, "{}", r[0]);
}

#[test]
fn step_reward_equals_batched_compute_reward_at_every_step_of_random_episodes() {
    for kind in [RewardKind::Dobs, RewardKind::Dtr] {
        let mut cfg = EnvConfig::paper();
        cfg.reward.kind = kind;
        cfg.termination.success_m = Some(0.02);
        cfg.termination.on_contact = true;
        let mut e = ReachAvoidEnv::new(cfg, 8).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let (mut ach, mut des, mut inf, mut rew, mut term) =
            (vec![], vec![], vec![], vec![], vec![]);
        for ep in 0..40 {
            e.reset(Some(ep)).unwrap();
            loop {
                let a: [f32; 3] = [0, 1, 2].map(|_| rng.random_range(-1.0..1.0));
                let s = e.step(&a).unwrap();
                ach.extend_from_slice(&s.obs.achieved_goal);
                des.extend_from_slice(&s.obs.desired_goal);
                inf.extend_from_slice(&s.info);
                rew.push(s.reward);
                term.push(s.terminated);
                if s.terminated || s.truncated {
                    break;
                }
            }
        }
        let n = rew.len();
        assert_eq!(inf.len(), n * INFO_DIM);
        let mut br = vec![0.0; n];
        let mut bt = vec![false; n];
        e.compute_reward(&ach, &des, &inf, &mut br).unwrap();
        e.compute_terminated(&ach, &des, &inf, &mut bt).unwrap();
        for i in 0..n {
            assert_eq!(rew[i].to_bits(), br[i].to_bits(), "{kind:?} step {i}");
        }
        assert_eq!(term, bt);
    }
}

#[test]
fn batch_shape_mismatches_are_errors_not_panics() {
    let e = env(SimMode::Kinematic);
    let mut out = vec![0.0; 2];
    let r = e.compute_reward(&[0.0; 6], &[0.0; 3], &[0.0; 10], &mut out);
    assert!(matches!(r, Err(EnvError::Shape(_))));
}

fn algorithm1_stats(reading: GptpReading) -> (f64, f64) {
    let mut cfg = EnvConfig::paper();
    cfg.episode.gptp_reading = reading;
    let mut e = ReachAvoidEnv::new(cfg.clone(), 2022).unwrap();
    let (mut present, mut same, mut with) = (0, 0, 0);
    for _ in 0..10_000 {
        let ep = e.sample_episode().unwrap();
        assert!(
            cfg.episode.workspace.contains(ep.start_m) && cfg.episode.workspace.contains(ep.goal_m)
        );
        if let Some(o) = ep.obstacles.first() {
            present += 1;
            with += 1;
            same += usize::from(ep.same_side());
            assert!(cfg.episode.obstacle_region.contains(o.position_m));
            let s = Scene::new(ep.obstacles.clone());
            assert!(
                s.distance_to_point(&Vector3::from(ep.goal_m)).unwrap() >= 0.05,
                "goal in the forbidden zone"
            );
        }
    }
    (present as f64 / 10_000.0, same as f64 / with as f64)
}

#[test]
fn algorithm1_obstacle_fraction_and_same_side_fraction_follow_the_text_reading() {
    let (p_obs, same) = algorithm1_stats(GptpReading::Text);
    assert!((p_obs - 0.9).abs() < 0.02, "obstacle fraction {p_obs}");
    assert!((same - 0.1).abs() < 0.02, "same-side fraction {same}");
}

#[test]
fn algorithm1_same_side_fraction_follows_the_algorithm_reading() {
    let (p_obs, same) = algorithm1_stats(GptpReading::Algorithm);
    assert!((p_obs - 0.9).abs() < 0.02, "obstacle fraction {p_obs}");
    assert!((same - 0.9).abs() < 0.02, "same-side fraction {same}");
}

#[test]
fn two_runs_with_one_seed_are_bitwise_identical_and_another_seed_differs() {
    for mode in [SimMode::Kinematic, SimMode::Physics] {
        let run = |seed: u64| {
            let mut e = env(mode);
            let mut rng = ChaCha8Rng::seed_from_u64(77);
            let mut bits = Vec::new();
            for ep in 0..5 {
                let o = e.reset(Some(seed + ep)).unwrap();
                bits.extend(o.observation.iter().map(|v| v.to_bits()));
                loop {
                    let a: [f32; 3] = [0, 1, 2].map(|_| rng.random_range(-1.0..1.0));
                    let s = e.step(&a).unwrap();
                    bits.extend(s.obs.observation.iter().map(|v| v.to_bits()));
                    bits.push(s.reward.to_bits());
                    if s.truncated {
                        break;
                    }
                }
            }
            bits
        };
        let a = run(5);
        assert_eq!(a, run(5), "{mode:?}: same seed, different bits");
        assert_ne!(a, run(6), "{mode:?}: seed ignored");
    }
}

#[test]
fn non_finite_actions_are_rejected_and_leave_the_simulation_untouched() {
    let mut e = env(SimMode::Kinematic);
    e.reset_to(free_episode()).unwrap();
    let before = e.record().clone();
    for bad in [
        [f32::NAN, 0.0, 0.0],
        [0.0, f32::INFINITY, 0.0],
        [0.0, 0.0, f32::NEG_INFINITY],
    ] {
        assert!(matches!(e.step(&bad), Err(EnvError::InvalidAction(_))));
    }
    assert!(matches!(
        e.step(&[0.0, 0.0]),
        Err(EnvError::InvalidAction(_))
    ));
    assert_eq!(e.record(), &before);
    e.step(&[0.1, 0.1, 0.1]).unwrap();
}

#[test]
fn stepping_after_the_time_limit_or_before_reset_is_an_error() {
    let mut e = env(SimMode::Kinematic);
    assert!(matches!(e.step(&[0.0; 3]), Err(EnvError::NotRunning(_))));
    e.reset_to(free_episode()).unwrap();
    for t in 1..=50 {
        let s = e.step(&[0.0; 3]).unwrap();
        assert_eq!(s.truncated, t == 50);
        assert!(!s.terminated);
    }
    assert!(matches!(e.step(&[0.0; 3]), Err(EnvError::NotRunning(_))));
}

#[test]
fn observation_has_the_papers_eleven_values_in_order() {
    let mut e = env(SimMode::Kinematic);
    let ep = EpisodeSpec {
        obstacles: vec![cuboid_at([0.9, 0.0, 0.6])],
        ..free_episode()
    };
    let o = e.reset_to(ep).unwrap();
    assert_eq!(o.observation.len(), 11);
    let s = e.step(&[1.0, 0.0, 0.0]).unwrap();
    let ob = &s.obs.observation;
    let r = e.record();
    for i in 0..3 {
        assert_eq!(ob[i], r.tcp_m[i] as f32);
        assert_eq!(ob[6 + i], [0.9f32, 0.3, 0.7][i]);
    }
    assert!(
        (ob[3] - 0.75).abs() < 1e-3,
        "vx = 0.05 m / (1/15 s): {}",
        ob[3]
    );
    assert_eq!(ob[9], r.meas.d_obs_m as f32);
    assert_eq!(s.obs.achieved_goal, ob[0..3].to_vec());
    // Without an obstacle d_obs reads the absent distance.
    let o = e.reset_to(free_episode()).unwrap();
    assert_eq!(o.observation[9], 1.5);
}

#[test]
fn invalid_environment_parameters_name_the_field() {
    type Mutate = Box<dyn Fn(&mut EnvConfig)>;
    let cases: Vec<(&str, Mutate)> = vec![
        (
            "control.max_step_m",
            Box::new(|c| c.control.max_step_m = -0.05),
        ),
        (
            "control.control_dt_s",
            Box::new(|c| c.control.control_dt_s = 0.0),
        ),
        ("episode.p_obs", Box::new(|c| c.episode.p_obs = 1.5)),
        (
            "episode.workspace.min_m[1]",
            Box::new(|c| c.episode.workspace.min_m[1] = 0.6),
        ),
        (
            "episode.obstacle_shape.size_m[0]",
            Box::new(|c| {
                c.episode.obstacle_shape = ShapeSpec::Cuboid {
                    size_m: [-0.1, 0.1, 1.2],
                }
            }),
        ),
        ("robot.speed_scale", Box::new(|c| c.robot.speed_scale = 2.0)),
        (
            "robot.home_deg",
            Box::new(|c| c.robot.home_deg = vec![0.0; 5]),
        ),
        ("robot.model", Box::new(|c| c.robot.model = "ur5".into())),
        (
            "episode.obstacle_region",
            Box::new(|c| c.episode.obstacle_region.min_m = [5.0, 5.0, 5.0]),
        ),
    ];
    for (field, f) in cases {
        let mut c = EnvConfig::paper();
        f(&mut c);
        let err = match ReachAvoidEnv::new(c, 0) {
            Ok(_) => panic!("{field}: accepted"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(field), "{field}: {err}");
    }
}

#[test]
fn toml_config_rejects_unknown_fields_and_wrong_types() {
    let e = EnvConfig::from_toml("[control]\nmax_stepp_m = 0.1\n").unwrap_err();
    assert!(e.found.contains("max_stepp_m"), "{e}");
    let e = EnvConfig::from_toml("[episode]\np_obs = \"high\"\n").unwrap_err();
    assert!(
        e.to_string().contains("p_obs") || e.found.contains("invalid type"),
        "{e}"
    );
    let c = EnvConfig::from_toml("[control]\nmode = \"physics\"\nmax_step_m = 0.03\n").unwrap();
    assert_eq!(c.control.mode, SimMode::Physics);
    assert_eq!(c.control.max_step_m, 0.03);
    assert_eq!(
        c.episode.p_obs, 0.9,
        "unspecified fields keep the paper defaults"
    );
}

#[test]
fn the_documented_paper_environment_file_equals_the_built_in_defaults() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/base/paper-env.toml");
    let doc: toml::Table = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let env = toml::to_string(&doc["env"]).unwrap();
    let mut c = EnvConfig::from_toml(&env).unwrap();
    let d = EnvConfig::paper();
    // TOML cannot write 1/15 exactly.
    assert!((c.control.control_dt_s - d.control.control_dt_s).abs() < 1e-12);
    assert!((c.control.physics.dt_s - d.control.physics.dt_s).abs() < 1e-12);
    c.control.control_dt_s = d.control.control_dt_s;
    c.control.physics.dt_s = d.control.physics.dt_s;
    assert_eq!(c, d);
}

fn extended_env(distance: harness::config::ObstacleDistance) -> ReachAvoidEnv {
    let mut cfg = EnvConfig::paper();
    cfg.observation.obstacle_distance = distance;
    cfg.observation.goal_delta = true;
    cfg.observation.obstacle_vector = true;
    ReachAvoidEnv::new(cfg, 42).expect("extended env builds")
}

#[test]
fn observation_extras_follow_the_papers_eleven_values_and_point_at_goal_and_obstacle() {
    use harness::config::ObstacleDistance;
    let mut e = extended_env(ObstacleDistance::Tcp);
    assert_eq!(e.obs_dim(), 17);
    assert_eq!(e.spec().obs_dim, 17);
    let o = e
        .reset_to(EpisodeSpec {
            obstacles: vec![cuboid_at([0.9, 0.0, 0.6])],
            ..free_episode()
        })
        .unwrap();
    let ob = &o.observation;
    assert_eq!(ob.len(), 17);
    // Goal delta in steps of max_step_m (0.05 m).
    for i in 0..3 {
        let want = (ob[6 + i] - ob[i]) / 0.05;
        assert!(
            (ob[11 + i] - want).abs() < 1e-5,
            "delta {i}: {} vs {want}",
            ob[11 + i]
        );
    }
    // Start (0.85, -0.2, 0.75); the box spans x 0.865–0.935, y ±0.05: nearest point (0.865, −0.05).
    // The index the shield reads it from is where the observation puts it.
    let layout = e.config().observation.layout();
    assert_eq!(
        (layout.goal_delta, layout.obstacle_vector),
        (Some(11..14), Some(14..17))
    );
    let v = &ob[14..17];
    assert!(
        (v[0] - 0.015).abs() < 1e-4 && (v[1] - 0.15).abs() < 1e-4 && v[2].abs() < 1e-4,
        "{v:?}"
    );
    let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    assert!((norm - ob[9]).abs() < 1e-4, "|vector| = d_obs");
    // No obstacle: zero vector, d_obs = absent distance.
    let o = e.reset_to(free_episode()).unwrap();
    assert_eq!(&o.observation[14..17], &[0.0, 0.0, 0.0]);
    assert_eq!(o.observation[9], 1.5);
}

#[test]
fn arm_distance_sees_the_forearm_that_the_tcp_distance_misses() {
    use harness::config::ObstacleDistance;
    let ep = || EpisodeSpec {
        start_m: [1.04, 0.12, 0.75],
        goal_m: [1.0, 0.3, 0.75],
        obstacles: vec![cuboid_at([0.85, 0.0, 0.6])],
    };
    let mut tcp = extended_env(ObstacleDistance::Tcp);
    let mut arm = extended_env(ObstacleDistance::Arm);
    let a = tcp.reset_to(ep()).unwrap().observation[9];
    let b = arm.reset_to(ep()).unwrap().observation[9];
    let m = arm.record().meas;
    assert!(b < a, "arm {b} < tcp {a}");
    assert_eq!(b, m.clearance_m.clamp(0.0, 1.5) as f32);
}

#[test]
fn sampled_goals_never_need_the_arm_inside_the_obstacle() {
    let mut cfg = EnvConfig::paper();
    cfg.episode.p_obs = 1.0;
    let mut e = ReachAvoidEnv::new(cfg.clone(), 7).unwrap();
    let mut free = cfg.clone();
    free.episode.goal_link_clearance = false;
    let mut loose = ReachAvoidEnv::new(free, 7).unwrap();
    let touching = |e: &mut ReachAvoidEnv, n: usize| {
        (0..n)
            .filter(|_| {
                let spec = e.sample_episode().unwrap();
                let mut ep = spec.clone();
                ep.start_m = spec.goal_m;
                e.reset_to(ep).unwrap();
                e.record().meas.contact
            })
            .count()
    };
    assert_eq!(touching(&mut e, 300), 0);
    // The control: without the rule some goals do put the forearm through the pillar.
    assert!(touching(&mut loose, 300) > 0);
}

#[test]
fn her_relabelling_recomputes_the_goal_delta_for_the_new_goal() {
    use agents::her::{GoalStrategy, HerBuffer, HerConfig, Transition};
    let mut e = extended_env(harness::config::ObstacleDistance::Arm);
    let spec = e.spec();
    let mut buf = HerBuffer::new(
        HerConfig {
            n_sampled_goal: 4,
            strategy: GoalStrategy::Future,
            buffer_size: 1000,
        },
        &spec,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..4 {
        let mut o = e.reset(None).unwrap();
        loop {
            let a: Vec<f32> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
            let s = e.step(&a).unwrap();
            buf.add(Transition {
                input: &o.observation,
                action: &a,
                reward: s.reward,
                next_input: &s.obs.observation,
                next_achieved: &s.obs.achieved_goal,
                info: &s.info,
                terminated: s.terminated,
            })
            .unwrap();
            o = s.obs;
            if s.truncated {
                break;
            }
        }
        buf.end_episode();
    }
    let mut batch = agents::ddpg::Batch::default();
    buf.sample(256, &e, &mut rng, &mut batch).unwrap();
    let d = spec.goal_delta.unwrap();
    for x in batch.obs.chunks(17).chain(batch.next_obs.chunks(17)) {
        for k in 0..3 {
            let want = (x[6 + k] - x[k]) * d.scale;
            assert!((x[11 + k] - want).abs() < 1e-4, "{} vs {want}", x[11 + k]);
        }
    }
}

#[test]
fn an_obstacle_due_around_the_arm_waits_until_the_arm_is_clear() {
    // The pillar is due at step 1 right where the TCP starts; the arm then moves away in −y.
    let ep = || EpisodeSpec {
        start_m: [0.9, 0.0, 0.75],
        goal_m: [0.9, -0.4, 0.75],
        obstacles: vec![ObstacleSpec {
            appear_step: 1,
            ..cuboid_at([0.9, 0.0, 0.6])
        }],
    };
    let run = |clearance: f64| {
        let mut cfg = EnvConfig::paper();
        cfg.episode.appear_clearance_m = clearance;
        let mut e = ReachAvoidEnv::new(cfg, 1).unwrap();
        e.reset_to(ep()).unwrap();
        let mut log = Vec::new();
        for _ in 0..12 {
            e.step(&[0.0, -1.0, 0.0]).unwrap();
            let m = e.record().meas;
            log.push((m.present, m.contact, m.clearance_m));
        }
        log
    };
    // Immediate appearance (the old rule): present at step 1, inside the arm.
    let now = run(0.0);
    assert_eq!(now[0].0, 1);
    assert!(now[0].1, "born around the arm");
    // Gated: absent while any collider is within 5 cm, then present and never touching.
    let gated = run(0.05);
    assert_eq!(gated[0].0, 0, "deferred");
    let first = gated
        .iter()
        .position(|m| m.0 == 1)
        .expect("appears once clear");
    assert!(first > 0);
    assert!(gated[first].2 >= 0.05 - 1e-6, "{:?}", gated[first]);
    assert!(gated[first..].iter().all(|m| m.0 == 1 && !m.1), "{gated:?}");
}

#[test]
fn step_rows_carry_the_time_the_commanded_displacement_in_metres_and_joint_angles_that_reach_the_tcp(
) {
    use harness::control::straight_line::StraightLine;
    let mut e = env(SimMode::Kinematic);
    let cfg = e.config().clone();
    let mut ctrl = StraightLine {
        max_step_m: cfg.control.max_step_m as f32,
        layout: cfg.observation.layout(),
    };
    let mut rows = Vec::new();
    let res =
        harness::eval::evaluate_recording(&mut e, &[free_episode()], &mut ctrl, Some(&mut rows))
            .unwrap();
    assert_eq!(rows.len() as u32, res[0].steps);
    let model = e.model().clone();
    let mut before = free_episode().start_m;
    for r in &rows {
        assert_eq!(r.time_s, f64::from(r.t) * cfg.control.control_dt_s);
        assert_eq!(r.q_rad.len(), 6, "six joint angles");
        let fk = model.fk(&r.q_rad).translation.vector;
        let err = (0..3)
            .map(|i| (fk[i] - r.tcp_m[i]).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "step {}: FK(q) is {err} m from the TCP", r.t);
        for (i, b) in before.iter().enumerate() {
            let want = f64::from(r.action[i].clamp(-1.0, 1.0)) * cfg.control.max_step_m;
            assert!(
                (r.command_m[i] - want).abs() < 1e-12,
                "step {} axis {i}: command {} m, action × max_step {want} m",
                r.t,
                r.command_m[i]
            );
            // Kinematic mode in free space reaches the commanded target (IK to 0.1 mm).
            assert!((r.tcp_m[i] - b - r.command_m[i]).abs() < 1e-4);
        }
        before = r.tcp_m;
    }
    assert!(
        rows.iter()
            .any(|r| r.command_m.iter().any(|c| c.abs() > 0.01)),
        "the straight line moves"
    );
}

fn approach_env() -> ReachAvoidEnv {
    let mut cfg = EnvConfig::paper();
    cfg.observation.obstacle_vector = true;
    cfg.observation.obstacle_approach = true;
    ReachAvoidEnv::new(cfg, 42).expect("approach env builds")
}

#[test]
fn approach_speed_reads_a_walking_obstacle_and_not_a_standing_one_whatever_the_arm_does() {
    let mut e = approach_env();
    let layout = e.config().observation.layout();
    assert_eq!(
        (layout.obstacle_vector, layout.obstacle_approach, layout.len),
        (Some(11..14), Some(14), 15)
    );
    // A box standing beside the path while the arm moves past it and towards it: approach 0.
    e.reset_to(EpisodeSpec {
        obstacles: vec![cuboid_at([0.9, 0.0, 0.6])],
        ..free_episode()
    })
    .unwrap();
    for a in [[0.0, 1.0, 0.0], [0.5, 0.5, 0.0], [1.0, 0.0, 0.0]] {
        let o = e.step(&a).unwrap().obs.observation;
        assert!(o[14].abs() < 0.05, "standing box reads {} m/s", o[14]);
    }
    // The same box walking at 0.8 m/s towards a standing arm (start (0.85, −0.2, 0.75)): it
    // closes in at its own speed along the TCP → box direction.
    let mut walking = cuboid_at([0.85, 0.35, 0.6]);
    walking.velocity_mps = [0.0, -0.8, 0.0];
    let o0 = e
        .reset_to(EpisodeSpec {
            obstacles: vec![walking],
            ..free_episode()
        })
        .unwrap();
    assert_eq!(o0.observation[14], 0.0, "no rate before the first period");
    let s = e.step(&[0.0, 0.0, 0.0]).unwrap();
    let o = s.obs.observation;
    assert!(
        (o[14] - 0.8).abs() < 0.05,
        "walking box reads {} m/s",
        o[14]
    );
    // The reward's look-ahead (`reward.approach_lead_s`) reads the same speed from the info.
    assert_eq!(s.info[reward::INFO_APPROACH], o[14]);
    // Backing away at the box's speed leaves the same approach speed: the arm's motion cancels.
    let o = e.step(&[0.0, -1.0, 0.0]).unwrap().obs.observation;
    assert!(
        (o[14] - 0.8).abs() < 0.08,
        "while backing off: {} m/s",
        o[14]
    );
}

#[test]
fn the_clearance_gradient_in_the_observation_predicts_the_next_steps_change_of_d_obs() {
    // d_obs is the arm's clearance; the pillar stands beside the forearm, 0.3 m from the TCP,
    // so the forearm is what comes closest and the TCP → obstacle vector does not say how the
    // clearance changes.
    let mut cfg = EnvConfig::paper();
    cfg.observation.obstacle_distance = harness::config::ObstacleDistance::Arm;
    cfg.observation.obstacle_vector = true;
    cfg.observation.clearance_gradient = true;
    let layout = cfg.observation.layout();
    let g_at = layout.clearance_gradient.clone().expect("enabled");
    assert_eq!(g_at.end, layout.len, "the gradient comes last");
    let mut e = ReachAvoidEnv::new(cfg, 42).unwrap();
    let ep = EpisodeSpec {
        start_m: [1.05, 0.0, 0.8],
        goal_m: [1.0, 0.3, 0.8],
        obstacles: vec![cuboid_at([0.75, 0.2, 0.6])],
    };
    let obs = e.reset_to(ep.clone()).unwrap().observation;
    let d0 = f64::from(obs[layout.d_obs]);
    let g: Vec<f64> = obs[g_at].iter().map(|&x| f64::from(x)).collect();
    let k = g.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(d0 > 0.02 && d0 < 0.2, "clearance {d0}");
    let v = harness::config::ObservationLayout::xyz(&obs, layout.obstacle_vector.as_ref().unwrap());
    let vn = v.iter().map(|x| f64::from(x * x)).sum::<f64>().sqrt();
    let cos = -g.iter().zip(v).map(|(a, b)| a * f64::from(b)).sum::<f64>() / (k * vn);
    assert!(
        cos < 0.9,
        "the gradient is not the TCP's direction (cos {cos})"
    );
    // Steps of 5 mm along and against the gradient change d_obs by about ± k × 5 mm.
    for sign in [1.0, -1.0] {
        e.reset_to(ep.clone()).unwrap();
        let a: Vec<f32> = g.iter().map(|x| (sign * 0.1 * x / k) as f32).collect();
        let d1 = f64::from(e.step(&a).unwrap().obs.observation[layout.d_obs]);
        let want = sign * k * 0.005;
        assert!(
            ((d1 - d0) - want).abs() < 0.25 * want.abs(),
            "step {sign}: d_obs changed {} m, the gradient says {want} m",
            d1 - d0
        );
    }
}

#[test]
fn the_obstacle_extent_is_the_box_of_the_obstacle_nearest_the_arm_relative_to_the_tcp() {
    let mut cfg = EnvConfig::paper();
    cfg.observation.obstacle_distance = harness::config::ObstacleDistance::Arm;
    cfg.observation.obstacle_vector = true;
    cfg.observation.obstacle_extent = true;
    cfg.observation.clearance_gradient = true;
    let layout = cfg.observation.layout();
    let at = layout.obstacle_extent.clone().expect("enabled");
    assert_eq!(
        (at.clone(), layout.clearance_gradient.clone(), layout.len),
        (14..20, Some(20..23), 23),
        "the extent comes before the gradient, which stays last"
    );
    let mut e = ReachAvoidEnv::new(cfg, 42).unwrap();
    // Without an obstacle: zeros.
    let o = e.reset_to(free_episode()).unwrap().observation;
    assert_eq!(&o[at.clone()], &[0.0; 6]);
    // The near box beside the path and a far one: the near box's corners, less the TCP.
    let near = cuboid_at([0.9, 0.0, 0.6]);
    let far = cuboid_at([1.0, 0.4, 0.6]);
    let (lo, hi) = near.shape.local_bounds();
    let o = e
        .reset_to(EpisodeSpec {
            obstacles: vec![far, near.clone()],
            ..free_episode()
        })
        .unwrap()
        .observation;
    let tcp = [o[0], o[1], o[2]].map(f64::from);
    for i in 0..3 {
        let want_lo = near.position_m[i] + lo[i] - tcp[i];
        let want_hi = near.position_m[i] + hi[i] - tcp[i];
        assert!(
            (f64::from(o[at.start + i]) - want_lo).abs() < 1e-4,
            "min {i}: {} against {want_lo}",
            o[at.start + i]
        );
        assert!(
            (f64::from(o[at.start + 3 + i]) - want_hi).abs() < 1e-4,
            "max {i}: {} against {want_hi}",
            o[at.start + 3 + i]
        );
    }
    // It moves with the TCP: one step along +x shifts both corners by −5 cm in x.
    let o2 = e.step(&[1.0, 0.0, 0.0]).unwrap().obs.observation;
    let dx = f64::from(o2[0] - o[0]);
    assert!(dx > 0.04, "the TCP moved {dx} m");
    for c in [at.start, at.start + 3] {
        assert!((f64::from(o2[c] - o[c]) + dx).abs() < 1e-4);
    }
}
