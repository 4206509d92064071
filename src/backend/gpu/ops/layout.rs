//! Launcher for wgsl/layout.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use super::elementwise::ElementwiseParams;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::layout::{concat_dims, slice_dims, with_last};
use crate::backend::{LayoutOps, TensorMeta, TensorOps};
use crate::error::{Error, Result};

super::uniform!(
    /// The layout kernels' six sizes, named by position (each entry point says what they are).
    LayoutParams mirrors "layout"::"Params" { a: u32, b: u32, c: u32, d: u32, e: u32, f: u32, _pad0: u32, _pad1: u32 }
);

/// Up to six sizes in order, the rest 0.
fn sizes(v: &[usize]) -> LayoutParams {
    let at = |i: usize| v.get(i).copied().unwrap_or(0) as u32;
    LayoutParams {
        a: at(0),
        b: at(1),
        c: at(2),
        d: at(3),
        e: at(4),
        f: at(5),
        ..Default::default()
    }
}

/// [a, b, c] → [b, a, c]. Its backward is the same call on the gradient.
pub(crate) fn swap01(be: &GpuBackend, x: &GpuTensor) -> Result<GpuTensor> {
    let s = x.shape();
    if s.len() != 3 {
        return Err(Error::shape("swap01", format!("expected a 3-D tensor, got {s:?}")));
    }
    let y = be.empty(&[s[1], s[0], s[2]], "swap01 output")?;
    be.launch(
        &KernelId::new("layout", "swap01"),
        &sizes(&s[..3]),
        &[(1, x.buffer()), (2, y.buffer())],
        grid_1d(s[0] * s[1], 64),
    )?;
    Ok(y)
}

/// y[r, dst_off + k] = x[r, src_off + k] for k < len.
fn copy_columns(
    be: &GpuBackend,
    x: &GpuTensor,
    y: &GpuTensor,
    rows: usize,
    src_width: usize,
    dst_width: usize,
    len: usize,
    src_off: usize,
    dst_off: usize,
) -> Result<()> {
    let p = sizes(&[rows, src_width, dst_width, len, src_off, dst_off]);
    be.launch(
        &KernelId::new("layout", "copy_columns"),
        &p,
        &[(1, x.buffer()), (2, y.buffer())],
        grid_1d(rows, 64),
    )
}

impl LayoutOps for GpuBackend {
    fn concat_last(&self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        let (rows, da, db) = concat_dims(a.shape(), b.shape())?;
        let y = self.empty(&with_last(a.shape(), da + db), "concat output")?;
        copy_columns(self, a, &y, rows, da, da + db, da, 0, 0)?;
        copy_columns(self, b, &y, rows, db, da + db, db, 0, da)?;
        Ok(y)
    }
    fn slice_last(&self, x: &GpuTensor, start: usize, len: usize) -> Result<GpuTensor> {
        let (rows, d) = slice_dims(x.shape(), start, len)?;
        let y = self.empty(&with_last(x.shape(), len), "slice output")?;
        copy_columns(self, x, &y, rows, d, len, len, start, 0)?;
        Ok(y)
    }
    fn slice_last_backward(&self, dy: &GpuTensor, full: usize, start: usize) -> Result<GpuTensor> {
        let len = *dy.shape().last().unwrap_or(&0);
        slice_dims(&with_last(dy.shape(), full), start, len)?;
        let rows = dy.numel() / len.max(1);
        let dx = self.zeros(&with_last(dy.shape(), full))?;
        copy_columns(self, dy, &dx, rows, len, full, len, 0, start)?;
        Ok(dx)
    }
    fn add_broadcast(&self, x: &GpuTensor, p: &GpuTensor) -> Result<GpuTensor> {
        let item = p.numel();
        if item == 0 || x.shape().first().map(|b| b * item) != Some(x.numel()) {
            return Err(Error::shape(
                "add_broadcast",
                format!("x {:?} is not a batch of p {:?}", x.shape(), p.shape()),
            ));
        }
        let y = self.empty(x.shape(), "add_broadcast output")?;
        let n = x.numel();
        self.launch(
            &KernelId::new("elementwise", "add_broadcast"),
            &ElementwiseParams { n: n as u32, s: 1.0, period: item as u32, _pad1: 0 },
            &[(1, x.buffer()), (2, p.buffer()), (4, y.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok(y)
    }
    fn swap_leading2(&self, x: &GpuTensor) -> Result<GpuTensor> {
        swap01(self, x)
    }

    fn swap_axes12(&self, x: &GpuTensor) -> Result<GpuTensor> {
        let s = x.shape();
        if s.len() != 4 {
            return Err(Error::shape("swap_axes12", format!("expected a 4-D tensor, got {s:?}")));
        }
        let y = self.empty(&[s[0], s[2], s[1], s[3]], "swap_axes12 output")?;
        let p = sizes(&s[..4]);
        if s[3] == 1 && s[1].is_multiple_of(4) && s[2].is_multiple_of(4) {
            // a batch of plain transposes, in 4×4 blocks
            self.launch(
                &KernelId::new("layout", "swap_axes12_blocks4"),
                &p,
                &[(1, x.buffer()), (2, y.buffer())],
                grid_1d(s[0] * s[1] * s[2] / 16, 64),
            )?;
            return Ok(y);
        }
        self.launch(
            &KernelId::new("layout", "swap_axes12"),
            &p,
            &[(1, x.buffer()), (2, y.buffer())],
            grid_1d(s[0] * s[1] * s[2], 64),
        )?;
        Ok(y)
    }
}
