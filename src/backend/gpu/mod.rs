//! The GPU runtime: a wgpu device on a Vulkan adapter, a buffer pool, a pipeline cache, and a
//! command recorder. Ops only record dispatches; nothing is submitted until a tensor is read back
//! (or `flush` is called), so a whole training step is one submission.
pub mod autotune;
pub mod device;
mod ops;
pub mod options;
pub mod pipelines;
pub mod pool;

pub use options::GpuOptions;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use pipelines::{KernelId, PipelineCache};
use pool::{BufferPool, PooledBuffer};

use super::{expect_same_numel, TensorMeta, TensorOps};
use crate::error::{Error, Result};

#[derive(Clone)]
pub struct GpuTensor {
    buf: Arc<PooledBuffer>,
    shape: Vec<usize>,
}

impl GpuTensor {
    pub(crate) fn buffer(&self) -> &wgpu::Buffer {
        self.buf.buffer()
    }
}

impl std::fmt::Debug for GpuTensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GpuTensor{:?}", self.shape)
    }
}

impl TensorMeta for GpuTensor {
    fn shape(&self) -> &[usize] {
        &self.shape
    }
}

/// One recorded command. Consecutive dispatches share a compute pass; wgpu inserts the barriers
/// that their buffer usage needs.
enum Command {
    Dispatch {
        pipeline: Arc<wgpu::ComputePipeline>,
        bind_group: wgpu::BindGroup,
        groups: [u32; 3],
        kernel: String,
    },
    Copy {
        src: wgpu::Buffer,
        dst: wgpu::Buffer,
        size: u64,
    },
    Clear {
        dst: wgpu::Buffer,
        size: u64,
    },
    /// A row-major buffer into a texture: `extent` texels of 16 bytes, `bytes_per_row` a
    /// multiple of 256.
    CopyToTexture {
        src: wgpu::Buffer,
        dst: wgpu::Texture,
        bytes_per_row: u32,
        extent: [u32; 3],
    },
}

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
}

impl KernelChoice {
    /// The variants for this kind of adapter. On lavapipe (CPU type) the vec4 matmul measured
    /// about 2× the scalar one and 1.5-2× the tiled one (barriers and workgroup memory cost more
    /// than they save there); GPUs get the workgroup-memory tiles. Conv-as-matmul measured about
    /// 3.4× the direct conv at f_δ's shapes on lavapipe ([`GpuOptions`]' `matmul` and
    /// `direct_conv`, from GPU_STYLE_MATMUL and GPU_STYLE_DIRECT_CONV, override). On CPU-type adapters each
    /// workgroup costs about 1.5 µs to schedule, so elementwise kernels run at most 1024
    /// workgroups that loop (about 2× on a 4M-element add); GPUs get one invocation per element.
    pub fn for_adapter(info: &wgpu::AdapterInfo) -> Self {
        let cpu_type = info.device_type == wgpu::DeviceType::Cpu;
        let matmul = if cpu_type { MatmulChoice::Texture } else { MatmulChoice::Tiled };
        KernelChoice {
            matmul,
            conv_as_matmul: true,
            elementwise_max_workgroups: if cpu_type { 1024 } else { u32::MAX },
            texture_min_work: TEXTURE_MIN_WORK,
            narrow_on_buffer_kernels: true,
        }
    }
}

struct Context {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    pool: BufferPool,
    pipelines: PipelineCache,
    pending: Mutex<Vec<Command>>,
    /// Uniform buffers by content: shapes repeat every training step, so these are made once.
    uniforms: Mutex<HashMap<Vec<u32>, wgpu::Buffer>>,
    /// Bound where a kernel's optional input (e.g. a bias) is absent.
    placeholder: wgpu::Buffer,
    /// Submit after every op, so that an error names the exact kernel (GPU_STYLE_SYNC=1).
    sync_each_op: bool,
    /// GPU_STYLE_LOG_FIRST_DISPATCH=1: the kernel ids dispatched so far. The first dispatch of
    /// each is run on its own and its time printed, since lavapipe compiles a pipeline's code at
    /// its first dispatch, not at pipeline creation (kernel development only).
    first_dispatch_log: Option<Mutex<std::collections::HashSet<String>>>,
    kernels: KernelChoice,
    /// Per-kernel GPU time from timestamp queries, when profiling is on.
    profile: Mutex<Option<HashMap<String, KernelTime>>>,
    autotune: autotune::Autotune,
    /// Held by a texture matmul from its first pack to its dispatch, so that another thread's
    /// matmul cannot repack a shared scratch texture in between.
    textures: Mutex<ScratchTextures>,
}

