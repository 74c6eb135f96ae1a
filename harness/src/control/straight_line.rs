//! `straight_line`: the scripted baseline a robotics engineer writes first — straight at the
//! goal at full speed until close, no avoidance.

use super::Policy;
use crate::config::ObservationLayout;

/// Straight at the goal, the step clipped to the action box.
#[derive(Debug, Clone)]
pub struct StraightLine {
    /// The environment's `max_step_m` (m per unit action).
    pub max_step_m: f32,
    /// Where TCP and goal sit in the observation.
    pub layout: ObservationLayout,
}

impl Policy for StraightLine {
    fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        let p = ObservationLayout::xyz(obs, &self.layout.tcp);
        let g = ObservationLayout::xyz(obs, &self.layout.goal);
        for i in 0..3 {
            out[i] = ((g[i] - p[i]) / self.max_step_m).clamp(-1.0, 1.0);
        }
    }
}
