//! Samplers for `harness tune`: uniform random search, and the tree-structured Parzen estimator
//! (TPE) as Optuna's `TPESampler` runs it (Bergstra et al. 2011; Watanabe 2023,
//! "Tree-structured Parzen estimator: understanding its algorithm components"): univariate by
//! default, or multivariate (`multivariate = true`: one joint estimator over every parameter,
//! Falkner et al. 2018, so that parameters that only work together are found together).
//!
//! Written here, not taken from the `tpe` crate: that crate splits good from bad trials at a
//! fixed quantile and weights every trial alike, where Optuna takes the best
//! `min(⌈0.1 n⌉, 25)` trials, ramps down the weight of old bad ones, adds a prior component and
//! clips bandwidths ("magic clip"); a study meant to reproduce the paper's Optuna search should
//! sample as Optuna does. Every draw comes from the RNG the caller seeds per trial, so a study
//! is deterministic for a given seed and trial order.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use statrs::function::erf::erf;

use super::space::Distribution;

/// A finished trial as the samplers see it: its values in the samplers' space (see
/// [`Distribution::to_sampler_space`]), aligned with the space, and its objective (lower is
/// better: the caller negates what is maximised).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// One value per parameter.
    pub x: Vec<f64>,
    /// The objective, to be minimised.
    pub loss: f64,
}

/// TPE settings, Optuna's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TpeConfig {
    /// Trials drawn at random before TPE starts (Optuna: 10).
    pub n_startup_trials: usize,
    /// Candidates drawn from the good trials' estimator; the best ratio wins (Optuna: 24).
    pub n_ei_candidates: usize,
    /// Weight of the prior component in each estimator (Optuna: 1.0).
    pub prior_weight: f64,
    /// One joint estimator over all parameters instead of one per parameter (Optuna:
    /// `multivariate=False`).
    pub multivariate: bool,
}

impl Default for TpeConfig {
    fn default() -> Self {
        Self {
            n_startup_trials: 10,
            n_ei_candidates: 24,
            prior_weight: 1.0,
            multivariate: false,
        }
    }
}

/// Which sampler a study asks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sampler {
    /// Uniform in each parameter's sampler space.
    Random,
    /// Optuna's TPE.
    Tpe(TpeConfig),
}

impl Sampler {
    /// The next trial's values (in the samplers' space, one per parameter of `space`) given the
    /// finished trials `history`.
    pub fn suggest(
        &self,
        space: &[Distribution],
        history: &[Observation],
        rng: &mut ChaCha8Rng,
    ) -> Vec<f64> {
        match self {
            Self::Tpe(c) if history.len() >= c.n_startup_trials.max(2) => {
                tpe(c, space, history, rng)
            }
            _ => space.iter().map(|d| uniform(d, rng)).collect(),
        }
    }
}

fn uniform(d: &Distribution, rng: &mut ChaCha8Rng) -> f64 {
    let (lo, hi) = d.internal_bounds();
    match d {
        Distribution::Choice { choice } => rng.random_range(0..choice.len()) as f64,
        _ => rng.random_range(lo..hi),
    }
}

/// Optuna's split: the `min(⌈0.1 n⌉, 25)` lowest losses are "below" (good).
fn n_below(n: usize) -> usize {
    (n.div_ceil(10)).min(25)
}

/// Optuna's weights of the bad group, oldest first: flat for 25 trials or fewer, else a ramp
/// from 1/n up to 1 over all but the newest 25.
fn ramp_weights(n: usize) -> Vec<f64> {
    if n <= 25 {
        return vec![1.0; n];
    }
    let k = n - 25;
    let mut w: Vec<f64> = (0..k)
        .map(|i| {
            let lo = 1.0 / n as f64;
            if k == 1 {
                lo
            } else {
                lo + (1.0 - lo) * i as f64 / (k - 1) as f64
            }
        })
        .collect();
    w.extend(std::iter::repeat_n(1.0, 25));
    w
}