/// Summed GPU time of one kernel id under `--profile`.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct KernelTime {
    pub kernel: String,
    pub dispatches: u64,
    pub total_ms: f64,
}

/// A handle to the GPU runtime; cheap to clone, shareable across threads.
#[derive(Clone)]
pub struct GpuBackend {
    ctx: Arc<Context>,
}

/// Dispatch grid for `n` invocations in workgroups of `wg`, wrapping into y past 65535 groups.
pub(crate) fn grid_1d(n: usize, wg: u32) -> [u32; 3] {
    let groups = (n as u64).div_ceil(wg as u64).max(1);
    let x = groups.min(65535);
    [x as u32, groups.div_ceil(x) as u32, 1]
}

/// Grid for a grid-stride kernel over `n` elements: at most `cap` workgroups.
pub(crate) fn grid_strided(n: usize, wg: u32, cap: u32) -> [u32; 3] {
    let g = grid_1d(n, wg);
    let total = (g[0] as u64 * g[1] as u64).min(cap.max(1) as u64);
    grid_1d(total as usize * wg as usize, wg)
}

/// A kernel's bindings: storage buffers at binding indices 1.. (binding 0 is the uniform).
pub(crate) type Bindings<'a> = &'a [(u32, &'a wgpu::Buffer)];

fn buffer_resources<'a>(bindings: Bindings<'a>) -> Vec<(u32, Resource<'a>)> {
    bindings.iter().map(|(i, b)| (*i, Resource::Buffer(b))).collect()
}

/// One binding of a kernel that also reads or writes textures.
pub(crate) enum Resource<'a> {
    Buffer(&'a wgpu::Buffer),
    Texture(&'a wgpu::TextureView),
}

/// Smallest batch·m·n·k for the texture matmul on CPU-type adapters. Measured on lavapipe
/// (2 cores, examples/matmul_probe.rs): at 64³ the vec4 kernel is still 15% faster (packing
/// both operands costs more than the faster loop saves); from 64×128×128 on the texture kernel
/// wins (5.1 against 4.6 GFLOP/s, 15 against 5 at 1920×256×256, 19.5 against 5.5 at 1024³).
pub const TEXTURE_MIN_WORK: u64 = 1 << 19;

/// Scratch textures for the texture matmul's packed operands, by (slot, width, height, layers),
/// each side rounded up to a power of two so that nearby shapes (clips of different lengths)
/// share one. One texture per slot and size serves every matmul of that size: wgpu orders each
/// pack after the previous matmul's reads, and a lock keeps each matmul's packs and dispatch
/// together in the recording when several threads share the backend. Past
/// `SCRATCH_TEXTURE_BUDGET` bytes the cache starts over (recorded commands keep the textures
/// they use alive).
#[derive(Default)]
pub(crate) struct ScratchTextures {
    by_size: HashMap<(u8, u32, u32, u32), ScratchTexture>,
    bytes: u64,
}

impl ScratchTextures {
    /// A scratch rgba32f 2-D array texture (storage-writable and sampleable) for `slot`, at
    /// least `width` × `height` × `layers`.
    pub(crate) fn get(
        &mut self,
        be: &GpuBackend,
        slot: u8,
        width: u32,
        height: u32,
        layers: u32,
    ) -> Result<ScratchTexture> {
        let limits = &be.ctx.limits;
        let round =
            |v: u32, max: u32| if v.next_power_of_two() <= max { v.next_power_of_two() } else { v };
        let side = limits.max_texture_dimension_2d;
        let (width, height, layers) = (
            round(width, side),
            round(height, side),
            round(layers, limits.max_texture_array_layers),
        );
        let key = (slot, width, height, layers);
        if let Some(t) = self.by_size.get(&key) {
            return Ok(t.clone());
        }
        let bytes = width as u64 * height as u64 * layers as u64 * 16;
        if self.bytes + bytes > SCRATCH_TEXTURE_BUDGET {
            *self = ScratchTextures::default();
        }
        let device = &be.ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("matmul operand"),
            size: wgpu::Extent3d { width, height, depth_or_array_layers: layers },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::STORAGE_BINDING
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::OutOfMemory {
                context: format!("allocating a {width}×{height}×{layers} matmul operand texture"),
                bytes,
            }
            .with_detail(e));
        }
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let t = ScratchTexture { texture, view };
        self.by_size.insert(key, t.clone());
        self.bytes += bytes;
        Ok(t)
    }
}

