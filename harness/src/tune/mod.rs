//! `harness tune`: hyperparameter search as the paper ran it with Optuna, declared in the
//! scenario's `[tune]` table. Each trial is an ordinary sweep of the scenario with the trial's
//! values as overrides, into `OUT/<study>/trial-<n>/` (a normal run: report, page and check
//! work on it); the study is stored in Optuna's journal format (`OUT/<study>/study.log`,
//! [`journal`]), which Optuna and optuna-dashboard read and from which a killed tune resumes.
//!
//! The sampler ([`sampler`]) is Optuna's TPE or uniform random search, seeded per trial from
//! (study, seed, trial number), so a study is the same for the same seed and `--jobs`.
//! Trials run `--jobs` at a time: each batch is asked from the same history. The median pruner
//! ([`median_prunes`]) judges the trials' training evaluations as they arrive and stops a
//! trial's training jobs early; `--merge` joins the journals of shards run elsewhere.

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

/// The statistic a study optimises: one column of `summary.json` (`success_rate` — e < 10 mm
/// and no contact —, `e_mean_mm`, `collision_rate`, `reached_rate`, …) of the groups of `controller` and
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
    pub variant: Option<crate::results::Variant>,
}

/// `[tune.sampler]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SamplerSpec {
    /// Optuna's TPE (univariate, or multivariate with `multivariate = true`).
    Tpe {
        /// Random trials before TPE starts.
        #[serde(default = "tpe_startup_trials")]
        n_startup_trials: usize,
        /// Candidates per suggestion.
        #[serde(default = "tpe_ei_candidates")]
        n_ei_candidates: usize,
        /// One joint estimator over every parameter (Optuna's `multivariate=True`).
        #[serde(default)]
        multivariate: bool,
    },
    /// Uniform random search (for comparison).
    Random,
}

/// Optuna's default `n_startup_trials` for TPE.
fn tpe_startup_trials() -> usize {
    10
}
/// Optuna's default `n_ei_candidates`.
fn tpe_ei_candidates() -> usize {
    24
}

impl Default for SamplerSpec {
    fn default() -> Self {
        Self::Tpe {
            n_startup_trials: 10,
            n_ei_candidates: 24,
            multivariate: false,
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
                multivariate,
            } => Sampler::Tpe(TpeConfig {
                n_startup_trials,
                n_ei_candidates,
                multivariate,
                ..TpeConfig::default()
            }),
        }
    }
}

/// What a pruner reads from a training job's periodic evaluation (`train.eval_every`,
/// `train.eval_episodes` episodes with the deterministic policy, in the agent's own
/// environment).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntermediateMetric {
    /// Share of the evaluation episodes that end within 10 mm of the goal (maximise; training's
    /// evaluation does not count contacts, so this is reaching, not success).
    #[default]
    ReachedRate,
    /// Mean undiscounted return (maximise).
    EpisodeReward,
    /// Mean final distance to the goal, mm (minimise).
    FinalDistanceMm,
}

impl IntermediateMetric {
    /// The direction in which the metric improves.
    pub fn direction(self) -> Direction {
        match self {
            Self::ReachedRate | Self::EpisodeReward => Direction::Maximize,
            Self::FinalDistanceMm => Direction::Minimize,
        }
    }

    /// The metric of one evaluation.
    pub fn of(self, e: &agents::train::EvalMetrics) -> f64 {
        match self {
            Self::ReachedRate => crate::runner::reached_share(&e.final_distances),
            Self::EpisodeReward => e.episode_reward,
            Self::FinalDistanceMm => e.final_distance * 1e3,
        }
    }
}

/// `[tune.pruner]`: whether and how trials are stopped early.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PrunerSpec {
    /// Every trial trains to its full budget.
    #[default]
    None,
    /// Optuna's `MedianPruner`: at a training evaluation, stop the trial when its best
    /// intermediate value so far is worse than the median of the complete trials' values at
    /// the same step.
    Median {
        /// Complete trials needed before any trial is pruned.
        #[serde(default = "median_startup_trials")]
        n_startup_trials: usize,
        /// No pruning before this training step.
        #[serde(default)]
        n_warmup_steps: u64,
        /// Judge every this many steps after the warm-up (a multiple of `train.eval_every`).
        #[serde(default = "every_evaluation")]
        interval_steps: u64,
        /// What the intermediate value is; it must improve in the study's `direction`.
        #[serde(default)]
        metric: IntermediateMetric,
        /// The trained agent whose evaluations count (default: every trained agent's).
        #[serde(default)]
        agent: Option<String>,
    },
}

