//! `obstacles.json` of an eval job: every episode's obstacles as top-view outlines, so that
//! figures can draw them without the simulator.

use serde::{Deserialize, Serialize};

/// The obstacles of every episode of a test set that has any.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstaclesFile {
    /// Episodes that have obstacles, in test-set order.
    pub episodes: Vec<EpisodeObstacles>,
}

/// The obstacles of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeObstacles {
    /// Episode id in the test set.
    pub episode: usize,
    /// Its obstacles, in spec order.
    pub obstacles: Vec<ObstacleOutline>,
}

/// One obstacle's outline where it enters and where it stands at the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleOutline {
    /// Shape kind (`cuboid`, `cylinder`, `human`, `set`).
    pub kind: String,
    /// First step at which it may be present.
    pub appear_step: u32,
    /// Index of the obstacle the TCP must pass first, if any.
    pub appear_after: Option<usize>,
    /// Outline at step 0, one entry per rigid part.
    pub start: Vec<Footprint>,
    /// Outline at the end of the episode; equal to `start` for a static obstacle.
    pub end: Vec<Footprint>,
}

/// The top view of one rigid part of an obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    /// Convex outline of the part's projection onto the x–y plane, counter-clockwise (m).
    pub xy_m: Vec<[f64; 2]>,
    /// Lowest and highest z of the part (m).
    pub z_m: [f64; 2],
}