const SCRATCH_TEXTURE_BUDGET: u64 = 256 << 20;

#[derive(Clone)]
pub(crate) struct ScratchTexture {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

impl GpuBackend {
    pub fn new(opts: &GpuOptions) -> Result<Self> {
        let instance = device::instance();
        let adapter = device::select(&instance, opts.device.as_deref())?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gpu-style"),
            required_features: device::wanted_features(&adapter),
            // The adapter's own limits: lavapipe and real GPUs both allow far more than WebGPU's
            // defaults (e.g. 128 MiB storage bindings).
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::NoAdapter(format!("could not open {}: {e}", info.name)))?;
        // Errors outside our scopes must not panic the process (wgpu's default handler does).
        device.on_uncaptured_error(Arc::new(|e| eprintln!("gpu-style: uncaptured GPU error: {e}")));
        let pool = BufferPool::new(device.clone(), limits.max_storage_buffer_binding_size as u64);
        let pipelines = PipelineCache::new(&device, &info, opts);
        let placeholder = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("placeholder"),
            size: 256,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let sync_each_op = opts.sync_each_op;
        let kernels = opts.kernels.unwrap_or_else(|| {
            let mut k = KernelChoice::for_adapter(&info);
            k.matmul = opts.matmul.unwrap_or(k.matmul);
            k.conv_as_matmul &= !opts.direct_conv;
            k
        });
        let info_for_tune = info.clone();
        Ok(GpuBackend {
            ctx: Arc::new(Context {
                device,
                queue,
                info,
                limits,
                pool,
                pipelines,
                pending: Mutex::default(),
                uniforms: Mutex::default(),
                placeholder,
                sync_each_op,
                first_dispatch_log: opts.log_first_dispatch.then(Mutex::default),
                kernels,
                profile: Mutex::new(None),
                autotune: autotune::Autotune::new(&info_for_tune, opts.cache_dir.as_deref()),
                textures: Mutex::default(),
            }),
        })
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.ctx.info
    }
    pub fn limits(&self) -> &wgpu::Limits {
        &self.ctx.limits
    }
    /// Starts timing every dispatch with timestamp queries (needs TIMESTAMP_QUERY_INSIDE_PASSES).
    /// Each submission then waits for its timestamps, so use this to find slow kernels, not to
    /// measure throughput.
    pub fn enable_profiling(&self) -> Result<()> {
        let need = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES;
        if !self.ctx.device.features().contains(need) {
            return Err(Error::Invalid(format!(
                "{} has no timestamp queries inside passes; --profile is unavailable",
                self.ctx.info.name
            )));
        }
        *self.ctx.profile.lock().unwrap() = Some(HashMap::new());
        Ok(())
    }

    /// Per-kernel GPU time so far, slowest first.
    pub fn profile_report(&self) -> Vec<KernelTime> {
        let mut v: Vec<KernelTime> = self
            .ctx
            .profile
            .lock()
            .unwrap()
            .as_ref()
            .map(|m| m.values().cloned().collect())
            .unwrap_or_default();
        v.sort_by(|a, b| b.total_ms.total_cmp(&a.total_ms));
        v
    }

    /// The autotune's choices so far: shape bucket → variant.
    pub fn autotune_picks(&self) -> std::collections::BTreeMap<String, String> {
        self.ctx.autotune.picks()
    }

    pub(crate) fn autotune(&self) -> &autotune::Autotune {
        &self.ctx.autotune
    }

