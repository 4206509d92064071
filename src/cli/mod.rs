//! One file per subcommand.
pub mod analyze;
pub mod bench;
pub mod contacts;
pub mod data;
pub mod demo;
pub mod devices;
pub mod eval;
pub mod inspect;
pub mod library;
pub mod preview;
pub mod progress;
pub mod retarget;
pub mod synth;
pub mod train;
pub mod transfer;

/// Which backend runs the work: the GPU (any Vulkan adapter) or the plain-Rust CPU reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendKind {
    #[default]
    Gpu,
    Cpu,
}

/// Where a command runs, from the global `--backend` and `--device`.
#[derive(Clone, Debug, Default)]
pub struct Target {
    pub backend: BackendKind,
    pub device: Option<String>,
}

impl Target {
    pub fn cpu(&self) -> bool {
        self.backend == BackendKind::Cpu
    }

    /// The GPU backend on the chosen device (the environment's options otherwise).
    pub fn gpu(&self) -> anyhow::Result<gpu_style::backend::gpu::GpuBackend> {
        Ok(gpu_style::backend::gpu::GpuBackend::new(
            &gpu_style::backend::gpu::GpuOptions::on_device(self.device.clone()),
        )?)
    }

    /// For the commands that only run on the GPU: refuses `--backend cpu`, then opens the GPU.
    pub fn gpu_only(&self, what: &str) -> anyhow::Result<gpu_style::backend::gpu::GpuBackend> {
        anyhow::ensure!(
            !self.cpu(),
            "{what} runs on the GPU backend only; leave out --backend cpu"
        );
        self.gpu()
    }
}

/// clap's parser for counts that must be at least 1 (batch sizes, epochs, steps, frames, …).
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err(format!("'{s}' is not a whole number")),
    }
}

/// [`at_least_one`] for u64 options.
pub fn at_least_one_u64(s: &str) -> Result<u64, String> {
    at_least_one(s).map(|n| n as u64)
}
