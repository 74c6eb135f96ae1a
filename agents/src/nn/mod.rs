//! A small multilayer perceptron written for this workload: f32, row-major batches, all
//! parameters in one flat vector (so Adam and Polyak averaging are single loops), forward and
//! backward over a caller-owned [`Tape`] so the training loop allocates nothing.
//!
//! Written by hand on purpose: on this machine it beats the frameworks measured for the DDPG
//! update (see `harness bench learner`); it is verified by a finite-difference gradient check.

pub mod adam;
pub mod gemm;
pub mod kernels;

use rand::Rng;
use serde::{Deserialize, Serialize};

use gemm::matmul;

/// Activation of a layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// max(0, x).
    Relu,
    /// tanh(x).
    Tanh,
    /// x.
    Identity,
}

impl Activation {
    #[inline]
    fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Relu => x.max(0.0),
            Activation::Tanh => x.tanh(),
            Activation::Identity => x,
        }
    }

    /// Derivative expressed through the activation's output `y`.
    #[inline]
    fn grad_from_output(self, y: f32) -> f32 {
        match self {
            Activation::Relu => {
                if y > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Activation::Tanh => 1.0 - y * y,
            Activation::Identity => 1.0,
        }
    }
}

/// Shape of a network: layer widths from input to output and the activations.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpSpec {
    /// Widths, input first, output last (at least two entries).
    pub sizes: Vec<usize>,
    /// Activation of every hidden layer.
    pub hidden: Activation,
    /// Activation of the output layer.
    pub output: Activation,
}

impl MlpSpec {
    /// Number of linear layers.
    pub fn layers(&self) -> usize {
        self.sizes.len().saturating_sub(1)
    }

    /// Activation of layer `l`.
    pub fn activation(&self, l: usize) -> Activation {
        if l + 1 == self.layers() {
            self.output
        } else {
            self.hidden
        }
    }

    /// Total parameter count.
    pub fn param_count(&self) -> usize {
        self.sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }
}

/// A network: spec plus parameters. Layer `l` has weights `W_l` stored `[in, out]` row-major,
/// followed by bias `b_l` `[out]`; `y = act(x · W_l + b_l)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    spec: MlpSpec,
    /// All parameters, layer by layer (weights then bias).
    pub params: Vec<f32>,
    offsets: Vec<usize>,
}

/// Activations of one forward pass, kept for the backward pass, plus scratch buffers.
#[derive(Debug, Default, Clone)]
pub struct Tape {
    /// `acts[0]` = input, `acts[l + 1]` = output of layer `l` (after activation).
    acts: Vec<Vec<f32>>,
    batch: usize,
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
}

impl Tape {
    /// The network output of the last forward pass.
    pub fn output(&self) -> &[f32] {
        self.acts.last().map_or(&[], |v| v.as_slice())
    }
}

impl Mlp {
    /// A network with PyTorch `nn.Linear`'s default initialisation: weights and biases
    /// `U(−1/√fan_in, 1/√fan_in)`.
    pub fn new(spec: MlpSpec, rng: &mut impl Rng) -> Self {
        let mut params = Vec::with_capacity(spec.param_count());
        let mut offsets = Vec::new();
        for w in spec.sizes.windows(2) {
            offsets.push(params.len());
            let bound = 1.0 / (w[0] as f32).sqrt();
            for _ in 0..w[0] * w[1] + w[1] {
                params.push(rng.random_range(-bound..bound));
            }
        }
        Self {
            spec,
            params,
            offsets,
        }
    }

    /// A network with the given parameters; `None` if the count does not match the spec.
    pub fn from_params(spec: MlpSpec, params: Vec<f32>) -> Option<Self> {
        if params.len() != spec.param_count() || spec.sizes.len() < 2 {
            return None;
        }
        let mut offsets = Vec::new();
        let mut o = 0;
        for w in spec.sizes.windows(2) {
            offsets.push(o);
            o += w[0] * w[1] + w[1];
        }
        Some(Self {
            spec,
            params,
            offsets,
        })
    }