    pub fn kernels(&self) -> KernelChoice {
        self.ctx.kernels
    }
    pub fn is_cpu_adapter(&self) -> bool {
        self.ctx.info.device_type == wgpu::DeviceType::Cpu
    }
    pub fn pool_stats(&self) -> pool::PoolStats {
        self.ctx.pool.stats()
    }
    pub fn pipeline_count(&self) -> usize {
        self.ctx.pipelines.len()
    }
    /// Persists the Vulkan pipeline cache now (it is also saved when the backend is dropped).
    pub fn save_pipeline_cache(&self) {
        self.ctx.pipelines.save();
    }
    /// Compiles a kernel's pipeline without running it (start-up measurements, warm-up).
    pub fn prepare(&self, id: &KernelId) -> Result<()> {
        self.ctx.pipelines.get(id).map(|_| ())
    }

    /// Grid for an elementwise (grid-stride) kernel over n elements, 64 per workgroup.
    pub(crate) fn grid_elementwise(&self, n: usize) -> [u32; 3] {
        grid_strided(n, 64, self.ctx.kernels.elementwise_max_workgroups)
    }

    /// Whether every subgroup has exactly `lanes` lanes (kernels that shuffle across a fixed
    /// number of lanes need it).
    pub(crate) fn subgroup_is(&self, lanes: u32) -> bool {
        self.ctx.device.features().contains(wgpu::Features::SUBGROUP)
            && self.ctx.info.subgroup_min_size == lanes
            && self.ctx.info.subgroup_max_size == lanes
    }

    /// The scratch textures, exclusively while the guard lives (see [`ScratchTextures`]).
    pub(crate) fn scratch_textures(&self) -> std::sync::MutexGuard<'_, ScratchTextures> {
        self.ctx.textures.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Bytes held by the texture matmul's scratch textures.
    pub fn scratch_texture_bytes(&self) -> u64 {
        self.scratch_textures().bytes
    }

    /// Records a copy of a row-major tensor into a texture (see [`Command::CopyToTexture`]).
    pub(crate) fn copy_to_texture(
        &self,
        src: &GpuTensor,
        dst: &wgpu::Texture,
        bytes_per_row: u32,
        extent: [u32; 3],
    ) -> Result<()> {
        self.record(Command::CopyToTexture {
            src: src.buffer().clone(),
            dst: dst.clone(),
            bytes_per_row,
            extent,
        })
    }

    pub(crate) fn placeholder(&self) -> &wgpu::Buffer {
        &self.ctx.placeholder
    }

    /// An uninitialised tensor for a kernel that writes every element.
    pub(crate) fn empty(&self, shape: &[usize], what: &str) -> Result<GpuTensor> {
        let n: usize = shape.iter().product();
        let buf = self.ctx.pool.get((n * 4) as u64, what)?;
        Ok(GpuTensor { buf: Arc::new(buf), shape: shape.to_vec() })
    }