/// Optuna's default `n_startup_trials` for the median pruner.
fn median_startup_trials() -> usize {
    5
}
/// Judge at every evaluation after the warm-up.
fn every_evaluation() -> u64 {
    1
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
    /// The pruner (none by default).
    #[serde(default)]
    pub pruner: PrunerSpec,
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
    /// Journals of this study written elsewhere (shards, each with its own `tune.seed`): write
    /// them as one journal at OUT/<study>/study.log, which must not exist yet, and run
    /// nothing; a later `harness tune` continues the merged study.
    #[arg(long, num_args = 1..)]
    pub merge: Vec<PathBuf>,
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

/// `harness validate`: every file's check, with a study's `[tune]` also checked as `harness tune`
/// would before its first trial. `Err` holds the message of an invalid file.
pub fn validate_files(
    paths: &[PathBuf],
    set: &[String],
) -> Result<Vec<Result<String, String>>, RunError> {
    let overrides = scenario::parse_overrides(set)?;
    let checks = sweep::validate_paths(paths, set)?;
    Ok(checks
        .into_iter()
        .map(|c| match &c {
            sweep::FileCheck::Invalid(_) => Err(c.to_string()),
            sweep::FileCheck::Scenario { file, .. } => {
                let study = scenario::load(file, &overrides).is_ok_and(|sc| sc.tune.is_some());
                match study.then(|| load_spec(file, &overrides).err()).flatten() {
                    Some(e) => Err(format!("error: {e}")),
                    None => Ok(c.to_string()),
                }
            }
            sweep::FileCheck::Fragment(_) => Ok(c.to_string()),
        })
        .collect())
}

/// The scenario's `[tune]` table, checked: every distribution sound, every path one the
/// scenario accepts (loaded with the distribution's middle value), the objective's metric a
/// numeric summary field and its controller evaluated — everything a study would otherwise
/// find out only after its first trial trained.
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
    pruner_valid(file, &spec, &sc)?;
    let metrics = crate::results::summary::numeric_fields();
    if !metrics.contains(&spec.objective.metric) {
        return Err(invalid(
            file,
            "tune.objective.metric",
            &format!("a numeric summary.json field: {}", metrics.join(", ")),
            format!("{:?}", spec.objective.metric),
        ));
    }
    if !sc.controller_labels().contains(&spec.objective.controller) {
        return Err(invalid(
            file,
            "tune.objective.controller",
            "one of eval.controllers",
            &spec.objective.controller,
        ));
    }
    Ok(spec)
}

/// Checks the median pruner of `spec`: a metric that improves in the study's direction, a
/// positive interval, and a trained agent of `sc` whose periodic evaluations it judges.
fn pruner_valid(file: &Path, spec: &TuneSpec, sc: &scenario::Scenario) -> Result<(), TuneError> {
    if let PrunerSpec::Median {
        metric,
        agent,
        interval_steps,
        ..
    } = &spec.pruner
    {
        if metric.direction() != spec.direction {
            return Err(invalid(
                file,
                "tune.pruner.metric",
                &format!(
                    "a metric that improves in the study's direction ({:?})",
                    spec.direction
                ),
                format!("{metric:?}"),
            ));
        }
        if *interval_steps == 0 {
            return Err(invalid(file, "tune.pruner.interval_steps", "at least 1", 0));
        }
        let judged = sc.agents.iter().any(|a| {
            a.checkpoint.is_none()
                && a.process.is_none()
                && a.train.eval_every > 0
                && a.train.eval_episodes > 0
                && agent.as_ref().is_none_or(|n| *n == a.name)
        });
        if !judged {
            return Err(invalid(
                file,
                "tune.pruner",
                "a trained agent (no checkpoint) with train.eval_every > 0 and \
                 train.eval_episodes > 0 whose evaluations it judges",
                "none",
            ));
        }
    }
    Ok(())
}