    /// The shape.
    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.spec.sizes[0]
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        *self.spec.sizes.last().unwrap_or(&0)
    }

    /// (weights `[in,out]`, bias `[out]`) of layer `l`.
    pub fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let (i, o) = (self.spec.sizes[l], self.spec.sizes[l + 1]);
        let w = &self.params[self.offsets[l]..self.offsets[l] + i * o];
        let b = &self.params[self.offsets[l] + i * o..self.offsets[l] + i * o + o];
        (w, b)
    }

    /// Forward pass over a batch `x` `[batch, in]`; the output is `tape.output()`.
    pub fn forward(&self, x: &[f32], batch: usize, tape: &mut Tape) {
        let n = self.spec.layers();
        tape.acts.resize_with(n + 1, Vec::new);
        tape.batch = batch;
        tape.acts[0].clear();
        tape.acts[0].extend_from_slice(&x[..batch * self.input_dim()]);
        for l in 0..n {
            let (i, o) = (self.spec.sizes[l], self.spec.sizes[l + 1]);
            let (w, b) = self.layer(l);
            let act = self.spec.activation(l);
            let (done, rest) = tape.acts.split_at_mut(l + 1);
            let y = &mut rest[0];
            y.resize(batch * o, 0.0);
            matmul(y, &done[l], false, w, false, batch, i, o, false);
            match act {
                Activation::Relu => kernels::bias_relu(y, b),
                Activation::Identity => kernels::bias_identity(y, b),
                Activation::Tanh => {
                    for row in y.chunks_exact_mut(o) {
                        for (v, bi) in row.iter_mut().zip(b) {
                            *v = act.apply(*v + bi);
                        }
                    }
                }
            }
        }
    }

    /// Single-observation forward pass (no tape kept by the caller).
    pub fn predict(&self, x: &[f32], tape: &mut Tape) -> Vec<f32> {
        self.forward(x, 1, tape);
        tape.output().to_vec()
    }

    /// Backward pass of the last `forward` on `tape`. `grad_out` is dL/d(output) `[batch, out]`.
    /// Parameter gradients are written (not added) to `grads` when given; dL/d(input)
    /// `[batch, in]` is written to `grad_in` when given.
    pub fn backward(
        &self,
        tape: &mut Tape,
        grad_out: &[f32],
        mut grads: Option<&mut [f32]>,
        grad_in: Option<&mut Vec<f32>>,
    ) {
        let n = self.spec.layers();
        let batch = tape.batch;
        let Tape {
            acts,
            delta,
            delta_prev,
            ..
        } = tape;
        delta.clear();
        delta.extend_from_slice(&grad_out[..batch * self.output_dim()]);
        for l in (0..n).rev() {
            let (i, o) = (self.spec.sizes[l], self.spec.sizes[l + 1]);
            let act = self.spec.activation(l);
            // δ_l = dL/dy_l ⊙ act'(y_l)
            match act {
                Activation::Relu => kernels::relu_grad(delta, &acts[l + 1]),
                Activation::Identity => {}
                Activation::Tanh => {
                    for (d, y) in delta.iter_mut().zip(&acts[l + 1]) {
                        *d *= act.grad_from_output(*y);
                    }
                }
            }
            if let Some(g) = grads.as_deref_mut() {
                let off = self.offsets[l];
                let (gw, gb) = g[off..off + i * o + o].split_at_mut(i * o);
                // dW_l = x_lᵀ · δ_l ; db_l = Σ_batch δ_l
                matmul(gw, &acts[l], true, delta, false, i, batch, o, false);
                kernels::column_sums(gb, delta);
            }
            if l > 0 {
                // dL/dx_l = δ_l · W_lᵀ, the next δ before its activation factor.
                let (w, _) = self.layer(l);
                delta_prev.resize(batch * i, 0.0);
                matmul(delta_prev, delta, false, w, true, batch, o, i, false);
                std::mem::swap(delta, delta_prev);
            }
        }
        if let Some(gi) = grad_in {
            // delta now holds δ_0; the input has no activation.
            let (w, _) = self.layer(0);
            let i = self.spec.sizes[0];
            let o = self.spec.sizes[1];
            gi.resize(batch * i, 0.0);
            matmul(gi, delta, false, w, true, batch, o, i, false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Loss L = Σ c ⊙ y for fixed random c (in f64) and the ReLU activity pattern of the pass.
    fn loss(net: &Mlp, x: &[f32], batch: usize, c: &[f32]) -> (f64, Vec<bool>) {
        let mut t = Tape::default();
        net.forward(x, batch, &mut t);
        let l = t
            .output()
            .iter()
            .zip(c)
            .map(|(y, c)| f64::from(*y) * f64::from(*c))
            .sum();
        let n = t.acts.len();
        let mask = t.acts[1..n - 1]
            .iter()
            .flatten()
            .map(|v| *v > 0.0)
            .collect();
        (l, mask)
    }

    fn check(spec: MlpSpec, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut net = Mlp::new(spec, &mut rng);
        let batch = 5;
        let x: Vec<f32> = (0..batch * net.input_dim())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let c: Vec<f32> = (0..batch * net.output_dim())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let mut tape = Tape::default();
        net.forward(&x, batch, &mut tape);
        let mut grads = vec![0.0; net.params.len()];
        let mut gin = Vec::new();
        net.backward(&mut tape, &c, Some(&mut grads), Some(&mut gin));
        let h = 1e-3f32;
        let (mut checked, mut total) = (0, 0);
        let mut compare = |what: &str,
                           k: usize,
                           (lp, mp): (f64, Vec<bool>),
                           (lm, mm): (f64, Vec<bool>),
                           g: f32| {
            total += 1;
            // A ReLU switching inside ±h makes the central difference meaningless: skip it.
            if mp != mm {
                return;
            }
            let fd = (lp - lm) / (2.0 * f64::from(h));
            let g = f64::from(g);
            assert!(
                (fd - g).abs() < 5e-4 + 5e-3 * g.abs(),
                "{what} {k}: analytic {g}, numeric {fd}"
            );
            checked += 1;
        };
        for p in (0..net.params.len()).step_by(3) {
            let orig = net.params[p];
            net.params[p] = orig + h;
            let plus = loss(&net, &x, batch, &c);
            net.params[p] = orig - h;
            let minus = loss(&net, &x, batch, &c);
            net.params[p] = orig;
            compare("param", p, plus, minus, grads[p]);
        }
        let mut xm = x.clone();
        for k in 0..x.len() {
            xm[k] = x[k] + h;
            let plus = loss(&net, &xm, batch, &c);
            xm[k] = x[k] - h;
            let minus = loss(&net, &xm, batch, &c);
            xm[k] = x[k];
            compare("input", k, plus, minus, gin[k]);
        }
        assert!(
            checked * 10 > total * 9,
            "only {checked} of {total} entries were checkable"
        );
    }

    #[test]
    fn actor_shaped_network_gradients_match_finite_differences() {
        check(
            MlpSpec {
                sizes: vec![11, 32, 32, 32, 3],
                hidden: Activation::Relu,
                output: Activation::Tanh,
            },
            1,
        );
    }

    #[test]
    fn critic_shaped_network_gradients_match_finite_differences() {
        check(
            MlpSpec {
                sizes: vec![14, 32, 32, 32, 1],
                hidden: Activation::Relu,
                output: Activation::Identity,
            },
            2,
        );
    }

    #[test]
    fn smooth_network_gradients_match_finite_differences_everywhere() {
        check(
            MlpSpec {
                sizes: vec![4, 16, 16, 2],
                hidden: Activation::Tanh,
                output: Activation::Identity,
            },
            3,
        );
    }

    #[test]
    fn forward_matches_a_hand_computed_two_layer_net() {
        let spec = MlpSpec {
            sizes: vec![2, 2, 1],
            hidden: Activation::Relu,
            output: Activation::Identity,
        };
        // W0 = [[1, -1], [2, 0.5]] (in × out), b0 = [0, -1], W1 = [[1], [3]], b1 = [0.5].
        let net =
            Mlp::from_params(spec, vec![1.0, -1.0, 2.0, 0.5, 0.0, -1.0, 1.0, 3.0, 0.5]).unwrap();
        let mut t = Tape::default();
        net.forward(&[1.0, 2.0], 1, &mut t);
        // h = relu([1 + 4, -1 + 1 - 1]) = [5, 0]; y = 5 + 0 + 0.5.
        assert_eq!(t.output(), &[5.5]);
    }
}
