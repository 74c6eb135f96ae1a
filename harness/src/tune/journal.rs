//! A study's storage in Optuna's journal format (`JournalFileBackend`, checked against Optuna
//! 5.1): one JSON object per line with an `op_code`, appended under a lock and synced, so that
//! `optuna.load_study(storage=JournalStorage(JournalFileBackend(path)))` and
//! `optuna-dashboard` read what `harness tune` writes, and the harness replays it to resume.
//!
//! What the harness writes: `CREATE_STUDY` once; per trial a `CREATE_TRIAL` carrying its
//! parameters and distributions in the RUNNING state, its intermediate values
//! (`SET_TRIAL_INTERMEDIATE_VALUE`) and its end (`SET_TRIAL_STATE_VALUES`). Ids are never
//! written: a reader counts them while replaying (trial id = the count of `CREATE_TRIAL` lines
//! before it), which is why two shards' journals do not merge by concatenation; [`merge`]
//! rewrites them as one journal of complete trial records, which do.

use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use super::space::Distribution;

/// Optuna's op codes (`optuna/storages/journal/_storage.py`, `JournalOperation`).
mod op {
    pub const CREATE_STUDY: u64 = 0;
    pub const CREATE_TRIAL: u64 = 4;
    pub const SET_TRIAL_STATE_VALUES: u64 = 6;
    pub const SET_TRIAL_INTERMEDIATE_VALUE: u64 = 7;
    pub const SET_TRIAL_USER_ATTR: u64 = 8;
}

/// A trial's state, with Optuna's numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrialState {
    /// 0: started, not finished (or its worker died).
    Running,
    /// 1: finished with a value.
    Complete,
    /// 2: stopped early by the pruner.
    Pruned,
    /// 3: failed (an error, a non-finite value, or a worker that died).
    Fail,
}

impl TrialState {
    fn code(self) -> u64 {
        match self {
            Self::Running => 0,
            Self::Complete => 1,
            Self::Pruned => 2,
            Self::Fail => 3,
        }
    }

    fn from_code(c: u64) -> Result<Self, String> {
        Ok(match c {
            0 | 4 => Self::Running,
            1 => Self::Complete,
            2 => Self::Pruned,
            3 => Self::Fail,
            _ => return Err(format!("trial state {c}: expected 0–4")),
        })
    }
}

/// Whether the study minimises or maximises its objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Optuna's 1.
    Minimize,
    /// Optuna's 2.
    Maximize,
}

impl Direction {
    /// The factor that turns an objective value into a loss (smaller is better).
    pub fn sign(self) -> f64 {
        match self {
            Direction::Minimize => 1.0,
            Direction::Maximize => -1.0,
        }
    }
}

/// One trial as replayed from a journal.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Per-study number, from 0.
    pub number: usize,
    /// State.
    pub state: TrialState,
    /// Objective value (complete trials).
    pub value: Option<f64>,
    /// Parameter → (Optuna's internal value, distribution).
    pub params: BTreeMap<String, (f64, Distribution)>,
    /// Step → intermediate value.
    pub intermediate: BTreeMap<i64, f64>,
    /// Free attributes (the harness records the trial's run directory).
    pub user_attrs: serde_json::Map<String, Value>,
    /// ISO 8601 start time, as written.
    pub datetime_start: Option<String>,
    /// ISO 8601 end time, as written.
    pub datetime_complete: Option<String>,
}

/// A study as replayed from a journal.
#[derive(Debug, Clone, PartialEq)]
pub struct Study {
    /// Name.
    pub name: String,
    /// Direction of its one objective.
    pub direction: Direction,
    /// Trials in number order.
    pub trials: Vec<Trial>,
}

/// Why a journal could not be read or written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {what}")]
pub struct JournalError {
    /// The journal file.
    pub path: PathBuf,
    /// What went wrong (with the line number when reading).
    pub what: String,
}

fn jerr(path: &Path, what: impl std::fmt::Display) -> JournalError {
    JournalError {
        path: path.to_path_buf(),
        what: what.to_string(),
    }
}

