//! The paper's reach-avoid environment (§2.3): Cartesian TCP control of the simulated arm,
//! Algorithm 1 episode generation, the 11-value observation and the rewards of §2.3.4.
//!
//! Observation (f32, in order): TCP x, y, z (m); TCP linear velocity vx, vy, vz (m/s, mean over
//! the last control period); goal x, y, z (m); `d_obs` (m); `c` (0/1). Achieved goal = TCP
//! position.

pub mod episode;
pub mod reward;

use agents::{EnvError, EnvSpec, GoalEnv, GoalObs, StepResult};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

use crate::backend::sim::SimBackend;
use crate::backend::{Backend, BackendError, BackendState, EpisodeStart};
use crate::config::{home_and_tool, load_robot, BuildError};
use crate::config::{DObsSource, EnvConfig, HeadDistance, ObstacleDistance};
use crate::sim::obstacle::{Measurement, Scene};
use crate::sim::robot::RobotModel;
use crate::sim::tof::{Reading, SensorHead};
use crate::sim::{arm_pair_to_points, Arm};
pub use episode::EpisodeSpec;
use reward::{INFO_DIM, INFO_NAMES};

pub use crate::config::OBS_DIM;

/// Everything recorded about the latest step (or reset), for analysis and reports.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// Step index after the action (0 after reset).
    pub t: u32,
    /// TCP position (m).
    pub tcp_m: [f64; 3],
    /// TCP velocity (m/s).
    pub vel_mps: [f64; 3],
    /// Commanded TCP target after workspace clipping (m).
    pub target_m: [f64; 3],
    /// ∂d_obs/∂p (dimensionless) when `observation.clearance_gradient` is on, else zeros.
    pub clearance_grad: [f64; 3],
    /// The measurement the agent sees: `d_obs` and the obstacle vector from the configured
    /// source (`observation.d_obs_source`); contact and link clearance are always exact.
    pub meas: Measurement,
    /// Ground-truth `d_obs` (m) per `observation.obstacle_distance`, whatever the source.
    pub d_obs_truth_m: f64,
    /// The nearest obstacle point's approach speed towards the TCP (m/s, positive closing in)
    /// from the configured source (`observation.obstacle_approach`); 0 after reset.
    pub obstacle_approach_mps: f64,
    /// The sensor head's held readings (empty without a head).
    pub head: Vec<Reading>,
    /// Remaining IK position error of the commanded target (m).
    pub ik_err_m: f64,
    /// Whether the joint speed limits shortened this step.
    pub speed_limited: bool,
    /// Joint angles (rad).
    pub q: Vec<f64>,
    /// The first pair of the arm's colliders (indices into the model's `shapes`) that touch
    /// each other at `q`, among the pairs the model checks (`RobotModel::self_pairs`).
    pub self_contact: Option<[usize; 2]>,
}

struct Running {
    spec: EpisodeSpec,
    t: u32,
    start_f32: [f32; 3],
    goal_f32: [f32; 3],
    done: bool,
}

/// The reach-avoid environment, over a backend that moves the arm (the simulator unless
/// built with [`ReachAvoidEnv::with_backend`]).
pub struct ReachAvoidEnv<B: Backend = SimBackend> {
    cfg: EnvConfig,
    model: Arc<RobotModel>,
    home: Vec<f64>,
    tool_rot: UnitQuaternion<f64>,
    rng: ChaCha8Rng,
    ep: Option<Running>,
    record: StepRecord,
    /// Points the head's readings implied this episode (time seen in s, point in m, base
    /// frame), for `observation.head_memory_s`.
    head_points: Vec<(f64, [f64; 3])>,
    /// Scratch chain frames and collider poses of the self-collision check, kept between
    /// steps so that the check allocates nothing.
    self_scratch: (Vec<Isometry3<f64>>, Vec<parry3d::math::Pose>),
    backend: B,
}

fn backend_error(e: BackendError) -> EnvError {
    match e {
        BackendError::Fault { .. } => EnvError::Fault(e.to_string()),
        BackendError::Episode(m) => EnvError::Failed(m),
    }
}

