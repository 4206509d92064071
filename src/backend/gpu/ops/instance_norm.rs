//! Launcher for wgsl/instance_norm.wgsl (the `NormOps` methods for instance norm and AdaIN;
//! the trait impl in norm.rs forwards here).
use super::super::{grid_1d, GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::norm::instance_dims;
use crate::backend::{expect_shape, TensorMeta};
use crate::error::Result;

super::uniform!(InstanceNormParams mirrors "instance_norm"::"InstanceParams" { batch: u32, frames: u32, channels: u32, eps: f32 });

fn params(b: usize, t: usize, c: usize, eps: f32) -> InstanceNormParams {
    InstanceNormParams { batch: b as u32, frames: t as u32, channels: c as u32, eps }
}

pub(crate) fn instance_norm(
    be: &GpuBackend,
    x: &GpuTensor,
    eps: f32,
) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
    let (b, t, c) = instance_dims("instance_norm", x.shape(), &[])?;
    let y = be.empty(x.shape(), "instance_norm output")?;
    let (mean, rstd) =
        (be.empty(&[b, c], "instance_norm mean")?, be.empty(&[b, c], "instance_norm rstd")?);
    be.launch(
        &KernelId::new("instance_norm", "instance_norm_forward"),
        &params(b, t, c, eps),
        &[(1, x.buffer()), (4, y.buffer()), (5, mean.buffer()), (6, rstd.buffer())],
        grid_1d(b * c, 64),
    )?;
    Ok((y, mean, rstd))
}

pub(crate) fn instance_norm_backward(
    be: &GpuBackend,
    x: &GpuTensor,
    mean: &GpuTensor,
    rstd: &GpuTensor,
    dy: &GpuTensor,
) -> Result<GpuTensor> {
    let (b, t, c) =
        instance_dims("instance_norm_backward", x.shape(), &[mean.shape(), rstd.shape()])?;
    expect_shape("instance_norm_backward", "dy", dy.shape(), x.shape())?;
    let dx = be.empty(x.shape(), "instance_norm dx")?;
    be.launch(
        &KernelId::new("instance_norm", "instance_norm_backward"),
        &params(b, t, c, 0.0),
        &[
            (1, x.buffer()),
            (2, dy.buffer()),
            (4, dx.buffer()),
            (5, mean.buffer()),
            (6, rstd.buffer()),
        ],
        grid_1d(b * c, 64),
    )?;
    Ok(dx)
}

pub(crate) fn adain(
    be: &GpuBackend,
    xhat: &GpuTensor,
    gamma: &GpuTensor,
    beta: &GpuTensor,
) -> Result<GpuTensor> {
    let (b, t, c) = instance_dims("adain", xhat.shape(), &[gamma.shape(), beta.shape()])?;
    let y = be.empty(xhat.shape(), "adain output")?;
    be.launch(
        &KernelId::new("instance_norm", "adain_forward"),
        &params(b, t, c, 0.0),
        &[(1, xhat.buffer()), (2, gamma.buffer()), (3, beta.buffer()), (4, y.buffer())],
        be.grid_elementwise(y.numel()),
    )?;
    Ok(y)
}

pub(crate) fn adain_backward(
    be: &GpuBackend,
    xhat: &GpuTensor,
    gamma: &GpuTensor,
    dy: &GpuTensor,
) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
    let (b, t, c) = instance_dims("adain_backward", xhat.shape(), &[gamma.shape()])?;
    expect_shape("adain_backward", "dy", dy.shape(), xhat.shape())?;
    let dx = be.empty(xhat.shape(), "adain dx")?;
    let (dg, db) = (be.empty(&[b, c], "adain dgamma")?, be.empty(&[b, c], "adain dbeta")?);
    be.launch(
        &KernelId::new("instance_norm", "adain_backward"),
        &params(b, t, c, 0.0),
        &[
            (1, xhat.buffer()),
            (2, gamma.buffer()),
            (3, dy.buffer()),
            (4, dx.buffer()),
            (5, dg.buffer()),
            (6, db.buffer()),
        ],
        grid_1d(b * c, 64),
    )?;
    Ok((dx, dg, db))
}
