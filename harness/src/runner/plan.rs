//! The plan of a sweep: scenario files × named cells × grid × zip × seeds expanded into
//! [`Job`]s, each with its folder and the hash of its resolved configuration.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::RunError;
use crate::env::EpisodeSpec;
use crate::results::record::Assignment;
use crate::scenario::{self, ReportSpec, Scenario, ScenarioError};
use agents::seed::derive_seed;

/// One point of the sweep's grid × zip product.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// The cell's name: its directory, its records' `cell` and its label in reports. The
    /// `[[cells]]` name (`<name>-<k>` for the k-th grid/zip combination when the scenario has
    /// both), else `cell-<index>`.
    pub id: String,
    /// Position in the scenario's expansion (named cells in file order, each times the grid and
    /// zip combinations). The cell's random draws derive from `cell-<index>`
    /// ([`Cell::stream`]), so naming the cells of a sweep changes no number.
    pub index: usize,
    /// Human-readable label: the name, with the grid/zip assignments `path=value,…` after
    /// it where there are any (empty for the single default cell).
    pub label: String,
    /// One line saying what a named cell is (`[[cells]] about`); empty otherwise.
    pub about: String,
    /// The assignments applied to the scenario: the presets', the named cell's, then the
    /// grid's and zip's.
    pub assignments: Vec<(String, toml::Value)>,
    /// The field paths that are numeric sweep axes (grid and zip); a report plots metrics
    /// against these only, never against what merely differs between named cells.
    pub axes: Vec<String>,
}

impl Cell {
    /// `e` with the cell named after its field: an error that only this cell's settings cause.
    pub fn context(&self, mut e: ScenarioError) -> ScenarioError {
        e.field = if self.label == self.id || self.label.is_empty() {
            format!("{} (cell {})", e.field, self.id)
        } else {
            format!("{} (cell {}: {})", e.field, self.id, self.label)
        };
        e
    }

    /// The key the cell's random draws derive from (with scenario, seed and component).
    pub fn stream(&self) -> String {
        format!("cell-{}", self.index)
    }

    /// The assignments as they are recorded (TOML literals).
    pub fn recorded(&self) -> Vec<Assignment> {
        self.assignments
            .iter()
            .map(|(p, v)| Assignment {
                path: p.clone(),
                value: v.to_string(),
            })
            .collect()
    }
}

/// What a job does.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobKind {
    /// Train the named agent.
    Train {
        /// Agent name.
        agent: String,
    },
    /// Evaluate every controller on the test set.
    Eval,
}

/// One unit of work.
#[derive(Debug, Clone)]
pub struct Job {
    /// Scenario file.
    pub file: PathBuf,
    /// Resolved scenario of this cell.
    pub scenario: Scenario,
    /// Cell.
    pub cell: Cell,
    /// Seed.
    pub seed: u64,
    /// Kind.
    pub kind: JobKind,
    /// Output directory.
    pub dir: PathBuf,
    /// Hash of the resolved configuration, seed and kind.
    pub config_hash: String,
}

impl Job {
    /// Short name for logs.
    pub fn name(&self) -> String {
        let k = match &self.kind {
            JobKind::Train { agent } => format!("train {agent}"),
            JobKind::Eval => "eval".into(),
        };
        format!(
            "{}/{}/seed-{} {k}",
            self.scenario.name, self.cell.id, self.seed
        )
    }

    /// The job's identity: the hash of its resolved configuration, seed and kind.
    pub fn id(&self) -> &str {
        &self.config_hash
    }

    /// What an eval job's scenario says of its report (`[report]`: pool, headline); nothing
    /// for training.
    pub(crate) fn report_spec(&self) -> ReportSpec {
        match self.kind {
            JobKind::Train { .. } => ReportSpec::default(),
            JobKind::Eval => {
                let mut r = self.scenario.report.clone();
                r.headline = r.headline.or_else(|| self.scenario.default_headline());
                r
            }
        }
    }

    pub(crate) fn status_path(&self) -> PathBuf {
        match &self.kind {
            JobKind::Train { agent } => self.dir.join(format!("job-train-{agent}.json")),
            JobKind::Eval => self.dir.join("job-eval.json"),
        }
    }
}

/// One assignment of a setting: (dotted path, value).
type Setting = (String, toml::Value);

/// Every grid × zip combination of `sweep`, grid axes first (one empty combination when it has
/// no axes).
fn combinations(sweep: &scenario::SweepSpec) -> Vec<Vec<Setting>> {
    let mut axes: Vec<Vec<Vec<Setting>>> = Vec::new();
    for (path, values) in &sweep.grid {
        axes.push(
            values
                .iter()
                .map(|v| vec![(path.clone(), v.clone())])
                .collect(),
        );
    }
    for paths in sweep.zip.values() {
        let n = paths.values().next().map_or(0, |v| v.len());
        axes.push(
            (0..n)
                .map(|i| {
                    paths
                        .iter()
                        .map(|(p, v)| (p.clone(), v[i].clone()))
                        .collect()
                })
                .collect(),
        );
    }
    let mut combos: Vec<Vec<Setting>> = vec![vec![]];
    for axis in axes {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                axis.iter().map(move |a| {
                    let mut c = c.clone();
                    c.extend(a.iter().cloned());
                    c
                })
            })
            .collect();
    }
    combos
}

