use super::{CpuBackend, CpuTensor};
use crate::backend::ops::loss::{BCE_EPS, BCE_LOG_CLAMP};
use crate::backend::{expect_same_numel, LossOps, TensorMeta};
use crate::error::Result;

fn elementwise_mean(
    op: &'static str,
    p: &CpuTensor,
    t: &CpuTensor,
    f: impl Fn(f32, f32) -> f32,
) -> Result<f32> {
    let n = expect_same_numel(op, p.shape(), t.shape())?;
    Ok(p.read().iter().zip(t.read().iter()).map(|(&a, &b)| f(a, b)).sum::<f32>() / n as f32)
}

fn elementwise_grad(
    be: &CpuBackend,
    op: &'static str,
    p: &CpuTensor,
    t: &CpuTensor,
    f: impl Fn(f32, f32) -> f32,
) -> Result<CpuTensor> {
    expect_same_numel(op, p.shape(), t.shape())?;
    Ok(be.tensor(p.read().iter().zip(t.read().iter()).map(|(&a, &b)| f(a, b)).collect(), p.shape()))
}

impl LossOps for CpuBackend {
    fn mse(&self, p: &CpuTensor, t: &CpuTensor) -> Result<CpuTensor> {
        Ok(self.tensor(vec![elementwise_mean("mse", p, t, |a, b| (a - b) * (a - b))?], &[1]))
    }
    fn mse_backward(&self, p: &CpuTensor, t: &CpuTensor, weight: f32) -> Result<CpuTensor> {
        let s = weight * 2.0 / p.numel() as f32;
        elementwise_grad(self, "mse_backward", p, t, |a, b| s * (a - b))
    }
    fn bce(&self, p: &CpuTensor, t: &CpuTensor) -> Result<CpuTensor> {
        let l = elementwise_mean("bce", p, t, |p, t| {
            -(t * p.ln().max(BCE_LOG_CLAMP) + (1.0 - t) * (1.0 - p).ln().max(BCE_LOG_CLAMP))
        })?;
        Ok(self.tensor(vec![l], &[1]))
    }
    fn bce_backward(&self, p: &CpuTensor, t: &CpuTensor, weight: f32) -> Result<CpuTensor> {
        let s = weight / p.numel() as f32;
        elementwise_grad(self, "bce_backward", p, t, |p, t| {
            s * (p - t) / (p * (1.0 - p)).max(BCE_EPS)
        })
    }
    fn l1(&self, p: &CpuTensor, t: &CpuTensor) -> Result<CpuTensor> {
        Ok(self.tensor(vec![elementwise_mean("l1", p, t, |a, b| (a - b).abs())?], &[1]))
    }
    fn l1_backward(&self, p: &CpuTensor, t: &CpuTensor, weight: f32) -> Result<CpuTensor> {
        let s = weight / p.numel() as f32;
        elementwise_grad(self, "l1_backward", p, t, |a, b| {
            if a > b {
                s
            } else if a < b {
                -s
            } else {
                0.0
            }
        })
    }
    fn smooth_l1(&self, p: &CpuTensor, t: &CpuTensor) -> Result<CpuTensor> {
        let f = |a: f32, b: f32| {
            let d = (a - b).abs();
            if d < 1.0 {
                0.5 * d * d
            } else {
                d - 0.5
            }
        };
        Ok(self.tensor(vec![elementwise_mean("smooth_l1", p, t, f)?], &[1]))
    }
    fn smooth_l1_backward(&self, p: &CpuTensor, t: &CpuTensor, weight: f32) -> Result<CpuTensor> {
        let s = weight / p.numel() as f32;
        elementwise_grad(self, "smooth_l1_backward", p, t, |a, b| s * (a - b).clamp(-1.0, 1.0))
    }
    fn kl_normal(&self, mu: &CpuTensor, logvar: &CpuTensor) -> Result<CpuTensor> {
        Ok(self.tensor(
            vec![elementwise_mean("kl_normal", mu, logvar, |m, lv| {
                -0.5 * (1.0 + lv - m * m - lv.exp())
            })?],
            &[1],
        ))
    }
    fn kl_normal_backward(
        &self,
        mu: &CpuTensor,
        logvar: &CpuTensor,
        weight: f32,
    ) -> Result<(CpuTensor, CpuTensor)> {
        let s = weight / mu.numel() as f32;
        Ok((
            elementwise_grad(self, "kl_normal_backward", mu, logvar, |m, _| s * m)?,
            elementwise_grad(self, "kl_normal_backward", mu, logvar, |_, lv| {
                s * 0.5 * (lv.exp() - 1.0)
            })?,
        ))
    }
}
