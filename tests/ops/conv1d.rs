//! conv1d (direct and im2col), forward and backward, in both layouts and every input-gradient
//! mode, GPU against CPU.
use crate::common::*;
use gpu_style::backend::{Backend, Conv1dOps, Conv1dSpec, ConvLayout, InputGrad, Padding};

fn conv_case<B: Backend>(
    be: &B,
    b: usize,
    cin: usize,
    cout: usize,
    time: usize,
    k: usize,
    spec: Conv1dSpec,
) -> Vec<Vec<f32>> {
    let x_shape = spec.layout.shape(b, cin, time);
    let x = t(be, 30, &x_shape);
    let w = t(be, 31, &[cout, cin, k]);
    let bias = t(be, 32, &[cout]);
    let y = be.conv1d(&x, &w, Some(&bias), spec).unwrap();
    let y_nobias = be.conv1d(&x, &w, None, spec).unwrap();
    // the training forward, and the backward both from what it saved and from x alone
    let (y_saving, saved) = be.conv1d_saving(&x, &w, Some(&bias), spec).unwrap();
    let dy = t(be, 33, &spec.layout.shape(b, cout, time));
    let dw = t(be, 34, &[cout, cin, k]); // non-zero: backward must add into it
    let db = t(be, 35, &[cout]);
    let new = InputGrad::New;
    let dx = be
        .conv1d_backward(&x, saved.as_ref(), &w, &dy, spec, Some(&dw), Some(&db), new)
        .unwrap()
        .expect("InputGrad::New returns dx");
    let (dw_again, db_again) = (t(be, 34, &[cout, cin, k]), t(be, 35, &[cout]));
    let dx_again = be
        .conv1d_backward(&x, None, &w, &dy, spec, Some(&dw_again), Some(&db_again), new)
        .unwrap()
        .unwrap();
    // frozen weights: the same input gradient, with no weight or bias gradient computed
    let dx_frozen = be.conv1d_backward(&x, None, &w, &dy, spec, None, None, new).unwrap().unwrap();
    assert_eq!(read(be, &dx_frozen), read(be, &dx_again), "conv1d dx without dw and db");
    // dx added into a non-zero tensor, and skipped: the weight gradients as before either way
    let dx_sum = t(be, 36, &x_shape);
    let (dw_add, db_add) = (t(be, 34, &[cout, cin, k]), t(be, 35, &[cout]));
    let add = InputGrad::AddTo(&dx_sum);
    let returned =
        be.conv1d_backward(&x, saved.as_ref(), &w, &dy, spec, Some(&dw_add), Some(&db_add), add);
    assert!(returned.unwrap().is_none(), "InputGrad::AddTo returns nothing");
    let (dw_skip, db_skip) = (t(be, 34, &[cout, cin, k]), t(be, 35, &[cout]));
    let skip = InputGrad::Skip;
    let returned =
        be.conv1d_backward(&x, saved.as_ref(), &w, &dy, spec, Some(&dw_skip), Some(&db_skip), skip);
    assert!(returned.unwrap().is_none(), "InputGrad::Skip returns nothing");
    for (what, got, want) in [
        ("dw with dx added", &dw_add, &dw),
        ("db with dx added", &db_add, &db),
        ("dw with dx skipped", &dw_skip, &dw),
        ("db with dx skipped", &db_skip, &db),
    ] {
        assert_eq!(read(be, got), read(be, want), "conv1d {what}");
    }
    vec![
        read(be, &dx_sum),
        read(be, &y),
        read(be, &y_nobias),
        read(be, &y_saving),
        read(be, &dx),
        read(be, &dw),
        read(be, &db),
        read(be, &dx_again),
        read(be, &dw_again),
        read(be, &db_again),
    ]
}

