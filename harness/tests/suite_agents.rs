//! Issue 18: the training change behind the benchmark suites' Agent#1. The committed avoider,
//! trained on standing obstacles only, is walked into by the zoo's person in most episodes;
//! trained on episodes with the walking person it keeps clear (`reports/suite-agents/`). This
//! guards that change at a budget a test can pay, with the control that fails without it: the
//! same learner, budget and episode filter on the standing cuboid. And the change behind the
//! sensor head's Agent#1: the head read as the arm's distance (`head_distance = "arm"`), with the
//! paper's reading (the smallest range) as the control. And the suites' Agent#2, chosen for
//! settling at goals beside an obstacle, against the committed Agent#2 that circles them. And the
//! observation change behind the suites' ground-truth Agent#1 (the obstacle's extent, and the
//! approach speed): an agent trained without them drives the same beside one that reads them.
//! And its training change: R_obs charged on the clearance an approaching obstacle leaves a
//! moment later, with the margin charged on the clearance now as the control. And the host change
//! behind the head's cell: the points the head saw in the last 0.3 s kept (`head_memory_s`),
//! against this frame's points only. And the decision rule behind the benchmark's block: a stalled
//! Agent#1 near the goal handed to Agent#2 (`decision.stall_within`), against the block without it.
//! And the head layout behind the benchmark's cell 3: a second ring tilted towards the tool,
//! against the radial ring alone, and a third tilted away from it, against the first two. And the
//! head's Agent#1 of the benchmark's cell 4: its seeds as one ensemble, against each seed alone.

mod common;
use common::harness;
use harness::results::summary::GroupStats;

/// Trains and evaluates `scenario` in a fresh directory; the run's statistics.
fn sweep(scenario: &str) -> Vec<GroupStats> {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let (code, _, err) = harness(&[
        "sweep",
        scenario,
        "--out",
        out,
        "--name",
        "s",
        "--no-figures",
    ]);
    assert_eq!(code, 0, "{err}");
    harness::report::summarize(&tmp.path().join("s")).unwrap()
}

