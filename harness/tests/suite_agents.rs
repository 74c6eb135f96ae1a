//! Issue 18: the training change behind the benchmark suites' Agent#1. The committed avoider,
//! trained on standing obstacles only, is walked into by the zoo's person in most episodes;
//! trained on episodes with the walking person it keeps clear (`reports/suite-agents/`). This
//! guards that change at a budget a test can pay, with the control that fails without it: the
//! same learner, budget and episode filter on the standing cuboid. And the change behind the
//! sensor head's Agent#1: the head read as the arm's distance (`head_distance = "arm"`), with the
//! paper's reading (the smallest range) as the control.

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

#[test]
fn an_avoider_trained_on_the_walking_person_keeps_clear_of_it_and_one_trained_on_a_standing_box_does_not(
) {
    let stats = sweep("scenarios/experiments/walking-learning.toml");
    let contacts = |c: &str| {
        let g = stats
            .iter()
            .find(|g| g.key.controller == c)
            .unwrap_or_else(|| panic!("no {c} in the summary"));
        (g.collisions, g.episodes)
    };
    let walk = contacts("two_agent:avoid_walk,reach");
    let control = contacts("two_agent:avoid_static,reach");
    eprintln!("contacts: walking-trained {walk:?}, standing-box-trained {control:?}");
    assert!(
        walk.0 * 100 <= walk.1 * THRESHOLD_WALK,
        "trained on the walking person: {walk:?}"
    );
    assert!(
        control.0 * 100 >= control.1 * THRESHOLD_CONTROL,
        "the control kept clear too: {control:?} (the test separates nothing)"
    );
}

// Measured (scenarios/experiments/walking-learning.toml, 2026-12-17): 1 of 100 with the walking
// person in training, 15 of 100 without; the committed avoider (5 × 10⁴ steps on the cuboid)
// touches in 68. The bounds leave room for another CPU's floating-point path.

/// The most contacts (% of episodes) the walking-trained avoider may have.
const THRESHOLD_WALK: usize = 6;
/// The fewest contacts (% of episodes) the control must have.
const THRESHOLD_CONTROL: usize = 10;

#[test]
fn an_avoider_observing_the_head_as_the_arms_distance_arrives_and_one_observing_the_range_does_not()
{
    let stats = sweep("scenarios/experiments/head-arm-learning.toml");
    let clean = |cell: &str| {
        let g = stats
            .iter()
            .find(|g| g.key.cell == cell)
            .unwrap_or_else(|| panic!("no {cell} in the summary"));
        let clean = g.clean_success_rate.expect("episodes have an outcome");
        (100.0 * clean, g.collisions)
    };
    let arm = clean("cell-0");
    let range = clean("cell-1");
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
