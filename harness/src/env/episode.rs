//! Episode generation: the paper's Algorithm 1 (lines 4–13), with rejection of unreachable or
//! forbidden samples, and fixed episodes (test sets).

use agents::EnvError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::{EnvConfig, GptpReading};
use crate::sim::check::FieldError;
use crate::sim::obstacle::{ObstacleSpec, Scene};
use crate::sim::robot::{to_parry, RobotModel};

/// One episode: start and goal TCP positions and the obstacles (empty = no obstacle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeSpec {
    /// Start TCP position (m).
    pub start_m: [f64; 3],
    /// Goal TCP position (m).
    pub goal_m: [f64; 3],
    /// Obstacles of the episode.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
}

impl EpisodeSpec {
    /// Checks numbers and shapes.
    pub fn validate(&self) -> Result<(), FieldError> {
        for (name, v) in [("start_m", self.start_m), ("goal_m", self.goal_m)] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(FieldError {
                    field: name.into(),
                    expected: "three finite numbers (m)".into(),
                    found: format!("{v:?}"),
                });
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            o.validate(&format!("obstacles[{i}]"))?;
        }
        Ok(())
    }

    /// Whether start and goal lie on the same side (same sign of y; y = 0 counts as positive).
    pub fn same_side(&self) -> bool {
        (self.start_m[1] >= 0.0) == (self.goal_m[1] >= 0.0)
    }
}

fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// Keeps the start and goal of `spec` and draws new positions for its obstacles from
/// `episode.obstacle_region` under the same rules as [`sample`] (goal margin and goal link
/// clearance, start margin, start link clearance when present from step 0). The paper's lab
/// tests (Table 2) reuse Table 1's starts and goals with obstacles placed elsewhere.
pub fn redraw_obstacles(
    cfg: &EnvConfig,
    model: &RobotModel,
    home: &[f64],
    tool_rot: UnitQuaternion<f64>,
    spec: &EpisodeSpec,
    rng: &mut ChaCha8Rng,
) -> Result<EpisodeSpec, EnvError> {
    let e = &cfg.episode;
    let r = &e.obstacle_region;
    let pose_q = |p: [f64; 3]| ik_at(cfg, model, home, tool_rot, p);
    let (Some(q_goal), Some(q_start)) = (pose_q(spec.goal_m), pose_q(spec.start_m)) else {
        return Err(EnvError::Failed(format!(
            "start {:?} or goal {:?} is not reachable",
            spec.start_m, spec.goal_m
        )));
    };
    let mut obstacles = Vec::with_capacity(spec.obstacles.len());
    for o in &spec.obstacles {
        let mut found = None;
        for _ in 0..e.max_draws {
            let cand = ObstacleSpec {
                position_m: [0, 1, 2].map(|i| uniform(rng, r.min_m[i], r.max_m[i])),
                ..o.clone()
            };
            let scene = Scene::new(vec![ObstacleSpec {
                appear_step: 0,
                ..cand.clone()
            }]);
            let clear = |p: [f64; 3], margin: f64| {
                scene
                    .distance_to_point(&Vector3::from(p))
                    .is_none_or(|d| d >= margin)
            };
            if !clear(spec.goal_m, e.goal_margin_m) || !clear(spec.start_m, e.start_margin_m) {
                continue;
            }
            if e.goal_link_clearance
                && arm_within(cfg, model, &scene, &q_goal, e.goal_link_margin_m)
            {
                continue;
            }
            if e.start_link_clearance
                && cand.appear_step == 0
                && arm_within(cfg, model, &scene, &q_start, 0.0)
            {
                continue;
            }
            found = Some(cand);
            break;
        }
        obstacles.push(found.ok_or_else(|| {
            EnvError::Failed(format!(
                "no obstacle position for start {:?}, goal {:?} in episode.max_draws = {} draws",
                spec.start_m, spec.goal_m, e.max_draws
            ))
        })?);
    }
    Ok(EpisodeSpec {
        obstacles,
        ..spec.clone()
    })
}

/// Joint angles (rad) that put the TCP at `p` (m) with the fixed tool orientation, solved from
/// home; `None` when IK does not converge.
fn ik_at(
    cfg: &EnvConfig,
    model: &RobotModel,
    home: &[f64],
    tool_rot: UnitQuaternion<f64>,
    p: [f64; 3],
) -> Option<Vec<f64>> {
    let sol = model.ik_at(p, &tool_rot, home, home, &cfg.robot.ik);
    sol.converged.then_some(sol.q)
}

