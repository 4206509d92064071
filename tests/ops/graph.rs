//! Skeleton-graph mixing, forward and backward: GPU against CPU, and the CPU backward against
//! finite differences.
use crate::common::*;
use gpu_style::backend::prelude::*;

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
    let x = tr(be, 1, &[rows, n_in, k * c], -1.0, 1.0);
    let a = be.from_slice(&adjacency(2, k, n_out, n_in), &[k, n_out, n_in]).unwrap();
    let m = tr(be, 3, &[k, n_out, n_in], 0.5, 1.5);
    let y = be.graph_mix(&x, &a, &m).unwrap();
    let dy = tr(be, 4, &[rows, n_out, c], -1.0, 1.0);
    let dm = tr(be, 5, &[k, n_out, n_in], -1.0, 1.0);
    let dx = be.graph_mix_backward(&x, &a, &m, &dy, Some(&dm)).unwrap();
    [y, dx, dm].iter().map(|x| read(be, x)).collect()
}

#[test]
fn graph_mix_gpu_matches_cpu() {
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
}

#[test]
fn graph_mix_backward_matches_finite_differences() {
    let be = cpu();
    let (rows, k, n_out, n_in, ch) = (2, 2, 3, 4, 3);
    let x0 = random(30, rows * n_in * k * ch, -1.0, 1.0);
    let a0 = adjacency(31, k, n_out, n_in);
    let m0 = random(32, k * n_out * n_in, 0.5, 1.5);
    let r = random(33, rows * n_out * ch, -1.0, 1.0);
    let (xs, es) = ([rows, n_in, k * ch], [k, n_out, n_in]);
    let mix = |x: &[f32], m: &[f32]| {
        read(&be, &be.graph_mix(&c(x, &xs), &c(&a0, &es), &c(m, &es)).unwrap())
    };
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
    check("graph_mix dx", &x0, &r, |x| mix(x, &m0), &read(&be, &dx));
    check("graph_mix d_importance", &m0, &r, |m| mix(&x0, m), &read(&be, &dm));
    let x = be.from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0], &[1, 5, 1]).unwrap();
    let bad = be.graph_mix(&x, &be.zeros(&[1, 2, 3]).unwrap(), &be.zeros(&[1, 2, 3]).unwrap());
    assert!(bad.unwrap_err().to_string().contains("graph_mix"));
}