/// Now as Optuna 5 writes datetimes: `2026-12-16T15:59:20.106989+00:00`.
pub fn now_iso() -> String {
    let t = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default();
    let (secs, micros) = (t.as_secs() as i64, t.subsec_micros());
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{micros:06}+00:00",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// A writer's identity, as Optuna forms it: `<uuid>-<thread>`. Not a draw that shapes a
/// result, so it comes from the clock and the process id, not from a seeded RNG.
fn worker_id() -> String {
    let t = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default()
        .as_nanos();
    let h = agents::seed::derive_seed(&[&t.to_string(), &std::process::id().to_string()]);
    let g = agents::seed::splitmix64(h);
    format!(
        "{:08x}-{:04x}-4{:03x}-8{:03x}-{:012x}-0",
        h >> 32,
        (h >> 16) & 0xffff,
        h & 0xfff,
        (g >> 52) & 0xfff,
        g & 0xffff_ffff_ffff
    )
}

/// An open journal that this process appends to.
pub struct Journal {
    path: PathBuf,
    worker: String,
}

/// How long a lock may stand before a writer takes it as left by a dead one (Optuna: 30 s).
const STALE_LOCK: Duration = Duration::from_secs(30);

impl Journal {
    /// The journal at `path` (created on the first append).
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            worker: worker_id(),
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `records` (each gets `worker_id`) under Optuna's lock file, then syncs.
    pub fn append(&self, records: &[Value]) -> Result<(), JournalError> {
        let mut lock = self.path.clone().into_os_string();
        lock.push(".lock");
        let lock = PathBuf::from(lock);
        if let Some(d) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(|e| jerr(d, e))?;
        }
        // An O_EXCL lock file; a stale one (a killed writer) is broken after STALE_LOCK.
        let t0 = std::time::Instant::now();
        loop {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock)
            {
                Ok(_) => break,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let stale = std::fs::metadata(&lock)
                        .and_then(|m| m.modified())
                        .ok()
                        .and_then(|m| m.elapsed().ok())
                        .is_some_and(|age| age > STALE_LOCK);
                    if stale {
                        let _ = std::fs::remove_file(&lock);
                    } else if t0.elapsed() > 2 * STALE_LOCK {
                        return Err(jerr(&lock, "lock held for over 60 s"));
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                Err(e) => return Err(jerr(&lock, e)),
            }
        }
        let write = || -> std::io::Result<()> {
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&self.path)?;
            let mut text = String::new();
            for r in records {
                let mut r = r.clone();
                if let Some(m) = r.as_object_mut() {
                    m.insert("worker_id".into(), self.worker.clone().into());
                }
                text.push_str(&r.to_string());
                text.push('\n');
            }
            f.write_all(text.as_bytes())?;
            f.sync_all()
        };
        let r = write().map_err(|e| jerr(&self.path, e));
        // Released as Optuna does: renamed away, then removed.
        let mut gone = lock.clone().into_os_string();
        gone.push(format!(".released-{}", std::process::id()));
        let gone = PathBuf::from(gone);
        if std::fs::rename(&lock, &gone).is_ok() {
            let _ = std::fs::remove_file(&gone);
        }
        r
    }
}

/// The `CREATE_STUDY` record.
pub fn create_study(name: &str, direction: Direction) -> Value {
    let d = match direction {
        Direction::Minimize => 1,
        Direction::Maximize => 2,
    };
    json!({"op_code": op::CREATE_STUDY, "study_name": name, "directions": [d]})
}

/// A `CREATE_TRIAL` record: the complete trial (state, value, params, intermediate values,
/// attributes, times) in study `study_id`.
pub fn create_trial(study_id: usize, t: &Trial) -> Value {
    let mut r = json!({
        "op_code": op::CREATE_TRIAL,
        "study_id": study_id,
        "datetime_start": t.datetime_start,
        "state": t.state.code(),
        "distributions": t.params.iter().map(|(k, (_, d))| (k.clone(), Value::from(d.optuna_json()))).collect::<serde_json::Map<_, _>>(),
        "params": t.params.iter().map(|(k, (v, _))| (k.clone(), Value::from(*v))).collect::<serde_json::Map<_, _>>(),
        "user_attrs": t.user_attrs,
        "system_attrs": {},
        "intermediate_values": t.intermediate.iter().map(|(k, v)| (k.to_string(), Value::from(*v))).collect::<serde_json::Map<_, _>>(),
    });
    if let Some(m) = r.as_object_mut() {
        if t.state != TrialState::Running {
            m.insert(
                "datetime_complete".into(),
                t.datetime_complete.clone().into(),
            );
            m.insert("values".into(), t.value.map(|v| vec![v]).into());
        }
    }
    r
}

