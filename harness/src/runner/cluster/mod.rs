//! Sweeps beyond one machine: shards of a sweep, merging their run directories, and Slurm
//! array jobs (`docs/cluster.md`).
//!
//! A job's identity is the hash of its resolved configuration, seed and kind (its
//! `config_hash`), so every process that expands the same scenarios plans the same jobs, in the
//! same order. A shard is a share of the sweep's *job directories* (scenario × cell × seed),
//! not of its jobs: an eval job reads the checkpoints its directory's train jobs write, so a
//! directory's train and eval jobs always run in one shard, train first, and no shard waits on
//! another. Each shard writes its own run directory, `OUT/NAME-shard-I-of-N`, with the whole
//! sweep's `plan.json`; `harness merge` puts the shards together and names what is missing.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use super::plan::hash_hex;
use super::Job;
use crate::results::io::{read_frame, read_json, write_atomic};
use crate::results::plan::{PlanFile, PlannedJob, PLAN_FILE};
use crate::results::record::{JobRecord, JobState};

mod slurm;
pub use slurm::{
    sbatch, shell_quote, slurm_command, submit, SlurmArgs, SlurmError, SlurmOutcome, SlurmRequest,
    SlurmScripts,
};

/// A share of a sweep: shard `index` of `count` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0 ≤ index < count.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// `I/N`, with 0 ≤ I < N.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?}: expected I/N with 0 <= I < N (e.g. 0/3)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        Shard::new(index, count).ok_or_else(bad)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The environment variable that fixes the shard count of an array job (what `harness slurm`
/// sets, so that resubmitting some of the array's indices keeps the original shards).
pub const SHARD_COUNT_VAR: &str = "HARNESS_SHARD_COUNT";

impl Shard {
    /// Shard `index` of `count`, when 0 ≤ index < count.
    pub fn new(index: usize, count: usize) -> Option<Self> {
        (count > 0 && index < count).then_some(Self { index, count })
    }

    /// The shard of an array task, from its environment (`var` looks a variable up):
    /// - with `HARNESS_SHARD_COUNT` = N: index `SLURM_ARRAY_TASK_ID`, else
    ///   `JOB_COMPLETION_INDEX` (a Kubernetes Indexed Job), count N;
    /// - else Slurm's own: index `SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN`, count
    ///   `SLURM_ARRAY_TASK_COUNT` (or `MAX − MIN + 1`).
    pub fn from_env(var: &dyn Fn(&str) -> Option<String>) -> Result<Self, String> {
        let num = |name: &str| -> Result<Option<usize>, String> {
            var(name)
                .map(|v| {
                    v.trim()
                        .parse::<usize>()
                        .map_err(|_| format!("{name}={v:?}: expected a non-negative integer"))
                })
                .transpose()
        };
        let out_of_range = |i: usize, n: usize| {
            format!("shard index {i} is not below the shard count {n} (from the environment)")
        };
        if let Some(n) = num(SHARD_COUNT_VAR)? {
            let i = match (num("SLURM_ARRAY_TASK_ID")?, num("JOB_COMPLETION_INDEX")?) {
                (Some(i), _) | (None, Some(i)) => i,
                (None, None) => {
                    return Err(format!(
                        "{SHARD_COUNT_VAR} is set but neither SLURM_ARRAY_TASK_ID nor \
                         JOB_COMPLETION_INDEX is"
                    ))
                }
            };
            return Shard::new(i, n).ok_or_else(|| out_of_range(i, n));
        }
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let count = match (num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MAX")?) {
                (Some(c), _) => c,
                (None, Some(max)) => max + 1 - min.min(max),
                (None, None) => {
                    return Err("SLURM_ARRAY_TASK_ID without SLURM_ARRAY_TASK_COUNT or \
                                SLURM_ARRAY_TASK_MAX"
                        .into())
                }
            };
            let i = id.checked_sub(min).ok_or_else(|| out_of_range(id, count))?;
            return Shard::new(i, count).ok_or_else(|| out_of_range(i, count));
        }
        if num("JOB_COMPLETION_INDEX")?.is_some() {
            return Err(format!(
                "JOB_COMPLETION_INDEX needs {SHARD_COUNT_VAR} (the Indexed Job's completions)"
            ));
        }
        Err(format!(
            "--shard-from-env: no array task in the environment (SLURM_ARRAY_TASK_ID, or \
             JOB_COMPLETION_INDEX with {SHARD_COUNT_VAR})"
        ))
    }

    /// The run directory name of this shard of sweep `name`.
    pub fn run_name(&self, name: &str) -> String {
        format!("{name}-shard-{}-of-{}", self.index, self.count)
    }
}

/// The key of a job's directory: jobs with the same key run in one shard.
fn group_key(job: &Job) -> String {
    hash_hex(&[&job.scenario.name, &job.cell.id, &job.seed.to_string()])
}

