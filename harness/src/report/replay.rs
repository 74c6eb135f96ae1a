//! `harness replay`: one episode of a run in 3D, as a single self-contained HTML page that
//! works from `file://` with no server and no network. Everything comes from the eval job's
//! result files: the step rows (joint angles, TCP, `d_obs`, acting agent, contact, the head's hit
//! points, which obstacles stand) and `scene.json` (the arm's chain and colliders, the head's
//! mounts, the obstacles' parts and motion). Here the chain is multiplied out, each collider
//! and obstacle part placed at every step, the touching pairs and the nearest approach found
//! (parry, on the same shapes the simulator used); the page's own small renderer
//! (`replay.js`, canvas 2D, painter's algorithm) only draws.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;
use serde::Serialize;
use std::path::{Path, PathBuf};

use super::read::{dirs_with, read_job, JobData, StepRec};
use super::ReportError;
use crate::results::io::read_json;
use crate::results::scene::{Pose, SceneFile, Shape};

/// The page's renderer and controls, inlined into every replay.
const SCRIPT: &str = include_str!("replay.js");

/// `harness replay`: which episode of which run, and where the page goes.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ReplayArgs {
    /// Run directory (an eval job below it must have recorded steps: `eval.record_steps`).
    pub run_dir: PathBuf,
    /// Episode id in the test set.
    #[arg(long)]
    pub episode: usize,
    /// Scenario name (default: the first job with recorded steps).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Cell id, e.g. cell-1 or a named cell (default: the first).
    #[arg(long)]
    pub cell: Option<String>,
    /// A controller to show (repeatable; side by side, toggled on the page; default: every
    /// controller the job recorded).
    #[arg(long = "controller")]
    pub controllers: Vec<String>,
    /// Output directory.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
}

/// One placed shape at one step: translation (m) and quaternion (x, y, z, w), rounded.
type Pose7 = [f64; 7];

/// One sensor's ray at one step: aperture (m), the end of the ray (m), whether the reading is
/// valid (the end is then the point it hit).
type Ray = ([f64; 3], [f64; 3], bool);

/// A closest arm–obstacle pair: distance (m), the arm's point and the obstacle's (m).
type Pair = (f64, [f64; 3], [f64; 3]);

/// One controller's episode, step by step.
#[derive(Debug, Default, Serialize)]
struct View {
    controller: String,
    variant: String,
    /// Final error (m) and any contact, from the step rows.
    e_final_m: f64,
    collision: bool,
    /// Per step, 1-based.
    t: Vec<u32>,
    tcp_m: Vec<[f64; 3]>,
    e_m: Vec<f64>,
    d_obs_m: Vec<f64>,
    d_obs_truth_m: Vec<f64>,
    clearance_m: Vec<f64>,
    acting: Vec<u8>,
    contact: Vec<bool>,
    /// Per step, per arm collider.
    arm: Vec<Vec<Pose7>>,
    /// Per step: the arm colliders that touch an obstacle.
    touching: Vec<Vec<usize>>,
    /// Per step, per obstacle: present, and its parts' poses.
    obstacles: Vec<Vec<(bool, Vec<Pose7>)>>,
    /// Per step, per sensor: aperture (m), the end of the ray (m), whether the reading is valid.
    rays: Vec<Vec<Ray>>,
    /// The step of the smallest clearance with obstacles present, and its point pair.
    nearest: Option<Nearest>,
}

/// The nearest approach of the arm to an obstacle over the episode.
#[derive(Debug, Serialize)]
struct Nearest {
    /// Index into the view's steps.
    step: usize,
    /// Distance (m; 0 when touching).
    distance_m: f64,
    /// The arm's point and the obstacle's (m).
    arm_m: [f64; 3],
    obstacle_m: [f64; 3],
}

/// Everything the page draws.
#[derive(Debug, Serialize)]
struct Data<'a> {
    title: String,
    episode: usize,
    start_m: [f64; 3],
    goal_m: [f64; 3],
    arm_shapes: Vec<&'a Shape>,
    arm_links: Vec<&'a str>,
    obstacle_shapes: Vec<Vec<&'a Shape>>,
    views: Vec<View>,
}

