//! Launcher for wgsl/attention.wgsl (the softmax) and wgsl/attention_fused.wgsl (the multi-head
//! core in three kernels, on adapters with 8-lane subgroups).
use super::super::{grid_1d, GpuBackend, GpuTensor};
use super::vec4_rows_entry;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::attention::{
    composed_head_attention, composed_head_attention_backward, head_attention_dims, softmax_dims,
    AttentionOps, KeyMask,
};
use crate::backend::{expect_same_numel, expect_shape, TensorMeta};
use crate::error::Result;

super::uniform!(AttentionParams mirrors "attention"::"Params" { rows: u32, len: u32, scale: f32, rows_per_item: u32 });

super::uniform!(FusedAttentionParams mirrors "attention_fused"::"Params" {
    batch: u32, tq: u32, tk: u32, heads: u32,
    /// D / 4
    d4: u32,
    has_mask: u32,
    scale: f32,
    _pad: u32,
});

/// The head width / 4 where the fused kernels run this attention: the adapter's kernel choice
/// takes them and has 8-lane subgroups, dh is a multiple of 4 and at most 32 (the kernels hold a
/// row in registers), and no sequence is empty.
fn fused_dh4(be: &GpuBackend, d: usize, heads: usize, tq: usize, tk: usize) -> Option<u32> {
    let dh = d / heads;
    (be.kernels().fused_attention
        && be.subgroup_is(8)
        && dh.is_multiple_of(4)
        && (4..=32).contains(&dh)
        && tq > 0
        && tk > 0)
        .then_some((dh / 4) as u32)
}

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

    fn head_attention(
        &self,
        q: &GpuTensor,
        k: &GpuTensor,
        v: &GpuTensor,
        heads: usize,
        scale: f32,
        key_mask: Option<&GpuTensor>,
    ) -> Result<(GpuTensor, GpuTensor)> {
        let (b, tq, tk, d) = head_attention_dims(q.shape(), k.shape(), v.shape(), heads)?;
        let Some(dh4) = fused_dh4(self, d, heads, tq, tk) else {
            return composed_head_attention(self, q, k, v, heads, scale, key_mask);
        };
        if let Some(m) = key_mask {
            expect_shape("head_attention", "key mask", m.shape(), &[b, tk])?;
        }
        let probs = self.empty(&[b * heads, tq, tk], "attention weights")?;
        let o = self.empty(q.shape(), "attention output")?;
        let params = FusedAttentionParams {
            batch: b as u32,
            tq: tq as u32,
            tk: tk as u32,
            heads: heads as u32,
            d4: (d / 4) as u32,
            has_mask: key_mask.is_some() as u32,
            scale,
            _pad: 0,
        };
        self.launch(
            &KernelId::new("attention_fused", "head_attention_forward")
                .with("DH4", dh4 as f64)
                .with("TK4", tk.is_multiple_of(4) as u8 as f64),
            &params,
            &[
                (1, q.buffer()),
                (2, k.buffer()),
                (4, key_mask.map_or(self.placeholder(), |m| m.buffer())),
                (3, v.buffer()),
                (5, probs.buffer()),
                (6, o.buffer()),
            ],
            [tq.div_ceil(8) as u32, (b * heads) as u32, 1],
        )?;
        Ok((o, probs))
    }

    fn head_attention_backward(
        &self,
        q: &GpuTensor,
        k: &GpuTensor,
        v: &GpuTensor,
        probs: &GpuTensor,
        d_out: &GpuTensor,
        heads: usize,
        scale: f32,
    ) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        let (b, tq, tk, d) = head_attention_dims(q.shape(), k.shape(), v.shape(), heads)?;
        let Some(dh4) = fused_dh4(self, d, heads, tq, tk) else {
            return composed_head_attention_backward(self, q, k, v, probs, d_out, heads, scale);
        };
        expect_shape("head_attention_backward", "probs", probs.shape(), &[b * heads, tq, tk])?;
        expect_shape("head_attention_backward", "d_out", d_out.shape(), q.shape())?;
        let params = FusedAttentionParams {
            batch: b as u32,
            tq: tq as u32,
            tk: tk as u32,
            heads: heads as u32,
            d4: (d / 4) as u32,
            has_mask: 0,
            scale,
            _pad: 0,
        };
        let d_scores = self.empty(probs.shape(), "attention score gradients")?;
        let (dq, dk, dv) = (
            self.empty(q.shape(), "attention dq")?,
            self.empty(k.shape(), "attention dk")?,
            self.empty(v.shape(), "attention dv")?,
        );
        self.launch(
            &KernelId::new("attention_fused", "head_attention_backward_q")
                .with("DH4", dh4 as f64)
                .with("TK4", tk.is_multiple_of(4) as u8 as f64),
            &params,
            &[
                (2, k.buffer()),
                (3, v.buffer()),
                (7, probs.buffer()),
                (8, d_out.buffer()),
                (9, d_scores.buffer()),
                (11, dq.buffer()),
            ],
            [tq.div_ceil(8) as u32, (b * heads) as u32, 1],
        )?;
        self.launch(
            &KernelId::new("attention_fused", "head_attention_backward_kv").with("DH4", dh4 as f64),
            &params,
            &[
                (1, q.buffer()),
                (8, d_out.buffer()),
                (14, probs.buffer()),
                (15, d_scores.buffer()),
                (12, dk.buffer()),
                (13, dv.buffer()),
            ],
            [tk.div_ceil(8) as u32, (b * heads) as u32, 1],
        )?;
        Ok((dq, dk, dv))
    }
}
