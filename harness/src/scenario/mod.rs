//! Scenario files: the declarative description of an experiment (TOML, `schema = 1`).
//!
//! Resolution order (later wins): the `extends` chain (base first), the file itself, then
//! command-line overrides `-s key.path=value`, then the sweep cell's grid/zip assignments.
//! Each agent's `env` table is merged onto the scenario's `env` to give that agent's training
//! environment. Unknown fields and wrong types are rejected with file, line and column; values
//! are validated with the field path.

pub mod benchmark;
mod controllers;
pub mod reference;
pub mod systems;
pub mod testset;

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::config::{EnvConfig, FieldError};
pub use crate::control::agent::EnsembleVote;
use crate::control::potential_field::PotentialFieldConfig;
use crate::control::process::ProcessPolicyConfig;
use crate::control::rrt_connect::RrtConfig;
use crate::control::shield::ShieldConfig;
use crate::control::{ControllerSpec, SHIELDED_PREFIX};
use crate::env::EpisodeSpec;
pub use crate::results::record::{Direction, RegressRule, Tolerance, METRICS, STATS};
use agents::train::TrainConfig;
pub use benchmark::TrainEpisodes;
pub use systems::Systems;

/// Schema version this harness reads.
pub const SCHEMA_VERSION: u32 = 1;

/// A bad scenario: file, location where known, field path, expected, found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{loc}: {field}: expected {expected}, found {found}", loc = .line.map_or(String::new(), |(l, c)| format!(":{l}:{c}")))]
pub struct ScenarioError {
    /// File the error is in.
    pub file: PathBuf,
    /// 1-based line and column, when known.
    pub line: Option<(usize, usize)>,
    /// Dotted field path.
    pub field: String,
    /// What was expected.
    pub expected: String,
    /// What was found.
    pub found: String,
}

impl ScenarioError {
    /// An error of `field` in `file` (no line known).
    pub fn new(
        file: &Path,
        field: impl Into<String>,
        expected: impl Into<String>,
        found: impl ToString,
    ) -> Self {
        Self {
            file: file.to_path_buf(),
            line: None,
            field: field.into(),
            expected: expected.into(),
            found: found.to_string(),
        }
    }

    fn from_config(file: &Path, prefix: &str, e: FieldError) -> Self {
        Self::new(file, format!("{prefix}{}", e.field), e.expected, e.found)
    }
}

/// Where the fixed evaluation episodes come from (exactly one of the three).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TestsetSpec {
    /// CSV file (relative to the scenario file) with the columns of [`testset::COLUMNS`], or a
    /// JSON list of episodes (any obstacles; `harness testset --out FILE.json`).
    pub file: Option<PathBuf>,
    /// Generate with Algorithm 1 from the scenario's `env.episode` rules.
    pub generate: Option<GenerateSpec>,
    /// Inline episodes.
    pub episodes: Option<Vec<EpisodeSpec>>,
}

/// Test-set generation settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenerateSpec {
    /// Episodes.
    pub n: usize,
    /// Generator seed.
    pub seed: u64,
    /// Step at which the obstacle appears (0 = from the start).
    #[serde(default)]
    pub appear_step: u32,
}

/// One learned agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// Name, used as `agent:<name>` in `eval.controllers` (letters, digits, `-`, `_`).
    pub name: String,
    /// The agent's training environment: the scenario's `env` with this table merged on top
    /// (e.g. `env.reward.kind = "dtr"`).
    #[serde(default)]
    pub env: EnvConfig,
    /// Training settings (Table A1 and 5 × 10⁴ steps by default).
    #[serde(default)]
    pub train: TrainConfig,
    /// How training episodes are drawn: a mixture of episode rules and a share that must need
    /// avoidance (default: every one as Algorithm 1 draws it from `env.episode`); the
    /// evaluation environment of training is never filtered.
    #[serde(default, skip_serializing_if = "TrainEpisodes::is_plain")]
    pub train_episodes: TrainEpisodes,
    /// A trained agent to evaluate instead of training one: a checkpoint written by
    /// `harness train` (path relative to the scenario file). No train job is planned for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<PathBuf>,
    /// Fine-tuning: the train job starts from this checkpoint's actor and critic instead of
    /// fresh networks (path relative to the scenario file; its networks must fit this agent's
    /// observation and `train.ddpg`). Only for an agent that is trained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<PathBuf>,
    /// An external policy to evaluate instead of training one: program and arguments of a
    /// process speaking the policy protocol (`docs/plugins.md`), started in the scenario
    /// file's folder; `harness` means this executable. No train job is planned for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub process: Option<Vec<String>>,
    /// Also write the networks at every periodic evaluation of training (`train.eval_every`)
    /// to `checkpoints/agent-<name>-step-<N>.safetensors` in the job's folder, to choose a
    /// checkpoint on validation draws afterwards. Changes no draw of the run.
    #[serde(default, skip_serializing_if = "crate::config::is_false")]
    pub keep_checkpoints: bool,
    /// More checkpoints (paths relative to the scenario file) whose actors act beside
    /// `checkpoint`'s: the agent's action is the mean of all their actions, or the one their
    /// critics pick (`ensemble_vote`); an ensemble, e.g. of one recipe's seeds. Only for an
    /// agent given by `checkpoint`; every member must take the same observation.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ensemble: Vec<PathBuf>,
    /// How the ensemble's members agree on one action: `"mean"` (default) the mean of their
    /// actions; `"critics_mean"` / `"critics_min"` the proposal (a member's action or the
    /// mean) that the members' critics value most on average / at their most pessimistic.
    /// Only with `ensemble`.
    #[serde(default, skip_serializing_if = "EnsembleVote::is_mean")]
    pub ensemble_vote: EnsembleVote,
    /// For a critic vote: the last step's winner (the mean at an episode's start) stays
    /// unless another proposal's value exceeds its own by more than this (the critics' return
    /// units, dimensionless; 0 = the best proposal always wins).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub ensemble_vote_margin: f32,
}

