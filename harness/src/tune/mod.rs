//! `harness tune`: hyperparameter search as the paper ran it with Optuna, declared in the
//! scenario's `[tune]` table. Each trial is an ordinary sweep of the scenario with the trial's
//! values as overrides, into `OUT/<study>/trial-<n>/` (a normal run: report, page and check
//! work on it); the study is stored in Optuna's journal format (`OUT/<study>/study.log`,
//! [`journal`]), which Optuna and optuna-dashboard read and from which a killed tune resumes.
//!
//! The sampler ([`sampler`]) is Optuna's TPE or uniform random search, seeded per trial from
//! (study, seed, trial number), so a study is the same for the same seed and `--jobs`.
//! Trials run `--jobs` at a time: each batch is asked from the same history.

pub mod journal;
pub mod sampler;
pub mod space;

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::results::summary::GroupStats;
use crate::runner::sweep::{self, Phase, SweepRequest};
use crate::runner::RunError;
use crate::scenario::{self, ScenarioError};
use journal::{Direction, Journal, Trial, TrialState};
use rand::SeedableRng;
use sampler::{Observation, Sampler, TpeConfig};
use space::Distribution;

/// The statistic a study optimises: one column of `summary.json` (`success_rate`,
/// `e_mean_mm`, `collision_rate`, `clean_success_rate`, …) of the groups of `controller` and
/// `variant`, averaged over the scenario's cells (each group already pools its seeds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Objective {
    /// The `summary.json` field.
    pub metric: String,
    /// The controller, as in `eval.controllers`.
    pub controller: String,
    /// `with_obstacle`, `without_obstacle` or `as_given`; default: the variant with the
    /// obstacle (`with_obstacle`, or `as_given` where `eval.without_obstacle` is off).
    #[serde(default)]
    pub variant: Option<String>,
}

/// `[tune.sampler]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SamplerSpec {
    /// Optuna's TPE (univariate).
    Tpe {
        /// Random trials before TPE starts.
        #[serde(default = "ten")]
        n_startup_trials: usize,
        /// Candidates per suggestion.
        #[serde(default = "twenty_four")]
        n_ei_candidates: usize,
    },
    /// Uniform random search (for comparison).
    Random,
}

fn ten() -> usize {
    10
}
fn twenty_four() -> usize {
    24
}

impl Default for SamplerSpec {
    fn default() -> Self {
        Self::Tpe {
            n_startup_trials: 10,
            n_ei_candidates: 24,
        }
    }
}

impl SamplerSpec {
    fn sampler(self) -> Sampler {
        match self {
            Self::Random => Sampler::Random,
            Self::Tpe {
                n_startup_trials,
                n_ei_candidates,
            } => Sampler::Tpe(TpeConfig {
                n_startup_trials,
                n_ei_candidates,
                ..TpeConfig::default()
            }),
        }
    }
}

/// `[tune]`: what `harness tune` searches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneSpec {
    /// The study's name (default: the scenario's); its folder under `--out`.
    #[serde(default)]
    pub study: String,
    /// Trials to finish (complete, pruned or failed); `--trials` overrides it.
    pub n_trials: usize,
    /// Seed of the sampler's draws.
    #[serde(default)]
    pub seed: u64,
    /// What is optimised.
    pub objective: Objective,
    /// `minimize` or `maximize`.
    pub direction: Direction,
    /// The sampler (TPE by default).
    #[serde(default)]
    pub sampler: SamplerSpec,
    /// Scenario path → distribution, e.g. `"agents.avoid.train.ddpg.gamma" = { float = [0.9,
    /// 0.999] }`.
    pub space: BTreeMap<String, Distribution>,
}

