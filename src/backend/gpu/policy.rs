//! The dispatch policy: which kernel variant runs each op family on this kind of adapter.
//! Every variant is tested against the CPU reference; `GpuOptions` may force one.
/// How matmuls pick their kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum MatmulChoice {
    /// wgsl/matmul.wgsl: scalar loads, 4×4 outputs per invocation.
    Scalar,
    /// wgsl/matmul_vec4.wgsl where sizes are multiples of 4 (else Scalar): for CPU-type adapters.
    Vec4,
    /// wgsl/matmul_tiled.wgsl: workgroup-memory tiles, for GPUs.
    Tiled,
    /// wgsl/matmul_texture.wgsl (operands packed into textures, shared through subgroup
    /// shuffles) where the adapter has 8-lane subgroups and the work is at least
    /// [`KernelChoice::texture_min_work`]; else Vec4 (or Scalar). For CPU-type adapters.
    Texture,
    /// Measure the candidates once per shape bucket and keep the fastest (see `autotune.rs`).
    Autotune,
}

/// Which kernel variant runs each op family. Every variant is tested against the CPU reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct KernelChoice {
    pub matmul: MatmulChoice,
    /// Lower conv1d to im2col + matmul (else the direct kernels of wgsl/conv1d.wgsl).
    pub conv_as_matmul: bool,
    /// Most workgroups an elementwise kernel is launched with; past it, invocations loop.
    pub elementwise_max_workgroups: u32,
    /// Under [`MatmulChoice::Texture`], the smallest batch·m·n·k that takes the texture kernel:
    /// below it, packing the operands costs more than the faster loop saves.
    pub texture_min_work: u64,
    /// Under [`MatmulChoice::Texture`], send narrow products (N ≤ 16, M ≤ 16, or batched with
    /// K ≤ 32) to the buffer kernels, which beat the padded texture kernel there (measurements
    /// at `narrow_variant` in ops/matmul.rs). Tests of the texture kernel turn it off.
    pub narrow_on_buffer_kernels: bool,
    /// Matmuls (and the convolutions and attention products lowered to them) store their
    /// operands in f16 and sum in f32 (wgsl/matmul_f16.wgsl). Off by default on every adapter,
    /// f32 being the reference: GPU_STYLE_F16=matmul turns it on where the adapter has
    /// SHADER_F16 ([`GpuOptions`](super::GpuOptions)' `f16_matmul`).
    pub f16_matmul: bool,
    /// Multi-head attention's core as three fused kernels (wgsl/attention_fused.wgsl) where the
    /// adapter has 8-lane subgroups and the head width is at most 32, instead of batched
    /// matmuls with a softmax between them. On by default on CPU-type adapters, where the
    /// composed form's per-head packs and passes cost more than its products
    /// (GPU_STYLE_COMPOSED_ATTENTION=1 turns it off); GPUs keep the composed form.
    pub fused_attention: bool,
}

impl KernelChoice {
    /// The variants for this kind of adapter. On lavapipe (CPU type) the vec4 matmul measured
    /// about 2× the scalar one and 1.5-2× the tiled one (barriers and workgroup memory cost more
    /// than they save there); GPUs get the workgroup-memory tiles. Conv-as-matmul measured about
    /// 3.4× the direct conv at f_δ's shapes on lavapipe ([`GpuOptions`]' `matmul` and
    /// `direct_conv`, from GPU_STYLE_MATMUL and GPU_STYLE_DIRECT_CONV, override). On CPU-type adapters each
    /// workgroup costs about 1.5 µs to schedule, so elementwise kernels run a few workgroups per
    /// driver thread that loop ([`cpu_elementwise_workgroups`]); GPUs get one invocation per
    /// element.
    pub fn for_adapter(info: &wgpu::AdapterInfo) -> Self {
        let cpu_type = info.device_type == wgpu::DeviceType::Cpu;
        let matmul = if cpu_type { MatmulChoice::Texture } else { MatmulChoice::Tiled };
        KernelChoice {
            matmul,
            conv_as_matmul: true,
            elementwise_max_workgroups: if cpu_type {
                cpu_elementwise_workgroups()
            } else {
                u32::MAX
            },
            texture_min_work: TEXTURE_MIN_WORK,
            narrow_on_buffer_kernels: true,
            f16_matmul: false,
            fused_attention: cpu_type,
        }
    }
}

/// Smallest batch·m·n·k for the texture matmul on CPU-type adapters. Measured on lavapipe
/// (2 cores, examples/matmul_probe.rs): at 64³ the vec4 kernel is still 15% faster (packing
/// both operands costs more than the faster loop saves); from 64×128×128 on the texture kernel
/// wins (5.1 against 4.6 GFLOP/s, 15 against 5 at 1920×256×256, 19.5 against 5.5 at 1024³).
pub const TEXTURE_MIN_WORK: u64 = 1 << 19;

/// lavapipe's worker threads per core, set through `LP_NUM_THREADS` before the first Vulkan
/// instance where the user has not set it ([`configure_lavapipe_threads`]; Mesa's own default is
/// one per core). lavapipe hands each worker one contiguous share of a dispatch's workgroups, and
/// the dispatch ends with its slowest share, so with one worker per core a core that is busy
/// with anything else (lavapipe's queue thread, our recording, another process, a host that
/// takes the virtual CPU away) stalls every dispatch; with more workers than cores the OS
/// scheduler balances the shares across the cores. Measured on lavapipe (2 cores, 2026-12-25,
/// `examples/profile_step`, alternating rounds): the f_δ step with 2 threads 33.0–44.9 ms
/// (median 41.9, eight rounds) against 23.8–30.0 (25.4) with 6; 4, 6, 8 and 12 threads within
/// noise of one another (three rounds); the manifold step 154–226 ms with 2 against 144–162 with
/// 6 (three rounds). At quiet moments the counts are even (f_δ 24.7 against 23.1 ms).
pub const LAVAPIPE_THREADS_PER_CORE: usize = 3;

/// The most workers [`configure_lavapipe_threads`] asks for, on machines with many cores (not
/// measured there).
const LAVAPIPE_MAX_THREADS: usize = 32;

/// Sets `LP_NUM_THREADS` to [`LAVAPIPE_THREADS_PER_CORE`] per core unless it is set already:
/// lavapipe reads it when Vulkan enumerates its device, so this runs before every instance is
/// created (`device::instance`), once per process, under a lock that keeps two first instances
/// from racing on the environment. Other drivers ignore the variable.
pub fn configure_lavapipe_threads() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("LP_NUM_THREADS").is_none() {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let threads = (LAVAPIPE_THREADS_PER_CORE * cores).min(LAVAPIPE_MAX_THREADS);
            std::env::set_var("LP_NUM_THREADS", threads.to_string());
        }
    });
}

/// The most workgroups an elementwise kernel gets on a CPU-type adapter: 8 per thread the driver
/// runs workgroups on (lavapipe: `LP_NUM_THREADS`, which [`configure_lavapipe_threads`] sets),
/// so that every thread has work and each workgroup loops over many elements. On 2 cores (lavapipe,
/// 2026-12-24, `examples/dispatch_probe`, five rounds) an add of f_δ's activations (122,880
/// floats) took 0.33–0.50 ms with up to 1024 workgroups and 0.16–0.27 with 16, a 1M-element add
/// 1.2–2.3 and 0.97–1.9 ms.
pub fn cpu_elementwise_workgroups() -> u32 {
    let threads = std::env::var("LP_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
        .filter(|&t| t > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(4, |n| n.get() as u32));
    8 * threads
}
