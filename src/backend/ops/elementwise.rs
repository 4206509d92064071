//! Elementwise arithmetic. Each forward has its backward next to it.
use super::super::TensorOps;
use crate::error::Result;

pub trait ElementwiseOps: TensorOps {
    /// `a + b`.
    fn add(&self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor> {
        self.add_scaled(a, b, 1.0)
    }
    /// `a + s·b`: plain add (s = 1) and the residual add of Motion Puzzle's blocks (s = 0.1).
    fn add_scaled(&self, a: &Self::Tensor, b: &Self::Tensor, s: f32) -> Result<Self::Tensor>;
    /// Backward of `a + s·b`: returns (dL/da, dL/db) = (dy, s·dy).
    fn add_scaled_backward(
        &self,
        dy: &Self::Tensor,
        s: f32,
    ) -> Result<(Self::Tensor, Self::Tensor)>;
    /// `a ⊙ b`.
    fn mul(&self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor>;
    /// Backward of `a ⊙ b`: returns (dy ⊙ b, dy ⊙ a).
    fn mul_backward(
        &self,
        a: &Self::Tensor,
        b: &Self::Tensor,
        dy: &Self::Tensor,
    ) -> Result<(Self::Tensor, Self::Tensor)>;
    /// `s·a`. Its backward is `scale(dy, s)`.
    fn scale(&self, a: &Self::Tensor, s: f32) -> Result<Self::Tensor>;
    /// `y += s·x` in place: how gradients are accumulated.
    fn accumulate(&self, y: &Self::Tensor, x: &Self::Tensor, s: f32) -> Result<()>;
}
