//! The job record (`job-train-<agent>.json`, `job-eval.json`): what a job is (scenario, cell
//! and its assignments, seed, kind), the hash of its resolved configuration, how it ended, the
//! regression rules its scenario declares, and where the binary came from. Resume, `check` and
//! the report read this file; none of them re-parses a scenario.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::io::{files_where, read_json, ResultsError};

/// How far a job got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Started and not (yet) finished; a record left in this state was interrupted.
    Running,
    /// Finished; its result files are complete.
    Done,
    /// Ended with an error (in `error`).
    Failed,
    /// A training job ended early by a tuner's pruner (`harness tune`): its progress and
    /// metrics files stop at the pruning step, it has no checkpoint, and its run's eval jobs
    /// were not run.
    Pruned,
}

/// One assignment of a sweep cell: a dotted scenario path and the TOML literal set there.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Assignment {
    /// Dotted field path (`agents.avoid.train.ddpg.gamma`).
    pub path: String,
    /// The value as a TOML literal (`0.98`, `"text"`, `[1, 2]`).
    pub value: String,
}

impl Assignment {
    /// The value without the quotes of a TOML string.
    pub fn plain_value(&self) -> &str {
        self.value.trim_matches('"')
    }
}

/// Whether a cell id is a `[[cells]]` name rather than the `cell-<index>` of an unnamed cell.
pub fn is_named_cell(id: &str) -> bool {
    !id.strip_prefix("cell-")
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

/// The grid/zip part of a cell label: all of an unnamed cell's `path=value,…`; of a named
/// cell's `name path=value,…` what follows the name (empty where it has no axes).
pub fn label_axes(label: &str) -> &str {
    match label.split_once(' ') {
        Some((name, rest)) if !name.contains('=') => rest,
        _ if !label.contains('=') => "",
        _ => label,
    }
}

/// Joins assignments into a cell label, `path=value,…`.
pub fn cell_label(assignments: &[Assignment]) -> String {
    assignments
        .iter()
        .map(|a| format!("{}={}", a.path, a.value))
        .collect::<Vec<_>>()
        .join(",")
}

/// Which way a regression rule counts as worse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Smaller is better (errors, collisions).
    LowerIsBetter,
    /// Larger is better (success rate).
    HigherIsBetter,
}

/// Allowed change before a rule fails: `|now − baseline| ≤ abs + rel · |baseline|` in the bad
/// direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Tolerance {
    /// Relative part (share of the baseline's magnitude).
    pub rel: f64,
    /// Absolute part (in the metric's unit).
    pub abs: f64,
}

/// A regression rule checked by `harness check`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegressRule {
    /// Controller the rule is about (as in `eval.controllers`).
    pub controller: String,
    /// Metric: one of [`METRICS`].
    pub metric: String,
    /// Statistic: one of [`STATS`].
    pub stat: String,
    /// Which way is better.
    pub direction: Direction,
    /// Allowed change.
    #[serde(default)]
    pub tolerance: Tolerance,
}

/// Metrics a regression rule may name (mm for lengths; shares for `success` — e < 10 mm and no
/// contact —, `reached` — e < 10 mm — and `collision`).
pub const METRICS: [&str; 8] = [
    "e_mm",
    "ex_mm",
    "ey_mm",
    "ez_mm",
    "success",
    "reached",
    "collision",
    "min_clearance_mm",
];
/// Statistics a regression rule may name.
pub const STATS: [&str; 4] = ["mean", "std", "max", "min"];

/// The job record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    /// How far the job got.
    pub status: JobState,
    /// Hash of the resolved configuration, seed and kind (16 hex digits).
    pub config_hash: String,
    /// Job description for logs (`<scenario>/<cell>/seed-<k> <kind>`).
    pub job: String,
    /// Scenario name.
    #[serde(default)]
    pub scenario: String,
    /// Cell id.
    #[serde(default)]
    pub cell: String,
    /// The cell's assignments, in application order.
    #[serde(default)]
    pub assignments: Vec<Assignment>,
    /// The field paths of `assignments` that are numeric sweep axes (grid and zip), the only
    /// ones a report plots metrics against. Absent in records written before named cells:
    /// every assignment is then an axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<Vec<String>>,
    /// What a named cell is (`[[cells]] about`); empty for an unnamed cell.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub cell_about: String,
    /// Seed.
    #[serde(default)]
    pub seed: u64,
    /// `train` or `eval`.
    #[serde(default)]
    pub kind: String,
    /// The scenario's regression rules (eval jobs).
    #[serde(default)]
    pub regress: Vec<RegressRule>,
    /// The pool the scenario's report joins (`report.pool`, eval jobs; absent for none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pool: Option<String>,
    /// The controller the report's headline shows for the scenario (`report.headline`, eval
    /// jobs; absent for the default choice).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub headline: Option<String>,
    /// The scenario's `[systems]` (name → controller spec; eval jobs): the legend of the names
    /// its results carry. Absent where it names none.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub systems: BTreeMap<String, String>,
    /// Where the binary came from.
    #[serde(flatten)]
    pub provenance: Provenance,
    /// Wall time of the job (s).
    pub wall_s: f64,
    /// Failure cause.
    #[serde(default)]
    pub error: Option<String>,
}

/// The build a result came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// Harness version (Cargo package version).
    pub harness_version: String,
    /// Git commit the binary was built from (`unknown` when it was built outside a repository).
    pub git_commit: String,
    /// Whether that working tree had uncommitted changes to tracked files.
    pub git_dirty: bool,
    /// `build` when commit and flag were embedded at build time, `cwd` when they were read
    /// from the working directory's repository at run time, `unknown` otherwise.
    #[serde(default)]
    pub git_source: String,
}

