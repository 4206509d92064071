//! Launcher for wgsl/elementwise.wgsl.
use super::super::{GpuBackend, GpuTensor};
use super::vec4_entry;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::{expect_same_numel, ElementwiseOps, TensorMeta};
use crate::error::Result;

const A: u32 = 1;
const B: u32 = 2;
const C: u32 = 3;
const Y: u32 = 4;
const Y2: u32 = 5;

super::uniform!(ElementwiseParams mirrors "elementwise"::"Params" {
    n: u32,
    s: f32,
    /// add_broadcast: the numel of b
    period: u32,
    _pad1: u32,
});

fn params(n: usize, s: f32) -> ElementwiseParams {
    ElementwiseParams { n: n as u32, s, ..Default::default() }
}

fn kernel(entry: &'static str) -> KernelId {
    KernelId::new("elementwise", entry)
}

pub(crate) fn fill(be: &GpuBackend, t: &GpuTensor, value: f32) -> Result<()> {
    let n = t.numel();
    be.launch(&kernel("fill"), &params(n, value), &[(Y, t.buffer())], be.grid_elementwise(n))
}

impl ElementwiseOps for GpuBackend {
    fn add_scaled(&self, a: &GpuTensor, b: &GpuTensor, s: f32) -> Result<GpuTensor> {
        let n = expect_same_numel("add_scaled", a.shape(), b.shape())?;
        let y = self.empty(a.shape(), "add_scaled output")?;
        // the most frequent elementwise op of every model
        let (name, count) = vec4_entry("add_scaled", "add_scaled4", n);
        self.launch(
            &kernel(name),
            &params(count, s),
            &[(A, a.buffer()), (B, b.buffer()), (Y, y.buffer())],
            self.grid_elementwise(count),
        )?;
        Ok(y)
    }

    fn add_scaled_backward(&self, dy: &GpuTensor, s: f32) -> Result<(GpuTensor, GpuTensor)> {
        let n = dy.numel();
        let (da, db) =
            (self.empty(dy.shape(), "add_scaled da")?, self.empty(dy.shape(), "add_scaled db")?);
        self.launch(
            &kernel("add_scaled_backward"),
            &params(n, s),
            &[(A, dy.buffer()), (Y, da.buffer()), (Y2, db.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok((da, db))
    }

    fn mul(&self, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
        let n = expect_same_numel("mul", a.shape(), b.shape())?;
        let y = self.empty(a.shape(), "mul output")?;
        self.launch(
            &kernel("mul"),
            &params(n, 1.0),
            &[(A, a.buffer()), (B, b.buffer()), (Y, y.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok(y)
    }

    fn mul_backward(
        &self,
        a: &GpuTensor,
        b: &GpuTensor,
        dy: &GpuTensor,
    ) -> Result<(GpuTensor, GpuTensor)> {
        let n = expect_same_numel("mul_backward", a.shape(), b.shape())?;
        expect_same_numel("mul_backward", a.shape(), dy.shape())?;
        let (da, db) = (self.empty(a.shape(), "mul da")?, self.empty(a.shape(), "mul db")?);
        self.launch(
            &kernel("mul_backward"),
            &params(n, 1.0),
            &[
                (A, a.buffer()),
                (B, b.buffer()),
                (C, dy.buffer()),
                (Y, da.buffer()),
                (Y2, db.buffer()),
            ],
            self.grid_elementwise(n),
        )?;
        Ok((da, db))
    }

    fn scale(&self, a: &GpuTensor, s: f32) -> Result<GpuTensor> {
        let n = a.numel();
        let y = self.empty(a.shape(), "scale output")?;
        self.launch(
            &kernel("scale"),
            &params(n, s),
            &[(A, a.buffer()), (Y, y.buffer())],
            self.grid_elementwise(n),
        )?;
        Ok(y)
    }

    fn accumulate(&self, y: &GpuTensor, x: &GpuTensor, s: f32) -> Result<()> {
        let n = expect_same_numel("accumulate", y.shape(), x.shape())?;
        self.launch(
            &kernel("accumulate"),
            &params(n, s),
            &[(A, x.buffer()), (Y, y.buffer())],
            self.grid_elementwise(n),
        )
    }
}
