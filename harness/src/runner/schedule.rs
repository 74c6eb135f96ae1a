//! The scheduler: runs a plan's jobs in three phases on a thread pool, skips finished ones,
//! refuses changed ones, and keeps each job's status record (`job-<kind>.json`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::eval_job::run_eval;
use super::train_job::{run_train, Trained};
use super::{provenance, Job, JobKind, RunError};
use crate::results::io::{read_json, write_atomic, write_json};
use crate::results::record::{JobRecord, JobState, Provenance};

/// What happened to a job in this invocation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Ran and finished; an eval job says its headline result in one line.
    Done(Option<String>),
    /// Already finished with the same configuration.
    Skipped,
    /// Ended early by the pruner of `harness tune` (a train job), or not run because its
    /// training was (an eval job).
    Pruned,
}

/// Whether the job is already done with the same configuration; an error when done with
/// another one.
fn already_done(job: &Job) -> Result<bool, RunError> {
    Ok(done_record(job)?.is_some())
}

/// The record of a job already done with the same configuration; an error when done with
/// another one.
fn done_record(job: &Job) -> Result<Option<JobRecord>, RunError> {
    let path = job.status_path();
    if !path.exists() {
        return Ok(None);
    }
    let Ok(st) = read_json::<JobRecord>(&path) else {
        return Ok(None); // unreadable record: redo the job
    };
    if st.status != JobState::Done {
        return Ok(None);
    }
    if st.config_hash != job.config_hash {
        return Err(RunError::Changed {
            dir: job.dir.clone(),
            old: st.config_hash,
            new: job.config_hash.clone(),
        });
    }
    Ok(Some(st))
}

/// Where a sweep tells what it is doing.
pub trait Progress: Sync {
    /// After each job: (jobs finished, jobs in all, the job's name, its outcome).
    fn job_done(&self, finished: usize, total: usize, job: &str, what: &str);
    /// While a job runs, at most once per [`Progress::status_every`]: where it stands.
    fn job_status(&self, job: &str, status: &str);
    /// How often a running job reports.
    fn status_every(&self) -> std::time::Duration;
    /// After each periodic evaluation of a training job (`train.eval_every`): whether to end
    /// the job now. `harness tune`'s pruner answers; a sweep never prunes.
    fn prune(&self, _job: &Job, _agent: &str, _eval: &agents::train::EvalMetrics) -> bool {
        false
    }
}

fn run_job(
    job: &Job,
    provenance: &Provenance,
    progress: &dyn Progress,
) -> Result<Outcome, RunError> {
    let io = |e: crate::results::ResultsError| RunError::Io(e.to_string());
    if let Some(mut done) = done_record(job)? {
        // `[report]` is not part of the configuration: a finished job takes the pool and
        // headline the scenario names now, so a regrouped report needs no rerun.
        let report = job.report_spec();
        if (&done.pool, &done.headline) != (&report.pool, &report.headline) {
            (done.pool, done.headline) = (report.pool, report.headline);
            write_json(&job.status_path(), &done).map_err(io)?;
        }
        return Ok(Outcome::Skipped);
    }
    let frozen = toml::to_string(&job.scenario).map_err(|e| RunError::Io(e.to_string()))?;
    write_atomic(&job.dir.join("config.toml"), &frozen).map_err(io)?;
    let report = job.report_spec();
    let mut record = JobRecord {
        status: JobState::Running,
        config_hash: job.config_hash.clone(),
        job: job.name(),
        scenario: job.scenario.name.clone(),
        cell: job.cell.id.clone(),
        assignments: job.cell.recorded(),
        axes: Some(job.cell.axes.clone()),
        cell_about: job.cell.about.clone(),
        seed: job.seed,
        kind: match job.kind {
            JobKind::Train { .. } => "train".into(),
            JobKind::Eval => "eval".into(),
        },
        regress: match job.kind {
            JobKind::Train { .. } => Vec::new(),
            JobKind::Eval => job.scenario.regress.clone(),
        },
        pool: report.pool,
        headline: report.headline,
        systems: match job.kind {
            JobKind::Train { .. } => Default::default(),
            JobKind::Eval => job.scenario.systems.clone(),
        },
        provenance: provenance.clone(),
        wall_s: 0.0,
        error: None,
    };
    write_json(&job.status_path(), &record).map_err(io)?;
    let t0 = std::time::Instant::now();
    let r = match &job.kind {
        JobKind::Train { agent } => match run_train(job, agent, progress) {
            Ok(Trained::Done) => Ok(None),
            Ok(Trained::Pruned) => {
                record.wall_s = t0.elapsed().as_secs_f64();
                record.status = JobState::Pruned;
                write_json(&job.status_path(), &record).map_err(io)?;
                return Ok(Outcome::Pruned);
            }
            Err(e) => Err(e),
        },
        JobKind::Eval => run_eval(job, progress),
    };
    record.wall_s = t0.elapsed().as_secs_f64();
    match r {
        Ok(note) => {
            record.status = JobState::Done;
            write_json(&job.status_path(), &record).map_err(io)?;
            Ok(Outcome::Done(note))
        }
        Err(why) => {
            record.status = JobState::Failed;
            record.error = Some(why.clone());
            write_json(&job.status_path(), &record).map_err(io)?;
            Err(RunError::Job {
                job: job.name(),
                why,
            })
        }
    }
}

/// Summary of a sweep.
#[derive(Debug, Clone, Default)]
pub struct SweepSummary {
    /// Jobs run now.
    pub done: usize,
    /// Jobs skipped as already finished.
    pub skipped: usize,
    /// Jobs that failed (their errors).
    pub failed: Vec<String>,
    /// Jobs pruned by `harness tune` (train jobs stopped early and the eval jobs they fed).
    pub pruned: usize,
}

