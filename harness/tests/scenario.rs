//! Scenario resolution: `extends`, overrides and their precedence, sweep-cell expansion.

mod common;
use common::tmpdir as tmp;
use harness::runner::cells;
use harness::scenario::{self, parse_value, EnsembleVote};

const BASE: &str = r#"
[env.control]
max_step_m = 0.03
control_dt_s = 0.1
"#;

const CHILD: &str = r#"
schema = 1
extends = "base.toml"
[env.control]
max_step_m = 0.04
[testset]
generate = { n = 3, seed = 1 }
[[agents]]
name = "a"
env = { reward = { kind = "dtr" } }
train = { total_steps = 10 }
[eval]
controllers = ["straight_line", "agent:a"]
[sweep]
seeds = [1, 2, 3]
grid = { "env.control.max_step_m" = [0.01, 0.02], "env.episode.p_obs" = [0.5, 0.6, 0.7] }
zip = { budget = { "agents.a.train.total_steps" = [10, 20], "agents.a.train.learning_starts" = [1, 2] } }
"#;

/// Writes the pair into a directory of its own (tests run in parallel).
fn files(name: &str) -> std::path::PathBuf {
    let d = tmp(name);
    std::fs::write(d.join("base.toml"), BASE).unwrap();
    std::fs::write(d.join("child.toml"), CHILD).unwrap();
    d.join("child.toml")
}

/// `file` loaded with the overrides `over` (`-s key=value` pairs).
fn load_with(
    file: &std::path::Path,
    over: &[(&str, &str)],
) -> Result<scenario::Scenario, scenario::ScenarioError> {
    let o: Vec<_> = over
        .iter()
        .map(|(k, v)| (k.to_string(), parse_value(v)))
        .collect();
    scenario::load(file, &o)
}

#[test]
fn extends_then_file_then_overrides_then_cells_take_precedence_in_that_order() {
    let f = files("precedence");
    let sc = scenario::load(&f, &[]).unwrap();
    assert_eq!(sc.env.control.max_step_m, 0.04, "the file beats its base");
    assert_eq!(
        sc.env.control.control_dt_s, 0.1,
        "the base fills what the file leaves out"
    );
    assert_eq!(
        sc.env.episode.p_obs, 0.9,
        "untouched fields keep the paper default"
    );
    let o = vec![("env.control.max_step_m".to_string(), parse_value("0.045"))];
    assert_eq!(
        scenario::load(&f, &o).unwrap().env.control.max_step_m,
        0.045,
        "-s beats the file"
    );
    // A cell assignment is applied after the overrides (the runner appends it).
    let mut both = o.clone();
    both.push(("env.control.max_step_m".into(), parse_value("0.02")));
    assert_eq!(
        scenario::load(&f, &both).unwrap().env.control.max_step_m,
        0.02
    );
}

#[test]
fn agent_env_is_merged_onto_the_scenario_env_and_agents_are_addressed_by_name() {
    let f = files("agents");
    let o = vec![("agents.a.train.total_steps".to_string(), parse_value("77"))];
    let sc = scenario::load(&f, &o).unwrap();
    let a = &sc.agents[0];
    assert_eq!(a.train.total_steps, 77);
    assert_eq!(a.env.reward.kind, harness::config::RewardKind::Dtr);
    assert_eq!(a.env.control.max_step_m, 0.04, "inherits the scenario env");
    let bad = vec![(
        "agents.nobody.train.total_steps".to_string(),
        parse_value("1"),
    )];
    let e = scenario::load(&f, &bad).unwrap_err();
    assert!(e.to_string().contains("agents.nobody"), "{e}");
}

#[test]
fn grid_is_cartesian_and_zip_moves_its_paths_together() {
    let sc = scenario::load(&files("cells"), &[]).unwrap();
    let c = cells(&sc);
    assert_eq!(c.len(), 2 * 3 * 2, "grid 2 × 3, zip of 2");
    for cell in &c {
        let get = |k: &str| {
            cell.assignments
                .iter()
                .find(|(p, _)| p == k)
                .map(|(_, v)| v.as_integer().unwrap())
        };
        let (steps, starts) = (
            get("agents.a.train.total_steps").unwrap(),
            get("agents.a.train.learning_starts").unwrap(),
        );
        assert_eq!(
            steps / 10,
            starts,
            "zip pairs (10, 1) and (20, 2), never mixed"
        );
    }
    let labels: std::collections::BTreeSet<_> = c.iter().map(|x| x.label.clone()).collect();
    assert_eq!(labels.len(), c.len(), "every cell is distinct");
}

