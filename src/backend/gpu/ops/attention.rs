//! Launcher for wgsl/attention.wgsl (the softmax) and wgsl/attention_fused.wgsl (the multi-head
//! core in three kernels, on adapters with 8-lane subgroups).
use super::super::{grid_1d, GpuBackend, GpuTensor, Resource};
use super::matmul::rows_texture;
use super::vec4_rows_entry;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::attention::{
    composed_head_attention, composed_head_attention_backward, head_attention_dims, softmax_dims,
    AttentionOps, HeadAttention, KeyMask,
};
use crate::backend::{expect_same_numel, expect_shape, TensorMeta};
use crate::error::Result;

super::uniform!(AttentionParams mirrors "attention"::"Params" { rows: u32, len: u32, scale: f32, rows_per_item: u32 });

/// Scratch-texture slots of the fused kernels' iterated rows (the matmul's operands use 0 and 1).
const ROWS_A_SLOT: u8 = 2;
const ROWS_B_SLOT: u8 = 3;

super::uniform!(FusedAttentionParams mirrors "attention_fused"::"Params" {
    batch: u32, tq: u32, tk: u32, heads: u32,
    /// D / 4
    d4: u32,
    has_mask: u32,
    scale: f32,
    _pad: u32,
});

/// The fused kernels' uniform and head width / 4 where they run this attention: the adapter's
/// kernel choice takes them and has 8-lane subgroups, dh is a multiple of 4 and at most 32 (the
/// kernels hold a row in registers), no sequence is empty, and the batch and lengths fit the
/// iterated-rows textures (a layer per item). None: compose the ops.
fn fused_params(
    be: &GpuBackend,
    x: &HeadAttention<'_, GpuTensor>,
) -> Result<Option<(FusedAttentionParams, u32)>> {
    let (b, tq, tk, d) = head_attention_dims(x.q.shape(), x.k.shape(), x.v.shape(), x.heads)?;
    let dh = d / x.heads;
    let limits = be.limits();
    let side = limits.max_texture_dimension_2d as usize;
    let fused = be.kernels().fused_attention
        && be.subgroup_is(8)
        && dh.is_multiple_of(4)
        && dh <= 32
        && tq > 0
        && tk > 0
        && tq.max(tk) <= side
        && d / 4 <= side
        && b <= limits.max_texture_array_layers as usize;
    if !fused {
        return Ok(None);
    }
    if let Some(m) = x.key_mask {
        expect_shape("head_attention", "key mask", m.shape(), &[b, tk])?;
    }
    let params = FusedAttentionParams {
        batch: b as u32,
        tq: tq as u32,
        tk: tk as u32,
        heads: x.heads as u32,
        d4: (d / 4) as u32,
        has_mask: x.key_mask.is_some() as u32,
        scale: x.scale,
        _pad: 0,
    };
    Ok(Some((params, (dh / 4) as u32)))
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

    fn head_attention(&self, x: &HeadAttention<'_, GpuTensor>) -> Result<(GpuTensor, GpuTensor)> {
        let Some((params, dh4)) = fused_params(self, x)? else {
            return composed_head_attention(self, x);
        };
        let (o, lse) = (
            self.empty(x.q.shape(), "attention output")?,
            self.empty(
                &[(params.batch * params.heads) as usize, params.tq as usize],
                "attention log-sum-exp",
            )?,
        );
        // held until the dispatch is recorded, as for the matmul's operands
        let mut textures = self.scratch_textures();
        let keys = [params.batch, params.tk, 4 * params.d4];
        let k_rows = rows_texture(self, &mut textures, ROWS_A_SLOT, x.k, keys)?;
        let v_rows = rows_texture(self, &mut textures, ROWS_B_SLOT, x.v, keys)?;
        self.launch_resources(
            &KernelId::new("attention_fused", "head_attention_forward").with("DH4", dh4 as f64),
            &params,
            &[
                (1, Resource::Buffer(x.q.buffer())),
                (4, Resource::Buffer(x.key_mask.map_or(self.placeholder(), |m| m.buffer()))),
                (5, Resource::Buffer(o.buffer())),
                (6, Resource::Buffer(lse.buffer())),
                (15, Resource::Texture(&k_rows.view)),
                (16, Resource::Texture(&v_rows.view)),
            ],
            [params.tq.div_ceil(8), params.batch * params.heads, 1],
        )?;
        Ok((o, lse))
    }

    fn head_attention_backward(
        &self,
        x: &HeadAttention<'_, GpuTensor>,
        out: &GpuTensor,
        saved: &GpuTensor,
        d_out: &GpuTensor,
    ) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
        let Some((params, dh4)) = fused_params(self, x)? else {
            return composed_head_attention_backward(self, x, saved, d_out);
        };
        let op = "head_attention_backward";
        let rows = (params.batch * params.heads) as usize;
        expect_shape(op, "saved log-sum-exp", saved.shape(), &[rows, params.tq as usize])?;
        expect_shape(op, "output", out.shape(), x.q.shape())?;
        expect_shape(op, "d_out", d_out.shape(), x.q.shape())?;
        let (dq, dk, dv) = (
            self.empty(x.q.shape(), "attention dq")?,
            self.empty(x.k.shape(), "attention dk")?,
            self.empty(x.v.shape(), "attention dv")?,
        );
        let mask = Resource::Buffer(x.key_mask.map_or(self.placeholder(), |m| m.buffer()));
        let delta = self.empty(saved.shape(), "attention dO·O")?;
        let buf = Resource::Buffer;
        let keys = [params.batch, params.tk, 4 * params.d4];
        let queries = [params.batch, params.tq, 4 * params.d4];
        let groups = |rows: u32| [rows.div_ceil(8), params.batch * params.heads, 1];
        let mut textures = self.scratch_textures();
        // dQ by query rows (and each row's Δ = dO·O), iterating over K and V
        let k_rows = rows_texture(self, &mut textures, ROWS_A_SLOT, x.k, keys)?;
        let v_rows = rows_texture(self, &mut textures, ROWS_B_SLOT, x.v, keys)?;
        self.launch_resources(
            &KernelId::new("attention_fused", "head_attention_backward_q").with("DH4", dh4 as f64),
            &params,
            &[
                (1, buf(x.q.buffer())),
                (4, mask),
                (7, buf(out.buffer())),
                (8, buf(saved.buffer())),
                (9, buf(d_out.buffer())),
                (10, buf(delta.buffer())),
                (11, buf(dq.buffer())),
                (15, Resource::Texture(&k_rows.view)),
                (16, Resource::Texture(&v_rows.view)),
            ],
            groups(params.tq),
        )?;
        // then dK and dV by key rows, iterating over Q and dO
        let q_rows = rows_texture(self, &mut textures, ROWS_A_SLOT, x.q, queries)?;
        let do_rows = rows_texture(self, &mut textures, ROWS_B_SLOT, d_out, queries)?;
        self.launch_resources(
            &KernelId::new("attention_fused", "head_attention_backward_kv").with("DH4", dh4 as f64),
            &params,
            &[
                (2, buf(x.k.buffer())),
                (3, buf(x.v.buffer())),
                (4, mask),
                (8, buf(saved.buffer())),
                (12, buf(dk.buffer())),
                (13, buf(dv.buffer())),
                (14, buf(delta.buffer())),
                (15, Resource::Texture(&q_rows.view)),
                (16, Resource::Texture(&do_rows.view)),
            ],
            groups(params.tk),
        )?;
        Ok((dq, dk, dv))
    }
}
