use super::{CpuBackend, CpuTensor};
use crate::backend::{expect_same_numel, Activation, ActivationOps, TensorMeta};
use crate::error::Result;

/// erf by Abramowitz & Stegun 7.1.26; `wgsl/activation.wgsl` uses the same polynomial.
fn erf(x: f32) -> f32 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = ((((1.061_405_4 * t - 1.453_152_1) * t + 1.421_413_8) * t - 0.284_496_74) * t
        + 0.254_829_6)
        * t;
    let y = 1.0 - poly * (-x * x).exp();
    if x < 0.0 {
        -y
    } else {
        y
    }
}

/// Returns (f(x), f'(x)) for one element.
pub fn activation_scalar(act: Activation, x: f32) -> (f32, f32) {
    match act {
        Activation::Relu => {
            if x > 0.0 {
                (x, 1.0)
            } else {
                (0.0, 0.0)
            }
        }
        Activation::LeakyRelu(s) => {
            if x > 0.0 {
                (x, 1.0)
            } else {
                (s * x, s)
            }
        }
        Activation::Gelu => {
            let cdf = 0.5 * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2));
            let pdf = (-0.5 * x * x).exp() * 0.398_942_3;
            (x * cdf, cdf + x * pdf)
        }
        Activation::HardSigmoid => {
            let y = ((x + 3.0).clamp(0.0, 6.0)) / 6.0;
            (y, if x > -3.0 && x < 3.0 { 1.0 / 6.0 } else { 0.0 })
        }
    }
}

impl ActivationOps for CpuBackend {
    fn activation(&self, act: Activation, x: &CpuTensor) -> Result<CpuTensor> {
        Ok(self.tensor(x.read().iter().map(|&v| activation_scalar(act, v).0).collect(), x.shape()))
    }
    fn activation_backward(
        &self,
        act: Activation,
        x: &CpuTensor,
        dy: &CpuTensor,
    ) -> Result<CpuTensor> {
        expect_same_numel("activation_backward", x.shape(), dy.shape())?;
        let dx = x
            .read()
            .iter()
            .zip(dy.read().iter())
            .map(|(&v, &g)| g * activation_scalar(act, v).1)
            .collect();
        Ok(self.tensor(dx, x.shape()))
    }
}
