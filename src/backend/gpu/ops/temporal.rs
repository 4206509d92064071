//! Launcher for wgsl/temporal.wgsl.
use super::super::{GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::temporal::time_dims;
use crate::backend::{TemporalOps, TensorMeta};
use crate::error::Result;

super::uniform!(TemporalParams mirrors "temporal"::"Params" { outer: u32, frames_in: u32, inner: u32, factor: u32, scale: f32, _pad0: u32, _pad1: u32, _pad2: u32 });

impl GpuBackend {
    fn resample_time(
        &self,
        entry: &'static str,
        x: &GpuTensor,
        factor: usize,
        scale: f32,
        frames_out: usize,
    ) -> Result<GpuTensor> {
        let (outer, t, inner) = time_dims(entry, x.shape(), factor)?;
        let y = self.empty(&[outer, frames_out, inner], entry)?;
        let p = TemporalParams {
            outer: outer as u32,
            frames_in: t as u32,
            inner: inner as u32,
            factor: factor as u32,
            scale,
            ..Default::default()
        };
        self.launch(
            &KernelId::new("temporal", entry),
            &p,
            &[(1, x.buffer()), (2, y.buffer())],
            self.grid_elementwise(y.numel()),
        )?;
        Ok(y)
    }
}

impl TemporalOps for GpuBackend {
    fn pool_time(&self, x: &GpuTensor, factor: usize, scale: f32) -> Result<GpuTensor> {
        let (_, t, _) = time_dims("pool_time", x.shape(), factor)?;
        self.resample_time("pool_time", x, factor, scale, t / factor)
    }
    fn upsample_time(&self, x: &GpuTensor, factor: usize, scale: f32) -> Result<GpuTensor> {
        let (_, t, _) = time_dims("upsample_time", x.shape(), factor)?;
        self.resample_time("upsample_time", x, factor, scale, t * factor)
    }
}
