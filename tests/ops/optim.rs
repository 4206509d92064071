//! AdamW and gradient clipping by global norm, GPU against CPU.
use crate::common::*;
use gpu_style::backend::{AdamWHyper, Backend};

fn adamw_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let p = t(be, 60, &[n]);
    let m = be.zeros(&[n]).unwrap();
    let v = be.zeros(&[n]).unwrap();
    for step in 1..=3 {
        let g = t(be, 60 + step, &[n]);
        let h = AdamWHyper::at_step(1e-2, 1e-2, 0.9, 0.999, 1e-8, step);
        be.adamw_step(&p, &g, &m, &v, &h).unwrap();
    }
    vec![read(be, &p), read(be, &m), read(be, &v)]
}

#[test]
fn adamw_three_steps() {
    for n in [1, 33, 257] {
        compare(&format!("adamw n{n}"), adamw_case(gpu(), n), adamw_case(&cpu(), n), 1e-4, 1e-6);
    }
}

fn clip_case<B: Backend>(be: &B, max_norm: f32) -> Vec<Vec<f32>> {
    let a = t(be, 70, &[7, 33]);
    let b = t(be, 71, &[257]);
    let c = t(be, 72, &[1]);
    let nc = be.clip_grad_norm(&[&a, &b, &c], max_norm).unwrap();
    vec![read(be, &nc), read(be, &a), read(be, &b), read(be, &c)]
}

#[test]
fn grad_clip_by_global_norm() {
    for max_norm in [0.5, 1e6] {
        let g = clip_case(gpu(), max_norm);
        compare(&format!("clip {max_norm}"), g.clone(), clip_case(&cpu(), max_norm), 1e-4, 1e-5);
        // the clipped norm is max_norm when clipping happened, else unchanged
        let total: f32 = g[1..].iter().flatten().map(|x| x * x).sum::<f32>().sqrt();
        let expected = g[0][0].min(max_norm);
        assert!(
            (total - expected).abs() < 1e-3 * expected.max(1.0),
            "norm after clip {total}, expected {expected}"
        );
    }
}
