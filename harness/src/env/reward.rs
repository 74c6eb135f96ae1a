//! The paper's rewards (§2.3.4) and termination, batched. These functions are the only place
//! rewards are computed: `step` calls them on a batch of one, HER relabelling on a batch of 256.
//!
//! Info columns (per transition, measured after the action): see [`INFO_NAMES`].

use crate::config::{RewardConfig, RewardKind, TerminationConfig};

/// Names of the info columns, in order.
pub const INFO_NAMES: [&str; 6] = [
    "d_obs",
    "contact",
    "start_x",
    "start_y",
    "start_z",
    "obstacle_approach",
];
/// Column of `d_obs` (m).
pub const INFO_D_OBS: usize = 0;
/// Column of the contact flag `c` (0 or 1).
pub const INFO_CONTACT: usize = 1;
/// First of the three columns holding the episode's start TCP position (m).
pub const INFO_START: usize = 2;
/// Column of the nearest obstacle's own approach speed towards the TCP (m/s, positive closing
/// in; 0 for a standing obstacle whatever the arm does).
pub const INFO_APPROACH: usize = 5;
/// Number of info columns.
pub const INFO_DIM: usize = INFO_NAMES.len();

#[inline]
fn dist3(a: &[f32], b: &[f32]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    (dx * dx + dy * dy + dz * dz).sqrt()
}

/// Distance of `a` from the line through `s` and `g` (m): `‖(g − s) × (s − a)‖ / ‖g − s‖`
/// (the paper's `d_tr`); `‖a − s‖` when start and goal coincide.
#[inline]
pub fn d_tr(s: &[f32], g: &[f32], a: &[f32]) -> f32 {
    let u = [g[0] - s[0], g[1] - s[1], g[2] - s[2]];
    let v = [s[0] - a[0], s[1] - a[1], s[2] - a[2]];
    let c = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let nu = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    if nu < 1e-9 {
        return (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    }
    (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() / nu
}

/// `R_obs` of the paper: 0 beyond `d_robs`, else `clip(log(d_obs + ε) · w_obs, −∞, 0)`, with
/// `d_obs` first reduced by the distance an approaching obstacle closes in `approach_lead_s`
/// (`approach_mps`, m/s; 0 with the paper's look-ahead of 0), floored at 0.
#[inline]
pub fn r_obs(cfg: &RewardConfig, d_obs: f32, approach_mps: f32) -> f32 {
    let d_obs = if cfg.approach_lead_s > 0.0 {
        (d_obs - cfg.approach_lead_s as f32 * approach_mps.max(0.0)).max(0.0)
    } else {
        d_obs // the paper's R_obs exactly, whatever the info column holds
    };
    if d_obs > cfg.d_robs_m as f32 {
        0.0
    } else {
        ((d_obs + cfg.log_eps_m as f32).ln() * cfg.w_obs as f32).min(0.0)
    }
}

/// Rewards for a batch: `achieved`, `desired` are `[B,3]`, `info` is `[B, INFO_DIM]`.
pub fn compute_reward(
    cfg: &RewardConfig,
    achieved: &[f32],
    desired: &[f32],
    info: &[f32],
    out: &mut [f32],
) {
    for (b, r) in out.iter_mut().enumerate() {
        let a = &achieved[3 * b..3 * b + 3];
        let g = &desired[3 * b..3 * b + 3];
        let inf = &info[INFO_DIM * b..INFO_DIM * b + INFO_DIM];
        let mut v = -dist3(a, g);
        let line = || -(cfg.w_dtr as f32) * d_tr(&inf[INFO_START..INFO_START + 3], g, a);
        v += match cfg.kind {
            RewardKind::Dobs => r_obs(cfg, inf[INFO_D_OBS], inf[INFO_APPROACH]),
            RewardKind::Dtr => line(),
            RewardKind::Combined => r_obs(cfg, inf[INFO_D_OBS], inf[INFO_APPROACH]) + line(),
        };
        v -= cfg.w_contact as f32 * inf[INFO_CONTACT];
        *r = v;
    }
}

/// Termination for a batch (same layout as [`compute_reward`]).
pub fn compute_terminated(
    cfg: &TerminationConfig,
    achieved: &[f32],
    desired: &[f32],
    info: &[f32],
    out: &mut [bool],
) {
    for (b, t) in out.iter_mut().enumerate() {
        let a = &achieved[3 * b..3 * b + 3];
        let g = &desired[3 * b..3 * b + 3];
        let success = cfg.success_m.is_some_and(|s| dist3(a, g) < s as f32);
        let contact = cfg.on_contact && info[INFO_DIM * b + INFO_CONTACT] > 0.5;
        *t = success || contact;
    }
}