/// Whether any arm collider at joint angles `q` comes closer than `margin` (m; 0 = touches) to an
/// obstacle of `scene`.
fn arm_within(cfg: &EnvConfig, model: &RobotModel, scene: &Scene, q: &[f64], margin: f64) -> bool {
    let m = crate::sim::measure_pose(model, scene, q, cfg.absent_distance_m);
    m.contact || m.clearance_m < margin
}

/// Draws the sampled obstacle: its spec, and the same obstacle where it stands (after its motion,
/// present from step 0), against which the sampling rules are checked.
fn draw_obstacle(cfg: &EnvConfig, rng: &mut ChaCha8Rng) -> (ObstacleSpec, ObstacleSpec) {
    let e = &cfg.episode;
    let r = &e.obstacle_region;
    let mut shape = e.obstacle_shape.clone();
    let mut yaw = 0.0;
    let mut stand = [0, 1, 2].map(|i| uniform(rng, r.min_m[i], r.max_m[i]));
    if let Some(rs) = &e.random_shape {
        shape = rs.draw(rng);
        if rs.on_floor {
            stand[2] = shape.local_bounds().1[2];
        }
        if rs.random_yaw {
            yaw = uniform(rng, 0.0, std::f64::consts::PI);
        }
    }
    let travel = e
        .obstacle_move_steps
        .map_or(0.0, |m| f64::from(m) * cfg.control.control_dt_s);
    // Drawn only when asked for, so that configurations without it keep their random streams.
    let appear_step = match e.appear_step_max {
        Some(m) if m > e.appear_step => rng.random_range(e.appear_step..=m),
        _ => e.appear_step,
    };
    let spec = ObstacleSpec {
        shape,
        position_m: [0, 1, 2].map(|i| stand[i] - e.obstacle_velocity_mps[i] * travel),
        yaw_rad: yaw,
        appear_step,
        velocity_mps: e.obstacle_velocity_mps,
        // Without a velocity the obstacle stands whatever the step count says (a training
        // mixture's entry stops a walking obstacle by zeroing its velocity alone).
        move_steps: e
            .obstacle_move_steps
            .filter(|_| e.obstacle_velocity_mps != [0.0; 3]),
        appear_after: None,
    };
    let standing = ObstacleSpec {
        position_m: stand,
        appear_step: 0,
        velocity_mps: [0.0; 3],
        move_steps: None,
        ..spec.clone()
    };
    (spec, standing)
}

/// Smallest distance (m) between two obstacles placed at their step-0 poses.
fn obstacle_gap(a: &ObstacleSpec, b: &ObstacleSpec) -> f64 {
    let place = |o: &ObstacleSpec| {
        let pose = Isometry3::from_parts(
            Translation3::from(Vector3::from(o.position_m)),
            UnitQuaternion::from_euler_angles(0.0, 0.0, o.yaw_rad),
        );
        o.shape
            .parts()
            .into_iter()
            .map(move |(l, s)| (to_parry(&(pose * l)), s))
            .collect::<Vec<_>>()
    };
    let (pa, pb) = (place(a), place(b));
    let mut min = f64::INFINITY;
    for (x, sx) in &pa {
        for (y, sy) in &pb {
            let d = parry3d::query::distance(x, &**sx, y, &**sy)
                .map(|d| f64::from(d.distance))
                .unwrap_or(0.0);
            min = min.min(d);
        }
    }
    min
}

/// Draws `episode.extra_obstacles` beside the first obstacle, for the goal `goal`, onto
/// `obstacles` (as they appear) and `standing` (where they stand); false when one stands
/// closer to another than its `min_gap_m` (the draw is rejected, every extra drawn still).
fn draw_extras(
    cfg: &EnvConfig,
    rng: &mut ChaCha8Rng,
    goal: [f64; 3],
    obstacles: &mut Vec<ObstacleSpec>,
    standing: &mut Vec<ObstacleSpec>,
) -> bool {
    let mut extras_ok = true;
    for x in &cfg.episode.extra_obstacles {
        let mut p = [0, 1, 2].map(|i| uniform(rng, x.region.min_m[i], x.region.max_m[i]));
        if x.mirror_y_to_goal && (p[1] >= 0.0) != (goal[1] >= 0.0) {
            p[1] = -p[1];
        }
        let spec = ObstacleSpec {
            shape: x.shape.clone(),
            position_m: p,
            yaw_rad: 0.0,
            appear_step: x.appear_step,
            velocity_mps: [0.0; 3],
            move_steps: None,
            appear_after: x.appear_after_first.then_some(0),
        };
        let stand = ObstacleSpec {
            appear_step: 0,
            appear_after: None,
            ..spec.clone()
        };
        if standing
            .iter()
            .any(|o| obstacle_gap(o, &stand) < x.min_gap_m)
        {
            extras_ok = false;
        }
        obstacles.push(spec);
        standing.push(stand);
    }
    extras_ok
}