    fn uniform(&self, words: &[u32]) -> wgpu::Buffer {
        let mut padded = words.to_vec();
        padded.resize(words.len().div_ceil(4).max(1) * 4, 0);
        let mut cache = self.ctx.uniforms.lock().unwrap();
        if let Some(b) = cache.get(&padded) {
            return b.clone();
        }
        if cache.len() > 8192 {
            cache.clear(); // bind groups keep the buffers they use alive
        }
        let buf = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("params"),
            size: (padded.len() * 4) as u64,
            usage: wgpu::BufferUsages::UNIFORM,
            mapped_at_creation: true,
        });
        buf.slice(..)
            .get_mapped_range_mut()
            .expect("mapped at creation")
            .copy_from_slice(bytemuck::cast_slice(&padded));
        buf.unmap();
        cache.insert(padded, buf.clone());
        buf
    }

    /// Records one dispatch of `id` with the given uniform words and storage bindings.
    pub(crate) fn launch(
        &self,
        id: &KernelId,
        params: &[u32],
        bindings: Bindings,
        groups: [u32; 3],
    ) -> Result<()> {
        self.dispatch(id, id.to_string(), params, &buffer_resources(bindings), groups)
    }

    /// Records one dispatch of `id` under the label `id[variant]` in profiles, for a kernel
    /// that runs two ways from one pipeline (a flag in its uniform).
    pub(crate) fn launch_variant(
        &self,
        id: &KernelId,
        variant: &str,
        params: &[u32],
        bindings: Bindings,
        groups: [u32; 3],
    ) -> Result<()> {
        self.dispatch(id, format!("{id}[{variant}]"), params, &buffer_resources(bindings), groups)
    }

    /// Records one dispatch whose bindings may include textures.
    pub(crate) fn launch_resources(
        &self,
        id: &KernelId,
        params: &[u32],
        bindings: &[(u32, Resource)],
        groups: [u32; 3],
    ) -> Result<()> {
        self.dispatch(id, id.to_string(), params, bindings, groups)
    }

    fn dispatch(
        &self,
        id: &KernelId,
        label: String,
        params: &[u32],
        bindings: &[(u32, Resource)],
        groups: [u32; 3],
    ) -> Result<()> {
        let pipeline = self.ctx.pipelines.get(id)?;
        let uniform = self.uniform(params);
        let mut entries =
            vec![wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }];
        entries.extend(bindings.iter().map(|(i, r)| wgpu::BindGroupEntry {
            binding: *i,
            resource: match r {
                Resource::Buffer(b) => b.as_entire_binding(),
                Resource::Texture(v) => wgpu::BindingResource::TextureView(v),
            },
        }));
        let scope = self.ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let bind_group = self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu {
                context: format!("binding buffers for kernel {id}"),
                detail: e.to_string(),
            });
        }
        self.record(Command::Dispatch { pipeline, bind_group, groups, kernel: label })
    }

    fn record(&self, cmd: Command) -> Result<()> {
        if let (Some(seen), Command::Dispatch { kernel, .. }) = (&self.ctx.first_dispatch_log, &cmd)
        {
            if seen.lock().unwrap().insert(kernel.clone()) {
                let kernel = kernel.clone();
                self.wait_idle()?;
                self.ctx.pending.lock().unwrap().push(cmd);
                let started = std::time::Instant::now();
                self.wait_idle()?;
                eprintln!(
                    "first dispatch of {kernel}: {:.0} ms",
                    started.elapsed().as_secs_f64() * 1e3
                );
                return Ok(());
            }
        }
        let len = {
            let mut p = self.ctx.pending.lock().unwrap();
            p.push(cmd);
            p.len()
        };
        // Bound the recording so a long loop without readback cannot grow it forever; under
        // profiling, so that its two timestamps per dispatch fit one query set (4096 queries).
        let limit = if self.ctx.profile.lock().unwrap().is_some() { 2048 } else { 4096 };
        if self.ctx.sync_each_op || len >= limit {
            self.submit_pending()?;
        }
        Ok(())
    }

    /// Encodes and submits everything recorded so far, as one command buffer. The recording lock
    /// is held until the submit: an upload through `queue.write_buffer` (which runs before the
    /// next submission's commands) must never slip between taking the commands and submitting
    /// them, or it could be overwritten by older commands on a reused buffer.
    fn submit_pending(&self) -> Result<()> {
        let mut pending = self.ctx.pending.lock().unwrap();
        let cmds = std::mem::take(&mut *pending);
        if cmds.is_empty() {
            return Ok(());
        }
        let dev = &self.ctx.device;
        let validation = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = dev.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("gpu-style step"),
        });
        let profiling = self.ctx.profile.lock().unwrap().is_some();
        let n_dispatch =
            cmds.iter().filter(|c| matches!(c, Command::Dispatch { .. })).count() as u32;
        let queries = (profiling && n_dispatch > 0).then(|| {
            dev.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("profile"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * n_dispatch,
            })
        });
        let mut q = 0u32;
        let mut i = 0;
        while i < cmds.len() {
            match &cmds[i] {
                Command::Dispatch { .. } => {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: None,
                        timestamp_writes: None,
                    });
                    while let Some(Command::Dispatch { pipeline, bind_group, groups, .. }) =
                        cmds.get(i)
                    {
                        pass.set_pipeline(pipeline);
                        pass.set_bind_group(0, bind_group, &[]);
                        if let Some(qs) = &queries {
                            pass.write_timestamp(qs, q);
                        }
                        pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
                        if let Some(qs) = &queries {
                            pass.write_timestamp(qs, q + 1);
                            q += 2;
                        }
                        i += 1;
                    }
                }
                Command::Copy { src, dst, size } => {
                    enc.copy_buffer_to_buffer(src, 0, dst, 0, *size);
                    i += 1;
                }
                Command::Clear { dst, size } => {
                    enc.clear_buffer(dst, 0, Some(*size));
                    i += 1;
                }
                Command::CopyToTexture { src, dst, bytes_per_row, extent } => {
                    enc.copy_buffer_to_texture(
                        wgpu::TexelCopyBufferInfo {
                            buffer: src,
                            layout: wgpu::TexelCopyBufferLayout {
                                offset: 0,
                                bytes_per_row: Some(*bytes_per_row),
                                rows_per_image: Some(extent[1]),
                            },
                        },
                        wgpu::TexelCopyTextureInfo {
                            texture: dst,
                            mip_level: 0,
                            origin: wgpu::Origin3d::ZERO,
                            aspect: wgpu::TextureAspect::All,
                        },
                        wgpu::Extent3d {
                            width: extent[0],
                            height: extent[1],
                            depth_or_array_layers: extent[2],
                        },
                    );
                    i += 1;
                }
            }
        }
        let resolved = queries.as_ref().map(|qs| {
            let size = 8 * 2 * n_dispatch as u64;
            let resolve = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let read = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            enc.resolve_query_set(qs, 0..2 * n_dispatch, &resolve, 0);
            enc.copy_buffer_to_buffer(&resolve, 0, &read, 0, size);
            read
        });
        self.ctx.queue.submit([enc.finish()]);
        drop(pending);
        if let Some(read) = resolved {
            self.record_profile(&cmds, &read)?;
        }
        let oom_err = pollster::block_on(oom.pop());
        let val_err = pollster::block_on(validation.pop());
        if let Some(e) = oom_err {
            return Err(Error::OutOfMemory {
                context: format!("running {}", kernel_summary(&cmds)),
                bytes: 0,
            }
            .with_detail(e));
        }
        if let Some(e) = val_err {
            return Err(Error::Gpu {
                context: format!("submission of {}", kernel_summary(&cmds)),
                detail: e.to_string(),
            });
        }
        Ok(())
    }

    fn record_profile(&self, cmds: &[Command], read: &wgpu::Buffer) -> Result<()> {
        let slice = read.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu {
            context: "waiting for timestamps".into(),
            detail: e.to_string(),
        })?;
        let view = slice.get_mapped_range().map_err(|e| Error::Gpu {
            context: "reading timestamps".into(),
            detail: e.to_string(),
        })?;
        let ticks: &[u64] = bytemuck::cast_slice(&view);
        let period_ns = self.ctx.queue.get_timestamp_period() as f64;
        let mut guard = self.ctx.profile.lock().unwrap();
        let map = guard.get_or_insert_with(HashMap::new);
        let kernels = cmds.iter().filter_map(|c| {
            if let Command::Dispatch { kernel, .. } = c {
                Some(kernel)
            } else {
                None
            }
        });
        for (k, pair) in kernels.zip(ticks.chunks(2)) {
            let e = map
                .entry(k.clone())
                .or_insert_with(|| KernelTime { kernel: k.clone(), ..Default::default() });
            e.dispatches += 1;
            e.total_ms += pair[1].saturating_sub(pair[0]) as f64 * period_ns * 1e-6;
        }
        drop(view);
        read.unmap();
        Ok(())
    }

    /// Blocks until the device has finished all submitted work.
    pub fn wait_idle(&self) -> Result<()> {
        self.submit_pending()?;
        self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu {
            context: "waiting for the device".into(),
            detail: e.to_string(),
        })?;
        Ok(())
    }

    fn upload(&self, dst: &wgpu::Buffer, data: &[f32]) -> Result<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if bytes.is_empty() {
            return Ok(());
        }
        let mut pending = self.ctx.pending.lock().unwrap();
        if pending.is_empty() {
            // Runs at the start of the next submission, which is in order when nothing is queued
            // (the lock keeps another thread from queueing before this write is staged).
            self.ctx.queue.write_buffer(dst, 0, bytes);
            return Ok(());
        }
        // Something is queued that may use `dst`: stage the data and copy in recording order.
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("upload"),
            size: bytes.len() as u64,
            usage: wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: true,
        });
        staging
            .slice(..)
            .get_mapped_range_mut()
            .map_err(|e| Error::Gpu { context: "staging an upload".into(), detail: e.to_string() })?
            .copy_from_slice(bytes);
        staging.unmap();
        pending.push(Command::Copy { src: staging, dst: dst.clone(), size: bytes.len() as u64 });
        Ok(())
    }

    fn download(&self, t: &GpuTensor) -> Result<Vec<f32>> {
        let size = (t.numel() * 4) as u64;
        if size == 0 {
            return Ok(Vec::new());
        }
        let readback = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.record(Command::Copy { src: t.buffer().clone(), dst: readback.clone(), size })?;
        self.submit_pending()?;
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu {
            context: "waiting for a readback".into(),
            detail: e.to_string(),
        })?;
        rx.recv()
            .map_err(|e| Error::Gpu { context: "readback".into(), detail: e.to_string() })?
            .map_err(|e| Error::Gpu {
                context: "mapping a readback buffer".into(),
                detail: e.to_string(),
            })?;
        let view = slice.get_mapped_range().map_err(|e| Error::Gpu {
            context: "reading a mapped buffer".into(),
            detail: e.to_string(),
        })?;
        let out = bytemuck::cast_slice::<u8, f32>(&view).to_vec();
        drop(view);
        readback.unmap();
        Ok(out)
    }
}

