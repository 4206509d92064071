//! Launcher for wgsl/loss.wgsl; the mean of the terms is a reduction.
use super::super::{GpuBackend, GpuTensor};
use super::reduce::sum_all_into;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::{expect_same_numel, LossOps};
use crate::error::Result;

super::uniform!(LossParams mirrors "loss"::"Params" { n: u32, s: f32, _pad0: u32, _pad1: u32 });

fn terms_mean(
    be: &GpuBackend,
    op: &'static str,
    entry: &'static str,
    p: &GpuTensor,
    t: &GpuTensor,
) -> Result<GpuTensor> {
    let n = expect_same_numel(op, &p.shape, &t.shape)?;
    let terms = be.empty(&p.shape, "loss terms")?;
    be.launch(
        &KernelId::new("loss", entry),
        &LossParams { n: n as u32, ..Default::default() },
        &[(1, p.buffer()), (2, t.buffer()), (3, terms.buffer())],
        be.grid_elementwise(n),
    )?;
    let out = be.empty(&[1], "loss")?;
    sum_all_into(be, &terms, &out, 1.0 / n as f32, 0)?;
    Ok(out)
}

fn grad(
    be: &GpuBackend,
    op: &'static str,
    entry: &'static str,
    p: &GpuTensor,
    t: &GpuTensor,
    s_per_n: f32,
) -> Result<GpuTensor> {
    let n = expect_same_numel(op, &p.shape, &t.shape)?;
    let g = be.empty(&p.shape, "loss gradient")?;
    let s = s_per_n / n as f32;
    be.launch(
        &KernelId::new("loss", entry),
        &LossParams { n: n as u32, s, ..Default::default() },
        &[(1, p.buffer()), (2, t.buffer()), (3, g.buffer())],
        be.grid_elementwise(n),
    )?;
    Ok(g)
}

impl LossOps for GpuBackend {
    fn mse(&self, p: &GpuTensor, t: &GpuTensor) -> Result<GpuTensor> {
        terms_mean(self, "mse", "mse_terms", p, t)
    }
    fn mse_backward(&self, p: &GpuTensor, t: &GpuTensor, weight: f32) -> Result<GpuTensor> {
        grad(self, "mse_backward", "mse_backward", p, t, 2.0 * weight)
    }
    fn bce(&self, p: &GpuTensor, t: &GpuTensor) -> Result<GpuTensor> {
        terms_mean(self, "bce", "bce_terms", p, t)
    }
    fn bce_backward(&self, p: &GpuTensor, t: &GpuTensor, weight: f32) -> Result<GpuTensor> {
        grad(self, "bce_backward", "bce_backward", p, t, weight)
    }
    fn l1(&self, p: &GpuTensor, t: &GpuTensor) -> Result<GpuTensor> {
        terms_mean(self, "l1", "l1_terms", p, t)
    }
    fn l1_backward(&self, p: &GpuTensor, t: &GpuTensor, weight: f32) -> Result<GpuTensor> {
        grad(self, "l1_backward", "l1_backward", p, t, weight)
    }
    fn smooth_l1(&self, p: &GpuTensor, t: &GpuTensor) -> Result<GpuTensor> {
        terms_mean(self, "smooth_l1", "smooth_l1_terms", p, t)
    }
    fn smooth_l1_backward(&self, p: &GpuTensor, t: &GpuTensor, weight: f32) -> Result<GpuTensor> {
        grad(self, "smooth_l1_backward", "smooth_l1_backward", p, t, weight)
    }
    fn kl_normal(&self, mu: &GpuTensor, logvar: &GpuTensor) -> Result<GpuTensor> {
        terms_mean(self, "kl_normal", "kl_normal_terms", mu, logvar)
    }
    fn kl_normal_backward(
        &self,
        mu: &GpuTensor,
        logvar: &GpuTensor,
        weight: f32,
    ) -> Result<(GpuTensor, GpuTensor)> {
        let n = expect_same_numel("kl_normal_backward", &mu.shape, &logvar.shape)?;
        let (dmu, dlv) = (self.empty(&mu.shape, "kl dmu")?, self.empty(&mu.shape, "kl dlogvar")?);
        let s = weight / n as f32;
        self.launch(
            &KernelId::new("loss", "kl_normal_backward"),
            &LossParams { n: n as u32, s, ..Default::default() },
            &[(1, mu.buffer()), (2, logvar.buffer()), (3, dmu.buffer()), (4, dlv.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok((dmu, dlv))
    }
}