/// TPE for every parameter independently: estimators l (good) and g (bad), candidates from l,
/// the candidate with the largest log l − log g.
fn tpe(
    c: &TpeConfig,
    space: &[Distribution],
    history: &[Observation],
    rng: &mut ChaCha8Rng,
) -> Vec<f64> {
    // Sorted by loss (stable: equal losses keep trial order); the good group is the head.
    let mut order: Vec<usize> = (0..history.len()).collect();
    order.sort_by(|&a, &b| history[a].loss.total_cmp(&history[b].loss));
    let k = n_below(history.len());
    let mut below: Vec<usize> = order[..k].to_vec();
    let mut above: Vec<usize> = order[k..].to_vec();
    // Trial order again, so that the ramp weights the oldest bad trials least.
    below.sort_unstable();
    above.sort_unstable();
    let wb = vec![1.0; below.len()];
    let wa = ramp_weights(above.len());
    if c.multivariate {
        let l = Joint::new(space, history, &below, &wb, c.prior_weight);
        let g = Joint::new(space, history, &above, &wa, c.prior_weight);
        let mut best: (f64, Option<Vec<f64>>) = (f64::NEG_INFINITY, None);
        for _ in 0..c.n_ei_candidates.max(1) {
            let x = l.sample(rng);
            let score = l.log_pdf(&x) - g.log_pdf(&x);
            if score > best.0 {
                best = (score, Some(x));
            }
        }
        return best
            .1
            .unwrap_or_else(|| space.iter().map(|d| uniform(d, rng)).collect());
    }
    space
        .iter()
        .enumerate()
        .map(|(p, d)| {
            let xs = |idx: &[usize]| idx.iter().map(|&i| history[i].x[p]).collect::<Vec<f64>>();
            let l = Parzen::new(d, &xs(&below), &wb, c.prior_weight);
            let g = Parzen::new(d, &xs(&above), &wa, c.prior_weight);
            let mut best = (f64::NEG_INFINITY, uniform(d, rng));
            for _ in 0..c.n_ei_candidates.max(1) {
                let x = l.sample(rng);
                let score = l.log_pdf(x) - g.log_pdf(x);
                if score > best.0 {
                    best = (score, x);
                }
            }
            best.1
        })
        .collect()
}

/// Optuna's multivariate Parzen estimator: one kernel per observation (plus the prior), each a
/// product over the parameters of a truncated normal (numerical) or a smoothed one-hot
/// (choice); a candidate picks one kernel and draws every parameter from it. Bandwidths are
/// Optuna's multivariate rule, `0.2 · n^(−1/(d+4)) · range`, under the same magic clip as the
/// univariate estimator; the prior kernel is the range wide (uniform over choices).
struct Joint {
    /// Kernel weights (observations', then the prior's), summing to 1.
    weights: Vec<f64>,
    /// Per parameter, the kernels' parameters.
    dims: Vec<Kernels>,
}

enum Kernels {
    /// Truncated normals on `[lo, hi]`, one centre and width per kernel.
    Numerical {
        lo: f64,
        hi: f64,
        mus: Vec<f64>,
        sigmas: Vec<f64>,
    },
    /// Per kernel, the probability of each choice.
    Categorical { probs: Vec<Vec<f64>> },
}

