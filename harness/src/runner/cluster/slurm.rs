//! `harness slurm`: a Slurm array job of a sweep's shards, a merge-and-report job after it,
//! and the command that plans, writes and submits them.

use std::path::{Path, PathBuf};

use super::{directories, Shard, SHARD_COUNT_VAR};
use crate::results::io::write_atomic;
use crate::runner::sweep::{self, Phase, SweepRequest};
use crate::runner::RunError;

/// `harness slurm`'s arguments.
#[derive(clap::Args, Clone, Debug)]
pub struct SlurmArgs {
    /// Scenario files or folders (relative paths resolve in the current directory, where
    /// the tasks start).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Overrides `key.path=value`, passed to every task.
    #[arg(short = 's', long = "set")]
    pub set: Vec<String>,
    /// Sweep name (default: the single scenario's file stem, else "sweep").
    #[arg(long)]
    pub name: Option<String>,
    /// Where the scripts, logs/ and runs/ go (on a file system the nodes share).
    #[arg(long)]
    pub out: PathBuf,
    /// Array tasks (shards); default: one per job directory, at most 16.
    #[arg(long)]
    pub tasks: Option<usize>,
    /// At most this many tasks at once (the array's %K).
    #[arg(long)]
    pub max_concurrent: Option<usize>,
    /// Parallel jobs per task, also its --cpus-per-task.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Time limit per task, in Slurm's format (e.g. 02:00:00).
    #[arg(long)]
    pub time: Option<String>,
    /// Slurm partition.
    #[arg(long)]
    pub partition: Option<String>,
    /// Seconds before the time limit at which a task stops and requeues itself.
    #[arg(long, default_value_t = 120)]
    pub grace_s: u32,
    /// A further sbatch option for both scripts (repeatable), e.g. --sbatch-arg=--mem=4G.
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// Submit both scripts with sbatch (the merge job after the array: afterany) and print
    /// their job ids.
    #[arg(long)]
    pub submit: bool,
}

/// Why `harness slurm` failed.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// The scenarios do not plan (a configuration error, found before anything is written).
    #[error(transparent)]
    Plan(#[from] RunError),
    /// An argument is out of range.
    #[error("{0}")]
    Argument(String),
    /// Writing the scripts or running `sbatch` failed.
    #[error("{0}")]
    Io(String),
}

/// What `harness slurm` did.
#[derive(Debug, Clone)]
pub struct SlurmOutcome {
    /// Job directories (scenario × cell × seed) of the sweep.
    pub directories: usize,
    /// Array tasks written.
    pub tasks: usize,
    /// The scripts.
    pub scripts: SlurmScripts,
    /// With `--submit`: the array's and the merge job's ids.
    pub submitted: Option<(String, String)>,
}

impl SlurmOutcome {
    /// What `harness slurm` tells the user on stderr.
    pub fn describe(&self) -> String {
        let s = &self.scripts;
        let mut t = format!(
            "{} job directories in {} array tasks: {} and {}\n",
            self.directories,
            self.tasks,
            s.array.display(),
            s.merge.display()
        );
        if let Some((array, merge)) = &self.submitted {
            t.push_str(&format!(
                "submitted array job {array} and merge job {merge}; the merged run: {}\n",
                s.merged_run.display()
            ));
        }
        t
    }
}

