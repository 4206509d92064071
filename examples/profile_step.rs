use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
fn main() {
    let g = GpuBackend::new(&GpuOptions::default()).unwrap();
    gpu_style::bench::contact_train_step_ms(&g, 64, 60, 0.0).unwrap();
    g.enable_profiling().unwrap();
    let ms = gpu_style::bench::contact_train_step_ms(&g, 64, 60, 1.0).unwrap();
    println!("step {ms:.1} ms");
    let r = g.profile_report();
    let total: f64 = r.iter().map(|k| k.total_ms).sum();
    println!("total kernel time {total:.1} ms");
    for k in r.iter().take(25) { println!("{:>9.2} ms {:>6} {}", k.total_ms, k.dispatches, k.kernel); }
}
