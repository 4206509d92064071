//! Launcher for wgsl/layout.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::TensorMeta;
use crate::error::{Error, Result};

/// [a, b, c] → [b, a, c]. Its backward is the same call on the gradient.
pub(crate) fn swap01(be: &GpuBackend, x: &GpuTensor) -> Result<GpuTensor> {
    let s = x.shape();
    if s.len() != 3 {
        return Err(Error::shape("swap01", format!("expected a 3-D tensor, got {s:?}")));
    }
    let y = be.empty(&[s[1], s[0], s[2]], "swap01 output")?;
    be.launch(&KernelId::new("layout", "swap01"), &[s[0] as u32, s[1] as u32, s[2] as u32, 0], &[(1, x.buffer()), (2, y.buffer())], grid_1d(s[0] * s[1], 64))?;
    Ok(y)
}