/// Plans the sweep as a task would (every configuration error surfaces here, before any
/// script is written), writes the two scripts and, with `--submit`, submits them.
pub fn slurm_command(a: SlurmArgs) -> Result<SlurmOutcome, SlurmError> {
    let name = a.name.clone().unwrap_or_else(|| match a.paths.as_slice() {
        [p] if p.is_file() => p
            .file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned()),
        _ => "sweep".into(),
    });
    let planned = sweep::prepare(&SweepRequest {
        paths: a.paths.clone(),
        set: a.set.clone(),
        test_set: None,
        name: Some(name.clone()),
        out: std::env::temp_dir(),
        phase: Phase::All,
        shard: Some(Shard { index: 0, count: 1 }),
    })?;
    let dirs = directories(&planned.jobs);
    let tasks = a.tasks.unwrap_or(dirs.clamp(1, 16));
    if tasks == 0 {
        return Err(SlurmError::Argument(
            "--tasks: expected at least 1, found 0".into(),
        ));
    }
    let io = |what: &str, e: std::io::Error| SlurmError::Io(format!("{what}: {e}"));
    let req = SlurmRequest {
        harness: std::env::current_exe().map_err(|e| io("the harness binary", e))?,
        workdir: std::env::current_dir().map_err(|e| io("the current directory", e))?,
        paths: a.paths,
        set: a.set,
        name,
        out: std::path::absolute(&a.out).map_err(|e| io(&a.out.to_string_lossy(), e))?,
        tasks,
        max_concurrent: a.max_concurrent,
        jobs: a.jobs.max(1),
        time: a.time,
        partition: a.partition,
        grace_s: a.grace_s,
        sbatch_args: a.sbatch_args,
    };
    let scripts = req.write().map_err(SlurmError::Io)?;
    let submitted = if a.submit {
        Some(submit(&scripts).map_err(SlurmError::Io)?)
    } else {
        None
    };
    Ok(SlurmOutcome {
        directories: dirs,
        tasks,
        scripts,
        submitted,
    })
}

/// Quotes `s` for a POSIX shell.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// What `harness slurm` writes: an array job of the sweep's shards and a merge-and-report job.
#[derive(Debug, Clone)]
pub struct SlurmRequest {
    /// The `harness` binary the tasks run (absolute; shared with the compute nodes).
    pub harness: PathBuf,
    /// The directory the tasks run in (where relative scenario paths resolve).
    pub workdir: PathBuf,
    /// Scenario files or folders, as given.
    pub paths: Vec<PathBuf>,
    /// Overrides `key.path=value`, as given.
    pub set: Vec<String>,
    /// Sweep name.
    pub name: String,
    /// Where the scripts, logs and runs go (absolute).
    pub out: PathBuf,
    /// Array tasks (shards).
    pub tasks: usize,
    /// At most this many tasks at once (`%K`; `None`: no limit).
    pub max_concurrent: Option<usize>,
    /// Parallel jobs per task (`--cpus-per-task`).
    pub jobs: usize,
    /// `--time` of each task (Slurm's format), if any.
    pub time: Option<String>,
    /// `--partition`, if any.
    pub partition: Option<String>,
    /// Seconds before the time limit at which a task is told to stop and requeue itself.
    pub grace_s: u32,
    /// Further `sbatch` options, written as `#SBATCH` lines.
    pub sbatch_args: Vec<String>,
}

/// The scripts of a [`SlurmRequest`].
#[derive(Debug, Clone)]
pub struct SlurmScripts {
    /// The array job (`sbatch` it).
    pub array: PathBuf,
    /// The merge-and-report job (`sbatch --dependency=afterany:<array id>` it).
    pub merge: PathBuf,
    /// The run directory the merge job writes.
    pub merged_run: PathBuf,
    /// The shards' run directories' root.
    pub runs: PathBuf,
}

impl SlurmRequest {
    fn header(&self, job_name: &str, log: &str) -> String {
        let mut s = format!(
            "#!/bin/bash\n# Written by `harness slurm` (docs/cluster.md).\n\
             #SBATCH --job-name={}\n#SBATCH --output={}\n",
            shell_quote(job_name),
            shell_quote(&self.out.join("logs").join(log).to_string_lossy())
        );
        if let Some(p) = &self.partition {
            s.push_str(&format!("#SBATCH --partition={}\n", shell_quote(p)));
        }
        for a in &self.sbatch_args {
            s.push_str(&format!("#SBATCH {a}\n"));
        }
        s
    }

    fn sweep_args(&self) -> String {
        let mut a: Vec<String> = self
            .paths
            .iter()
            .map(|p| shell_quote(&p.to_string_lossy()))
            .collect();
        for s in &self.set {
            a.push("-s".into());
            a.push(shell_quote(s));
        }
        a.join(" ")
    }

