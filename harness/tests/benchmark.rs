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
fn rrt_connect_plans_every_static_suite_episode_and_its_executed_paths_never_touch() {
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/benchmark/static.toml");
    let b = harness::bench::bench_rrt(&file).unwrap();
    assert_eq!(b.episodes, 200);
    assert!(b.found_rate >= 0.99, "{b:?}");
    assert_eq!(b.contacts, 0, "{b:?}");
    assert!(b.clean_successes >= 198, "{b:?}");
    // Seeded: the same episodes give the same outcome.
    let again = harness::bench::bench_rrt(&file).unwrap();
    assert_eq!(
        (again.plans, again.failures, again.clean_successes),
        (b.plans, b.failures, b.clean_successes)
    );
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
