use super::{CpuBackend, CpuTensor};
use crate::backend::{expect_same_numel, AdamWHyper, OptimOps, TensorMeta};
use crate::error::Result;

impl OptimOps for CpuBackend {
    fn adamw_step(
        &self,
        p: &CpuTensor,
        g: &CpuTensor,
        m: &CpuTensor,
        v: &CpuTensor,
        h: &AdamWHyper,
    ) -> Result<()> {
        for t in [g, m, v] {
            expect_same_numel("adamw_step", p.shape(), t.shape())?;
        }
        let gv: Vec<f32> = g.read().iter().map(|x| x * h.grad_scale).collect();
        let (mut pv, mut mv, mut vv) = (p.write_guard(), m.write_guard(), v.write_guard());
        let step = h.lr / h.bias_correction1;
        let sqrt_bc2 = h.bias_correction2.sqrt();
        for i in 0..gv.len() {
            pv[i] *= 1.0 - h.lr * h.weight_decay;
            mv[i] = h.beta1 * mv[i] + (1.0 - h.beta1) * gv[i];
            vv[i] = h.beta2 * vv[i] + (1.0 - h.beta2) * gv[i] * gv[i];
            pv[i] -= step * mv[i] / (vv[i].sqrt() / sqrt_bc2 + h.eps);
        }
        Ok(())
    }

    fn clip_grad_norm(&self, grads: &[&CpuTensor], max_norm: f32) -> Result<CpuTensor> {
        let total: f32 = grads.iter().map(|g| g.read().iter().map(|x| x * x).sum::<f32>()).sum();
        let norm = total.sqrt();
        let coef = (max_norm / (norm + 1e-6)).min(1.0);
        for g in grads {
            g.write_guard().iter_mut().for_each(|x| *x *= coef);
        }
        Ok(self.tensor(vec![norm, coef], &[2]))
    }
}
