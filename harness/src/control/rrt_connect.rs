//! `rrt_connect`: a sampling-based planner (Kuffner & LaValle's RRT-Connect, 2000) with an
//! oracle's knowledge of the obstacles (their shapes, positions, motion and appearance steps,
//! which the learned agents do not have), for the benchmark's upper reference.
//!
//! It plans in the TCP's Cartesian space inside `env.episode.workspace`, the space the
//! environment executes in (the tool orientation is fixed); a point is free when the arm posed
//! there by IK (seeded from the neighbouring point, so poses along an edge stay continuous)
//! keeps `margin_m` from every present obstacle, and an edge is free when every point at
//! `resolution_m` along it is. The path is shortcut, then followed at most
//! `env.control.max_step_m` per step, like the agents' actions. A moving obstacle counts at
//! every place it will stand within `lookahead_steps` (its known motion). It replans when an
//! obstacle appears, every `replan_every` steps while one moves and, after a failed plan, every
//! `replan_every` steps (holding still meanwhile). Seeded: the same episode gives the same path.
//!
//! `collision` picks how it checks. `exact` poses the arm at every `resolution_m` along an edge
//! and measures its exact colliders there (the planner before issue 47). `spheres` (the
//! default) decides each pose with [`SphereModel`] (sphere bounds, exact shapes only for the
//! pairs they cannot clear: the same decision), steps along an edge as far as the clearance
//! allows (conservative advancement, below), shortcuts from the poses it found, and keeps its
//! path when a replan finds it still free (repair before replanning).

use nalgebra::{Isometry3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::ops::Range;
use std::rc::Rc;
use std::sync::Arc;

use super::Policy;
use crate::config::{Aabb, ObservationLayout};
use crate::env::EpisodeSpec;
use crate::sim::obstacle::Scene;
use crate::sim::robot::{IkOptions, RobotModel};
use crate::sim::spheres::{Part, SphereModel};

/// How far (m) the planner's covering spheres stick out of the arm's colliders at most.
const SPHERE_OVERSHOOT_M: f64 = 0.01;

/// The spacing of [`RrtConnect::probe_blocked`]'s look along a long edge, in `resolution_m`.
const PROBE_STEPS: f64 = 4.0;

/// The `spheres` planner's IK tolerances: 0.1 mm, and 1 mrad (0.1 mm at a 0.1 m lever).
const PLAN_IK_TOL_M: f64 = 1e-4;
const PLAN_IK_TOL_RAD: f64 = 1e-3;

/// How the planner checks poses and edges (`rrt_connect.collision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Collision {
    /// Sphere bounds, exact shapes only where they cannot clear a pair (the exact decision);
    /// conservative advancement along edges; repair before replanning.
    #[default]
    Spheres,
    /// The exact colliders at every `resolution_m` along every edge.
    Exact,
}

/// The episode a planner is about to run, set by the evaluation loop before each episode.
pub type EpisodeFeed = Rc<RefCell<Option<EpisodeSpec>>>;

/// Settings of the planner (the `[rrt_connect]` table of a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RrtConfig {
    /// Tree extension step (m).
    pub step_m: f64,
    /// Clearance the arm keeps from obstacles along the plan (m).
    pub margin_m: f64,
    /// Spacing of the collision checks along an edge (m).
    pub resolution_m: f64,
    /// Samples per plan before it gives up.
    pub max_samples: usize,
    /// Shortcut attempts on a found path.
    pub shortcut_tries: usize,
    /// Replan every this many steps while an obstacle moves (0: only on appearance or a
    /// blocked path).
    pub replan_every: u32,
    /// How far ahead (steps) a plan takes a moving obstacle's known motion: the plan keeps
    /// clear of every place it will stand within this many steps (its swept volume), so a
    /// path stays free while the obstacle walks on. Where no such path exists (it will pass
    /// through where the arm stands), the horizon is halved until one does; 0 plans against
    /// where the obstacles stand now only.
    pub lookahead_steps: u32,
    /// How poses and edges are checked (`spheres` or `exact`).
    pub collision: Collision,
    /// With `spheres`: the longest step (m) along an edge between two checked poses, however
    /// clear the arm is (the IK's reach between them).
    pub advance_max_m: f64,
}

