//! Launchers for wgsl/optim.wgsl (AdamW) and the clipping kernels of wgsl/reduce.wgsl.
use super::super::{GpuBackend, GpuTensor};
use super::reduce::{sum_all_into, FLAG_ACCUMULATE, FLAG_SQUARE};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::{expect_same_numel, AdamWHyper, OptimOps, TensorMeta, TensorOps};
use crate::error::Result;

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
        let params = [
            n as u32,
            h.lr.to_bits(),
            h.beta1.to_bits(),
            h.beta2.to_bits(),
            h.eps.to_bits(),
            h.weight_decay.to_bits(),
            h.bias_correction1.to_bits(),
            h.bias_correction2.to_bits(),
        ];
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
        let p = [0, 0, 0, 0, 0, 0, max_norm.to_bits(), 0];
        self.launch(
            &KernelId::new("reduce", "clip_coefficient"),
            &p,
            &[(1, total.buffer()), (2, norm_coef.buffer())],
            [1, 1, 1],
        )?;
        for g in grads {
            let n = g.numel();
            let p = [0, 0, 0, 0, n as u32, 0, 0, 0];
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