fn is_zero(x: &f32) -> bool {
    *x == 0.0
}

/// Checks where agent `i` (`a`) of the scenario file `file` comes from: a process or a
/// checkpoint (not both), its ensemble and vote, its warm start.
fn agent_sources_valid(file: &Path, i: usize, a: &AgentSpec) -> Result<(), ScenarioError> {
    let err = |field: String, expected: &str, found: &dyn std::fmt::Display| {
        Err(ScenarioError::new(file, field, expected, found))
    };
    match &a.process {
        Some(_) if a.checkpoint.is_some() => {
            return err(
                format!("agents[{i}]"),
                "either checkpoint or process, not both",
                &"both",
            )
        }
        Some(p) if p.is_empty() => {
            return err(
                format!("agents[{i}].process"),
                "the policy's program and arguments, e.g. [\"python3\", \"policy.py\"]",
                &"[]",
            )
        }
        _ => {}
    }
    if let Some(c) = a.checkpoint_file(file) {
        if !c.is_file() {
            return err(
                format!("agents[{i}].checkpoint"),
                "an existing checkpoint file (relative to the scenario file)",
                &c.display(),
            );
        }
    }
    if !a.ensemble.is_empty() && a.checkpoint.is_none() {
        return err(
            format!("agents[{i}].ensemble"),
            "checkpoint set too (the ensemble's members act beside the checkpoint's actor)",
            &format!("{:?}", a.ensemble),
        );
    }
    if a.ensemble.is_empty() && a.ensemble_vote != EnsembleVote::Mean {
        return err(
            format!("agents[{i}].ensemble_vote"),
            "an ensemble to vote (set ensemble, or leave ensemble_vote at \"mean\")",
            &format!("{:?}", a.ensemble_vote),
        );
    }
    let m = a.ensemble_vote_margin;
    if !(m.is_finite() && m >= 0.0) || (m > 0.0 && a.ensemble_vote == EnsembleVote::Mean) {
        return err(
            format!("agents[{i}].ensemble_vote_margin"),
            "a finite value ≥ 0, and above 0 only with a critic vote (ensemble_vote = \"critics_mean\" or \"critics_min\")",
            &m,
        );
    }
    for (j, c) in a.ensemble_files(file).iter().enumerate() {
        if !c.is_file() {
            return err(
                format!("agents[{i}].ensemble[{j}]"),
                "an existing checkpoint file (relative to the scenario file)",
                &c.display(),
            );
        }
    }
    if let Some(w) = a.warm_start_file(file) {
        if !a.is_trained() {
            return err(
                format!("agents[{i}].warm_start"),
                "no warm start for an agent given by checkpoint or process (it is not trained)",
                &w.display(),
            );
        }
        if !w.is_file() {
            return err(
                format!("agents[{i}].warm_start"),
                "an existing checkpoint file (relative to the scenario file)",
                &w.display(),
            );
        }
    }
    Ok(())
}

/// Checks how agent `i` (`a`) of the scenario file `file` is trained: its training episodes
/// and its `train` table.
fn agent_training_valid(file: &Path, i: usize, a: &AgentSpec) -> Result<(), ScenarioError> {
    let err = |field: String, expected: &str, found: &dyn std::fmt::Display| {
        Err(ScenarioError::new(file, field, expected, found))
    };
    if let Err((field, expected)) = a.train_episodes.validate() {
        return err(
            format!("agents[{i}].train_episodes.{field}"),
            expected,
            &format!("{:?}", a.train_episodes),
        );
    }
    for (j, m) in a.train_episodes.mix.iter().enumerate() {
        let cfg = EnvConfig {
            episode: m.episode.clone(),
            ..a.env.clone()
        };
        cfg.validate().map_err(|e| {
            ScenarioError::from_config(file, &format!("agents[{i}].train_episodes.mix[{j}]."), e)
        })?;
    }
    let t = &a.train;
    if t.total_steps == 0 {
        return err(format!("agents[{i}].train.total_steps"), "at least 1", &0);
    }
    if t.batch_size == 0 || t.train_freq == 0 {
        return err(
            format!("agents[{i}].train"),
            "batch_size and train_freq of at least 1",
            &format!("{} and {}", t.batch_size, t.train_freq),
        );
    }
    if !(0.0..=1.0).contains(&t.lr_final_share) {
        return err(
            format!("agents[{i}].train.lr_final_share"),
            "a share in [0, 1]",
            &t.lr_final_share,
        );
    }
    if t.her.buffer_size <= a.env.episode.max_steps as usize {
        return err(
            format!("agents[{i}].train.her.buffer_size"),
            &format!(
                "more than env.episode.max_steps = {}",
                a.env.episode.max_steps
            ),
            &t.her.buffer_size,
        );
    }
    Ok(())
}

/// `path` as named in the scenario file `file`: absolute, or relative to the file's folder.
fn relative_to(file: &Path, path: &Path) -> PathBuf {
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        file.parent().unwrap_or(Path::new(".")).join(path)
    }
}

impl AgentSpec {
    /// Whether a train job makes this agent (it names neither a checkpoint nor a process).
    pub fn is_trained(&self) -> bool {
        self.checkpoint.is_none() && self.process.is_none()
    }

    /// The checkpoint file named by `checkpoint`, resolved against the scenario file `file`.
    pub fn checkpoint_file(&self, file: &Path) -> Option<PathBuf> {
        self.checkpoint.as_ref().map(|c| relative_to(file, c))
    }

    /// The files named by `ensemble`, resolved against the scenario file `file`.
    pub fn ensemble_files(&self, file: &Path) -> Vec<PathBuf> {
        self.ensemble.iter().map(|c| relative_to(file, c)).collect()
    }