impl Joint {
    fn new(
        space: &[Distribution],
        history: &[Observation],
        idx: &[usize],
        ws: &[f64],
        prior_weight: f64,
    ) -> Self {
        let n = idx.len();
        let n_kernels = n + 1;
        let mut weights: Vec<f64> = ws.to_vec();
        weights.push(prior_weight);
        let total: f64 = weights.iter().sum();
        weights.iter_mut().for_each(|w| *w /= total);
        let d = space.len() as f64;
        let dims = space
            .iter()
            .enumerate()
            .map(|(p, dist)| {
                let xs = idx.iter().map(|&i| history[i].x[p]);
                if let Distribution::Choice { choice } = dist {
                    let m = choice.len();
                    let mut probs: Vec<Vec<f64>> = xs
                        .map(|x| {
                            let mut k = vec![prior_weight / n_kernels as f64; m];
                            k[(x.max(0.0) as usize).min(m - 1)] += 1.0;
                            let s: f64 = k.iter().sum();
                            k.into_iter().map(|v| v / s).collect()
                        })
                        .collect();
                    probs.push(vec![1.0 / m as f64; m]);
                    return Kernels::Categorical { probs };
                }
                let (lo, hi) = dist.internal_bounds();
                let range = hi - lo;
                let sigma = 0.2 * (n.max(1) as f64).powf(-1.0 / (d + 4.0)) * range;
                let min_sigma = range / (100.0f64).min(1.0 + n_kernels as f64);
                let mut mus: Vec<f64> = xs.collect();
                let mut sigmas = vec![sigma.clamp(min_sigma, range); n];
                mus.push(0.5 * (lo + hi));
                sigmas.push(range);
                Kernels::Numerical {
                    lo,
                    hi,
                    mus,
                    sigmas,
                }
            })
            .collect();
        Self { weights, dims }
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let i = pick(&self.weights, rng);
        self.dims
            .iter()
            .map(|k| match k {
                Kernels::Categorical { probs } => pick(&probs[i], rng) as f64,
                Kernels::Numerical {
                    lo,
                    hi,
                    mus,
                    sigmas,
                } => truncated_normal(mus[i], sigmas[i], *lo, *hi, rng),
            })
            .collect()
    }

    /// ln Σᵢ wᵢ Πₚ kᵢₚ(xₚ), summed in log space (a product of many small densities underflows).
    fn log_pdf(&self, x: &[f64]) -> f64 {
        let terms: Vec<f64> = (0..self.weights.len())
            .map(|i| {
                self.weights[i].ln()
                    + self
                        .dims
                        .iter()
                        .zip(x)
                        .map(|(k, &x)| match k {
                            Kernels::Categorical { probs } => {
                                probs[i][(x.max(0.0) as usize).min(probs[i].len() - 1)].ln()
                            }
                            Kernels::Numerical {
                                lo,
                                hi,
                                mus,
                                sigmas,
                            } => truncated_normal_ln_pdf(x, mus[i], sigmas[i], *lo, *hi),
                        })
                        .sum::<f64>()
            })
            .collect();
        let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            return top;
        }
        top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln()
    }
}

/// An index drawn with probabilities `ws` (summing to 1).
fn pick(ws: &[f64], rng: &mut ChaCha8Rng) -> usize {
    let u: f64 = rng.random();
    let mut acc = 0.0;
    for (i, w) in ws.iter().enumerate() {
        acc += w;
        if u < acc {
            return i;
        }
    }
    ws.len() - 1
}

/// A normal N(mu, s²) truncated to [lo, hi], drawn by its inverse CDF on the allowed interval.
fn truncated_normal(mu: f64, s: f64, lo: f64, hi: f64, rng: &mut ChaCha8Rng) -> f64 {
    let (a, b) = (phi_cdf((lo - mu) / s), phi_cdf((hi - mu) / s));
    let u = a + (b - a) * rng.random::<f64>();
    (mu + s * inverse_phi(u.clamp(1e-12, 1.0 - 1e-12))).clamp(lo, hi)
}

/// ln of the density of N(mu, s²) truncated to [lo, hi] at x.
fn truncated_normal_ln_pdf(x: f64, mu: f64, s: f64, lo: f64, hi: f64) -> f64 {
    let mass = phi_cdf((hi - mu) / s) - phi_cdf((lo - mu) / s);
    let z = (x - mu) / s;
    -0.5 * z * z - (s * (2.0 * std::f64::consts::PI).sqrt() * mass.max(1e-300)).ln()
}

/// A one-dimensional Parzen estimator: a weighted mixture of truncated normals (numerical
/// parameters) or of smoothed one-hot kernels (choices), one per observation plus the prior.
enum Parzen {
    Numerical(Mixture),
    Categorical { probs: Vec<f64> },
}