/// The objective of a trial's groups (`None`: no such group, or a value that is not finite).
pub fn objective_value(stats: &[GroupStats], o: &Objective) -> Option<f64> {
    let vals: Vec<f64> = stats
        .iter()
        .filter(|g| {
            g.key.controller == o.controller
                && match &o.variant {
                    Some(v) => g.key.variant == *v,
                    None => g.key.variant.has_obstacles(),
                }
        })
        .filter_map(|g| serde_json::to_value(g).ok()?.get(&o.metric)?.as_f64())
        .collect();
    let v = crate::stats::mean_std(&vals).0;
    (!vals.is_empty() && v.is_finite()).then_some(v)
}

/// Runs (or resumes) the study of `args.scenario`; `progress` hears one line per finished trial.
pub fn run(args: &TuneArgs, progress: &dyn Fn(&str)) -> Result<TuneOutcome, TuneError> {
    let file = &args.scenario;
    let set = scenario::parse_overrides(&args.set)?;
    let spec = load_spec(file, &set)?;
    let dir = args.out.join(&spec.study);
    if args.dry_run {
        return Ok(dry_run(args, &spec, dir, progress));
    }
    let journal = Journal::new(&dir.join("study.log"));
    let mut study = open_study(args, &spec, &journal, progress)?;
    // A merge runs nothing: it reports the merged study.
    let target = if args.merge.is_empty() {
        args.trials.unwrap_or(spec.n_trials)
    } else {
        study.trials.len()
    };
    let sign = spec.direction.sign();
    while study.trials.len() < target {
        let batch = args.jobs.max(1).min(target - study.trials.len());
        let started = study.start_batch(&spec, &journal, &dir, batch)?;
        let complete: Vec<&BTreeMap<i64, f64>> = study
            .trials
            .iter()
            .filter(|t| t.state == TrialState::Complete)
            .map(|t| &t.intermediate)
            .collect();
        let threads = if batch > 1 {
            1
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        };
        // One thread per trial of the batch; each trial's sweep runs on a pool of its own.
        let trials_pool = rayon::ThreadPoolBuilder::new()
            .num_threads(batch)
            .build()
            .map_err(|e| RunError::Io(e.to_string()))?;
        let results: Vec<(Result<TrialEnd, TuneError>, BTreeMap<i64, f64>)> =
            crate::runner::run_each(&trials_pool, &started, |(t, id, run_name)| {
                let judge = TrialPruner {
                    spec: &spec.pruner,
                    direction: spec.direction,
                    complete: &complete,
                    journal: &journal,
                    trial_id: *id,
                    state: std::sync::Mutex::new(PruneState::default()),
                };
                let r = run_trial(args, &set, &spec, t, run_name, threads, &judge);
                (r, judge.into_values())
            });
        for ((mut t, id, _), (r, intermediate)) in started.into_iter().zip(results) {
            t.intermediate = intermediate;
            finish(&journal, &mut t, id, r)?;
            progress(&trial_line(&t));
            study.trials.push(t);
        }
    }
    let trials = study.trials;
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
    let outcome = TuneOutcome {
        dir,
        trials,
        resumed_failed: study.resumed_failed,
        best,
        best_note,
    };
    write_study_pages(&outcome, &spec, progress);
    Ok(outcome)
}

/// `--dry-run`: the space as Optuna records it and what would run, nothing written.
fn dry_run(args: &TuneArgs, spec: &TuneSpec, dir: PathBuf, progress: &dyn Fn(&str)) -> TuneOutcome {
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
    TuneOutcome {
        dir,
        trials: vec![],
        resumed_failed: vec![],
        best: None,
        best_note: None,
    }
}

/// A study as its journal holds it.
struct Study {
    /// Its index among the journal's studies.
    id: usize,
    trials: Vec<Trial>,
    /// The id the next trial gets: trial ids count every study's trials in the file.
    next_id: usize,
    /// Trials found RUNNING (left by a worker that died) and marked failed.
    resumed_failed: Vec<usize>,
}

