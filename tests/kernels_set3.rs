//! Kernel set 3 (skeleton-graph mixing, temporal pooling and upsampling, instance norm, AdaIN):
//! GPU against the CPU reference on awkward shapes, and the CPU backward against central finite
//! differences (h = 1e-2; tolerance 2e-3 + 1e-2·|g|).
mod common;
use common::{assert_close, cpu, fd_check, gpu, random};
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::prelude::*;

fn t<B: Backend>(be: &B, seed: u64, shape: &[usize], lo: f32, hi: f32) -> B::Tensor {
    be.from_slice(&random(seed, shape.iter().product(), lo, hi), shape).unwrap()
}

fn v<B: Backend>(be: &B, x: &B::Tensor) -> Vec<f32> {
    be.to_vec(x).unwrap()
}

/// A sparse adjacency: about a third of the edges are zero, as in a skeleton graph.
fn adjacency(seed: u64, k: usize, n_out: usize, n_in: usize) -> Vec<f32> {
    random(seed, k * n_out * n_in, -1.0, 1.0)
        .into_iter()
        .map(|a| if a < -0.3 { 0.0 } else { a.abs() })
        .collect()
}

fn graph_case<B: Backend>(
    be: &B,
    rows: usize,
    k: usize,
    n_out: usize,
    n_in: usize,
    c: usize,
) -> Vec<Vec<f32>> {
    let x = t(be, 1, &[rows, n_in, k * c], -1.0, 1.0);
    let a = be.from_slice(&adjacency(2, k, n_out, n_in), &[k, n_out, n_in]).unwrap();
    let m = t(be, 3, &[k, n_out, n_in], 0.5, 1.5);
    let y = be.graph_mix(&x, &a, &m).unwrap();
    let dy = t(be, 4, &[rows, n_out, c], -1.0, 1.0);
    let dm = t(be, 5, &[k, n_out, n_in], -1.0, 1.0);
    let dx = be.graph_mix_backward(&x, &a, &m, &dy, Some(&dm)).unwrap();
    [y, dx, dm].iter().map(|x| v(be, x)).collect()
}

fn temporal_case<B: Backend>(
    be: &B,
    outer: usize,
    frames: usize,
    inner: usize,
    factor: usize,
) -> Vec<Vec<f32>> {
    let x = t(be, 10, &[outer, frames, inner], -1.0, 1.0);
    let p = be.avg_pool_time(&x, factor).unwrap();
    let dp = be.avg_pool_time_backward(&p, factor, frames).unwrap();
    let u = be.upsample_time(&x, factor, 1.0).unwrap();
    let du = be.upsample_time_backward(&u, factor).unwrap();
    [p, dp, u, du].iter().map(|x| v(be, x)).collect()
}

fn instance_case<B: Backend>(be: &B, b: usize, frames: usize, c: usize) -> Vec<Vec<f32>> {
    let x = t(be, 20, &[b, frames, c], -2.0, 3.0);
    let (xhat, mean, rstd) = be.instance_norm(&x, 1e-5).unwrap();
    let g = t(be, 21, &[b, c], -0.5, 0.5);
    let beta = t(be, 22, &[b, c], -0.5, 0.5);
    let y = be.adain(&xhat, &g, &beta).unwrap();
    let dy = t(be, 23, &[b, frames, c], -1.0, 1.0);
    let (dxhat, dg, db) = be.adain_backward(&xhat, &g, &dy).unwrap();
    let dx = be.instance_norm_backward(&x, &mean, &rstd, &dxhat).unwrap();
    [xhat, mean, rstd, y, dxhat, dg, db, dx].iter().map(|x| v(be, x)).collect()
}

fn compare(name: &str, g: Vec<Vec<f32>>, c: Vec<Vec<f32>>, rtol: f32, atol: f32) {
    for (i, (a, b)) in g.iter().zip(&c).enumerate() {
        assert_close(&format!("{name} output {i}"), a, b, rtol, atol);
    }
}

#[test]
fn set3_gpu_matches_cpu() {
    // (rows, K, N_out, N_in, C): a 22-joint graph with 3 hop slices, pooling 22 → 5, one row;
    // C a multiple of 4 takes the four-channel kernels (a 19-joint graph, pooling 19 → 11 over
    // rows in three chunks of the importance gradient)
    for (rows, k, n_out, n_in, c) in [
        (1, 1, 1, 1, 1),
        (7, 3, 22, 22, 5),
        (33, 1, 5, 22, 17),
        (2, 2, 10, 10, 64),
        (9, 3, 19, 19, 16),
        (37, 1, 11, 19, 12),
    ] {
        compare(
            &format!("graph_mix {rows} {k} {n_out}x{n_in} c{c}"),
            graph_case(gpu(), rows, k, n_out, n_in, c),
            graph_case(&cpu(), rows, k, n_out, n_in, c),
            1e-4,
            1e-4,
        );
    }
    for (outer, frames, inner, factor) in [(1, 1, 1, 1), (3, 7, 5, 2), (2, 64, 33, 8), (5, 9, 1, 4)]
    {
        compare(
            &format!("temporal {outer}x{frames}x{inner} /{factor}"),
            temporal_case(gpu(), outer, frames, inner, factor),
            temporal_case(&cpu(), outer, frames, inner, factor),
            1e-5,
            1e-6,
        );
    }
    for (b, frames, c) in [(1, 2, 1), (3, 7, 33), (2, 64, 320)] {
        compare(
            &format!("instance norm {b}x{frames}x{c}"),
            instance_case(gpu(), b, frames, c),
            instance_case(&cpu(), b, frames, c),
            1e-4,
            1e-4,
        );
    }
}