impl Error {
    fn with_detail(self, e: wgpu::Error) -> Self {
        match self {
            Error::OutOfMemory { context, bytes } => {
                Error::OutOfMemory { context: format!("{context}: {e}"), bytes }
            }
            other => other,
        }
    }
}

fn kernel_summary(cmds: &[Command]) -> String {
    let mut names: Vec<&str> = cmds
        .iter()
        .filter_map(|c| {
            if let Command::Dispatch { kernel, .. } = c {
                Some(kernel.as_str())
            } else {
                None
            }
        })
        .collect();
    names.dedup();
    names.truncate(12);
    format!("{} commands (kernels {})", cmds.len(), names.join(", "))
}

impl TensorOps for GpuBackend {
    type Tensor = GpuTensor;

    fn device_name(&self) -> String {
        device::describe(&self.ctx.info)
    }

    fn from_slice(&self, data: &[f32], shape: &[usize]) -> Result<GpuTensor> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::shape(
                "from_slice",
                format!("{} values for shape {shape:?}", data.len()),
            ));
        }
        let t = self.empty(shape, "uploaded tensor")?;
        self.upload(t.buffer(), data)?;
        Ok(t)
    }

    fn zeros(&self, shape: &[usize]) -> Result<GpuTensor> {
        let t = self.empty(shape, "zero tensor")?;
        self.fill(&t, 0.0)?;
        Ok(t)
    }

    fn fill(&self, t: &GpuTensor, value: f32) -> Result<()> {
        if value == 0.0 {
            return self.record(Command::Clear { dst: t.buffer().clone(), size: t.buf.size() });
        }
        ops::elementwise::fill(self, t, value)
    }

    fn write(&self, t: &GpuTensor, data: &[f32]) -> Result<()> {
        if data.len() != t.numel() {
            return Err(Error::shape(
                "write",
                format!("{} values for shape {:?}", data.len(), t.shape),
            ));
        }
        self.upload(t.buffer(), data)
    }

    fn copy(&self, src: &GpuTensor, dst: &GpuTensor) -> Result<()> {
        expect_same_numel("copy", &[src.numel()], &[dst.numel()])?;
        self.record(Command::Copy {
            src: src.buffer().clone(),
            dst: dst.buffer().clone(),
            size: (src.numel() * 4) as u64,
        })
    }

    fn to_vec(&self, t: &GpuTensor) -> Result<Vec<f32>> {
        self.download(t)
    }

    fn reshape(&self, t: &GpuTensor, shape: &[usize]) -> Result<GpuTensor> {
        if shape.iter().product::<usize>() != t.numel() {
            return Err(Error::shape("reshape", format!("{:?} to {shape:?}", t.shape)));
        }
        Ok(GpuTensor { buf: t.buf.clone(), shape: shape.to_vec() })
    }

    fn flush(&self) -> Result<()> {
        self.submit_pending()
    }

    fn finish(&self) -> Result<()> {
        self.wait_idle()
    }
}
