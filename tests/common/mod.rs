//! Shared by the test binaries: one GPU backend per binary (pipelines compile once), random
//! inputs, and comparisons with stated tolerances.
#![allow(dead_code)]
use std::sync::OnceLock;

use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::gpu::{GpuBackend, GpuOptions, KernelChoice, MatmulChoice};
use gpu_style::backend::TensorOps;
use gpu_style::rng::Rng;

/// The GPU every test runs on. There is no silent skip: without a Vulkan adapter the tests fail
/// with the install hint, as CI must.
pub fn gpu() -> &'static GpuBackend {
    static GPU: OnceLock<GpuBackend> = OnceLock::new();
    GPU.get_or_init(|| match GpuBackend::new(&GpuOptions::default()) {
        Ok(g) => {
            eprintln!("GPU tests run on: {}", g.device_name());
            g
        }
        Err(e) => panic!("GPU tests need a Vulkan adapter: {e}"),
    })
}

/// The same adapter with the simple kernel variants (scalar matmul, direct conv), so that those
/// paths stay tested although the default choice rarely takes them.
pub fn gpu_simple_kernels() -> &'static GpuBackend {
    static GPU: OnceLock<GpuBackend> = OnceLock::new();
    GPU.get_or_init(|| {
        // a cap of 3 workgroups makes every elementwise kernel loop many times
        let kernels = KernelChoice {
            matmul: MatmulChoice::Scalar,
            conv_as_matmul: false,
            elementwise_max_workgroups: 3,
            texture_min_work: 0,
            narrow_on_buffer_kernels: false,
            f16_matmul: false,
            fused_attention: false,
        };
        GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..Default::default() })
            .expect("GPU tests need a Vulkan adapter")
    })
}

/// The same adapter with the GPU variants (workgroup-memory tiled matmul), so they are tested
/// here although lavapipe does not pick them.
pub fn gpu_tiled_kernels() -> &'static GpuBackend {
    static GPU: OnceLock<GpuBackend> = OnceLock::new();
    GPU.get_or_init(|| {
        let kernels = KernelChoice {
            matmul: MatmulChoice::Tiled,
            conv_as_matmul: true,
            elementwise_max_workgroups: u32::MAX,
            texture_min_work: 0,
            narrow_on_buffer_kernels: false,
            f16_matmul: false,
            fused_attention: false,
        };
        GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..Default::default() })
            .expect("GPU tests need a Vulkan adapter")
    })
}

/// The same adapter with the texture matmul on every shape it can run (no size threshold), so
/// small awkward shapes exercise its padding and edges.
pub fn gpu_texture_kernels() -> &'static GpuBackend {
    static GPU: OnceLock<GpuBackend> = OnceLock::new();
    GPU.get_or_init(|| {
        let kernels = KernelChoice {
            matmul: MatmulChoice::Texture,
            conv_as_matmul: true,
            elementwise_max_workgroups: 1024,
            texture_min_work: 0,
            narrow_on_buffer_kernels: false,
            f16_matmul: false,
            fused_attention: true,
        };
        GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..Default::default() })
            .expect("GPU tests need a Vulkan adapter")
    })
}

/// The same adapter choosing matmul kernels by measurement.
pub fn gpu_autotuned() -> &'static GpuBackend {
    static GPU: OnceLock<GpuBackend> = OnceLock::new();
    GPU.get_or_init(|| {
        let kernels = KernelChoice {
            matmul: MatmulChoice::Autotune,
            conv_as_matmul: true,
            elementwise_max_workgroups: 1024,
            texture_min_work: 0,
            narrow_on_buffer_kernels: false,
            f16_matmul: false,
            fused_attention: true,
        };
        GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..Default::default() })
            .expect("GPU tests need a Vulkan adapter")
    })
}

/// The default kernels with matmuls in f16 storage and f32 sums, where the adapter has
/// SHADER_F16 (the backend turns it off where not: see `kernels().f16_matmul`).
pub fn gpu_f16_matmul() -> &'static GpuBackend {
    static GPU: OnceLock<GpuBackend> = OnceLock::new();
    GPU.get_or_init(|| {
        let kernels = KernelChoice { f16_matmul: true, ..gpu().kernels() };
        GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..Default::default() })
            .expect("GPU tests need a Vulkan adapter")
    })
}

