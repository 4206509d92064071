//! Launcher for wgsl/random.wgsl.
use super::super::{GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::{expect_same_numel, RandomOps, TensorMeta};
use crate::error::{Error, Result};

super::uniform!(RandomParams mirrors "random"::"Params" { n: u32, seed: u32, p: f32, _pad: u32 });

impl RandomOps for GpuBackend {
    fn dropout(&self, x: &GpuTensor, p: f32, seed: u32) -> Result<GpuTensor> {
        if !(0.0..1.0).contains(&p) {
            return Err(Error::Invalid(format!("dropout probability {p} is not in [0, 1)")));
        }
        let n = x.numel();
        let y = self.empty(x.shape(), "dropout output")?;
        self.launch(
            &KernelId::new("random", "dropout"),
            &RandomParams { n: n as u32, seed, p, _pad: 0 },
            &[(1, x.buffer()), (3, y.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok(y)
    }
    fn reparameterize(&self, mu: &GpuTensor, logvar: &GpuTensor, seed: u32) -> Result<GpuTensor> {
        let n = expect_same_numel("reparameterize", mu.shape(), logvar.shape())?;
        let z = self.empty(mu.shape(), "reparameterize output")?;
        self.launch(
            &KernelId::new("random", "reparameterize"),
            &RandomParams { n: n as u32, seed, ..Default::default() },
            &[(1, mu.buffer()), (2, logvar.buffer()), (3, z.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok(z)
    }
    fn reparameterize_backward(
        &self,
        logvar: &GpuTensor,
        dz: &GpuTensor,
        seed: u32,
    ) -> Result<(GpuTensor, GpuTensor)> {
        let n = expect_same_numel("reparameterize_backward", logvar.shape(), dz.shape())?;
        let (dmu, dlv) = (self.empty(dz.shape(), "dmu")?, self.empty(dz.shape(), "dlogvar")?);
        self.launch(
            &KernelId::new("random", "reparameterize_backward"),
            &RandomParams { n: n as u32, seed, ..Default::default() },
            &[(1, dz.buffer()), (2, logvar.buffer()), (3, dmu.buffer()), (4, dlv.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok((dmu, dlv))
    }
}
