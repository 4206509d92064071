//! Layer norm, instance norm and AdaIN, forward and backward: GPU against CPU, and the CPU
//! backward against finite differences.
use crate::common::*;
use gpu_style::backend::prelude::*;

fn layer_norm_case<B: Backend>(be: &B, rows: usize, d: usize) -> Vec<Vec<f32>> {
    let x = tr(be, 1, &[rows, d], -2.0, 2.0);
    let g = tr(be, 2, &[d], 0.5, 1.5);
    let b = tr(be, 3, &[d], -0.5, 0.5);
    let (y, mean, rstd) = be.layer_norm(&x, &g, &b, 1e-5).unwrap();
    let dy = tr(be, 4, &[rows, d], -1.0, 1.0);
    let (dg, db) = (tr(be, 5, &[d], -1.0, 1.0), tr(be, 6, &[d], -1.0, 1.0));
    let dx = be.layer_norm_backward(&x, &g, &mean, &rstd, &dy, Some((&dg, &db))).unwrap();
    // frozen γ and β: the same input gradient, without the parameter sums
    let dx_frozen = be.layer_norm_backward(&x, &g, &mean, &rstd, &dy, None).unwrap();
    assert_eq!(read(be, &dx), read(be, &dx_frozen), "layer norm dx with and without γ, β grads");
    [y, mean, rstd, dx, dg, db].iter().map(|x| read(be, x)).collect()
}

fn instance_case<B: Backend>(be: &B, b: usize, frames: usize, c: usize) -> Vec<Vec<f32>> {
    let x = tr(be, 20, &[b, frames, c], -2.0, 3.0);
    let (xhat, mean, rstd) = be.instance_norm(&x, 1e-5).unwrap();
    let g = tr(be, 21, &[b, c], -0.5, 0.5);
    let beta = tr(be, 22, &[b, c], -0.5, 0.5);
    let y = be.adain(&xhat, &g, &beta).unwrap();
    let dy = tr(be, 23, &[b, frames, c], -1.0, 1.0);
    let (dxhat, dg, db) = be.adain_backward(&xhat, &g, &dy).unwrap();
    let dx = be.instance_norm_backward(&x, &mean, &rstd, &dxhat).unwrap();
    [xhat, mean, rstd, y, dxhat, dg, db, dx].iter().map(|x| read(be, x)).collect()
}

#[test]
fn layer_norm_gpu_matches_cpu() {
    // d a multiple of 4 takes the four-column kernels (3×256, 65×12)
    for (rows, d) in [(1, 1), (7, 33), (257, 7), (3, 256), (65, 12)] {
        compare(
            &format!("layer_norm {rows}x{d}"),
            layer_norm_case(gpu(), rows, d),
            layer_norm_case(&cpu(), rows, d),
            1e-4,
            1e-4,
        );
    }
}