/// Opens (or creates) the study of `spec` in `journal`, merging `--merge` journals into a new
/// one first; a trial still RUNNING was left by a worker that died and is marked FAIL, as
/// Optuna's users mark it.
fn open_study(
    args: &TuneArgs,
    spec: &TuneSpec,
    journal: &Journal,
    progress: &dyn Fn(&str),
) -> Result<Study, TuneError> {
    let file = &args.scenario;
    if !args.merge.is_empty() {
        if journal.path().exists() {
            return Err(invalid(
                file,
                "--merge",
                "an --out whose study journal does not exist yet",
                journal.path().display(),
            ));
        }
        let n = journal::merge(&args.merge, &spec.study, journal.path())?;
        progress(&format!(
            "merged {n} trials of study {:?} from {} journals into {}",
            spec.study,
            args.merge.len(),
            journal.path().display()
        ));
    }
    let (studies, ids) = journal::read(journal.path())?;
    let next_id = ids.iter().map(Vec::len).sum::<usize>();
    let (id, mut trials, trial_ids) = match studies.iter().position(|s| s.name == spec.study) {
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
    let mut resumed_failed = Vec::new();
    for (t, &id) in trials.iter_mut().zip(&trial_ids) {
        if t.state == TrialState::Running {
            journal.append(&[journal::finish_trial(id, TrialState::Fail, None)])?;
            t.state = TrialState::Fail;
            resumed_failed.push(t.number);
        }
    }
    Ok(Study {
        id,
        trials,
        next_id,
        resumed_failed,
    })
}

impl Study {
    /// The finished trials as the sampler sees them: (parameters in its space, loss). Pruned
    /// trials count and always fall in the bad group, as Optuna ranks them after every
    /// complete trial.
    fn history(&self, spec: &TuneSpec) -> Vec<Observation> {
        let sign = spec.direction.sign();
        self.trials
            .iter()
            .filter_map(|t| {
                let loss = match t.state {
                    TrialState::Complete => sign * t.value?,
                    TrialState::Pruned => f64::INFINITY,
                    _ => return None,
                };
                let x = spec
                    .space
                    .iter()
                    .map(|(n, d)| t.params.get(n).map(|(v, _)| d.to_sampler_space(*v)))
                    .collect::<Option<Vec<f64>>>()?;
                Some(Observation { x, loss })
            })
            .collect()
    }

    /// Samples and records the next `batch` trials: (trial, journal id, run name) each.
    fn start_batch(
        &mut self,
        spec: &TuneSpec,
        journal: &Journal,
        dir: &Path,
        batch: usize,
    ) -> Result<Vec<(Trial, usize, String)>, TuneError> {
        let history = self.history(spec);
        let space: Vec<Distribution> = spec.space.values().cloned().collect();
        let sampler = spec.sampler.sampler();
        let mut started = Vec::new();
        for _ in 0..batch {
            let number = self.trials.len() + started.len();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(agents::seed::derive_seed(&[
                "tune",
                &spec.study,
                &spec.seed.to_string(),
                &number.to_string(),
            ]));
            let x = sampler.suggest(&space, &history, &mut rng);
            let params: BTreeMap<String, (f64, Distribution)> = spec
                .space
                .iter()
                .zip(&x)
                .map(|((n, d), &x)| (n.clone(), (d.to_internal(x), d.clone())))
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
            journal.append(&[journal::create_trial(self.id, &t)])?;
            started.push((t, self.next_id, run_name));
            self.next_id += 1;
        }
        Ok(started)
    }
}

/// Records how trial `t` (journal id `id`) ended: its state, its value (a pruned trial's is
/// its last intermediate value, as Optuna's) and why it failed. A configuration error ends
/// the study.
fn finish(
    journal: &Journal,
    t: &mut Trial,
    id: usize,
    r: Result<TrialEnd, TuneError>,
) -> Result<(), TuneError> {
    let (state, value, why) = match r {
        Ok(TrialEnd::Complete(v)) => (TrialState::Complete, Some(v), None),
        Ok(TrialEnd::Pruned) => (
            TrialState::Pruned,
            t.intermediate.values().next_back().copied(),
            None,
        ),
        Ok(TrialEnd::Fail(why)) => (TrialState::Fail, None, Some(why)),
        Err(e) if e.is_config() => return Err(e),
        Err(e) => (TrialState::Fail, None, Some(e.to_string())),
    };
    if let Some(why) = why {
        journal.append(&[journal::set_user_attr(id, FAIL_REASON, &why)])?;
        t.user_attrs.insert(FAIL_REASON.into(), why.into());
    }
    journal.append(&[journal::finish_trial(id, state, value)])?;
    t.state = state;
    t.value = value;
    t.datetime_complete = Some(journal::now_iso());
    Ok(())
}

/// `OUT/<study>/trials.md` (what `harness tune` prints) and the study's figures
/// (`study-history.{svg,png}`, `study-params.{svg,png}`). A figure that cannot be drawn is
/// said, not fatal: the journal is the study.
fn write_study_pages(o: &TuneOutcome, spec: &TuneSpec, progress: &dyn Fn(&str)) {
    if let Err(e) = crate::results::io::write_atomic(&o.dir.join("trials.md"), report(o)) {
        progress(&format!("trials.md not written: {e}"));
    }
    use crate::report::figures::study::{StudyFigure, TrialPoint};
    let params: Vec<(String, bool)> = spec
        .space
        .iter()
        .map(|(k, d)| {
            let log = matches!(
                d,
                Distribution::Float { log: true, .. } | Distribution::Int { log: true, .. }
            );
            (k.clone(), log)
        })
        .collect();
    let trials: Vec<TrialPoint> = o
        .trials
        .iter()
        .filter_map(|t| trial_point(t, &params))
        .collect();
    let fig = StudyFigure {
        title: format!("study {}", spec.study),
        objective: format!("{} of {}", spec.objective.metric, spec.objective.controller),
        maximize: spec.direction == Direction::Maximize,
        params,
        trials,
        intermediate: match &spec.pruner {
            PrunerSpec::Median { metric, .. } => Some(format!(
                "{} (training evaluation)",
                serde_json::to_value(metric)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_default()
            )),
            PrunerSpec::None => None,
        },
    };
    use crate::report::figures::save;
    let drawn = [
        save(
            &fig.history(),
            &o.dir,
            "study-history",
            "study",
            "objective per trial",
            true,
        ),
        save(
            &fig.slices(),
            &o.dir,
            "study-params",
            "study",
            "objective per parameter",
            true,
        ),
    ];
    for e in drawn.into_iter().filter_map(Result::err) {
        progress(&format!("study figure not drawn: {e}"));
    }
}

/// A finished trial as the study figures draw it, its parameters in the order of `params`
/// (name, drawn on a log axis); `None` for a trial without a value.
fn trial_point(
    t: &Trial,
    params: &[(String, bool)],
) -> Option<crate::report::figures::study::TrialPoint> {
    use crate::report::figures::study::{TrialMark, TrialPoint};
    let mark = match t.state {
        TrialState::Complete => TrialMark::Complete,
        TrialState::Pruned => TrialMark::Pruned,
        _ => return None,
    };
    let params = params
        .iter()
        .map(|(k, _)| {
            t.params
                .get(k)
                .map_or(f64::NAN, |(v, d)| match d.value(*v) {
                    toml::Value::Integer(i) => i as f64,
                    toml::Value::Float(x) => x,
                    _ => *v, // a choice that is not a number: its index
                })
        })
        .collect();
    Some(TrialPoint {
        number: t.number,
        value: t.value?,
        mark,
        params,
        intermediate: t.intermediate.iter().map(|(&s, &v)| (s, v)).collect(),
    })
}

/// The overrides of a trial's values, after the command line's.
fn trial_overrides(set: &[(String, toml::Value)], t: &Trial) -> Vec<(String, toml::Value)> {
    let mut all = set.to_vec();
    all.extend(t.params.iter().map(|(k, (v, d))| (k.clone(), d.value(*v))));
    all
}

/// The trial user attribute (Optuna's `user_attrs`) that says why a trial failed.
pub const FAIL_REASON: &str = "fail_reason";

/// Why a trial failed, where the journal says.
fn fail_reason(t: &Trial) -> Option<&str> {
    t.user_attrs.get(FAIL_REASON).and_then(|v| v.as_str())
}

/// How a trial's run ended.
enum TrialEnd {
    /// Every job done; the objective's value.
    Complete(f64),
    /// The pruner stopped its training.
    Pruned,
    /// A job failed, or the objective has no finite value: why, for the trial table and the
    /// journal.
    Fail(String),
}

/// What a running trial's pruner has heard.
#[derive(Default)]
struct PruneState {
    /// Step → the judged training jobs' values at that step, as they arrive.
    reports: BTreeMap<i64, Vec<f64>>,
    /// Step → the trial's intermediate value (the mean over its judged jobs).
    values: BTreeMap<i64, f64>,
    /// Whether the trial was pruned.
    pruned: bool,
}

/// The pruner of one running trial: it collects the periodic evaluations of the trial's
/// judged training jobs (one per seed and cell), writes their mean at each step to the journal
/// as the trial's intermediate value once every judged job has reported that step, and applies
/// Optuna's median rule to it.
struct TrialPruner<'a> {
    spec: &'a PrunerSpec,
    direction: Direction,
    /// Intermediate values of the trials complete when this batch started.
    complete: &'a [&'a BTreeMap<i64, f64>],
    journal: &'a Journal,
    trial_id: usize,
    state: std::sync::Mutex<PruneState>,
}

