//! Which adapter ran the tests (CI prints it).
use crate::common::*;

#[test]
fn adapter_is_vulkan_and_printed() {
    let g = gpu();
    println!(
        "adapter that ran the tests: {}",
        gpu_style::backend::gpu::device::describe(g.adapter_info())
    );
    assert_eq!(g.adapter_info().backend, wgpu::Backend::Vulkan);
}
