//! Fixed test sets: generated with Algorithm 1 from a scenario's `env.episode` rules, stored as
//! CSV (metres), one episode per row, and read back with validation.

use std::path::{Path, PathBuf};

use super::benchmark::DrawError;
use super::ScenarioError;
use crate::config::EnvConfig;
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
    let rows = parse_rows(path, &text, env)?;
    let located: Vec<(Row, EpisodeSpec)> =
        rows.into_iter().map(|(l, e)| (Row::Line(l), e)).collect();
    check_geometry(path, &located, env)?;
    Ok(located.into_iter().map(|(_, e)| e).collect())
}

/// Reads and validates a test-set file: CSV (one obstacle per row, the scenario's shape) or
/// JSON (a list of episodes with any obstacles, as `harness testset --out FILE.json` writes
/// them), by extension.
pub fn read_set(path: &Path, env: &EnvConfig) -> Result<Vec<EpisodeSpec>, ScenarioError> {
    if path.extension().is_none_or(|e| e != "json") {
        return read_csv(path, env);
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| ScenarioError::new(path, "testset.file", "a readable JSON file", e))?;
    let episodes: Vec<EpisodeSpec> = serde_json::from_str(&text).map_err(|e| ScenarioError {
        file: path.to_path_buf(),
        line: Some((e.line(), e.column())),
        field: "episodes".into(),
        expected: "a list of episodes ({start_m, goal_m, obstacles})".into(),
        found: e.to_string(),
    })?;
    if episodes.is_empty() {
        return Err(ScenarioError::new(
            path,
            "episodes",
            "at least one episode",
            "none",
        ));
    }
    for (i, e) in episodes.iter().enumerate() {
        e.validate().map_err(|s| {
            ScenarioError::new(
                path,
                format!("episodes[{i}].{}", s.field),
                s.expected,
                s.found,
            )
        })?;
        for (name, p) in [("start_m", e.start_m), ("goal_m", e.goal_m)] {
            if !env.episode.workspace.contains(p) {
                return Err(ScenarioError::new(
                    path,
                    format!("episodes[{i}].{name}"),
                    "a point inside env.episode.workspace",
                    format!("{p:?}"),
                ));
            }
        }
    }
    let located: Vec<(Row, EpisodeSpec)> = episodes
        .into_iter()
        .enumerate()
        .map(|(i, e)| (Row::Index(i), e))
        .collect();
    check_geometry(path, &located, env)?;
    Ok(located.into_iter().map(|(_, e)| e).collect())
}

/// Episodes as the JSON of [`read_set`].
pub fn to_json(episodes: &[EpisodeSpec]) -> String {
    serde_json::to_string_pretty(episodes).unwrap_or_default() + "\n"
}

/// Where an episode stands in its file: a CSV line (1-based) or a JSON list index.
#[derive(Debug, Clone, Copy)]
enum Row {
    Line(usize),
    Index(usize),
}

/// The error of test-set row `row` of `path`: `field` names the CSV columns, which a JSON
/// test set names as the field of the same point.
fn geometry_error(
    path: &Path,
    row: Row,
    field: &str,
    expected: &str,
    found: String,
) -> ScenarioError {
    let (line, field) = match row {
        Row::Line(l) => (Some((l, 1)), field.to_string()),
        Row::Index(i) => {
            let point = if field.starts_with("goal") {
                "goal_m"
            } else {
                "start_m"
            };
            (None, format!("episodes[{i}].{point}"))
        }
    };
    ScenarioError {
        file: path.to_path_buf(),
        line,
        field,
        expected: expected.to_string(),
        found,
    }
}

/// Refuses rows no controller can solve cleanly, as the generator would: a start or goal the
/// arm cannot reach with the fixed tool orientation, a goal inside or touching an obstacle, an
/// arm posed at the goal that touches one (where a moving one ends), or a start pose touching
/// an obstacle present from step 0. The error names the file, the line and the columns.
/// Every start and goal of `rows` must be a pose of the arm with the scenario's tool
/// orientation: an unreachable one would score the arm's reach, not the controller. Returns
/// each row's joint angles at its start and at its goal (rad).
fn check_reach(
    path: &Path,
    rows: &[(Row, EpisodeSpec)],
    reference: &super::reference::ReferenceModel,
) -> Result<Vec<[Vec<f64>; 2]>, ScenarioError> {
    let solve = |row: Row, name: &str, p: [f64; 3]| {
        reference.solve_at(p).map_err(|(pos, rot)| {
            geometry_error(
                path,
                row,
                &format!("{name}_x/y/z"),
                "a point the arm reaches with the fixed tool orientation",
                format!(
                    "{p:?}: inverse kinematics stops {:.1} mm and {:.2}° short",
                    pos * 1e3,
                    rot.to_degrees()
                ),
            )
        })
    };
    rows.iter()
        .map(|(row, e)| {
            Ok([
                solve(*row, "start", e.start_m)?,
                solve(*row, "goal", e.goal_m)?,
            ])
        })
        .collect()
}