#[test]
fn errors_name_file_line_and_field() {
    let d = tmp("err");
    std::fs::write(d.join("base.toml"), BASE).unwrap();
    std::fs::write(
        d.join("x.toml"),
        CHILD.replace("max_step_m = 0.04", "max_stepp_m = 0.04"),
    )
    .unwrap();
    let e = scenario::load(&d.join("x.toml"), &[]).unwrap_err();
    assert!(e.file.ends_with("x.toml"));
    assert_eq!(e.line.map(|l| l.0), Some(5), "{e}");
    assert!(e.field.contains("max_stepp_m"), "{e}");
    std::fs::write(d.join("y.toml"), CHILD.replace("seed = 1 }", "seed = -1 }")).unwrap();
    let e = scenario::load(&d.join("y.toml"), &[]).unwrap_err();
    assert!(e.to_string().contains("y.toml:"), "{e}");
}

#[test]
fn shield_settings_and_shielded_controllers_are_validated_naming_the_field() {
    let d = files("shield");
    let load = |over: &[(&str, &str)]| load_with(&d, over);
    let shielded = r#"["shielded:agent:a"]"#;
    let e = load(&[("eval.controllers", shielded)]).unwrap_err();
    assert_eq!(e.field, "eval.controllers[0]", "{e}");
    assert!(e.to_string().contains("obstacle_vector"), "{e}");
    let vec_on = ("env.observation.obstacle_vector", "true");
    let ok = load(&[("eval.controllers", shielded), vec_on]).unwrap();
    assert_eq!(ok.shield, harness::control::shield::ShieldConfig::default());
    for (field, bad) in [
        ("shield.gain", "0.0"),
        ("shield.gain", "1.5"),
        ("shield.margin_m", "-0.01"),
        ("shield.lag_steps", "-1.0"),
    ] {
        let e = load(&[("eval.controllers", shielded), vec_on, (field, bad)]).unwrap_err();
        assert_eq!(e.field, field, "{e}");
    }
    let e = load(&[("shield.margins_m", "0.1")]).unwrap_err();
    assert!(e.field.contains("margins_m"), "{e}");
}

#[test]
fn decision_settings_are_validated_naming_the_field_and_the_stall_release_is_off_unless_set() {
    let d = files("decision");
    let load = |over: &[(&str, &str)]| load_with(&d, over);
    for (field, bad) in [
        ("decision.threshold", "0.0"),
        ("decision.release_below", "-0.1"),
        ("decision.hysteresis", "-0.1"),
        ("decision.stall_progress", "-0.01"),
        ("decision.stall_within", "-0.2"),
    ] {
        let e = load(&[(field, bad)]).unwrap_err();
        assert_eq!(e.field, field, "{e}");
    }
    let e = load(&[("decision.stall_steps", "-3")]).unwrap_err();
    assert!(e.field.contains("stall_steps"), "{e}");
    let off = load(&[]).unwrap().decision;
    assert_eq!(off.stall_steps, 0, "the paper's block has no stall release");
    let frozen = toml::to_string(&off).unwrap();
    assert!(
        !frozen.contains("stall"),
        "frozen configurations unchanged while off: {frozen}"
    );
    let on = load(&[
        ("decision.stall_steps", "10"),
        ("decision.stall_progress", "0.01"),
    ])
    .unwrap();
    assert_eq!(
        (on.decision.stall_steps, on.decision.stall_progress),
        (10, 0.01)
    );
}