/// Evaluates `controller` alone on the validation draw `draw` (`scenarios/validation/<draw>.toml`)
/// with the obstacle only, the cells given by `zip` and further overrides `extras`, into
/// `out/name`; the CLI's exit code, stdout and stderr.
fn eval_validation(
    out: &std::path::Path,
    name: &str,
    draw: &str,
    controller: &str,
    zip: &str,
    extras: &[&str],
) -> (i32, String, String) {
    let scenario = format!("scenarios/validation/{draw}.toml");
    let controllers = format!(r#"eval.controllers=["{controller}"]"#);
    let zip = format!("sweep.zip.source={zip}");
    let out = out.to_str().unwrap();
    let mut args = vec![
        "eval",
        &scenario,
        "--out",
        out,
        "--name",
        name,
        "--no-figures",
        "-s",
        "regress=[]",
        "-s",
        &controllers,
        "-s",
        "eval.without_obstacle=false",
        // The scenario's named cells give way to the one cell the zip describes.
        "-s",
        "cells=[]",
        "-s",
        &zip,
    ];
    for e in extras {
        args.extend(["-s", *e]);
    }
    harness(&args)
}

/// The committed head agent (`avoid-suite-head-arm`, the head read as the arm's distance) on
/// the 500 episodes of the large validation draw `draw` (`zoo-random-large`, `zoo-human-large`)
/// with the overrides `extras`; the run's statistics.
fn eval_head_on_large_draw(
    out: &std::path::Path,
    name: &str,
    draw: &str,
    extras: &[&str],
) -> Vec<GroupStats> {
    let (code, _, err) = eval_validation(
        out,
        name,
        draw,
        "two_agent:avoid_suite,reach_suite",
        r#"{"env.observation.d_obs_source"=["sensor_head"],"env.observation.head_distance"=["arm"],"agents.avoid_suite.checkpoint"=["../../agents/pretrained/avoid-suite-head-arm.safetensors"]}"#,
        extras,
    );
    assert_eq!(code, 0, "{name}: {err}");
    harness::report::summarize(&out.join(name)).unwrap()
}

/// The committed head agent with the host's 0.3 s memory and the head's further `rings` (a TOML
/// array) on the 500 episodes of the large validation draw `draw`; its contacts and episodes.
fn head_contacts_with_rings(
    out: &std::path::Path,
    name: &str,
    draw: &str,
    rings: &str,
) -> (usize, usize) {
    let rings = format!("env.sensor_head.rings={rings}");
    let s = eval_head_on_large_draw(
        out,
        name,
        draw,
        &["env.observation.head_memory_s=0.3", &rings],
    );
    assert_eq!(s.len(), 1);
    (s[0].collisions, s[0].episodes)
}

/// Asserts that the learned system touches in at most its bound (‰ of its episodes) and the
/// control in at least its bound, so the change, not the test's setting, keeps the arm clear.
fn assert_separates(stats: &[GroupStats], learned: (&str, usize), control: (&str, usize)) {
    let contacts = |c: &str| {
        let g = stats
            .iter()
            .find(|g| g.key.controller == c)
            .unwrap_or_else(|| panic!("no {c} in the summary"));
        (g.collisions, g.episodes)
    };
    let (l, c) = (contacts(learned.0), contacts(control.0));
    eprintln!("contacts: {} {l:?}, control {} {c:?}", learned.0, control.0);
    assert!(l.0 * 1000 <= l.1 * learned.1, "{}: {l:?}", learned.0);
    assert!(
        c.0 * 1000 >= c.1 * control.1,
        "the control {} kept clear too: {c:?} (the test separates nothing)",
        control.0
    );
}

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn an_avoider_trained_on_the_walking_person_keeps_clear_of_it_and_one_trained_on_a_standing_box_does_not(
) {
    let stats = sweep("scenarios/experiments/walking-learning.toml");
    assert_separates(
        &stats,
        ("two_agent:avoid_walk,reach", THRESHOLD_WALK_PERMILLE),
        ("two_agent:avoid_static,reach", THRESHOLD_CONTROL_PERMILLE),
    );
}

// Measured (scenarios/experiments/walking-learning.toml, 2026-12-17): 1 of 100 with the walking
// person in training, 15 of 100 without; the committed avoider (5 × 10⁴ steps on the cuboid)
// touches in 68. The bounds leave room for another CPU's floating-point path.

/// The most contacts (‰ of episodes) the walking-trained avoider may have.
const THRESHOLD_WALK_PERMILLE: usize = 60;
/// The fewest contacts (‰ of episodes) the control must have.
const THRESHOLD_CONTROL_PERMILLE: usize = 100;

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn an_avoider_observing_the_head_as_the_arms_distance_arrives_and_one_observing_the_range_does_not()
{
    let stats = sweep("scenarios/experiments/head-arm-learning.toml");
    let clean = |cell: &str| {
        let g = stats
            .iter()
            .find(|g| g.key.cell == cell)
            .unwrap_or_else(|| panic!("no {cell} in the summary"));
        let clean = g.success_rate.expect("episodes have an outcome");
        (100.0 * clean, g.collisions)
    };
    let arm = clean("head-arm");
    let range = clean("head-range");
    eprintln!("clean success %, contacts: arm distance {arm:?}, smallest range {range:?}");
    assert!(
        arm.0 >= THRESHOLD_CLEAN_ARM,
        "observing the arm's distance: {arm:?}"
    );
    assert!(
        range.0 <= THRESHOLD_CLEAN_RANGE,
        "the control arrived too: {range:?} (the test separates nothing)"
    );
}

// Measured (scenarios/experiments/head-arm-learning.toml, 2026-12-17): clean success 64 % and 6
// contacts observing the arm's distance, 0 % and 55 contacts observing the range. At this
// budget the gap depends on the seed: the same file under another name (other derived seeds)
// gave 78 % / 21 against 58 % / 24. The bounds hold for the committed seeds with room for
// another CPU's floating-point path.

/// The lowest clean success (%) the arm-distance avoider may have.
const THRESHOLD_CLEAN_ARM: f64 = 50.0;
/// The highest clean success (%) the control may have.
const THRESHOLD_CLEAN_RANGE: f64 = 35.0;

/// Episodes per controller whose last ten steps circle the goal: Agent#2 acting, the TCP within
/// 30 mm of the goal and moving more than 5 mm a step on average (a settled Agent#2 moves well
/// under 1 mm).
fn circling(run: &std::path::Path) -> std::collections::BTreeMap<String, (usize, usize)> {
    use harness::report::read::{dirs_with, read_job};
    let mut out = std::collections::BTreeMap::<String, (usize, usize)>::new();
    for dir in dirs_with(run, "steps.parquet").unwrap() {
        let job = read_job(&dir).unwrap();
        for ep in &job.episodes {
            let steps: Vec<_> = job
                .steps
                .iter()
                .filter(|s| s.controller == ep.controller && s.episode == ep.episode)
                .collect();
            let last = &steps[steps.len().saturating_sub(11)..];
            let dist = |a: [f64; 3], b: [f64; 3]| {
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            };
            let moved: f64 = last
                .windows(2)
                .map(|w| dist(w[1].tcp_m, w[0].tcp_m))
                .sum::<f64>()
                / (last.len().max(2) - 1) as f64;
            let near = last.iter().all(|s| dist(s.tcp_m, ep.goal_m) < 0.03);
            let agent2 = last.iter().all(|s| s.acting == 2);
            let entry = out.entry(ep.controller.clone()).or_default();
            entry.0 += usize::from(near && agent2 && moved > 0.005);
            entry.1 += 1;
        }
    }
    out
}

/// Issue 18, experiment 11: the suites' Agent#2 (the committed Agent#2's recipe trained again and
/// chosen on the validation draws) settles at goals that lie beside an obstacle, where the
/// committed Agent#2 circles them in a period-2 cycle of 10–25 mm steps. Guards the committed
/// checkpoint choice, with the committed Agent#2 as the control that fails.
#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn the_suites_agent2_settles_at_goals_beside_an_obstacle_where_the_committed_one_circles() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let mut args = vec!["eval"];
    let draws = [
        "scenarios/validation/static.toml",
        "scenarios/validation/sudden.toml",
        "scenarios/validation/zoo-cylinder.toml",
        "scenarios/validation/zoo-random.toml",
        "scenarios/validation/zoo-two.toml",
        "scenarios/validation/zoo-human.toml",
    ];
    args.extend(draws);
    args.extend([
        "--out",
        out,
        "--name",
        "c",
        "--no-figures",
        "-s",
        "regress=[]",
        "-s",
        r#"eval.controllers=["two_agent:avoid_suite,reach_suite","two_agent:avoid_suite,reach"]"#,
        "-s",
        "eval.without_obstacle=false",
        "-s",
        "eval.record_steps=true",
        "-s",
        "cells=[]",
        "-s",
        r#"sweep.zip.source={"env.observation.d_obs_source"=["ground_truth"]}"#,
    ]);
    let (code, _, err) = harness(&args);
    assert_eq!(code, 0, "{err}");
    let counts = circling(&tmp.path().join("c"));
    eprintln!("episodes circling the goal: {counts:?}");
    // The validation draws inherit the suites' `[systems]`: the suite system is `suite-system`.
    let suite = counts["suite-system"];
    let committed = counts["two_agent:avoid_suite,reach"];
    assert_eq!(suite.1, 600, "six validation draws of 100");
    assert!(suite.0 <= CIRCLING_SUITE, "the suites' Agent#2: {suite:?}");
    assert!(
        committed.0 >= CIRCLING_COMMITTED,
        "the committed Agent#2 settled too: {committed:?} (the test separates nothing)"
    );
}