/// The shard of each of `jobs` among `count`: the job directories, sorted by their key, are
/// dealt round-robin, so the shards differ by at most one directory.
pub fn assign(jobs: &[Job], count: usize) -> Vec<usize> {
    let keys: BTreeSet<String> = jobs.iter().map(group_key).collect();
    let index: BTreeMap<String, usize> = keys
        .into_iter()
        .enumerate()
        .map(|(i, k)| (k, i % count.max(1)))
        .collect();
    jobs.iter().map(|j| index[&group_key(j)]).collect()
}

/// Number of job directories (the most shards a sweep can use).
pub fn directories(jobs: &[Job]) -> usize {
    jobs.iter().map(group_key).collect::<BTreeSet<_>>().len()
}

/// The plan entries of `jobs` (all of a sweep's, `shards` their shard of `count`), with
/// directories relative to `run_dir`.
pub fn plan_entries(
    jobs: &[Job],
    shards: &[usize],
    count: usize,
    run_dir: &Path,
) -> Vec<PlannedJob> {
    jobs.iter()
        .zip(shards)
        .map(|(j, &shard)| PlannedJob {
            dir: j
                .dir
                .strip_prefix(run_dir)
                .unwrap_or(&j.dir)
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/"),
            job: j.name(),
            id: j.config_hash.clone(),
            record: j
                .status_path()
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            shard,
            shards: count,
        })
        .collect()
}

/// Why runs cannot be merged. All are the user's: exit 96.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// A source is not a run directory with a plan.
    #[error("{dir}: not a run directory of this harness (no readable {PLAN_FILE}: {why})")]
    NoPlan {
        /// The source.
        dir: PathBuf,
        /// Cause.
        why: String,
    },
    /// The same job was planned with different configurations.
    #[error("job {job}: different configuration in {a} (id {id_a}) and {b} (id {id_b})")]
    Configuration {
        /// Job name.
        job: String,
        /// First source.
        a: PathBuf,
        /// Its job id.
        id_a: String,
        /// Second source.
        b: PathBuf,
        /// Its job id.
        id_b: String,
    },
    /// The same job finished with different results.
    #[error("job {job} (id {id}): different results in {a} and {b} ({what})")]
    Results {
        /// Job name.
        job: String,
        /// Job id.
        id: String,
        /// First source.
        a: PathBuf,
        /// Second source.
        b: PathBuf,
        /// What differs.
        what: String,
    },
    /// The output is one of the sources, or a file could not be read or written.
    #[error("{0}")]
    Io(String),
}

/// What a merge found and did.
#[derive(Debug, Clone, Default)]
pub struct MergeReport {
    /// Jobs in the merged plan.
    pub planned: usize,
    /// Jobs done in some source, now in the merged run.
    pub done: usize,
    /// Jobs no source finished: (job name, the shard it belongs to, of how many).
    pub missing: Vec<(String, usize, usize)>,
    /// Jobs that failed and did not finish anywhere: (job name, error).
    pub failed: Vec<(String, String)>,
    /// Files copied.
    pub files: usize,
}

impl MergeReport {
    /// The shards to run again (of the sweep's shard count), sorted.
    pub fn shards_to_rerun(&self) -> Vec<usize> {
        let set: BTreeSet<usize> = self.missing.iter().map(|m| m.1).collect();
        set.into_iter().collect()
    }

    /// The `--array=` list of the shards to run again (`None` when complete).
    pub fn array_list(&self) -> Option<String> {
        let s = self.shards_to_rerun();
        (!s.is_empty()).then(|| {
            s.iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(",")
        })
    }

    /// What `harness merge` prints: the counts, each failed and missing job, and for missing
    /// ones the resubmission (`sbatch --array=L …/array.sbatch` when `sources` lie where
    /// `harness slurm` puts them, two levels below the script).
    pub fn describe(&self, sources: &[PathBuf], out: &Path) -> String {
        let mut s = format!(
            "merged {} of {} jobs ({} files) into {}\n",
            self.done,
            self.planned,
            self.files,
            out.display()
        );
        for (job, why) in &self.failed {
            s.push_str(&format!("  failed: {job}: {why}\n"));
        }
        for (job, shard, shards) in &self.missing {
            s.push_str(&format!("  missing: {job} (shard {shard} of {shards})\n"));
        }
        if let Some(list) = self.array_list() {
            let script = sources
                .iter()
                .filter_map(|d| d.parent()?.parent().map(|p| p.join("array.sbatch")))
                .find(|p| p.is_file());
            match script {
                Some(p) => s.push_str(&format!(
                    "resubmit: sbatch --array={list} {}\n",
                    p.display()
                )),
                None => s.push_str(&format!("resubmit the shards --array={list}\n")),
            }
        }
        s
    }
}

