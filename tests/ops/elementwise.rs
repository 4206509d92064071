//! Elementwise arithmetic, forward and backward, GPU against CPU.
use crate::common::*;
use gpu_style::backend::Backend;

fn elementwise_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let a = t(be, 10, &[n]);
    let b = t(be, 11, &[n]);
    let dy = t(be, 12, &[n]);
    let add = be.add_scaled(&a, &b, 0.1).unwrap();
    let (da, db) = be.add_scaled_backward(&dy, 0.1).unwrap();
    let mul = be.mul(&a, &b).unwrap();
    let (ma, mb) = be.mul_backward(&a, &b, &dy).unwrap();
    let sc = be.scale(&a, -2.5).unwrap();
    let acc = t(be, 13, &[n]);
    be.accumulate(&acc, &b, 0.5).unwrap();
    let filled = be.zeros(&[n]).unwrap();
    be.fill(&filled, 3.25).unwrap();
    [add, da, db, mul, ma, mb, sc, acc, filled].iter().map(|x| read(be, x)).collect()
}

#[test]
fn elementwise_forward_and_backward() {
    // 4_200_001 needs more than 65535 workgroups of 64, so it checks the 2-D grid wrap.
    for n in [1, 7, 33, 257, 70_001, 4_200_001] {
        compare(
            &format!("elementwise n{n}"),
            elementwise_case(gpu(), n),
            elementwise_case(&cpu(), n),
            RTOL,
            ATOL,
        );
    }
}
