//! Issue 18: the training change behind the benchmark suites' Agent#1. The committed avoider,
//! trained on standing obstacles only, is walked into by the zoo's person in most episodes;
//! trained on episodes with the walking person it keeps clear (`reports/suite-agents/`). This
//! guards that change at a budget a test can pay, with the control that fails without it: the
//! same learner, budget and episode filter on the standing cuboid.

mod common;
use common::harness;

#[test]
fn an_avoider_trained_on_the_walking_person_keeps_clear_of_it_and_one_trained_on_a_standing_box_does_not(
) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().to_str().unwrap();
    let (code, _, err) = harness(&[
        "sweep",
        "scenarios/experiments/walking-learning.toml",
        "--out",
        out,
        "--name",
        "w",
        "--no-figures",
    ]);
    assert_eq!(code, 0, "{err}");
    let stats = harness::report::summarize(&tmp.path().join("w")).unwrap();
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
