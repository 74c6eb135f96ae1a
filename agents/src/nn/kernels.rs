//! The element-wise loops of the networks and optimizer, compiled once per instruction set and
//! picked at run time (AVX-512, AVX2+FMA, baseline), plus a scope that flushes denormals.
//!
//! Why: the crate is built for baseline x86-64, so without this these loops run 4 lanes wide,
//! and Adam's second-moment estimates drift into denormal range during real training, where
//! `sqrt` takes a microcode assist: `harness bench train` ran at 118 steps/s with 26 % of its
//! time in Adam's `sqrtps`. No operation here is contracted into an FMA (Rust does not fuse
//! without fast-math), so all paths give the same bits.

macro_rules! multiversion {
    ($(#[$m:meta])* pub fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        pub fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
                unsafe fn v4($($arg: $ty),*) { body($($arg),*) }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn v3($($arg: $ty),*) { body($($arg),*) }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports every feature v4 was compiled for.
                    return unsafe { v4($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: as above, for v3.
                    return unsafe { v3($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

/// The scalars of one Adam step.
#[derive(Debug, Clone, Copy)]
pub struct AdamScalars {
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// α / (1 − β₁ᵗ).
    pub step_size: f32,
    /// √(1 − β₂ᵗ).
    pub bc2_sqrt: f32,
    /// ε.
    pub eps: f32,
}

multiversion! {
    /// Adam's update over flat slices (see [`super::adam::Adam::step`]).
    pub fn adam_update(params: &mut [f32], grads: &[f32], m: &mut [f32], v: &mut [f32], k: AdamScalars) {
        let AdamScalars { beta1, beta2, step_size, bc2_sqrt, eps } = k;
        let n = params.len().min(grads.len()).min(m.len()).min(v.len());
        let (params, grads, m, v) = (&mut params[..n], &grads[..n], &mut m[..n], &mut v[..n]);
        for i in 0..n {
            let g = grads[i];
            m[i] = beta1 * m[i] + (1.0 - beta1) * g;
            v[i] = beta2 * v[i] + (1.0 - beta2) * g * g;
            params[i] -= step_size * m[i] / (v[i].sqrt() / bc2_sqrt + eps);
        }
    }
}

multiversion! {
    /// `target ← ρ target + (1 − ρ) online`.
    pub fn polyak_update(target: &mut [f32], online: &[f32], rho: f32) {
        let n = target.len().min(online.len());
        let (target, online) = (&mut target[..n], &online[..n]);
        for i in 0..n {
            target[i] = rho * target[i] + (1.0 - rho) * online[i];
        }
    }
}

multiversion! {
    /// Adds the bias to every row of `y` (`[rows, b.len()]`), then applies ReLU.
    pub fn bias_relu(y: &mut [f32], b: &[f32]) {
        for row in y.chunks_exact_mut(b.len()) {
            for (v, bi) in row.iter_mut().zip(b) {
                *v = (*v + bi).max(0.0);
            }
        }
    }
}

multiversion! {
    /// Adds the bias to every row of `y`.
    pub fn bias_identity(y: &mut [f32], b: &[f32]) {
        for row in y.chunks_exact_mut(b.len()) {
            for (v, bi) in row.iter_mut().zip(b) {
                *v += bi;
            }
        }
    }
}

multiversion! {
    /// `δ ← δ ⊙ [y > 0]` (ReLU derivative through the output `y`).
    pub fn relu_grad(delta: &mut [f32], y: &[f32]) {
        for (d, y) in delta.iter_mut().zip(y) {
            if *y <= 0.0 {
                *d = 0.0;
            }
        }
    }
}

multiversion! {
    /// `out ← Σ_rows x` over `x` `[rows, out.len()]`.
    pub fn column_sums(out: &mut [f32], x: &[f32]) {
        out.fill(0.0);
        for row in x.chunks_exact(out.len()) {
            for (s, v) in out.iter_mut().zip(row) {
                *s += v;
            }
        }
    }
}

/// Runs `f` with denormal inputs and results flushed to zero (x86-64 MXCSR FTZ and DAZ), then
/// restores the previous mode. Elsewhere it just runs `f`.
pub fn flush_denormals<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        let mut old: u32 = 0;
        // SAFETY: stmxcsr/ldmxcsr only read/write the SSE control register and the given
        // 4-byte location; bits 15 (FTZ) and 6 (DAZ) change rounding of denormals only.
        unsafe {
            std::arch::asm!("stmxcsr [{}]", in(reg) &mut old, options(nostack, preserves_flags));
            let new = old | 0x8040;
            std::arch::asm!("ldmxcsr [{}]", in(reg) &new, options(nostack, preserves_flags));
        }
        let r = f();
        // SAFETY: restores the value read above.
        unsafe {
            std::arch::asm!("ldmxcsr [{}]", in(reg) &old, options(nostack, preserves_flags));
        }
        r
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        f()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flush_denormals_flushes_inside_and_restores_outside() {
        let tiny = std::hint::black_box(1e-38f32);
        let inside = flush_denormals(|| std::hint::black_box(tiny) * std::hint::black_box(1e-3f32));
        let outside = std::hint::black_box(tiny) * std::hint::black_box(1e-3f32);
        #[cfg(target_arch = "x86_64")]
        assert_eq!(inside, 0.0);
        assert!(
            outside > 0.0 && outside < f32::MIN_POSITIVE,
            "denormal outside the scope"
        );
    }

    #[test]
    fn kernels_compute_what_their_scalar_definitions_say() {
        let mut y = vec![-1.0, 0.5, 2.0, -3.0];
        bias_relu(&mut y, &[0.5, -1.0]);
        assert_eq!(y, [0.0, 0.0, 2.5, 0.0]);
        let mut s = vec![9.0; 2];
        column_sums(&mut s, &[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s, [4.0, 6.0]);
        let mut d = vec![1.0, 1.0];
        relu_grad(&mut d, &[0.0, 2.0]);
        assert_eq!(d, [0.0, 1.0]);
    }
}