    /// The checkpoint file named by `warm_start`, resolved against the scenario file `file`.
    pub fn warm_start_file(&self, file: &Path) -> Option<PathBuf> {
        self.warm_start.as_ref().map(|c| relative_to(file, c))
    }
}

/// What is evaluated on the test set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSpec {
    /// Controllers: `straight_line` (scripted baseline), `potential_field` (classical reactive
    /// baseline), `agent:<name>`, or
    /// `two_agent:<avoider>,<reacher>` (the decision block over two agents), each optionally
    /// `shielded:`.
    pub controllers: Vec<ControllerSpec>,
    /// Also run every controller with the obstacles removed (same starts and goals).
    pub without_obstacle: bool,
    /// Record per-step trajectories.
    pub record_steps: bool,
}

impl Default for EvalSpec {
    fn default() -> Self {
        Self {
            controllers: vec![ControllerSpec::StraightLine],
            without_obstacle: false,
            record_steps: true,
        }
    }
}

/// The sweep axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepSpec {
    /// Seeds (always their own axis).
    pub seeds: Vec<u64>,
    /// Cartesian axes: dotted field path → values.
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    /// Named paired axes: name → (dotted path → values, all lists of one length).
    pub zip: BTreeMap<String, BTreeMap<String, Vec<toml::Value>>>,
}

impl Default for SweepSpec {
    fn default() -> Self {
        Self {
            seeds: vec![0],
            grid: BTreeMap::new(),
            zip: BTreeMap::new(),
        }
    }
}

/// One named cell of a scenario (`[[cells]]`): a name and the scenario settings that make the
/// cell, written as the scenario's own sections (`env.observation.d_obs_source = "sensor_head"`,
/// `agents.avoid.checkpoint = "…"`, `[cells.env.sensor_head]`), optionally on top of named
/// presets. A cell's settings apply after the file and the command line's `-s`, like a sweep
/// axis; grid and zip axes multiply the named cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellSpec {
    /// The cell's name: its job folder, its records' `cell` and its label in every report
    /// (letters, digits, `-`, `_`; unique in the scenario).
    pub name: String,
    /// One line saying what the cell is, shown beside its name in the report's cell legend.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub about: String,
    /// Presets (`[presets.<name>]`) merged first, in this order; the cell's own settings win.
    #[serde(default, rename = "use", skip_serializing_if = "Vec::is_empty")]
    pub presets: Vec<String>,
    /// The settings: scenario field paths and values, as tables.
    #[serde(flatten)]
    pub settings: toml::Table,
}

/// The dotted field paths and values a table of scenario settings sets, leaf by leaf, in the
/// form `-s` takes them. A table that names a `kind` (a reward, an obstacle shape) is one
/// value: merging it field by field would mix the fields of two variants.
pub fn setting_paths(settings: &toml::Table) -> Vec<(String, toml::Value)> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
        match v {
            toml::Value::Table(t) if !t.is_empty() && !t.contains_key("kind") => {
                for (k, x) in t {
                    walk(&format!("{prefix}.{k}"), x, out);
                }
            }
            _ => out.push((prefix.to_string(), v.clone())),
        }
    }
    let mut out = Vec::new();
    for (k, v) in settings {
        walk(k, v, &mut out);
    }
    out
}

/// `[report]`: how reports group a scenario's results.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportSpec {
    /// A pool's name: the episodes of every scenario of one run that names the same pool are
    /// also aggregated together, per cell (id and assignments), controller and variant, as
    /// the group of scenario `pooled:<pool>` (a benchmark's suites as one leaderboard: its
    /// collision interval over all their episodes). None: the scenario stands alone.
    pub pool: Option<String>,
    /// The controller the report's headline table shows for this scenario (and its pool) where
    /// it ran. None, or not run: the first two-agent controller by name, else a shielded one,
    /// else a single agent.
    pub headline: Option<String>,
}