#[test]
fn pooling_drops_the_tail_and_rejects_short_input() {
    let be = cpu();
    let x = be.from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0], &[1, 5, 1]).unwrap();
    assert_eq!(v(&be, &be.avg_pool_time(&x, 2).unwrap()), vec![1.5, 3.5]);
    let d =
        be.avg_pool_time_backward(&be.from_slice(&[2.0, 4.0], &[1, 2, 1]).unwrap(), 2, 5).unwrap();
    assert_eq!(v(&be, &d), vec![1.0, 1.0, 2.0, 2.0, 0.0]);
    assert!(be.avg_pool_time(&x, 6).is_err());
    let bad = be.graph_mix(&x, &be.zeros(&[1, 2, 3]).unwrap(), &be.zeros(&[1, 2, 3]).unwrap());
    assert!(bad.unwrap_err().to_string().contains("graph_mix"));
}

// ---- finite differences on the CPU reference ----

fn c(data: &[f32], shape: &[usize]) -> <CpuBackend as TensorOps>::Tensor {
    cpu().from_slice(data, shape).unwrap()
}

#[test]
fn set3_backward_matches_finite_differences() {
    let be = cpu();
    let (rows, k, n_out, n_in, ch) = (2, 2, 3, 4, 3);
    let x0 = random(30, rows * n_in * k * ch, -1.0, 1.0);
    let a0 = adjacency(31, k, n_out, n_in);
    let m0 = random(32, k * n_out * n_in, 0.5, 1.5);
    let r = random(33, rows * n_out * ch, -1.0, 1.0);
    let (xs, es) = ([rows, n_in, k * ch], [k, n_out, n_in]);
    let mix =
        |x: &[f32], m: &[f32]| v(&be, &be.graph_mix(&c(x, &xs), &c(&a0, &es), &c(m, &es)).unwrap());
    let dm = be.zeros(&es).unwrap();
    let dx = be
        .graph_mix_backward(
            &c(&x0, &xs),
            &c(&a0, &es),
            &c(&m0, &es),
            &c(&r, &[rows, n_out, ch]),
            Some(&dm),
        )
        .unwrap();
    fd_check("graph_mix dx", 1e-2, &x0, &r, |x| mix(x, &m0), &v(&be, &dx));
    fd_check("graph_mix d_importance", 1e-2, &m0, &r, |m| mix(&x0, m), &v(&be, &dm));

    let (outer, frames, inner, factor) = (2, 7, 3, 3);
    let x0 = random(40, outer * frames * inner, -1.0, 1.0);
    let r = random(41, outer * (frames / factor) * inner, -1.0, 1.0);
    let d = be
        .avg_pool_time_backward(&c(&r, &[outer, frames / factor, inner]), factor, frames)
        .unwrap();
    fd_check(
        "avg_pool_time",
        1e-2,
        &x0,
        &r,
        |x| v(&be, &be.avg_pool_time(&c(x, &[outer, frames, inner]), factor).unwrap()),
        &v(&be, &d),
    );
    let r = random(42, outer * frames * factor * inner, -1.0, 1.0);
    let d = be.upsample_time_backward(&c(&r, &[outer, frames * factor, inner]), factor).unwrap();
    fd_check(
        "upsample_time",
        1e-2,
        &x0,
        &r,
        |x| v(&be, &be.upsample_time(&c(x, &[outer, frames, inner]), factor, 1.0).unwrap()),
        &v(&be, &d),
    );

    let (b, frames, ch) = (2, 5, 3);
    let x0 = random(50, b * frames * ch, -2.0, 2.0);
    let g0 = random(51, b * ch, -0.5, 0.5);
    let beta0 = random(52, b * ch, -0.5, 0.5);
    let r = random(53, b * frames * ch, -1.0, 1.0);
    let s = [b, frames, ch];
    let full = |x: &[f32], g: &[f32], bt: &[f32]| {
        let (xhat, _, _) = be.instance_norm(&c(x, &s), 1e-5).unwrap();
        v(&be, &be.adain(&xhat, &c(g, &[b, ch]), &c(bt, &[b, ch])).unwrap())
    };
    let (xhat, mean, rstd) = be.instance_norm(&c(&x0, &s), 1e-5).unwrap();
    let (dxhat, dg, db) = be.adain_backward(&xhat, &c(&g0, &[b, ch]), &c(&r, &s)).unwrap();
    let dx = be.instance_norm_backward(&c(&x0, &s), &mean, &rstd, &dxhat).unwrap();
    fd_check("instance norm + adain dx", 1e-2, &x0, &r, |x| full(x, &g0, &beta0), &v(&be, &dx));
    fd_check("adain dgamma", 1e-2, &g0, &r, |g| full(&x0, g, &beta0), &v(&be, &dg));
    fd_check("adain dbeta", 1e-2, &beta0, &r, |bt| full(&x0, &g0, bt), &v(&be, &db));
}