impl TrialPruner<'_> {
    /// Whether the trial's jobs for `agent` are judged at all.
    fn judges(&self, agent: &str) -> bool {
        match self.spec {
            PrunerSpec::None => false,
            PrunerSpec::Median { agent: a, .. } => a.as_deref().is_none_or(|a| a == agent),
        }
    }

    /// Hears one judged job's evaluation at `step`; true when the trial is pruned (now or
    /// before). `n_jobs`: the trial's judged training jobs.
    fn hear(&self, step: u64, value: f64, n_jobs: usize) -> bool {
        let PrunerSpec::Median {
            n_startup_trials,
            n_warmup_steps,
            interval_steps,
            ..
        } = self.spec
        else {
            return false;
        };
        let Ok(mut st) = self.state.lock() else {
            return false;
        };
        if st.pruned {
            return true;
        }
        let step = step as i64;
        let got = st.reports.entry(step).or_default();
        got.push(value);
        if got.len() < n_jobs {
            return false;
        }
        let mean = got.iter().sum::<f64>() / got.len() as f64;
        st.values.insert(step, mean);
        // The journal is the study's record, not the run's: a failed write loses one
        // intermediate value, never the trial.
        let _ = self
            .journal
            .append(&[journal::intermediate(self.trial_id, step, mean)]);
        st.pruned = median_prunes(
            &st.values,
            step,
            self.complete,
            self.direction,
            *n_startup_trials,
            *n_warmup_steps as i64,
            *interval_steps as i64,
        );
        st.pruned
    }

    fn into_values(self) -> BTreeMap<i64, f64> {
        self.state
            .into_inner()
            .map(|s| s.values)
            .unwrap_or_default()
    }
}

