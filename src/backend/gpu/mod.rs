//! The GPU runtime: a wgpu device on a Vulkan adapter (`device.rs`), opened with `options.rs`;
//! a buffer pool (`pool.rs`), a pipeline cache (`pipelines.rs`), the command recorder
//! (`recorder.rs`), the kernel-variant policy (`policy.rs`, `autotune.rs`) and the profiler
//! (`profile.rs`). Ops only record dispatches; nothing is submitted until a tensor is read back
//! (or `flush` is called), so a whole training step is one submission.
pub mod autotune;
pub mod device;
mod ops;
pub mod options;
pub mod pipelines;
pub mod policy;
pub mod pool;
mod profile;
mod recorder;

use recorder::Command;

pub use ops::{uniform_layouts, UniformLayout};
pub use options::GpuOptions;
pub use policy::{KernelChoice, MatmulChoice, TEXTURE_MIN_WORK};
pub use profile::KernelTime;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use pipelines::{KernelId, PipelineCache};
use pool::{BufferPool, PooledBuffer};

use super::{check_copy_range, TensorMeta, TensorOps};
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

struct Context {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    pool: BufferPool,
    pipelines: PipelineCache,
    pending: Mutex<Vec<Command>>,
    /// Commands recorded so far (never reset by a submission).
    recorded: std::sync::atomic::AtomicU64,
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
#[derive(Clone, Copy)]
pub(crate) enum Resource<'a> {
    Buffer(&'a wgpu::Buffer),
    Texture(&'a wgpu::TextureView),
}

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
    /// What the last texture matmul filled its A and B textures with (`ops::matmul`).
    pub(crate) last_fills: [Option<LastFill>; 2],
}

/// A matmul operand's texture and how it was filled: from which buffer, at what extent, by
/// which fill, and the recorder's command count right after the dispatch that read it.
pub(crate) struct LastFill {
    pub(crate) texture: ScratchTexture,
    buffer: wgpu::Buffer,
    extent: [u32; 3],
    fill: ops::matmul::Fill,
    recorded: u64,
}

impl LastFill {
    pub(crate) fn new(
        texture: ScratchTexture,
        x: &GpuTensor,
        extent: [u32; 3],
        fill: ops::matmul::Fill,
        recorded: u64,
    ) -> Self {
        LastFill { texture, buffer: x.buffer().clone(), extent, fill, recorded }
    }

    /// Whether the texture holds `x` filled this way and nothing was recorded since.
    pub(crate) fn holds(
        &self,
        x: &GpuTensor,
        extent: [u32; 3],
        fill: &ops::matmul::Fill,
        recorded_now: u64,
    ) -> bool {
        self.recorded == recorded_now
            && self.buffer == *x.buffer()
            && self.extent == extent
            && self.fill == *fill
    }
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
            // the last fills keep their textures alive, so they stay valid
            let last_fills = std::mem::take(&mut self.last_fills);
            *self = ScratchTextures { last_fills, ..ScratchTextures::default() };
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
            k.fused_attention &= !opts.composed_attention;
            k.f16_matmul = opts.f16_matmul;
            k
        });
        // f16 kernels only where the device was opened with the feature
        let kernels = KernelChoice {
            f16_matmul: kernels.f16_matmul
                && device.features().contains(wgpu::Features::SHADER_F16),
            ..kernels
        };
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
                recorded: Default::default(),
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
    /// Frees the pool's idle buffers and starts a new peak (see [`pool::PoolStats::bytes_peak`]).
    pub fn reset_pool_peak(&self) {
        self.ctx.pool.trim();
        self.ctx.pool.reset_peak();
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

    /// Records a copy of a row-major tensor into a texture from its row `origin_y` on (see
    /// [`Command::CopyToTexture`]).
    pub(crate) fn copy_to_texture(
        &self,
        src: &GpuTensor,
        dst: &wgpu::Texture,
        bytes_per_row: u32,
        extent: [u32; 3],
        origin_y: u32,
    ) -> Result<()> {
        self.record(Command::CopyToTexture {
            src: src.buffer().clone(),
            dst: dst.clone(),
            bytes_per_row,
            extent,
            origin_y,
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
        // counted as a command: a texture matmul must not reuse a texture filled from `dst`
        // before this write (`ops::matmul::reuse_or_fill`)
        self.ctx.recorded.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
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
        pending.push(Command::Copy {
            src: staging,
            src_offset: 0,
            dst: dst.clone(),
            dst_offset: 0,
            size: bytes.len() as u64,
        });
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
        self.record(Command::Copy {
            src: t.buffer().clone(),
            src_offset: 0,
            dst: readback.clone(),
            dst_offset: 0,
            size,
        })?;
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

    fn copy_range(
        &self,
        src: &GpuTensor,
        src_start: usize,
        dst: &GpuTensor,
        dst_start: usize,
        len: usize,
    ) -> Result<()> {
        check_copy_range(src.numel(), src_start, dst.numel(), dst_start, len)?;
        if len == 0 {
            return Ok(());
        }
        if src.buffer() == dst.buffer() {
            // a copy command may not read and write one buffer: go through a scratch one
            let scratch = self.empty(&[len], "copy_range scratch")?;
            self.copy_range(src, src_start, &scratch, 0, len)?;
            return self.copy_range(&scratch, 0, dst, dst_start, len);
        }
        self.record(Command::Copy {
            src: src.buffer().clone(),
            src_offset: (src_start * 4) as u64,
            dst: dst.buffer().clone(),
            dst_offset: (dst_start * 4) as u64,
            size: (len * 4) as u64,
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
