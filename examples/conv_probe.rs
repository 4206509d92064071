use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
use gpu_style::backend::prelude::*;
use gpu_style::backend::{Conv1dSpec, Padding};
use std::time::Instant;
fn main() {
    let g = GpuBackend::new(&GpuOptions::default()).unwrap();
    let spec = Conv1dSpec { padding: Padding::Reflect, dilation: 1 };
    for &(b, cin, cout, t, k) in &[(64usize, 32usize, 32usize, 60usize, 5usize), (64, 3, 32, 60, 11)] {
        let x = g.from_slice(&vec![0.5; b * cin * t], &[b, cin, t]).unwrap();
        let w = g.from_slice(&vec![0.25; cout * cin * k], &[cout, cin, k]).unwrap();
        let bias = g.zeros(&[cout]).unwrap();
        let dy = g.from_slice(&vec![0.1; b * cout * t], &[b, cout, t]).unwrap();
        let dw = g.zeros(&[cout, cin, k]).unwrap();
        let db = g.zeros(&[cout]).unwrap();
        let flops = 2.0 * (b * cout * t * cin * k) as f64;
        let iters = 20;
        let _ = g.to_vec(&g.conv1d(&x, &w, Some(&bias), spec).unwrap());
        let _ = g.to_vec(&g.conv1d_backward(&x, &w, &dy, spec, &dw, Some(&db)).unwrap());
        let s = Instant::now();
        for _ in 0..iters { let _ = g.conv1d(&x, &w, Some(&bias), spec).unwrap(); }
        g.wait_idle().unwrap();
        let f = s.elapsed().as_secs_f64() / iters as f64;
        let s = Instant::now();
        for _ in 0..iters { let _ = g.conv1d_backward(&x, &w, &dy, spec, &dw, Some(&db)).unwrap(); }
        g.wait_idle().unwrap();
        let bw = s.elapsed().as_secs_f64() / iters as f64;
        println!("conv b{b} cin{cin} cout{cout} t{t} k{k}: fwd {:.2} ms ({:.2} GFLOP/s), bwd {:.2} ms ({:.2} GFLOP/s)", f * 1e3, flops / f / 1e9, bw * 1e3, 2.0 * flops / bw / 1e9);
    }
}
