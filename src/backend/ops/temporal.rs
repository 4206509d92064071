//! Resampling along time, on x viewed as [outer, T, inner]: average pooling by a factor (the
//! frames past the last whole group are dropped) and nearest-neighbour upsampling by a factor.
//! Each is the other's backward up to a scale: the pool's backward spreads dy/factor over its
//! group, the upsample's backward sums the copies. Both kernels take that scale, so the four
//! calls share two kernels.
use super::super::{TensorMeta, TensorOps};
use super::layout::LayoutOps;
use crate::error::{Error, Result};

pub trait TemporalOps: TensorOps + LayoutOps {
    /// [outer, T, inner] → [outer, T / factor, inner]; y = scale · Σ of each group of `factor`
    /// frames. `scale` = 1/factor is the average.
    fn pool_time(&self, x: &Self::Tensor, factor: usize, scale: f32) -> Result<Self::Tensor>;
    /// [outer, T, inner] → [outer, T · factor, inner]; each frame repeated, times `scale`.
    fn upsample_time(&self, x: &Self::Tensor, factor: usize, scale: f32) -> Result<Self::Tensor>;

    fn avg_pool_time(&self, x: &Self::Tensor, factor: usize) -> Result<Self::Tensor> {
        self.pool_time(x, factor, 1.0 / factor as f32)
    }
    /// Backward of `avg_pool_time` for an input of `frames` frames.
    fn avg_pool_time_backward(
        &self,
        dy: &Self::Tensor,
        factor: usize,
        frames: usize,
    ) -> Result<Self::Tensor> {
        let s = dy.shape().to_vec();
        let up = self.upsample_time(dy, factor, 1.0 / factor as f32)?;
        if s[1] * factor == frames {
            return Ok(up);
        }
        // dropped tail frames get no gradient: pad with zeros along time
        let (outer, inner) = (s[0], s[2]);
        let padded = self.concat_last(
            &self.reshape(&up, &[outer, s[1] * factor * inner])?,
            &self.zeros(&[outer, (frames - s[1] * factor) * inner])?,
        )?;
        self.reshape(&padded, &[outer, frames, inner])
    }
    fn upsample_time_backward(&self, dy: &Self::Tensor, factor: usize) -> Result<Self::Tensor> {
        self.pool_time(dy, factor, 1.0)
    }
}

pub fn time_dims(op: &'static str, x: &[usize], factor: usize) -> Result<(usize, usize, usize)> {
    if x.len() != 3 || factor == 0 {
        return Err(Error::shape(
            op,
            format!("x {x:?} must be [outer, T, inner] and the factor ({factor}) positive"),
        ));
    }
    if op == "pool_time" && x[1] < factor {
        return Err(Error::shape(op, format!("{} frames cannot be pooled by {factor}", x[1])));
    }
    Ok((x[0], x[1], x[2]))
}