#[test]
fn conv1d_forward_and_backward() {
    let zero = |d| Conv1dSpec { dilation: d, ..Conv1dSpec::new(Padding::Zero) };
    let reflect = |d| Conv1dSpec { dilation: d, ..Conv1dSpec::new(Padding::Reflect) };
    let channel_major = |s: Conv1dSpec| Conv1dSpec { layout: ConvLayout::ChannelMajor, ..s };
    let cases = [
        (1, 1, 1, 1, 1, zero(1)),
        (1, 1, 1, 1, 3, zero(1)),
        (2, 3, 5, 7, 3, reflect(1)),
        (3, 7, 4, 33, 5, zero(2)),
        (2, 5, 3, 33, 11, reflect(1)),
        (1, 2, 3, 257, 5, reflect(3)),
        (2, 3, 32, 60, 11, reflect(1)),
        (1, 4, 2, 12, 7, reflect(1)),
        (2, 4, 8, 30, 5, reflect(1)), // every lowered matmul aligned: the vec4 kernel throughout
        (2, 32, 32, 60, 5, reflect(1)), // f_δ's residual layers
        // T a multiple of 4 (the four-frame im2col and col2im): zero padding, dilation, a
        // kernel wider than the clip's interior, a clip of one frame group
        (3, 7, 4, 32, 5, zero(2)),
        (1, 2, 3, 64, 5, reflect(3)),
        (2, 3, 2, 16, 11, zero(1)),
        (1, 2, 2, 4, 7, reflect(1)),
        (2, 3, 4, 40, 3, reflect(5)),
        // channel-major: f_δ's layers (a 1-wide last layer reads x as its columns), a length
        // that is no multiple of 4, zero padding with dilation
        (2, 3, 32, 60, 11, channel_major(reflect(1))),
        (2, 32, 32, 60, 5, channel_major(reflect(1))),
        (2, 32, 2, 60, 1, channel_major(reflect(1))),
        (3, 7, 4, 33, 5, channel_major(zero(2))),
        (2, 5, 3, 33, 1, channel_major(zero(1))),
        (3, 7, 4, 32, 5, channel_major(zero(2))),
        // 32 input channels or more: the input gradient through the transposed product, in
        // both layouts, with T a multiple of 4 or not, dilation, a reach of most of the clip
        (2, 32, 8, 60, 5, zero(1)),
        (2, 40, 3, 33, 3, reflect(2)),
        (1, 32, 4, 30, 7, channel_major(reflect(1))),
        (2, 32, 5, 33, 5, channel_major(zero(3))),
        (1, 32, 2, 8, 7, reflect(1)),
        (1, 33, 2, 12, 11, channel_major(reflect(1))),
        // channel-major with 32 or 64 channels in and out and T a multiple of 4: the implicit
        // convolution (strided x read at each tap's shift), with zero and reflect padding,
        // dilation, a reach of most of the clip
        (3, 32, 64, 16, 3, channel_major(zero(2))),
        (1, 64, 32, 8, 7, channel_major(reflect(1))),
        (2, 32, 32, 12, 9, channel_major(zero(1))),
        (2, 32, 32, 20, 5, channel_major(reflect(2))),
        (1, 32, 32, 64, 5, channel_major(reflect(2))),
    ];
    // the lowered convolution keeps its columns for the backward (compared above against the
    // backward that lowers x again); the direct kernels have none to keep
    let spec = reflect(1);
    let (x, w) = (t(gpu(), 30, &[2, 32, 60]), t(gpu(), 31, &[32, 32, 5]));
    assert!(gpu().conv1d_saving(&x, &w, None, spec).unwrap().1.is_some());
    let (x, w) =
        (t(gpu_simple_kernels(), 30, &[2, 32, 60]), t(gpu_simple_kernels(), 31, &[32, 32, 5]));
    assert!(gpu_simple_kernels().conv1d_saving(&x, &w, None, spec).unwrap().1.is_none());
    for (label, be) in [
        ("as matmul", gpu()),
        ("direct", gpu_simple_kernels()),
        ("as tiled matmul", gpu_tiled_kernels()),
    ] {
        for (b, cin, cout, time, k, spec) in cases {
            let name = format!("conv1d ({label}) b{b} cin{cin} cout{cout} t{time} k{k} {spec:?}");
            compare(
                &name,
                conv_case(be, b, cin, cout, time, k, spec),
                conv_case(&cpu(), b, cin, cout, time, k, spec),
                RTOL,
                1e-4,
            );
        }
    }
}

