//! Concat, slice and broadcast add: GPU against CPU, and the CPU backward against finite
//! differences.
use crate::common::*;
use gpu_style::backend::prelude::*;

fn layout_case<B: Backend>(be: &B, rows: usize, da: usize, db: usize) -> Vec<Vec<f32>> {
    let a = tr(be, 30, &[rows, da], -1.0, 1.0);
    let b = tr(be, 31, &[rows, db], -1.0, 1.0);
    let c = be.concat_last(&a, &b).unwrap();
    let back_a = be.slice_last(&c, 0, da).unwrap();
    let back_b = be.slice_last(&c, da, db).unwrap();
    let padded = be.slice_last_backward(&back_b, da + db, da).unwrap();
    let pe = tr(be, 32, &[1, da], -1.0, 1.0);
    let x = tr(be, 33, &[rows, 1, da], -1.0, 1.0);
    let pe = be.reshape(&pe, &[1, da]).unwrap();
    let y = be.add_broadcast(&x, &pe).unwrap();
    // [rows, da, db] → [da, rows, db] and back: the two conv layouts
    let x3 = tr(be, 34, &[rows, da, db], -1.0, 1.0);
    let swapped = be.swap_leading2(&x3).unwrap();
    assert_eq!(swapped.shape(), &[da, rows, db]);
    let back = be.swap_leading2(&swapped).unwrap();
    assert_eq!(read(be, &back), read(be, &x3), "swap_leading2 twice");
    [c, back_a, back_b, padded, y, swapped].iter().map(|x| read(be, x)).collect()
}

#[test]
fn concat_slice_and_broadcast_gpu_match_cpu() {
    for (rows, da, db) in [(1, 1, 1), (7, 33, 5), (33, 4, 257)] {
        compare(
            &format!("layout {rows} {da}+{db}"),
            layout_case(gpu(), rows, da, db),
            layout_case(&cpu(), rows, da, db),
            0.0,
            0.0,
        );
    }
}

#[test]
fn concat_and_slice_backward_match_finite_differences() {
    let be = cpu();
    // concat's backward is the two slices; slice's backward the padded gradient
    let (a0, b0c) = (random(60, 6, -1.0, 1.0), random(61, 4, -1.0, 1.0));
    let rc = random(62, 10, -1.0, 1.0);
    let dc = c(&rc, &[2, 5]);
    let da = be.slice_last(&dc, 0, 3).unwrap();
    check(
        "concat da",
        &a0,
        &rc,
        |a| be.to_vec(&be.concat_last(&c(a, &[2, 3]), &c(&b0c, &[2, 2])).unwrap()).unwrap(),
        &be.to_vec(&da).unwrap(),
    );
    let rs = random(63, 4, -1.0, 1.0);
    let ds = be.slice_last_backward(&c(&rs, &[2, 2]), 5, 1).unwrap();
    check(
        "slice",
        &rc,
        &rs,
        |x| be.to_vec(&be.slice_last(&c(x, &[2, 5]), 1, 2).unwrap()).unwrap(),
        &be.to_vec(&ds).unwrap(),
    );
}

#[test]
fn layout_shape_errors_name_the_op() {
    let g = gpu();
    let x = g.zeros(&[3, 4]).unwrap();
    assert!(g
        .concat_last(&x, &g.zeros(&[2, 4]).unwrap())
        .unwrap_err()
        .to_string()
        .contains("concat_last"));
    assert!(g.slice_last(&x, 3, 2).unwrap_err().to_string().contains("slice_last"));
}

fn copy_range_case<B: Backend>(be: &B) -> Vec<Vec<f32>> {
    let src = t(be, 32, &[37]);
    let dst = t(be, 33, &[50]);
    be.copy_range(&src, 5, &dst, 11, 29).unwrap();
    be.copy_range(&src, 0, &dst, 0, 0).unwrap();
    // within one tensor, the ranges apart
    be.copy_range(&dst, 40, &dst, 0, 10).unwrap();
    vec![read(be, &dst), read(be, &src)]
}

#[test]
fn copy_range_copies_a_span_and_refuses_one_past_either_end() {
    compare("copy_range", copy_range_case(gpu()), copy_range_case(&cpu()), 0.0, 0.0);
    let host = copy_range_case(&cpu());
    let (src, dst0) = (random(32, 37, -1.0, 1.0), random(33, 50, -1.0, 1.0));
    assert_eq!(host[0][11..40], src[5..34]);
    assert_eq!(host[0][..10], host[0][40..50]);
    assert_eq!(host[0][10], dst0[10]);
    let (a, b) = (t(gpu(), 34, &[8]), t(gpu(), 35, &[8]));
    for (from, to, len) in [(1, 0, 8), (0, 1, 8), (usize::MAX, 0, 2)] {
        let err = gpu().copy_range(&a, from, &b, to, len).unwrap_err().to_string();
        assert!(err.contains("copy_range"), "{err}");
    }
}