/// Every job record below a run directory, in walk order, with its path.
pub fn read_records(run_dir: &Path) -> Result<Vec<(PathBuf, JobRecord)>, ResultsError> {
    files_where(run_dir, &|n| n.starts_with("job-") && n.ends_with(".json"))?
        .into_iter()
        .map(|p| read_json(&p).map(|r| (p, r)))
        .collect()
}

/// The pool each scenario of a run directory's eval records joins (`report.pool`), by scenario
/// name; scenarios without one are left out.
pub fn pools_of_run(run_dir: &Path) -> Result<BTreeMap<String, String>, ResultsError> {
    Ok(read_records(run_dir)?
        .into_iter()
        .filter_map(|(_, r)| r.pool.map(|p| (r.scenario, p)))
        .collect())
}

/// The order in which a headline is chosen where a scenario names none: the first controller of
/// each of these kinds by spec prefix, a two-agent system before a shielded one before a
/// single agent.
pub const HEADLINE_KINDS: [&str; 3] = ["two_agent:", "shielded:two_agent:", "agent:"];

/// The one headline rule (the report's table, the sweep's status line and a scenario's default
/// all use it): among `controllers` (in their order), the one `named` (`report.headline`),
/// else the first of each [`HEADLINE_KINDS`] prefix in turn.
pub fn choose_headline<'a>(controllers: &[&'a str], named: Option<&str>) -> Option<&'a str> {
    if let Some(c) = named.and_then(|n| controllers.iter().find(|c| **c == n)) {
        return Some(c);
    }
    HEADLINE_KINDS
        .iter()
        .find_map(|p| controllers.iter().find(|c| c.starts_with(p)))
        .copied()
}

/// The controller each scenario of these records names for its report's headline
/// (`report.headline`), by scenario name, and for each pool (`pooled:<pool>`) the one its
/// first such scenario by name names.
pub fn headlines_of(records: &[JobRecord]) -> BTreeMap<String, String> {
    let mut named: Vec<(&str, Option<&str>, &str)> = records
        .iter()
        .filter_map(|r| {
            let h = r.headline.as_deref()?;
            Some((r.scenario.as_str(), r.pool.as_deref(), h))
        })
        .collect();
    named.sort();
    let mut out = BTreeMap::new();
    for (scenario, pool, controller) in named {
        if let Some(p) = pool {
            out.entry(format!("pooled:{p}"))
                .or_insert_with(|| controller.to_string());
        }
        out.entry(scenario.to_string())
            .or_insert_with(|| controller.to_string());
    }
    out
}

/// The systems the eval records name (`[systems]`): name → the specs it stands for (one, unless
/// two scenarios give one name different specs).
pub fn systems_of(records: &[JobRecord]) -> BTreeMap<String, std::collections::BTreeSet<String>> {
    let mut out = BTreeMap::<String, std::collections::BTreeSet<String>>::new();
    for r in records {
        for (name, spec) in &r.systems {
            out.entry(name.clone()).or_default().insert(spec.clone());
        }
    }
    out
}

/// The regression rules of every eval record below a run directory, deduplicated, in walk order.
pub fn rules_of_run(run_dir: &Path) -> Result<Vec<RegressRule>, ResultsError> {
    let mut rules: Vec<RegressRule> = Vec::new();
    for (_, r) in read_records(run_dir)? {
        for rule in r.regress {
            if !rules.contains(&rule) {
                rules.push(rule);
            }
        }
    }
    Ok(rules)
}

#[cfg(test)]
mod tests {
    use super::choose_headline;

    #[test]
    fn the_named_headline_wins_else_two_agent_before_shielded_before_one_agent() {
        let all = [
            "straight_line",
            "agent:reach",
            "shielded:two_agent:a,r",
            "two_agent:a,r",
        ];
        assert_eq!(choose_headline(&all, None), Some("two_agent:a,r"));
        assert_eq!(
            choose_headline(&all, Some("agent:reach")),
            Some("agent:reach")
        );
        assert_eq!(
            choose_headline(&all[..3], None),
            Some("shielded:two_agent:a,r")
        );
        assert_eq!(choose_headline(&all[..2], None), Some("agent:reach"));
        assert_eq!(choose_headline(&all[..1], None), None);
        // A scenario's named system label wins though it has no kind's prefix; a name that
        // is not among the controllers falls back to the rule.
        assert_eq!(
            choose_headline(&["suite", "agent:x"], Some("suite")),
            Some("suite")
        );
        assert_eq!(
            choose_headline(&["suite", "agent:x"], Some("gone")),
            Some("agent:x")
        );
    }
}

/// `robot.json` of an eval job: the arm as the job loaded it — its joints, the joints held off
/// the chain, and which link pairs the self-collision check covers and which it leaves out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotRecord {
    /// Robot name (the URDF's).
    pub robot: String,
    /// The chain's joints, base to tip (URDF names).
    pub joints: Vec<String>,
    /// Joints off the chain and the values they are held at (rad or m), mimic joints included.
    pub held_joints: BTreeMap<String, f64>,
    /// Collision shapes of the arm (a mesh's convex parts count one each).
    pub colliders: usize,
    /// Link pairs checked for self-collision.
    pub self_collision_checked: Vec<[String; 2]>,
    /// Link pairs left out of the check, and why (`adjacent`: rigidly joined or one joint
    /// apart; `touching_at_home`: touching in the home pose).
    pub self_collision_unchecked: Vec<UncheckedPair>,
}

/// A link pair the self-collision check leaves out.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UncheckedPair {
    /// The two URDF link names.
    pub links: [String; 2],
    /// `adjacent` or `touching_at_home`.
    pub reason: String,
}