fn r4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

fn iso(p: &Pose) -> Isometry3<f64> {
    let [x, y, z, w] = p.quat_xyzw;
    Isometry3::from_parts(
        Translation3::from(Vector3::from(p.xyz_m)),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

fn pose7(p: &Isometry3<f64>) -> Pose7 {
    let (t, q) = (p.translation.vector, p.rotation.quaternion());
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w].map(r4)
}

fn parry_pose(p: &Isometry3<f64>) -> parry3d::math::Pose {
    let (t, q) = (p.translation.vector, p.rotation.quaternion());
    parry3d::math::Pose::from_parts(
        parry3d::math::Vector::new(t.x as f32, t.y as f32, t.z as f32),
        parry3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32)
            .normalize(),
    )
}

/// The parry shape of a scene shape; `None` for a hull or mesh parry cannot rebuild (it is
/// drawn, but not checked for touching).
fn parry_shape(s: &Shape) -> Option<SharedShape> {
    let v = |p: &[f64; 3]| parry3d::math::Vector::new(p[0] as f32, p[1] as f32, p[2] as f32);
    Some(match s {
        Shape::Ball { radius_m } => SharedShape::ball(*radius_m as f32),
        Shape::Cuboid { half_m } => {
            SharedShape::cuboid(half_m[0] as f32, half_m[1] as f32, half_m[2] as f32)
        }
        Shape::Capsule { a_m, b_m, radius_m } => {
            SharedShape::capsule(v(a_m), v(b_m), *radius_m as f32)
        }
        Shape::Cylinder {
            half_height_m,
            radius_m,
        } => SharedShape::cylinder(*half_height_m as f32, *radius_m as f32),
        Shape::Hull { points_m, .. } => {
            SharedShape::convex_hull(&points_m.iter().map(v).collect::<Vec<_>>())?
        }
        Shape::Mesh {
            points_m,
            triangles,
        } => SharedShape::trimesh(points_m.iter().map(v).collect(), triangles.clone()).ok()?,
    })
}

/// Chain frames (index 0 = base, k = after joint k) for joint angles `q` (rad).
fn frames(scene: &SceneFile, q: &[f64]) -> Vec<Isometry3<f64>> {
    let mut t = Isometry3::identity();
    let mut out = vec![t];
    for (j, qi) in scene.arm.joints.iter().zip(q) {
        let axis = Unit::new_normalize(Vector3::from(j.axis));
        t = t * iso(&j.origin) * UnitQuaternion::from_axis_angle(&axis, *qi);
        out.push(t);
    }
    out
}

/// The placed shapes of one step: arm colliders and every obstacle's parts (present or not).
struct Placed {
    arm: Vec<Isometry3<f64>>,
    obstacles: Vec<(bool, Vec<Isometry3<f64>>)>,
    tcp: Isometry3<f64>,
    chain: Vec<Isometry3<f64>>,
}

fn place(scene: &SceneFile, ep: &crate::results::scene::Episode, s: &StepRec) -> Placed {
    let chain = frames(scene, &s.q_rad);
    let last = chain.last().copied().unwrap_or_else(Isometry3::identity);
    let arm = scene
        .arm
        .colliders
        .iter()
        .map(|c| chain.get(c.frame).copied().unwrap_or(last) * iso(&c.local))
        .collect();
    let obstacles = ep
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let p = o.position_at(s.t, scene.control_dt_s);
            let at = Isometry3::from_parts(
                Translation3::from(Vector3::from(p)),
                UnitQuaternion::from_euler_angles(0.0, 0.0, o.yaw_rad),
            );
            let present = i < 64 && s.present_mask & (1 << i) != 0;
            (present, o.parts.iter().map(|(l, _)| at * iso(l)).collect())
        })
        .collect();
    Placed {
        arm,
        obstacles,
        tcp: last * iso(&scene.arm.tool),
        chain,
    }
}

