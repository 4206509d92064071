//! Kernel development probe: GFLOP/s of one matmul shape on the selected adapter, for each
//! variant named on the command line. With GPU_STYLE_WGSL_DIR=wgsl the kernels are read from
//! disk, so an edited kernel is measured without rebuilding.
//!
//! cargo run --release --example matmul_probe -- M K N vec4|texture|scalar|tiled [NN|NT|TN] [BATCH]
use gpu_style::backend::gpu::{GpuBackend, GpuOptions, KernelChoice, MatmulChoice};
use gpu_style::backend::ops::matmul::Transpose;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (m, k, n) = (num(0, 1024), num(1, 1024), num(2, 1024));
    let variant = args.get(3).map(String::as_str).unwrap_or("vec4");
    let trans = args.get(4).map(String::as_str).unwrap_or("NN");
    let t = |c: u8| if c == b'T' { Transpose::Yes } else { Transpose::No };
    let (ta, tb) = (t(trans.as_bytes()[0]), t(trans.as_bytes()[1]));
    let matmul = match variant {
        "scalar" => MatmulChoice::Scalar,
        "tiled" => MatmulChoice::Tiled,
        "texture" => MatmulChoice::Texture,
        _ => MatmulChoice::Vec4,
    };
    let probe = GpuBackend::new(&GpuOptions::default())?;
    // the named variant on every shape: no size threshold, no narrow products sent elsewhere
    let kernels = KernelChoice {
        matmul,
        texture_min_work: 0,
        narrow_on_buffer_kernels: false,
        ..probe.kernels()
    };
    drop(probe);
    let be = GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..GpuOptions::default() })?;
    let batch = num(5, 1);
    let gflops = gpu_style::bench::batched_matmul_gflops(&be, batch, m, k, n, ta, tb, 2.0)?;
    println!("{batch}x {m}x{k}x{n} {trans} {variant}: {gflops:.2} GFLOP/s");
    Ok(())
}
