//! WGSL sources, shader modules and compute pipelines, each created once and cached by kernel id
//! (file, entry point, override constants). On Vulkan the driver's compiled code is also kept in
//! a wgpu `PipelineCache` persisted under the user's cache directory, so a second process start
//! skips the driver compile. lavapipe leaves that cache empty and compiles at a pipeline's first
//! dispatch instead, keeping the code in Mesa's own shader cache, which serves the same end.
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};

/// Helpers prepended to every kernel file.
pub const PRELUDE: &str = include_str!("../../../wgsl/prelude.wgsl");

/// Every kernel file, by family name. `wgsl/<name>.wgsl` is launched by `gpu/ops/<name>.rs`.
pub const SHADERS: &[(&str, &str)] = &[
    ("activation", include_str!("../../../wgsl/activation.wgsl")),
    ("attention", include_str!("../../../wgsl/attention.wgsl")),
    ("attention_fused", include_str!("../../../wgsl/attention_fused.wgsl")),
    ("conv1d", include_str!("../../../wgsl/conv1d.wgsl")),
    ("elementwise", include_str!("../../../wgsl/elementwise.wgsl")),
    ("graph", include_str!("../../../wgsl/graph.wgsl")),
    ("instance_norm", include_str!("../../../wgsl/instance_norm.wgsl")),
    ("kinematics", include_str!("../../../wgsl/kinematics.wgsl")),
    ("layout", include_str!("../../../wgsl/layout.wgsl")),
    ("loss", include_str!("../../../wgsl/loss.wgsl")),
    ("matmul", include_str!("../../../wgsl/matmul.wgsl")),
    ("matmul_f16", include_str!("../../../wgsl/matmul_f16.wgsl")),
    ("matmul_texture", include_str!("../../../wgsl/matmul_texture.wgsl")),
    ("matmul_tiled", include_str!("../../../wgsl/matmul_tiled.wgsl")),
    ("matmul_vec4", include_str!("../../../wgsl/matmul_vec4.wgsl")),
    ("norm", include_str!("../../../wgsl/norm.wgsl")),
    ("optim", include_str!("../../../wgsl/optim.wgsl")),
    ("random", include_str!("../../../wgsl/random.wgsl")),
    ("reduce", include_str!("../../../wgsl/reduce.wgsl")),
    ("temporal", include_str!("../../../wgsl/temporal.wgsl")),
];

/// The full source of a family: prelude plus file. Used by the runtime and by the naga test.
/// With `wgsl_dir` (`GPU_STYLE_WGSL_DIR=wgsl`), the files are read from that folder at run time
/// instead, so a kernel can be edited and measured without rebuilding (kernel development only).
pub fn shader_source(family: &str, wgsl_dir: Option<&Path>) -> Option<String> {
    let embedded = SHADERS.iter().find(|(n, _)| *n == family).map(|(_, src)| *src)?;
    if let Some(dir) = wgsl_dir {
        let read = |name: &str| std::fs::read_to_string(dir.join(format!("{name}.wgsl"))).ok();
        if let (Some(prelude), Some(src)) = (read("prelude"), read(family)) {
            return Some(with_prelude(&prelude, &src));
        }
    }
    Some(with_prelude(PRELUDE, embedded))
}

/// The prelude put under a file's `enable` directives (WGSL wants them before any
/// declaration; `matmul_f16.wgsl` enables f16).
fn with_prelude(prelude: &str, src: &str) -> String {
    let (enables, rest): (Vec<&str>, Vec<&str>) =
        src.lines().partition(|l| l.trim_start().starts_with("enable "));
    format!("{}\n{prelude}\n{}", enables.join("\n"), rest.join("\n"))
}

/// Identifies one pipeline: which file, which entry point, which override constants.
#[derive(Clone, Debug, PartialEq)]
pub struct KernelId {
    pub family: &'static str,
    pub entry: &'static str,
    pub constants: Vec<(&'static str, f64)>,
}

impl KernelId {
    pub fn new(family: &'static str, entry: &'static str) -> Self {
        KernelId { family, entry, constants: Vec::new() }
    }
    pub fn with(mut self, name: &'static str, value: f64) -> Self {
        self.constants.push((name, value));
        self
    }
    fn key(&self) -> String {
        let mut k = format!("{}::{}", self.family, self.entry);
        for (n, v) in &self.constants {
            k += &format!(",{n}={v}");
        }
        k
    }
}

impl std::fmt::Display for KernelId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.key())
    }
}

pub struct PipelineCache {
    device: wgpu::Device,
    modules: Mutex<HashMap<&'static str, Arc<wgpu::ShaderModule>>>,
    pipelines: Mutex<HashMap<String, Arc<wgpu::ComputePipeline>>>,
    disk: Option<DiskCache>,
    compiled: Mutex<u32>,
    first_run: Option<FirstRun>,
    bounds_checks: bool,
    wgsl_dir: Option<PathBuf>,
}

/// The first run of these kernels with this driver compiles every pipeline it uses, which on
/// lavapipe takes seconds each at its first dispatch (later runs load them from the driver's
/// cache). So that the wait is not mistaken for a hang, the first pipeline created says so once;
/// a marker file, written when the cache is saved, keeps later runs quiet. The marker is keyed by
/// driver and kernel sources, so an upgrade of either announces itself again.
struct FirstRun {
    marker: PathBuf,
    /// whether this cache created a pipeline (so the marker is due)
    compiled: AtomicBool,
}