impl ReachAvoidEnv<SimBackend> {
    /// Builds the simulated environment; `seed` seeds episode generation.
    pub fn new(cfg: EnvConfig, seed: u64) -> Result<Self, BuildError> {
        cfg.validate()?;
        let model = Arc::new(load_robot(&cfg.robot)?);
        Self::with_model(cfg, model, seed)
    }

    /// Builds the simulated environment around an already loaded robot (shared between
    /// environments).
    pub fn with_model(
        cfg: EnvConfig,
        model: Arc<RobotModel>,
        seed: u64,
    ) -> Result<Self, BuildError> {
        cfg.validate()?;
        let (home, _) = home_and_tool(&cfg, &model)?;
        let backend = SimBackend::new(&cfg, Arc::clone(&model), &home, seed)?;
        ReachAvoidEnv::with_backend(cfg, model, backend, seed)
    }

    /// The simulated arm.
    pub fn arm(&self) -> &Arm {
        self.backend.arm()
    }

    /// The running episode's obstacles.
    pub fn scene(&self) -> Option<&Scene> {
        self.ep.as_ref().map(|_| self.backend.world().scene())
    }

    /// The simulated sensor head, when `d_obs` comes from it.
    pub fn sensor_head(&self) -> Option<&SensorHead> {
        self.backend.world().head()
    }
}

impl<B: Backend> ReachAvoidEnv<B> {
    /// Builds the environment over `backend` (whose arm is `model`); `seed` seeds episode
    /// generation.
    pub fn with_backend(
        cfg: EnvConfig,
        model: Arc<RobotModel>,
        backend: B,
        seed: u64,
    ) -> Result<Self, BuildError> {
        cfg.validate()?;
        let (home, tool_rot) = home_and_tool(&cfg, &model)?;
        let tcp0 = model.fk(&home);
        let record = StepRecord {
            t: 0,
            tcp_m: tcp0.translation.vector.into(),
            vel_mps: [0.0; 3],
            target_m: tcp0.translation.vector.into(),
            clearance_grad: [0.0; 3],
            meas: Measurement {
                d_obs_m: cfg.absent_distance_m,
                contact: false,
                clearance_m: cfg.absent_distance_m,
                present: 0,
                obstacle_vec_m: [0.0; 3],
                nearest_pair: None,
                nearest_box_m: None,
            },
            ik_err_m: 0.0,
            speed_limited: false,
            self_contact: None,
            q: home.clone(),
            d_obs_truth_m: cfg.absent_distance_m,
            obstacle_approach_mps: 0.0,
            head: Vec::new(),
        };
        Ok(Self {
            cfg,
            model,
            home,
            tool_rot,
            rng: ChaCha8Rng::seed_from_u64(seed),
            ep: None,
            record,
            head_points: Vec::new(),
            self_scratch: Default::default(),
            backend,
        })
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// Takes the backend out (to reuse one hardware session across environments).
    pub fn into_backend(self) -> B {
        self.backend
    }

    /// Ends the backend's session (the MELFA END packet, the driver's `stop`).
    pub fn stop(&mut self) -> Result<(), EnvError> {
        self.backend.stop().map_err(backend_error)
    }

    /// The robot model.
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }

