//! Bad input gives a clear error naming the problem, never a GPU fault or a panic.
mod common;
use common::gpu;
use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
use gpu_style::backend::{Conv1dSpec, Padding, TensorOps, Transpose};
use gpu_style::backend::{Conv1dOps, ElementwiseOps, MatmulOps};
use gpu_style::Error;

#[test]
fn matmul_shape_mismatch_names_op_and_shapes() {
    let g = gpu();
    let a = g.zeros(&[3, 4]).unwrap();
    let b = g.zeros(&[5, 6]).unwrap();
    let e = g.matmul(&a, Transpose::No, &b, Transpose::No, None).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, Error::Shape { op: "matmul", .. }), "{msg}");
    assert!(msg.contains("[3, 4]") && msg.contains("[5, 6]"), "{msg}");
}

#[test]
fn conv1d_bad_shapes_are_errors() {
    let g = gpu();
    let x = g.zeros(&[2, 3, 10]).unwrap();
    let w = g.zeros(&[4, 5, 3]).unwrap();
    let msg = g.conv1d(&x, &w, None, Conv1dSpec::default()).unwrap_err().to_string();
    assert!(msg.contains("conv1d") && msg.contains("[2, 3, 10]") && msg.contains("[4, 5, 3]"), "{msg}");
    let even = g.zeros(&[4, 3, 4]).unwrap();
    assert!(g.conv1d(&x, &even, None, Conv1dSpec::default()).unwrap_err().to_string().contains("even"));
    // reflect padding wider than the clip
    let wide = g.zeros(&[4, 3, 31]).unwrap();
    let msg = g.conv1d(&x, &wide, None, Conv1dSpec { padding: Padding::Reflect, dilation: 1 }).unwrap_err().to_string();
    assert!(msg.contains("reflect"), "{msg}");
}

#[test]
fn elementwise_mismatch_is_an_error() {
    let g = gpu();
    let a = g.zeros(&[7]).unwrap();
    let b = g.zeros(&[8]).unwrap();
    let msg = g.add(&a, &b).unwrap_err().to_string();
    assert!(msg.contains("add_scaled") && msg.contains("[7]") && msg.contains("[8]"), "{msg}");
    assert!(g.from_slice(&[1.0, 2.0], &[3]).is_err());
}

#[test]
fn unknown_device_lists_the_adapters() {
    let e = GpuBackend::new(&GpuOptions { device: Some("no-such-adapter-xyz".into()), ..Default::default() }).err().unwrap();
    let msg = e.to_string();
    assert!(msg.contains("no adapter matches 'no-such-adapter-xyz'") && msg.contains("0: "), "{msg}");
    let e = GpuBackend::new(&GpuOptions { device: Some("99".into()), ..Default::default() }).err().unwrap();
    assert!(e.to_string().contains("out of range"), "{e}");
}

#[test]
fn oversized_tensor_is_out_of_memory_error() {
    let g = gpu();
    let limit = g.limits().max_storage_buffer_binding_size as usize;
    let e = g.zeros(&[limit / 4 + 1024]).unwrap_err();
    assert!(matches!(e, Error::OutOfMemory { .. }), "{e}");
    assert!(e.to_string().contains("binding limit"), "{e}");
}
