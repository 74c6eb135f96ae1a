//! Loading the robot a configuration names, and the errors of building an environment or a
//! backend from a configuration (both live here, below `env` and `backend`, so that neither
//! imports the other).

use nalgebra::UnitQuaternion;
use std::path::Path;

use super::{EnvConfig, FieldError, RobotConfig};
use crate::sim::mesh::MeshOptions;
use crate::sim::robot::{LoadOptions, RobotError, RobotModel};
use crate::sim::{builtin_robot, BUILTIN_ROBOTS};

/// Errors building the environment.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// A configuration value is invalid.
    #[error(transparent)]
    Config(#[from] FieldError),
    /// The robot description is invalid.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// The physics world could not be built.
    #[error(transparent)]
    Physics(#[from] crate::sim::physics::PhysicsError),
}

/// Loads the robot named by the configuration.
pub fn load_robot(cfg: &RobotConfig) -> Result<RobotModel, BuildError> {
    let opt = LoadOptions {
        meshes: MeshOptions {
            package_paths: cfg.package_paths.clone(),
            colliders: cfg.mesh_colliders,
            cache_dir: None,
        },
        hold_joints: cfg.hold_joints.clone(),
    };
    let mut model = match &cfg.urdf {
        Some(path) => RobotModel::load(path, &cfg.tcp_link, &opt)?,
        None => {
            let text = builtin_robot(&cfg.model).ok_or_else(|| {
                FieldError::new(
                    "robot.model",
                    format!("one of {BUILTIN_ROBOTS:?} (or set robot.urdf)"),
                    format!("{:?}", cfg.model),
                )
            })?;
            RobotModel::from_urdf_str_with(
                text,
                &cfg.tcp_link,
                Path::new(&format!("<builtin {}>", cfg.model)),
                &opt,
            )?
        }
    };
    if cfg.home_deg.len() != model.dof() {
        return Err(FieldError::new(
            "robot.home_deg",
            format!(
                "{} angles (the robot has {} joints)",
                model.dof(),
                model.dof()
            ),
            cfg.home_deg.len(),
        )
        .into());
    }
    let home: Vec<f64> = cfg.home_deg.iter().map(|d| d.to_radians()).collect();
    model.set_self_collision_pairs(&home);
    Ok(model)
}

/// Home joint angles (rad) and the fixed tool orientation of `cfg` on `model`.
pub fn home_and_tool(
    cfg: &EnvConfig,
    model: &RobotModel,
) -> Result<(Vec<f64>, UnitQuaternion<f64>), BuildError> {
    let home: Vec<f64> = cfg.robot.home_deg.iter().map(|d| d.to_radians()).collect();
    if home.len() != model.dof() {
        return Err(FieldError::new(
            "robot.home_deg",
            format!("{} angles", model.dof()),
            home.len(),
        )
        .into());
    }
    let tool_rot = match cfg.robot.tool_rpy_rad {
        Some([r, p, y]) => UnitQuaternion::from_euler_angles(r, p, y),
        None => model.fk(&home).rotation,
    };
    Ok((home, tool_rot))
}

/// Points of a grid over the workspace box per axis in [`workspace_reach`].
pub const REACH_GRID: usize = 5;

/// How much of `cfg.episode.workspace` (the box the TCP is kept in, and where starts and goals
/// are drawn) the arm reaches with the tool orientation: of the [`REACH_GRID`]³ points of a
/// grid over the box (corners included), the number where IK from home converges, and the
/// total.
pub fn workspace_reach(cfg: &EnvConfig) -> Result<(usize, usize), BuildError> {
    let model = load_robot(&cfg.robot)?;
    let (home, tool) = home_and_tool(cfg, &model)?;
    let ws = &cfg.episode.workspace;
    let at = |i: usize, k: usize| {
        ws.min_m[k] + (ws.max_m[k] - ws.min_m[k]) * i as f64 / (REACH_GRID - 1) as f64
    };
    let mut reached = 0;
    for i in 0..REACH_GRID {
        for j in 0..REACH_GRID {
            for k in 0..REACH_GRID {
                let p = [at(i, 0), at(j, 1), at(k, 2)];
                reached +=
                    usize::from(model.ik_at(p, &tool, &home, &home, &cfg.robot.ik).converged);
            }
        }
    }
    Ok((reached, REACH_GRID.pow(3)))
}
