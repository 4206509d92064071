//! Per-kernel GPU time of the f_δ training step (batch 64 × 60 frames), from timestamp queries.
use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
use gpu_style::backend::prelude::*;
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::optim::{adamw::AdamWConfig, AdamW};

fn main() -> anyhow::Result<()> {
    let be = GpuBackend::new(&GpuOptions::default())?;
    let net = ContactNet::new(&be, ContactNetConfig::paper(), 1)?;
    let mut opt = AdamW::new(&be, &net, AdamWConfig::new(1e-4, 1e-2))?;
    let hip = be.from_slice(&vec![0.3; 64 * 3 * 60], &[64, 3, 60])?;
    let labels = be.from_slice(&vec![1.0; 64 * 2 * 60], &[64, 2, 60])?;
    for _ in 0..3 {
        net.train_step(&be, &mut opt, &hip, &labels)?;
    }
    be.wait_idle()?;
    let t = std::time::Instant::now();
    for _ in 0..10 {
        net.train_step(&be, &mut opt, &hip, &labels)?;
    }
    be.wait_idle()?;
    println!("wall per step {:.1} ms", t.elapsed().as_secs_f64() * 100.0);
    be.enable_profiling()?;
    for _ in 0..10 {
        net.train_step(&be, &mut opt, &hip, &labels)?;
    }
    be.wait_idle()?;
    let mut total = 0.0;
    for k in be.profile_report() {
        total += k.total_ms;
        println!("{:8.2} ms/step {:5} dispatches/step  {}", k.total_ms / 10.0, k.dispatches / 10, k.kernel);
    }
    println!("GPU total {:.1} ms/step", total / 10.0);
    Ok(())
}
