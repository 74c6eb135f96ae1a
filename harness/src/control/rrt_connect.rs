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

use nalgebra::UnitQuaternion;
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
        for (f, v) in [("step_m", self.step_m), ("resolution_m", self.resolution_m)] {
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
    /// Wall time of every plan (s).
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
    parent: usize,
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
        }
    }

    /// The obstacles present at step `t` of the current episode at every place they stand
    /// in steps `t..=t + ahead` (one standing copy per step of a moving obstacle's motion).
    fn scene_ahead(&self, t: u32, ahead: u32) -> Scene {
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
        Scene::all_present(&copies, 0, dt)
    }

    /// Joint angles that put the TCP at `p` clear of `scene` by the margin, from `seed_q`.
    fn free(&self, scene: &Scene, p: [f64; 3], seed_q: &[f64]) -> Option<Vec<f64>> {
        self.free_by(scene, p, seed_q, self.cfg.margin_m)
    }

    /// [`Self::free`] with another margin (0: only no contact).
    fn free_by(&self, scene: &Scene, p: [f64; 3], seed_q: &[f64], margin: f64) -> Option<Vec<f64>> {
        let q = self.pose_at(p, seed_q)?;
        let m = crate::sim::measure_pose(
            &self.setting.model,
            scene,
            &q,
            self.setting.absent_distance_m,
        );
        (!m.contact && m.clearance_m >= margin).then_some(q)
    }

    /// Joint angles that put the TCP at `p` (inside the workspace) with the fixed tool
    /// orientation, solved from `seed_q`.
    fn pose_at(&self, p: [f64; 3], seed_q: &[f64]) -> Option<Vec<f64>> {
        if !self.setting.workspace.contains(p) {
            return None;
        }
        let s = &self.setting;
        let sol = s.model.ik_at(p, &s.tool, seed_q, &s.home, &s.ik);
        sol.converged.then_some(sol.q)
    }

    /// The pose at `b` when the straight edge from `a` (posed at `qa`) to `b` is free. Edges
    /// at a start or a goal that is itself within the margin (an obstacle appeared close by, a
    /// goal beside an obstacle) need only be contact-free, so that the arm can get away and
    /// arrive.
    fn edge(&self, scene: &Scene, a: [f64; 3], qa: &[f64], b: [f64; 3]) -> Option<Vec<f64>> {
        let tight = |p: [f64; 3]| self.tight.contains(&p);
        let margin = if tight(a) || tight(b) {
            0.0
        } else {
            self.cfg.margin_m
        };
        let n = (dist(a, b) / self.cfg.resolution_m).ceil().max(1.0) as usize;
        let mut q = qa.to_vec();
        for k in 1..=n {
            q = self.free_by(scene, lerp(a, b, k as f64 / n as f64), &q, margin)?;
        }
        Some(q)
    }

    /// Grows `tree` from its node nearest `to` by at most one step; the new node's index, and
    /// whether it reached `to`.
    fn extend(&self, scene: &Scene, tree: &mut Vec<Node>, to: [f64; 3]) -> Option<(usize, bool)> {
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
        let q = self.edge(scene, tree[near].p, &tree[near].q, p)?;
        tree.push(Node { p, q, parent: near });
        Some((tree.len() - 1, reached))
    }

    fn branch(tree: &[Node], mut i: usize) -> Vec<[f64; 3]> {
        let mut out = vec![tree[i].p];
        while i != 0 {
            i = tree[i].parent;
            out.push(tree[i].p);
        }
        out
    }

    /// A free path from `start` (posed at `q0`) to `goal`, shortcut; `None` when none was
    /// found within `max_samples`.
    fn plan(
        &mut self,
        scene: &Scene,
        start: [f64; 3],
        q0: &[f64],
        goal: [f64; 3],
    ) -> Option<Vec<[f64; 3]>> {
        let q_goal = self.free_by(scene, goal, q0, 0.0)?;
        self.tight = [start, goal]
            .into_iter()
            .filter(|&p| self.free(scene, p, q0).is_none())
            .collect();
        if self.edge(scene, start, q0, goal).is_some() {
            return Some(vec![start, goal]);
        }
        let root = |p: [f64; 3], q: Vec<f64>| vec![Node { p, q, parent: 0 }];
        let (mut a, mut b) = (root(start, q0.to_vec()), root(goal, q_goal));
        let mut a_is_start = true;
        let ws = self.setting.workspace;
        for _ in 0..self.cfg.max_samples {
            let r = [0, 1, 2].map(|i| self.rng.random_range(ws.min_m[i]..=ws.max_m[i]));
            if let Some((new, _)) = self.extend(scene, &mut a, r) {
                let target = a[new].p;
                // Connect: grow the other tree towards the new node until it gets there or
                // is blocked.
                loop {
                    match self.extend(scene, &mut b, target) {
                        Some((bn, true)) => {
                            let (mut from_a, from_b) =
                                (Self::branch(&a, new), Self::branch(&b, bn));
                            from_a.reverse();
                            from_a.extend(from_b.into_iter().skip(1));
                            if !a_is_start {
                                from_a.reverse();
                            }
                            return Some(self.shortcut(scene, from_a, q0));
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

    /// Removes detours: a random pair of waypoints joined directly where that edge is free.
    fn shortcut(&mut self, scene: &Scene, mut path: Vec<[f64; 3]>, q0: &[f64]) -> Vec<[f64; 3]> {
        for _ in 0..self.cfg.shortcut_tries {
            if path.len() < 3 {
                break;
            }
            let i = self.rng.random_range(0..path.len() - 2);
            let j = self.rng.random_range(i + 2..path.len());
            let Some(qi) = self.free(scene, path[i], q0) else {
                continue;
            };
            if self.edge(scene, path[i], &qi, path[j]).is_some() {
                path.drain(i + 1..j);
            }
        }
        path
    }

    fn replan(&mut self, p: [f64; 3], goal: [f64; 3], moving: bool) {
        let t0 = std::time::Instant::now();
        let q0 = self
            .pose_at(p, &self.setting.home)
            .unwrap_or_else(|| self.setting.home.clone());
        // The longest look-ahead that leaves a path: the whole known motion first, then
        // halved down to where the obstacles stand now.
        let mut ahead = if moving { self.cfg.lookahead_steps } else { 0 };
        let path = loop {
            let scene = self.scene_ahead(self.t, ahead);
            match self.plan(&scene, p, &q0, goal) {
                Some(path) => break Some(path),
                None if ahead == 0 => break None,
                None => ahead /= 2,
            }
        };
        let mut st = self.stats.borrow_mut();
        st.plans += 1;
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
