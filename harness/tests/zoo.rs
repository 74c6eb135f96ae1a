//! The obstacle zoo's generator features: obstacles that walk in and stop, a second obstacle
//! that appears once the first is passed, random shapes, and the generated episodes obeying
//! their rules; and the shield round the two-agent system on the episode it guards.

use std::path::PathBuf;

use agents::GoalEnv;
use harness::config::{Aabb, DObsSource, EnvConfig, ExtraObstacle, RandomShape};
use harness::env::{EpisodeSpec, ReachAvoidEnv};
use harness::eval::evaluate;
use harness::scenario::testset::generate_testset;
use harness::sim::obstacle::{ObstacleSpec, Scene, ShapeSpec};
use nalgebra::Vector3;

fn pillar(p: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec {
        shape: ShapeSpec::Cylinder {
            radius_m: 0.05,
            height_m: 1.2,
        },
        position_m: p,
        yaw_rad: 0.0,
        appear_step: 0,
        velocity_mps: [0.0; 3],
        move_steps: None,
        appear_after: None,
    }
}

#[test]
fn a_moving_obstacle_stands_still_after_its_move_steps() {
    let mut s = Scene::new(vec![ObstacleSpec {
        velocity_mps: [-0.8, 0.0, 0.0],
        move_steps: Some(5),
        ..pillar([2.0, 0.0, 0.6])
    }]);
    let probe = Vector3::new(0.0, 0.0, 0.6);
    let dt = 0.1;
    let d: Vec<f64> = (0..10)
        .map(|k| {
            s.update(k, dt);
            s.distance_to_point(&probe).unwrap()
        })
        .collect();
    for (k, dk) in d.iter().enumerate() {
        let want = 2.0 - 0.8 * dt * (k.min(5) as f64) - 0.05;
        assert!((dk - want).abs() < 1e-5, "step {k}: {dk} want {want}");
    }
}

#[test]
fn a_second_obstacle_appears_only_once_the_tcp_has_passed_the_first() {
    let mut cfg = EnvConfig::paper();
    cfg.episode.appear_clearance_m = 0.0;
    let mut env = ReachAvoidEnv::new(cfg, 1).unwrap();
    // Start at y = −0.3, goal at y = +0.4 (progress along +y); the first pillar at y = 0, the
    // second off the path at x = 1.05, y = 0.25.
    env.reset_to(EpisodeSpec {
        start_m: [0.8, -0.3, 0.75],
        goal_m: [0.8, 0.4, 0.75],
        obstacles: vec![
            pillar([1.0, 0.0, 0.6]),
            ObstacleSpec {
                appear_after: Some(0),
                ..pillar([1.05, 0.25, 0.6])
            },
        ],
    })
    .unwrap();
    let mut appeared_at = None;
    for _ in 0..12 {
        env.step(&[0.0, 1.0, 0.0]).unwrap();
        let y = env.record().tcp_m[1];
        let seen = env.scene().unwrap().has_appeared(1);
        if seen && appeared_at.is_none() {
            appeared_at = Some(y);
        }
        assert!(env.scene().unwrap().has_appeared(0));
        if y < -0.01 {
            assert!(
                !seen,
                "appeared at y = {y} before the TCP passed the first pillar"
            );
        }
    }
    // It appears at the first step after the TCP crosses the first pillar's progress (y = 0);
    // the gate is evaluated on the state before the step, so it lags one step of 0.05 m.
    let y = appeared_at.expect("the second obstacle appears");
    assert!((0.0..=0.1 + 1e-9).contains(&y), "appeared at y = {y}");
}