pub fn cpu() -> CpuBackend {
    CpuBackend::new()
}

pub fn random(seed: u64, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    Rng::new(seed).vec_uniform(n, lo, hi)
}

/// Asserts |a − b| ≤ atol + rtol·max(|a|, |b|) elementwise, naming the first bad index.
#[track_caller]
pub fn assert_close(what: &str, a: &[f32], b: &[f32], rtol: f32, atol: f32) {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    let mut worst = (0usize, 0.0f32);
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        assert!(x.is_finite() == y.is_finite(), "{what}[{i}]: {x} vs {y}");
        let err = (x - y).abs();
        let tol = atol + rtol * x.abs().max(y.abs());
        if err > tol {
            panic!("{what}[{i}]: {x} vs {y} (|diff| {err:e} > tol {tol:e}), of {} values", a.len());
        }
        if err > worst.1 {
            worst = (i, err);
        }
    }
}

/// Central finite differences of L(x) = Σ r·f(x) (f32 forward, f64 accumulation) against an
/// analytic gradient, with step h; tolerance |fd − g| ≤ 2e-3 + 1e-2·|g|.
#[track_caller]
pub fn fd_check(
    name: &str,
    h: f32,
    x0: &[f32],
    r: &[f32],
    f: impl Fn(&[f32]) -> Vec<f32>,
    analytic: &[f32],
) {
    assert_eq!(x0.len(), analytic.len(), "{name}: gradient length");
    let project = |y: Vec<f32>| y.iter().zip(r).map(|(a, b)| *a as f64 * *b as f64).sum::<f64>();
    for j in 0..x0.len() {
        let mut x = x0.to_vec();
        x[j] = x0[j] + h;
        let lp = project(f(&x));
        x[j] = x0[j] - h;
        let lm = project(f(&x));
        let fd = ((lp - lm) / (2.0 * h as f64)) as f32;
        let a = analytic[j];
        assert!(
            (fd - a).abs() <= 2e-3 + 1e-2 * a.abs(),
            "{name}: d/dx[{j}] finite difference {fd} vs backward {a}"
        );
    }
}

/// Tolerances of the kernel tests unless a case states otherwise: |gpu − cpu| ≤ 1e-5 +
/// 1e-4·|value| (sums over thousands of terms are reassociated differently, so reductions get
/// an absolute 1e-4).
pub const RTOL: f32 = 1e-4;
pub const ATOL: f32 = 1e-5;

/// A tensor of `shape` with values uniform in [-1, 1].
pub fn t<B: gpu_style::backend::Backend>(be: &B, seed: u64, shape: &[usize]) -> B::Tensor {
    tr(be, seed, shape, -1.0, 1.0)
}

/// A tensor of `shape` with values uniform in [lo, hi].
pub fn tr<B: gpu_style::backend::Backend>(
    be: &B,
    seed: u64,
    shape: &[usize],
    lo: f32,
    hi: f32,
) -> B::Tensor {
    be.from_slice(&random(seed, shape.iter().product(), lo, hi), shape).unwrap()
}

pub fn read<B: gpu_style::backend::Backend>(be: &B, x: &B::Tensor) -> Vec<f32> {
    be.to_vec(x).unwrap()
}

/// A tensor on the CPU reference.
pub fn c(data: &[f32], shape: &[usize]) -> <CpuBackend as gpu_style::backend::TensorOps>::Tensor {
    gpu_style::backend::TensorOps::from_slice(&cpu(), data, shape).unwrap()
}

/// The outputs of one case run on both backends, compared one by one.
#[track_caller]
pub fn compare(name: &str, gpu_out: Vec<Vec<f32>>, cpu_out: Vec<Vec<f32>>, rtol: f32, atol: f32) {
    assert_eq!(gpu_out.len(), cpu_out.len());
    for (i, (g, c)) in gpu_out.iter().zip(&cpu_out).enumerate() {
        assert_close(&format!("{name} output {i}"), g, c, rtol, atol);
    }
}

/// [`fd_check`] with the kernel tests' step, h = 1e-2.
#[track_caller]
pub fn check(name: &str, x0: &[f32], r: &[f32], f: impl Fn(&[f32]) -> Vec<f32>, analytic: &[f32]) {
    fd_check(name, 1e-2, x0, r, f, analytic)
}