/// Draws one episode per Algorithm 1. Deterministic in `rng`.
pub fn sample(
    cfg: &EnvConfig,
    model: &RobotModel,
    home: &[f64],
    tool_rot: UnitQuaternion<f64>,
    rng: &mut ChaCha8Rng,
) -> Result<EpisodeSpec, EnvError> {
    let e = &cfg.episode;
    let ws = &e.workspace;
    let reachable = |p: [f64; 3]| ik_at(cfg, model, home, tool_rot, p);
    let point = |rng: &mut ChaCha8Rng, y: (f64, f64)| -> [f64; 3] {
        [
            uniform(rng, ws.min_m[0], ws.max_m[0]),
            uniform(rng, y.0, y.1),
            uniform(rng, ws.min_m[2], ws.max_m[2]),
        ]
    };
    let full_y = (ws.min_m[1], ws.max_m[1]);
    // Presence and side are drawn once per episode, before any rejection, so that rejected
    // draws cannot bias their frequencies: only positions are re-drawn.
    // Line 4: the obstacle is hidden when uniform(0,1) > p_obs.
    let present = rng.random::<f64>() <= e.p_obs;
    // Lines 10–13: the start's side (sign of y) relative to the goal's.
    let u = rng.random::<f64>();
    let same = match e.gptp_reading {
        GptpReading::Text => u < e.p_gptp,
        GptpReading::Algorithm => u > e.p_gptp,
    };
    for _ in 0..e.max_draws {
        if !present {
            let goal = point(rng, full_y);
            let start = point(rng, full_y);
            if reachable(goal).is_some() && reachable(start).is_some() {
                return Ok(EpisodeSpec {
                    start_m: start,
                    goal_m: goal,
                    obstacles: vec![],
                });
            }
            continue;
        }
        let (obstacle, standing) = draw_obstacle(cfg, rng);
        // Line 9: goal not inside an obstacle nor in the forbidden zone near it (obstacles
        // checked where they stand).
        let goal = point(rng, full_y);
        let mut obstacles = vec![obstacle];
        let mut standing = vec![standing];
        if !draw_extras(cfg, rng, goal, &mut obstacles, &mut standing) {
            continue;
        }
        let scene = Scene::new(standing);
        let clear = |p: [f64; 3], margin: f64| {
            scene
                .distance_to_point(&Vector3::from(p))
                .is_none_or(|d| d >= margin)
        };
        if !clear(goal, e.goal_margin_m) {
            continue;
        }
        let goal_pos = goal[1] >= 0.0;
        let want_pos = goal_pos == same;
        let y = if want_pos {
            (ws.min_m[1].max(0.0), ws.max_m[1])
        } else {
            (ws.min_m[1], ws.max_m[1].min(0.0))
        };
        if y.0 >= y.1 {
            // The workspace has no such side for this goal: draw another goal.
            continue;
        }
        let start = point(rng, y);
        if !clear(start, e.start_margin_m) {
            continue;
        }
        let Some(q_goal) = reachable(goal) else {
            continue;
        };
        let Some(q_start) = reachable(start) else {
            continue;
        };
        if e.goal_link_clearance && arm_within(cfg, model, &scene, &q_goal, e.goal_link_margin_m) {
            continue;
        }
        if e.start_link_clearance
            && obstacles[0].appear_step == 0
            && arm_within(cfg, model, &scene, &q_start, 0.0)
        {
            continue;
        }
        return Ok(EpisodeSpec {
            start_m: start,
            goal_m: goal,
            obstacles,
        });
    }
    Err(EnvError::Failed(format!(
        "no valid episode in episode.max_draws = {} draws; widen the workspace or lower the margins",
        e.max_draws
    )))
}