#[test]
fn instance_norm_and_adain_gpu_match_cpu() {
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
fn layer_norm_backward_matches_finite_differences() {
    let be = cpu();
    let (rows, d) = (3, 5);
    let x0 = random(40, rows * d, -2.0, 2.0);
    let g0 = random(41, d, 0.5, 1.5);
    let b0 = random(42, d, -0.5, 0.5);
    let r = random(43, rows * d, -1.0, 1.0);
    let ln = |x: &[f32], g: &[f32], b: &[f32]| {
        be.to_vec(&be.layer_norm(&c(x, &[rows, d]), &c(g, &[d]), &c(b, &[d]), 1e-5).unwrap().0)
            .unwrap()
    };
    let (_, mean, rstd) =
        be.layer_norm(&c(&x0, &[rows, d]), &c(&g0, &[d]), &c(&b0, &[d]), 1e-5).unwrap();
    let (dg, db) = (be.zeros(&[d]).unwrap(), be.zeros(&[d]).unwrap());
    let dx = be
        .layer_norm_backward(
            &c(&x0, &[rows, d]),
            &c(&g0, &[d]),
            &mean,
            &rstd,
            &c(&r, &[rows, d]),
            Some((&dg, &db)),
        )
        .unwrap();
    check("layer_norm dx", &x0, &r, |x| ln(x, &g0, &b0), &be.to_vec(&dx).unwrap());
    check("layer_norm dgamma", &g0, &r, |g| ln(&x0, g, &b0), &be.to_vec(&dg).unwrap());
    check("layer_norm dbeta", &b0, &r, |b| ln(&x0, &g0, b), &be.to_vec(&db).unwrap());
}

#[test]
fn instance_norm_and_adain_backward_match_finite_differences() {
    let be = cpu();
    let (b, frames, ch) = (2, 5, 3);
    let x0 = random(50, b * frames * ch, -2.0, 2.0);
    let g0 = random(51, b * ch, -0.5, 0.5);
    let beta0 = random(52, b * ch, -0.5, 0.5);
    let r = random(53, b * frames * ch, -1.0, 1.0);
    let s = [b, frames, ch];
    let full = |x: &[f32], g: &[f32], bt: &[f32]| {
        let (xhat, _, _) = be.instance_norm(&c(x, &s), 1e-5).unwrap();
        read(&be, &be.adain(&xhat, &c(g, &[b, ch]), &c(bt, &[b, ch])).unwrap())
    };
    let (xhat, mean, rstd) = be.instance_norm(&c(&x0, &s), 1e-5).unwrap();
    let (dxhat, dg, db) = be.adain_backward(&xhat, &c(&g0, &[b, ch]), &c(&r, &s)).unwrap();
    let dx = be.instance_norm_backward(&c(&x0, &s), &mean, &rstd, &dxhat).unwrap();
    check("instance norm + adain dx", &x0, &r, |x| full(x, &g0, &beta0), &read(&be, &dx));
    check("adain dgamma", &g0, &r, |g| full(&x0, g, &beta0), &read(&be, &dg));
    check("adain dbeta", &beta0, &r, |bt| full(&x0, &g0, bt), &read(&be, &db));
}

#[test]
fn layer_norm_shape_errors_name_the_op() {
    let g = gpu();
    let x = g.zeros(&[3, 4]).unwrap();
    let msg = g
        .layer_norm(&x, &g.zeros(&[5]).unwrap(), &g.zeros(&[4]).unwrap(), 1e-5)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("layer_norm") && msg.contains("[3, 4]"), "{msg}");
}

fn add_layer_norm_case<B: Backend>(be: &B, rows: usize, d: usize) -> Vec<Vec<f32>> {
    let a = tr(be, 30, &[rows, d], -2.0, 2.0);
    let r = tr(be, 31, &[rows, d], -1.0, 1.0);
    let g = tr(be, 32, &[d], 0.5, 1.5);
    let b = tr(be, 33, &[d], -0.5, 0.5);
    let (sum, y, mean, rstd) = be.add_layer_norm(&a, &r, &g, &b, 1e-5).unwrap();
    // the norm of the sum, as the unfused ops give it
    let (y2, mean2, rstd2) = be.layer_norm(&be.add(&a, &r).unwrap(), &g, &b, 1e-5).unwrap();
    assert_close("fused y", &read(be, &y), &read(be, &y2), 1e-5, 1e-6);
    assert_close("fused mean", &read(be, &mean), &read(be, &mean2), 1e-5, 1e-6);
    assert_close("fused rstd", &read(be, &rstd), &read(be, &rstd2), 1e-5, 1e-6);
    [sum, y, mean, rstd].iter().map(|x| read(be, x)).collect()
}

#[test]
fn residual_add_into_layer_norm_matches_the_add_then_the_norm() {
    // d a multiple of 4 runs the fused kernel; 6 columns the two ops
    for (rows, d) in [(70, 64), (5, 4), (9, 6)] {
        compare(
            &format!("add_layer_norm {rows}x{d}"),
            add_layer_norm_case(gpu(), rows, d),
            add_layer_norm_case(&cpu(), rows, d),
            RTOL,
            ATOL,
        );
    }
}