/// A fully resolved scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Schema version (1).
    pub schema: u32,
    /// Name (default: the file stem).
    #[serde(default)]
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Base file this one extends (already applied in a resolved scenario).
    #[serde(default)]
    pub extends: Option<String>,
    /// Environment of evaluation and the base of every agent's training environment.
    #[serde(default)]
    pub env: EnvConfig,
    /// Evaluation episodes.
    #[serde(default)]
    pub testset: TestsetSpec,
    /// Learned agents.
    #[serde(default)]
    pub agents: Vec<AgentSpec>,
    /// Evaluation.
    #[serde(default)]
    pub eval: EvalSpec,
    /// Sweep axes.
    #[serde(default)]
    pub sweep: SweepSpec,
    /// `[[cells]]`: the scenario's named cells (none: one cell, or the grid's and zip's).
    /// Not part of a job's configuration: a job's resolved scenario already holds its cell's
    /// settings, so editing one cell does not redo the others.
    #[serde(default, skip_serializing)]
    pub cells: Vec<CellSpec>,
    /// `[presets.<name>]`: named fragments of scenario settings that cells `use` (a sensor
    /// head, a set of checkpoints), written like a cell's settings. Not part of a job's
    /// configuration (the cells that use them are).
    #[serde(default, skip_serializing)]
    pub presets: BTreeMap<String, toml::Table>,
    /// The decision block of `two_agent:` controllers (threshold on d_obs in m, default 0.25;
    /// hysteresis in m, default 0).
    #[serde(default)]
    pub decision: agents::decision::DecisionConfig,
    /// The approach limit of `shielded:<controller>` controllers (see
    /// [`ShieldConfig`]); not written into frozen configurations while default.
    #[serde(default, skip_serializing_if = "ShieldConfig::is_default")]
    pub shield: ShieldConfig,
    /// The gains of `potential_field` controllers (see [`PotentialFieldConfig`]); not written
    /// into frozen configurations while default.
    #[serde(default, skip_serializing_if = "PotentialFieldConfig::is_default")]
    pub potential_field: PotentialFieldConfig,
    /// The settings of `rrt_connect` controllers (see [`RrtConfig`]); not written into frozen
    /// configurations while default.
    #[serde(default, skip_serializing_if = "RrtConfig::is_default")]
    pub rrt_connect: RrtConfig,
    /// How long external policies (`process:` controllers, `[[agents]] process`) may take to
    /// answer (see [`ProcessPolicyConfig`]); not written into frozen configurations while
    /// default.
    #[serde(default, skip_serializing_if = "ProcessPolicyConfig::is_default")]
    pub process_policy: ProcessPolicyConfig,
    /// `[systems]`: short names for controller specs (`suite-system =
    /// "two_agent:avoid_suite,reach_suite"`), usable wherever a controller is named; results
    /// and reports carry the name (see [`systems`]).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub systems: BTreeMap<String, String>,
    /// Regression rules.
    #[serde(default)]
    pub regress: Vec<RegressRule>,
    /// `[tune]`: the search `harness tune` runs over this scenario, kept untyped here (the
    /// tune module types and checks it, and depends on this one). Not part of a job's
    /// configuration: changing the search does not change, or refuse, the trials already run.
    #[serde(default, skip_serializing)]
    pub tune: Option<toml::Value>,
    /// `[report]`: how reports group this scenario's results. Not part of a job's
    /// configuration: regrouping a report does not redo, or refuse, the jobs already run.
    #[serde(default, skip_serializing)]
    pub report: ReportSpec,
    /// `[overrides]`: field path → value, applied after `extends` and the file as `-s` would
    /// (`"agents.avoid.train.ddpg.gamma" = 0.97`), before the command line's `-s`; how
    /// `harness tune` writes its best configuration. Consumed while loading.
    #[serde(default, skip_serializing)]
    pub overrides: Option<toml::Table>,
    /// What moves the arm during evaluation (training always uses the simulator). Default: the
    /// simulator; not written into frozen configurations while it is the default.
    #[serde(
        default,
        skip_serializing_if = "crate::backend::BackendConfig::is_default"
    )]
    pub backend: crate::backend::BackendConfig,
    /// Warnings of resolution for the user (e.g. `[[regress]]` rules dropped because `-s`
    /// left their controller out of `eval.controllers`); never part of a configuration.
    #[serde(skip)]
    pub notes: Vec<String>,
}

/// Converts a toml error on `text` of `file` into a located error.
fn toml_error(file: &Path, text: &str, e: &toml::de::Error) -> ScenarioError {
    let line = e.span().map(|s| {
        let before = &text[..s.start.min(text.len())];
        let l = before.matches('\n').count() + 1;
        let c = before.rsplit('\n').next().map_or(0, |x| x.chars().count()) + 1;
        (l, c)
    });
    let msg = e.message().to_string();
    let unknown = msg
        .split('`')
        .nth(1)
        .filter(|_| msg.starts_with("unknown field"));
    let at_line = line.and_then(|(l, _)| key_path_at(text, l));
    let field = match (unknown, at_line) {
        (Some(u), Some(p)) if p.ends_with(u) => p,
        (Some(u), _) => u.to_string(),
        (None, Some(p)) => p,
        (None, None) => "<toml>".to_string(),
    };
    ScenarioError {
        file: file.to_path_buf(),
        line,
        field,
        expected: "a valid scenario (see `harness explain`)".into(),
        found: msg.replace('\n', " "),
    }
}

/// The dotted key path defined on 1-based `line` of a TOML document: the table header in
/// effect there plus the line's key (best effort; used only to name fields in errors).
fn key_path_at(text: &str, line: usize) -> Option<String> {
    let mut header = String::new();
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if i + 1 == line {
            if t.starts_with('[') {
                return Some(t.trim_matches(|c| c == '[' || c == ']').trim().to_string());
            }
            let key = t.split('=').next()?.trim().trim_matches('"');
            if key.is_empty() {
                return None;
            }
            return Some(if header.is_empty() {
                key.to_string()
            } else {
                format!("{header}.{key}")
            });
        }
        if t.starts_with('[') && !t.starts_with("[[") || t.starts_with("[[") {
            header = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        }
    }
    None
}

/// Merges `over` into `base` (tables recursively, everything else replaced; a table whose `kind`
/// differs from the base's replaces it).
pub fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    // A tagged table of another kind (e.g. a cylinder over a cuboid obstacle
                    // shape) replaces the base: merging would mix fields of two variants.
                    Some(bv) if bv.is_table() && v.is_table() && !differs_in_kind(bv, &v) => {
                        merge(bv, v)
                    }
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

fn differs_in_kind(a: &toml::Value, b: &toml::Value) -> bool {
    matches!((a.get("kind"), b.get("kind")), (Some(x), Some(y)) if x != y)
}