/// Weighted truncated normals on `[lo, hi]`.
struct Mixture {
    lo: f64,
    hi: f64,
    mus: Vec<f64>,
    sigmas: Vec<f64>,
    weights: Vec<f64>,
}

impl Mixture {
    /// Probability mass of component `i` inside the bounds.
    fn mass(&self, i: usize) -> (f64, f64) {
        let (m, s) = (self.mus[i], self.sigmas[i]);
        (phi_cdf((self.lo - m) / s), phi_cdf((self.hi - m) / s))
    }
}

fn phi_cdf(z: f64) -> f64 {
    0.5 * (1.0 + erf(z / std::f64::consts::SQRT_2))
}

impl Parzen {
    fn new(d: &Distribution, xs: &[f64], ws: &[f64], prior_weight: f64) -> Self {
        if let Distribution::Choice { choice } = d {
            // Optuna's categorical kernel: each observation puts its weight on its choice,
            // the prior spreads its weight evenly.
            let n = choice.len();
            let mut probs = vec![prior_weight / n as f64; n];
            for (x, w) in xs.iter().zip(ws) {
                probs[(x.max(0.0) as usize).min(n - 1)] += w;
            }
            let s: f64 = probs.iter().sum();
            return Self::Categorical {
                probs: probs.into_iter().map(|p| p / s).collect(),
            };
        }
        let (lo, hi) = d.internal_bounds();
        let prior_mu = 0.5 * (lo + hi);
        let mut mus: Vec<f64> = xs.to_vec();
        mus.push(prior_mu);
        let mut weights: Vec<f64> = ws.to_vec();
        weights.push(prior_weight);
        // Bandwidth as Optuna's univariate estimator sets it: sort the centres (the prior's
        // among them) between the bounds; each gets the larger gap to its neighbours, the
        // outermost the gap to their inner neighbour only (endpoints not considered); clipped
        // to [range / min(100, 1 + n), range] ("magic clip"); the prior is as wide as the range.
        let range = hi - lo;
        let n = mus.len();
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|&a, &b| mus[a].total_cmp(&mus[b]));
        let mut with_ends = vec![lo];
        with_ends.extend(idx.iter().map(|&i| mus[i]));
        with_ends.push(hi);
        let mut sorted_sigmas: Vec<f64> = (0..n)
            .map(|r| (with_ends[r + 1] - with_ends[r]).max(with_ends[r + 2] - with_ends[r + 1]))
            .collect();
        if n >= 2 {
            sorted_sigmas[0] = with_ends[2] - with_ends[1];
            sorted_sigmas[n - 1] = with_ends[n] - with_ends[n - 1];
        }
        let mut sigmas = vec![range; n];
        for (r, &i) in idx.iter().enumerate() {
            sigmas[i] = sorted_sigmas[r];
        }
        let min_sigma = range / (100.0f64).min(1.0 + n as f64);
        for s in &mut sigmas[..n - 1] {
            *s = s.clamp(min_sigma, range);
        }
        sigmas[n - 1] = range;
        let total: f64 = weights.iter().sum();
        Self::Numerical(Mixture {
            lo,
            hi,
            mus,
            sigmas,
            weights: weights.into_iter().map(|w| w / total).collect(),
        })
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        match self {
            Self::Categorical { probs } => pick(probs, rng) as f64,
            Self::Numerical(m) => {
                let i = pick(&m.weights, rng);
                truncated_normal(m.mus[i], m.sigmas[i], m.lo, m.hi, rng)
            }
        }
    }

    fn log_pdf(&self, x: f64) -> f64 {
        match self {
            Self::Categorical { probs } => probs[(x.max(0.0) as usize).min(probs.len() - 1)].ln(),
            Self::Numerical(m) => {
                let p: f64 = (0..m.mus.len())
                    .map(|i| {
                        let (s, (a, b)) = (m.sigmas[i], m.mass(i));
                        let z = (x - m.mus[i]) / s;
                        m.weights[i] * (-0.5 * z * z).exp()
                            / (s * (2.0 * std::f64::consts::PI).sqrt() * (b - a).max(1e-300))
                    })
                    .sum();
                p.max(1e-300).ln()
            }
        }
    }
}

