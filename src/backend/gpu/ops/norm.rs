//! Launcher for wgsl/norm.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use super::vec4_rows_entry;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::norm::{add_then_layer_norm, layer_norm_dims};
use crate::backend::{expect_shape, NormOps, TensorMeta};
use crate::error::Result;

super::uniform!(NormParams mirrors "norm"::"Params" { rows: u32, d: u32, eps: f32, _pad: u32 });

/// Launches a layer-norm forward entry on `x` [rows, d] with any `extra` bindings (the residual
/// and the sum of `add_layer_norm_forward4`): (y, mean, rstd).
#[allow(clippy::too_many_arguments)]
fn layer_norm_forward(
    be: &GpuBackend,
    entry: &'static str,
    x: &GpuTensor,
    gamma: &GpuTensor,
    beta: &GpuTensor,
    eps: f32,
    (rows, d): (usize, usize),
    extra: &[(u32, &wgpu::Buffer)],
) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
    let y = be.empty(x.shape(), "layer_norm output")?;
    let (mean, rstd) =
        (be.empty(&[rows], "layer_norm mean")?, be.empty(&[rows], "layer_norm rstd")?);
    let p = NormParams { rows: rows as u32, d: d as u32, eps, _pad: 0 };
    let mut bindings = vec![
        (1, x.buffer()),
        (2, gamma.buffer()),
        (3, beta.buffer()),
        (4, y.buffer()),
        (5, mean.buffer()),
        (6, rstd.buffer()),
    ];
    bindings.extend_from_slice(extra);
    be.launch(&KernelId::new("norm", entry), &p, &bindings, grid_1d(rows, 64))?;
    Ok((y, mean, rstd))
}

impl NormOps for GpuBackend {
    fn layer_norm(
        &self,
        x: &GpuTensor,
        gamma: &GpuTensor,
        beta: &GpuTensor,
        eps: f32,
    ) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        let dims = layer_norm_dims("layer_norm", x.shape(), gamma.shape(), beta.shape())?;
        let (entry, _) = vec4_rows_entry("layer_norm_forward", "layer_norm_forward4", dims.1);
        layer_norm_forward(self, entry, x, gamma, beta, eps, dims, &[])
    }

    fn add_layer_norm(
        &self,
        a: &GpuTensor,
        r: &GpuTensor,
        gamma: &GpuTensor,
        beta: &GpuTensor,
        eps: f32,
    ) -> Result<(GpuTensor, GpuTensor, GpuTensor, GpuTensor)> {
        let dims = layer_norm_dims("add_layer_norm", a.shape(), gamma.shape(), beta.shape())?;
        expect_shape("add_layer_norm", "residual", r.shape(), a.shape())?;
        if !dims.1.is_multiple_of(4) {
            return add_then_layer_norm(self, a, r, gamma, beta, eps);
        }
        let sum = self.empty(a.shape(), "add_layer_norm sum")?;
        let extra = [(9, r.buffer()), (10, sum.buffer())];
        let (y, mean, rstd) =
            layer_norm_forward(self, "add_layer_norm_forward4", a, gamma, beta, eps, dims, &extra)?;
        Ok((sum, y, mean, rstd))
    }

    fn layer_norm_backward(
        &self,
        x: &GpuTensor,
        gamma: &GpuTensor,
        mean: &GpuTensor,
        rstd: &GpuTensor,
        dy: &GpuTensor,
        param_grads: Option<(&GpuTensor, &GpuTensor)>,
    ) -> Result<GpuTensor> {
        let (rows, d) =
            layer_norm_dims("layer_norm_backward", x.shape(), gamma.shape(), gamma.shape())?;
        expect_shape("layer_norm_backward", "dy", dy.shape(), x.shape())?;
        expect_shape("layer_norm_backward", "mean", mean.shape(), &[rows])?;
        if let Some((dgamma, dbeta)) = param_grads {
            expect_shape("layer_norm_backward", "dgamma", dgamma.shape(), &[d])?;
            expect_shape("layer_norm_backward", "dbeta", dbeta.shape(), &[d])?;
        }
        let p = NormParams { rows: rows as u32, d: d as u32, ..Default::default() };
        let dx = self.empty(x.shape(), "layer_norm dx")?;
        let (entry, _) =
            vec4_rows_entry("layer_norm_backward_input", "layer_norm_backward_input4", d);
        self.launch(
            &KernelId::new("norm", entry),
            &p,
            &[
                (1, x.buffer()),
                (2, gamma.buffer()),
                (3, dy.buffer()),
                (4, dx.buffer()),
                (5, mean.buffer()),
                (6, rstd.buffer()),
            ],
            grid_1d(rows, 64),
        )?;
        let Some((dgamma, dbeta)) = param_grads else { return Ok(dx) };
        // one invocation per column, or per four, in workgroups of 8 (the kernels' PARAMS_WG)
        let (entry, per_invocation) =
            vec4_rows_entry("layer_norm_backward_params", "layer_norm_backward_params4", d);
        self.launch(
            &KernelId::new("norm", entry),
            &p,
            &[
                (1, x.buffer()),
                (3, dy.buffer()),
                (5, mean.buffer()),
                (6, rstd.buffer()),
                (7, dgamma.buffer()),
                (8, dbeta.buffer()),
            ],
            grid_1d(d / per_invocation, 8),
        )?;
        Ok(dx)
    }

    fn instance_norm(&self, x: &GpuTensor, eps: f32) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        super::instance_norm::instance_norm(self, x, eps)
    }
    fn instance_norm_backward(
        &self,
        x: &GpuTensor,
        mean: &GpuTensor,
        rstd: &GpuTensor,
        dy: &GpuTensor,
    ) -> Result<GpuTensor> {
        super::instance_norm::instance_norm_backward(self, x, mean, rstd, dy)
    }
    fn adain(&self, xhat: &GpuTensor, gamma: &GpuTensor, beta: &GpuTensor) -> Result<GpuTensor> {
        super::instance_norm::adain(self, xhat, gamma, beta)
    }
    fn adain_backward(
        &self,
        xhat: &GpuTensor,
        gamma: &GpuTensor,
        dy: &GpuTensor,
    ) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        super::instance_norm::adain_backward(self, xhat, gamma, dy)
    }
}