/// Sets `path` (dotted; `agents.NAME.x` addresses the agent named NAME) to `value`.
pub fn set_path(root: &mut toml::Value, path: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{path}` is not a dotted field path"));
    }
    let mut cur = root;
    let mut i = 0;
    while i < parts.len() {
        let key = parts[i];
        let last = i + 1 == parts.len();
        if key == "agents" && !last {
            let name = parts[i + 1];
            let list = cur
                .as_table_mut()
                .ok_or("not a table")?
                .entry("agents")
                .or_insert_with(|| toml::Value::Array(vec![]));
            let arr = list
                .as_array_mut()
                .ok_or("`agents` must be an array of tables")?;
            let Some(agent) = arr
                .iter_mut()
                .find(|a| a.get("name").and_then(|n| n.as_str()) == Some(name))
            else {
                return Err(format!("`{path}`: no agent named {name:?}"));
            };
            if i + 2 == parts.len() {
                *agent = value;
                return Ok(());
            }
            cur = agent;
            i += 2;
            continue;
        }
        let t = cur
            .as_table_mut()
            .ok_or_else(|| format!("`{path}`: {key:?} is inside a non-table"))?;
        if last {
            t.insert(key.to_string(), value);
            return Ok(());
        }
        cur = t
            .entry(key.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()));
        i += 1;
    }
    Ok(())
}

/// Parses the right-hand side of `-s key=value` as a TOML value (bare words become strings).
pub fn parse_value(s: &str) -> toml::Value {
    let doc = format!("v = {s}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(s.into())),
        Err(_) => toml::Value::String(s.to_string()),
    }
}

/// Parses command-line overrides `key.path=value` (the value as TOML, bare words as strings).
pub fn parse_overrides(set: &[String]) -> Result<Vec<(String, toml::Value)>, ScenarioError> {
    set.iter()
        .map(|kv| {
            let (k, v) = kv.split_once('=').ok_or_else(|| {
                ScenarioError::new(
                    Path::new("<command line>"),
                    format!("-s {kv}"),
                    "key.path=value",
                    "no '='",
                )
            })?;
            Ok((k.trim().to_string(), parse_value(v.trim())))
        })
        .collect()
}

/// Reads a file and its `extends` chain into one merged value (base first).
pub fn load_value(path: &Path) -> Result<toml::Value, ScenarioError> {
    load_value_depth(path, 0)
}

fn load_value_depth(path: &Path, depth: usize) -> Result<toml::Value, ScenarioError> {
    if depth > 16 {
        return Err(ScenarioError::new(
            path,
            "extends",
            "a chain of at most 16 files",
            "a longer chain (a cycle?)",
        ));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| ScenarioError::new(path, "<file>", "a readable TOML file", e))?;
    let value: toml::Value = toml::from_str(&text).map_err(|e| toml_error(path, &text, &e))?;
    let mut base = match value.get("extends").and_then(|v| v.as_str()) {
        Some(rel) => {
            let p = path.parent().unwrap_or(Path::new(".")).join(rel);
            load_value_depth(&p, depth + 1)?
        }
        None => toml::Value::Table(Default::default()),
    };
    // Typed parse of this file alone: unknown fields and wrong types, with line and column.
    // A file that is only a fragment of a chain may lack required fields such as `schema`, and
    // may name systems its base defines: report only the errors that remain without those.
    let fragment_ok = |e: &toml::de::Error| e.message().starts_with("missing field");
    if let Err(e) = toml::from_str::<Scenario>(&text) {
        if !fragment_ok(&e) && !valid_with_inherited_systems(&base, &value, &fragment_ok) {
            return Err(toml_error(path, &text, &e));
        }
    }
    // Relative test-set files are relative to the file that names them.
    let mut value = value;
    if let Some(f) = value
        .get("testset")
        .and_then(|t| t.get("file"))
        .and_then(|f| f.as_str())
    {
        let abs = path.parent().unwrap_or(Path::new(".")).join(f);
        let _ = set_path(
            &mut value,
            "testset.file",
            toml::Value::String(abs.to_string_lossy().into_owned()),
        );
    }
    resolve_robot_paths(&mut value, path);
    if let Some(t) = value.as_table_mut() {
        t.remove("extends");
    }
    merge_cells(&mut base, &mut value);
    merge(&mut base, value);
    Ok(base)
}

/// `env.robot.urdf` and `env.robot.package_paths` of the file at `path` made relative to the
/// working folder, as the file names them relative to its own folder.
fn resolve_robot_paths(value: &mut toml::Value, path: &Path) {
    let Some(robot) = value
        .get_mut("env")
        .and_then(|e| e.get_mut("robot"))
        .and_then(|r| r.as_table_mut())
    else {
        return;
    };
    let abs = |v: &mut toml::Value| {
        if let Some(s) = v.as_str() {
            *v = toml::Value::String(
                relative_to(path, Path::new(s))
                    .to_string_lossy()
                    .into_owned(),
            );
        }
    };
    if let Some(u) = robot.get_mut("urdf") {
        abs(u);
    }
    if let Some(toml::Value::Array(a)) = robot.get_mut("package_paths") {
        a.iter_mut().for_each(abs);
    }
}

/// Whether a file's own value types once the system names it uses, defined by it or its base,
/// stand for their specs (`ok` forgives the errors a fragment may have).
fn valid_with_inherited_systems(
    base: &toml::Value,
    file: &toml::Value,
    ok: &dyn Fn(&toml::de::Error) -> bool,
) -> bool {
    let mut systems = toml::Value::Table(Default::default());
    for v in [base, file] {
        if let Some(s) = v.get("systems") {
            merge(&mut systems, s.clone());
        }
    }
    let with = toml::Value::Table(toml::Table::from_iter([("systems".to_string(), systems)]));
    let mut own = file.clone();
    Systems::of_value(&with).apply(&mut own);
    toml::to_string(&own)
        .is_ok_and(|text| toml::from_str::<Scenario>(&text).map_or_else(|e| ok(&e), |_| true))
}

/// `extends` and `[[cells]]`: a file's cells are merged into its base's by name (a cell of the
/// same name is updated, a new one appended), where every other array replaces the base's.
/// Moves the merged list from `over` into `base`.
fn merge_cells(base: &mut toml::Value, over: &mut toml::Value) {
    let Some(toml::Value::Array(new)) = over.as_table_mut().and_then(|t| t.remove("cells")) else {
        return;
    };
    let Some(table) = base.as_table_mut() else {
        return;
    };
    let list = table
        .entry("cells")
        .or_insert_with(|| toml::Value::Array(Vec::new()));
    let Some(list) = list.as_array_mut() else {
        *list = toml::Value::Array(new);
        return;
    };
    // Only the base's own cells are updated: a name the file repeats stays twice, for the
    // validation to refuse.
    let inherited = list.len();
    let mut named_here = Vec::new();
    for cell in new {
        let name = cell.get("name").cloned();
        let repeated = name.is_some() && named_here.contains(&name);
        named_here.push(name.clone());
        match list[..inherited]
            .iter_mut()
            .find(|c| !repeated && name.is_some() && c.get("name") == name.as_ref())
        {
            Some(old) => merge(old, cell),
            None => list.push(cell),
        }
    }
}

/// The typed scenario of a merged value (not yet validated).
fn typed(file: &Path, value: &toml::Value) -> Result<Scenario, ScenarioError> {
    let text = toml::to_string(value)
        .map_err(|e| ScenarioError::new(file, "<toml>", "serialisable values", e))?;
    toml::from_str(&text).map_err(|e| {
        let mut err = toml_error(file, &text, &e);
        err.line = None; // positions refer to the merged document, not the file
        err
    })
}

/// Turns a merged value into a typed, validated scenario. `file` is used in errors and for the
/// default name.
pub fn resolve(file: &Path, mut value: toml::Value) -> Result<Scenario, ScenarioError> {
    // System names become specs where the runner builds controllers, labels elsewhere.
    Systems::of_value(&value).apply(&mut value);
    // Typed check before the scenario's env is copied into every agent: a bad `env` field is
    // reported as `env.…`, not as the first agent's copy of it.
    typed(file, &value)?;
    // Each agent's env = scenario env ⊕ agent env.
    let env = value
        .get("env")
        .cloned()
        .unwrap_or(toml::Value::Table(Default::default()));
    if let Some(list) = value.get_mut("agents").and_then(|a| a.as_array_mut()) {
        for a in list.iter_mut() {
            let mut e = env.clone();
            if let Some(own) = a.get("env").cloned() {
                merge(&mut e, own);
            }
            // A training mixture's episode rules are the agent's own with the entry's on top.
            let own_episode = e
                .get("episode")
                .cloned()
                .unwrap_or(toml::Value::Table(Default::default()));
            if let Some(mix) = a
                .get_mut("train_episodes")
                .and_then(|t| t.get_mut("mix"))
                .and_then(|m| m.as_array_mut())
            {
                for m in mix.iter_mut() {
                    let mut ep = own_episode.clone();
                    if let Some(over) = m.get("episode").cloned() {
                        merge(&mut ep, over);
                    }
                    if let Some(t) = m.as_table_mut() {
                        t.insert("episode".into(), ep);
                    }
                }
            }
            if let Some(t) = a.as_table_mut() {
                t.insert("env".into(), e);
            }
        }
    }
    let mut sc = typed(file, &value)?;
    // Fill the env defaults that serde's per-table defaults cannot know about.
    if sc.name.is_empty() {
        sc.name = file
            .file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
    }
    sc.validate(file)?;
    Ok(sc)
}

/// Loads, overrides and validates one scenario file.
pub fn load(path: &Path, overrides: &[(String, toml::Value)]) -> Result<Scenario, ScenarioError> {
    let mut v = load_value(path)?;
    // The file's own `[overrides]` first (as if given with -s), then the command line's.
    let own = match v.as_table_mut().and_then(|t| t.remove("overrides")) {
        Some(toml::Value::Table(t)) => t.into_iter().collect(),
        Some(other) => {
            return Err(ScenarioError::new(
                path,
                "overrides",
                "a table of field path = value",
                other,
            ))
        }
        None => Vec::new(),
    };
    for (k, val) in own.iter().chain(overrides) {
        set_path(&mut v, k, val.clone())
            .map_err(|e| ScenarioError::new(path, k.clone(), "an existing field path", e))?;
    }
    Systems::of_value(&v).apply(&mut v);
    let dropped = if overrides.iter().any(|(k, _)| k == "eval.controllers") {
        drop_rules_of_absent_controllers(&mut v)
    } else {
        Vec::new()
    };
    let mut sc = resolve(path, v)?;
    sc.notes.extend(dropped);
    Ok(sc)
}

/// After `-s eval.controllers=…`: removes the `[[regress]]` rules about controllers no longer
/// evaluated and says which (a rule the file itself gets wrong is still refused).
fn drop_rules_of_absent_controllers(v: &mut toml::Value) -> Vec<String> {
    let controllers: Vec<String> = v
        .get("eval")
        .and_then(|e| e.get("controllers"))
        .and_then(|c| c.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|c| c.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    // Compare as labels (a system's name, else the spec as the parser writes it).
    let systems = Systems::of_value(v);
    let canonical = |c: &str| systems.label(c);
    let kept: BTreeSet<String> = controllers.iter().map(|c| canonical(c)).collect();
    let Some(rules) = v.get_mut("regress").and_then(|r| r.as_array_mut()) else {
        return Vec::new();
    };
    let mut dropped = BTreeMap::<String, usize>::new();
    rules.retain(|r| {
        let c = r.get("controller").and_then(|c| c.as_str()).unwrap_or("");
        let keep = kept.contains(&canonical(c));
        if !keep {
            *dropped.entry(c.to_string()).or_default() += 1;
        }
        keep
    });
    dropped
        .into_iter()
        .map(|(c, n)| {
            format!(
                "{n} [[regress]] rule{} about {c:?} dropped: eval.controllers, set on the \
                 command line, leaves it out",
                if n == 1 { "" } else { "s" }
            )
        })
        .collect()
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// A validation failure inside one section: field path, expected, found.
type Invalid = (String, String, String);

fn invalid(
    field: impl Into<String>,
    expected: impl Into<String>,
    found: impl std::fmt::Display,
) -> Invalid {
    (field.into(), expected.into(), found.to_string())
}

impl Scenario {
    /// The name results and reports give the controller `c`: its system's name (`[systems]`),
    /// else its spec.
    pub fn controller_label(&self, c: &ControllerSpec) -> String {
        Systems::new(&self.systems).label(&c.to_string())
    }

    /// Where systems are named, the headline the reports would otherwise choose by the spec's
    /// kind (the first two-agent system, else a shielded one, else a single agent), as a label:
    /// the label alone no longer says the kind. None without systems (the reports choose).
    pub fn default_headline(&self) -> Option<String> {
        if self.systems.is_empty() {
            return None;
        }
        let specs: Vec<String> = self
            .eval
            .controllers
            .iter()
            .map(|c| c.to_string())
            .collect();
        let specs: Vec<&str> = specs.iter().map(String::as_str).collect();
        crate::results::record::choose_headline(&specs, None)
            .map(|s| Systems::new(&self.systems).label(s))
    }

    /// The labels of `eval.controllers`, in order.
    pub fn controller_labels(&self) -> Vec<String> {
        let systems = Systems::new(&self.systems);
        self.eval
            .controllers
            .iter()
            .map(|c| systems.label(&c.to_string()))
            .collect()
    }

    /// Checks values that types alone cannot, section by section; the error names the field.
    pub fn validate(&self, file: &Path) -> Result<(), ScenarioError> {
        if self.schema != SCHEMA_VERSION {
            return Err(ScenarioError::new(file, "schema", "1", self.schema));
        }
        if !valid_name(&self.name) {
            return Err(ScenarioError::new(
                file,
                "name",
                "letters, digits, '-' or '_'",
                format!("{:?}", self.name),
            ));
        }
        self.env
            .validate()
            .map_err(|e| ScenarioError::from_config(file, "env.", e))?;
        // The robot file and its meshes, before any work: a missing mesh is found here, not
        // in the middle of a sweep.
        if let Err(e) = crate::config::load_robot(&self.env.robot) {
            return Err(ScenarioError::new(
                file,
                "env.robot",
                "a robot description the harness can load",
                e,
            ));
        }
        self.backend
            .validate()
            .map_err(|e| ScenarioError::from_config(file, "", e))?;
        let names = self.validate_agents(file)?;
        [
            validate_testset(&self.testset),
            validate_eval(&self.eval, &names, &self.env),
            validate_decision(&self.decision),
            validate_shield(&self.shield),
            self.potential_field.validate(),
            self.rrt_connect.validate(),
            self.process_policy.validate(),
            validate_sweep(&self.sweep),
            validate_cells(&self.cells, &self.presets),
            Systems::check(&self.systems),
            validate_regress(&self.regress, &self.controller_labels()),
            validate_report(&self.report, &self.systems),
        ]
        .into_iter()
        .collect::<Result<(), Invalid>>()
        .map_err(|(field, expected, found)| ScenarioError::new(file, field, expected, found))
    }

    /// Checks `[[agents]]`; returns their names.
    fn validate_agents(&self, file: &Path) -> Result<BTreeSet<String>, ScenarioError> {
        let err = |field: String, expected: &str, found: &dyn std::fmt::Display| {
            Err(ScenarioError::new(file, field, expected, found))
        };
        let mut names = BTreeSet::new();
        for (i, a) in self.agents.iter().enumerate() {
            if !valid_name(&a.name) {
                return err(
                    format!("agents[{i}].name"),
                    "letters, digits, '-' or '_'",
                    &format!("{:?}", a.name),
                );
            }
            if !names.insert(a.name.clone()) {
                return err(
                    format!("agents[{i}].name"),
                    "a unique name",
                    &format!("{:?} twice", a.name),
                );
            }
            a.env
                .validate()
                .map_err(|e| ScenarioError::from_config(file, &format!("agents[{i}].env."), e))?;
            agent_sources_valid(file, i, a)?;
            if a.env.observation != self.env.observation {
                return err(
                    format!("agents[{i}].env.observation"),
                    "the scenario's env.observation (agents evaluated together must see the same observation; set it once under [env.observation])",
                    &format!("{:?}", a.env.observation),
                );
            }
            agent_training_valid(file, i, a)?;
        }
        Ok(names)
    }

    /// The evaluation episodes (loading a CSV or generating as configured).
    pub fn episodes(&self, file: &Path) -> Result<Vec<EpisodeSpec>, ScenarioError> {
        let ts = &self.testset;
        if let Some(f) = &ts.file {
            return testset::read_set(f, &self.env);
        }
        if let Some(g) = &ts.generate {
            let mut cfg = self.env.clone();
            cfg.episode.appear_step = g.appear_step;
            return testset::generate_testset(&cfg, g.n, g.seed).map_err(|e| {
                ScenarioError::new(
                    file,
                    "testset.generate",
                    "a generator that finds valid episodes",
                    e,
                )
            });
        }
        Ok(ts.episodes.clone().unwrap_or_default())
    }
}

fn validate_testset(ts: &TestsetSpec) -> Result<(), Invalid> {
    let sources = usize::from(ts.file.is_some())
        + usize::from(ts.generate.is_some())
        + usize::from(ts.episodes.is_some());
    if sources != 1 {
        return Err(invalid(
            "testset",
            "exactly one of file, generate, episodes",
            format!("{sources} given"),
        ));
    }
    if ts.generate.is_some_and(|g| g.n == 0) {
        return Err(invalid("testset.generate.n", "at least 1", 0));
    }
    for (i, e) in ts.episodes.iter().flatten().enumerate() {
        e.validate().map_err(|s| {
            invalid(
                format!("testset.episodes[{i}].{}", s.field),
                s.expected,
                s.found,
            )
        })?;
    }
    Ok(())
}

fn validate_eval(
    eval: &EvalSpec,
    agents: &BTreeSet<String>,
    env: &EnvConfig,
) -> Result<(), Invalid> {
    if eval.controllers.is_empty() {
        return Err(invalid(
            "eval.controllers",
            "at least one controller",
            "an empty list",
        ));
    }
    for (i, c) in eval.controllers.iter().enumerate() {
        c.validate(agents, &env.observation).map_err(|expected| {
            invalid(
                format!("eval.controllers[{i}]"),
                expected,
                format!("{:?}", c.to_string()),
            )
        })?;
    }
    Ok(())
}

fn validate_decision(d: &agents::decision::DecisionConfig) -> Result<(), Invalid> {
    if !(d.threshold > 0.0 && d.threshold.is_finite()) {
        return Err(invalid(
            "decision.threshold",
            "a positive distance (m)",
            d.threshold,
        ));
    }
    if !(d.release_below >= 0.0 && d.release_below.is_finite()) {
        return Err(invalid(
            "decision.release_below",
            "a non-negative distance to the goal (m; 0 = off)",
            d.release_below,
        ));
    }
    if !(d.hysteresis >= 0.0 && d.hysteresis.is_finite()) {
        return Err(invalid(
            "decision.hysteresis",
            "a non-negative distance (m)",
            d.hysteresis,
        ));
    }
    if !(d.stall_progress >= 0.0 && d.stall_progress.is_finite()) {
        return Err(invalid(
            "decision.stall_progress",
            "a non-negative distance to the goal (m)",
            d.stall_progress,
        ));
    }
    if !(d.stall_within >= 0.0 && d.stall_within.is_finite()) {
        return Err(invalid(
            "decision.stall_within",
            "a non-negative distance to the goal (m; 0 = anywhere)",
            d.stall_within,
        ));
    }
    Ok(())
}

fn validate_shield(sh: &ShieldConfig) -> Result<(), Invalid> {
    if !(sh.margin_m >= 0.0 && sh.margin_m.is_finite()) {
        return Err(invalid(
            "shield.margin_m",
            "a non-negative distance (m)",
            sh.margin_m,
        ));
    }
    if !(sh.gain > 0.0 && sh.gain <= 1.0) {
        return Err(invalid("shield.gain", "a share in (0, 1]", sh.gain));
    }
    if !(sh.lag_steps >= 0.0 && sh.lag_steps.is_finite()) {
        return Err(invalid(
            "shield.lag_steps",
            "a non-negative number of control periods",
            sh.lag_steps,
        ));
    }
    Ok(())
}

fn validate_sweep(sweep: &SweepSpec) -> Result<(), Invalid> {
    if sweep.seeds.is_empty() {
        return Err(invalid("sweep.seeds", "at least one seed", "an empty list"));
    }
    if let Some((k, _)) = sweep.grid.iter().find(|(_, v)| v.is_empty()) {
        return Err(invalid(
            format!("sweep.grid.{k}"),
            "at least one value",
            "an empty list",
        ));
    }
    for (name, axes) in &sweep.zip {
        let lens: Vec<usize> = axes.values().map(|v| v.len()).collect();
        if lens.is_empty() || lens.iter().any(|l| *l != lens[0]) || lens[0] == 0 {
            return Err(invalid(
                format!("sweep.zip.{name}"),
                "paths with value lists of one common, non-zero length",
                format!("lengths {lens:?}"),
            ));
        }
    }
    Ok(())
}

/// Cell names are plain and unique; every preset a cell uses exists.
fn validate_cells(
    cells: &[CellSpec],
    presets: &BTreeMap<String, toml::Table>,
) -> Result<(), Invalid> {
    let mut seen = BTreeSet::new();
    for (i, c) in cells.iter().enumerate() {
        if !valid_name(&c.name) {
            return Err(invalid(
                format!("cells[{i}].name"),
                "letters, digits, '-' or '_'",
                format!("{:?}", c.name),
            ));
        }
        if !seen.insert(c.name.as_str()) {
            return Err(invalid(
                format!("cells[{i}].name"),
                "a name no other cell has",
                format!("{:?} twice", c.name),
            ));
        }
        if let Some(p) = c.presets.iter().find(|p| !presets.contains_key(*p)) {
            return Err(invalid(
                format!("cells.{}.use", c.name),
                format!(
                    "presets defined under [presets] ({})",
                    presets.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
                format!("{p:?}"),
            ));
        }
    }
    Ok(())
}

/// A pool's name is a plain name; a headline controller must be one a scenario could run (one
/// this scenario's `eval.controllers` leaves out, as a `-s` that evaluates baselines only
/// does, leaves the default).
fn validate_report(report: &ReportSpec, systems: &BTreeMap<String, String>) -> Result<(), Invalid> {
    if let Some(pool) = report.pool.as_ref().filter(|p| !valid_name(p)) {
        return Err(invalid(
            "report.pool",
            "a pool name of letters, digits, '-' or '_'",
            format!("{pool:?}"),
        ));
    }
    match &report.headline {
        Some(h)
            if h.parse::<ControllerSpec>().is_err()
                && !systems.contains_key(h.strip_prefix(SHIELDED_PREFIX).unwrap_or(h)) =>
        {
            Err(invalid(
                "report.headline",
                "a controller as eval.controllers names them",
                format!("{h:?}"),
            ))
        }
        _ => Ok(()),
    }
}

fn validate_regress(rules: &[RegressRule], controllers: &[String]) -> Result<(), Invalid> {
    for (i, r) in rules.iter().enumerate() {
        if !controllers.contains(&r.controller) {
            return Err(invalid(
                format!("regress[{i}].controller"),
                "one of eval.controllers",
                format!("{:?}", r.controller),
            ));
        }
        if !METRICS.contains(&r.metric.as_str()) {
            return Err(invalid(
                format!("regress[{i}].metric"),
                format!("one of {METRICS:?}"),
                format!("{:?}", r.metric),
            ));
        }
        if !STATS.contains(&r.stat.as_str()) {
            return Err(invalid(
                format!("regress[{i}].stat"),
                format!("one of {STATS:?}"),
                format!("{:?}", r.stat),
            ));
        }
        if !(r.tolerance.rel >= 0.0 && r.tolerance.abs >= 0.0) {
            return Err(invalid(
                format!("regress[{i}].tolerance"),
                "non-negative rel and abs",
                format!("{:?}", r.tolerance),
            ));
        }
    }
    Ok(())
}
