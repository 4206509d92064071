use super::{CpuBackend, CpuTensor};
use crate::backend::ops::attention::{softmax_dims, AttentionOps, KeyMask};
use crate::backend::{expect_same_numel, TensorMeta};
use crate::error::Result;

impl AttentionOps for CpuBackend {
    fn softmax(
        &self,
        x: &CpuTensor,
        scale: f32,
        mask: Option<KeyMask<'_, CpuTensor>>,
    ) -> Result<CpuTensor> {
        let (rows, l) = softmax_dims(x.shape(), mask.as_ref())?;
        let xv = x.read();
        let mv = mask.as_ref().map(|m| (m.mask.read().clone(), m.rows_per_item));
        let mut y = vec![0f32; xv.len()];
        for r in 0..rows {
            let keep = |k: usize| mv.as_ref().is_none_or(|(m, per)| m[(r / per) * l + k] > 0.5);
            let row = &xv[r * l..(r + 1) * l];
            let max = (0..l)
                .filter(|&k| keep(k))
                .map(|k| scale * row[k])
                .fold(f32::NEG_INFINITY, f32::max);
            if max == f32::NEG_INFINITY {
                continue; // every key masked
            }
            let mut sum = 0.0;
            for k in 0..l {
                if keep(k) {
                    y[r * l + k] = (scale * row[k] - max).exp();
                    sum += y[r * l + k];
                }
            }
            for k in 0..l {
                y[r * l + k] /= sum;
            }
        }
        Ok(self.tensor(y, x.shape()))
    }

    fn softmax_backward(&self, y: &CpuTensor, dy: &CpuTensor, scale: f32) -> Result<CpuTensor> {
        expect_same_numel("softmax_backward", y.shape(), dy.shape())?;
        let (rows, l) = softmax_dims::<CpuTensor>(y.shape(), None)?;
        let (yv, gv) = (y.read(), dy.read());
        let mut dx = vec![0f32; yv.len()];
        for r in 0..rows {
            let dot: f32 = (0..l).map(|k| yv[r * l + k] * gv[r * l + k]).sum();
            for k in 0..l {
                dx[r * l + k] = scale * yv[r * l + k] * (gv[r * l + k] - dot);
            }
        }
        Ok(self.tensor(dx, y.shape()))
    }
}
