//! Launcher for wgsl/norm.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::norm::layer_norm_dims;
use crate::backend::{expect_shape, NormOps, TensorMeta};
use crate::error::Result;

/// The kernel `entry` of wgsl/norm.wgsl, in its four-column form where d is a multiple of 4,
/// with the invocations it needs for `items` rows or columns.
fn norm_kernel(entry: &'static str, d: usize, items: usize, per_column: bool) -> (KernelId, [u32; 3]) {
    if d.is_multiple_of(4) {
        let entry4 = match entry {
            "layer_norm_forward" => "layer_norm_forward4",
            "layer_norm_backward_input" => "layer_norm_backward_input4",
            _ => "layer_norm_backward_params4",
        };
        (KernelId::new("norm", entry4), grid_1d(if per_column { items / 4 } else { items }, 64))
    } else {
        (KernelId::new("norm", entry), grid_1d(items, 64))
    }
}

impl NormOps for GpuBackend {
    fn layer_norm(&self, x: &GpuTensor, gamma: &GpuTensor, beta: &GpuTensor, eps: f32) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        let (rows, d) = layer_norm_dims("layer_norm", x.shape(), gamma.shape(), beta.shape())?;
        let y = self.empty(x.shape(), "layer_norm output")?;
        let (mean, rstd) = (self.empty(&[rows], "layer_norm mean")?, self.empty(&[rows], "layer_norm rstd")?);
        let p = [rows as u32, d as u32, eps.to_bits(), 0];
        let (id, grid) = norm_kernel("layer_norm_forward", d, rows, false);
        self.launch(&id, &p, &[(1, x.buffer()), (2, gamma.buffer()), (3, beta.buffer()), (4, y.buffer()), (5, mean.buffer()), (6, rstd.buffer())], grid)?;
        Ok((y, mean, rstd))
    }

    fn layer_norm_backward(&self, x: &GpuTensor, gamma: &GpuTensor, mean: &GpuTensor, rstd: &GpuTensor, dy: &GpuTensor, dgamma: &GpuTensor, dbeta: &GpuTensor) -> Result<GpuTensor> {
        let (rows, d) = layer_norm_dims("layer_norm_backward", x.shape(), gamma.shape(), dgamma.shape())?;
        expect_shape("layer_norm_backward", "dy", dy.shape(), x.shape())?;
        expect_shape("layer_norm_backward", "mean", mean.shape(), &[rows])?;
        expect_shape("layer_norm_backward", "dbeta", dbeta.shape(), &[d])?;
        let p = [rows as u32, d as u32, 0, 0];
        let dx = self.empty(x.shape(), "layer_norm dx")?;
        let (id, grid) = norm_kernel("layer_norm_backward_input", d, rows, false);
        self.launch(&id, &p, &[(1, x.buffer()), (2, gamma.buffer()), (3, dy.buffer()), (4, dx.buffer()), (5, mean.buffer()), (6, rstd.buffer())], grid)?;
        let (id, grid) = norm_kernel("layer_norm_backward_params", d, d, true);
        self.launch(&id, &p, &[(1, x.buffer()), (3, dy.buffer()), (5, mean.buffer()), (6, rstd.buffer()), (7, dgamma.buffer()), (8, dbeta.buffer())], grid)?;
        Ok(dx)
    }

    fn instance_norm(&self, x: &GpuTensor, eps: f32) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        super::instance_norm::instance_norm(self, x, eps)
    }
    fn instance_norm_backward(&self, x: &GpuTensor, mean: &GpuTensor, rstd: &GpuTensor, dy: &GpuTensor) -> Result<GpuTensor> {
        super::instance_norm::instance_norm_backward(self, x, mean, rstd, dy)
    }
    fn adain(&self, xhat: &GpuTensor, gamma: &GpuTensor, beta: &GpuTensor) -> Result<GpuTensor> {
        super::instance_norm::adain(self, xhat, gamma, beta)
    }
    fn adain_backward(&self, xhat: &GpuTensor, gamma: &GpuTensor, dy: &GpuTensor) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        super::instance_norm::adain_backward(self, xhat, gamma, dy)
    }
}