/// Optuna's `MedianPruner` (`PercentilePruner` at 50 %): prune at `step` when at least
/// `n_startup` trials are complete, the warm-up is over, the step is on the interval, and the
/// trial's best value so far is worse than the median of the complete trials' values at that
/// step (a trial with no finite value yet is pruned; no complete trial with a value at that step
/// prunes nothing).
pub fn median_prunes(
    values: &BTreeMap<i64, f64>,
    step: i64,
    complete: &[&BTreeMap<i64, f64>],
    direction: Direction,
    n_startup: usize,
    n_warmup: i64,
    interval: i64,
) -> bool {
    if complete.len() < n_startup || step < n_warmup || (step - n_warmup) % interval.max(1) != 0 {
        return false;
    }
    let finite = values.values().copied().filter(|v| v.is_finite());
    let best = match direction {
        Direction::Maximize => finite.fold(f64::NAN, f64::max),
        Direction::Minimize => finite.fold(f64::NAN, f64::min),
    };
    let mut others: Vec<f64> = complete
        .iter()
        .filter_map(|t| t.get(&step).copied())
        .filter(|v| v.is_finite())
        .collect();
    if others.is_empty() {
        return false;
    }
    if best.is_nan() {
        return true;
    }
    others.sort_by(f64::total_cmp);
    let n = others.len();
    let median = if n % 2 == 1 {
        others[n / 2]
    } else {
        0.5 * (others[n / 2 - 1] + others[n / 2])
    };
    match direction {
        Direction::Maximize => best < median,
        Direction::Minimize => best > median,
    }
}

