//! Exploration noise: Ornstein–Uhlenbeck (paper Table A1: μ = 0, σ = 0.434781) and Gaussian.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Noise configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum NoiseConfig {
    /// `x ← x + θ(μ − x)dt + σ√dt · N(0, 1)`, reset to `x0 = 0` at each episode start.
    /// Defaults: σ 0.434781 (Table A1), μ 0, θ 0.15 and dt 0.01 (Stable-Baselines3's defaults;
    /// the paper gives neither).
    OrnsteinUhlenbeck {
        /// Mean μ.
        #[serde(default)]
        mu: f32,
        /// Scale σ.
        #[serde(default = "default_sigma")]
        sigma: f32,
        /// Mean reversion θ.
        #[serde(default = "default_theta")]
        theta: f32,
        /// Time step dt (of the noise process, not of the robot).
        #[serde(default = "default_dt")]
        dt: f32,
    },
    /// Independent `N(0, σ²)` per component and step.
    Gaussian {
        /// Standard deviation σ.
        sigma: f32,
    },
    /// No noise (for tests and ablations).
    None,
}

fn default_sigma() -> f32 {
    0.434_781
}
fn default_theta() -> f32 {
    0.15
}
fn default_dt() -> f32 {
    0.01
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig::OrnsteinUhlenbeck {
            mu: 0.0,
            sigma: default_sigma(),
            theta: default_theta(),
            dt: default_dt(),
        }
    }
}

/// A noise process of `dim` components with its own seeded generator.
#[derive(Debug, Clone)]
pub struct Noise {
    cfg: NoiseConfig,
    state: Vec<f32>,
    rng: ChaCha8Rng,
}

impl Noise {
    /// A process in its initial state.
    pub fn new(cfg: NoiseConfig, dim: usize, rng: ChaCha8Rng) -> Self {
        Self {
            cfg,
            state: vec![0.0; dim],
            rng,
        }
    }

    /// Back to the initial state (episode start).
    pub fn reset(&mut self) {
        self.state.fill(0.0);
    }

    /// Adds one noise sample to `action` and clips it to [−1, 1].
    pub fn perturb(&mut self, action: &mut [f32]) {
        match self.cfg {
            NoiseConfig::OrnsteinUhlenbeck {
                mu,
                sigma,
                theta,
                dt,
            } => {
                for (x, a) in self.state.iter_mut().zip(action.iter_mut()) {
                    let n: f32 = StandardNormal.sample(&mut self.rng);
                    *x += theta * (mu - *x) * dt + sigma * dt.sqrt() * n;
                    *a += *x;
                }
            }
            NoiseConfig::Gaussian { sigma } => {
                for a in action.iter_mut() {
                    let n: f32 = StandardNormal.sample(&mut self.rng);
                    *a += sigma * n;
                }
            }
            NoiseConfig::None => {}
        }
        for a in action.iter_mut() {
            *a = a.clamp(-1.0, 1.0);
        }
    }

    /// A uniform random action in [−1, 1] (warm-up steps), from the same generator.
    pub fn uniform(&mut self, action: &mut [f32]) {
        for a in action.iter_mut() {
            *a = self.rng.random_range(-1.0..=1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ou_noise_is_time_correlated_mean_reverting_and_clipped() {
        let mut n = Noise::new(NoiseConfig::default(), 1, ChaCha8Rng::seed_from_u64(1));
        let mut xs = Vec::new();
        for _ in 0..20_000 {
            let mut a = [0.0];
            n.perturb(&mut a);
            assert!((-1.0..=1.0).contains(&a[0]));
            xs.push(n.state[0]);
        }
        // Lag-1 autocorrelation of OU with θ dt = 0.0015 is ≈ 0.998.
        let m = xs.iter().sum::<f32>() / xs.len() as f32;
        let c0: f32 = xs.iter().map(|x| (x - m) * (x - m)).sum();
        let c1: f32 = xs.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
        assert!(c1 / c0 > 0.98, "autocorrelation {}", c1 / c0);
        n.reset();
        assert_eq!(n.state[0], 0.0);
    }

    #[test]
    fn gaussian_noise_has_the_configured_spread() {
        let mut n = Noise::new(
            NoiseConfig::Gaussian { sigma: 0.1 },
            1,
            ChaCha8Rng::seed_from_u64(2),
        );
        let v: Vec<f32> = (0..20_000)
            .map(|_| {
                let mut a = [0.0];
                n.perturb(&mut a);
                a[0]
            })
            .collect();
        let sd = (v.iter().map(|x| x * x).sum::<f32>() / v.len() as f32).sqrt();
        assert!((sd - 0.1).abs() < 0.005, "{sd}");
    }
}