/// `harness tune`'s arguments.
#[derive(clap::Args, Clone, Debug)]
pub struct TuneArgs {
    /// The scenario with a `[tune]` table.
    pub scenario: PathBuf,
    /// Overrides (`key.path=value`), applied to every trial before its values.
    #[arg(short = 's', long = "set")]
    pub set: Vec<String>,
    /// Trials to finish (default: `tune.n_trials`); a resumed study counts those it has.
    #[arg(long)]
    pub trials: Option<usize>,
    /// Trials run at a time.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Results root: the study goes to OUT/<study>/.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// Check the scenario and every parameter of the space (each path loaded with a value),
    /// print the space, and run nothing.
    #[arg(long)]
    pub dry_run: bool,
}

/// Why a study could not run.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The scenario or its `[tune]` table is wrong (exit 96).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The journal could not be read or written (exit 101).
    #[error(transparent)]
    Journal(#[from] journal::JournalError),
    /// A run failed in a way that is not one trial's failure (exit 101).
    #[error(transparent)]
    Run(#[from] RunError),
}

impl TuneError {
    /// Whether the user's input is at fault (exit 96), not the run (exit 101).
    pub fn is_config(&self) -> bool {
        matches!(self, Self::Scenario(_) | Self::Run(RunError::Scenario(_)))
    }
}

/// What a study ended with.
#[derive(Debug, Clone)]
pub struct TuneOutcome {
    /// The study folder (`OUT/<study>`).
    pub dir: PathBuf,
    /// Every trial, in number order.
    pub trials: Vec<Trial>,
    /// Trials marked FAIL on resume (left RUNNING by a worker that died).
    pub resumed_failed: Vec<usize>,
    /// The best complete trial's number.
    pub best: Option<usize>,
    /// Why `best.toml` does not load from the study's folder, where it does not.
    pub best_note: Option<String>,
}

fn invalid(file: &Path, field: &str, expected: &str, found: impl std::fmt::Display) -> TuneError {
    TuneError::Scenario(ScenarioError::new(file, field, expected, found))
}

/// The scenario's `[tune]` table, checked: every distribution sound, every path one the
/// scenario accepts (loaded with the distribution's middle value), the objective's controller
/// evaluated.
pub fn load_spec(file: &Path, set: &[(String, toml::Value)]) -> Result<TuneSpec, TuneError> {
    // After the overrides, so that `-s tune.sampler={kind="random"}` compares samplers.
    let sc = scenario::load(file, set)?;
    let Some(t) = sc.tune.clone() else {
        return Err(invalid(file, "tune", "a [tune] table", "none"));
    };
    let mut spec: TuneSpec = t.try_into().map_err(|e: toml::de::Error| {
        invalid(
            file,
            "tune",
            "a [tune] table as docs/tune.md describes",
            e.message(),
        )
    })?;
    if spec.study.is_empty() {
        spec.study = sc.name.clone();
    }
    if spec.n_trials == 0 {
        return Err(invalid(file, "tune.n_trials", "at least 1", 0));
    }
    if spec.space.is_empty() {
        return Err(invalid(
            file,
            "tune.space",
            "at least one parameter",
            "none",
        ));
    }
    for (path, d) in &spec.space {
        if let Some(why) = d.invalid() {
            return Err(invalid(
                file,
                &format!("tune.space.\"{path}\""),
                &why,
                "this",
            ));
        }
        let (lo, hi) = d.internal_bounds();
        let mut all = set.to_vec();
        all.push((path.clone(), d.value(d.to_internal(0.5 * (lo + hi)))));
        scenario::load(file, &all)?;
    }
    if !sc
        .eval
        .controllers
        .iter()
        .any(|c| c.to_string() == spec.objective.controller)
    {
        return Err(invalid(
            file,
            "tune.objective.controller",
            "one of eval.controllers",
            &spec.objective.controller,
        ));
    }
    Ok(spec)
}

/// The objective of a trial's groups (`None`: no such group, or a value that is not finite).
pub fn objective_value(stats: &[GroupStats], o: &Objective) -> Option<f64> {
    let vals: Vec<f64> = stats
        .iter()
        .filter(|g| {
            g.key.controller == o.controller
                && match &o.variant {
                    Some(v) => &g.key.variant == v,
                    None => g.key.variant != "without_obstacle",
                }
        })
        .filter_map(|g| serde_json::to_value(g).ok()?.get(&o.metric)?.as_f64())
        .collect();
    let v = vals.iter().sum::<f64>() / vals.len() as f64;
    (!vals.is_empty() && v.is_finite()).then_some(v)
}

/// Runs (or resumes) the study of `args.scenario`; `progress` hears one line per finished trial.
pub fn run(args: &TuneArgs, progress: &dyn Fn(&str)) -> Result<TuneOutcome, TuneError> {
    let file = &args.scenario;
    let set = scenario::parse_overrides(&args.set)?;
    let spec = load_spec(file, &set)?;
    let dir = args.out.join(&spec.study);
    if args.dry_run {
        for (k, d) in &spec.space {
            progress(&format!("{k}: {}", d.optuna_json()));
        }
        progress(&format!(
            "study {:?}: {} parameters valid; {} trials would run into {}",
            spec.study,
            spec.space.len(),
            args.trials.unwrap_or(spec.n_trials),
            dir.display()
        ));
        return Ok(TuneOutcome {
            dir,
            trials: vec![],
            resumed_failed: vec![],
            best: None,
            best_note: None,
        });
    }
    let journal = Journal::new(&dir.join("study.log"));
    let (studies, ids) = journal::read(journal.path())?;
    // Trial ids count every study's trials in the file; the next one is their number.
    let mut next_id = ids.iter().map(Vec::len).sum::<usize>();
    let (study_id, mut trials, mut trial_ids) =
        match studies.iter().position(|s| s.name == spec.study) {
            Some(i) => (i, studies[i].trials.clone(), ids[i].clone()),
            None => {
                journal.append(&[journal::create_study(&spec.study, spec.direction)])?;
                (studies.len(), vec![], vec![])
            }
        };
    if let Some(s) = studies.iter().find(|s| s.name == spec.study) {
        if s.direction != spec.direction {
            return Err(invalid(
                file,
                "tune.direction",
                "the direction of the study on disk",
                format!("{:?}", spec.direction),
            ));
        }
    }
    // A trial still RUNNING was left by a worker that died: FAIL, as Optuna's users mark it.
    let mut resumed_failed = Vec::new();
    for (t, &id) in trials.iter_mut().zip(&trial_ids) {
        if t.state == TrialState::Running {
            journal.append(&[journal::finish_trial(id, TrialState::Fail, None)])?;
            t.state = TrialState::Fail;
            resumed_failed.push(t.number);
        }
    }
    let names: Vec<&String> = spec.space.keys().collect();
    let dists: Vec<&Distribution> = spec.space.values().collect();
    let space: Vec<Distribution> = dists.iter().map(|d| (*d).clone()).collect();
    let target = args.trials.unwrap_or(spec.n_trials);
    let sampler = spec.sampler.sampler();
    let sign = match spec.direction {
        Direction::Minimize => 1.0,
        Direction::Maximize => -1.0,
    };
    while trials.len() < target {
        let history: Vec<Observation> = trials
            .iter()
            .filter(|t| t.state == TrialState::Complete)
            .filter_map(|t| {
                let x = names
                    .iter()
                    .zip(&dists)
                    .map(|(n, d)| t.params.get(*n).map(|(v, _)| d.to_sampler_space(*v)))
                    .collect::<Option<Vec<f64>>>()?;
                Some(Observation {
                    x,
                    loss: sign * t.value?,
                })
            })
            .collect();
        let batch = args.jobs.max(1).min(target - trials.len());
        let mut started = Vec::new();
        for _ in 0..batch {
            let number = trials.len() + started.len();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(agents::seed::derive_seed(&[
                "tune",
                &spec.study,
                &spec.seed.to_string(),
                &number.to_string(),
            ]));
            let x = sampler.suggest(&space, &history, &mut rng);
            let params: BTreeMap<String, (f64, Distribution)> = names
                .iter()
                .zip(&dists)
                .zip(&x)
                .map(|((n, d), &x)| ((*n).clone(), (d.to_internal(x), (*d).clone())))
                .collect();
            let run_name = format!("trial-{number:03}");
            let t = Trial {
                number,
                state: TrialState::Running,
                value: None,
                params,
                intermediate: BTreeMap::new(),
                user_attrs: [(
                    "run_dir".to_string(),
                    dir.join(&run_name).display().to_string().into(),
                )]
                .into_iter()
                .collect(),
                datetime_start: Some(journal::now_iso()),
                datetime_complete: None,
            };
            journal.append(&[journal::create_trial(study_id, &t)])?;
            started.push((t, next_id, run_name));
            next_id += 1;
        }
        let threads = if batch > 1 {
            1
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        };
        let results: Vec<Result<Option<f64>, TuneError>> = {
            use rayon::prelude::*;
            started
                .par_iter()
                .map(|(t, _, run_name)| run_trial(args, &set, &spec, t, run_name, threads))
                .collect()
        };
        for ((mut t, id, _), r) in started.into_iter().zip(results) {
            let (state, value) = match r {
                Ok(Some(v)) => (TrialState::Complete, Some(v)),
                Ok(None) => (TrialState::Fail, None),
                Err(e) if e.is_config() => return Err(e),
                Err(_) => (TrialState::Fail, None),
            };
            journal.append(&[journal::finish_trial(id, state, value)])?;
            t.state = state;
            t.value = value;
            t.datetime_complete = Some(journal::now_iso());
            progress(&trial_line(&t));
            trials.push(t);
            trial_ids.push(id);
        }
    }
    let best = trials
        .iter()
        .filter(|t| t.state == TrialState::Complete)
        .filter_map(|t| Some((t.number, sign * t.value?)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(n, _)| n);
    let best_note = match best {
        Some(b) => write_best(file, &set, &trials[b], &dir)?,
        None => None,
    };
    Ok(TuneOutcome {
        dir,
        trials,
        resumed_failed,
        best,
        best_note,
    })
}

/// The overrides of a trial's values, after the command line's.
fn trial_overrides(set: &[(String, toml::Value)], t: &Trial) -> Vec<(String, toml::Value)> {
    let mut all = set.to_vec();
    all.extend(t.params.iter().map(|(k, (v, d))| (k.clone(), d.value(*v))));
    all
}

fn run_trial(
    args: &TuneArgs,
    set: &[(String, toml::Value)],
    spec: &TuneSpec,
    t: &Trial,
    run_name: &str,
    threads: usize,
) -> Result<Option<f64>, TuneError> {
    let req = SweepRequest {
        paths: vec![args.scenario.clone()],
        set: trial_overrides(set, t)
            .into_iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect(),
        test_set: None,
        name: Some(run_name.into()),
        out: args.out.join(&spec.study),
        phase: Phase::All,
        shard: None,
    };
    let planned = sweep::prepare(&req)?;
    let summary = sweep::run_planned(&planned, threads)?;
    if !summary.failed.is_empty() {
        return Ok(None);
    }
    let stats = crate::report::write_report(&planned.run_dir)
        .map(|(s, _)| s)
        .unwrap_or_default();
    Ok(objective_value(&stats, &spec.objective))
}

/// `best.toml`: the scenario with the best trial's values, as a file that `extends` the tuned
/// one and sets them in `[overrides]` (with the command line's `-s` before them), ready to
/// sweep or to extend.
fn write_best(
    file: &Path,
    set: &[(String, toml::Value)],
    t: &Trial,
    dir: &Path,
) -> Result<Option<String>, TuneError> {
    let sc = scenario::load(file, set)?;
    let abs = std::path::absolute(file).unwrap_or_else(|_| file.to_path_buf());
    // Checkpoint paths resolve against the file being run: pinned, so that they hold from
    // the study's folder.
    let pinned: Vec<(String, toml::Value)> = sc
        .agents
        .iter()
        .filter_map(|a| {
            let p = std::path::absolute(a.checkpoint_file(&abs)?).ok()?;
            Some((
                format!("agents.{}.checkpoint", a.name),
                p.display().to_string().into(),
            ))
        })
        .collect();
    let name = sc.name;
    let mut doc = toml::Table::new();
    doc.insert("schema".into(), 1.into());
    doc.insert("extends".into(), abs.display().to_string().into());
    doc.insert("name".into(), format!("{name}-best").into());
    let overrides: toml::Table = pinned.into_iter().chain(trial_overrides(set, t)).collect();
    doc.insert("overrides".into(), overrides.into());
    let body =
        toml::to_string(&doc).map_err(|e| invalid(file, "tune", "a serialisable table", e))?;
    let text =
        format!(
        "# The best trial ({}) of study {:?} over {}: `harness sweep` it, or `extends` it.\n{body}",
        t.number,
        dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        file.display(),
    );
    let path = dir.join("best.toml");
    crate::results::io::write_atomic(&path, text)
        .map_err(|e| TuneError::Run(RunError::Io(e.to_string())))?;
    // Paths that sweep cells assign (e.g. a checkpoint per cell) still resolve against the
    // file being run; where they do not hold from here, say so rather than fail the study.
    Ok(scenario::load(&path, &[])
        .err()
        .map(|e| format!("{e} (copy best.toml beside {} to run it)", file.display())))
}

/// One trial as a line: number, state, value, parameters.
pub fn trial_line(t: &Trial) -> String {
    let state = format!("{:?}", t.state).to_lowercase();
    let value = t.value.map_or("–".into(), |v| format!("{v:.6}"));
    let params: Vec<String> = t
        .params
        .iter()
        .map(|(k, (v, d))| format!("{}={}", k.rsplit('.').next().unwrap_or(k), d.value(*v)))
        .collect();
    format!(
        "trial {:>3} {state:<8} {value:>12}  {}",
        t.number,
        params.join(" ")
    )
}

/// The summary table: every trial with its state, value and parameters, the best marked.
pub fn summary_table(o: &TuneOutcome) -> String {
    let mut names: Vec<&String> = o.trials.iter().flat_map(|t| t.params.keys()).collect();
    names.sort();
    names.dedup();
    let mut s = format!(
        "| trial | state | value | {} |\n",
        names
            .iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    s.push_str(&format!("|---|---|---|{}\n", "---|".repeat(names.len())));
    for t in &o.trials {
        let mark = if Some(t.number) == o.best {
            " (best)"
        } else {
            ""
        };
        let cells: Vec<String> = names
            .iter()
            .map(|n| {
                t.params
                    .get(*n)
                    .map_or("–".into(), |(v, d)| d.value(*v).to_string())
            })
            .collect();
        s.push_str(&format!(
            "| {}{mark} | {} | {} | {} |\n",
            t.number,
            format!("{:?}", t.state).to_lowercase(),
            t.value.map_or("–".into(), |v| format!("{v:.6}")),
            cells.join(" | ")
        ));
    }
    s
}

/// What `harness tune` prints at the end: the trials, the best one and where the study lies.
pub fn report(o: &TuneOutcome) -> String {
    let mut s = summary_table(o);
    if !o.resumed_failed.is_empty() {
        s.push_str(&format!(
            "\nResumed: trials {:?} were left running by a worker that died and are marked FAIL.\n",
            o.resumed_failed
        ));
    }
    match o.best {
        Some(b) => s.push_str(&format!(
            "\nBest: trial {b} ({}), its scenario: {}\n",
            o.trials[b].value.map_or("–".into(), |v| format!("{v:.6}")),
            o.dir.join("best.toml").display()
        )),
        None if o.trials.is_empty() => return String::new(),
        None => s.push_str("\nNo trial completed.\n"),
    }
    if let Some(n) = &o.best_note {
        s.push_str(&format!("Note: {n}\n"));
    }
    s.push_str(&format!(
        "Study (Optuna journal): {}; trial runs: {}/trial-<n>/\n",
        o.dir.join("study.log").display(),
        o.dir.display()
    ));
    s
}
