//! The benchmark's rules: test sets that need avoidance, appearance decided by the episode,
//! and the classical baseline against the straight line.

use harness::config::EnvConfig;
use harness::control::potential_field::{PotentialField, PotentialFieldConfig};
use harness::control::straight_line::StraightLine;
use harness::control::Policy;
use harness::env::{EpisodeSpec, ReachAvoidEnv};
use harness::eval::{evaluate, EpisodeResult};
use harness::scenario::benchmark::{generate, EpisodeFilter};

/// The benchmark suites' environment: ours, every episode with the obstacle, no run-time gate.
fn suite_env() -> EnvConfig {
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/benchmark/static.toml");
    harness::scenario::load(&file, &[]).unwrap().env
}

fn run(cfg: &EnvConfig, eps: &[EpisodeSpec], ctrl: &mut dyn Policy) -> Vec<EpisodeResult> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), 0).unwrap();
    evaluate(&mut env, eps, ctrl).unwrap()
}

fn line(cfg: &EnvConfig) -> StraightLine {
    StraightLine {
        max_step_m: cfg.control.max_step_m as f32,
        layout: cfg.observation.layout(),
    }
}

fn field(cfg: &EnvConfig, gains: PotentialFieldConfig) -> PotentialField {
    PotentialField::new(gains, &cfg.observation.layout(), cfg.control.max_step_m).unwrap()
}

#[test]
fn every_rejected_candidate_has_one_reason_and_the_same_seed_draws_the_same_set() {
    let cfg = suite_env();
    let filter = EpisodeFilter {
        require_avoidance: true,
        ..Default::default()
    };
    let (set, report) = generate(&cfg, 12, 77, &filter).unwrap();
    assert_eq!((set.len(), report.kept), (12, 12));
    assert_eq!(report.candidates, report.kept + report.rejected);
    assert_eq!(
        report.reasons.values().sum::<usize>(),
        report.rejected,
        "{report:?}"
    );
    assert!(
        report.rejected > 0,
        "the filter rejected nothing: {report:?}"
    );
    let (again, _) = generate(&cfg, 12, 77, &filter).unwrap();
    assert_eq!(set, again);
}

#[test]
fn in_a_static_set_the_straight_line_always_touches_and_the_potential_field_mostly_does_not() {
    let cfg = suite_env();
    let filter = EpisodeFilter {
        require_avoidance: true,
        ..Default::default()
    };
    let (set, _) = generate(&cfg, 40, 78, &filter).unwrap();
    let touches = |r: &[EpisodeResult]| r.iter().filter(|e| e.contact).count();
    let straight = touches(&run(&cfg, &set, &mut line(&cfg)));
    assert_eq!(
        straight, 40,
        "the reference arm says every episode needs avoidance"
    );
    let pf = touches(&run(
        &cfg,
        &set,
        &mut field(&cfg, PotentialFieldConfig::default()),
    ));
    assert!(pf <= 12, "potential field touched in {pf} of 40");
    // Control: without its obstacle terms the field heads for the goal along the true
    // straight line (the scripted baseline clips each axis, so its path bends a little) and
    // touches in most episodes.
    let crippled = PotentialFieldConfig {
        repulsion_gain: 0.0,
        tangential_gain: 0.0,
        ..Default::default()
    };
    let none = touches(&run(&cfg, &set, &mut field(&cfg, crippled)));
    assert!(
        none >= 28 && none >= 2 * pf,
        "the crippled field touched in {none} of 40, the full one in {pf}"
    );
}

#[test]
fn a_sudden_obstacle_appears_at_the_step_the_test_set_fixes_whatever_the_controller() {
    let cfg = suite_env();
    let filter = EpisodeFilter {
        require_avoidance: true,
        sudden: true,
        ..Default::default()
    };
    let (set, _) = generate(&cfg, 15, 79, &filter).unwrap();
    assert!(set.iter().all(|e| e.obstacles[0].appear_step >= 2));
    assert!(
        set.iter().any(|e| e.obstacles[0].appear_step > 2),
        "every obstacle at the earliest step: not mid-path"
    );
    let a = run(&cfg, &set, &mut line(&cfg));
    let b = run(
        &cfg,
        &set,
        &mut field(&cfg, PotentialFieldConfig::default()),
    );
    for ((ep, x), y) in set.iter().zip(&a).zip(&b) {
        let want = vec![ep.obstacles[0].appear_step];
        assert_eq!(x.appeared_steps, want);
        assert_eq!(y.appeared_steps, want);
        assert_eq!((x.never_appeared, y.never_appeared), (0, 0));
    }
}