impl FirstRun {
    fn new(info: &wgpu::AdapterInfo, cache_dir: Option<&Path>) -> Option<Self> {
        use std::hash::{Hash, Hasher};
        // a cache marker only: a hash that changes with the Rust version merely announces again
        let mut h = std::collections::hash_map::DefaultHasher::new();
        (&info.name, &info.driver, &info.driver_info, PRELUDE, SHADERS).hash(&mut h);
        let marker = cache_dir?.join(format!("compiled-{:016x}", h.finish()));
        (!marker.exists()).then(|| FirstRun { marker, compiled: AtomicBool::new(false) })
    }

    fn announce(&self) {
        // once per process, however many devices it opens
        static SAID: AtomicBool = AtomicBool::new(false);
        if !self.compiled.swap(true, Ordering::Relaxed) && !SAID.swap(true, Ordering::Relaxed) {
            eprintln!("gpu-style: first run of these kernels with this driver: compiling them (on lavapipe 10 to 30 s; later runs reuse them)");
        }
    }

    fn mark(&self) {
        if self.compiled.load(Ordering::Relaxed) {
            if let Some(dir) = self.marker.parent() {
                let _ = std::fs::create_dir_all(dir);
            }
            let _ = std::fs::write(&self.marker, b"");
        }
    }
}

struct DiskCache {
    cache: wgpu::PipelineCache,
    path: PathBuf,
}

impl PipelineCache {
    /// The persisted Vulkan cache lives in `opts.cache_dir`, unless `opts.no_disk_cache`.
    pub fn new(device: &wgpu::Device, info: &wgpu::AdapterInfo, opts: &super::GpuOptions) -> Self {
        let disk = (!opts.no_disk_cache
            && device.features().contains(wgpu::Features::PIPELINE_CACHE))
        .then(|| {
            let key = wgpu::util::pipeline_cache_key(info)?;
            let path = opts.cache_dir.as_ref()?.join(format!("pipelines-{key}.bin"));
            let data = std::fs::read(&path).ok();
            // SAFETY: the data was written by `get_data` of a cache with the same key; wgpu
            // validates the header and `fallback` discards data it cannot use.
            let cache = unsafe {
                device.create_pipeline_cache(&wgpu::PipelineCacheDescriptor {
                    label: Some("gpu-style pipelines"),
                    data: data.as_deref(),
                    fallback: true,
                })
            };
            Some(DiskCache { cache, path })
        })
        .flatten();
        let first_run = FirstRun::new(info, opts.cache_dir.as_deref());
        PipelineCache {
            device: device.clone(),
            modules: Mutex::default(),
            pipelines: Mutex::default(),
            disk,
            compiled: Mutex::new(0),
            first_run,
            bounds_checks: opts.bounds_checks,
            wgsl_dir: opts.wgsl_dir.clone(),
        }
    }

    fn module(&self, family: &'static str) -> Result<Arc<wgpu::ShaderModule>> {
        if let Some(m) = self.modules.lock().unwrap().get(family) {
            return Ok(m.clone());
        }
        let src = shader_source(family, self.wgsl_dir.as_deref())
            .ok_or_else(|| Error::Invalid(format!("unknown kernel family '{family}'")))?;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(family),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        };
        // Our kernels guard or clamp every index themselves, and launchers check shapes before
        // recording, so naga's own bounds checks are off by default: they cost about 30% of
        // matmul throughput on lavapipe. GPU_STYLE_BOUNDS_CHECKS=1 turns them back on.
        let module = if self.bounds_checks {
            self.device.create_shader_module(desc)
        } else {
            // SAFETY: see above; every kernel is tested against the CPU reference on awkward shapes.
            unsafe {
                self.device
                    .create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked())
            }
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu {
                context: format!("compiling wgsl/{family}.wgsl"),
                detail: e.to_string(),
            });
        }
        let module = Arc::new(module);
        self.modules.lock().unwrap().insert(family, module.clone());
        Ok(module)
    }

    pub fn get(&self, id: &KernelId) -> Result<Arc<wgpu::ComputePipeline>> {
        let key = id.key();
        if let Some(p) = self.pipelines.lock().unwrap().get(&key) {
            return Ok(p.clone());
        }
        if let Some(first_run) = &self.first_run {
            first_run.announce();
        }
        let module = self.module(id.family)?;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&key),
            layout: None,
            module: &module,
            entry_point: Some(id.entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &id.constants,
                // Every kernel writes what it reads from workgroup memory first.
                zero_initialize_workgroup_memory: false,
            },
            cache: self.disk.as_ref().map(|d| &d.cache),
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu {
                context: format!("creating pipeline {key}"),
                detail: e.to_string(),
            });
        }
        let pipeline = Arc::new(pipeline);
        self.pipelines.lock().unwrap().insert(key, pipeline.clone());
        *self.compiled.lock().unwrap() += 1;
        Ok(pipeline)
    }

    pub fn len(&self) -> usize {
        self.pipelines.lock().unwrap().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes the Vulkan cache to disk (atomically) if pipelines were compiled since the last save.
    pub fn save(&self) {
        if let Some(first_run) = &self.first_run {
            first_run.mark();
        }
        let mut compiled = self.compiled.lock().unwrap();
        let Some(disk) = &self.disk else { return };
        if *compiled == 0 {
            return;
        }
        if let Some(data) = disk.cache.get_data() {
            // a cache: failing to write it only costs the next start its compile time
            let _ = crate::fsio::write_atomic(&disk.path, &data);
        }
        *compiled = 0;
    }
}

impl Drop for PipelineCache {
    fn drop(&mut self) {
        self.save();
    }
}
