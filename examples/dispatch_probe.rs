//! How the workgroup cap of elementwise kernels (`KernelChoice::elementwise_max_workgroups`)
//! moves an add and whole training steps on the selected adapter: the adapter's cap against
//! 1024, alternating. `cargo run --release --example dispatch_probe`
use gpu_style::backend::gpu::{GpuBackend, GpuOptions, KernelChoice};
use gpu_style::backend::prelude::*;

fn add_ms(be: &GpuBackend, n: usize) -> anyhow::Result<f64> {
    let (a, b) = (be.from_slice(&vec![1.0f32; n], &[n])?, be.from_slice(&vec![2.0f32; n], &[n])?);
    let mut x = be.add(&a, &b)?;
    be.finish()?;
    let (start, reps) = (std::time::Instant::now(), 100);
    for _ in 0..reps {
        x = be.add(&x, &b)?;
    }
    be.finish()?;
    Ok(start.elapsed().as_secs_f64() * 1e3 / reps as f64)
}

fn main() -> anyhow::Result<()> {
    let chosen = GpuBackend::new(&GpuOptions::default())?.kernels();
    let with_cap = |cap: u32| {
        let kernels = KernelChoice { elementwise_max_workgroups: cap, ..chosen };
        GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..GpuOptions::default() })
    };
    let cap = chosen.elementwise_max_workgroups;
    let (wide, capped) = (with_cap(1024)?, with_cap(cap)?);
    for _ in 0..3 {
        let adds = [122_880, 1 << 20].map(|n| {
            (n, add_ms(&wide, n).unwrap_or(f64::NAN), add_ms(&capped, n).unwrap_or(f64::NAN))
        });
        for (n, w, c) in adds {
            println!("add of {n}: {w:.3} ms with up to 1024 workgroups, {c:.3} with {cap}");
        }
        let fw = gpu_style::bench::contact_train_step_ms(&wide, 64, 60, 2.0)?;
        let fc = gpu_style::bench::contact_train_step_ms(&capped, 64, 60, 2.0)?;
        let mw = gpu_style::bench::manifold_train_step_ms(&wide, 16, 3.0)?;
        let mc = gpu_style::bench::manifold_train_step_ms(&capped, 16, 3.0)?;
        println!("f_δ step {fw:.1} against {fc:.1} ms; manifold step {mw:.1} against {mc:.1} ms");
    }
    Ok(())
}