#[test]
fn rrt_connect_plans_every_static_suite_episode_with_either_check_and_the_spheres_lose_none() {
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/benchmark/static.toml");
    let cmp = harness::bench::bench_rrt(std::slice::from_ref(&file)).unwrap();
    let (s, e) = (&cmp.results[0].spheres, &cmp.results[0].exact);
    for b in [s, e] {
        assert_eq!(b.episodes, 200);
        assert!(b.found_rate >= 0.99, "{b:?}");
        assert_eq!(b.contacts, 0, "{b:?}");
        assert!(b.successes >= 198, "{b:?}");
    }
    assert!(s.successes >= e.successes, "{s:?} {e:?}");
    // The spheres check fewer poses per plan: the advancement skips the free stretches.
    assert!(s.poses_per_plan < 0.7 * e.poses_per_plan, "{s:?} {e:?}");
    // Seeded: the same episodes give the same outcome.
    let again = harness::bench::bench_rrt(std::slice::from_ref(&file)).unwrap();
    let a = &again.results[0].spheres;
    assert_eq!(
        (a.plans, a.failures, a.successes, a.poses_per_plan),
        (s.plans, s.failures, s.successes, s.poses_per_plan)
    );
}

#[test]
fn the_sphere_planners_paths_keep_the_margin_from_the_exact_colliders_all_along() {
    use harness::control::rrt_connect::{
        Collision, EpisodeFeed, RrtConfig, RrtConnect, RrtSetting,
    };
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/benchmark/static.toml");
    let sc = harness::scenario::load(&file, &[]).unwrap();
    let episodes = sc.episodes(&file).unwrap();
    let setting = RrtSetting::from_env(&sc.env).unwrap();
    let (model, tool, home, ik) = (
        setting.model.clone(),
        setting.tool,
        setting.home.clone(),
        setting.ik,
    );
    let feed = EpisodeFeed::default();
    let cfg = RrtConfig {
        collision: Collision::Spheres,
        ..sc.rrt_connect
    };
    let mut planner = RrtConnect::new(
        cfg,
        setting,
        &sc.env.observation.layout(),
        feed.clone(),
        0,
        Default::default(),
    );
    let mut env = ReachAvoidEnv::new(sc.env.clone(), 0).unwrap();
    let (mut detours, mut worst) = (0, f64::INFINITY);
    for ep in &episodes[..60] {
        harness::eval::evaluate_fed(
            &mut env,
            std::slice::from_ref(ep),
            &mut planner,
            None,
            Some(&feed),
        )
        .unwrap();
        let path = planner.path().to_vec();
        detours += usize::from(path.len() > 2);
        let scene = harness::sim::obstacle::Scene::all_present(&ep.obstacles, 0, 0.0);
        // Pose the arm every millimetre of the path as the environment would, from the start.
        let mut q = model.ik_at(path[0], &tool, &home, &home, &ik).q;
        for w in path.windows(2) {
            let n = (((w[1][0] - w[0][0]).powi(2)
                + (w[1][1] - w[0][1]).powi(2)
                + (w[1][2] - w[0][2]).powi(2))
            .sqrt()
                / 0.001)
                .ceil()
                .max(1.0) as usize;
            for k in 1..=n {
                let t = k as f64 / n as f64;
                let p = [0, 1, 2].map(|i| w[0][i] + (w[1][i] - w[0][i]) * t);
                q = model.ik_at(p, &tool, &q, &home, &ik).q;
                let m = harness::sim::measure_pose(&model, &scene, &q, 1.5);
                // The last stretch to a goal within the margin needs only be contact-free.
                if k < n || w[1] != *path.last().unwrap() {
                    worst = worst.min(m.clearance_m);
                }
                assert!(!m.contact, "episode {:?} touches at {p:?}", ep.start_m);
            }
        }
    }
    assert!(detours > 40, "{detours} of 60 episodes needed a detour");
    // The margin (20 mm) holds between the checked poses too, within the IK's path deviation.
    assert!(worst >= 0.018, "closest approach {worst} m");
}

