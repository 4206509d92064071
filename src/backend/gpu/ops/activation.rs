//! Launcher for wgsl/activation.wgsl: one pipeline per activation through the ACT constant, and
//! the vec4 entry points where the element count is a multiple of 4.
use super::super::{GpuBackend, GpuTensor};
use super::vec4_entry;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::{expect_same_numel, Activation, ActivationOps, ElementwiseOps, TensorMeta};
use crate::error::Result;

super::uniform!(ActivationParams mirrors "activation"::"Params" { n: u32, slope: f32, _pad0: u32, _pad1: u32 });

fn kernel(entry: &'static str, act: Activation) -> KernelId {
    KernelId::new("activation", entry).with("ACT", act.kernel_id() as f64)
}

impl ActivationOps for GpuBackend {
    fn activation(&self, act: Activation, x: &GpuTensor) -> Result<GpuTensor> {
        let n = x.numel();
        let y = self.empty(x.shape(), "activation output")?;
        let (name, count) = vec4_entry("activation_forward", "activation_forward4", n);
        let p = ActivationParams { n: count as u32, slope: act.slope(), ..Default::default() };
        self.launch(
            &kernel(name, act),
            &p,
            &[(1, x.buffer()), (3, y.buffer())],
            self.grid_elementwise(count),
        )?;
        Ok(y)
    }

    fn add_activation(
        &self,
        act: Activation,
        skip: &GpuTensor,
        x: &GpuTensor,
    ) -> Result<GpuTensor> {
        let n = expect_same_numel("add_activation", skip.shape(), x.shape())?;
        if !n.is_multiple_of(4) {
            return self.add(skip, &self.activation(act, x)?);
        }
        let y = self.empty(x.shape(), "add_activation output")?;
        let p = ActivationParams { n: (n / 4) as u32, slope: act.slope(), ..Default::default() };
        self.launch(
            &kernel("add_activation_forward4", act),
            &p,
            &[(1, x.buffer()), (2, skip.buffer()), (3, y.buffer())],
            self.grid_elementwise(n / 4),
        )?;
        Ok(y)
    }

    fn activation_backward(
        &self,
        act: Activation,
        x: &GpuTensor,
        dy: &GpuTensor,
    ) -> Result<GpuTensor> {
        let n = expect_same_numel("activation_backward", x.shape(), dy.shape())?;
        let dx = self.empty(x.shape(), "activation dx")?;
        let (name, count) = vec4_entry("activation_backward", "activation_backward4", n);
        let p = ActivationParams { n: count as u32, slope: act.slope(), ..Default::default() };
        self.launch(
            &kernel(name, act),
            &p,
            &[(1, x.buffer()), (2, dy.buffer()), (3, dx.buffer())],
            self.grid_elementwise(count),
        )?;
        Ok(dx)
    }
}
