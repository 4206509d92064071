//! Seeded randomness drawn on the device: dropout and the reparameterisation z = μ + σ·ε. The
//! random numbers are a counter-based hash of (seed, element index), so backward regenerates
//! the same mask or ε from the seed instead of storing it, and the CPU reference draws exactly
//! the same uniforms as the GPU.
use super::super::TensorOps;
use crate::error::Result;

/// PCG's output hash (O'Neill), on u32. `wgsl/random.wgsl` has the same function.
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// Uniform in [0, 1) for element `i` of stream `seed`.
pub fn uniform(seed: u32, i: u32) -> f32 {
    (pcg_hash(i ^ pcg_hash(seed)) >> 8) as f32 / 16_777_216.0
}

/// Standard normal for element `i` (Box-Muller on uniforms 2i and 2i + 1).
pub fn normal(seed: u32, i: u32) -> f32 {
    let u1 = uniform(seed, i.wrapping_mul(2)).max(1e-7);
    let u2 = uniform(seed, i.wrapping_mul(2).wrapping_add(1));
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

pub trait RandomOps: TensorOps {
    /// y = x·m/(1 − p) with m = [uniform(seed, i) ≥ p]. Its backward is the same call on dy.
    fn dropout(&self, x: &Self::Tensor, p: f32, seed: u32) -> Result<Self::Tensor>;
    /// z = μ + exp(½·logσ²)·ε, ε = normal(seed, i).
    fn reparameterize(
        &self,
        mu: &Self::Tensor,
        logvar: &Self::Tensor,
        seed: u32,
    ) -> Result<Self::Tensor>;
    /// (dL/dμ, dL/dlogσ²) = (dz, dz·ε·½·exp(½·logσ²)), regenerating ε from the seed.
    fn reparameterize_backward(
        &self,
        logvar: &Self::Tensor,
        dz: &Self::Tensor,
        seed: u32,
    ) -> Result<(Self::Tensor, Self::Tensor)>;
}
