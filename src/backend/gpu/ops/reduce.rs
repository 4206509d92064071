//! Launcher for wgsl/reduce.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::{expect_shape, ReduceOps, TensorMeta};
use crate::error::{Error, Result};

super::uniform!(ReduceParams mirrors "reduce"::"Params" {
    outer: u32, mid: u32, inner: u32,
    /// 1: add into y, 2: square each element first
    flags: u32,
    n: u32, chunk: u32, s: f32, _pad: u32,
});

pub(crate) const FLAG_ACCUMULATE: u32 = 1;
pub(crate) const FLAG_SQUARE: u32 = 2;
/// A full sum runs as this many fixed chunks, then one sum of the partials.
const PARTIALS: usize = 1024;
/// Column sums run as chunks of at least this many terms a column (rows × inner), with at most
/// [`COLUMN_SUM_INVOCATIONS`] invocations in the first pass.
const ROWS_PER_CHUNK_MIN: usize = 64;
const COLUMN_SUM_INVOCATIONS: usize = 1024;

fn kernel(entry: &'static str) -> KernelId {
    KernelId::new("reduce", entry)
}

/// `out[0] (+)= s · Σ term(x)` in two deterministic passes (chunks, then the chunk sums).
pub(crate) fn sum_all_into(
    be: &GpuBackend,
    x: &GpuTensor,
    out: &GpuTensor,
    s: f32,
    flags: u32,
) -> Result<()> {
    let n = x.numel();
    let groups = n.clamp(1, PARTIALS);
    let chunk = n.div_ceil(groups);
    let partials = be.empty(&[groups], "reduction partials")?;
    let p1 = ReduceParams {
        outer: groups as u32,
        mid: 1,
        inner: 1,
        flags: flags & FLAG_SQUARE,
        n: n as u32,
        chunk: chunk as u32,
        s: 1.0,
        _pad: 0,
    };
    be.launch(
        &kernel("sum_partials"),
        &p1,
        &[(1, x.buffer()), (2, partials.buffer())],
        grid_1d(groups, 64),
    )?;
    let p2 = ReduceParams {
        outer: 1,
        mid: 1,
        inner: groups as u32,
        flags: flags & FLAG_ACCUMULATE,
        s,
        ..Default::default()
    };
    be.launch(
        &kernel("sum_outer_inner"),
        &p2,
        &[(1, partials.buffer()), (2, out.buffer())],
        [1, 1, 1],
    )
}

impl ReduceOps for GpuBackend {
    fn sum(&self, x: &GpuTensor) -> Result<GpuTensor> {
        let out = self.empty(&[1], "sum")?;
        sum_all_into(self, x, &out, 1.0, 0)?;
        Ok(out)
    }

    fn mean(&self, x: &GpuTensor) -> Result<GpuTensor> {
        let out = self.empty(&[1], "mean")?;
        sum_all_into(self, x, &out, 1.0 / x.numel().max(1) as f32, 0)?;
        Ok(out)
    }

    fn broadcast_scalar(&self, dy: &GpuTensor, shape: &[usize], s: f32) -> Result<GpuTensor> {
        expect_shape("broadcast_scalar", "dy", dy.shape(), &[1])?;
        let y = self.empty(shape, "broadcast")?;
        let n = y.numel();
        let p = ReduceParams { n: n as u32, s, ..Default::default() };
        self.launch(
            &kernel("broadcast_scalar"),
            &p,
            &[(1, dy.buffer()), (2, y.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok(y)
    }

    fn sum_outer_inner(
        &self,
        x: &GpuTensor,
        outer: usize,
        mid: usize,
        inner: usize,
        out: &GpuTensor,
        accumulate: bool,
    ) -> Result<()> {
        if outer * mid * inner != x.numel() {
            return Err(Error::shape(
                "sum_outer_inner",
                format!("x {:?} viewed as [{outer}, {mid}, {inner}]", x.shape()),
            ));
        }
        expect_shape("sum_outer_inner", "out", out.shape(), &[mid])?;
        if mid == 1 {
            return sum_all_into(self, x, out, 1.0, if accumulate { FLAG_ACCUMULATE } else { 0 });
        }
        let flags = if accumulate { FLAG_ACCUMULATE } else { 0 };
        // A column sum (a bias gradient) over many rows, or over batch and time, with few
        // columns: per-column invocations would fit in one or two workgroups, so sum chunks of
        // rows first, then the chunks. f_δ's conv bias gradients ([64, 32, 60]: 3,840 terms a
        // column) took 0.28 ms a dispatch in one workgroup. Rows are read four columns at a
        // time where they can (sum_rows_partials4): a quarter of the invocations per chunk, so
        // up to four times the chunks.
        let by4 = inner == 1 && mid.is_multiple_of(4);
        let per_chunk = if by4 { mid / 4 } else { mid };
        let chunks = (outer * inner / ROWS_PER_CHUNK_MIN)
            .min(COLUMN_SUM_INVOCATIONS / per_chunk.max(1))
            .min(outer);
        if chunks >= 2 {
            let chunk = outer.div_ceil(chunks);
            let chunks = outer.div_ceil(chunk);
            let partials = self.empty(&[chunks, mid], "column-sum partials")?;
            let p1 = ReduceParams {
                outer: outer as u32,
                mid: mid as u32,
                inner: inner as u32,
                flags: 0,
                n: chunks as u32,
                chunk: chunk as u32,
                s: 1.0,
                _pad: 0,
            };
            self.launch(
                &kernel(if by4 { "sum_rows_partials4" } else { "sum_rows_partials" }),
                &p1,
                &[(1, x.buffer()), (2, partials.buffer())],
                grid_1d(chunks * per_chunk, 64),
            )?;
            let p2 = ReduceParams {
                outer: chunks as u32,
                mid: mid as u32,
                inner: 1,
                flags,
                s: 1.0,
                ..Default::default()
            };
            return self.launch(
                &kernel("sum_outer_inner"),
                &p2,
                &[(1, partials.buffer()), (2, out.buffer())],
                grid_1d(mid, 64),
            );
        }
        let p = ReduceParams {
            outer: outer as u32,
            mid: mid as u32,
            inner: inner as u32,
            flags,
            s: 1.0,
            ..Default::default()
        };
        self.launch(
            &kernel("sum_outer_inner"),
            &p,
            &[(1, x.buffer()), (2, out.buffer())],
            grid_1d(mid, 64),
        )
    }
}