// Measured (2026-12-18, the six validation draws, ground truth, the suites' Agent#1): the
// suites' Agent#2 circles in 0 of 600 episodes, the committed one in 16; the suites' Agent#2's
// other training seeds in 1, 0, 1 and 34: a property of the seed, which the validation draws
// selected, not of the recipe. With the Agent#1 that observes the obstacle's extent
// (experiment 13, the scenarios' `avoid_suite` since 2026-12-20): 0 and 17.

/// The most circling episodes (of 600) the suites' Agent#2 may have.
const CIRCLING_SUITE: usize = 3;
/// The fewest circling episodes (of 600) the committed Agent#2 must have.
const CIRCLING_COMMITTED: usize = 8;

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn an_avoider_charged_on_the_clearance_ahead_keeps_clear_of_the_walking_person_and_one_charged_on_the_clearance_now_does_not(
) {
    let stats = sweep("scenarios/experiments/lead-learning.toml");
    assert_separates(
        &stats,
        ("two_agent:avoid_lead,reach", THRESHOLD_LEAD_PERMILLE),
        ("two_agent:avoid_narrow,reach", THRESHOLD_NOW_PERMILLE),
    );
}

// Measured (scenarios/experiments/lead-learning.toml, two training seeds pooled, 2026-12-21):
// 0 of 200 with the look-ahead, 10 of 200 (8 and 2) without; seeds 2 and 3 gave 0 against 1,
// and without the approach speed observed the look-ahead separated nothing (the file's
// header). The bounds leave room for another CPU's floating-point path.