impl Default for RrtConfig {
    fn default() -> Self {
        Self {
            step_m: 0.04,
            margin_m: 0.02,
            resolution_m: 0.01,
            max_samples: 3000,
            shortcut_tries: 60,
            replan_every: 3,
            lookahead_steps: 15,
            collision: Collision::Spheres,
            advance_max_m: 0.1,
        }
    }
}

impl RrtConfig {
    /// Whether these are the defaults (then not written into frozen configurations).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the settings; the error names the field.
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        let bad = |f: &str, e: &str, v: String| Err((format!("rrt_connect.{f}"), e.into(), v));
        for (f, v) in [
            ("step_m", self.step_m),
            ("resolution_m", self.resolution_m),
            ("advance_max_m", self.advance_max_m),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(f, "a positive distance (m)", v.to_string());
            }
        }
        if !(self.margin_m >= 0.0 && self.margin_m.is_finite()) {
            return bad(
                "margin_m",
                "a non-negative distance (m)",
                self.margin_m.to_string(),
            );
        }
        if self.max_samples == 0 {
            return bad("max_samples", "at least 1", "0".into());
        }
        Ok(())
    }
}

/// What the planner did, over all episodes since it was built.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RrtStats {
    /// Episodes started.
    pub episodes: usize,
    /// Plans made (first plans and replans).
    pub plans: usize,
    /// Plans that found no path.
    pub failures: usize,
    /// Episodes whose first plan found no path.
    pub first_plan_failures: usize,
    /// Replans that kept the current path because it was still free (`spheres` only).
    pub repairs: usize,
    /// Poses checked (IK and collision), all plans together.
    pub poses_checked: usize,
    /// Wall time of every plan (s), repairs included.
    pub plan_times_s: Vec<f64>,
}

/// Everything the planner needs of the robot and the environment.
pub struct RrtSetting {
    /// The robot.
    pub model: Arc<RobotModel>,
    /// The fixed tool orientation.
    pub tool: UnitQuaternion<f64>,
    /// Home joint angles (rad), the IK restart point.
    pub home: Vec<f64>,
    /// IK settings.
    pub ik: IkOptions,
    /// Where the TCP may go (m).
    pub workspace: Aabb,
    /// Control period (s).
    pub control_dt_s: f64,
    /// Largest TCP displacement per step (m).
    pub max_step_m: f64,
    /// `env.absent_distance_m`.
    pub absent_distance_m: f64,
}

impl RrtSetting {
    /// The setting of `env`: its robot (loaded here), home pose, tool orientation, IK,
    /// workspace, control period and step limit.
    pub fn from_env(env: &crate::config::EnvConfig) -> Result<Self, crate::config::BuildError> {
        let model = Arc::new(crate::config::load_robot(&env.robot)?);
        let (home, tool) = crate::config::home_and_tool(env, &model)?;
        Ok(Self {
            model,
            tool,
            home,
            ik: env.robot.ik,
            workspace: env.episode.workspace,
            control_dt_s: env.control.control_dt_s,
            max_step_m: env.control.max_step_m,
            absent_distance_m: env.absent_distance_m,
        })
    }
}

#[derive(Debug, Clone)]
struct Node {
    p: [f64; 3],
    q: Vec<f64>,
    /// A lower bound of the arm's clearance there (m; `spheres` only).
    c: f64,
    parent: usize,
}

/// A path's corner: where, the joint angles found there and a lower bound of the clearance.
type Waypoint = ([f64; 3], Vec<f64>, f64);

/// The obstacles a plan keeps clear of, as each collision check reads them.
struct Obstacles {
    scene: Scene,
    parts: Vec<Part>,
}

/// The planner as a controller.
pub struct RrtConnect {
    cfg: RrtConfig,
    setting: RrtSetting,
    tcp: Range<usize>,
    goal: Range<usize>,
    feed: EpisodeFeed,
    seed: u64,
    episode: Option<EpisodeSpec>,
    index: u64,
    t: u32,
    path: Vec<[f64; 3]>,
    next: usize,
    present: Vec<bool>,
    /// The step of the last plan that found no path, while no later one did.
    failed_at: Option<u32>,
    /// The last step whose obstacle poses the current plan keeps clear of (its look-ahead).
    planned_through: u32,
    /// The start and goal of the current plan that are within the margin.
    tight: Vec<[f64; 3]>,
    rng: ChaCha8Rng,
    stats: Rc<RefCell<RrtStats>>,
    spheres: SphereModel,
    /// Poses checked since the last plan's statistics.
    checked: std::cell::Cell<usize>,
    /// `spheres`: whether pairs the spheres cannot clear go to the exact shapes (a plan's
    /// second try) or count as blocked.
    exact_pairs: std::cell::Cell<bool>,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn lerp(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * s)
}

