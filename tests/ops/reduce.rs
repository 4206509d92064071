//! Sums, means and axis sums with their backward, GPU against CPU.
use crate::common::*;
use gpu_style::backend::Backend;

fn reduce_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let x = t(be, 40, &[n]);
    let s = be.sum(&x).unwrap();
    let m = be.mean(&x).unwrap();
    let g = be.broadcast_scalar(&s, &[n], 0.5).unwrap();
    vec![read(be, &s), read(be, &m), read(be, &g)]
}

fn reduce_axes_case<B: Backend>(be: &B, outer: usize, mid: usize, inner: usize) -> Vec<Vec<f32>> {
    let x = t(be, 41, &[outer, mid, inner]);
    let out = be.zeros(&[mid]).unwrap();
    be.sum_outer_inner(&x, outer, mid, inner, &out, false).unwrap();
    let acc = t(be, 42, &[mid]);
    be.sum_outer_inner(&x, outer, mid, inner, &acc, true).unwrap();
    vec![read(be, &out), read(be, &acc)]
}

#[test]
fn reductions_and_their_backward() {
    for n in [1, 7, 33, 257, 5000, 100_003] {
        compare(&format!("sum n{n}"), reduce_case(gpu(), n), reduce_case(&cpu(), n), 1e-4, 1e-3);
    }
    // many rows of few columns (bias gradients) sum in row chunks first: 1280×64 in 20 chunks
    // of four columns at a time, 1000×3 in 15 (the last one short), 19456×12 (the per-joint
    // linears) in 304 of four columns; with inner > 1 (a conv's bias over batch and time)
    // 3×5×257 in 3, f_δ's 64×32×60 in 32, 50×7×9 in 7 (the last one short)
    let cases = [
        (1, 1, 1),
        (7, 33, 1),
        (3, 5, 257),
        (33, 1, 7),
        (1280, 64, 1),
        (1000, 3, 1),
        (64, 32, 60),
        (50, 7, 9),
        (19456, 12, 1),
    ];
    for (o, m, i) in cases {
        compare(
            &format!("sum_outer_inner {o}x{m}x{i}"),
            reduce_axes_case(gpu(), o, m, i),
            reduce_axes_case(&cpu(), o, m, i),
            1e-4,
            1e-4,
        );
    }
}
