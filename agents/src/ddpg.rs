//! Deep Deterministic Policy Gradient (Lillicrap et al. 2016), as in the paper §2.2.1 and
//! Algorithm 1 lines 25–35, with Stable-Baselines3's order of operations (critic step, then actor
//! step against the updated critic, then Polyak averaging of both targets).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::nn::adam::{polyak, Adam, AdamConfig};
use crate::nn::{Activation, Mlp, MlpSpec, Tape};

/// DDPG hyper-parameters; defaults are the paper's Table A1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    /// Hidden layer widths of the actor (Table A1: 256, 256, 256).
    pub actor_hidden: Vec<usize>,
    /// Hidden layer widths of the critic (Table A1: 256, 256, 256).
    pub critic_hidden: Vec<usize>,
    /// Hidden activation of both networks (Table A1: ReLU).
    pub hidden_activation: Activation,
    /// Actor optimizer (Table A1: lr 0.00037169).
    pub actor_adam: AdamConfig,
    /// Critic optimizer (Table A1: lr 0.00037169).
    pub critic_adam: AdamConfig,
    /// Discount γ (Table A1: 0.95).
    pub gamma: f32,
    /// Polyak coefficient ρ of the target networks (Table A1: 0.999).
    pub rho: f32,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            actor_hidden: vec![256, 256, 256],
            critic_hidden: vec![256, 256, 256],
            hidden_activation: Activation::Relu,
            actor_adam: AdamConfig::default(),
            critic_adam: AdamConfig::default(),
            gamma: 0.95,
            rho: 0.999,
        }
    }
}

/// A minibatch of transitions, row-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Number of transitions.
    pub len: usize,
    /// Policy inputs `s_i ‖ g` `[len, obs_dim]`.
    pub obs: Vec<f32>,
    /// Actions `[len, act_dim]`.
    pub actions: Vec<f32>,
    /// Rewards `[len]`.
    pub rewards: Vec<f32>,
    /// Next policy inputs `s_{i+1} ‖ g` `[len, obs_dim]`.
    pub next_obs: Vec<f32>,
    /// 1 where the transition terminated the task (no bootstrap), else 0 `[len]`.
    pub terminated: Vec<f32>,
}

/// Losses and values of one update.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct UpdateStats {
    /// Critic loss `L = 1/N Σ (y_i − Q(s_i, a_i))²`.
    pub critic_loss: f32,
    /// Actor loss `−1/N Σ Q(s_i, μ(s_i))`.
    pub actor_loss: f32,
    /// Mean of `Q(s_i, a_i)` over the batch.
    pub q_mean: f32,
}

/// Buffers reused across updates so that an update allocates nothing.
#[derive(Debug, Default, Clone)]
struct Scratch {
    actor: Tape,
    critic: Tape,
    x: Vec<f32>,
    y: Vec<f32>,
    grad_q: Vec<f32>,
    grad_in: Vec<f32>,
    grad_a: Vec<f32>,
    actor_grads: Vec<f32>,
    critic_grads: Vec<f32>,
}

/// The four networks, their optimizers and the update rule.
#[derive(Debug, Clone)]
pub struct Ddpg {
    /// Hyper-parameters.
    pub cfg: DdpgConfig,
    /// Policy μ(s | θ^μ).
    pub actor: Mlp,
    /// Q(s, a | θ^Q).
    pub critic: Mlp,
    /// Target policy μ'.
    pub actor_target: Mlp,
    /// Target Q'.
    pub critic_target: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    obs_dim: usize,
    act_dim: usize,
    s: Scratch,
}

/// Concatenates `[obs | act]` row by row into `out` (`[n, od + ad]`).
fn concat_rows(out: &mut Vec<f32>, obs: &[f32], od: usize, act: &[f32], ad: usize, n: usize) {
    out.clear();
    for i in 0..n {
        out.extend_from_slice(&obs[i * od..(i + 1) * od]);
        out.extend_from_slice(&act[i * ad..(i + 1) * ad]);
    }
}

