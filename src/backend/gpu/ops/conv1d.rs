//! Launcher for wgsl/conv1d.wgsl. The bias gradient is a reduction over batch and time.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::conv1d::{conv1d_dims, Conv1dDims};
use crate::backend::{expect_shape, Conv1dOps, Conv1dSpec, ReduceOps, TensorMeta};
use crate::error::Result;

fn params(d: &Conv1dDims, spec: Conv1dSpec, has_bias: bool) -> [u32; 8] {
    [d.batch as u32, d.c_in as u32, d.c_out as u32, d.time as u32, d.kernel as u32, spec.dilation as u32, spec.padding.kernel_id(), has_bias as u32]
}

impl Conv1dOps for GpuBackend {
    fn conv1d(&self, x: &GpuTensor, w: &GpuTensor, bias: Option<&GpuTensor>, spec: Conv1dSpec) -> Result<GpuTensor> {
        let d = conv1d_dims("conv1d", x.shape(), w.shape(), spec)?;
        if let Some(b) = bias {
            expect_shape("conv1d", "bias", b.shape(), &[d.c_out])?;
        }
        let y = self.empty(&[d.batch, d.c_out, d.time], "conv1d output")?;
        let bias_buf = bias.map_or(self.placeholder(), |b| b.buffer());
        self.launch(
            &KernelId::new("conv1d", "conv1d_forward"),
            &params(&d, spec, bias.is_some()),
            &[(1, x.buffer()), (2, w.buffer()), (3, bias_buf), (5, y.buffer())],
            grid_1d(d.batch * d.c_out * d.time, 64),
        )?;
        Ok(y)
    }

    fn conv1d_backward(&self, x: &GpuTensor, w: &GpuTensor, dy: &GpuTensor, spec: Conv1dSpec, dw: &GpuTensor, dbias: Option<&GpuTensor>) -> Result<GpuTensor> {
        let d = conv1d_dims("conv1d_backward", x.shape(), w.shape(), spec)?;
        expect_shape("conv1d_backward", "dy", dy.shape(), &[d.batch, d.c_out, d.time])?;
        expect_shape("conv1d_backward", "dw", dw.shape(), w.shape())?;
        let p = params(&d, spec, false);
        let dx = self.empty(x.shape(), "conv1d dx")?;
        self.launch(
            &KernelId::new("conv1d", "conv1d_backward_input"),
            &p,
            &[(2, w.buffer()), (4, dy.buffer()), (5, dx.buffer())],
            grid_1d(d.batch * d.c_in * d.time, 64),
        )?;
        self.launch(
            &KernelId::new("conv1d", "conv1d_backward_weight"),
            &p,
            &[(1, x.buffer()), (4, dy.buffer()), (5, dw.buffer())],
            grid_1d(d.c_out * d.c_in * d.kernel, 64),
        )?;
        if let Some(db) = dbias {
            expect_shape("conv1d_backward", "dbias", db.shape(), &[d.c_out])?;
            self.sum_outer_inner(dy, d.batch, d.c_out, d.time, db, true)?;
        }
        Ok(dx)
    }
}