impl RrtConnect {
    /// A planner for observations of `layout`; `feed` delivers each episode, `seed` the
    /// planner's random draws (each episode draws from its own stream). `stats` is shared so
    /// that a caller can read it after the controller was boxed.
    pub fn new(
        cfg: RrtConfig,
        setting: RrtSetting,
        layout: &ObservationLayout,
        feed: EpisodeFeed,
        seed: u64,
        stats: Rc<RefCell<RrtStats>>,
    ) -> Self {
        let spheres = SphereModel::new(&setting.model, SPHERE_OVERSHOOT_M);
        Self {
            cfg,
            setting,
            tcp: layout.tcp.clone(),
            goal: layout.goal.clone(),
            feed,
            seed,
            episode: None,
            index: 0,
            t: 0,
            path: Vec::new(),
            next: 0,
            present: Vec::new(),
            failed_at: None,
            planned_through: 0,
            tight: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            stats,
            spheres,
            checked: std::cell::Cell::new(0),
            exact_pairs: std::cell::Cell::new(false),
        }
    }

    /// The obstacles present at step `t` of the current episode at every place they stand
    /// in steps `t..=t + ahead` (one standing copy per step of a moving obstacle's motion).
    fn scene_ahead(&self, t: u32, ahead: u32) -> Obstacles {
        let dt = self.setting.control_dt_s;
        let mut copies = Vec::new();
        for o in self
            .episode
            .iter()
            .flat_map(|e| e.obstacles.iter())
            .filter(|o| o.appear_step <= t)
        {
            let moves = o.velocity_mps.iter().any(|v| *v != 0.0);
            let last = match o.move_steps {
                _ if !moves => t,
                Some(m) => (t + ahead).min(m.max(t)),
                None => t + ahead,
            };
            for step in t..=last {
                let moved = f64::from(o.move_steps.map_or(step, |m| step.min(m))) * dt;
                copies.push(crate::sim::obstacle::ObstacleSpec {
                    position_m: [0, 1, 2].map(|i| o.position_m[i] + o.velocity_mps[i] * moved),
                    velocity_mps: [0.0; 3],
                    move_steps: None,
                    ..o.clone()
                });
            }
        }
        let scene = Scene::all_present(&copies, 0, dt);
        let parts = match self.cfg.collision {
            Collision::Spheres => scene
                .present_parts()
                .map(|(pose, shape)| Part::new(*pose, shape.clone()))
                .collect(),
            Collision::Exact => Vec::new(),
        };
        Obstacles { scene, parts }
    }

    /// Joint angles that put the TCP at `p` clear of `obs` by the margin, from `seed_q`, and a
    /// lower bound of the clearance there (m).
    fn free(&self, obs: &Obstacles, p: [f64; 3], seed_q: &[f64]) -> Option<(Vec<f64>, f64)> {
        self.free_by(obs, p, seed_q, self.cfg.margin_m)
    }

    /// [`Self::free`] with another margin (0: only no contact).
    fn free_by(
        &self,
        obs: &Obstacles,
        p: [f64; 3],
        seed_q: &[f64],
        margin: f64,
    ) -> Option<(Vec<f64>, f64)> {
        let q = self.pose_at(p, seed_q)?;
        let c = self.clear_at(obs, &q, margin, &mut Vec::new())?;
        Some((q, c))
    }

