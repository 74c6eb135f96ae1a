//! The simulator as a backend: the arm (kinematic or physics mode), the episode's obstacles and
//! the simulated sensor head.

use nalgebra::{Isometry3, UnitQuaternion};
use std::sync::Arc;

use super::{Backend, BackendError, BackendState, EpisodeStart, Health};
use crate::config::{DObsSource, EnvConfig, FieldError};
use crate::sim::robot::RobotModel;
use crate::sim::tof::SensorHead;
use crate::sim::world::World;
use crate::sim::{plan_step, Arm};

/// The simulated head of `cfg` on `model` when `d_obs` comes from it (seeded from the
/// environment's seed).
pub fn simulated_head(
    cfg: &EnvConfig,
    env_seed: u64,
    model: &RobotModel,
) -> Result<Option<SensorHead>, FieldError> {
    if cfg.observation.d_obs_source != DObsSource::SensorHead {
        return Ok(None);
    }
    let seed = agents::seed::derive_seed(&[&env_seed.to_string(), "sensor_head"]);
    SensorHead::on_arm(cfg.sensor_head.clone(), seed, model).map(Some)
}

/// The simulator backend.
pub struct SimBackend {
    cfg: EnvConfig,
    arm: Arm,
    home: Vec<f64>,
    world: World,
}

impl SimBackend {
    /// Builds the simulated arm of `cfg` around `model`, at rest at `home` (rad).
    pub fn new(
        cfg: &EnvConfig,
        model: Arc<RobotModel>,
        home: &[f64],
        env_seed: u64,
    ) -> Result<Self, crate::config::BuildError> {
        let head = simulated_head(cfg, env_seed, &model)?;
        let mut arm = Arm::new(
            model,
            cfg.control.mode,
            &cfg.control.physics,
            cfg.control.control_dt_s,
        )?;
        arm.reset(home);
        let world = World::new(
            cfg.control.control_dt_s,
            cfg.episode.appear_clearance_m,
            head,
        );
        Ok(Self {
            cfg: cfg.clone(),
            arm,
            home: home.to_vec(),
            world,
        })
    }

    /// The simulated arm.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The obstacles and the simulated head.
    pub fn world(&self) -> &World {
        &self.world
    }

    fn state(&self, p0: Option<[f64; 3]>, ik_err_m: f64, speed_limited: bool) -> BackendState {
        let tcp = *self.arm.tcp();
        let p1: [f64; 3] = tcp.translation.vector.into();
        let dt = self.cfg.control.control_dt_s;
        let m = self.arm.model();
        BackendState {
            tcp,
            vel_mps: p0.map_or([0.0; 3], |p0| [0, 1, 2].map(|i| (p1[i] - p0[i]) / dt)),
            q: self.arm.q().to_vec(),
            truth: Some(self.world.measure(
                &tcp,
                &m.shapes,
                self.arm.link_poses(),
                self.cfg.absent_distance_m,
                self.cfg.observation.clearance_gradient,
            )),
            head: self.world.head().map(|h| h.readings().to_vec()),
            head_nearest: self.world.head().and_then(|h| h.nearest()),
            ik_err_m,
            speed_limited,
        }
    }
}

impl Backend for SimBackend {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn present_mask(&self) -> Option<u64> {
        let scene = self.world().scene();
        Some(
            (0..scene.specs().len().min(64))
                .filter(|&i| scene.has_appeared(i))
                .fold(0, |m, i| m | 1 << i),
        )
    }

    fn reseed(&mut self, seed: u64) -> Result<(), BackendError> {
        let head = simulated_head(&self.cfg, seed, self.arm.model())
            .map_err(|e| BackendError::Episode(e.to_string()))?;
        self.world.set_head(head);
        Ok(())
    }

    fn reset(
        &mut self,
        ep: &EpisodeStart,
        tool: &UnitQuaternion<f64>,
    ) -> Result<BackendState, BackendError> {
        let sol =
            super::start_configuration(self.arm.model(), ep, tool, &self.home, &self.cfg.robot.ik)?;
        self.arm.reset(&sol.q);
        self.world.reset(ep, self.arm.pose());
        Ok(self.state(None, sol.pos_err_m, false))
    }

    fn step(&mut self, target: &Isometry3<f64>) -> Result<BackendState, BackendError> {
        let dt = self.cfg.control.control_dt_s;
        let p0: [f64; 3] = self.arm.tcp().translation.vector.into();
        let model = Arc::clone(self.arm.model());
        let plan = plan_step(
            &model,
            target,
            self.arm.q_cmd(),
            &self.home,
            &self.cfg.robot.ik,
            self.cfg.robot.speed_scale,
            dt,
        );
        self.world.before_motion(self.arm.pose());
        self.arm.drive(&plan.q_next, dt);
        self.world
            .after_motion(self.arm.tcp(), &model.shapes, self.arm.link_poses());
        Ok(self.state(Some(p0), plan.ik_err_m, plan.speed_limited))
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        Ok(())
    }

    fn health(&self) -> Health {
        Health::Ok
    }
}
