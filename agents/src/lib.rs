//! Learning only: the goal-conditioned environment interface, seeding, networks, DDPG, HER
//! replay, exploration noise, the policy interface with the decision block, and checkpoints.
//!
//! This crate knows nothing of robots: an environment is anything that implements [`GoalEnv`].
#![warn(missing_docs)]

pub mod checkpoint;
pub mod ddpg;
pub mod decision;
pub mod env;
pub mod her;
pub mod nn;
pub mod noise;
pub mod policy;
pub mod seed;
pub mod train;

pub use env::{EnvError, EnvSpec, GoalDelta, GoalEnv, GoalObs, StepResult};
