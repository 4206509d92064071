use super::{CpuBackend, CpuTensor};
use crate::backend::ops::random::{normal, uniform};
use crate::backend::{expect_same_numel, RandomOps, TensorMeta};
use crate::error::Result;

impl RandomOps for CpuBackend {
    fn dropout(&self, x: &CpuTensor, p: f32, seed: u32) -> Result<CpuTensor> {
        let keep = 1.0 / (1.0 - p);
        let y = x
            .read()
            .iter()
            .enumerate()
            .map(|(i, &v)| if uniform(seed, i as u32) >= p { v * keep } else { 0.0 })
            .collect();
        Ok(self.tensor(y, x.shape()))
    }
    fn reparameterize(&self, mu: &CpuTensor, logvar: &CpuTensor, seed: u32) -> Result<CpuTensor> {
        expect_same_numel("reparameterize", mu.shape(), logvar.shape())?;
        let z = mu
            .read()
            .iter()
            .zip(logvar.read().iter())
            .enumerate()
            .map(|(i, (&m, &lv))| m + (0.5 * lv).exp() * normal(seed, i as u32))
            .collect();
        Ok(self.tensor(z, mu.shape()))
    }
    fn reparameterize_backward(
        &self,
        logvar: &CpuTensor,
        dz: &CpuTensor,
        seed: u32,
    ) -> Result<(CpuTensor, CpuTensor)> {
        expect_same_numel("reparameterize_backward", logvar.shape(), dz.shape())?;
        let g = dz.read().clone();
        let dlv = logvar
            .read()
            .iter()
            .zip(&g)
            .enumerate()
            .map(|(i, (&lv, &d))| d * normal(seed, i as u32) * 0.5 * (0.5 * lv).exp())
            .collect();
        Ok((self.tensor(g, dz.shape()), self.tensor(dlv, dz.shape())))
    }
}