/// The most contacts (‰ of episodes) the look-ahead avoider may have.
const THRESHOLD_LEAD_PERMILLE: usize = 10;
/// The fewest contacts (‰ of episodes) the control must have.
const THRESHOLD_NOW_PERMILLE: usize = 25;

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn an_agent_trained_without_the_obstacle_extent_or_approach_drives_the_same_beside_one_that_reads_them(
) {
    let tmp = tempfile::tempdir().unwrap();
    let eval = |name: &str, extras: &[&str]| {
        eval_validation(
            tmp.path(),
            name,
            "static",
            "agent:reach_suite",
            r#"{"env.observation.d_obs_source"=["ground_truth"]}"#,
            extras,
        )
    };
    let off = [
        "env.observation.obstacle_extent=false",
        "env.observation.obstacle_approach=false",
    ];
    let (code, _, err) = eval("off", &off);
    assert_eq!(code, 0, "{err}");
    let off = common::episodes(&tmp.path().join("off"));
    assert_eq!(off.len(), 1);
    for (name, extent, approach) in [
        ("extent", true, false),
        ("approach", false, true),
        ("both", true, true),
    ] {
        let e = format!("env.observation.obstacle_extent={extent}");
        let a = format!("env.observation.obstacle_approach={approach}");
        let (code, _, err) = eval(name, &[&e, &a]);
        assert_eq!(code, 0, "{name}: {err}");
        let on = common::episodes(&tmp.path().join(name));
        assert_eq!(off, on, "Agent#2 reads the observation without the {name}");
    }
    // Control: any other extra is not stripped; the actor's input count is refused by name.
    let (code, _, err) = eval(
        "gradient",
        &[
            "env.observation.obstacle_extent=false",
            "env.observation.clearance_gradient=true",
        ],
    );
    assert_ne!(code, 0);
    assert!(err.contains("takes 17 inputs"), "{err}");
}

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn the_head_remembering_what_it_saw_keeps_the_committed_head_agent_off_shapes_it_touches_without() {
    let tmp = tempfile::tempdir().unwrap();
    let eval = |name: &str, memory_s: &str| {
        let memory = format!("env.observation.head_memory_s={memory_s}");
        eval_head_on_large_draw(tmp.path(), name, "zoo-random-large", &[&memory])
    };
    // Measured on these 500 episodes: 27 contacts with 0.3 s of memory, 57 without.
    let (with, without) = (eval("memory", "0.3"), eval("now", "0"));
    let contacts = |s: &[GroupStats]| (s[0].collisions, s[0].episodes);
    eprintln!(
        "contacts: 0.3 s memory {:?}, this frame only {:?}",
        contacts(&with),
        contacts(&without)
    );
    assert_eq!(with.len(), 1);
    assert!(contacts(&with).0 <= 35, "{:?}", contacts(&with));
    assert!(
        contacts(&without).0 >= 45,
        "without memory the head kept clear too: {:?} (the test separates nothing)",
        contacts(&without)
    );
}

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn a_stalled_avoider_near_the_goal_hands_over_and_arrives_where_the_block_without_the_release_parks(
) {
    let tmp = tempfile::tempdir().unwrap();
    // Stuck episodes (e > 50 mm) and contacts on the static and zoo-random validation draws (200
    // episodes), the benchmark's ground-truth system, with the block's stall release or without.
    let eval = |name: &str, steps: &str| {
        let steps = format!("decision.stall_steps={steps}");
        ["static", "zoo-random"]
            .iter()
            .map(|draw| {
                let name = format!("{name}-{draw}");
                let (code, _, err) = eval_validation(
                    tmp.path(),
                    &name,
                    draw,
                    "two_agent:avoid_suite,reach_suite",
                    r#"{"env.observation.d_obs_source"=["ground_truth"]}"#,
                    &[&steps],
                );
                assert_eq!(code, 0, "{name}: {err}");
                let s = harness::report::summarize(&tmp.path().join(&name)).unwrap();
                assert_eq!(s.len(), 1);
                let stuck = s[0].stuck_rate.unwrap() * s[0].episodes as f64;
                (stuck.round() as usize, s[0].collisions)
            })
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
    };
    // Measured: with the release 2 stuck (zoo-random 4 and 71 park 0.58 and 0.67 m away, in
    // front of the obstacle), 0 contacts; without it 4 stuck (static 74 and zoo-random 0 also
    // park, past the obstacle, 0.12 and 0.17 m from the goal), 0 contacts.
    let (with, without) = (eval("release", "10"), eval("off", "0"));
    eprintln!("stuck, contacts: with the stall release {with:?}, without {without:?}");
    assert!(with.0 <= 2 && with.1 <= without.1, "{with:?}");
    assert!(
        without.0 >= 4,
        "without the release the avoider arrived too: {without:?} (the test separates nothing)"
    );
}

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn a_second_ring_tilted_towards_the_tool_keeps_the_head_agent_off_low_shapes_the_radial_ring_misses(
) {
    let tmp = tempfile::tempdir().unwrap();
    let eval = |name: &str, rings: &str| {
        head_contacts_with_rings(tmp.path(), name, "zoo-random-large", rings)
    };
    // Measured on these 500 episodes: 10 contacts with the tilted ring, 27 with the radial ring
    // alone (the tool coming down on the top of a shape lower than the wrist).
    let tilted = eval(
        "tilted",
        r#"[{link="tcp",count=10,radius_m=0.045,offset_m=-0.05,first_azimuth_deg=18,tilt_deg=60}]"#,
    );
    let radial = eval("radial", "[]");
    eprintln!("contacts: with the tilted ring {tilted:?}, the radial ring alone {radial:?}");
    assert!(tilted.0 <= 16, "{tilted:?}");
    assert!(
        radial.0 >= 22,
        "the radial ring alone kept clear too: {radial:?} (the test separates nothing)"
    );
}

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn a_third_ring_tilted_away_from_the_tool_keeps_the_head_agent_off_the_walking_persons_torso() {
    let tmp = tempfile::tempdir().unwrap();
    let down =
        r#"{link="tcp",count=10,radius_m=0.045,offset_m=-0.05,first_azimuth_deg=18,tilt_deg=60}"#;
    let up =
        r#"{link="tcp",count=10,radius_m=0.045,offset_m=-0.05,first_azimuth_deg=0,tilt_deg=-45}"#;
    let eval = |name: &str, rings: &str| {
        head_contacts_with_rings(tmp.path(), name, "zoo-human-large", rings)
    };
    // Measured on these 500 episodes: 3 contacts with the ring tilted away from the tool beside
    // the one tilted towards it, 14 with the latter alone (the person's torso above the wrist,
    // which rings at or below the wrist's plane look under).
    let three = eval("three", &format!("[{down},{up}]"));
    let two = eval("two", &format!("[{down}]"));
    eprintln!("contacts: three rings {three:?}, without the one tilted away {two:?}");
    assert!(three.0 <= 7, "{three:?}");
    assert!(
        two.0 >= 10,
        "without the ring tilted away the head kept clear too: {two:?} (the test separates nothing)"
    );
}

