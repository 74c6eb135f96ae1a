//! Fixed test sets: generated with Algorithm 1 from a scenario's `env.episode` rules, stored as
//! CSV (metres), one episode per row, and read back with validation.

use agents::EnvError;
use std::path::{Path, PathBuf};

use super::ScenarioError;
use crate::config::{BuildError, EnvConfig};
use crate::env::{EpisodeSpec, ReachAvoidEnv};
use crate::sim::obstacle::ObstacleSpec;

/// The columns, in order.
pub const COLUMNS: [&str; 12] = [
    "id",
    "start_x",
    "start_y",
    "start_z",
    "goal_x",
    "goal_y",
    "goal_z",
    "obstacle_x",
    "obstacle_y",
    "obstacle_z",
    "obstacle_present",
    "appear_step",
];

/// Writes episodes as CSV text (obstacle columns of an obstacle-free row hold zeros).
pub fn to_csv(episodes: &[EpisodeSpec]) -> String {
    let mut s = COLUMNS.join(",");
    s.push('\n');
    for (i, e) in episodes.iter().enumerate() {
        let (o, present, appear) = match e.obstacles.first() {
            Some(o) => (o.position_m, 1, o.appear_step),
            None => ([0.0; 3], 0, 0),
        };
        s.push_str(&format!(
            "{i},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{present},{appear}\n",
            e.start_m[0],
            e.start_m[1],
            e.start_m[2],
            e.goal_m[0],
            e.goal_m[1],
            e.goal_m[2],
            o[0],
            o[1],
            o[2]
        ));
    }
    s
}

/// Reads and validates a test-set file; obstacles get `env.episode.obstacle_shape`.
pub fn read_csv(path: &Path, env: &EnvConfig) -> Result<Vec<EpisodeSpec>, ScenarioError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ScenarioError::new(path, "testset.file", "a readable CSV file", e))?;
    parse_csv(path, &text, env)
}

/// Parses test-set CSV text; `path` is used in errors.
pub fn parse_csv(
    path: &Path,
    text: &str,
    env: &EnvConfig,
) -> Result<Vec<EpisodeSpec>, ScenarioError> {
    let at =
        |line: usize, field: &str, expected: &str, found: &dyn std::fmt::Display| ScenarioError {
            file: path.to_path_buf(),
            line: Some((line, 1)),
            field: field.to_string(),
            expected: expected.to_string(),
            found: found.to_string(),
        };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((hl, header)) = lines.next() else {
        return Err(at(1, "header", &COLUMNS.join(","), &"an empty file"));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols != COLUMNS {
        return Err(at(hl + 1, "header", &COLUMNS.join(","), &header));
    }
    let ws = &env.episode.workspace;
    let mut out = Vec::new();
    let mut ids = std::collections::BTreeSet::new();
    for (ln, line) in lines {
        let ln = ln + 1;
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != COLUMNS.len() {
            return Err(at(
                ln,
                "row",
                &format!("{} comma-separated values", COLUMNS.len()),
                &format!("{} values", f.len()),
            ));
        }
        let num = |i: usize| -> Result<f64, ScenarioError> {
            f[i].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    at(
                        ln,
                        COLUMNS[i],
                        "a finite number (m)",
                        &format!("{:?}", f[i]),
                    )
                })
        };
        let int = |i: usize| -> Result<u32, ScenarioError> {
            f[i].parse::<u32>().map_err(|_| {
                at(
                    ln,
                    COLUMNS[i],
                    "a non-negative integer",
                    &format!("{:?}", f[i]),
                )
            })
        };
        let id = int(0)?;
        if !ids.insert(id) {
            return Err(at(ln, "id", "a unique id", &id));
        }
        let start = [num(1)?, num(2)?, num(3)?];
        let goal = [num(4)?, num(5)?, num(6)?];
        for (name, p) in [("start", start), ("goal", goal)] {
            if !ws.contains(p) {
                return Err(at(
                    ln,
                    &format!("{name}_x/y/z"),
                    &format!(
                        "a point inside env.episode.workspace {:?}..{:?}",
                        ws.min_m, ws.max_m
                    ),
                    &format!("{p:?}"),
                ));
            }
        }
        let obstacle = [num(7)?, num(8)?, num(9)?];
        let present = int(10)?;
        if present > 1 {
            return Err(at(ln, "obstacle_present", "0 or 1", &present));
        }
        let appear = int(11)?;
        out.push(EpisodeSpec {
            start_m: start,
            goal_m: goal,
            obstacles: if present == 1 {
                vec![ObstacleSpec {
                    shape: env.episode.obstacle_shape.clone(),
                    position_m: obstacle,
                    yaw_rad: 0.0,
                    appear_step: appear,
                    velocity_mps: [0.0; 3],
                    move_steps: None,
                    appear_after: None,
                }]
            } else {
                vec![]
            },
        });
    }
    if out.is_empty() {
        return Err(at(hl + 1, "rows", "at least one episode", &"none"));
    }
    Ok(out)
}

/// Generates `n` episodes with Algorithm 1 from `seed` (a fixed test set).
pub fn generate_testset(
    cfg: &EnvConfig,
    n: usize,
    seed: u64,
) -> Result<Vec<EpisodeSpec>, TestsetError> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    (0..n)
        .map(|_| env.sample_episode().map_err(TestsetError::from))
        .collect()
}

/// `set` with every obstacle moved to a new position drawn from `seed` (starts and goals kept).
pub fn redraw_testset_obstacles(
    cfg: &EnvConfig,
    set: &[EpisodeSpec],
    seed: u64,
) -> Result<Vec<EpisodeSpec>, TestsetError> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    set.iter()
        .map(|e| env.redraw_obstacles(e).map_err(TestsetError::from))
        .collect()
}

/// Why a test set could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum TestsetError {
    /// The environment could not be built.
    #[error(transparent)]
    Build(#[from] BuildError),
    /// Sampling failed.
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// `harness testset`: which rules, how many episodes, and where to.
#[derive(Debug, Clone, clap::Args)]
pub struct TestsetArgs {
    /// Scenario whose env.episode rules are used; the paper defaults when absent.
    pub scenario: Option<PathBuf>,
    /// Seed of the generator.
    #[arg(long, default_value_t = 2022)]
    pub seed: u64,
    /// Number of episodes.
    #[arg(long, default_value_t = 50)]
    pub n: usize,
    /// Step at which the obstacle appears.
    #[arg(long, default_value_t = 0)]
    pub appear_step: u32,
    /// Output file (written atomically); stdout when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep the starts and goals of this test set (CSV) and draw new obstacle positions
    /// (the paper's Table 2 protocol); `--n` is then ignored.
    #[arg(long)]
    pub keep_start_goal: Option<PathBuf>,
}

/// The test set `a` asks for, as CSV text.
pub fn generate(a: &TestsetArgs) -> Result<String, ScenarioError> {
    let mut cfg = match &a.scenario {
        Some(p) => super::load(p, &[])?.env,
        None => EnvConfig::paper(),
    };
    cfg.episode.appear_step = a.appear_step;
    let origin = a
        .scenario
        .clone()
        .unwrap_or_else(|| PathBuf::from("<paper defaults>"));
    let failed = |e: TestsetError| {
        ScenarioError::new(
            &origin,
            "env.episode",
            "rules that produce valid episodes",
            e,
        )
    };
    let set = match &a.keep_start_goal {
        Some(file) => {
            redraw_testset_obstacles(&cfg, &read_csv(file, &cfg)?, a.seed).map_err(failed)?
        }
        None => generate_testset(&cfg, a.n, a.seed).map_err(failed)?,
    };
    Ok(to_csv(&set))
}
