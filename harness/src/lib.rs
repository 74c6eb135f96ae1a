//! The harness: simulator (`sim`, with the simulated sensor head), wire formats (`protocol`), the
//! reach-avoid environment (`env`), benchmarks (`bench`) and the library behind the `harness` CLI.
//!
//! Units are SI everywhere in code (m, s, rad); the frame is the robot base frame (x forward,
//! z up). Millimetres appear only in printed reports.
#![warn(missing_docs)]

pub mod backend;
pub mod bench;
pub mod config;
pub mod control;
pub mod emulate;
pub mod env;
pub mod eval;
pub mod protocol;
pub mod report;
pub mod results;
pub mod runner;
pub mod scenario;
pub mod serve;
pub mod sim;
pub mod stats;
pub mod tune;
