//! Positional embeddings added to [B, T, D] sequences: learned (a [T, D] parameter) or the
//! sinusoidal table of Vaswani et al. (sin on even, cos on odd dimensions, base 10000). Both
//! are an `add_broadcast` on the device; only the learned one has a gradient.
use super::param::{Param, ParamSet};
use crate::backend::{Backend, TensorMeta};
use crate::error::{Error, Result};
use crate::rng::Rng;

pub enum PositionalEmbedding<B: Backend> {
    Learned(Param<B>),
    Sinusoidal(B::Tensor),
}

/// The sinusoidal table [T, D].
pub fn sinusoidal_table(t: usize, d: usize) -> Vec<f32> {
    let mut table = vec![0f32; t * d];
    for pos in 0..t {
        for i in 0..d {
            let rate = 1.0 / 10000f64.powf((2 * (i / 2)) as f64 / d as f64);
            let a = pos as f64 * rate;
            table[pos * d + i] = if i % 2 == 0 { a.sin() } else { a.cos() } as f32;
        }
    }
    table
}

impl<B: Backend> PositionalEmbedding<B> {
    /// Learned, initialised N(0, 0.02²) as in BERT/MLD-style transformers.
    pub fn learned(be: &B, name: &str, t: usize, d: usize, rng: &mut Rng) -> Result<Self> {
        Ok(PositionalEmbedding::Learned(Param::from_vec(
            be,
            format!("{name}.table"),
            &rng.vec_normal(t * d, 0.02),
            &[t, d],
        )?))
    }

    pub fn sinusoidal(be: &B, t: usize, d: usize) -> Result<Self> {
        Ok(PositionalEmbedding::Sinusoidal(be.from_slice(&sinusoidal_table(t, d), &[t, d])?))
    }

    fn table(&self) -> &B::Tensor {
        match self {
            PositionalEmbedding::Learned(p) => &p.value,
            PositionalEmbedding::Sinusoidal(t) => t,
        }
    }

    /// x [B, T, D] + table[:T]; T must equal the table's length.
    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<B::Tensor> {
        let (s, ts) = (x.shape(), self.table().shape());
        if s.len() != 3 || s[1..] != ts[..] {
            return Err(Error::shape(
                "positional embedding",
                format!("input {s:?} does not match the table {ts:?}"),
            ));
        }
        let flat = be.reshape(x, &[s[0], s[1] * s[2]])?;
        let table = be.reshape(self.table(), &[s[1] * s[2]])?;
        be.reshape(&be.add_broadcast(&flat, &table)?, s)
    }

    /// dL/dx = dy; a learned table also gets Σ_batch dy added to its gradient.
    pub fn backward(&self, be: &B, dy: &B::Tensor) -> Result<B::Tensor> {
        if let PositionalEmbedding::Learned(p) = self {
            if p.is_frozen() {
                return Ok(dy.clone());
            }
            let s = dy.shape();
            let grad = be.reshape(&p.grad, &[s[1] * s[2]])?;
            be.sum_outer_inner(dy, s[0], s[1] * s[2], 1, &grad, true)?;
        }
        Ok(dy.clone())
    }
}

impl<B: Backend> ParamSet<B> for PositionalEmbedding<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        if let PositionalEmbedding::Learned(p) = self {
            f(p);
        }
    }
}