#[test]
fn random_shapes_stand_on_the_floor_within_their_ranges() {
    let mut cfg = EnvConfig::paper();
    cfg.episode.p_obs = 1.0;
    cfg.episode.obstacle_region = Aabb {
        min_m: [0.85, -0.2, 0.6],
        max_m: [1.05, 0.2, 0.6],
    };
    let rs = RandomShape::default();
    cfg.episode.random_shape = Some(rs.clone());
    let set = generate_testset(&cfg, 120, 3).unwrap();
    let (mut cyl, mut cub) = (0, 0);
    for e in &set {
        let o = &e.obstacles[0];
        match &o.shape {
            ShapeSpec::Cylinder { radius_m, height_m } => {
                cyl += 1;
                assert!((rs.cylinder_radius_m[0]..=rs.cylinder_radius_m[1]).contains(radius_m));
                assert!((rs.cylinder_height_m[0]..=rs.cylinder_height_m[1]).contains(height_m));
                assert!(
                    (o.position_m[2] - height_m / 2.0).abs() < 1e-6,
                    "on the floor"
                );
            }
            ShapeSpec::Cuboid { size_m } => {
                cub += 1;
                for (i, s) in size_m.iter().enumerate() {
                    assert!((rs.cuboid_min_m[i]..=rs.cuboid_max_m[i]).contains(s));
                }
                assert!(
                    (o.position_m[2] - size_m[2] / 2.0).abs() < 1e-6,
                    "on the floor"
                );
            }
            other => panic!("unexpected shape {other:?}"),
        }
        assert!((0.0..std::f64::consts::PI).contains(&o.yaw_rad));
    }
    assert!(
        cyl > 30 && cub > 30,
        "both kinds drawn: {cyl} cylinders, {cub} cuboids"
    );
}

#[test]
fn generated_two_obstacle_and_walking_episodes_obey_their_rules() {
    let mut cfg = EnvConfig::paper();
    cfg.episode.p_obs = 1.0;
    let region = Aabb {
        min_m: [0.8, 0.2, 0.6],
        max_m: [1.0, 0.35, 0.6],
    };
    cfg.episode.extra_obstacles = vec![ExtraObstacle {
        shape: ShapeSpec::Cylinder {
            radius_m: 0.05,
            height_m: 1.2,
        },
        region,
        mirror_y_to_goal: true,
        appear_step: 0,
        appear_after_first: true,
        min_gap_m: 0.15,
    }];
    for e in generate_testset(&cfg, 60, 4).unwrap() {
        assert_eq!(e.obstacles.len(), 2);
        let second = &e.obstacles[1];
        assert_eq!(second.appear_after, Some(0));
        assert_eq!(
            second.position_m[1] >= 0.0,
            e.goal_m[1] >= 0.0,
            "on the goal's side"
        );
        assert!((0.2..=0.35).contains(&second.position_m[1].abs()));
        // The gap between the pillar (0.07 × 0.1) and the cylinder is at least 0.15 m.
        let s = Scene::new(vec![e.obstacles[0].clone()]);
        let c = Vector3::from(second.position_m);
        let surface = s.distance_to_point(&c).unwrap() - 0.05;
        assert!(surface >= 0.15 - 1e-3, "gap {surface}");
        // The goal keeps its margin from both.
        let both = Scene::new(
            e.obstacles
                .iter()
                .map(|o| ObstacleSpec {
                    appear_after: None,
                    ..o.clone()
                })
                .collect(),
        );
        assert!(both.distance_to_point(&Vector3::from(e.goal_m)).unwrap() >= 0.05 - 1e-9);
    }
    // A person walking in: the region gives where it stands after `move_steps`.
    let mut cfg = EnvConfig::paper();
    cfg.episode.p_obs = 1.0;
    cfg.episode.obstacle_shape = ShapeSpec::Human { height_m: 1.7 };
    cfg.episode.obstacle_region = Aabb {
        min_m: [0.95, -0.1, 0.0],
        max_m: [1.1, 0.1, 0.0],
    };
    cfg.episode.obstacle_velocity_mps = [-0.8, 0.0, 0.0];
    cfg.episode.obstacle_move_steps = Some(12);
    let dt = cfg.control.control_dt_s;
    for e in generate_testset(&cfg, 30, 5).unwrap() {
        let o = &e.obstacles[0];
        assert_eq!(o.move_steps, Some(12));
        let stand = o.position_m[0] - 0.8 * 12.0 * dt;
        assert!(
            (0.95 - 1e-9..=1.1 + 1e-9).contains(&stand),
            "stands at x = {stand}"
        );
    }
}