    /// Length of the observation: the paper's 11 values plus the configured extras.
    pub fn obs_dim(&self) -> usize {
        self.cfg.observation.obs_dim()
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// Home joint angles (rad).
    pub fn home(&self) -> &[f64] {
        &self.home
    }

    /// The fixed tool orientation.
    pub fn tool_rotation(&self) -> UnitQuaternion<f64> {
        self.tool_rot
    }

    /// The record of the latest step or reset.
    pub fn record(&self) -> &StepRecord {
        &self.record
    }

    /// The running episode's specification.
    pub fn episode(&self) -> Option<&EpisodeSpec> {
        self.ep.as_ref().map(|e| &e.spec)
    }

    /// The TCP pose with the fixed tool orientation at `p` (m).
    pub fn tcp_pose_at(&self, p: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), self.tool_rot)
    }

    /// Reseeds the episode generator (and the backend's noise) as `reset(Some(seed))` does,
    /// without starting an episode.
    pub fn reseed(&mut self, seed: u64) -> Result<(), EnvError> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.backend.reseed(seed).map_err(backend_error)
    }

    /// Draws an episode with Algorithm 1 from the environment's generator.
    pub fn sample_episode(&mut self) -> Result<EpisodeSpec, EnvError> {
        episode::sample(
            &self.cfg,
            &self.model,
            &self.home,
            self.tool_rot,
            &mut self.rng,
        )
    }

    /// `spec` with its obstacles moved to new positions drawn by the sampling rules (start and
    /// goal kept); see [`episode::redraw_obstacles`].
    pub fn redraw_obstacles(&mut self, spec: &EpisodeSpec) -> Result<EpisodeSpec, EnvError> {
        episode::redraw_obstacles(
            &self.cfg,
            &self.model,
            &self.home,
            self.tool_rot,
            spec,
            &mut self.rng,
        )
    }

    /// Starts the given episode (e.g. one row of a fixed test set).
    pub fn reset_to(&mut self, spec: EpisodeSpec) -> Result<GoalObs, EnvError> {
        spec.validate()
            .map_err(|e| EnvError::Failed(e.to_string()))?;
        let start = EpisodeStart {
            start_m: spec.start_m,
            goal_m: spec.goal_m,
            obstacles: spec.obstacles.clone(),
        };
        let st = self
            .backend
            .reset(&start, &self.tool_rot)
            .map_err(backend_error)?;
        let start_f32 = f32x3(st.tcp.translation.vector.into());
        let goal_f32 = f32x3(spec.goal_m);
        self.ep = Some(Running {
            spec,
            t: 0,
            start_f32,
            goal_f32,
            done: false,
        });
        let tcp_m: [f64; 3] = st.tcp.translation.vector.into();
        self.head_points.clear();
        self.record = self.record_of(0, st, tcp_m)?;
        Ok(self.observe())
    }

    /// The step record of backend state `st`: `d_obs` and the obstacle vector from the
    /// configured source, ground truth kept beside it.
    fn record_of(
        &mut self,
        t: u32,
        st: BackendState,
        target_m: [f64; 3],
    ) -> Result<StepRecord, EnvError> {
        let absent = self.cfg.absent_distance_m;
        let mut m = st.truth.unwrap_or(Measurement {
            d_obs_m: absent,
            contact: false,
            clearance_m: f64::NAN,
            present: 0,
            obstacle_vec_m: [0.0; 3],
            nearest_pair: None,
            nearest_box_m: None,
        });
        if st.truth.is_some() && self.cfg.observation.obstacle_distance == ObstacleDistance::Arm {
            m.d_obs_m = m.clearance_m.clamp(0.0, absent);
        }
        let truth = if st.truth.is_some() {
            m.d_obs_m
        } else {
            f64::NAN
        };
        match self.cfg.observation.d_obs_source {
            DObsSource::SensorHead => self.head_measurement(t, &st, &mut m)?,
            DObsSource::GroundTruth if st.truth.is_none() => {
                return Err(EnvError::Fault(format!(
                    "env.observation.d_obs_source = \"ground_truth\" but the {} backend does \
                     not know the obstacles (backend.obstacles = \"real\"); use the sensor head",
                    self.backend.name()
                )));
            }
            DObsSource::GroundTruth => {}
        }
        let clearance_grad = self.clearance_gradient(&m, &st.q);
        Ok(StepRecord {
            t,
            tcp_m: st.tcp.translation.vector.into(),
            vel_mps: st.vel_mps,
            target_m,
            clearance_grad,
            meas: m,
            d_obs_truth_m: truth,
            obstacle_approach_mps: 0.0,
            head: st.head.unwrap_or_default(),
            ik_err_m: st.ik_err_m,
            speed_limited: st.speed_limited,
            self_contact: self.self_contact(&st.q),
            q: st.q,
        })
    }

    /// The first checked collider pair touching at `q` (rad); `None` for a model with none.
    fn self_contact(&mut self, q: &[f64]) -> Option<[usize; 2]> {
        if self.model.self_pairs.is_empty() {
            return None;
        }
        let (frames, poses) = &mut self.self_scratch;
        crate::sim::pose_links(&self.model, q, frames, poses);
        self.model.self_contact(poses)
    }

    /// `m` as the sensor head sees it at step `t`: d_obs and the obstacle vector from its
    /// readings (the nearest range, or the arm's distance to the points it saw within
    /// `head_memory_s`), its own points' box; `absent_distance_m` when it sees nothing.
    fn head_measurement(
        &mut self,
        t: u32,
        st: &BackendState,
        m: &mut Measurement,
    ) -> Result<(), EnvError> {
        let absent = self.cfg.absent_distance_m;
        if st.head.is_none() {
            return Err(EnvError::Fault(format!(
                "env.observation.d_obs_source = \"sensor_head\" but the {} backend \
                 reports no sensor head",
                self.backend.name()
            )));
        }
        // The head's own point pair and extent, never the scene's.
        m.nearest_pair = None;
        let max = self.cfg.sensor_head.max_range_m;
        m.nearest_box_m = self
            .cfg
            .observation
            .obstacle_extent
            .then(|| {
                points_box(
                    st.head
                        .iter()
                        .flatten()
                        .filter(|r| r.usable(max))
                        .map(|r| r.point_m()),
                )
            })
            .flatten();
        let nearest = match self.cfg.observation.head_distance {
            HeadDistance::Range => st.head_nearest,
            HeadDistance::Arm => {
                let now_s = f64::from(t) * self.cfg.control.control_dt_s;
                let memory_s = self.cfg.observation.head_memory_s;
                self.head_points
                    .retain(|(seen_s, _)| now_s - seen_s <= memory_s);
                self.head_points.extend(
                    st.head
                        .iter()
                        .flatten()
                        .filter(|r| r.usable(max))
                        .map(|r| (now_s, r.point_m())),
                );
                let points = self.head_points.iter().map(|(_, p)| *p);
                let tcp = st.tcp.translation.vector;
                let nearest = arm_pair_to_points(&self.model, &st.q, points);
                m.nearest_pair = nearest.filter(|n| n.0 > 0.0).map(|n| n.1);
                nearest.map(|(d, pair)| (d, [0, 1, 2].map(|i| pair.obstacle_m[i] - tcp[i])))
            }
        };
        (m.d_obs_m, m.obstacle_vec_m) = match nearest {
            Some((d, v)) if d <= absent => (d, v),
            _ => (absent, [0.0; 3]),
        };
        Ok(())
    }

    /// ∂d_obs/∂p of `observation.clearance_gradient` for the measurement `m` the agent sees,
    /// the arm at `q` (rad); zeros when it is off or nothing is in range.
    fn clearance_gradient(&self, m: &Measurement, q: &[f64]) -> [f64; 3] {
        let o = &self.cfg.observation;
        if !o.clearance_gradient || m.d_obs_m >= self.cfg.absent_distance_m {
            return [0.0; 3];
        }
        let arm_clearance = match o.d_obs_source {
            DObsSource::GroundTruth => o.obstacle_distance == ObstacleDistance::Arm,
            DObsSource::SensorHead => o.head_distance == HeadDistance::Arm,
        };
        if arm_clearance {
            return m.nearest_pair.map_or([0.0; 3], |p| {
                let damping = self.cfg.robot.ik.damping;
                self.model
                    .clearance_gradient(q, p.frame, p.arm_m, p.obstacle_m, damping)
            });
        }
        // d_obs is a distance from the TCP (or the head's aperture): it falls at the rate the
        // TCP moves towards the point.
        let v = m.obstacle_vec_m;
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n < 1e-12 {
            return [0.0; 3];
        }
        v.map(|x| -x / n)
    }

    fn info(&self) -> [f32; INFO_DIM] {
        let ep = self.ep.as_ref().expect("info needs an episode");
        let m = &self.record.meas;
        let d_obs = if self.cfg.reward.privileged_d_obs {
            self.record.d_obs_truth_m
        } else {
            m.d_obs_m
        };
        [
            d_obs as f32,
            if m.contact { 1.0 } else { 0.0 },
            ep.start_f32[0],
            ep.start_f32[1],
            ep.start_f32[2],
            self.record.obstacle_approach_mps as f32,
        ]
    }

    fn observe(&self) -> GoalObs {
        let ep = self.ep.as_ref().expect("observe needs an episode");
        let p = f32x3(self.record.tcp_m);
        let v = f32x3(self.record.vel_mps);
        let g = ep.goal_f32;
        let m = &self.record.meas;
        let mut observation = Vec::with_capacity(self.obs_dim());
        observation.extend_from_slice(&[
            p[0],
            p[1],
            p[2],
            v[0],
            v[1],
            v[2],
            g[0],
            g[1],
            g[2],
            m.d_obs_m as f32,
            if m.contact { 1.0 } else { 0.0 },
        ]);
        let o = &self.cfg.observation;
        if o.goal_delta {
            let s = self.cfg.control.max_step_m as f32;
            observation.extend((0..3).map(|i| (g[i] - p[i]) / s));
        }
        if o.obstacle_vector {
            observation.extend(m.obstacle_vec_m.map(|v| v as f32));
        }
        if o.obstacle_approach {
            observation.push(self.record.obstacle_approach_mps as f32);
        }
        if o.obstacle_extent {
            match m.nearest_box_m {
                Some(b) if m.d_obs_m < self.cfg.absent_distance_m => observation.extend(
                    b.iter()
                        .flat_map(|c| (0..3).map(|i| (c[i] - self.record.tcp_m[i]) as f32)),
                ),
                _ => observation.extend([0.0; 6]),
            }
        }
        if o.clearance_gradient {
            observation.extend(self.record.clearance_grad.map(|g| g as f32));
        }
        debug_assert_eq!(
            observation.len(),
            o.layout().len,
            "observation and layout disagree"
        );
        GoalObs {
            observation,
            achieved_goal: p.to_vec(),
            desired_goal: g.to_vec(),
        }
    }
}