fn run_trial(
    args: &TuneArgs,
    set: &[(String, toml::Value)],
    spec: &TuneSpec,
    t: &Trial,
    run_name: &str,
    threads: usize,
    judge: &TrialPruner,
) -> Result<TrialEnd, TuneError> {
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
    let judged = |j: &crate::runner::Job| match &j.kind {
        crate::runner::JobKind::Train { agent } => judge.judges(agent),
        crate::runner::JobKind::Eval => false,
    };
    let n_jobs = planned.jobs.iter().filter(|j| judged(j)).count();
    let metric = match spec.pruner {
        PrunerSpec::Median { metric, .. } => metric,
        PrunerSpec::None => IntermediateMetric::default(),
    };
    let prune = |j: &crate::runner::Job, _: &str, e: &agents::train::EvalMetrics| {
        judged(j) && judge.hear(e.step, metric.of(e), n_jobs)
    };
    let pruner: sweep::Pruner = &prune;
    let summary = sweep::run_planned_pruned(&planned, threads, Some(pruner))?;
    if let Some(first) = summary.failed.first() {
        return Ok(TrialEnd::Fail(format!(
            "{} of its jobs failed, first {first}",
            summary.failed.len()
        )));
    }
    if summary.pruned > 0 {
        return Ok(TrialEnd::Pruned);
    }
    let stats = crate::report::write_report(&planned.run_dir)
        .map(|w| w.stats)
        .unwrap_or_default();
    Ok(objective_value(&stats, &spec.objective).map_or_else(
        || {
            TrialEnd::Fail(format!(
                "no finite {} of {} in the trial's summary",
                spec.objective.metric, spec.objective.controller
            ))
        },
        TrialEnd::Complete,
    ))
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
    // Checkpoint, warm-start and ensemble paths resolve against the file being run: pinned,
    // so that they hold from the study's folder.
    let absolute = |p: PathBuf| {
        Some(toml::Value::from(
            std::path::absolute(p).ok()?.display().to_string(),
        ))
    };
    let pin_all = |a: &scenario::AgentSpec| {
        let key = |field: &str| format!("agents.{}.{field}", a.name);
        let members: Option<Vec<toml::Value>> =
            a.ensemble_files(&abs).into_iter().map(absolute).collect();
        [
            a.checkpoint_file(&abs)
                .and_then(absolute)
                .map(|v| (key("checkpoint"), v)),
            a.warm_start_file(&abs)
                .and_then(absolute)
                .map(|v| (key("warm_start"), v)),
            members
                .filter(|m| !m.is_empty())
                .map(|m| (key("ensemble"), toml::Value::Array(m))),
        ]
    };
    let pinned: Vec<(String, toml::Value)> = sc.agents.iter().flat_map(pin_all).flatten().collect();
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
    let why = fail_reason(t).map_or(String::new(), |w| format!("  ({w})"));
    format!(
        "trial {:>3} {state:<8} {value:>12}  {}{why}",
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
        let why = fail_reason(t).map_or(String::new(), |w| format!(": {w}"));
        s.push_str(&format!(
            "| {}{mark} | {}{why} | {} | {} |\n",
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

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(v: &[(i64, f64)]) -> BTreeMap<i64, f64> {
        v.iter().copied().collect()
    }

    #[test]
    fn the_median_rule_prunes_a_trial_whose_best_so_far_is_below_the_median_at_that_step() {
        let others = [
            steps(&[(1000, 0.2), (2000, 0.5)]),
            steps(&[(1000, 0.3), (2000, 0.6)]),
            steps(&[(1000, 0.4), (2000, 0.7)]),
        ];
        let complete: Vec<&BTreeMap<i64, f64>> = others.iter().collect();
        let max = Direction::Maximize;
        let prunes = |v: &[(i64, f64)], step, startup, warmup| {
            median_prunes(&steps(v), step, &complete, max, startup, warmup, 1)
        };
        // Median at 2000 is 0.6.
        assert!(prunes(&[(1000, 0.1), (2000, 0.55)], 2000, 3, 0));
        assert!(!prunes(&[(1000, 0.1), (2000, 0.65)], 2000, 3, 0));
        // Optuna judges the best value so far, not the latest.
        assert!(!prunes(&[(1000, 0.9), (2000, 0.0)], 2000, 3, 0));
        // Too few complete trials, or still warming up: never.
        assert!(!prunes(&[(1000, 0.1), (2000, 0.55)], 2000, 4, 0));
        assert!(!prunes(&[(1000, 0.1), (2000, 0.55)], 2000, 3, 2001));
        // No complete trial has a value at this step: nothing to compare with.
        assert!(!prunes(&[(3000, 0.0)], 3000, 3, 0));
        // Minimising mirrors it: median 0.6, a best of 0.65 is worse.
        let min = |v: &[(i64, f64)]| {
            median_prunes(&steps(v), 2000, &complete, Direction::Minimize, 3, 0, 1)
        };
        assert!(min(&[(2000, 0.65)]));
        assert!(!min(&[(2000, 0.55)]));
        // Even count: the mean of the middle two (0.5 and 0.7 at 2000: 0.6).
        let two = [&others[0], &others[2]];
        assert!(median_prunes(
            &steps(&[(2000, 0.59)]),
            2000,
            &two,
            max,
            2,
            0,
            1
        ));
        assert!(!median_prunes(
            &steps(&[(2000, 0.61)]),
            2000,
            &two,
            max,
            2,
            0,
            1
        ));
        // Off the interval (every 2000 steps after a warm-up of 0): not judged at 1000.
        assert!(!median_prunes(
            &steps(&[(1000, 0.0)]),
            1000,
            &complete,
            max,
            3,
            0,
            2000
        ));
    }

    #[test]
    fn best_toml_pins_an_agents_checkpoint_and_ensemble_so_they_hold_from_the_study_folder() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let src = tmp.path().join("src");
        let study = tmp.path().join("study");
        std::fs::create_dir_all(&src).expect("src");
        std::fs::create_dir_all(&study).expect("study");
        for f in ["c.safetensors", "m.safetensors"] {
            std::fs::write(src.join(f), b"x").expect("member");
        }
        let file = src.join("s.toml");
        std::fs::write(
            &file,
            "schema = 1\nname = \"s\"\n[testset]\ngenerate = { n = 1, seed = 1 }\n[[agents]]\nname = \"a\"\ncheckpoint = \"c.safetensors\"\nensemble = [\"m.safetensors\"]\n",
        )
        .expect("scenario");
        let t = Trial {
            number: 3,
            state: TrialState::Complete,
            value: Some(1.0),
            params: BTreeMap::new(),
            intermediate: BTreeMap::new(),
            user_attrs: Default::default(),
            datetime_start: None,
            datetime_complete: None,
        };
        let note = write_best(&file, &[], &t, &study).expect("written");
        assert_eq!(note, None, "best.toml loads from the study's folder");
        // Control: the same file copied to the study's folder without pinning does not load.
        let copy = study.join("copy.toml");
        std::fs::copy(&file, &copy).expect("copy");
        let e = scenario::load(&copy, &[]).expect_err("relative members do not hold there");
        assert_eq!(e.field, "agents[0].checkpoint", "{e}");
        let best = scenario::load(&study.join("best.toml"), &[]).expect("best.toml");
        assert_eq!(
            best.agents[0].ensemble_files(&study.join("best.toml")),
            vec![src.join("m.safetensors")]
        );
    }
}