fn check_geometry(
    path: &Path,
    rows: &[(Row, EpisodeSpec)],
    env: &EnvConfig,
) -> Result<(), ScenarioError> {
    use super::reference::ReferenceModel;
    use nalgebra::Vector3;
    let reference = ReferenceModel::new(env).map_err(|e| {
        ScenarioError::new(
            path,
            "env.robot",
            "a robot the test set can be checked on",
            e,
        )
    })?;
    let at = |row: Row, field: &str, expected: &str, found: String| {
        geometry_error(path, row, field, expected, found)
    };
    let poses = check_reach(path, rows, &reference)?;
    let end = env.episode.max_steps;
    for ((row, e), [q_start, q_goal]) in rows.iter().zip(&poses) {
        if e.obstacles.is_empty() {
            continue;
        }
        let scene =
            crate::sim::obstacle::Scene::all_present(&e.obstacles, end, env.control.control_dt_s);
        if scene
            .distance_to_point(&Vector3::from(e.goal_m))
            .is_some_and(|d| d <= 0.0)
        {
            return Err(at(
                *row,
                "goal_x/y/z",
                "a goal outside every obstacle",
                format!("{:?}, inside or on the obstacle", e.goal_m),
            ));
        }
        if reference.clearance(q_goal, &e.obstacles, end).contact {
            return Err(at(
                *row,
                "goal_x/y/z",
                "a goal whose arm pose touches no obstacle",
                format!("{:?}: the arm posed there touches the obstacle", e.goal_m),
            ));
        }
        let at_start: Vec<ObstacleSpec> = e
            .obstacles
            .iter()
            .filter(|o| o.appear_step == 0)
            .cloned()
            .collect();
        if !at_start.is_empty() && reference.clearance(q_start, &at_start, 0).contact {
            return Err(at(
                *row,
                "start_x/y/z",
                "a start whose arm pose touches no obstacle present from step 0",
                format!("{:?}: the arm posed there touches the obstacle", e.start_m),
            ));
        }
    }
    Ok(())
}

/// Parses test-set CSV text (columns and values only, no geometry), with each episode's
/// 1-based line number; `path` is used in errors.
fn parse_rows(
    path: &Path,
    text: &str,
    env: &EnvConfig,
) -> Result<Vec<(usize, EpisodeSpec)>, ScenarioError> {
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
    let mut out = Vec::new();
    let mut ids = std::collections::BTreeSet::new();
    for (ln, line) in lines {
        let ln = ln + 1;
        out.push((ln, parse_row(&at, ln, line, env, &mut ids)?));
    }
    if out.is_empty() {
        return Err(at(hl + 1, "rows", "at least one episode", &"none"));
    }
    Ok(out)
}

/// The error of a test-set CSV line: (line, field, expected, found).
type RowError<'a> = dyn Fn(usize, &str, &str, &dyn std::fmt::Display) -> ScenarioError + 'a;

/// The episode of CSV line `ln` (`line`); `ids` holds the ids seen so far.
fn parse_row(
    at: &RowError,
    ln: usize,
    line: &str,
    env: &EnvConfig,
    ids: &mut std::collections::BTreeSet<u32>,
) -> Result<EpisodeSpec, ScenarioError> {
    let ws = &env.episode.workspace;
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
    Ok(EpisodeSpec {
        start_m: start,
        goal_m: goal,
        obstacles: if present == 1 {
            vec![fixed_obstacle(env, obstacle, appear)]
        } else {
            vec![]
        },
    })
}

/// A test-set CSV row's obstacle: `env.episode.obstacle_shape` standing at `position_m` from
/// step `appear_step` on.
fn fixed_obstacle(env: &EnvConfig, position_m: [f64; 3], appear_step: u32) -> ObstacleSpec {
    ObstacleSpec {
        shape: env.episode.obstacle_shape.clone(),
        position_m,
        yaw_rad: 0.0,
        appear_step,
        velocity_mps: [0.0; 3],
        move_steps: None,
        appear_after: None,
    }
}

/// Generates `n` episodes with Algorithm 1 from `seed` (a fixed test set).
pub fn generate_testset(
    cfg: &EnvConfig,
    n: usize,
    seed: u64,
) -> Result<Vec<EpisodeSpec>, DrawError> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    (0..n)
        .map(|_| env.sample_episode().map_err(DrawError::from))
        .collect()
}