/// Runs `f` on every item on `pool`'s threads, each thread taking the next item once it is
/// free, and returns the results in item order. Not `par_iter`: a rayon worker that waits on
/// another pool (polars writes its CSV and Parquet files on its own) steals work from its own
/// pool meanwhile, so a job stalled for another job's whole length and more jobs ran at once
/// than there are threads. Here each thread runs one loop and there is nothing to steal.
pub(crate) fn run_each<T: Sync, R: Send>(
    pool: &rayon::ThreadPool,
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<R>>> =
        items.iter().map(|_| Default::default()).collect();
    pool.broadcast(|_| loop {
        let i = next.fetch_add(1, Ordering::SeqCst);
        let Some(item) = items.get(i) else { break };
        let r = f(item);
        if let Ok(mut slot) = slots[i].lock() {
            *slot = Some(r);
        }
    });
    // An item that panics re-panics out of `broadcast`, so here every slot is set.
    slots
        .into_iter()
        .filter_map(|s| s.into_inner().ok().flatten())
        .collect()
}

/// What the sweep's display says of a finished job.
fn describe(r: &Result<Outcome, RunError>) -> String {
    match r {
        Ok(Outcome::Done(None)) => "done".to_string(),
        Ok(Outcome::Done(Some(note))) => format!("done: {note}"),
        Ok(Outcome::Skipped) => "skipped (already done)".to_string(),
        Ok(Outcome::Pruned) => "pruned".to_string(),
        Err(e) => format!("FAILED: {e}"),
    }
}

/// Runs the jobs in three phases, each in parallel on `threads`: eval jobs that need no
/// training of this sweep (committed agents, classical controllers: results within seconds),
/// then train jobs, then the eval jobs of what was trained.
/// `progress` hears of each finished job and, while one trains, of where it stands.
pub fn run(
    jobs: &[Job],
    threads: usize,
    progress: &dyn Progress,
) -> Result<SweepSummary, RunError> {
    // Refuse a changed configuration before doing any work.
    for j in jobs {
        already_done(j)?;
    }
    let provenance = provenance::provenance();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| RunError::Io(e.to_string()))?;
    let total = jobs.len();
    let finished = AtomicUsize::new(0);
    let mut summary = SweepSummary::default();
    let trained: std::collections::HashSet<&Path> = jobs
        .iter()
        .filter(|j| matches!(j.kind, JobKind::Train { .. }))
        .map(|j| j.dir.as_path())
        .collect();
    let phase_of = |j: &Job| match j.kind {
        JobKind::Eval if !trained.contains(j.dir.as_path()) => 0,
        JobKind::Train { .. } => 1,
        JobKind::Eval => 2,
    };
    // Run directories of train jobs the pruner stopped: their eval jobs do not run.
    let pruned_dirs = std::sync::Mutex::new(std::collections::HashSet::<PathBuf>::new());
    let was_pruned = |j: &Job| pruned_dirs.lock().is_ok_and(|s| s.contains(&j.dir));
    for phase in 0..3 {
        let phase_jobs: Vec<&Job> = jobs.iter().filter(|j| phase_of(j) == phase).collect();
        let one = |j: &Job| {
            let r = if matches!(j.kind, JobKind::Eval) && was_pruned(j) {
                Ok(Outcome::Pruned)
            } else {
                run_job(j, &provenance, progress)
            };
            if let (Ok(Outcome::Pruned), Ok(mut s)) = (&r, pruned_dirs.lock()) {
                s.insert(j.dir.clone());
            }
            let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
            progress.job_done(n, total, &j.name(), &describe(&r));
            r
        };
        // Jobs on hardware backends run one after another (one robot), and none starts after
        // one of them failed: a fault on a real arm wants a person, not the next job.
        let (exclusive, parallel): (Vec<&Job>, Vec<&Job>) = phase_jobs
            .into_iter()
            .partition(|j| j.scenario.backend.exclusive() && matches!(j.kind, JobKind::Eval));
        let mut outcomes: Vec<Result<Outcome, RunError>> = run_each(&pool, &parallel, |j| one(j));
        let mut stopped = false;
        for j in exclusive {
            if stopped {
                outcomes.push(Err(RunError::Job {
                    job: j.name(),
                    why: "not started after an earlier hardware job failed".into(),
                }));
                continue;
            }
            let r = one(j);
            stopped = r.is_err();
            outcomes.push(r);
        }
        for o in outcomes {
            match o {
                Ok(Outcome::Done(_)) => summary.done += 1,
                Ok(Outcome::Skipped) => summary.skipped += 1,
                Ok(Outcome::Pruned) => summary.pruned += 1,
                Err(RunError::Changed { .. }) => return o.map(|_| summary),
                Err(e) => summary.failed.push(e.to_string()),
            }
        }
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_waiting_on_another_pool_does_not_let_its_thread_start_the_next_job() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build();
        let other = rayon::ThreadPoolBuilder::new().num_threads(1).build();
        let (Ok(pool), Ok(other)) = (pool, other) else {
            panic!("thread pools")
        };
        let events = std::sync::Mutex::new(Vec::new());
        let log = |e: (&'static str, u32)| events.lock().map(|mut v| v.push(e)).is_ok();
        let out = run_each(&pool, &[0u32, 1, 2], |&k| {
            log(("start", k));
            // What polars' CSV writer does from inside a job.
            other.install(|| std::thread::sleep(std::time::Duration::from_millis(20)));
            log(("end", k));
            k * 10
        });
        assert_eq!(out, [0, 10, 20], "results in item order");
        let events = events.into_inner().unwrap_or_default();
        let want: Vec<_> = (0..3).flat_map(|k| [("start", k), ("end", k)]).collect();
        assert_eq!(events, want, "one job at a time on one thread");
    }
}
