//! Adapter discovery and selection. Only the Vulkan backend is used: GL on llvmpipe is flaky, and
//! every platform we target has a Vulkan driver (lavapipe where there is no GPU).
use crate::error::{Error, Result};

/// The one line a user sees when no Vulkan driver is installed.
pub const NO_DRIVER_HELP: &str = "no Vulkan adapter found: install a Vulkan driver, e.g. run \
`scripts/install-deps.sh` (installs Mesa's lavapipe) or `sudo apt-get install mesa-vulkan-drivers libvulkan1`";

pub fn instance() -> wgpu::Instance {
    super::policy::configure_lavapipe_threads();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::VULKAN;
    // No validation layers unless asked for through WGPU_* variables: they are slow and rarely
    // installed; our own error scopes report misuse.
    desc.flags = wgpu::InstanceFlags::empty().with_env();
    wgpu::Instance::new(desc)
}

pub fn enumerate(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN))
}

fn type_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// Picks an adapter: `selector` is an index into `gpu-style devices`' list or a case-insensitive
/// part of the adapter's name; without one, the fastest kind present (discrete first, CPU last).
pub fn select(instance: &wgpu::Instance, selector: Option<&str>) -> Result<wgpu::Adapter> {
    let adapters = enumerate(instance);
    if adapters.is_empty() {
        return Err(Error::NoAdapter(NO_DRIVER_HELP.into()));
    }
    let Some(sel) = selector.map(str::trim).filter(|s| !s.is_empty()) else {
        return Ok(adapters
            .into_iter()
            .min_by_key(|a| type_rank(a.get_info().device_type))
            .unwrap());
    };
    let names: Vec<String> =
        adapters.iter().enumerate().map(|(i, a)| format!("{i}: {}", a.get_info().name)).collect();
    if let Ok(i) = sel.parse::<usize>() {
        return adapters.into_iter().nth(i).ok_or_else(|| {
            Error::NoAdapter(format!(
                "device index {i} is out of range; adapters are: {}",
                names.join(", ")
            ))
        });
    }
    let needle = sel.to_lowercase();
    adapters.into_iter().find(|a| a.get_info().name.to_lowercase().contains(&needle)).ok_or_else(
        || {
            Error::NoAdapter(format!(
                "no adapter matches '{sel}'; adapters are: {}",
                names.join(", ")
            ))
        },
    )
}

/// One line describing an adapter: name, type, driver.
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} [{:?}, {:?}, driver {} {}]",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    )
}

/// Features we use when the adapter has them: timestamps for `--profile`, the Vulkan pipeline
/// cache for fast warm starts, f16 for future half-precision storage, subgroups.
pub fn wanted_features(adapter: &wgpu::Adapter) -> wgpu::Features {
    let wanted = wgpu::Features::TIMESTAMP_QUERY
        | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS
        | wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES
        | wgpu::Features::PIPELINE_CACHE
        | wgpu::Features::SHADER_F16
        | wgpu::Features::SUBGROUP;
    adapter.features() & wanted
}

/// `gpu-style devices`: every Vulkan adapter with its type, driver and key limits.
pub fn list_report() -> Result<String> {
    let inst = instance();
    let adapters = enumerate(&inst);
    if adapters.is_empty() {
        return Err(Error::NoAdapter(NO_DRIVER_HELP.into()));
    }
    let mut out = String::new();
    for (i, a) in adapters.iter().enumerate() {
        let info = a.get_info();
        let l = a.limits();
        let f = a.features();
        out += &format!("{i}: {}\n", describe(&info));
        out += &format!(
            "   max storage binding {} MiB, max buffer {} MiB, workgroup ≤ {} invocations ({}×{}×{}), shared memory {} KiB, subgroup {}..{}\n",
            l.max_storage_buffer_binding_size >> 20,
            l.max_buffer_size >> 20,
            l.max_compute_invocations_per_workgroup,
            l.max_compute_workgroup_size_x,
            l.max_compute_workgroup_size_y,
            l.max_compute_workgroup_size_z,
            l.max_compute_workgroup_storage_size >> 10,
            info.subgroup_min_size,
            info.subgroup_max_size,
        );
        out += &format!(
            "   f16 {}, subgroups {}, timestamps {}, pipeline cache {}\n",
            f.contains(wgpu::Features::SHADER_F16),
            f.contains(wgpu::Features::SUBGROUP),
            f.contains(wgpu::Features::TIMESTAMP_QUERY),
            f.contains(wgpu::Features::PIPELINE_CACHE),
        );
        if info.device_type == wgpu::DeviceType::Cpu {
            let threads = std::env::var("LP_NUM_THREADS").unwrap_or_else(|_| "unset".into());
            out += &format!("   worker threads {threads} (LP_NUM_THREADS)\n");
        }
    }
    Ok(out)
}
