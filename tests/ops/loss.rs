//! MSE, BCE, L1, SmoothL1 and KL, forward and backward: GPU against CPU, and the CPU backward
//! against finite differences.
use crate::common::*;
use gpu_style::backend::prelude::*;

fn loss_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let p = be.from_slice(&random(50, n, 0.02, 0.98), &[n]).unwrap();
    let labels: Vec<f32> =
        random(51, n, 0.0, 1.0).iter().map(|v| (*v > 0.5) as u8 as f32).collect();
    let tgt = be.from_slice(&labels, &[n]).unwrap();
    let soft = t(be, 52, &[n]);
    let out = [
        be.mse(&p, &soft).unwrap(),
        be.mse_backward(&p, &soft, 0.7).unwrap(),
        be.bce(&p, &tgt).unwrap(),
        be.bce_backward(&p, &tgt, 0.7).unwrap(),
    ];
    out.iter().map(|x| read(be, x)).collect()
}

#[test]
fn losses_forward_and_backward() {
    for n in [1, 7, 257, 3001] {
        compare(&format!("loss n{n}"), loss_case(gpu(), n), loss_case(&cpu(), n), 1e-4, 1e-5);
    }
}

fn bce_edge_case<B: Backend>(be: &B) -> Vec<Vec<f32>> {
    // p of exactly 0 and 1: the log clamp keeps the loss finite, as PyTorch's BCELoss does
    let p = be.from_slice(&[0.0, 1.0, 0.0, 1.0], &[4]).unwrap();
    let tgt = be.from_slice(&[0.0, 1.0, 1.0, 0.0], &[4]).unwrap();
    vec![read(be, &be.bce(&p, &tgt).unwrap())]
}

#[test]
fn bce_is_finite_at_saturation() {
    let g = bce_edge_case(gpu());
    compare("bce edge", g.clone(), bce_edge_case(&cpu()), 1e-5, 1e-5);
    assert!((g[0][0] - 50.0).abs() < 1e-3, "two clamped terms of 100 over 4: {}", g[0][0]);
}

fn regression_losses_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let p = tr(be, 10, &[n], -3.0, 3.0);
    let q = tr(be, 11, &[n], -3.0, 3.0);
    let (kd, kl) = be.kl_normal_backward(&p, &q, 0.3).unwrap();
    vec![
        read(be, &be.l1(&p, &q).unwrap()),
        read(be, &be.l1_backward(&p, &q, 0.7).unwrap()),
        read(be, &be.smooth_l1(&p, &q).unwrap()),
        read(be, &be.smooth_l1_backward(&p, &q, 0.7).unwrap()),
        read(be, &be.kl_normal(&p, &q).unwrap()),
        read(be, &kd),
        read(be, &kl),
    ]
}

#[test]
fn regression_losses_gpu_match_cpu() {
    for n in [1, 7, 257, 5003] {
        compare(
            &format!("losses n{n}"),
            regression_losses_case(gpu(), n),
            regression_losses_case(&cpu(), n),
            1e-4,
            1e-5,
        );
    }
}

#[test]
fn regression_loss_backward_matches_finite_differences() {
    let be = cpu();
    let n = 9;
    // keep |p − t| away from 0 (L1's kink) and from 1 (SmoothL1's seam)
    let t0 = random(50, n, -1.0, 1.0);
    let p0: Vec<f32> = t0
        .iter()
        .zip(random(51, n, 0.2, 0.8))
        .zip(random(52, n, 0.0, 1.0))
        .map(|((t, d), s)| if s > 0.5 { t + d } else { t - d - 1.0 })
        .collect();
    let one = [1.3f32];
    let l1 = be.l1_backward(&c(&p0, &[n]), &c(&t0, &[n]), 1.3).unwrap();
    check(
        "l1",
        &p0,
        &one,
        |p| be.to_vec(&be.l1(&c(p, &[n]), &c(&t0, &[n])).unwrap()).unwrap(),
        &be.to_vec(&l1).unwrap(),
    );
    let sl1 = be.smooth_l1_backward(&c(&p0, &[n]), &c(&t0, &[n]), 1.3).unwrap();
    check(
        "smooth_l1",
        &p0,
        &one,
        |p| be.to_vec(&be.smooth_l1(&c(p, &[n]), &c(&t0, &[n])).unwrap()).unwrap(),
        &be.to_vec(&sl1).unwrap(),
    );
    let (kmu, klv) = be.kl_normal_backward(&c(&p0, &[n]), &c(&t0, &[n]), 1.3).unwrap();
    check(
        "kl dmu",
        &p0,
        &one,
        |p| be.to_vec(&be.kl_normal(&c(p, &[n]), &c(&t0, &[n])).unwrap()).unwrap(),
        &be.to_vec(&kmu).unwrap(),
    );
    check(
        "kl dlogvar",
        &t0,
        &one,
        |q| be.to_vec(&be.kl_normal(&c(&p0, &[n]), &c(q, &[n])).unwrap()).unwrap(),
        &be.to_vec(&klv).unwrap(),
    );
}