#[test]
fn a_json_test_set_reads_back_and_a_goal_inside_an_obstacle_is_refused_naming_the_episode() {
    let cfg = suite_env();
    let filter = EpisodeFilter {
        require_avoidance: true,
        ..Default::default()
    };
    let (set, _) = generate(&cfg, 3, 80, &filter).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("set.json");
    std::fs::write(&file, harness::scenario::testset::to_json(&set)).unwrap();
    assert_eq!(
        harness::scenario::testset::read_set(&file, &cfg).unwrap(),
        set
    );
    let mut bad = set.clone();
    bad[2].obstacles[0].position_m = [bad[2].goal_m[0], bad[2].goal_m[1], 0.6];
    std::fs::write(&file, harness::scenario::testset::to_json(&bad)).unwrap();
    let e = harness::scenario::testset::read_set(&file, &cfg).unwrap_err();
    assert_eq!(e.field, "episodes[2].goal_m", "{e}");
}

/// `rrt_connect` with `lookahead_steps` on the first `n` walking-person episodes (kinematic).
fn rrt_on_walking_person(n: usize, lookahead_steps: u32) -> Vec<EpisodeResult> {
    use harness::control::rrt_connect::{EpisodeFeed, RrtConfig, RrtConnect, RrtSetting};
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/benchmark/zoo-human.toml");
    let sc = harness::scenario::load(&file, &[]).unwrap();
    let episodes = &sc.episodes(&file).unwrap()[..n];
    let feed = EpisodeFeed::default();
    let cfg = RrtConfig {
        lookahead_steps,
        ..sc.rrt_connect
    };
    let mut planner = RrtConnect::new(
        cfg,
        RrtSetting::from_env(&sc.env).unwrap(),
        &sc.env.observation.layout(),
        feed.clone(),
        0,
        Default::default(),
    );
    let mut env = ReachAvoidEnv::new(sc.env.clone(), 0).unwrap();
    harness::eval::evaluate_fed(&mut env, episodes, &mut planner, None, Some(&feed)).unwrap()
}

#[test]
fn rrt_connect_keeps_clear_of_where_a_walking_person_will_be_and_without_look_ahead_it_does_not() {
    let contacts = |r: &[EpisodeResult]| r.iter().filter(|e| e.contact).count();
    let ahead = rrt_on_walking_person(10, 15);
    assert_eq!(contacts(&ahead), 0, "{ahead:?}");
    assert!(ahead.iter().all(|e| e.final_error_m < 0.01), "{ahead:?}");
    // Control: planning against where the person stands now, the person walks into the arm.
    let now_only = rrt_on_walking_person(10, 0);
    assert!(contacts(&now_only) >= 5, "{}", contacts(&now_only));
}

/// The walking person's episode rules (zoo-human), as Agent#1 would train on them.
fn walking_env() -> EnvConfig {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/benchmark/zoo-human.toml");
    harness::scenario::load(&file, &[]).unwrap().env
}

/// Share of `n` episodes from `reset` that the straight line touches (the benchmark's
/// reference arm and rules).
fn touched_share(cfg: &EnvConfig, n: usize, mut reset: impl FnMut(bool) -> EpisodeSpec) -> f64 {
    use harness::scenario::benchmark::admit;
    use harness::scenario::reference::ReferenceModel;
    let mut reference = ReferenceModel::new(cfg).unwrap();
    let need = EpisodeFilter {
        require_avoidance: true,
        ..Default::default()
    };
    let touched = (0..n)
        .filter(|&i| admit(&mut reference, &need, &reset(i == 0)).is_ok())
        .count();
    touched as f64 / n as f64
}

