//! Matrix multiply with optional transposes, batch and bias: the forward of `Linear` and, with
//! the transposes, both halves of its backward.
use super::super::{Activation, ActivationOps, ReduceOps, TensorMeta, TensorOps};
use crate::error::{Error, Result};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transpose {
    No,
    Yes,
}

/// Resolved sizes of `op(A)[.., M, K] · op(B)[.., K, N]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MatmulDims {
    pub batch: usize,
    pub m: usize,
    pub n: usize,
    pub k: usize,
    /// Whether A is shared by every batch item (a 2-D A against a 3-D B).
    pub a_broadcast: bool,
    /// Whether B is shared by every batch item (a 2-D weight against a 3-D input).
    pub b_broadcast: bool,
}

impl MatmulDims {
    /// Multiply-adds: batch·m·n·k.
    pub fn work(&self) -> u64 {
        (self.batch * self.m * self.n * self.k) as u64
    }
}

pub trait MatmulOps: TensorOps {
    /// `C = op(A)·op(B) (+ bias)`. A is [M,K] or [batch,M,K] (before its transpose), B is [K,N]
    /// or [batch,K,N]; a 2-D operand is shared across the other's batch. bias has N elements,
    /// added to every row.
    fn matmul(
        &self,
        a: &Self::Tensor,
        ta: Transpose,
        b: &Self::Tensor,
        tb: Transpose,
        bias: Option<&Self::Tensor>,
    ) -> Result<Self::Tensor>;

    /// `C += op(A)·op(B)`, summed over the batch when C is 2-D and A, B are 3-D: the weight
    /// gradient of a linear layer applied to a batch.
    fn matmul_accumulate(
        &self,
        a: &Self::Tensor,
        ta: Transpose,
        b: &Self::Tensor,
        tb: Transpose,
        c: &Self::Tensor,
    ) -> Result<()>;

    /// [`Self::matmul_accumulate`], and `sums += ` the row sums of op(A) (M elements; summed
    /// over a batched A's items too): the weight gradient dW = dyᵀ·x of a linear layer with its
    /// bias gradient Σ_rows dy. The GPU's texture kernel sums the A values it fetches for the
    /// product, where a column-sum pass would cost two more launches.
    fn matmul_accumulate_row_sums(
        &self,
        a: &Self::Tensor,
        ta: Transpose,
        b: &Self::Tensor,
        tb: Transpose,
        c: &Self::Tensor,
        sums: &Self::Tensor,
    ) -> Result<()>
    where
        Self: ReduceOps,
    {
        let d = matmul_dims("matmul_accumulate_row_sums", a.shape(), ta, b.shape(), tb)?;
        expect_row_sums(&d, sums.shape())?;
        self.matmul_accumulate(a, ta, b, tb, c)?;
        add_row_sums(self, a, ta, &d, sums)
    }

    /// `z = op(A)·op(B) (+ bias)` and `y = act(z)`, returned as (z, y): a linear layer and the
    /// activation after it, whose backward needs z. The GPU's texture kernel stores y beside z,
    /// where an activation pass would load z back and store y again.
    #[allow(clippy::too_many_arguments)]
    fn matmul_activation(
        &self,
        a: &Self::Tensor,
        ta: Transpose,
        b: &Self::Tensor,
        tb: Transpose,
        bias: Option<&Self::Tensor>,
        act: Activation,
    ) -> Result<(Self::Tensor, Self::Tensor)>
    where
        Self: ActivationOps,
    {
        matmul_activation_composed(self, a, ta, b, tb, bias, act)
    }

    /// `dz = (op(A)·op(B)) ⊙ act'(z)`: the gradient at z of y = act(z) where op(A)·op(B) is
    /// dL/dy (the input gradient dy·W of the linear layer that reads y). The GPU's texture
    /// kernel applies act' as it stores the product, in place of an activation-backward pass.
    #[allow(clippy::too_many_arguments)]
    fn matmul_activation_grad(
        &self,
        a: &Self::Tensor,
        ta: Transpose,
        b: &Self::Tensor,
        tb: Transpose,
        z: &Self::Tensor,
        act: Activation,
    ) -> Result<Self::Tensor>
    where
        Self: ActivationOps,
    {
        matmul_activation_grad_composed(self, a, ta, b, tb, z, act)
    }
}

/// [`MatmulOps::matmul_activation`] as a product and then an activation pass: the CPU
/// reference's, and the GPU's where its kernel cannot fuse them.
pub fn matmul_activation_composed<B: MatmulOps + ActivationOps + ?Sized>(
    be: &B,
    a: &B::Tensor,
    ta: Transpose,
    b: &B::Tensor,
    tb: Transpose,
    bias: Option<&B::Tensor>,
    act: Activation,
) -> Result<(B::Tensor, B::Tensor)> {
    let z = be.matmul(a, ta, b, tb, bias)?;
    let y = be.activation(act, &z)?;
    Ok((z, y))
}