    /// A lower bound of the clearance (m) of the arm at `q` when it keeps `margin` (and does
    /// not touch), by the configured check; `spheres` leaves the chain frames at `q` in
    /// `frames`.
    fn clear_at(
        &self,
        obs: &Obstacles,
        q: &[f64],
        margin: f64,
        frames: &mut Vec<Isometry3<f64>>,
    ) -> Option<f64> {
        self.checked.set(self.checked.get() + 1);
        match self.cfg.collision {
            Collision::Exact => {
                let m = crate::sim::measure_pose(
                    &self.setting.model,
                    &obs.scene,
                    q,
                    self.setting.absent_distance_m,
                );
                (!m.contact && m.clearance_m >= margin).then_some(m.clearance_m)
            }
            Collision::Spheres => {
                self.setting.model.frames(q, frames);
                self.spheres.clearance(
                    &self.setting.model,
                    frames,
                    &obs.parts,
                    margin,
                    self.exact_pairs.get(),
                )
            }
        }
    }

    /// Joint angles that put the TCP at `p` (inside the workspace) with the fixed tool
    /// orientation, solved from `seed_q`.
    fn pose_at(&self, p: [f64; 3], seed_q: &[f64]) -> Option<Vec<f64>> {
        if !self.setting.workspace.contains(p) {
            return None;
        }
        let s = &self.setting;
        let ik = match self.cfg.collision {
            Collision::Exact => s.ik,
            // A collision check needs the pose to a tenth of a millimetre, not a micrometre.
            Collision::Spheres => IkOptions {
                tol_pos_m: s.ik.tol_pos_m.max(PLAN_IK_TOL_M),
                tol_rot_rad: s.ik.tol_rot_rad.max(PLAN_IK_TOL_RAD),
                ..s.ik
            },
        };
        let sol = s.model.ik_at(p, &s.tool, seed_q, &s.home, &ik);
        sol.converged.then_some(sol.q)
    }

    /// The pose at `b` when the straight edge from `a` (posed at `qa`) to `b` is free. Edges
    /// at a start or a goal that is itself within the margin (an obstacle appeared close by, a
    /// goal beside an obstacle) need only be contact-free, so that the arm can get away and
    /// arrive.
    /// `ca` is a lower bound of the clearance at `a` (m; read by `spheres` only).
    fn edge(
        &self,
        obs: &Obstacles,
        a: [f64; 3],
        qa: &[f64],
        ca: f64,
        b: [f64; 3],
    ) -> Option<(Vec<f64>, f64)> {
        let tight = |p: [f64; 3]| self.tight.contains(&p);
        let margin = if tight(a) || tight(b) {
            0.0
        } else {
            self.cfg.margin_m
        };
        if self.cfg.collision == Collision::Spheres {
            return self.advance(obs, a, qa, ca, b, margin);
        }
        let n = (dist(a, b) / self.cfg.resolution_m).ceil().max(1.0) as usize;
        let mut q = (qa.to_vec(), ca);
        for k in 1..=n {
            q = self.free_by(obs, lerp(a, b, k as f64 / n as f64), &q.0, margin)?;
        }
        Some(q)
    }

    /// The `spheres` edge check by conservative advancement. From a checked pose with clearance
    /// at least c₀ the next pose is taken up to 2·(c₀ − margin) further on (at least
    /// `resolution_m`, at most `advance_max_m`); with clearance at least c₁ there and D the
    /// [`SphereModel::motion_bound`] between the two joint vectors, no point of the arm comes
    /// closer than (c₀ + c₁ − D)/2 to an obstacle on the joint-space line between them, so the
    /// step stands when that keeps the margin, and is halved otherwise. Steps of
    /// `resolution_m` need no bound (the `exact` check's spacing). Far from obstacles an edge
    /// costs a few poses instead of one per `resolution_m`.
    fn advance(
        &self,
        obs: &Obstacles,
        a: [f64; 3],
        qa: &[f64],
        ca: f64,
        b: [f64; 3],
        margin: f64,
    ) -> Option<(Vec<f64>, f64)> {
        let len = dist(a, b);
        let res = self.cfg.resolution_m;
        if len > PROBE_STEPS * res && self.probe_blocked(obs, a, qa, b, margin) {
            return None;
        }
        let (mut s, mut q, mut c) = (0.0, qa.to_vec(), ca);
        let (mut f, mut f1) = (Vec::new(), Vec::new());
        self.setting.model.frames(qa, &mut f);
        while len - s > 1e-9 {
            let mut h = (2.0 * (c - margin)).clamp(res, self.cfg.advance_max_m.max(res));
            loop {
                let last = s + h >= len - 1e-9;
                let p = if last { b } else { lerp(a, b, (s + h) / len) };
                // A pose the IK does not reach from a long step may be reached from a short one.
                let Some(q1) = self.pose_at(p, &q) else {
                    if h > res {
                        h = (h / 2.0).max(res);
                        continue;
                    }
                    return None;
                };
                let c1 = self.clear_at(obs, &q1, margin, &mut f1)?;
                let stands = h <= res + 1e-12
                    || (c + c1 - self.spheres.motion_bound(&f, &f1, &q, &q1)) / 2.0 >= margin;
                if stands {
                    s = if last { len } else { s + h };
                    (q, c) = (q1, c1);
                    std::mem::swap(&mut f, &mut f1);
                    break;
                }
                h = (h / 2.0).max(res);
            }
        }
        Some((q, c))
    }

