use super::{CpuBackend, CpuTensor};
use crate::backend::ops::matmul::{
    check_accumulate_target, matmul_dims, matmul_out_shape, MatmulDims, MatmulOps, Transpose,
};
use crate::backend::{expect_shape, TensorMeta};
use crate::error::Result;

/// Element (i, j) of op(X) for X stored row-major with `cols` columns.
#[inline]
fn at(x: &[f32], off: usize, cols: usize, t: Transpose, i: usize, j: usize) -> f32 {
    match t {
        Transpose::No => x[off + i * cols + j],
        Transpose::Yes => x[off + j * cols + i],
    }
}

/// C[b] (+)= op(A[b])·op(B[b]) with f32 accumulation, as the GPU does.
fn matmul_into(
    a: &[f32],
    a_shape: &[usize],
    ta: Transpose,
    b: &[f32],
    b_shape: &[usize],
    tb: Transpose,
    d: &MatmulDims,
    c: &mut [f32],
    sum_batch: bool,
) {
    let a_cols = a_shape[a_shape.len() - 1];
    let b_cols = b_shape[b_shape.len() - 1];
    for bi in 0..d.batch {
        let a_off = if d.a_broadcast { 0 } else { bi * d.m * d.k };
        let b_off = if d.b_broadcast { 0 } else { bi * d.k * d.n };
        let c_off = if sum_batch { 0 } else { bi * d.m * d.n };
        for i in 0..d.m {
            for j in 0..d.n {
                let mut acc = 0.0f32;
                for p in 0..d.k {
                    acc += at(a, a_off, a_cols, ta, i, p) * at(b, b_off, b_cols, tb, p, j);
                }
                c[c_off + i * d.n + j] += acc;
            }
        }
    }
}

impl MatmulOps for CpuBackend {
    fn matmul(
        &self,
        a: &CpuTensor,
        ta: Transpose,
        b: &CpuTensor,
        tb: Transpose,
        bias: Option<&CpuTensor>,
    ) -> Result<CpuTensor> {
        let d = matmul_dims("matmul", a.shape(), ta, b.shape(), tb)?;
        let mut c = vec![0.0; d.batch * d.m * d.n];
        if let Some(bias) = bias {
            expect_shape("matmul", "bias", bias.shape(), &[d.n])?;
            let bias = bias.read();
            for row in c.chunks_mut(d.n) {
                row.copy_from_slice(&bias);
            }
        }
        matmul_into(&a.read(), a.shape(), ta, &b.read(), b.shape(), tb, &d, &mut c, false);
        Ok(self.tensor(c, &matmul_out_shape(a.shape(), b.shape(), &d)))
    }

    fn matmul_accumulate(
        &self,
        a: &CpuTensor,
        ta: Transpose,
        b: &CpuTensor,
        tb: Transpose,
        c: &CpuTensor,
    ) -> Result<()> {
        let d = matmul_dims("matmul_accumulate", a.shape(), ta, b.shape(), tb)?;
        let sum_batch = check_accumulate_target("matmul_accumulate", &d, c.shape())?;
        let (av, bv) = (a.read().clone(), b.read().clone());
        matmul_into(&av, a.shape(), ta, &bv, b.shape(), tb, &d, &mut c.write_guard(), sum_batch);
        Ok(())
    }
}
