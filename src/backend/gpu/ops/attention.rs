//! Launcher for wgsl/attention.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use super::vec4_rows_entry;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::attention::{softmax_dims, AttentionOps, KeyMask};
use crate::backend::{expect_same_numel, TensorMeta};
use crate::error::Result;

super::uniform!(AttentionParams mirrors "attention"::"Params" { rows: u32, len: u32, scale: f32, rows_per_item: u32 });

impl AttentionOps for GpuBackend {
    fn softmax(
        &self,
        x: &GpuTensor,
        scale: f32,
        mask: Option<KeyMask<'_, GpuTensor>>,
    ) -> Result<GpuTensor> {
        let (rows, l) = softmax_dims(x.shape(), mask.as_ref())?;
        let y = self.empty(x.shape(), "softmax output")?;
        let per = mask.as_ref().map_or(0, |m| m.rows_per_item);
        let mask_buf = mask.as_ref().map_or(self.placeholder(), |m| m.mask.buffer());
        self.launch(
            &KernelId::new(
                "attention",
                vec4_rows_entry("softmax_forward", "softmax_forward4", l).0,
            ),
            &AttentionParams { rows: rows as u32, len: l as u32, scale, rows_per_item: per as u32 },
            &[(1, x.buffer()), (2, mask_buf), (4, y.buffer())],
            grid_1d(rows, 64),
        )?;
        Ok(y)
    }

    fn softmax_backward(&self, y: &GpuTensor, dy: &GpuTensor, scale: f32) -> Result<GpuTensor> {
        expect_same_numel("softmax_backward", y.shape(), dy.shape())?;
        let (rows, l) = softmax_dims::<GpuTensor>(y.shape(), None)?;
        let dx = self.empty(y.shape(), "softmax dx")?;
        self.launch(
            &KernelId::new(
                "attention",
                vec4_rows_entry("softmax_backward", "softmax_backward4", l).0,
            ),
            &AttentionParams { rows: rows as u32, len: l as u32, scale, rows_per_item: 0 },
            &[(1, y.buffer()), (3, dy.buffer()), (4, dx.buffer())],
            grid_1d(rows, 64),
        )?;
        Ok(dx)
    }
}
