//! Launchers for wgsl/optim.wgsl (AdamW) and the clipping kernels of wgsl/reduce.wgsl.
use super::super::{GpuBackend, GpuTensor};
use super::reduce::{sum_all_into, FLAG_ACCUMULATE, FLAG_SQUARE};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::{expect_same_numel, AdamWHyper, OptimOps, TensorMeta, TensorOps};
use crate::error::Result;

use super::reduce::ReduceParams;

super::uniform!(OptimParams mirrors "optim"::"Params" {
    n: u32, lr: f32, beta1: f32, beta2: f32, eps: f32, weight_decay: f32,
    /// 1 − β1^t
    bias_correction1: f32,
    /// 1 − β2^t
    bias_correction2: f32,
    grad_scale: f32,
});

impl OptimOps for GpuBackend {
    fn adamw_step(
        &self,
        p: &GpuTensor,
        g: &GpuTensor,
        m: &GpuTensor,
        v: &GpuTensor,
        h: &AdamWHyper,
    ) -> Result<()> {
        let n = p.numel();
        for t in [g, m, v] {
            expect_same_numel("adamw_step", p.shape(), t.shape())?;
        }
        let params = OptimParams {
            n: n as u32,
            lr: h.lr,
            beta1: h.beta1,
            beta2: h.beta2,
            eps: h.eps,
            weight_decay: h.weight_decay,
            bias_correction1: h.bias_correction1,
            bias_correction2: h.bias_correction2,
            grad_scale: h.grad_scale,
        };
        self.launch(
            &KernelId::new("optim", "adamw_step"),
            &params,
            &[(1, g.buffer()), (2, p.buffer()), (3, m.buffer()), (4, v.buffer())],
            self.grid_elementwise(n),
        )
    }

    fn clip_grad_norm(&self, grads: &[&GpuTensor], max_norm: f32) -> Result<GpuTensor> {
        let total = self.zeros(&[1])?;
        for g in grads {
            sum_all_into(self, g, &total, 1.0, FLAG_SQUARE | FLAG_ACCUMULATE)?;
        }
        let norm_coef = self.empty(&[2], "clip coefficient")?;
        let p = ReduceParams { s: max_norm, ..Default::default() };
        self.launch(
            &KernelId::new("reduce", "clip_coefficient"),
            &p,
            &[(1, total.buffer()), (2, norm_coef.buffer())],
            [1, 1, 1],
        )?;
        for g in grads {
            let n = g.numel();
            let p = ReduceParams { n: n as u32, ..Default::default() };
            self.launch(
                &KernelId::new("reduce", "scale_by_coefficient"),
                &p,
                &[(1, norm_coef.buffer()), (2, g.buffer())],
                self.grid_elementwise(n),
            )?;
        }
        Ok(norm_coef)
    }
}