/// The axis-aligned box (min, max corners, m) around `points`, `None` without points: the
/// extent a ring of range sensors sees of an obstacle in one step.
fn points_box(points: impl Iterator<Item = [f64; 3]>) -> Option<[[f64; 3]; 2]> {
    points.fold(None, |b, p| {
        let [lo, hi] = b.unwrap_or([p, p]);
        Some([
            [0, 1, 2].map(|i| lo[i].min(p[i])),
            [0, 1, 2].map(|i| hi[i].max(p[i])),
        ])
    })
}

/// Batch lengths for goal dimension 3 and [`INFO_DIM`] info columns (no allocation: this runs
/// at every step and every HER sample).
fn check_lengths(
    achieved: &[f32],
    desired: &[f32],
    info: &[f32],
    b: usize,
) -> Result<(), EnvError> {
    if achieved.len() != 3 * b || desired.len() != 3 * b || info.len() != INFO_DIM * b {
        return Err(EnvError::Shape(format!(
            "B = {b}: expected achieved {}, desired {}, info {} values; found {}, {}, {}",
            3 * b,
            3 * b,
            INFO_DIM * b,
            achieved.len(),
            desired.len(),
            info.len()
        )));
    }
    Ok(())
}

/// The speed at which the nearest obstacle point closes in on the TCP (m/s), from the obstacle
/// vector at the start (`prev`) and end (`now`) of a control period of `dt` s and the TCP
/// velocity `v` over it: with `d = ‖now‖`, `n = now / d`, `ḋ = n·(v_obstacle − v)`, so
/// `−n·v_obstacle = −(ḋ + n·v)`. 0 when either vector is absent (zeros).
fn approach_speed(prev: [f64; 3], now: [f64; 3], v: [f64; 3], dt: f64) -> f64 {
    let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let (d0, d1) = (norm(prev), norm(now));
    if d0 == 0.0 || d1 == 0.0 || dt <= 0.0 {
        return 0.0;
    }
    let n_dot_v = (now[0] * v[0] + now[1] * v[1] + now[2] * v[2]) / d1;
    -((d1 - d0) / dt + n_dot_v)
}

