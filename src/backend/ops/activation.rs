//! Pointwise activations. Backward takes the forward's input x (the cached activation).
use super::super::TensorOps;
use super::elementwise::ElementwiseOps;
use crate::error::Result;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activation {
    Relu,
    /// max(x, slope·x) for x < 0.
    LeakyRelu(f32),
    /// The exact (erf) form 0.5·x·(1 + erf(x/√2)), as PyTorch's default `nn.GELU()`, which MLD
    /// uses. erf is Abramowitz & Stegun 7.1.26 (absolute error below 1.5e-7) on both backends.
    Gelu,
    /// PyTorch's `Hardsigmoid`: relu6(x + 3) / 6, gradient 1/6 on (-3, 3) and 0 elsewhere.
    HardSigmoid,
}

impl Activation {
    /// The id passed to the WGSL kernel as its `ACT` override constant.
    pub fn kernel_id(self) -> u32 {
        match self {
            Activation::Relu => 0,
            Activation::LeakyRelu(_) => 1,
            Activation::Gelu => 2,
            Activation::HardSigmoid => 3,
        }
    }
    pub fn slope(self) -> f32 {
        if let Activation::LeakyRelu(s) = self {
            s
        } else {
            0.0
        }
    }
}

pub trait ActivationOps: TensorOps + ElementwiseOps {
    fn activation(&self, act: Activation, x: &Self::Tensor) -> Result<Self::Tensor>;
    /// `skip + act(x)`, a residual block's output, in one pass where the backend can. Its
    /// backward is the activation's, with dL/dskip = dL/dy.
    fn add_activation(
        &self,
        act: Activation,
        skip: &Self::Tensor,
        x: &Self::Tensor,
    ) -> Result<Self::Tensor> {
        self.add(skip, &self.activation(act, x)?)
    }
    /// dL/dx from the forward input x and dL/dy.
    fn activation_backward(
        &self,
        act: Activation,
        x: &Self::Tensor,
        dy: &Self::Tensor,
    ) -> Result<Self::Tensor>;
}
