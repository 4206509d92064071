use super::{CpuBackend, CpuTensor};
use crate::backend::ops::temporal::time_dims;
use crate::backend::{TemporalOps, TensorMeta};
use crate::error::Result;

impl TemporalOps for CpuBackend {
    fn pool_time(&self, x: &CpuTensor, factor: usize, scale: f32) -> Result<CpuTensor> {
        let (outer, t, inner) = time_dims("pool_time", x.shape(), factor)?;
        let to = t / factor;
        let xv = x.read();
        let mut y = vec![0f32; outer * to * inner];
        for o in 0..outer {
            for f in 0..to {
                for i in 0..inner {
                    let s: f32 =
                        (0..factor).map(|q| xv[(o * t + f * factor + q) * inner + i]).sum();
                    y[(o * to + f) * inner + i] = s * scale;
                }
            }
        }
        Ok(self.tensor(y, &[outer, to, inner]))
    }

    fn upsample_time(&self, x: &CpuTensor, factor: usize, scale: f32) -> Result<CpuTensor> {
        let (outer, t, inner) = time_dims("upsample_time", x.shape(), factor)?;
        let xv = x.read();
        let mut y = vec![0f32; outer * t * factor * inner];
        for o in 0..outer {
            for f in 0..t * factor {
                for i in 0..inner {
                    y[(o * t * factor + f) * inner + i] =
                        xv[(o * t + f / factor) * inner + i] * scale;
                }
            }
        }
        Ok(self.tensor(y, &[outer, t * factor, inner]))
    }
}