/// y, x + act(y) of `conv1d_residual_saving` (Cin = Cout), and `conv1d_backward_through` from
/// an upstream gradient.
fn residual_case<B: Backend>(
    be: &B,
    act: gpu_style::backend::Activation,
    b: usize,
    c: usize,
    time: usize,
    k: usize,
    spec: Conv1dSpec,
) -> Vec<Vec<f32>> {
    use gpu_style::backend::TensorMeta;
    let x = t(be, 40, &spec.layout.shape(b, c, time));
    let (w, bias) = (t(be, 41, &[c, c, k]), t(be, 42, &[c]));
    let (y, sum, saved) = be.conv1d_residual_saving(&x, &w, Some(&bias), spec, act).unwrap();
    // the backward of sum = x + act(y) from d_sum: dy = d_sum ⊙ act'(y), dx = d_sum + conv'(dy)
    let d_sum = t(be, 43, sum.shape());
    let (dw, db) = (t(be, 44, &[c, c, k]), t(be, 45, &[c]));
    // dx starts as d_sum (the skip's gradient), into which the branch's is added, as f_δ does
    let dx_sum = t(be, 43, sum.shape());
    be.conv1d_backward_through(
        &x,
        saved.as_ref(),
        &w,
        &d_sum,
        (act, &y),
        spec,
        Some(&dw),
        Some(&db),
        InputGrad::AddTo(&dx_sum),
    )
    .unwrap();
    vec![read(be, &y), read(be, &sum), read(be, &dw), read(be, &db), read(be, &dx_sum)]
}

#[test]
fn residual_convolutions_match_the_composition() {
    // f_δ's residual layers (implicit on lavapipe, where the sum is formed as y is unstrided),
    // zero padding with dilation, and a length that is no multiple of 4 (composed everywhere)
    use gpu_style::backend::Activation;
    let cm =
        |p, d| Conv1dSpec { dilation: d, layout: ConvLayout::ChannelMajor, ..Conv1dSpec::new(p) };
    let cases = [
        (2, 32, 60, 5, cm(Padding::Reflect, 1)),
        (3, 32, 16, 3, cm(Padding::Zero, 2)),
        (2, 32, 33, 5, cm(Padding::Reflect, 1)),
    ];
    for act in [Activation::Relu, Activation::LeakyRelu(0.2), Activation::Gelu] {
        for (label, be) in [("default", gpu()), ("direct", gpu_simple_kernels())] {
            for (b, c, time, k, spec) in cases {
                compare(
                    &format!("residual conv ({label}) {act:?} b{b} c{c} t{time} k{k} {spec:?}"),
                    residual_case(be, act, b, c, time, k, spec),
                    residual_case(&cpu(), act, b, c, time, k, spec),
                    RTOL,
                    1e-4,
                );
            }
        }
    }
    // on lavapipe the implicit layers run no activation pass, forward or backward
    let be = gpu_style::backend::gpu::GpuBackend::new(&Default::default()).unwrap();
    if be.adapter_info().subgroup_max_size != 8 {
        eprintln!("NOTE: no 8-lane subgroups; the implicit convolutions do not apply");
        return;
    }
    be.enable_profiling().unwrap();
    let out = residual_case(&be, Activation::Relu, 2, 32, 60, 5, cases[0].4);
    assert!(out.iter().flatten().all(|v| v.is_finite()));
    let kernels: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
    assert!(kernels.iter().any(|k| k.contains("unstride,RESIDUAL=1")), "{kernels:?}");
    assert!(kernels.iter().any(|k| k.contains("stride_pack,THROUGH=1")), "{kernels:?}");
    assert!(!kernels.iter().any(|k| k.starts_with("activation::")), "{kernels:?}");
}