#[test]
fn a_warm_start_must_name_an_existing_file_and_an_agent_that_is_trained() {
    let f = files("warm");
    let load = |over: &[(&str, &str)]| load_with(&f, over);
    let e = load(&[("agents.a.warm_start", r#""missing.safetensors""#)]).unwrap_err();
    assert_eq!(e.field, "agents[0].warm_start", "{e}");
    assert!(e.to_string().contains("missing.safetensors"), "{e}");
    std::fs::write(f.with_file_name("w.safetensors"), b"x").unwrap();
    let ok = load(&[("agents.a.warm_start", r#""w.safetensors""#)]).unwrap();
    let agent = &ok.agents[0];
    assert_eq!(
        agent.warm_start_file(&f),
        Some(f.with_file_name("w.safetensors")),
        "resolved against the scenario file"
    );
    assert!(agent.is_trained(), "a warm start is still trained");
    let e = load(&[
        ("agents.a.warm_start", r#""w.safetensors""#),
        ("agents.a.checkpoint", r#""w.safetensors""#),
    ])
    .unwrap_err();
    assert_eq!(e.field, "agents[0].warm_start", "{e}");
}

#[test]
fn a_learning_rate_share_outside_0_1_is_refused_naming_the_agent_s_field() {
    let f = files("lr-share");
    assert!(load_with(&f, &[("agents.a.train.lr_final_share", "0.0")]).is_ok());
    for bad in ["1.5", "-0.1"] {
        let e = load_with(&f, &[("agents.a.train.lr_final_share", bad)]).unwrap_err();
        assert!(
            e.field.contains("agents[0].train.lr_final_share"),
            "{bad}: {e}"
        );
    }
}

/// The scenario file of `files(tag)` with two files beside it, `c.safetensors` and
/// `m.safetensors`, for fields that only check that a checkpoint exists.
fn with_two_checkpoints(tag: &str) -> std::path::PathBuf {
    let f = files(tag);
    std::fs::write(f.with_file_name("c.safetensors"), b"x").unwrap();
    std::fs::write(f.with_file_name("m.safetensors"), b"x").unwrap();
    f
}

#[test]
fn an_ensemble_needs_a_checkpoint_beside_it_and_names_the_member_that_is_missing() {
    let f = with_two_checkpoints("ensemble");
    let load = |over: &[(&str, &str)]| load_with(&f, over);
    let ok = load(&[
        ("agents.a.checkpoint", r#""c.safetensors""#),
        ("agents.a.ensemble", r#"["m.safetensors"]"#),
    ])
    .unwrap();
    assert_eq!(
        ok.agents[0].ensemble_files(&f),
        vec![f.with_file_name("m.safetensors")],
        "resolved against the scenario file"
    );
    let e = load(&[("agents.a.ensemble", r#"["m.safetensors"]"#)]).unwrap_err();
    assert_eq!(e.field, "agents[0].ensemble", "{e}");
    let e = load(&[
        ("agents.a.checkpoint", r#""c.safetensors""#),
        (
            "agents.a.ensemble",
            r#"["m.safetensors", "gone.safetensors"]"#,
        ),
    ])
    .unwrap_err();
    assert_eq!(e.field, "agents[0].ensemble[1]", "{e}");
    assert!(e.to_string().contains("gone.safetensors"), "{e}");
}

#[test]
fn a_critic_vote_needs_an_ensemble_and_one_of_the_named_rules() {
    let f = with_two_checkpoints("vote");
    let load = |over: &[(&str, &str)]| load_with(&f, over);
    let ok = load(&[
        ("agents.a.checkpoint", r#""c.safetensors""#),
        ("agents.a.ensemble", r#"["m.safetensors"]"#),
        ("agents.a.ensemble_vote", r#""critics_min""#),
    ])
    .unwrap();
    assert_eq!(ok.agents[0].ensemble_vote, EnsembleVote::CriticsMin);
    let e = load(&[
        ("agents.a.checkpoint", r#""c.safetensors""#),
        ("agents.a.ensemble_vote", r#""critics_mean""#),
    ])
    .unwrap_err();
    assert_eq!(e.field, "agents[0].ensemble_vote", "{e}");
    let e = load(&[
        ("agents.a.checkpoint", r#""c.safetensors""#),
        ("agents.a.ensemble", r#"["m.safetensors"]"#),
        ("agents.a.ensemble_vote", r#""median""#),
    ])
    .unwrap_err();
    assert!(e.to_string().contains("ensemble_vote"), "{e}");
    let e = load(&[
        ("agents.a.checkpoint", r#""c.safetensors""#),
        ("agents.a.ensemble", r#"["m.safetensors"]"#),
        ("agents.a.ensemble_vote_margin", "0.1"),
    ])
    .unwrap_err();
    assert_eq!(
        e.field, "agents[0].ensemble_vote_margin",
        "a margin for the mean {e}"
    );
}

const NAMED_BASE: &str = r#"
[env.control]
max_step_m = 0.03
[[agents]]
name = "a"
env = { reward = { kind = "dtr" } }
train = { total_steps = 10 }
[presets.fast]
env.control.max_step_m = 0.05
agents.a.train.total_steps = 30
[[cells]]
name = "slow"
about = "the base's step"
[[cells]]
name = "fast"
use = ["fast"]
"#;

const NAMED_CHILD: &str = r#"
schema = 1
extends = "base.toml"
[testset]
generate = { n = 3, seed = 1 }
[eval]
controllers = ["straight_line", "agent:a"]
[[cells]]
name = "fast"
agents.a.train.total_steps = 40
[[cells]]
name = "dense"
env.episode = { p_obs = 0.25 }
"#;

fn named_files(name: &str, child: &str) -> std::path::PathBuf {
    let d = tmp(name);
    std::fs::write(d.join("base.toml"), NAMED_BASE).unwrap();
    std::fs::write(d.join("child.toml"), child).unwrap();
    d.join("child.toml")
}

#[test]
fn named_cells_merge_by_name_through_extends_and_apply_presets_under_their_own_settings() {
    let f = named_files("named", NAMED_CHILD);
    let sc = scenario::load(&f, &[]).unwrap();
    let c = cells(&sc);
    let ids: Vec<&str> = c.iter().map(|x| x.id.as_str()).collect();
    assert_eq!(
        ids,
        ["slow", "fast", "dense"],
        "the base's cells first, a new one appended"
    );
    assert_eq!(c[1].label, "fast");
    assert_eq!(c[0].about, "the base's step");
    assert!(
        c.iter().all(|x| x.axes.is_empty()),
        "named cells are no sweep axis"
    );
    let streams: Vec<String> = c.iter().map(|x| x.stream()).collect();
    assert_eq!(
        streams,
        ["cell-0", "cell-1", "cell-2"],
        "draws keyed by position"
    );
    let resolved = |cell: &harness::runner::Cell| scenario::load(&f, &cell.assignments).unwrap();
    let fast = resolved(&c[1]);
    assert_eq!(fast.env.control.max_step_m, 0.05, "the preset applies");
    assert_eq!(
        fast.agents[0].train.total_steps, 40,
        "the child's setting of the same cell wins over the preset"
    );
    let slow = resolved(&c[0]);
    assert_eq!(slow.env.control.max_step_m, 0.03);
    assert_eq!(slow.agents[0].train.total_steps, 10);
    assert_eq!(resolved(&c[2]).env.episode.p_obs, 0.25);
}

#[test]
fn named_cells_times_a_grid_carry_name_and_index_and_only_the_grid_is_an_axis() {
    let child = NAMED_CHILD.replace(
        "[eval]",
        "[sweep]\ngrid = { \"env.control.control_dt_s\" = [0.1, 0.2] }\n[eval]",
    );
    let f = named_files("named-grid", &child);
    let c = cells(&scenario::load(&f, &[]).unwrap());
    let ids: Vec<&str> = c.iter().map(|x| x.id.as_str()).collect();
    assert_eq!(
        ids,
        ["slow-0", "slow-1", "fast-0", "fast-1", "dense-0", "dense-1"]
    );
    assert_eq!(c[3].label, "fast env.control.control_dt_s=0.2");
    assert_eq!(c[3].axes, ["env.control.control_dt_s"]);
}

#[test]
fn a_cell_that_uses_an_unknown_preset_or_repeats_a_name_is_refused_naming_the_field() {
    let f = named_files(
        "named-bad-preset",
        &NAMED_CHILD.replace("name = \"dense\"", "name = \"dense\"\nuse = [\"turbo\"]"),
    );
    let e = scenario::load(&f, &[]).unwrap_err().to_string();
    assert!(
        e.contains("cells.dense.use") && e.contains("\"turbo\"") && e.contains("fast"),
        "{e}"
    );
    let d = tmp("named-twice");
    std::fs::write(
        d.join("s.toml"),
        "schema = 1\n[testset]\ngenerate = { n = 1, seed = 1 }\n\
         [[cells]]\nname = \"x\"\n[[cells]]\nname = \"x\"\n",
    )
    .unwrap();
    let e = scenario::load(&d.join("s.toml"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("cells[1].name") && e.contains("twice"), "{e}");
}