fn f32x3(v: [f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

impl<B: Backend> GoalEnv for ReachAvoidEnv<B> {
    fn spec(&self) -> EnvSpec {
        let layout = self.cfg.observation.layout();
        EnvSpec {
            obs_dim: layout.len,
            goal_dim: 3,
            action_dim: 3,
            info_names: INFO_NAMES.to_vec(),
            desired_goal_offset: Some(layout.goal.start),
            goal_delta: layout.goal_delta.map(|d| agents::GoalDelta {
                achieved_offset: layout.tcp.start,
                delta_offset: d.start,
                scale: 1.0 / self.cfg.control.max_step_m as f32,
            }),
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<GoalObs, EnvError> {
        if let Some(s) = seed {
            self.reseed(s)?;
        }
        let spec = self.sample_episode()?;
        self.reset_to(spec)
    }

    fn step(&mut self, action: &[f32]) -> Result<StepResult, EnvError> {
        if action.len() != 3 {
            return Err(EnvError::InvalidAction(format!(
                "expected 3 components, found {}",
                action.len()
            )));
        }
        if let Some(bad) = action.iter().find(|a| !a.is_finite()) {
            return Err(EnvError::InvalidAction(format!(
                "non-finite component {bad} in {action:?}; the simulation was not touched"
            )));
        }
        match &self.ep {
            None => return Err(EnvError::NotRunning("call reset first".into())),
            Some(ep) if ep.done => {
                return Err(EnvError::NotRunning(
                    "the episode has ended; call reset".into(),
                ))
            }
            _ => {}
        }
        let step = self.cfg.control.max_step_m;
        let p0 = self.record.tcp_m;
        let raw = [0, 1, 2].map(|i| p0[i] + f64::from(action[i].clamp(-1.0, 1.0)) * step);
        let target = self.cfg.episode.workspace.clip(raw);
        let st = match self.backend.step(&self.tcp_pose_at(target)) {
            Ok(st) => st,
            Err(e) => {
                self.ep.as_mut().expect("checked above").done = true;
                return Err(backend_error(e));
            }
        };
        let ep = self.ep.as_mut().expect("checked above");
        ep.t += 1;
        let t = ep.t;
        if st.tcp.translation.vector.iter().any(|v| !v.is_finite()) {
            ep.done = true;
            return Err(EnvError::Failed(
                "simulation diverged (non-finite TCP)".into(),
            ));
        }
        let prev_vec = self.record.meas.obstacle_vec_m;
        self.record = match self.record_of(t, st, target) {
            Ok(r) => r,
            Err(e) => {
                self.ep.as_mut().expect("running").done = true;
                return Err(e);
            }
        };
        self.record.obstacle_approach_mps = approach_speed(
            prev_vec,
            self.record.meas.obstacle_vec_m,
            self.record.vel_mps,
            self.cfg.control.control_dt_s,
        );
        let obs = self.observe();
        let info = self.info();
        let mut reward = [0.0f32];
        let mut terminated = [false];
        self.compute_reward(&obs.achieved_goal, &obs.desired_goal, &info, &mut reward)?;
        self.compute_terminated(
            &obs.achieved_goal,
            &obs.desired_goal,
            &info,
            &mut terminated,
        )?;
        let truncated = t >= self.cfg.episode.max_steps;
        let ep = self.ep.as_mut().expect("running");
        ep.done = terminated[0] || truncated;
        Ok(StepResult {
            obs,
            reward: reward[0],
            terminated: terminated[0],
            truncated,
            info: info.to_vec(),
        })
    }

    fn compute_reward(
        &self,
        achieved: &[f32],
        desired: &[f32],
        info: &[f32],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        check_lengths(achieved, desired, info, out.len())?;
        reward::compute_reward(&self.cfg.reward, achieved, desired, info, out);
        Ok(())
    }

    fn compute_terminated(
        &self,
        achieved: &[f32],
        desired: &[f32],
        info: &[f32],
        out: &mut [bool],
    ) -> Result<(), EnvError> {
        check_lengths(achieved, desired, info, out.len())?;
        reward::compute_terminated(&self.cfg.termination, achieved, desired, info, out);
        Ok(())
    }
}
