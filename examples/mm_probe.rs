use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
use gpu_style::backend::prelude::*;
use gpu_style::backend::Transpose;
use std::time::Instant;
fn main() {
    let g = GpuBackend::new(&GpuOptions::default()).unwrap();
    for &n in &[256usize, 512, 1024] {
        for (ta, tb) in [(Transpose::No, Transpose::No), (Transpose::No, Transpose::Yes), (Transpose::Yes, Transpose::No)] {
            let a = g.from_slice(&vec![0.5; n * n], &[n, n]).unwrap();
            let b = g.from_slice(&vec![0.25; n * n], &[n, n]).unwrap();
            let c = g.matmul(&a, ta, &b, tb, None).unwrap();
            g.to_vec(&c).unwrap();
            let iters = if n >= 1024 { 3 } else { 10 };
            let t = Instant::now();
            for _ in 0..iters { let _ = g.matmul(&a, ta, &b, tb, None).unwrap(); }
            g.wait_idle().unwrap();
            let s = t.elapsed().as_secs_f64() / iters as f64;
            println!("n={n} {ta:?}{tb:?}: {:.2} GFLOP/s ({:.1} ms)", 2.0 * (n * n * n) as f64 / s / 1e9, s * 1e3);
        }
    }
}