/// A `SET_TRIAL_STATE_VALUES` record ending trial `trial_id`.
pub fn finish_trial(trial_id: usize, state: TrialState, value: Option<f64>) -> Value {
    json!({
        "op_code": op::SET_TRIAL_STATE_VALUES,
        "trial_id": trial_id,
        "state": state.code(),
        "values": value.map(|v| vec![v]),
        "datetime_complete": now_iso(),
    })
}

/// A `SET_TRIAL_USER_ATTR` record: `key = value` on trial `trial_id`.
pub fn set_user_attr(trial_id: usize, key: &str, value: &str) -> Value {
    json!({
        "op_code": op::SET_TRIAL_USER_ATTR,
        "trial_id": trial_id,
        "user_attr": { key: value },
    })
}

/// A `SET_TRIAL_INTERMEDIATE_VALUE` record.
pub fn intermediate(trial_id: usize, step: i64, value: f64) -> Value {
    json!({
        "op_code": op::SET_TRIAL_INTERMEDIATE_VALUE,
        "trial_id": trial_id,
        "step": step,
        "intermediate_value": value,
    })
}

/// The first of a record's `values`, Optuna's objective value.
fn first_value(r: &Value) -> Option<f64> {
    r.get("values")
        .and_then(|v| v.get(0))
        .and_then(Value::as_f64)
}

/// A record's text field `key`.
fn text_field(r: &Value, key: &str) -> Option<String> {
    r.get(key).and_then(Value::as_str).map(String::from)
}

/// The trial of a `CREATE_TRIAL` record `r`, numbered `number` in its study; `at` names the
/// record's line in an error.
fn trial_record(
    r: &Value,
    number: usize,
    at: &dyn Fn(String) -> JournalError,
) -> Result<Trial, JournalError> {
    let mut params = BTreeMap::new();
    let dists = r.get("distributions").and_then(Value::as_object);
    for (k, v) in r
        .get("params")
        .and_then(Value::as_object)
        .into_iter()
        .flatten()
    {
        let d = dists
            .and_then(|d| d.get(k))
            .and_then(Value::as_str)
            .ok_or_else(|| at(format!("parameter {k} without a distribution")))?;
        let d = Distribution::from_optuna_json(d).map_err(at)?;
        params.insert(k.clone(), (v.as_f64().unwrap_or(f64::NAN), d));
    }
    let state =
        TrialState::from_code(r.get("state").and_then(Value::as_u64).unwrap_or(0)).map_err(at)?;
    Ok(Trial {
        number,
        state,
        value: r
            .get("values")
            .and_then(|v| v.get(0))
            .or_else(|| r.get("value"))
            .and_then(Value::as_f64),
        params,
        intermediate: r
            .get("intermediate_values")
            .and_then(Value::as_object)
            .into_iter()
            .flatten()
            .filter_map(|(k, v)| Some((k.parse().ok()?, v.as_f64()?)))
            .collect(),
        user_attrs: r
            .get("user_attrs")
            .and_then(Value::as_object)
            .cloned()
            .unwrap_or_default(),
        datetime_start: text_field(r, "datetime_start"),
        datetime_complete: text_field(r, "datetime_complete"),
    })
}

/// Replays a journal: its studies (in creation order) and, per study, the global trial id of
/// each trial number. A missing file is no study. Unknown op codes are skipped, as Optuna
/// replays only what it knows.
pub fn read(path: &Path) -> Result<(Vec<Study>, Vec<Vec<usize>>), JournalError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((vec![], vec![])),
        Err(e) => return Err(jerr(path, e)),
    };
    let mut replay = Replay::default();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let at = |what: String| jerr(path, format!("line {}: {what}", i + 1));
        let r: Value = serde_json::from_str(line).map_err(|e| at(e.to_string()))?;
        replay.apply(&r, &at)?;
    }
    Ok((replay.studies, replay.ids))
}

