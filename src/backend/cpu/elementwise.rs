use super::{CpuBackend, CpuTensor};
use crate::backend::{expect_same_numel, ElementwiseOps, TensorMeta};
use crate::error::Result;

fn zip(
    op: &'static str,
    be: &CpuBackend,
    a: &CpuTensor,
    b: &CpuTensor,
    f: impl Fn(f32, f32) -> f32,
) -> Result<CpuTensor> {
    expect_same_numel(op, a.shape(), b.shape())?;
    let y = a.read().iter().zip(b.read().iter()).map(|(&x, &z)| f(x, z)).collect();
    Ok(be.tensor(y, a.shape()))
}

fn map(be: &CpuBackend, a: &CpuTensor, f: impl Fn(f32) -> f32) -> CpuTensor {
    be.tensor(a.read().iter().map(|&x| f(x)).collect(), a.shape())
}

impl ElementwiseOps for CpuBackend {
    fn add_scaled(&self, a: &CpuTensor, b: &CpuTensor, s: f32) -> Result<CpuTensor> {
        zip("add_scaled", self, a, b, |x, y| x + s * y)
    }
    fn add_scaled_backward(&self, dy: &CpuTensor, s: f32) -> Result<(CpuTensor, CpuTensor)> {
        Ok((map(self, dy, |g| g), map(self, dy, |g| s * g)))
    }
    fn mul(&self, a: &CpuTensor, b: &CpuTensor) -> Result<CpuTensor> {
        zip("mul", self, a, b, |x, y| x * y)
    }
    fn mul_backward(
        &self,
        a: &CpuTensor,
        b: &CpuTensor,
        dy: &CpuTensor,
    ) -> Result<(CpuTensor, CpuTensor)> {
        expect_same_numel("mul_backward", a.shape(), dy.shape())?;
        Ok((
            zip("mul_backward", self, dy, b, |g, y| g * y)?,
            zip("mul_backward", self, dy, a, |g, x| g * x)?,
        ))
    }
    fn scale(&self, a: &CpuTensor, s: f32) -> Result<CpuTensor> {
        Ok(map(self, a, |x| s * x))
    }
    fn accumulate(&self, y: &CpuTensor, x: &CpuTensor, s: f32) -> Result<()> {
        expect_same_numel("accumulate", y.shape(), x.shape())?;
        let xv = x.read().clone();
        y.write_guard().iter_mut().zip(xv).for_each(|(o, v)| *o += s * v);
        Ok(())
    }
}