    /// Whether a pose every `PROBE_STEPS · resolution_m` along the edge from `a` (posed at `qa`)
    /// to `b` is blocked: most long edges a shortcut tries are, and a coarse look finds where
    /// before the fine walk of [`Self::advance`] gets there. A pose the coarse steps do not
    /// reach by IK ends the look (the fine walk decides).
    fn probe_blocked(
        &self,
        obs: &Obstacles,
        a: [f64; 3],
        qa: &[f64],
        b: [f64; 3],
        margin: f64,
    ) -> bool {
        let len = dist(a, b);
        let n = (len / (PROBE_STEPS * self.cfg.resolution_m)).ceil() as usize;
        let mut q = qa.to_vec();
        for k in 1..n {
            let Some(qk) = self.pose_at(lerp(a, b, k as f64 / n as f64), &q) else {
                return false;
            };
            if self.clear_at(obs, &qk, margin, &mut Vec::new()).is_none() {
                return true;
            }
            q = qk;
        }
        false
    }

    /// Grows `tree` from its node nearest `to` by at most one step; the new node's index, and
    /// whether it reached `to`.
    fn extend(&self, obs: &Obstacles, tree: &mut Vec<Node>, to: [f64; 3]) -> Option<(usize, bool)> {
        let (near, d) = tree
            .iter()
            .enumerate()
            .map(|(i, n)| (i, dist(n.p, to)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let reached = d <= self.cfg.step_m;
        let p = if reached {
            to
        } else {
            lerp(tree[near].p, to, self.cfg.step_m / d)
        };
        let n = &tree[near];
        let (q, c) = self.edge(obs, n.p, &n.q, n.c, p)?;
        tree.push(Node {
            p,
            q,
            c,
            parent: near,
        });
        Some((tree.len() - 1, reached))
    }

    fn branch(tree: &[Node], mut i: usize) -> Vec<Waypoint> {
        let corner = |n: &Node| (n.p, n.q.clone(), n.c);
        let mut out = vec![corner(&tree[i])];
        while i != 0 {
            i = tree[i].parent;
            out.push(corner(&tree[i]));
        }
        out
    }

    /// A free path from `start` (posed at `q0`) to `goal`, shortcut; `None` when none was
    /// found within `max_samples`.
    fn plan(
        &mut self,
        obs: &Obstacles,
        start: [f64; 3],
        q0: &[f64],
        goal: [f64; 3],
    ) -> Option<Vec<[f64; 3]>> {
        let (q_goal, c_goal) = self.free_by(obs, goal, q0, 0.0)?;
        self.set_tight(obs, start, q0, goal);
        // The arm stands at the start: touching (an obstacle appeared on it) counts as 0.
        let c_start = match self.cfg.collision {
            Collision::Spheres => self.clear_at(obs, q0, 0.0, &mut Vec::new()).unwrap_or(0.0),
            Collision::Exact => 0.0,
        };
        if self.edge(obs, start, q0, c_start, goal).is_some() {
            return Some(vec![start, goal]);
        }
        let root = |p: [f64; 3], q: Vec<f64>, c: f64| vec![Node { p, q, c, parent: 0 }];
        let (mut a, mut b) = (
            root(start, q0.to_vec(), c_start),
            root(goal, q_goal, c_goal),
        );
        let mut a_is_start = true;
        let ws = self.setting.workspace;
        for _ in 0..self.cfg.max_samples {
            let r = [0, 1, 2].map(|i| self.rng.random_range(ws.min_m[i]..=ws.max_m[i]));
            if let Some((new, _)) = self.extend(obs, &mut a, r) {
                let target = a[new].p;
                // Connect: grow the other tree towards the new node until it gets there or
                // is blocked.
                loop {
                    match self.extend(obs, &mut b, target) {
                        Some((bn, true)) => {
                            let (mut from_a, from_b) =
                                (Self::branch(&a, new), Self::branch(&b, bn));
                            from_a.reverse();
                            from_a.extend(from_b.into_iter().skip(1));
                            if !a_is_start {
                                from_a.reverse();
                            }
                            return Some(self.shortcut(obs, from_a, q0));
                        }
                        Some((_, false)) => continue,
                        None => break,
                    }
                }
            }
            std::mem::swap(&mut a, &mut b);
            a_is_start = !a_is_start;
        }
        None
    }

    /// The start and goal that are themselves within the margin (their edges need only be
    /// contact-free).
    fn set_tight(&mut self, obs: &Obstacles, start: [f64; 3], q0: &[f64], goal: [f64; 3]) {
        self.tight = [start, goal]
            .into_iter()
            .filter(|&p| self.free(obs, p, q0).is_none())
            .collect();
    }

    /// Removes detours: a random pair of waypoints joined directly where that edge is free.
    /// `exact` poses the arm at a corner afresh from `q0`; `spheres` starts from the pose the
    /// tree found there.
    fn shortcut(&mut self, obs: &Obstacles, mut path: Vec<Waypoint>, q0: &[f64]) -> Vec<[f64; 3]> {
        // `spheres` remembers the pairs found blocked: the same check gives the same answer.
        let mut blocked: Vec<([f64; 3], [f64; 3])> = Vec::new();
        for _ in 0..self.cfg.shortcut_tries {
            if path.len() < 3 {
                break;
            }
            let i = self.rng.random_range(0..path.len() - 2);
            let j = self.rng.random_range(i + 2..path.len());
            let (qi, ci) = match self.cfg.collision {
                Collision::Exact => match self.free(obs, path[i].0, q0) {
                    Some(found) => found,
                    None => continue,
                },
                Collision::Spheres => {
                    if blocked.contains(&(path[i].0, path[j].0)) {
                        continue;
                    }
                    (path[i].1.clone(), path[i].2)
                }
            };
            if self.edge(obs, path[i].0, &qi, ci, path[j].0).is_some() {
                path.drain(i + 1..j);
            } else {
                blocked.push((path[i].0, path[j].0));
            }
        }
        path.into_iter().map(|w| w.0).collect()
    }

    /// Whether the rest of the current path, from `p` (posed at `q0`), is free of `obs`.
    fn still_free(&mut self, obs: &Obstacles, p: [f64; 3], q0: &[f64], goal: [f64; 3]) -> bool {
        if self.path.len() < 2 || self.failed_at.is_some() || self.path.last() != Some(&goal) {
            return false;
        }
        self.set_tight(obs, p, q0, goal);
        let Some(c0) = self.clear_at(obs, q0, 0.0, &mut Vec::new()) else {
            return false;
        };
        let mut from = (p, q0.to_vec(), c0);
        for k in self.next..self.path.len() {
            let to = self.path[k];
            match self.edge(obs, from.0, &from.1, from.2, to) {
                Some((q, c)) => from = (to, q, c),
                None => return false,
            }
        }
        true
    }

    fn replan(&mut self, p: [f64; 3], goal: [f64; 3], moving: bool) {
        let t0 = std::time::Instant::now();
        let q0 = self
            .pose_at(p, &self.setting.home)
            .unwrap_or_else(|| self.setting.home.clone());
        // The longest look-ahead that leaves a path: the whole known motion first, then
        // halved down to where the obstacles stand now.
        let mut ahead = if moving { self.cfg.lookahead_steps } else { 0 };
        if self.cfg.collision == Collision::Spheres {
            let obs = self.scene_ahead(self.t, ahead);
            if self.still_free(&obs, p, &q0, goal) {
                let mut st = self.stats.borrow_mut();
                st.plans += 1;
                st.repairs += 1;
                st.poses_checked += self.checked.replace(0);
                st.plan_times_s.push(t0.elapsed().as_secs_f64());
                self.planned_through = self.t.saturating_add(ahead);
                return;
            }
        }
        let path = loop {
            let obs = self.scene_ahead(self.t, ahead);
            match self.plan(&obs, p, &q0, goal) {
                Some(path) => break Some(path),
                // The spheres overstate the arm by up to their overshoot: where they leave no
                // path, plan again with the exact shapes for the pairs they cannot clear, before
                // the look-ahead is cut.
                None if self.cfg.collision == Collision::Spheres && !self.exact_pairs.get() => {
                    self.exact_pairs.set(true);
                }
                None if ahead == 0 => break None,
                None => ahead /= 2,
            }
        };
        self.exact_pairs.set(false);
        let mut st = self.stats.borrow_mut();
        st.plans += 1;
        st.poses_checked += self.checked.replace(0);
        st.plan_times_s.push(t0.elapsed().as_secs_f64());
        match path {
            Some(path) => {
                self.path = path;
                self.next = 1;
                self.failed_at = None;
                self.planned_through = self.t.saturating_add(ahead);
            }
            None => {
                self.failed_at = Some(self.t);
                st.failures += 1;
                if self.t == 0 {
                    st.first_plan_failures += 1;
                }
                // No path: hold still and try again `replan_every` steps later.
                self.path = vec![p];
                self.next = 1;
            }
        }
    }
}

impl RrtConnect {
    /// The current plan's corners (m, base frame), from where it was made to the goal.
    pub fn path(&self) -> &[[f64; 3]] {
        &self.path
    }
}

impl Policy for RrtConnect {
    fn reset(&mut self) {
        self.episode = self.feed.borrow().clone();
        self.rng = ChaCha8Rng::seed_from_u64(agents::seed::derive_seed(&[
            "rrt_connect",
            &self.seed.to_string(),
            &self.index.to_string(),
        ]));
        self.index += 1;
        self.t = 0;
        self.path.clear();
        self.next = 0;
        self.present.clear();
        self.failed_at = None;
        self.planned_through = 0;
        self.stats.borrow_mut().episodes += 1;
    }

    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        let p = ObservationLayout::xyz(obs, &self.tcp).map(f64::from);
        let goal = ObservationLayout::xyz(obs, &self.goal).map(f64::from);
        let present: Vec<bool> = self
            .episode
            .iter()
            .flat_map(|e| e.obstacles.iter())
            .map(|o| o.appear_step <= self.t)
            .collect();
        // The last step of the present obstacles' motion (None: none moves any more).
        let motion_end = self
            .episode
            .iter()
            .flat_map(|e| e.obstacles.iter())
            .filter(|o| {
                o.velocity_mps.iter().any(|v| *v != 0.0)
                    && o.appear_step <= self.t
                    && o.move_steps.is_none_or(|m| self.t <= o.appear_step.max(m))
            })
            .map(|o| o.move_steps.unwrap_or(u32::MAX))
            .max();
        let moving = motion_end.is_some();
        // A plan that kept clear of the rest of the motion stays free: no periodic replan.
        let outrun = motion_end.is_some_and(|end| self.planned_through < end);
        let every = self.cfg.replan_every.max(1);
        let due = (outrun && self.cfg.replan_every > 0 && self.t % every == 0)
            || self.failed_at.is_some_and(|f| self.t >= f + every);
        if self.path.is_empty() || present != self.present || due {
            self.present = present;
            self.replan(p, goal, moving);
        }
        // Walk max_step_m along the polyline from the current position.
        let mut budget = self.setting.max_step_m;
        let mut target = p;
        while self.next < self.path.len() {
            let w = self.path[self.next];
            let d = dist(target, w);
            if d > budget {
                target = lerp(target, w, budget / d);
                break;
            }
            budget -= d;
            target = w;
            if self.next + 1 == self.path.len() {
                break; // the goal: stay on it
            }
            self.next += 1;
        }
        for i in 0..3 {
            out[i] = ((target[i] - p[i]) / self.setting.max_step_m).clamp(-1.0, 1.0) as f32;
        }
        self.t += 1;
    }
}