#[test]
#[ignore = "slow tier (trains agents, ~3 min): cargo test --release --workspace -- --include-ignored; CI runs it"]
fn an_ensemble_of_head_agent_seeds_touches_the_walking_person_less_than_each_of_its_members() {
    let tmp = tempfile::tempdir().unwrap();
    let seed = |k: usize| {
        format!("../../agents/pretrained/suite-seeds/avoid-suite-head-arm-seed{k}.safetensors")
    };
    let rings = r#"env.sensor_head.rings=[{link="tcp",count=10,radius_m=0.045,offset_m=-0.05,first_azimuth_deg=18,tilt_deg=60},{link="tcp",count=10,radius_m=0.045,offset_m=-0.05,first_azimuth_deg=0,tilt_deg=-45}]"#;
    // The benchmark's cell 3 head: the host's 0.3 s memory and the three rings.
    let eval = |name: &str, first: usize, members: &[usize]| {
        let zip = format!(
            r#"{{"env.observation.d_obs_source"=["sensor_head"],"env.observation.head_distance"=["arm"],"agents.avoid_suite.checkpoint"=["{}"]}}"#,
            seed(first)
        );
        let list: Vec<String> = members.iter().map(|&k| format!("{:?}", seed(k))).collect();
        let ensemble = format!("agents.avoid_suite.ensemble=[{}]", list.join(","));
        let (code, _, err) = eval_validation(
            tmp.path(),
            name,
            "zoo-human-large",
            "two_agent:avoid_suite,reach_suite",
            &zip,
            &["env.observation.head_memory_s=0.3", rings, &ensemble],
        );
        assert_eq!(code, 0, "{name}: {err}");
        let s = harness::report::summarize(&tmp.path().join(name)).unwrap();
        assert_eq!(s.len(), 1);
        s[0].collisions
    };
    // Measured on these 500 walking-person episodes: 19 contacts with seeds 0–2 as one
    // ensemble, 25, 39 and 78 with each alone (each seed's mistakes are its own).
    let together = eval("ensemble", 0, &[1, 2]);
    let alone: Vec<usize> = (0..3).map(|k| eval(&format!("seed{k}"), k, &[])).collect();
    eprintln!("contacts: seeds 0-2 as an ensemble {together}, each alone {alone:?}");
    assert!(together <= 22, "{together}");
    assert!(
        alone.iter().all(|&c| c >= 23),
        "a seed alone kept clear as well as the ensemble: {alone:?} (the test separates nothing)"
    );
}
