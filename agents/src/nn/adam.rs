//! Adam (Kingma & Ba 2015) exactly as PyTorch's `torch.optim.Adam` (no weight decay, no
//! amsgrad), and Polyak averaging of target parameters.

use serde::{Deserialize, Serialize};

/// Adam hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamConfig {
    /// Learning rate α (paper Table A1: 0.00037169).
    pub lr: f32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε.
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 0.000_371_69,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Optimizer state for one flat parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Hyper-parameters.
    pub cfg: AdamConfig,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
}

impl Adam {
    /// Zeroed state for `n` parameters.
    pub fn new(cfg: AdamConfig, n: usize) -> Self {
        Self {
            cfg,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> i32 {
        self.t
    }

    /// One step: `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
    /// `p ← p − (α / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        self.t += 1;
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.cfg;
        let bc1 = 1.0 - beta1.powi(self.t);
        let bc2_sqrt = (1.0 - beta2.powi(self.t)).sqrt();
        let step_size = lr / bc1;
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
        }
    }
}

/// Polyak averaging `θ' ← ρ θ' + (1 − ρ) θ` (paper §2.2.1, Algorithm 1 lines 34–35).
pub fn polyak(target: &mut [f32], online: &[f32], rho: f32) {
    super::kernels::polyak_update(target, online, rho);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_steps_match_hand_computed_values() {
        let cfg = AdamConfig {
            lr: 0.1,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        };
        let mut a = Adam::new(cfg, 2);
        let mut p = [1.0f32, -2.0];
        a.step(&mut p, &[0.5, -4.0]);
        // t = 1: m̂ = g, v̂ = g², step = lr · g/|g| = ±0.1.
        assert!(
            (p[0] - 0.9).abs() < 1e-6 && (p[1] - -1.9).abs() < 1e-6,
            "{p:?}"
        );
        a.step(&mut p, &[0.25, 0.0]);
        // t = 2 for p0: m = 0.9·0.05 + 0.1·0.25 = 0.07; v = 0.999·0.00025 + 0.001·0.0625 = 0.00031225
        // m̂ = 0.07/0.19, v̂ = 0.00031225/0.001999; Δ = 0.1 · m̂ / (√v̂ + ε)
        let mh = 0.07f64 / 0.19;
        let vh = 0.000_312_25f64 / (1.0 - 0.999f64.powi(2));
        let want = 0.9 - 0.1 * mh / (vh.sqrt() + 1e-8);
        assert!((f64::from(p[0]) - want).abs() < 1e-5, "{} vs {want}", p[0]);
        assert_eq!(a.steps(), 2);
    }

    #[test]
    fn polyak_matches_hand_computed_values() {
        let mut t = [1.0f32, 0.0];
        polyak(&mut t, &[0.0, 10.0], 0.999);
        assert!(
            (t[0] - 0.999).abs() < 1e-7 && (t[1] - 0.01).abs() < 1e-6,
            "{t:?}"
        );
    }
}