/// Expands a scenario's named cells and its grid and zip axes into cells: each named cell (or
/// one unnamed cell) times every grid × zip combination.
pub fn cells(sc: &Scenario) -> Vec<Cell> {
    let combos = combinations(&sc.sweep);
    let axis_paths: Vec<String> = combos
        .first()
        .map(|c| c.iter().map(|(p, _)| p.clone()).collect())
        .unwrap_or_default();
    let label_of = |a: &[(String, toml::Value)]| {
        a.iter()
            .map(|(p, v)| format!("{p}={v}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut out = Vec::new();
    if sc.cells.is_empty() {
        for (i, a) in combos.into_iter().enumerate() {
            out.push(Cell {
                id: format!("cell-{i}"),
                index: i,
                label: label_of(&a),
                about: String::new(),
                assignments: a,
                axes: axis_paths.clone(),
            });
        }
        return out;
    }
    for spec in &sc.cells {
        let mut own = Vec::new();
        for p in &spec.presets {
            if let Some(t) = sc.presets.get(p) {
                own.extend(scenario::setting_paths(t));
            }
        }
        own.extend(scenario::setting_paths(&spec.settings));
        for (k, a) in combos.iter().enumerate() {
            let (id, label) = if a.is_empty() {
                (spec.name.clone(), spec.name.clone())
            } else {
                (
                    format!("{}-{k}", spec.name),
                    format!("{} {}", spec.name, label_of(a)),
                )
            };
            let mut assignments = own.clone();
            assignments.extend(a.iter().cloned());
            out.push(Cell {
                id,
                index: out.len(),
                label,
                about: spec.about.clone(),
                assignments,
                axes: axis_paths.clone(),
            });
        }
    }
    out
}

/// Scenario files under `paths` (files as given, folders searched recursively for `*.toml`),
/// sorted.
pub fn scenario_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, RunError> {
    let mut out = Vec::new();
    fn walk(p: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
        if p.is_dir() {
            let mut entries: Vec<_> = std::fs::read_dir(p)?.collect::<Result<_, _>>()?;
            entries.sort_by_key(|e| e.path());
            for e in entries {
                walk(&e.path(), out)?;
            }
        } else if p.extension().is_some_and(|e| e == "toml") {
            out.push(p.to_path_buf());
        }
        Ok(())
    }
    for p in paths {
        if !p.exists() {
            return Err(RunError::Scenario(ScenarioError {
                file: p.clone(),
                line: None,
                field: "<path>".into(),
                expected: "an existing scenario file or folder".into(),
                found: "nothing there".into(),
            }));
        }
        walk(p, &mut out).map_err(|e| RunError::Io(format!("{}: {e}", p.display())))?;
    }
    Ok(out)
}

/// Whether a file is a scenario (has `schema`) rather than a fragment used through `extends`
/// or an environment file.
fn is_scenario(path: &Path) -> bool {
    scenario::load_value(path).is_ok_and(|v| v.get("schema").is_some())
}

pub(super) fn hash_hex(parts: &[&str]) -> String {
    format!("{:016x}", derive_seed(parts))
}

/// The text an eval job's id is the hash of: the resolved scenario with a test-set file
/// replaced by the episodes it holds. A file's path depends on where the checkout lies and how
/// the scenario was named on the command line (`scenarios/x.toml`, `./scenarios/x.toml`, an
/// absolute path); its content does not, and a changed file must not pass for the old one.
fn identity(sc: &scenario::Scenario, episodes: Vec<EpisodeSpec>) -> Result<String, RunError> {
    let mut sc = sc.clone();
    if sc.testset.file.take().is_some() {
        sc.testset.episodes = Some(episodes);
    }
    toml::to_string(&sc).map_err(|e| RunError::Io(e.to_string()))
}

/// Plans every job of the sweep.
pub fn plan(
    paths: &[PathBuf],
    overrides: &[(String, toml::Value)],
    out_root: &Path,
    sweep_name: &str,
) -> Result<Vec<Job>, RunError> {
    let mut jobs = Vec::new();
    for file in scenario_files(paths)? {
        if !is_scenario(&file) {
            // Validate fragments for unknown fields, but they are not run.
            scenario::load_value(&file)?;
            continue;
        }
        let base = scenario::load(&file, overrides)?;
        for cell in cells(&base) {
            let mut all = overrides.to_vec();
            all.extend(cell.assignments.iter().cloned());
            let sc = scenario::load(&file, &all).map_err(|e| cell.context(e))?;
            // The test set is checked (read or generated) before any work starts.
            let episodes = sc.episodes(&file)?;
            let frozen = identity(&sc, episodes)?;
            for &seed in &sc.sweep.seeds {
                let dir = out_root
                    .join(sweep_name)
                    .join(&sc.name)
                    .join(&cell.id)
                    .join(format!("seed-{seed}"));
                for a in sc.agents.iter().filter(|a| a.is_trained()) {
                    // A train job depends on its agent only: changing the test set or the
                    // evaluation does not invalidate (or redo) training.
                    let agent = toml::to_string(a).map_err(|e| RunError::Io(e.to_string()))?;
                    jobs.push(Job {
                        file: file.clone(),
                        scenario: sc.clone(),
                        cell: cell.clone(),
                        seed,
                        kind: JobKind::Train {
                            agent: a.name.clone(),
                        },
                        dir: dir.clone(),
                        config_hash: hash_hex(&[
                            &sc.name,
                            &cell.id,
                            &agent,
                            &seed.to_string(),
                            "train",
                        ]),
                    });
                }
                jobs.push(Job {
                    file: file.clone(),
                    scenario: sc.clone(),
                    cell: cell.clone(),
                    seed,
                    kind: JobKind::Eval,
                    dir,
                    config_hash: hash_hex(&[&frozen, &seed.to_string(), "eval"]),
                });
            }
        }
    }
    // Sorted by identity: every process that expands the same scenarios lists the same jobs
    // in the same order (shards, resume, merge).
    jobs.sort_by(|a, b| a.config_hash.cmp(&b.config_hash));
    Ok(jobs)
}