impl Ddpg {
    /// Fresh networks (PyTorch default initialisation); targets start as copies
    /// (Algorithm 1 line 1).
    pub fn new(cfg: DdpgConfig, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let (actor_spec, critic_spec) = Self::specs(&cfg, obs_dim, act_dim);
        let actor = Mlp::new(actor_spec, rng);
        let critic = Mlp::new(critic_spec, rng);
        Self::from_networks(cfg, actor, critic)
    }

    /// The actor's and the critic's architecture for `cfg`: μ maps the `obs_dim` policy input
    /// through tanh to `act_dim` actions, Q maps input and action to one value.
    pub fn specs(cfg: &DdpgConfig, obs_dim: usize, act_dim: usize) -> (MlpSpec, MlpSpec) {
        let actor = MlpSpec {
            sizes: [vec![obs_dim], cfg.actor_hidden.clone(), vec![act_dim]].concat(),
            hidden: cfg.hidden_activation,
            output: Activation::Tanh,
        };
        let critic = MlpSpec {
            sizes: [vec![obs_dim + act_dim], cfg.critic_hidden.clone(), vec![1]].concat(),
            hidden: cfg.hidden_activation,
            output: Activation::Identity,
        };
        (actor, critic)
    }

    /// Sets both optimizers' learning rates to `scale` times the configured ones (a schedule;
    /// 1 restores them exactly).
    pub fn set_lr_scale(&mut self, scale: f32) {
        self.actor_opt.cfg.lr = self.cfg.actor_adam.lr * scale;
        self.critic_opt.cfg.lr = self.cfg.critic_adam.lr * scale;
    }

    /// Wraps given networks (e.g. from a checkpoint); targets start as copies.
    pub fn from_networks(cfg: DdpgConfig, actor: Mlp, critic: Mlp) -> Self {
        let obs_dim = actor.input_dim();
        let act_dim = actor.output_dim();
        Self {
            actor_opt: Adam::new(cfg.actor_adam, actor.params.len()),
            critic_opt: Adam::new(cfg.critic_adam, critic.params.len()),
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            s: Scratch {
                actor_grads: vec![0.0; actor.params.len()],
                critic_grads: vec![0.0; critic.params.len()],
                ..Default::default()
            },
            actor,
            critic,
            cfg,
            obs_dim,
            act_dim,
        }
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Deterministic action μ(s) for one observation, written to `out`.
    pub fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        crate::nn::kernels::flush_denormals(|| self.actor.forward(obs, 1, &mut self.s.actor));
        out.copy_from_slice(self.s.actor.output());
    }

    /// One DDPG update on `b` (Algorithm 1 lines 26–35), with denormals flushed to zero (they
    /// arise in Adam's second moments and cost a microcode assist per operation).
    pub fn update(&mut self, b: &Batch) -> UpdateStats {
        crate::nn::kernels::flush_denormals(|| self.update_inner(b))
    }