#[test]
fn a_kind_change_in_an_extending_file_replaces_the_shape_instead_of_merging_fields() {
    let mut base: toml::Value = toml::from_str(
        "[env.episode]\nobstacle_shape = { kind = \"cuboid\", size_m = [0.07, 0.1, 1.2] }\n",
    )
    .unwrap();
    let over: toml::Value = toml::from_str(
        "[env.episode]\nobstacle_shape = { kind = \"cylinder\", radius_m = 0.06, height_m = 1.2 }\n",
    )
    .unwrap();
    harness::scenario::merge(&mut base, over);
    let shape = &base["env"]["episode"]["obstacle_shape"];
    assert_eq!(shape.get("size_m"), None);
    assert_eq!(shape["kind"].as_str(), Some("cylinder"));
    // Same kind: fields still merge.
    let over: toml::Value =
        toml::from_str("[env.episode]\nobstacle_shape = { kind = \"cylinder\", radius_m = 0.1 }\n")
            .unwrap();
    harness::scenario::merge(&mut base, over);
    let shape = &base["env"]["episode"]["obstacle_shape"];
    assert_eq!(shape["height_m"].as_float(), Some(1.2));
    assert_eq!(shape["radius_m"].as_float(), Some(0.1));
}

#[test]
fn episode_generation_is_unchanged_when_the_zoo_features_are_off() {
    // The committed Table 1 points were generated before these features existed.
    let sc = harness::scenario::load(std::path::Path::new("../scenarios/paper/agents.toml"), &[])
        .unwrap();
    let mut cfg = sc.env.clone();
    cfg.episode.appear_step = 5;
    let set = generate_testset(&cfg, 50, 2022).unwrap();
    let text = harness::scenario::testset::to_csv(&set);
    let committed = std::fs::read_to_string("../scenarios/paper/testsets/table1.csv").unwrap();
    assert_eq!(text, committed);
    let _ = ReachAvoidEnv::new(cfg, 0).unwrap().spec();
}

#[test]
fn a_footprint_is_the_exact_top_view_outline_of_the_obstacle_where_it_stands() {
    // A yawed cuboid: the outline is its four corners.
    let cub = ObstacleSpec {
        shape: ShapeSpec::Cuboid {
            size_m: [0.2, 0.1, 1.0],
        },
        yaw_rad: std::f64::consts::FRAC_PI_2,
        ..pillar([1.0, 0.0, 0.5])
    };
    let f = cub.footprint_xy(0.0, 48);
    assert_eq!(f.len(), 1);
    let mut corners: Vec<(i64, i64)> = f[0]
        .xy_m
        .iter()
        .map(|p| ((p[0] * 1e4).round() as i64, (p[1] * 1e4).round() as i64))
        .collect();
    corners.sort_unstable();
    corners.dedup();
    assert_eq!(
        corners,
        [(9500, -1000), (9500, 1000), (10500, -1000), (10500, 1000)],
        "yawed by 90°: 0.1 m along x, 0.2 m along y"
    );
    assert!((f[0].z_m[0] - 0.0).abs() < 1e-6 && (f[0].z_m[1] - 1.0).abs() < 1e-6);
    // A walking cylinder: every outline point lies on its circle where it stands after 0.5 s.
    let walker = ObstacleSpec {
        velocity_mps: [-0.8, 0.0, 0.0],
        move_steps: Some(5),
        ..pillar([2.0, 0.1, 0.6])
    };
    let f = walker.footprint_xy(0.5, 32);
    assert_eq!(f[0].xy_m.len(), 32);
    for p in &f[0].xy_m {
        let r = (p[0] - 1.6).hypot(p[1] - 0.1);
        assert!((r - 0.05).abs() < 1e-5, "{p:?} at radius {r}");
    }
}