/// The standard normal quantile (Acklam's rational approximation refined by one Newton step;
/// relative error far below what sampling needs).
fn inverse_phi(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let x = if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    };
    // One Newton step on Φ(x) = p.
    let e = phi_cdf(x) - p;
    x - e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A cheap objective with a narrow optimum and a categorical part: the shifted sphere in
    /// four dimensions (two of them on a log scale) plus a penalty for the wrong choice.
    fn objective(space: &[Distribution], x: &[f64]) -> f64 {
        let v: Vec<f64> = space
            .iter()
            .zip(x)
            .map(|(d, &x)| d.to_internal(x))
            .collect();
        (v[0] - 0.3).powi(2)
            + (v[1].log10() + 3.0).powi(2) / 4.0
            + ((v[2] - 37.0) / 100.0).powi(2)
            + (v[3] + 0.6).powi(2)
            + if v[4] == 2.0 { 0.0 } else { 0.05 }
    }

    fn space() -> Vec<Distribution> {
        vec![
            Distribution::Float {
                float: [-1.0, 1.0],
                log: false,
            },
            Distribution::Float {
                float: [1e-5, 1e-1],
                log: true,
            },
            Distribution::Int {
                int: [1, 256],
                log: true,
            },
            Distribution::Float {
                float: [-1.0, 1.0],
                log: false,
            },
            Distribution::Choice {
                choice: vec![1.into(), 2.into(), 3.into(), 4.into()],
            },
        ]
    }

    fn best_of(sampler: Sampler, budget: usize, seed: u64) -> f64 {
        let space = space();
        let mut history = Vec::new();
        for t in 0..budget {
            let mut rng = ChaCha8Rng::seed_from_u64(agents::seed::derive_seed(&[
                "tune-test",
                &seed.to_string(),
                &t.to_string(),
            ]));
            let x = sampler.suggest(&space, &history, &mut rng);
            let x: Vec<f64> = space
                .iter()
                .zip(&x)
                .map(|(d, &v)| d.to_sampler_space(d.to_internal(v)))
                .collect();
            let loss = objective(&space, &x);
            history.push(Observation { x, loss });
        }
        history.iter().map(|o| o.loss).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn tpe_finds_a_better_best_of_80_than_random_search_on_most_seeds_and_random_does_not() {
        let tpe = Sampler::Tpe(TpeConfig::default());
        let (mut tpe_wins, mut random_wins) = (0, 0);
        let (mut tpe_sum, mut random_sum) = (0.0, 0.0);
        for seed in 0..20 {
            let (t, r) = (best_of(tpe, 80, seed), best_of(Sampler::Random, 80, seed));
            eprintln!("seed {seed}: best of 80: TPE {t:.4}, random {r:.4}");
            tpe_sum += t;
            random_sum += r;
            // Equal when the best is one of the 10 random start-up trials both share.
            tpe_wins += usize::from(t < r);
            random_wins += usize::from(r < t);
        }
        // Measured: TPE better on 15 of 20 seeds, random on 5; mean best 0.100 against 0.177.
        assert!(tpe_wins >= 14, "TPE better on {tpe_wins} of 20 seeds");
        assert!(
            random_wins <= 6,
            "the control: random better on {random_wins} of 20"
        );
        assert!(
            tpe_sum < 0.75 * random_sum,
            "mean best {tpe_sum} vs {random_sum} (÷20)"
        );
    }

    /// A valley along the diagonal: x₀ and x₁ are only good together (the loss depends on
    /// their difference far more than on each alone), where one estimator per parameter sees
    /// no structure.
    fn ridge(_: &[Distribution], x: &[f64]) -> f64 {
        20.0 * (x[0] - x[1]).powi(2) + 0.05 * (x[0] + x[1] - 0.8).powi(2)
    }

    fn best_on(sampler: Sampler, f: fn(&[Distribution], &[f64]) -> f64, seed: u64) -> f64 {
        let space = vec![
            Distribution::Float {
                float: [-1.0, 1.0],
                log: false,
            };
            2
        ];
        let mut history = Vec::new();
        for t in 0..60 {
            let mut rng = ChaCha8Rng::seed_from_u64(agents::seed::derive_seed(&[
                "tune-ridge",
                &seed.to_string(),
                &t.to_string(),
            ]));
            let x = sampler.suggest(&space, &history, &mut rng);
            let loss = f(&space, &x);
            history.push(Observation { x, loss });
        }
        history.iter().map(|o| o.loss).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn multivariate_tpe_beats_random_search_on_the_mixed_objective_and_on_a_diagonal_valley() {
        let joint = Sampler::Tpe(TpeConfig {
            multivariate: true,
            ..TpeConfig::default()
        });
        let (mut joint_sum, mut random_sum, mut joint_wins) = (0.0, 0.0, 0);
        let (mut ridge_joint, mut ridge_uni, mut ridge_random) = (0.0, 0.0, 0.0);
        let uni = Sampler::Tpe(TpeConfig::default());
        for seed in 0..20 {
            let (j, r) = (best_of(joint, 80, seed), best_of(Sampler::Random, 80, seed));
            joint_sum += j;
            random_sum += r;
            joint_wins += usize::from(j < r);
            ridge_joint += best_on(joint, ridge, seed);
            ridge_uni += best_on(uni, ridge, seed);
            ridge_random += best_on(Sampler::Random, ridge, seed);
        }
        eprintln!(
            "mixed: multivariate {:.4} random {:.4} (mean best), multivariate better on {joint_wins}/20; \
             valley: multivariate {:.5} univariate {:.5} random {:.5}",
            joint_sum / 20.0,
            random_sum / 20.0,
            ridge_joint / 20.0,
            ridge_uni / 20.0,
            ridge_random / 20.0
        );
        assert!(
            joint_wins >= 14,
            "multivariate better on {joint_wins} of 20"
        );
        assert!(joint_sum < 0.75 * random_sum, "{joint_sum} vs {random_sum}");
        // Measured: mixed 0.068 against 0.177, better on 19 of 20; valley 0.0143 against
        // 0.0589 (univariate) and 0.0584 (random): one estimator per parameter sees no valley.
        assert!(
            ridge_joint < 0.5 * ridge_random,
            "{ridge_joint} vs {ridge_random}"
        );
        assert!(
            ridge_joint < 0.5 * ridge_uni,
            "{ridge_joint} vs {ridge_uni}"
        );
    }

    #[test]
    fn a_study_is_the_same_for_the_same_seed_and_trial_order() {
        let tpe = Sampler::Tpe(TpeConfig::default());
        assert_eq!(best_of(tpe, 30, 3), best_of(tpe, 30, 3));
        assert_ne!(best_of(tpe, 30, 3), best_of(tpe, 30, 4));
    }

    #[test]
    fn the_normal_quantile_inverts_the_cdf() {
        for p in [1e-9, 0.001, 0.02, 0.3, 0.5, 0.77, 0.99, 1.0 - 1e-9] {
            assert!(
                (phi_cdf(inverse_phi(p)) - p).abs() < 1e-9 * p.max(1e-3),
                "{p}"
            );
        }
    }

    #[test]
    fn optuna_s_split_and_weights() {
        assert_eq!(
            [n_below(1), n_below(10), n_below(11), n_below(400)],
            [1, 1, 2, 25]
        );
        assert_eq!(ramp_weights(3), vec![1.0; 3]);
        let w = ramp_weights(30);
        assert_eq!(w.len(), 30);
        assert!((w[0] - 1.0 / 30.0).abs() < 1e-12 && w[4] == 1.0 && w[29] == 1.0);
    }
}