#[test]
fn train_episodes_require_avoidance_gives_that_share_of_episodes_in_the_arms_way() {
    use agents::GoalEnv;
    use harness::scenario::benchmark::{FilteredEnv, TrainEpisodes};
    let cfg = walking_env();
    let filtered = |share: f64| {
        let inner = ReachAvoidEnv::new(cfg.clone(), 3).unwrap();
        FilteredEnv::new(
            inner,
            &TrainEpisodes {
                require_avoidance: share,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let n = 40;
    let mut plain = ReachAvoidEnv::new(cfg.clone(), 3).unwrap();
    let base = touched_share(&cfg, n, |first| {
        plain.reset(first.then_some(5)).unwrap();
        plain.episode().unwrap().clone()
    });
    let mut all = filtered(1.0);
    let every = touched_share(&cfg, n, |first| {
        all.reset(first.then_some(5)).unwrap();
        all.episode().unwrap().clone()
    });
    let mut half = filtered(0.5);
    let some = touched_share(&cfg, n, |first| {
        half.reset(first.then_some(5)).unwrap();
        half.episode().unwrap().clone()
    });
    assert!(base < 0.2, "Algorithm 1 alone: {base}");
    assert_eq!(every, 1.0);
    assert!((0.3..0.8).contains(&some), "half: {some} (plain {base})");
    // Share 0 is the plain environment, draw for draw.
    let mut none = filtered(0.0);
    let mut again = ReachAvoidEnv::new(cfg.clone(), 3).unwrap();
    for i in 0..5 {
        let a = none.reset((i == 0).then_some(5)).unwrap();
        let b = again.reset((i == 0).then_some(5)).unwrap();
        assert_eq!(a.observation, b.observation);
    }
}

#[test]
fn a_training_mixture_draws_each_rule_set_by_its_weight_and_a_bad_weight_names_its_field() {
    use agents::GoalEnv;
    use harness::scenario::benchmark::{EpisodeMix, FilteredEnv, TrainEpisodes};
    let cfg = suite_env();
    let walking = walking_env().episode;
    let mut env = FilteredEnv::new(
        ReachAvoidEnv::new(cfg.clone(), 1).unwrap(),
        &TrainEpisodes {
            require_avoidance: 0.0,
            mix: vec![EpisodeMix {
                weight: 3.0,
                episode: walking,
            }],
        },
    )
    .unwrap();
    // The walking person stopped by zeroing its velocity alone (its step count stays) draws
    // standing obstacles.
    let mut stopped = walking_env().episode;
    stopped.obstacle_velocity_mps = [0.0; 3];
    let mut standing = ReachAvoidEnv::new(
        EnvConfig {
            episode: stopped,
            ..cfg.clone()
        },
        2,
    )
    .unwrap();
    standing.reset(Some(1)).unwrap();
    assert_eq!(standing.episode().unwrap().obstacles[0].move_steps, None);
    let n = 200;
    let moving = (0..n)
        .filter(|&i| {
            env.reset((i == 0).then_some(9)).unwrap();
            env.episode().unwrap().obstacles[0].velocity_mps != [0.0; 3]
        })
        .count();
    assert!(
        (130..170).contains(&moving),
        "{moving} of {n} walking (weight 3 of 4)"
    );
    // In a scenario file: the entry's episode is merged onto the agent's, and a bad weight is
    // refused naming the field.
    let dir = tempfile::tempdir().unwrap();
    let base = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/base/ours.toml");
    let text = |w: f64| {
        format!(
            "schema = 1\nextends = {base:?}\n[testset]\ngenerate = {{ n = 2, seed = 1 }}\n\
             [[agents]]\nname = \"a\"\nenv = {{ episode = {{ p_obs = 1.0 }} }}\n\
             train_episodes = {{ mix = [{{ weight = {w}, episode = {{ obstacle_velocity_mps = [-0.8, 0.0, 0.0] }} }}] }}\n"
        )
    };
    let f = dir.path().join("mix.toml");
    std::fs::write(&f, text(2.0)).unwrap();
    let sc = harness::scenario::load(&f, &[]).unwrap();
    let m = &sc.agents[0].train_episodes.mix[0];
    assert_eq!(m.episode.p_obs, 1.0, "the agent's own rules underneath");
    assert_eq!(m.episode.obstacle_velocity_mps, [-0.8, 0.0, 0.0]);
    std::fs::write(&f, text(-1.0)).unwrap();
    let e = harness::scenario::load(&f, &[]).unwrap_err().to_string();
    assert!(e.contains("agents[0].train_episodes.mix[0].weight"), "{e}");
}