#[test]
fn appear_step_max_draws_every_appearance_step_in_its_range_deterministically() {
    let mut cfg = EnvConfig::paper();
    cfg.episode.p_obs = 1.0;
    cfg.episode.appear_step_max = Some(8);
    let set = generate_testset(&cfg, 150, 4).unwrap();
    let steps: Vec<u32> = set.iter().map(|e| e.obstacles[0].appear_step).collect();
    let mut seen = steps.clone();
    seen.sort_unstable();
    seen.dedup();
    assert_eq!(
        seen,
        (0..=8).collect::<Vec<u32>>(),
        "every step 0–8 is drawn"
    );
    let again: Vec<u32> = generate_testset(&cfg, 150, 4)
        .unwrap()
        .iter()
        .map(|e| e.obstacles[0].appear_step)
        .collect();
    assert_eq!(steps, again, "same seed, same draws");
    // Out of range is a configuration error naming the field.
    cfg.episode.appear_step_max = Some(cfg.episode.max_steps);
    let err = cfg.validate().unwrap_err().to_string();
    assert!(err.contains("episode.appear_step_max"), "{err}");
}

/// Regression: on the zoo's test episode 20 of the cylinder at y ≈ 0, the sensor-head two-agent
/// system touched the pillar (the head's first frame came one period late and overestimated the
/// clearance; Agent#1 kept closing at full speed). The shield (`shielded:`) removes only the
/// approach towards the obstacle and keeps all 50 episodes clear with the same final accuracy.
#[test]
fn the_shield_keeps_the_sensor_head_system_off_the_pillar_it_touched_unshielded() {
    let file =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/zoo/cylinder-center.toml");
    let jobs =
        harness::runner::plan(&[file], &[], &std::env::temp_dir(), "zoo-shield-test").unwrap();
    let job = jobs
        .iter()
        .find(|j| {
            matches!(j.kind, harness::runner::JobKind::Eval)
                && j.scenario.env.observation.d_obs_source == DObsSource::SensorHead
        })
        .expect("the zoo's sensor-head cell");
    let sc = &job.scenario;
    let episodes = sc.episodes(&job.file).unwrap();
    let run = |spec: &str| {
        let spec: harness::control::ControllerSpec = spec.parse().unwrap();
        // The environment writes the observation the controller reads (a shield's gradient).
        let mut env_cfg = sc.env.clone();
        env_cfg.observation = spec.observation_for(&sc.env.observation);
        let mut env = ReachAvoidEnv::new(env_cfg, job.seed).unwrap();
        let feed = Default::default();
        let mut ctrl = sc.controller(&job.file, &job.dir, &spec, &feed, 0).unwrap();
        evaluate(&mut env, &episodes, ctrl.as_mut()).unwrap()
    };
    let plain = run("two_agent:avoid,reach");
    let shielded = run("shielded:two_agent:avoid,reach");
    assert!(
        plain[20].contact,
        "the unshielded system no longer touches in episode 20"
    );
    let touched: Vec<usize> = shielded
        .iter()
        .filter(|r| r.contact)
        .map(|r| r.id)
        .collect();
    assert!(
        touched.is_empty(),
        "shielded contacts in episodes {touched:?}"
    );
    let mean = |r: &[harness::eval::EpisodeResult]| {
        r.iter().map(|e| e.final_error_m).sum::<f64>() / r.len() as f64
    };
    assert!(
        (mean(&shielded) - mean(&plain)).abs() < 0.5e-3,
        "mean e {} vs {} m",
        mean(&shielded),
        mean(&plain)
    );
}
