//! Fixed test sets as CSV (metres), one episode per row.

use std::path::Path;

use super::ScenarioError;
use crate::env::config::EnvConfig;
use crate::env::EpisodeSpec;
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
