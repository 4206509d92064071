use super::{CpuBackend, CpuTensor};
use crate::backend::ops::layout::{concat_dims, slice_dims, with_last};
use crate::backend::{LayoutOps, TensorMeta};
use crate::error::{Error, Result};

impl LayoutOps for CpuBackend {
    fn concat_last(&self, a: &CpuTensor, b: &CpuTensor) -> Result<CpuTensor> {
        let (rows, da, db) = concat_dims(a.shape(), b.shape())?;
        let (av, bv) = (a.read(), b.read());
        let mut y = Vec::with_capacity(rows * (da + db));
        for r in 0..rows {
            y.extend_from_slice(&av[r * da..(r + 1) * da]);
            y.extend_from_slice(&bv[r * db..(r + 1) * db]);
        }
        Ok(self.tensor(y, &with_last(a.shape(), da + db)))
    }
    fn slice_last(&self, x: &CpuTensor, start: usize, len: usize) -> Result<CpuTensor> {
        let (rows, d) = slice_dims(x.shape(), start, len)?;
        let xv = x.read();
        let y = (0..rows).flat_map(|r| xv[r * d + start..r * d + start + len].to_vec()).collect();
        Ok(self.tensor(y, &with_last(x.shape(), len)))
    }
    fn slice_last_backward(&self, dy: &CpuTensor, full: usize, start: usize) -> Result<CpuTensor> {
        let len = *dy.shape().last().unwrap_or(&0);
        slice_dims(&with_last(dy.shape(), full), start, len)?;
        let rows = dy.numel() / len.max(1);
        let gv = dy.read();
        let mut dx = vec![0f32; rows * full];
        for r in 0..rows {
            dx[r * full + start..r * full + start + len]
                .copy_from_slice(&gv[r * len..(r + 1) * len]);
        }
        Ok(self.tensor(dx, &with_last(dy.shape(), full)))
    }
    fn add_broadcast(&self, x: &CpuTensor, p: &CpuTensor) -> Result<CpuTensor> {
        let item = p.numel();
        if item == 0
            || !x.numel().is_multiple_of(item)
            || x.shape().first().map(|b| b * item) != Some(x.numel())
        {
            return Err(Error::shape(
                "add_broadcast",
                format!("x {:?} is not a batch of p {:?}", x.shape(), p.shape()),
            ));
        }
        let pv = p.read();
        let y = x.read().iter().enumerate().map(|(i, &v)| v + pv[i % item]).collect();
        Ok(self.tensor(y, x.shape()))
    }
    fn swap_axes12(&self, x: &CpuTensor) -> Result<CpuTensor> {
        let s = x.shape();
        if s.len() != 4 {
            return Err(Error::shape("swap_axes12", format!("expected a 4-D tensor, got {s:?}")));
        }
        let (a, b, c, d) = (s[0], s[1], s[2], s[3]);
        let xv = x.read();
        let mut y = vec![0f32; xv.len()];
        for i in 0..a {
            for j in 0..b {
                for k in 0..c {
                    let src = ((i * b + j) * c + k) * d;
                    let dst = ((i * c + k) * b + j) * d;
                    y[dst..dst + d].copy_from_slice(&xv[src..src + d]);
                }
            }
        }
        Ok(self.tensor(y, &[a, c, b, d]))
    }
}