/// A journal replayed so far.
#[derive(Default)]
struct Replay {
    studies: Vec<Study>,
    /// Per study, the global trial id of each trial number.
    ids: Vec<Vec<usize>>,
    /// Global trial id → (study, number).
    trials: Vec<(usize, usize)>,
}

impl Replay {
    /// The trial with the global id `id`.
    fn trial(
        &mut self,
        id: u64,
        at: &dyn Fn(String) -> JournalError,
    ) -> Result<&mut Trial, JournalError> {
        let &(s, n) = self
            .trials
            .get(id as usize)
            .ok_or_else(|| at(format!("no trial {id}")))?;
        Ok(&mut self.studies[s].trials[n])
    }

    /// Applies the record `r`; `at` names its line in an error.
    fn apply(
        &mut self,
        r: &Value,
        at: &dyn Fn(String) -> JournalError,
    ) -> Result<(), JournalError> {
        let get = |k: &str| r.get(k).ok_or_else(|| at(format!("no `{k}`")));
        let num = |k: &str| {
            get(k).and_then(|v| v.as_u64().ok_or_else(|| at(format!("`{k}` not a count"))))
        };
        match num("op_code")? {
            op::CREATE_STUDY => {
                let name = get("study_name")?.as_str().unwrap_or_default().to_string();
                if self.studies.iter().all(|s| s.name != name) {
                    let direction = match get("directions")?.get(0).and_then(Value::as_u64) {
                        Some(2) => Direction::Maximize,
                        _ => Direction::Minimize,
                    };
                    self.studies.push(Study {
                        name,
                        direction,
                        trials: vec![],
                    });
                    self.ids.push(vec![]);
                }
            }
            op::CREATE_TRIAL => {
                let s = num("study_id")? as usize;
                let study = self
                    .studies
                    .get_mut(s)
                    .ok_or_else(|| at(format!("no study {s}")))?;
                let number = study.trials.len();
                study.trials.push(trial_record(r, number, at)?);
                self.ids[s].push(self.trials.len());
                self.trials.push((s, number));
            }
            op::SET_TRIAL_STATE_VALUES => {
                let t = self.trial(num("trial_id")?, at)?;
                // A finished trial is never changed again (as in Optuna).
                if t.state == TrialState::Running {
                    t.state = TrialState::from_code(num("state")?).map_err(at)?;
                    t.value = first_value(r);
                    t.datetime_complete = text_field(r, "datetime_complete");
                }
            }
            op::SET_TRIAL_USER_ATTR => {
                let t = self.trial(num("trial_id")?, at)?;
                if let Some(attrs) = r.get("user_attr").and_then(Value::as_object) {
                    t.user_attrs
                        .extend(attrs.iter().map(|(k, v)| (k.clone(), v.clone())));
                }
            }
            op::SET_TRIAL_INTERMEDIATE_VALUE => {
                let t = self.trial(num("trial_id")?, at)?;
                if t.state == TrialState::Running {
                    let step = get("step")?
                        .as_i64()
                        .ok_or_else(|| at("`step` not an integer".into()))?;
                    t.intermediate.insert(
                        step,
                        get("intermediate_value")?.as_f64().unwrap_or(f64::NAN),
                    );
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// Writes `out` as one journal holding every trial of the study `name` found in `inputs`
/// (shards of one study, each with its own journal), renumbered in input order, as complete
/// trial records, which Optuna reads back as they are and which later merge by concatenation.
pub fn merge(inputs: &[PathBuf], name: &str, out: &Path) -> Result<usize, JournalError> {
    let mut direction = None;
    let mut all = Vec::new();
    for p in inputs {
        let (studies, _) = read(p)?;
        let s = studies
            .into_iter()
            .find(|s| s.name == name)
            .ok_or_else(|| jerr(p, format!("no study named {name:?}")))?;
        if direction.is_some_and(|d| d != s.direction) {
            return Err(jerr(
                p,
                "the study's direction differs from the other journals'",
            ));
        }
        direction = Some(s.direction);
        all.extend(s.trials);
    }
    let mut records = vec![create_study(name, direction.unwrap_or(Direction::Minimize))];
    records.extend(all.iter().map(|t| create_trial(0, t)));
    let j = Journal::new(out);
    j.append(&records)?;
    Ok(all.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(state: TrialState, value: Option<f64>) -> Trial {
        let mut params = BTreeMap::new();
        params.insert(
            "agents.avoid.train.ddpg.gamma".to_string(),
            (
                0.97,
                Distribution::Float {
                    float: [0.9, 0.999],
                    log: false,
                },
            ),
        );
        params.insert(
            "agents.avoid.train.her.n_sampled_goal".to_string(),
            (
                2.0,
                Distribution::Choice {
                    choice: vec![2.into(), 4.into(), 8.into()],
                },
            ),
        );
        Trial {
            number: 0,
            state,
            value,
            params,
            intermediate: [(1000, 0.5), (2000, 0.25)].into_iter().collect(),
            user_attrs: [("run_dir".to_string(), Value::from("runs/t/trial-0"))]
                .into_iter()
                .collect(),
            datetime_start: Some(now_iso()),
            datetime_complete: (state != TrialState::Running).then(now_iso),
        }
    }

    #[test]
    fn a_journal_written_by_the_harness_reads_back_with_identical_trials() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("study.log");
        let j = Journal::new(&p);
        let mut done = trial(TrialState::Complete, Some(0.75));
        let mut live = trial(TrialState::Running, None);
        j.append(&[
            create_study("s", Direction::Maximize),
            create_trial(0, &done),
        ])
        .unwrap();
        live.intermediate.clear();
        j.append(&[create_trial(0, &live)]).unwrap();
        j.append(&[
            intermediate(1, 1000, 0.1),
            finish_trial(1, TrialState::Pruned, None),
        ])
        .unwrap();
        // Updates of a finished trial are ignored, as Optuna ignores them.
        j.append(&[finish_trial(0, TrialState::Fail, None)])
            .unwrap();
        let (studies, ids) = read(&p).unwrap();
        assert_eq!(studies.len(), 1);
        assert_eq!(ids, vec![vec![0, 1]]);
        let s = &studies[0];
        assert_eq!(s.direction, Direction::Maximize);
        done.number = 0;
        assert_eq!(s.trials[0], done);
        assert_eq!(s.trials[1].state, TrialState::Pruned);
        assert_eq!(s.trials[1].number, 1);
        assert_eq!(
            s.trials[1].intermediate,
            [(1000, 0.1)].into_iter().collect()
        );
        live.number = 1;
        assert_eq!(s.trials[1].params, live.params);
        assert!(
            !tmp.path().join("study.log.lock").exists(),
            "the lock is released"
        );
    }

    #[test]
    fn shards_merged_into_complete_records_read_back_as_all_their_trials() {
        let tmp = tempfile::tempdir().unwrap();
        let (a, b) = (tmp.path().join("a.log"), tmp.path().join("b.log"));
        for (p, v) in [(&a, 1.0), (&b, 2.0)] {
            let j = Journal::new(p);
            j.append(&[create_study("s", Direction::Minimize)]).unwrap();
            j.append(&[create_trial(0, &trial(TrialState::Running, None))])
                .unwrap();
            j.append(&[finish_trial(0, TrialState::Complete, Some(v))])
                .unwrap();
        }
        let out = tmp.path().join("merged.log");
        assert_eq!(merge(&[a, b], "s", &out).unwrap(), 2);
        let (studies, _) = read(&out).unwrap();
        let t = &studies[0].trials;
        assert_eq!(
            t.iter().map(|t| t.value).collect::<Vec<_>>(),
            vec![Some(1.0), Some(2.0)]
        );
        assert_eq!(t.iter().map(|t| t.number).collect::<Vec<_>>(), vec![0, 1]);
        // Complete records concatenate.
        let twice = tmp.path().join("twice.log");
        let text = std::fs::read_to_string(&out).unwrap();
        std::fs::write(&twice, format!("{text}{text}")).unwrap();
        assert_eq!(read(&twice).unwrap().0[0].trials.len(), 4);
    }

    #[test]
    fn datetimes_have_optuna_s_form() {
        let t = now_iso();
        assert_eq!(t.len(), "2026-12-16T15:59:20.106989+00:00".len(), "{t}");
        assert!(
            t.starts_with("20") && t.ends_with("+00:00") && &t[10..11] == "T",
            "{t}"
        );
    }
}