    /// The array script's text.
    pub fn array_script(&self) -> String {
        let runs = self.out.join("runs");
        let mut s = self.header(&format!("harness-{}", self.name), "%A_%a.out");
        let limit = self
            .max_concurrent
            .map(|k| format!("%{k}"))
            .unwrap_or_default();
        s.push_str(&format!(
            "#SBATCH --array=0-{}{limit}\n#SBATCH --cpus-per-task={}\n#SBATCH --requeue\n\
             #SBATCH --open-mode=append\n#SBATCH --signal=B:USR1@{}\n",
            self.tasks.saturating_sub(1),
            self.jobs,
            self.grace_s
        ));
        if let Some(t) = &self.time {
            s.push_str(&format!("#SBATCH --time={}\n", shell_quote(t)));
        }
        s.push_str(&format!(
            r#"set -uo pipefail
cd {workdir} || exit 1
# The shard count stays {tasks} when only some indices are resubmitted (sbatch --array=1).
export {var}={tasks}
# Near the time limit Slurm sends USR1: stop the sweep (finished jobs stay finished; the one
# running is redone) and put this task back in the queue, where it resumes.
trap 'echo "time limit near: requeueing"; kill -TERM "$pid" 2>/dev/null; wait "$pid"; scontrol requeue "${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"; exit 0' USR1
{harness} sweep {args} --out {runs} --name {name} --shard-from-env --jobs {jobs} --no-figures &
pid=$!
wait "$pid"
"#,
            workdir = shell_quote(&self.workdir.to_string_lossy()),
            tasks = self.tasks,
            var = SHARD_COUNT_VAR,
            harness = shell_quote(&self.harness.to_string_lossy()),
            args = self.sweep_args(),
            runs = shell_quote(&runs.to_string_lossy()),
            name = shell_quote(&self.name),
            jobs = self.jobs,
        ));
        s
    }

    /// The merge script's text.
    pub fn merge_script(&self) -> String {
        let runs = self.out.join("runs");
        let mut s = self.header(&format!("harness-{}-merge", self.name), "merge-%j.out");
        s.push_str(&format!(
            r#"set -euo pipefail
cd {workdir}
shopt -s nullglob
{harness} merge {runs}/{name}-shard-*-of-{tasks} --out {merged}
{harness} report {merged} --no-png > /dev/null
"#,
            workdir = shell_quote(&self.workdir.to_string_lossy()),
            harness = shell_quote(&self.harness.to_string_lossy()),
            runs = shell_quote(&runs.to_string_lossy()),
            name = shell_quote(&self.name),
            tasks = self.tasks,
            merged = shell_quote(&runs.join(&self.name).to_string_lossy()),
        ));
        s
    }

    /// Writes both scripts under `out` (and the `logs/` folder).
    pub fn write(&self) -> Result<SlurmScripts, String> {
        let logs = self.out.join("logs");
        std::fs::create_dir_all(&logs).map_err(|e| format!("{}: {e}", logs.display()))?;
        let scripts = SlurmScripts {
            array: self.out.join("array.sbatch"),
            merge: self.out.join("merge.sbatch"),
            merged_run: self.out.join("runs").join(&self.name),
            runs: self.out.join("runs"),
        };
        for (p, text) in [
            (&scripts.array, self.array_script()),
            (&scripts.merge, self.merge_script()),
        ] {
            write_atomic(p, text).map_err(|e| e.to_string())?;
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755))
                    .map_err(|e| format!("{}: {e}", p.display()))?;
            }
        }
        Ok(scripts)
    }
}

/// Runs `sbatch --parsable ARGS… SCRIPT` and returns the job id it prints.
pub fn sbatch(script: &Path, args: &[String]) -> Result<String, String> {
    let out = std::process::Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .map_err(|e| format!("sbatch: {e} (is Slurm's client installed and on the PATH?)"))?;
    if !out.status.success() {
        return Err(format!(
            "sbatch {}: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    // `--parsable` prints `id` or `id;cluster`.
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(format!("sbatch printed {text:?}, not a job id"));
    }
    Ok(id)
}

/// Submits the array job, then the merge job after it (`afterany`); their job ids.
pub fn submit(scripts: &SlurmScripts) -> Result<(String, String), String> {
    let array = sbatch(&scripts.array, &[])?;
    let merge = sbatch(&scripts.merge, &[format!("--dependency=afterany:{array}")])?;
    Ok((array, merge))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_quoting_survives_spaces_and_quotes() {
        assert_eq!(shell_quote("a/b.toml"), "a/b.toml");
        assert_eq!(shell_quote("x y"), "'x y'");
        assert_eq!(
            shell_quote(r#"eval.controllers=["a"]"#),
            r#"'eval.controllers=["a"]'"#
        );
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }
}
