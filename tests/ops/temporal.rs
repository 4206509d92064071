//! Temporal pooling and upsampling, forward and backward: GPU against CPU, and the CPU backward
//! against finite differences.
use crate::common::*;
use gpu_style::backend::prelude::*;

fn temporal_case<B: Backend>(
    be: &B,
    outer: usize,
    frames: usize,
    inner: usize,
    factor: usize,
) -> Vec<Vec<f32>> {
    let x = tr(be, 10, &[outer, frames, inner], -1.0, 1.0);
    let p = be.avg_pool_time(&x, factor).unwrap();
    let dp = be.avg_pool_time_backward(&p, factor, frames).unwrap();
    let u = be.upsample_time(&x, factor, 1.0).unwrap();
    let du = be.upsample_time_backward(&u, factor).unwrap();
    [p, dp, u, du].iter().map(|x| read(be, x)).collect()
}

#[test]
fn pooling_and_upsampling_gpu_match_cpu() {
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
}

#[test]
fn pooling_drops_the_tail_and_rejects_short_input() {
    let be = cpu();
    let x = be.from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0], &[1, 5, 1]).unwrap();
    assert_eq!(read(&be, &be.avg_pool_time(&x, 2).unwrap()), vec![1.5, 3.5]);
    let d =
        be.avg_pool_time_backward(&be.from_slice(&[2.0, 4.0], &[1, 2, 1]).unwrap(), 2, 5).unwrap();
    assert_eq!(read(&be, &d), vec![1.0, 1.0, 2.0, 2.0, 0.0]);
    assert!(be.avg_pool_time(&x, 6).is_err());
}

#[test]
fn pooling_and_upsampling_backward_match_finite_differences() {
    let be = cpu();
    let (outer, frames, inner, factor) = (2, 7, 3, 3);
    let x0 = random(40, outer * frames * inner, -1.0, 1.0);
    let r = random(41, outer * (frames / factor) * inner, -1.0, 1.0);
    let d = be
        .avg_pool_time_backward(&c(&r, &[outer, frames / factor, inner]), factor, frames)
        .unwrap();
    check(
        "avg_pool_time",
        &x0,
        &r,
        |x| read(&be, &be.avg_pool_time(&c(x, &[outer, frames, inner]), factor).unwrap()),
        &read(&be, &d),
    );
    let r = random(42, outer * frames * factor * inner, -1.0, 1.0);
    let d = be.upsample_time_backward(&c(&r, &[outer, frames * factor, inner]), factor).unwrap();
    check(
        "upsample_time",
        &x0,
        &r,
        |x| read(&be, &be.upsample_time(&c(x, &[outer, frames, inner]), factor, 1.0).unwrap()),
        &read(&be, &d),
    );
}