    fn update_inner(&mut self, b: &Batch) -> UpdateStats {
        let (n, od, ad) = (b.len, self.obs_dim, self.act_dim);
        let s = &mut self.s;

        // Line 28, TD target: y_i = r_i + γ (1 − terminated_i) Q'(s_{i+1}, μ'(s_{i+1})).
        // Bootstrapping stops only at a true termination, never at the time limit.
        self.actor_target.forward(&b.next_obs, n, &mut s.actor);
        concat_rows(&mut s.x, &b.next_obs, od, s.actor.output(), ad, n);
        self.critic_target.forward(&s.x, n, &mut s.critic);
        s.y.clear();
        s.y.extend((0..n).map(|i| {
            b.rewards[i] + self.cfg.gamma * (1.0 - b.terminated[i]) * s.critic.output()[i]
        }));

        // Lines 29–30, critic: L = 1/N Σ (y_i − Q(s_i, a_i))², dL/dQ_i = 2 (Q_i − y_i) / N.
        concat_rows(&mut s.x, &b.obs, od, &b.actions, ad, n);
        self.critic.forward(&s.x, n, &mut s.critic);
        let q = s.critic.output();
        let q_mean = q.iter().sum::<f32>() / n as f32;
        let critic_loss = q
            .iter()
            .zip(&s.y)
            .map(|(q, y)| (q - y) * (q - y))
            .sum::<f32>()
            / n as f32;
        s.grad_q.clear();
        s.grad_q
            .extend(q.iter().zip(&s.y).map(|(q, y)| 2.0 * (q - y) / n as f32));
        self.critic
            .backward(&mut s.critic, &s.grad_q, Some(&mut s.critic_grads), None);
        self.critic_opt
            .step(&mut self.critic.params, &s.critic_grads);

        // Lines 31–32, actor: maximise J = 1/N Σ Q(s_i, μ(s_i)), i.e. minimise −J through the
        // (just updated, not stepped here) critic: ∇θ^μ J = 1/N Σ ∇a Q(s, a)|a=μ(s) · ∇θ^μ μ(s).
        self.actor.forward(&b.obs, n, &mut s.actor);
        concat_rows(&mut s.x, &b.obs, od, s.actor.output(), ad, n);
        self.critic.forward(&s.x, n, &mut s.critic);
        let actor_loss = -s.critic.output().iter().sum::<f32>() / n as f32;
        s.grad_q.clear();
        s.grad_q.resize(n, -1.0 / n as f32);
        self.critic
            .backward(&mut s.critic, &s.grad_q, None, Some(&mut s.grad_in));
        s.grad_a.clear();
        for i in 0..n {
            s.grad_a
                .extend_from_slice(&s.grad_in[i * (od + ad) + od..(i + 1) * (od + ad)]);
        }
        self.actor
            .backward(&mut s.actor, &s.grad_a, Some(&mut s.actor_grads), None);
        self.actor_opt.step(&mut self.actor.params, &s.actor_grads);

        // Lines 33–35, targets: θ' ← ρ θ' + (1 − ρ) θ.
        polyak(
            &mut self.critic_target.params,
            &self.critic.params,
            self.cfg.rho,
        );
        polyak(
            &mut self.actor_target.params,
            &self.actor.params,
            self.cfg.rho,
        );

        UpdateStats {
            critic_loss,
            actor_loss,
            q_mean,
        }
    }

    /// Floating-point operations of one update at batch `n` (multiply-adds count two), for
    /// GFLOP/s reports: the GEMMs of every forward and backward pass, bias and activation work
    /// excluded.
    pub fn flops_per_update(&self, n: usize) -> f64 {
        let gemm = |spec: &MlpSpec, weight_grads: bool, input_grad: bool| -> (f64, f64) {
            let mut fwd = 0.0;
            let mut bwd = 0.0;
            for (l, w) in spec.sizes.windows(2).enumerate() {
                let mac = (n * w[0] * w[1]) as f64;
                fwd += 2.0 * mac;
                if weight_grads {
                    bwd += 2.0 * mac;
                }
                if l > 0 || input_grad {
                    bwd += 2.0 * mac;
                }
            }
            (fwd, bwd)
        };
        let (af, _) = gemm(self.actor.spec(), false, false);
        let (cf, _) = gemm(self.critic.spec(), false, false);
        let (_, cb_w) = gemm(self.critic.spec(), true, false);
        let (_, cb_in) = gemm(self.critic.spec(), false, true);
        let (_, ab_w) = gemm(self.actor.spec(), true, false);
        // target actor + target critic, critic fwd+bwd(weights), actor fwd, critic fwd,
        // critic bwd (input only), actor bwd (weights).
        af + cf + (cf + cb_w) + af + cf + cb_in + ab_w
    }
}
