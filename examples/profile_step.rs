//! Per-kernel GPU time of one model's training step, from timestamp queries: where a step's time
//! goes, for kernel work. `cargo run --release --example profile_step -- contact|manifold|transfer|refine`
//! (`refine`: a 10 s clip's transfer with the default latent refinement, not a training step)
use gpu_style::backend::gpu::{GpuBackend, GpuOptions};

fn main() -> anyhow::Result<()> {
    let model = std::env::args().nth(1).unwrap_or_else(|| "contact".into());
    let be = GpuBackend::new(&GpuOptions::default())?;
    let step = |be: &GpuBackend, budget: f64| -> gpu_style::error::Result<f64> {
        match model.as_str() {
            "manifold" => gpu_style::bench::manifold_train_step_ms(be, 16, budget),
            "transfer" => gpu_style::bench::transfer_train_step_ms(be, 8, budget),
            "refine" => gpu_style::bench::transfer_clip_ms(
                be,
                budget,
                gpu_style::transfer::LatentOptions::DEFAULT,
            ),
            _ => gpu_style::bench::contact_train_step_ms(be, 64, 60, budget),
        }
    };
    println!("{model} step: {:.1} ms (wall, unprofiled)", step(&be, 3.0)?);
    be.enable_profiling()?;
    step(&be, 3.0)?;
    let report = be.profile_report();
    let total: f64 = report.iter().map(|k| k.total_ms).sum();
    for k in report.iter().take(25) {
        println!(
            "{:5.1}%  {:8.1} ms {:6} dispatches  {}",
            100.0 * k.total_ms / total,
            k.total_ms,
            k.dispatches,
            k.kernel
        );
    }
    Ok(())
}