/// [`MatmulOps::matmul_activation_grad`] as a product and then an activation-backward pass.
pub fn matmul_activation_grad_composed<B: MatmulOps + ActivationOps + ?Sized>(
    be: &B,
    a: &B::Tensor,
    ta: Transpose,
    b: &B::Tensor,
    tb: Transpose,
    z: &B::Tensor,
    act: Activation,
) -> Result<B::Tensor> {
    let dy = be.matmul(a, ta, b, tb, None)?;
    be.activation_backward(act, z, &dy)
}

/// `sums += ` the row sums of op(A), by a column-sum pass: [`MatmulOps::matmul_accumulate_row_sums`]
/// where no kernel sums them beside the product.
pub fn add_row_sums<B: ReduceOps + ?Sized>(
    be: &B,
    a: &B::Tensor,
    ta: Transpose,
    d: &MatmulDims,
    sums: &B::Tensor,
) -> Result<()> {
    let items = if d.a_broadcast { 1 } else { d.batch };
    match ta {
        // A is [.., M, K]: sum its last axis
        Transpose::No => be.sum_outer_inner(a, items, d.m, d.k, sums, true),
        // A is [.., K, M]: sum all but its last
        Transpose::Yes => be.sum_outer_inner(a, items * d.k, d.m, 1, sums, true),
    }
}

/// Checks the row-sum target of [`MatmulOps::matmul_accumulate_row_sums`]: M elements.
pub fn expect_row_sums(d: &MatmulDims, sums: &[usize]) -> Result<()> {
    if sums != [d.m] {
        return Err(Error::shape(
            "matmul_accumulate_row_sums",
            format!("row sums {sums:?} for a product of {} rows", d.m),
        ));
    }
    Ok(())
}

/// Shape check shared by every backend. Returns the sizes, or an error naming both shapes.
pub fn matmul_dims(
    op: &'static str,
    a: &[usize],
    ta: Transpose,
    b: &[usize],
    tb: Transpose,
) -> Result<MatmulDims> {
    let bad = |why: &str| {
        Error::shape(
            op,
            format!("A {a:?} (transpose {ta:?}) and B {b:?} (transpose {tb:?}): {why}"),
        )
    };
    let (batch_a, ar, ac) = match a.len() {
        2 => (1, a[0], a[1]),
        3 => (a[0], a[1], a[2]),
        _ => return Err(bad("A must be 2-D or 3-D")),
    };
    let (batch_b, br, bc, b_broadcast) = match b.len() {
        2 => (1, b[0], b[1], true),
        3 => (b[0], b[1], b[2], false),
        _ => return Err(bad("B must be 2-D or 3-D")),
    };
    let a_broadcast = a.len() == 2 && b.len() == 3;
    let b_broadcast = b_broadcast && a.len() == 3;
    if a.len() == 3 && b.len() == 3 && batch_b != batch_a {
        return Err(bad("batch sizes differ"));
    }
    let batch = batch_a.max(batch_b);
    let (m, ka) = if ta == Transpose::Yes { (ac, ar) } else { (ar, ac) };
    let (kb, n) = if tb == Transpose::Yes { (bc, br) } else { (br, bc) };
    if ka != kb {
        return Err(bad(&format!("inner sizes differ ({ka} vs {kb})")));
    }
    if m == 0 || n == 0 || ka == 0 {
        return Err(bad("empty matrix"));
    }
    Ok(MatmulDims { batch, m, n, k: ka, a_broadcast, b_broadcast })
}

/// Shape of the output of [`MatmulOps::matmul`].
pub fn matmul_out_shape(a: &[usize], b: &[usize], d: &MatmulDims) -> Vec<usize> {
    if a.len() == 3 || b.len() == 3 {
        vec![d.batch, d.m, d.n]
    } else {
        vec![d.m, d.n]
    }
}

/// Checks C for [`MatmulOps::matmul_accumulate`]; returns whether C sums over the batch.
pub fn check_accumulate_target(op: &'static str, d: &MatmulDims, c: &[usize]) -> Result<bool> {
    if c == [d.m, d.n] {
        Ok(d.batch > 1 || c.len() == 2)
    } else if c == [d.batch, d.m, d.n] {
        Ok(false)
    } else {
        Err(Error::shape(
            op,
            format!(
                "C has shape {c:?}, expected [{}, {}] or [{}, {}, {}]",
                d.m, d.n, d.batch, d.m, d.n
            ),
        ))
    }
}