/// `set` with every obstacle moved to a new position drawn from `seed` (starts and goals kept).
pub fn redraw_testset_obstacles(
    cfg: &EnvConfig,
    set: &[EpisodeSpec],
    seed: u64,
) -> Result<Vec<EpisodeSpec>, DrawError> {
    let mut env = ReachAvoidEnv::new(cfg.clone(), seed)?;
    set.iter()
        .map(|e| env.redraw_obstacles(e).map_err(DrawError::from))
        .collect()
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
    /// Output file (written atomically): JSON when it ends in `.json` (any obstacles), else CSV;
    /// CSV on stdout when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep the starts and goals of this test set (CSV) and draw new obstacle positions
    /// (the paper's Table 2 protocol); `--n` is then ignored.
    #[arg(long)]
    pub keep_start_goal: Option<PathBuf>,
    /// Benchmark rules: keep only episodes that are fair against the reference arm (the
    /// straight line): its start pose and, at the obstacle's appearance step, every link at
    /// least `--appear-margin-m` from the obstacle, and the goal pose touching nothing. The
    /// counts of candidates and rejections go to `<out stem>.draws.json` (stderr without
    /// `--out`).
    #[arg(long)]
    pub benchmark: bool,
    /// Benchmark rules, and keep only episodes in which the straight line touches the
    /// obstacle (first at step 3 or later).
    #[arg(long)]
    pub require_avoidance: bool,
    /// `--require-avoidance`, with each obstacle appearing mid-path: at the largest step ≥ 2
    /// at which the reference arm is still `--appear-margin-m` away.
    #[arg(long)]
    pub sudden: bool,
    /// The benchmark rules' clearance (m).
    #[arg(long, default_value_t = 0.10)]
    pub appear_margin_m: f64,
}

impl TestsetArgs {
    /// The benchmark filter the flags ask for, if any.
    pub fn filter(&self) -> Option<super::benchmark::EpisodeFilter> {
        (self.benchmark || self.require_avoidance || self.sudden).then(|| {
            super::benchmark::EpisodeFilter {
                appear_margin_m: self.appear_margin_m,
                require_avoidance: self.require_avoidance || self.sudden,
                sudden: self.sudden,
                ..Default::default()
            }
        })
    }
}

/// A generated test set, and how it was drawn when benchmark rules applied.
pub type Generated = (Vec<EpisodeSpec>, Option<super::benchmark::DrawReport>);

/// The test set as the text of `out`'s format: JSON for `.json`, else CSV (one obstacle per
/// row; a set with several obstacles per episode or shapes of its own needs JSON).
pub fn render(set: &[EpisodeSpec], out: Option<&Path>) -> Result<String, ScenarioError> {
    if out.is_some_and(|p| p.extension().is_some_and(|e| e == "json")) {
        return Ok(to_json(set));
    }
    if set.iter().any(|e| e.obstacles.len() > 1) {
        return Err(ScenarioError::new(
            out.unwrap_or(Path::new("<stdout>")),
            "--out",
            "a .json file for episodes with more than one obstacle (CSV holds one per row)",
            "CSV",
        ));
    }
    Ok(to_csv(set))
}

/// The test set `a` asks for.
pub fn generate(a: &TestsetArgs) -> Result<Generated, ScenarioError> {
    let mut cfg = match &a.scenario {
        Some(p) => super::load(p, &[])?.env,
        None => EnvConfig::paper(),
    };
    cfg.episode.appear_step = a.appear_step;
    let origin = a
        .scenario
        .clone()
        .unwrap_or_else(|| PathBuf::from("<paper defaults>"));
    let failed = |e: DrawError| {
        ScenarioError::new(
            &origin,
            "env.episode",
            "rules that produce valid episodes",
            e,
        )
    };
    if !(a.appear_margin_m >= 0.0 && a.appear_margin_m.is_finite()) {
        return Err(ScenarioError::new(
            &origin,
            "--appear-margin-m",
            "a non-negative distance (m)",
            a.appear_margin_m,
        ));
    }
    let (set, report) = match (&a.keep_start_goal, a.filter()) {
        (Some(_), Some(_)) => {
            return Err(ScenarioError::new(
                &origin,
                "--keep-start-goal",
                "no benchmark flags with it (the starts and goals are given)",
                "--benchmark, --require-avoidance or --sudden",
            ))
        }
        (Some(file), None) => (
            redraw_testset_obstacles(&cfg, &read_csv(file, &cfg)?, a.seed).map_err(failed)?,
            None,
        ),
        (None, Some(f)) => {
            let (set, report) =
                super::benchmark::generate(&cfg, a.n, a.seed, &f).map_err(failed)?;
            (set, Some(report))
        }
        (None, None) => (generate_testset(&cfg, a.n, a.seed).map_err(failed)?, None),
    };
    Ok((set, report))
}

/// Where the draw report of a test set written to `out` goes: `<stem>.draws.json` beside it.
pub fn draws_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("testset");
    out.with_file_name(format!("{stem}.draws.json"))
}
