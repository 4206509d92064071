//! Mixing over the nodes of a skeleton graph: the node half of a graph convolution (Motion
//! Puzzle style), and, with one slice, pooling and unpooling over body-part groups.
//!
//! x is [R, N_in, K·C]: for every row r (a batch item and frame) and input node j, K channel
//! blocks of C, one per adjacency slice k (a linear layer makes them, C_out·K channels).
//! y[r, i, c] = Σ_k Σ_j A[k, i, j] · M[k, i, j] · x[r, j, k·C + c], with A the fixed, degree-
//! normalised adjacency [K, N_out, N_in] and M the learnable edge importance of the same shape.
//! Backward: dx[r, j, k·C + c] = Σ_i A·M[k, i, j] · dy[r, i, c] and
//! dM[k, i, j] += A[k, i, j] · Σ_r Σ_c dy[r, i, c] · x[r, j, k·C + c].
use super::super::TensorOps;
use crate::error::{Error, Result};

pub trait GraphOps: TensorOps {
    fn graph_mix(
        &self,
        x: &Self::Tensor,
        adjacency: &Self::Tensor,
        importance: &Self::Tensor,
    ) -> Result<Self::Tensor>;
    /// Returns dL/dx; with `d_importance`, adds dL/dM into it.
    fn graph_mix_backward(
        &self,
        x: &Self::Tensor,
        adjacency: &Self::Tensor,
        importance: &Self::Tensor,
        dy: &Self::Tensor,
        d_importance: Option<&Self::Tensor>,
    ) -> Result<Self::Tensor>;
}

/// Sizes of one graph_mix call.
#[derive(Clone, Copy, Debug)]
pub struct GraphDims {
    pub rows: usize,
    pub slices: usize,
    pub nodes_out: usize,
    pub nodes_in: usize,
    pub channels: usize,
}

pub fn graph_dims(
    op: &'static str,
    x: &[usize],
    adjacency: &[usize],
    importance: &[usize],
) -> Result<GraphDims> {
    if adjacency.len() != 3 || importance != adjacency {
        return Err(Error::shape(op, format!("adjacency {adjacency:?} and importance {importance:?} must both be [K, N_out, N_in]")));
    }
    let (k, n_out, n_in) = (adjacency[0], adjacency[1], adjacency[2]);
    if x.len() != 3 || x[1] != n_in || k == 0 || !x[2].is_multiple_of(k) {
        return Err(Error::shape(op, format!("x {x:?} must be [R, {n_in}, K·C] with K = {k}")));
    }
    Ok(GraphDims { rows: x[0], slices: k, nodes_out: n_out, nodes_in: n_in, channels: x[2] / k })
}
