//! How a GPU backend is opened, and the one place where the `GPU_STYLE_*` variables that tune
//! it are read ([`GpuOptions::from_env`], which `Default` calls). The README lists them.
use std::path::PathBuf;

use super::{KernelChoice, MatmulChoice};

/// The environment variables read here, with what each does (printed by the README).
pub const VARIABLES: [(&str, &str); 11] = [
    ("GPU_STYLE_DEVICE", "adapter to use: an index or part of a name from `gpu-style devices`"),
    ("GPU_STYLE_MATMUL", "matmul kernel: scalar, vec4, tiled, texture or autotune (default: by adapter type)"),
    ("GPU_STYLE_DIRECT_CONV", "1: direct conv1d kernels instead of im2col + matmul"),
    ("GPU_STYLE_COMPOSED_ATTENTION", "1: attention as batched matmuls and a softmax instead of the fused kernels of CPU-type adapters"),
    ("GPU_STYLE_F16", "matmul: matmuls (and conv1d, attention through them) in f16 storage, f32 sums, where the adapter has SHADER_F16"),
    ("GPU_STYLE_SYNC", "1: wait for the device after every op (to find a failing kernel)"),
    ("GPU_STYLE_BOUNDS_CHECKS", "1: compile kernels with the shader compiler's bounds checks"),
    ("GPU_STYLE_LOG_FIRST_DISPATCH", "1: print each pipeline's first-dispatch (compile) time"),
    ("GPU_STYLE_CACHE_DIR", "pipeline and autotune cache folder (default: $XDG_CACHE_HOME/gpu-style or ~/.cache/gpu-style)"),
    ("GPU_STYLE_NO_PIPELINE_CACHE", "1: do not read or write the on-disk pipeline cache"),
    ("GPU_STYLE_WGSL_DIR", "read the kernels' WGSL from this folder at run time (kernel development)"),
];

/// Options for opening a device.
#[derive(Clone, Debug)]
pub struct GpuOptions {
    /// Adapter index or name part; None picks the fastest adapter.
    pub device: Option<String>,
    /// Skip the on-disk Vulkan pipeline cache (for measuring cold starts).
    pub no_disk_cache: bool,
    /// Kernel variants; None picks them for the adapter (see [`KernelChoice::for_adapter`]),
    /// with `matmul`, `direct_conv` and `composed_attention` applied.
    pub kernels: Option<KernelChoice>,
    /// A matmul kernel forced over the adapter's choice.
    pub matmul: Option<MatmulChoice>,
    /// Direct conv1d kernels instead of im2col + matmul.
    pub direct_conv: bool,
    /// Attention as batched matmuls and a softmax, where the adapter's choice fuses it.
    pub composed_attention: bool,
    /// Matmuls in f16 storage with f32 sums, where the adapter has SHADER_F16.
    pub f16_matmul: bool,
    /// Wait for the device after every op, so that an error names its kernel.
    pub sync_each_op: bool,
    /// Compile kernels with naga's bounds checks (off by default: see `pipelines.rs`).
    pub bounds_checks: bool,
    /// Print the time of each pipeline's first dispatch.
    pub log_first_dispatch: bool,
    /// Where the pipeline and autotune caches live; None: nowhere (no home folder).
    pub cache_dir: Option<PathBuf>,
    /// Read the WGSL sources from this folder instead of the embedded ones.
    pub wgsl_dir: Option<PathBuf>,
}

impl Default for GpuOptions {
    /// The options the environment sets ([`GpuOptions::from_env`]).
    fn default() -> Self {
        GpuOptions::from_env()
    }
}

impl GpuOptions {
    /// Every option from its `GPU_STYLE_*` variable ([`VARIABLES`]); unset variables leave the
    /// defaults. An unknown `GPU_STYLE_MATMUL` is reported on stderr and ignored.
    pub fn from_env() -> Self {
        let set = |name: &str| std::env::var_os(name).is_some_and(|v| !v.is_empty() && v != "0");
        let matmul = std::env::var("GPU_STYLE_MATMUL").ok().and_then(|v| match v.as_str() {
            "scalar" => Some(MatmulChoice::Scalar),
            "vec4" => Some(MatmulChoice::Vec4),
            "tiled" => Some(MatmulChoice::Tiled),
            "texture" => Some(MatmulChoice::Texture),
            "autotune" => Some(MatmulChoice::Autotune),
            other => {
                eprintln!("gpu-style: GPU_STYLE_MATMUL={other:?} is not scalar, vec4, tiled, texture or autotune; ignored");
                None
            }
        });
        let cache_dir = std::env::var_os("GPU_STYLE_CACHE_DIR")
            .map(PathBuf::from)
            .or_else(|| {
                std::env::var_os("XDG_CACHE_HOME").map(|d| PathBuf::from(d).join("gpu-style"))
            })
            .or_else(|| {
                std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache").join("gpu-style"))
            });
        GpuOptions {
            device: std::env::var("GPU_STYLE_DEVICE").ok().filter(|d| !d.is_empty()),
            no_disk_cache: set("GPU_STYLE_NO_PIPELINE_CACHE"),
            kernels: None,
            matmul,
            direct_conv: set("GPU_STYLE_DIRECT_CONV"),
            composed_attention: set("GPU_STYLE_COMPOSED_ATTENTION"),
            f16_matmul: std::env::var("GPU_STYLE_F16").is_ok_and(|v| {
                let on = v.split(',').any(|op| op.trim() == "matmul");
                if !on && !v.is_empty() && v != "0" {
                    eprintln!("gpu-style: GPU_STYLE_F16={v:?} names no op with an f16 kernel (matmul); ignored");
                }
                on
            }),
            sync_each_op: set("GPU_STYLE_SYNC"),
            bounds_checks: set("GPU_STYLE_BOUNDS_CHECKS"),
            log_first_dispatch: set("GPU_STYLE_LOG_FIRST_DISPATCH"),
            cache_dir,
            wgsl_dir: std::env::var_os("GPU_STYLE_WGSL_DIR").map(PathBuf::from),
        }
    }

    /// The environment's options on `device` where one is given (a command-line flag), else on
    /// the environment's.
    pub fn on_device(device: Option<String>) -> Self {
        let env = GpuOptions::from_env();
        GpuOptions { device: device.or(env.device.clone()), ..env }
    }
}