/// The record of `job` in `dir` when it finished with the planned id.
fn done_record(dir: &Path, job: &PlannedJob) -> Option<JobRecord> {
    let r: JobRecord = read_json(&dir.join(&job.dir).join(&job.record)).ok()?;
    (r.status == JobState::Done && r.config_hash == job.id).then_some(r)
}

/// Whether the results of the finished `job` in two runs are the same: for an eval job the
/// episode table without its wall times, for a train job the networks of each checkpoint.
fn same_results(a: &Path, b: &Path, job: &PlannedJob) -> Result<(), String> {
    let (da, db) = (a.join(&job.dir), b.join(&job.dir));
    if job.record == "job-eval.json" {
        let read = |d: &Path| -> Result<crate::results::polars::prelude::DataFrame, String> {
            let df = read_frame(&d.join("episodes.csv")).map_err(|e| e.to_string())?;
            Ok(df.drop("wall_s").unwrap_or(df))
        };
        let (x, y) = (read(&da)?, read(&db)?);
        return if x.equals_missing(&y) {
            Ok(())
        } else {
            Err("episodes.csv differs".into())
        };
    }
    let agent = job
        .record
        .strip_prefix("job-train-")
        .and_then(|r| r.strip_suffix(".json"))
        .ok_or_else(|| format!("unknown job record {}", job.record))?;
    let file = crate::results::layout::checkpoint_file(agent);
    let nets = |d: &Path| {
        agents::checkpoint::load(&d.join(&file))
            .map(|(_, n)| n)
            .map_err(|e| e.to_string())
    };
    if nets(&da)? == nets(&db)? {
        Ok(())
    } else {
        Err(format!("{file} differs"))
    }
}

/// Every file below `dir`, relative to it, without the atomic writers' temporary files.
fn files_below(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let all = crate::results::io::files_where(dir, &|n: &str| {
        !(n.starts_with(".tmp-") || n.ends_with(".tmp"))
    })
    .map_err(|e| e.to_string())?;
    Ok(all
        .into_iter()
        .filter_map(|p| p.strip_prefix(dir).ok().map(Path::to_path_buf))
        .collect())
}

/// Merges run directories `sources` (shards of one sweep, or runs of different sweeps) into
/// the run directory `out`: the union of their plans; for each job directory, the files of the
/// source where most of its jobs finished (then the others' files it lacks). Refused, before
/// anything is written, when a job was planned with different configurations or finished with
/// different results. Merging again after missing shards ran updates `out`.
pub fn merge(sources: &[PathBuf], out: &Path) -> Result<MergeReport, MergeError> {
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    if let Some(o) = canon(out) {
        if let Some(s) = sources.iter().find(|s| canon(s).as_ref() == Some(&o)) {
            return Err(MergeError::Io(format!(
                "{}: the output is one of the sources; merge into another directory",
                s.display()
            )));
        }
    }
    let mut plans = Vec::new();
    for s in sources {
        let plan = PlanFile::read(s).map_err(|e| MergeError::NoPlan {
            dir: s.clone(),
            why: e.to_string(),
        })?;
        plans.push(plan);
    }
    let jobs = union_of_plans(sources, &plans)?;
    let mut report = MergeReport {
        planned: jobs.len(),
        ..Default::default()
    };
    let done_in = finished_jobs(sources, &jobs, &mut report)?;
    copy_best(sources, out, &jobs, &done_in, &mut report)?;
    let merged = PlanFile::new(
        jobs.into_values()
            .map(|(j, _)| PlannedJob {
                shard: 0,
                shards: 1,
                ..j
            })
            .collect(),
    );
    let merged = match PlanFile::read(out) {
        Ok(old) => old.union(&merged),
        Err(_) => merged,
    };
    merged
        .write(out)
        .map_err(|e| MergeError::Io(e.to_string()))?;
    Ok(report)
}

/// Planned jobs by (directory, job name), with the source that planned them first.
type Union = BTreeMap<(String, String), (PlannedJob, usize)>;

/// The union of the plans of `sources`; the same job must have the same id everywhere.
fn union_of_plans(sources: &[PathBuf], plans: &[PlanFile]) -> Result<Union, MergeError> {
    let mut jobs = Union::new();
    for (k, plan) in plans.iter().enumerate() {
        for j in &plan.jobs {
            let key = (j.dir.clone(), j.job.clone());
            match jobs.get(&key) {
                Some((seen, from)) if seen.id != j.id => {
                    return Err(MergeError::Configuration {
                        job: j.job.clone(),
                        a: sources[*from].clone(),
                        id_a: seen.id.clone(),
                        b: sources[k].clone(),
                        id_b: j.id.clone(),
                    })
                }
                Some(_) => {}
                None => {
                    jobs.insert(key, (j.clone(), k));
                }
            }
        }
    }
    Ok(jobs)
}