/// The closest arm–obstacle pair of a placed step (distance m, arm point, obstacle point), and
/// the arm colliders that touch a present obstacle.
fn proximity(
    arm: &[Option<SharedShape>],
    obst: &[Vec<Option<SharedShape>>],
    p: &Placed,
) -> (Option<Pair>, Vec<usize>) {
    use parry3d::query::{closest_points, ClosestPoints};
    let mut best: Option<Pair> = None;
    let mut touching = Vec::new();
    let v = |x: parry3d::math::Vector| [f64::from(x.x), f64::from(x.y), f64::from(x.z)];
    for (k, (shape, pose)) in arm.iter().zip(&p.arm).enumerate() {
        let Some(shape) = shape else { continue };
        let pa = parry_pose(pose);
        for ((present, poses), shapes) in p.obstacles.iter().zip(obst) {
            if !present {
                continue;
            }
            for (pose_b, shape_b) in poses.iter().zip(shapes) {
                let Some(shape_b) = shape_b else { continue };
                let pb = parry_pose(pose_b);
                match closest_points(&pa, shape.as_ref(), &pb, shape_b.as_ref(), f32::MAX) {
                    Ok(ClosestPoints::Intersecting) => {
                        if !touching.contains(&k) {
                            touching.push(k);
                        }
                        let c = v(pa.translation);
                        best = Some((0.0, c, c));
                    }
                    Ok(ClosestPoints::WithinMargin(a, b)) => {
                        let d = f64::from((a - b).length());
                        if best.is_none_or(|(bd, _, _)| d < bd) {
                            best = Some((d, v(a), v(b)));
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    (best, touching)
}

/// Largest disagreement (m) between the TCP the scene's chain puts at a step's joint angles and
/// the TCP the step recorded: beyond it the scene is not the arm that ran.
const FK_TOLERANCE_M: f64 = 1e-3;

fn view(
    scene: &SceneFile,
    job: &JobData,
    controller: &str,
    variant: &str,
    episode: usize,
) -> Result<View, String> {
    let ep = &scene.episodes[episode];
    let mut steps: Vec<&StepRec> = job
        .steps
        .iter()
        .filter(|s| s.controller == controller && s.variant == variant && s.episode == episode)
        .collect();
    steps.sort_by_key(|s| s.t);
    let arm_shapes: Vec<_> = scene
        .arm
        .colliders
        .iter()
        .map(|c| parry_shape(&c.shape))
        .collect();
    let obst_shapes: Vec<Vec<_>> = ep
        .obstacles
        .iter()
        .map(|o| o.parts.iter().map(|(_, s)| parry_shape(s)).collect())
        .collect();
    let goal = Vector3::from(ep.goal_m);
    let mut v = View {
        controller: controller.into(),
        variant: variant.into(),
        collision: steps.iter().any(|s| s.contact),
        ..View::default()
    };
    let mut nearest: Option<(usize, f64)> = None;
    for (i, s) in steps.iter().enumerate() {
        let p = place(scene, ep, s);
        let off = (p.tcp.translation.vector - Vector3::from(s.tcp_m)).norm();
        if off.is_nan() || off > FK_TOLERANCE_M {
            return Err(format!(
                "the arm's chain puts the TCP {:.1} mm from where {controller} recorded it at step {} of episode {episode}: this scene is not the arm that ran",
                off * 1e3,
                s.t
            ));
        }
        let e = (Vector3::from(s.tcp_m) - goal).norm();
        let (close, touching) = proximity(&arm_shapes, &obst_shapes, &p);
        if s.present_mask != 0 && nearest.is_none_or(|(_, c)| s.clearance_m < c) {
            nearest = Some((i, s.clearance_m));
            v.nearest = close.map(|(d, a, b)| Nearest {
                step: i,
                distance_m: r4(d),
                arm_m: a.map(r4),
                obstacle_m: b.map(r4),
            });
        }
        v.push(s, &p, e, touching, rays(scene, &p, s));
    }
    Ok(v)
}

impl View {
    /// Appends step `s`, placed as `p`, with its error `e` (m) and touching colliders.
    fn push(&mut self, s: &StepRec, p: &Placed, e: f64, touching: Vec<usize>, rays: Vec<Ray>) {
        self.t.push(s.t);
        self.tcp_m.push(s.tcp_m.map(r4));
        self.e_m.push(r4(e));
        self.d_obs_m.push(r4(s.d_obs_m));
        self.d_obs_truth_m.push(r4(s.d_obs_truth_m));
        self.clearance_m.push(r4(s.clearance_m));
        self.acting.push(s.acting);
        self.contact.push(s.contact);
        self.arm.push(p.arm.iter().map(pose7).collect());
        self.touching.push(touching);
        self.obstacles.push(
            p.obstacles
                .iter()
                .map(|(on, parts)| (*on, parts.iter().map(pose7).collect()))
                .collect(),
        );
        self.rays.push(rays);
        self.e_final_m = r4(e);
    }
}

/// Each sensor's aperture and the end of its ray: the hit point of a valid reading, else the
/// head's largest range along the axis.
fn rays(scene: &SceneFile, p: &Placed, s: &StepRec) -> Vec<Ray> {
    let Some(head) = &scene.head else {
        return Vec::new();
    };
    if s.hits.is_empty() {
        return Vec::new();
    }
    head.sensors
        .iter()
        .zip(&s.hits)
        .map(|(sensor, hit)| {
            let f = sensor.frame.and_then(|k| p.chain.get(k)).unwrap_or(&p.tcp);
            let o = f * Point3::from(sensor.position_m);
            let d = f.rotation * Vector3::from(sensor.direction);
            let end = hit.unwrap_or_else(|| {
                let e = o + d * head.max_range_m;
                [e.x, e.y, e.z]
            });
            ([o.x, o.y, o.z].map(r4), end.map(r4), hit.is_some())
        })
        .collect()
}

/// Writes the replay of `args.episode` from the first eval job below `args.run_dir` that
/// matches and recorded its steps and scene (`eval.record_steps`) into `args.out`; returns the
/// page's path.
pub fn write_replay(args: &ReplayArgs) -> Result<PathBuf, ReportError> {
    let (run_dir, out_dir) = (args.run_dir.as_path(), args.out.as_path());
    // What the matching jobs did record, for an error that says what there is instead.
    let (mut seen_steps, mut recorded) = (false, Vec::<String>::new());
    for dir in dirs_with(run_dir, "steps.parquet")? {
        let job = read_job(&dir)?;
        if args.scenario.as_ref().is_some_and(|s| *s != job.scenario)
            || args.cell.as_ref().is_some_and(|c| *c != job.cell)
        {
            continue;
        }
        seen_steps = true;
        let scene_file = dir.join("scene.json");
        if !scene_file.exists() {
            continue;
        }
        let scene: SceneFile = read_json(&scene_file)?;
        if let Some(page) = replay_job(&job, &scene, args, out_dir)? {
            return Ok(page);
        }
        let n = scene.episodes.len();
        let controllers: std::collections::BTreeSet<&str> =
            job.steps.iter().map(|s| s.controller.as_str()).collect();
        recorded.push(format!(
            "{} {} seed {}: episodes 0–{} of {}",
            job.scenario,
            job.cell,
            job.seed,
            n.saturating_sub(1),
            controllers.into_iter().collect::<Vec<_>>().join(", ")
        ));
    }
    let filter = format!(
        "{}{}{}",
        args.scenario
            .as_ref()
            .map(|s| format!(" of scenario {s}"))
            .unwrap_or_default(),
        args.cell
            .as_ref()
            .map(|c| format!(" in cell {c}"))
            .unwrap_or_default(),
        if args.controllers.is_empty() {
            String::new()
        } else {
            format!(" with controller(s) {}", args.controllers.join(", "))
        },
    );
    let hint = if !recorded.is_empty() {
        format!("; recorded there: {}", recorded.join("; "))
    } else if seen_steps {
        " (its jobs have no scene.json: runs written before replays; run the scenario again)".into()
    } else {
        " (run the scenario with eval.record_steps = true)".into()
    };
    Err(ReportError::Io(format!(
        "{}: no recorded episode {}{filter}{hint}",
        run_dir.display(),
        args.episode,
    )))
}

/// The controllers of `job` to show: those asked for (each must have steps of the episode), else
/// every one that has; with the variant that has the obstacles.
fn chosen(job: &JobData, args: &ReplayArgs) -> Vec<(String, String)> {
    let mut have: Vec<(String, String)> = Vec::new();
    for s in job.steps.iter().filter(|s| s.episode == args.episode) {
        if s.variant == "without_obstacle" {
            continue;
        }
        let key = (s.controller.clone(), s.variant.clone());
        if !have.contains(&key) {
            have.push(key);
        }
    }
    if args.controllers.is_empty() {
        return have;
    }
    args.controllers
        .iter()
        .filter_map(|c| have.iter().find(|(h, _)| h == c).cloned())
        .collect()
}

fn replay_job(
    job: &JobData,
    scene: &SceneFile,
    args: &ReplayArgs,
    out_dir: &Path,
) -> Result<Option<PathBuf>, ReportError> {
    let chosen = chosen(job, args);
    if chosen.is_empty() || chosen.len() < args.controllers.len() {
        return Ok(None);
    }
    let Some(ep) = scene.episodes.get(args.episode) else {
        return Ok(None);
    };
    let data = Data {
        title: format!(
            "{} · {} · seed {} · episode {}",
            job.scenario, job.cell, job.seed, args.episode
        ),
        episode: args.episode,
        start_m: ep.start_m,
        goal_m: ep.goal_m,
        arm_shapes: scene.arm.colliders.iter().map(|c| &c.shape).collect(),
        arm_links: scene
            .arm
            .colliders
            .iter()
            .map(|c| c.link.as_str())
            .collect(),
        obstacle_shapes: ep
            .obstacles
            .iter()
            .map(|o| o.parts.iter().map(|(_, s)| s).collect())
            .collect(),
        views: chosen
            .iter()
            .map(|(c, v)| view(scene, job, c, v, args.episode))
            .collect::<Result<_, _>>()
            .map_err(|e| ReportError::bad(&job.dir.join("scene.json"), e))?,
    };
    let json =
        serde_json::to_string(&data).map_err(|e| ReportError::Io(format!("replay data: {e}")))?;
    let page = out_dir.join(replay_file_name(
        &job.scenario,
        &job.cell,
        job.seed,
        args.episode,
    ));
    std::fs::create_dir_all(out_dir)
        .map_err(|e| ReportError::Io(format!("{}: {e}", out_dir.display())))?;
    crate::results::write_atomic(&page, html(&data.title, &json))?;
    Ok(Some(page))
}

/// The headline system's worst episodes of one job, each with the page that replays it.
struct Worst {
    /// The episode with a contact (the first), how many had one.
    contact: (Option<(usize, String)>, usize),
    /// A stuck episode (e > 50 mm) other than the largest e, how many were stuck.
    stuck: (Option<(usize, String)>, usize),
    /// The episode of the largest e, and that e (m).
    largest: Option<(usize, f64, String)>,
}

/// For every eval job below `run_dir` that recorded its scene: the headline system's (of
/// `headlines`, by scenario; else the first by [`choose_headline`]) worst episodes, each replayed
/// (every controller of the job side by side) into `out_dir`; returns a Markdown table linking
/// them (relative to `base`), empty when no job recorded a scene. Old replay pages in `out_dir`
/// are removed first, so that the table never links a stale one.
pub fn worst_episode_replays(
    run_dir: &Path,
    out_dir: &Path,
    base: &Path,
    headlines: &std::collections::BTreeMap<String, String>,
) -> Result<String, ReportError> {
    if let Ok(entries) = std::fs::read_dir(out_dir) {
        for e in entries.flatten() {
            let p = e.path();
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
            if name.is_some_and(|n| n.starts_with("replay-") && n.ends_with(".html")) {
                std::fs::remove_file(&p)
                    .map_err(|e| ReportError::Io(format!("{}: {e}", p.display())))?;
            }
        }
    }
    let mut rows = Vec::new();
    for dir in dirs_with(run_dir, "scene.json")? {
        if !dir.join("steps.parquet").exists() {
            continue;
        }
        let job = read_job(&dir)?;
        let scene: SceneFile = read_json(&dir.join("scene.json"))?;
        let with: Vec<&str> = {
            let mut v: Vec<&str> = job
                .episodes
                .iter()
                .filter(|e| e.variant != "without_obstacle")
                .map(|e| e.controller.as_str())
                .collect();
            v.dedup();
            v
        };
        let Some(headline) = crate::results::record::choose_headline(
            &with,
            headlines.get(&job.scenario).map(String::as_str),
        ) else {
            continue;
        };
        // A job whose scene a replay refuses keeps its row, with the reason, and the report
        // goes on: the tables matter more than one job's pictures.
        let worst = worst_of(&job, &scene, headline, out_dir, base).map_err(|e| e.to_string());
        rows.push((
            job.scenario.clone(),
            job.cell.clone(),
            job.seed,
            headline.to_string(),
            worst,
        ));
    }
    Ok(worst_table(rows))
}

/// One row of the worst-episodes table: scenario, cell, seed, system and its picks (or why the
/// job has no replay).
type WorstRow = (String, String, u64, String, Result<Worst, String>);

/// The Markdown table of [`worst_episode_replays`]; empty without rows.
fn worst_table(rows: Vec<WorstRow>) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let link = |p: &Option<(usize, String)>| match p {
        Some((ep, href)) => format!("[episode {ep}]({href})"),
        None => "—".into(),
    };
    let mut md = String::from(
        "\n### Replays of the worst episodes\n\nThe headline system's worst episodes of each job, replayed in 3D with every controller of the job on the same episode (self-contained pages; `harness replay` writes any other).\n\n| scenario | cell | seed | system | contact | stuck (e > 50 mm) | largest e |\n|---|---|---|---|---|---|---|\n",
    );
    for (scenario, cell, seed, system, w) in rows {
        let w = match w {
            Ok(w) => w,
            Err(why) => {
                let why = why.replace('|', "/");
                md.push_str(&format!(
                    "| {scenario} | {cell} | {seed} | {system} | no replay: {why} | — | — |\n"
                ));
                continue;
            }
        };
        let largest = w.largest.as_ref().map_or("—".into(), |(ep, e, href)| {
            format!("[episode {ep}]({href}): {:.2} mm", e * 1e3)
        });
        md.push_str(&format!(
            "| {scenario} | {cell} | {seed} | {system} | {} ({} with contact) | {} ({} stuck) | {largest} |\n",
            link(&w.contact.0),
            w.contact.1,
            link(&w.stuck.0),
            w.stuck.1,
        ));
    }
    md
}

/// The worst episodes of `controller` in `job`, replayed into `out_dir` (links relative to
/// `base`).
fn worst_of(
    job: &JobData,
    scene: &SceneFile,
    controller: &str,
    out_dir: &Path,
    base: &Path,
) -> Result<Worst, ReportError> {
    let eps: Vec<_> = job
        .episodes
        .iter()
        .filter(|e| e.controller == controller && e.variant != "without_obstacle")
        .collect();
    let largest = eps
        .iter()
        .max_by(|a, b| a.e_m.total_cmp(&b.e_m))
        .map(|e| (e.episode, e.e_m));
    let contacts: Vec<usize> = eps
        .iter()
        .filter(|e| e.collision)
        .map(|e| e.episode)
        .collect();
    let stuck: Vec<usize> = eps
        .iter()
        .filter(|e| e.e_m > crate::results::STUCK_M)
        .map(|e| e.episode)
        .collect();
    let page = |episode: usize| -> Result<String, ReportError> {
        let args = ReplayArgs {
            episode,
            ..ReplayArgs::default()
        };
        let file = replay_job(job, scene, &args, out_dir)?.ok_or_else(|| {
            ReportError::bad(&job.dir, format!("episode {episode} has no recorded steps"))
        })?;
        Ok(file
            .strip_prefix(base)
            .unwrap_or(&file)
            .to_string_lossy()
            .replace('\\', "/"))
    };
    let largest = match largest {
        Some((ep, e)) => Some((ep, e, page(ep)?)),
        None => None,
    };
    let not_largest = |ep: &&usize| largest.as_ref().is_none_or(|l| l.0 != **ep);
    let contact = match contacts.first() {
        Some(&ep) => Some((ep, page(ep)?)),
        None => None,
    };
    let stuck_pick = match stuck.iter().find(not_largest) {
        Some(&ep) => Some((ep, page(ep)?)),
        None => None,
    };
    Ok(Worst {
        contact: (contact, contacts.len()),
        stuck: (stuck_pick, stuck.len()),
        largest,
    })
}

/// The file name of a replay page: `replay-<scenario>-<cell>-seed<k>-ep<n>.html`, named by the
/// figures' slug rule.
pub fn replay_file_name(scenario: &str, cell: &str, seed: u64, episode: usize) -> String {
    use super::figures::slug;
    format!(
        "replay-{}-{}-seed{seed}-ep{episode}.html",
        slug(scenario),
        slug(cell)
    )
}

fn html(title: &str, json: &str) -> String {
    // `</` inside a script element would end it.
    let json = json.replace("</", "<\\/");
    let title = super::html::escape(title);
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>{title}</title>\n\
<style>{CSS}</style></head>\n<body data-status=\"loading\">\n<header><h1>{title}</h1>\n\
<div id=\"controls\"><button id=\"play\" type=\"button\">play</button>\n\
<input id=\"step\" type=\"range\" min=\"0\" max=\"0\" value=\"0\" aria-label=\"step\">\n\
<span id=\"stepno\"></span> <button id=\"nearest\" type=\"button\">nearest approach</button>\n\
<span id=\"toggles\"></span></div>\n\
<p class=\"help\">drag: orbit · shift-drag or right-drag: pan · wheel: zoom · \
arrow keys: step · space: play<br>arm blue-grey, red where it touches · obstacles brown, faint \
before they appear · TCP path purple (Agent#1), cyan (Agent#2), black (one controller), grey \
ahead · start green, goal gold · sensor rays green to the point they hit, grey without a \
target (drawn 0.3 m) · orange: the nearest approach</p></header>\n<main id=\"views\"></main>\n\
<output id=\"status\"></output>\n\
<script id=\"replay-data\" type=\"application/json\">{json}</script>\n\
<script>{SCRIPT}</script>\n</body></html>\n"
    )
}

const CSS: &str = "body{font:14px system-ui,sans-serif;margin:0;background:#f4f4f2;color:#222}\
header{padding:8px 12px;background:#fff;border-bottom:1px solid #ccc}h1{font-size:16px;margin:0 0 6px}\
#controls{display:flex;gap:10px;align-items:center;flex-wrap:wrap}#step{width:320px}\
.help{color:#666;margin:4px 0 0;font-size:12px}#views{display:flex;flex-wrap:wrap;gap:8px;padding:8px}\
.view{background:#fff;border:1px solid #ccc;padding:4px}.view h2{font-size:14px;margin:2px 4px}\
.view canvas{display:block;cursor:grab}.info{font:12px ui-monospace,monospace;margin:2px 4px;white-space:pre}\
.contact{color:#c00;font-weight:bold}#status{display:none}";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replay_file_name_keeps_only_safe_characters() {
        assert_eq!(
            replay_file_name("zoo/human", "Cell 3", 2, 17),
            "replay-zoo-human-cell-3-seed2-ep17.html"
        );
    }

    #[test]
    fn data_that_holds_a_closing_tag_cannot_end_the_script_element() {
        let page = html("t", r#"{"title":"</script><b>"}"#);
        let data = page.split("application/json\">").nth(1).unwrap();
        let end = data.find("</script>").unwrap();
        assert!(data[..end].contains("<\\/script>"));
    }
}
