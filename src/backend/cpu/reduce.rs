use super::{CpuBackend, CpuTensor};
use crate::backend::{expect_shape, ReduceOps, TensorMeta};
use crate::error::{Error, Result};

impl ReduceOps for CpuBackend {
    fn sum(&self, x: &CpuTensor) -> Result<CpuTensor> {
        Ok(self.tensor(vec![x.read().iter().sum()], &[1]))
    }
    fn mean(&self, x: &CpuTensor) -> Result<CpuTensor> {
        let n = x.numel().max(1) as f32;
        Ok(self.tensor(vec![x.read().iter().sum::<f32>() / n], &[1]))
    }
    fn broadcast_scalar(&self, dy: &CpuTensor, shape: &[usize], s: f32) -> Result<CpuTensor> {
        expect_shape("broadcast_scalar", "dy", dy.shape(), &[1])?;
        let v = s * dy.read()[0];
        Ok(self.tensor(vec![v; shape.iter().product()], shape))
    }
    fn sum_outer_inner(
        &self,
        x: &CpuTensor,
        outer: usize,
        mid: usize,
        inner: usize,
        out: &CpuTensor,
        accumulate: bool,
    ) -> Result<()> {
        if outer * mid * inner != x.numel() {
            return Err(Error::shape(
                "sum_outer_inner",
                format!("x {:?} viewed as [{outer}, {mid}, {inner}]", x.shape()),
            ));
        }
        expect_shape("sum_outer_inner", "out", out.shape(), &[mid])?;
        let xv = x.read();
        let mut ov = out.write_guard();
        for m in 0..mid {
            let mut acc = 0.0f32;
            for o in 0..outer {
                for i in 0..inner {
                    acc += xv[(o * mid + m) * inner + i];
                }
            }
            ov[m] = if accumulate { ov[m] + acc } else { acc };
        }
        Ok(())
    }
}