/// Which sources finished each job (their results must agree), counted into `report`; per
/// job directory, the source where most of its jobs finished.
fn finished_jobs(
    sources: &[PathBuf],
    jobs: &Union,
    report: &mut MergeReport,
) -> Result<BTreeMap<String, usize>, MergeError> {
    let mut done_in: BTreeMap<String, usize> = BTreeMap::new(); // dir → best source
    let mut done_count: BTreeMap<(String, usize), usize> = BTreeMap::new();
    for (job, _) in jobs.values() {
        let finished: Vec<usize> = (0..sources.len())
            .filter(|&k| done_record(&sources[k], job).is_some())
            .collect();
        for w in finished.windows(2) {
            same_results(&sources[w[0]], &sources[w[1]], job).map_err(|what| {
                MergeError::Results {
                    job: job.job.clone(),
                    id: job.id.clone(),
                    a: sources[w[0]].clone(),
                    b: sources[w[1]].clone(),
                    what,
                }
            })?;
        }
        for &k in &finished {
            *done_count.entry((job.dir.clone(), k)).or_default() += 1;
        }
        if finished.is_empty() {
            let failed = (0..sources.len()).find_map(|k| {
                let r: JobRecord = read_json(&sources[k].join(&job.dir).join(&job.record)).ok()?;
                (r.status == JobState::Failed).then(|| r.error.unwrap_or_default())
            });
            if let Some(why) = failed {
                report.failed.push((job.job.clone(), why));
            }
            report
                .missing
                .push((job.job.clone(), job.shard, job.shards));
        } else {
            report.done += 1;
        }
    }
    for ((dir, k), n) in &done_count {
        let best = done_in.entry(dir.clone()).or_insert(*k);
        if *n > done_count[&(dir.clone(), *best)] {
            *best = *k;
        }
    }
    Ok(done_in)
}

/// Copies each job directory from its best source (`done_in`), then what the others have
/// that it lacks.
fn copy_best(
    sources: &[PathBuf],
    out: &Path,
    jobs: &Union,
    done_in: &BTreeMap<String, usize>,
    report: &mut MergeReport,
) -> Result<(), MergeError> {
    let dirs: BTreeSet<String> = jobs.keys().map(|(d, _)| d.clone()).collect();
    let io = |e: String| MergeError::Io(e);
    for dir in &dirs {
        let mut order: Vec<usize> = (0..sources.len()).collect();
        if let Some(&best) = done_in.get(dir) {
            order.retain(|&k| k != best);
            order.insert(0, best);
        }
        let mut written = BTreeSet::new();
        for k in order {
            let from = sources[k].join(dir);
            if !from.is_dir() {
                continue;
            }
            for rel in files_below(&from).map_err(io)? {
                if !written.insert(rel.clone()) {
                    continue;
                }
                let bytes = std::fs::read(from.join(&rel))
                    .map_err(|e| io(format!("{}: {e}", from.join(&rel).display())))?;
                write_atomic(&out.join(dir).join(&rel), bytes).map_err(|e| io(e.to_string()))?;
                report.files += 1;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: BTreeMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k: &str| m.get(k).cloned()
    }

    #[test]
    fn a_shard_is_written_i_of_n_and_out_of_range_ones_are_refused() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        for bad in ["3/3", "0/0", "1", "a/2", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_shard_comes_from_slurm_kubernetes_or_the_fixed_count() {
        let s = |p: &[(&str, &str)]| Shard::from_env(&env(p));
        assert_eq!(
            s(&[
                ("SLURM_ARRAY_TASK_ID", "4"),
                ("SLURM_ARRAY_TASK_MIN", "3"),
                ("SLURM_ARRAY_TASK_COUNT", "3")
            ]),
            Ok(Shard { index: 1, count: 3 })
        );
        assert_eq!(
            s(&[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_MIN", "0"),
                ("SLURM_ARRAY_TASK_MAX", "2")
            ]),
            Ok(Shard { index: 2, count: 3 })
        );
        // A resubmission of index 2 alone still is shard 2 of 3.
        assert_eq!(
            s(&[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_MIN", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "1"),
                (SHARD_COUNT_VAR, "3")
            ]),
            Ok(Shard { index: 2, count: 3 })
        );
        assert_eq!(
            s(&[("JOB_COMPLETION_INDEX", "0"), (SHARD_COUNT_VAR, "2")]),
            Ok(Shard { index: 0, count: 2 })
        );
        assert!(s(&[("JOB_COMPLETION_INDEX", "0")]).is_err());
        assert!(s(&[]).is_err());
        assert!(s(&[("JOB_COMPLETION_INDEX", "2"), (SHARD_COUNT_VAR, "2")]).is_err());
        assert!(s(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "2")
        ])
        .is_err());
    }
}
