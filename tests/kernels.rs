//! Every kernel, GPU against the CPU reference, forward and backward, on random inputs with
//! awkward shapes (1, 7, 33, 257 and others that are no multiple of any tile or workgroup size).
//! Tolerance: |gpu − cpu| ≤ 1e-5 + 1e-4·|value| unless a case states otherwise (sums over
//! thousands of terms are reassociated differently, so reductions get an absolute 1e-4).
mod common;
use common::{
    assert_close, cpu, gpu, gpu_autotuned, gpu_simple_kernels, gpu_texture_kernels,
    gpu_tiled_kernels, random,
};
use gpu_style::backend::{
    Activation, AdamWHyper, Backend, Conv1dSpec, Padding, TensorMeta, Transpose,
};

const RTOL: f32 = 1e-4;
const ATOL: f32 = 1e-5;

fn t<B: Backend>(be: &B, seed: u64, shape: &[usize]) -> B::Tensor {
    let n = shape.iter().product();
    be.from_slice(&random(seed, n, -1.0, 1.0), shape).unwrap()
}

fn read<B: Backend>(be: &B, x: &B::Tensor) -> Vec<f32> {
    be.to_vec(x).unwrap()
}

/// Runs the same case on both backends and compares every output.
fn compare(name: &str, gpu_out: Vec<Vec<f32>>, cpu_out: Vec<Vec<f32>>, rtol: f32, atol: f32) {
    assert_eq!(gpu_out.len(), cpu_out.len());
    for (i, (g, c)) in gpu_out.iter().zip(&cpu_out).enumerate() {
        assert_close(&format!("{name} output {i}"), g, c, rtol, atol);
    }
}

#[test]
fn adapter_is_vulkan_and_printed() {
    let g = gpu();
    println!(
        "adapter that ran the tests: {}",
        gpu_style::backend::gpu::device::describe(g.adapter_info())
    );
    assert_eq!(g.adapter_info().backend, wgpu::Backend::Vulkan);
}

fn matmul_case<B: Backend>(
    be: &B,
    a_shape: &[usize],
    ta: Transpose,
    b_shape: &[usize],
    tb: Transpose,
    bias_n: Option<usize>,
) -> Vec<Vec<f32>> {
    let a = t(be, 1, a_shape);
    let b = t(be, 2, b_shape);
    let bias = bias_n.map(|n| t(be, 3, &[n]));
    let c = be.matmul(&a, ta, &b, tb, bias.as_ref()).unwrap();
    // accumulate onto a non-zero C to check the += path
    let acc = t(be, 4, c.shape());
    be.matmul_accumulate(&a, ta, &b, tb, &acc).unwrap();
    vec![read(be, &c), read(be, &acc)]
}

#[test]
fn matmul_all_transposes_awkward_shapes() {
    use Transpose::*;
    // unaligned sizes take the scalar kernel; multiples of 4 that are no multiple of the vec4
    // kernel's 32×128 workgroup tile take the vec4 kernel; the texture kernel copies rather
    // than packs an operand whose stored rows are a multiple of 64 floats where k % 32 = 0:
    // untransposed A and B (9×64×128, 33×32×64), transposed A (128×96×40: A_KMAJOR) and both
    // transposed (128×64×72: A_KMAJOR and B_NMAJOR, with N past a tile edge)
    let shapes = [
        (1, 1, 1),
        (7, 33, 5),
        (33, 7, 257),
        (257, 33, 7),
        (65, 129, 33),
        (4, 4, 4),
        (1, 4, 8),
        (36, 20, 132),
        (68, 260, 36),
        (9, 64, 128),
        (33, 32, 64),
        (128, 96, 40),
        (128, 64, 72),
    ];
    for (label, be) in [
        ("default", gpu()),
        ("simple", gpu_simple_kernels()),
        ("tiled", gpu_tiled_kernels()),
        ("texture", gpu_texture_kernels()),
        ("autotuned", gpu_autotuned()),
    ] {
        for &(m, k, n) in &shapes {
            for (ta, tb) in [(No, No), (No, Yes), (Yes, No), (Yes, Yes)] {
                let a_shape = if ta == No { [m, k] } else { [k, m] };
                let b_shape = if tb == No { [k, n] } else { [n, k] };
                let name = format!("matmul ({label} kernels) m{m} k{k} n{n} {ta:?}{tb:?}");
                compare(
                    &name,
                    matmul_case(be, &a_shape, ta, &b_shape, tb, Some(n)),
                    matmul_case(&cpu(), &a_shape, ta, &b_shape, tb, Some(n)),
                    RTOL,
                    ATOL,
                );
            }
        }
    }
}

#[test]
fn matmul_batched_and_broadcast() {
    use Transpose::*;
    // batched B
    compare(
        "batched",
        matmul_case(gpu(), &[3, 7, 33], No, &[3, 33, 5], No, None),
        matmul_case(&cpu(), &[3, 7, 33], No, &[3, 33, 5], No, None),
        RTOL,
        ATOL,
    );
    compare(
        "batched vec4",
        matmul_case(gpu(), &[3, 8, 36], Yes, &[3, 8, 20], No, None),
        matmul_case(&cpu(), &[3, 8, 36], Yes, &[3, 8, 20], No, None),
        RTOL,
        ATOL,
    );
    // a 2-D A shared by a batched B
    compare(
        "shared A",
        matmul_case(gpu(), &[12, 8], No, &[3, 8, 20], No, None),
        matmul_case(&cpu(), &[12, 8], No, &[3, 8, 20], No, None),
        RTOL,
        ATOL,
    );
    compare(
        "shared A scalar",
        matmul_case(gpu(), &[7, 5], No, &[3, 5, 9], No, None),
        matmul_case(&cpu(), &[7, 5], No, &[3, 5, 9], No, None),
        RTOL,
        ATOL,
    );
    // a 2-D weight shared by the batch, transposed
    compare(
        "broadcast",
        matmul_case(gpu(), &[5, 9, 33], No, &[7, 33], Yes, Some(7)),
        matmul_case(&cpu(), &[5, 9, 33], No, &[7, 33], Yes, Some(7)),
        RTOL,
        ATOL,
    );
    // the texture kernel: batched, shared A, shared transposed weight, edges past every tile
    let tex = gpu_texture_kernels();
    compare(
        "batched texture",
        matmul_case(tex, &[3, 37, 70], Yes, &[3, 37, 45], No, None),
        matmul_case(&cpu(), &[3, 37, 70], Yes, &[3, 37, 45], No, None),
        RTOL,
        ATOL,
    );
    compare(
        "shared A texture",
        matmul_case(tex, &[7, 5], No, &[3, 5, 9], No, None),
        matmul_case(&cpu(), &[7, 5], No, &[3, 5, 9], No, None),
        RTOL,
        ATOL,
    );
    compare(
        "batched texture, B copied",
        matmul_case(tex, &[3, 5, 32], No, &[3, 32, 64], No, Some(64)),
        matmul_case(&cpu(), &[3, 5, 32], No, &[3, 32, 64], No, Some(64)),
        RTOL,
        ATOL,
    );
    compare(
        "broadcast texture",
        matmul_case(tex, &[5, 9, 33], No, &[7, 33], Yes, Some(7)),
        matmul_case(&cpu(), &[5, 9, 33], No, &[7, 33], Yes, Some(7)),
        RTOL,
        ATOL,
    );
}

fn matmul_sum_batch_case<B: Backend>(
    be: &B,
    rows: usize,
    cols_in: usize,
    cols_out: usize,
) -> Vec<Vec<f32>> {
    // dW = Σ_b X_bᵀ·dY_b into a 2-D C
    let x = t(be, 5, &[4, rows, cols_in]);
    let dy = t(be, 6, &[4, rows, cols_out]);
    let dw = t(be, 7, &[cols_in, cols_out]);
    be.matmul_accumulate(&x, Transpose::Yes, &dy, Transpose::No, &dw).unwrap();
    vec![read(be, &dw)]
}

#[test]
fn autotune_records_a_choice_per_shape_bucket() {
    let g = gpu_autotuned();
    let _ = matmul_case(g, &[36, 20], Transpose::No, &[20, 132], Transpose::No, None);
    let picks = g.autotune_picks();
    let key = "matmul m64 n256 k32 NN batch1";
    assert!(
        ["scalar", "vec4", "tiled", "texture"]
            .contains(&picks.get(key).map(String::as_str).unwrap_or("none")),
        "{picks:?}"
    );
}

#[test]
fn matmul_accumulate_sums_over_batch() {
    compare(
        "sum over batch",
        matmul_sum_batch_case(gpu(), 33, 7, 5),
        matmul_sum_batch_case(&cpu(), 33, 7, 5),
        RTOL,
        ATOL,
    );
    compare(
        "sum over batch vec4",
        matmul_sum_batch_case(gpu(), 12, 8, 20),
        matmul_sum_batch_case(&cpu(), 12, 8, 20),
        RTOL,
        ATOL,
    );
    compare(
        "sum over batch texture",
        matmul_sum_batch_case(gpu_texture_kernels(), 70, 9, 66),
        matmul_sum_batch_case(&cpu(), 70, 9, 66),
        RTOL,
        ATOL,
    );
    compare(
        "sum over batch tiled",
        matmul_sum_batch_case(gpu_tiled_kernels(), 70, 9, 66),
        matmul_sum_batch_case(&cpu(), 70, 9, 66),
        RTOL,
        ATOL,
    );
    compare(
        "batched tiled",
        matmul_case(
            gpu_tiled_kernels(),
            &[3, 7, 33],
            Transpose::Yes,
            &[7, 65],
            Transpose::No,
            Some(65),
        ),
        matmul_case(&cpu(), &[3, 7, 33], Transpose::Yes, &[7, 65], Transpose::No, Some(65)),
        RTOL,
        ATOL,
    );
}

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

fn activation_case<B: Backend>(be: &B, act: Activation) -> Vec<Vec<f32>> {
    let mut xs = random(20, 257, -5.0, 5.0);
    xs.extend([-3.5, -3.0, -2.999, 0.0, 1e-4, -1e-4, 2.999, 3.0, 3.5, 8.0, -8.0]);
    let n = xs.len();
    let x = be.from_slice(&xs, &[n]).unwrap();
    let dy = t(be, 21, &[n]);
    let y = be.activation(act, &x).unwrap();
    let dx = be.activation_backward(act, &x, &dy).unwrap();
    vec![read(be, &y), read(be, &dx)]
}

#[test]
fn activations_forward_and_backward() {
    for act in
        [Activation::Relu, Activation::LeakyRelu(0.2), Activation::Gelu, Activation::HardSigmoid]
    {
        compare(
            &format!("{act:?}"),
            activation_case(gpu(), act),
            activation_case(&cpu(), act),
            RTOL,
            ATOL,
        );
    }
}

fn conv_case<B: Backend>(
    be: &B,
    b: usize,
    cin: usize,
    cout: usize,
    time: usize,
    k: usize,
    spec: Conv1dSpec,
) -> Vec<Vec<f32>> {
    let x = t(be, 30, &[b, cin, time]);
    let w = t(be, 31, &[cout, cin, k]);
    let bias = t(be, 32, &[cout]);
    let y = be.conv1d(&x, &w, Some(&bias), spec).unwrap();
    let y_nobias = be.conv1d(&x, &w, None, spec).unwrap();
    let dy = t(be, 33, &[b, cout, time]);
    let dw = t(be, 34, &[cout, cin, k]); // non-zero: backward must add into it
    let db = t(be, 35, &[cout]);
    let dx = be.conv1d_backward(&x, &w, &dy, spec, &dw, Some(&db)).unwrap();
    vec![read(be, &y), read(be, &y_nobias), read(be, &dx), read(be, &dw), read(be, &db)]
}

#[test]
fn conv1d_forward_and_backward() {
    let zero = |d| Conv1dSpec { padding: Padding::Zero, dilation: d };
    let reflect = |d| Conv1dSpec { padding: Padding::Reflect, dilation: d };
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
    ];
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
    // many rows of few columns (bias gradients) sum in row chunks first: 1280×64 in 16 chunks,
    // 1000×3 in 15 (the last one short)
    for (o, m, i) in [(1, 1, 1), (7, 33, 1), (3, 5, 257), (33, 1, 7), (1280, 64, 1), (1000, 3, 1)] {
        compare(
            &format!("sum_outer_inner {o}x{m}x{i}"),
            reduce_axes_case(gpu(), o, m, i),
            reduce_axes_case(&cpu(), o, m, i),
            1e-4,
            1e-4,
        );
    }
}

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

#[test]
fn texture_matmul_is_the_kernel_that_runs_on_lavapipe() {
    // The comparisons above only mean something for the texture kernel if it really ran: on an
    // adapter with 8-lane subgroups (lavapipe) it must be the one dispatched.
    use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
    let kernels = gpu_texture_kernels().kernels();
    let be = GpuBackend::new(&GpuOptions { kernels: Some(kernels), ..Default::default() }).unwrap();
    let info = be.adapter_info();
    if !(info.subgroup_min_size == 8 && info.subgroup_max_size == 8) {
        eprintln!(
            "NOTE: {} has subgroups of {}..{} lanes; the texture matmul does not apply",
            info.name, info.subgroup_min_size, info.subgroup_max_size
        );
        return;
    }
    be.enable_profiling().unwrap();
    let out = matmul_case(&be, &[40, 12], Transpose::No, &[9, 12], Transpose::Yes, Some(9));
    compare(
        "profiled texture",
        out,
        matmul_case(&cpu(), &[40, 12], Transpose::No, &[9, 12], Transpose::Yes, Some(9)),
        RTOL,
        ATOL,
    );
    let kernels: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
    assert!(kernels.iter().any(|k| k.contains("matmul_texture::matmul_texture")), "{kernels:?}");
    assert!(kernels.iter().any(|k| k.contains("matmul_texture::pack")), "{kernels:?}");
}

#[test]
fn narrow_products_leave_the_texture_kernel_on_lavapipe() {
    // With the default kernels of a CPU-type adapter, attention's per-head products (here
    // 80 tokens × head width 16) go to the buffer kernels and a wide linear stays on textures.
    // The 16-column product takes the vec4 kernel's tall blocks, an 8-column one the
    // scalar kernel.
    use gpu_style::backend::gpu::{GpuBackend, GpuOptions, MatmulChoice};
    let be = GpuBackend::new(&GpuOptions::default()).unwrap();
    if be.kernels().matmul != MatmulChoice::Texture || !be.kernels().narrow_on_buffer_kernels {
        eprintln!("NOTE: {} does not use the texture matmul by default", be.adapter_info().name);
        return;
    }
    be.enable_profiling().unwrap();
    let kernels_of = |a: &[usize], ta: Transpose, b: &[usize], tb: Transpose| {
        let out = matmul_case(&be, a, ta, b, tb, None);
        compare(
            &format!("default kernels {a:?}·{b:?}"),
            out,
            matmul_case(&cpu(), a, ta, b, tb, None),
            RTOL,
            ATOL,
        );
        let names: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
        be.enable_profiling().unwrap(); // a fresh report for the next case
        names
    };
    let scores_times_values =
        kernels_of(&[16, 80, 80], Transpose::No, &[16, 80, 16], Transpose::No);
    assert!(
        scores_times_values.iter().all(|k| !k.contains("matmul_texture"))
            && scores_times_values
                .iter()
                .any(|k| k.starts_with("matmul_vec4::") && k.ends_with("[tall]")),
        "{scores_times_values:?}"
    );
    let eight_wide = kernels_of(&[80, 64, 16], Transpose::No, &[80, 8, 16], Transpose::Yes);
    assert!(eight_wide.iter().any(|k| k.starts_with("matmul::")), "{eight_wide:?}");
    let scores = kernels_of(&[16, 80, 16], Transpose::No, &[16, 80, 16], Transpose::Yes);
    assert!(scores.iter().any(|k| k.starts_with("matmul_vec4::")), "{scores:?}");
    let linear = kernels_of(&[256, 64], Transpose::No, &[64, 128], Transpose::No);
    assert!(linear.iter().any(|k| k.starts_with("matmul_texture::matmul_texture")), "{linear:?}");
}

#[test]
fn texture_matmuls_from_several_threads_do_not_share_packed_operands() {
    // Every texture matmul of one size packs into the same scratch textures; threads recording
    // at once must not repack them between another matmul's packs and its dispatch.
    use gpu_style::backend::{MatmulOps, TensorOps};
    let be = gpu_texture_kernels();
    std::thread::scope(|s| {
        for seed in 0..4u64 {
            s.spawn(move || {
                for round in 0..12u64 {
                    let a = be
                        .from_slice(&random(100 + seed * 31 + round, 40 * 24, -1.0, 1.0), &[40, 24])
                        .unwrap();
                    let b = be
                        .from_slice(&random(200 + seed * 17 + round, 24 * 36, -1.0, 1.0), &[24, 36])
                        .unwrap();
                    let c = be.matmul(&a, Transpose::No, &b, Transpose::No, None).unwrap();
                    let host = cpu();
                    let ca = host.from_slice(&read(be, &a), &[40, 24]).unwrap();
                    let cb = host.from_slice(&read(be, &b), &[24, 36]).unwrap();
                    let expect = host.matmul(&ca, Transpose::No, &cb, Transpose::No, None).unwrap();
                    assert_close(
                        &format!("thread {seed} round {round}"),
                        &read(be, &c),
                        &read(&host, &expect),
                        RTOL,
                        ATOL,
                    );
                }
            });
        }
    });
}

#[test]
fn texture_matmul_copied_operands_ignore_stale_padding() {
    // A copied operand leaves its texture's rows past M (or past N) as the previous matmul of
    // that texture size left them. Fill the textures with NaN through a full-size matmul first:
    // a result that read those rows would be NaN.
    use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
    use gpu_style::backend::{MatmulOps, TensorOps};
    use Transpose::*;
    let be = GpuBackend::new(&GpuOptions {
        kernels: Some(gpu_texture_kernels().kernels()),
        ..Default::default()
    })
    .unwrap();
    for (ta, tb) in [(No, No), (No, Yes), (Yes, No), (Yes, Yes)] {
        let nan = be.from_slice(&vec![f32::NAN; 64 * 64], &[64, 64]).unwrap();
        be.matmul(&nan, ta, &nan, tb, None).unwrap();
        // m = n = 40: A rows 40..64 stale where A is copied untransposed, B rows where copied
        // transposed (k = 64 allows both copies)
        let (m, k, n) = (40, 64, 40);
        let a_shape = if ta == No { [m, k] } else { [k, m] };
        let b_shape = if tb == No { [k, n] } else { [n, k] };
        let out = matmul_case(&be, &a_shape, ta, &b_shape, tb, Some(n));
        assert!(
            out.iter().flatten().all(|v| v.is_finite()),
            "{ta:?}{tb:?}: stale padding reached C"
        );
        compare(
            &format!("after NaN {ta:?}{tb:?}"),
            out,
            matmul_case(&cpu(), &a_shape, ta, &b_shape, tb, Some(n)),
            RTOL,
            ATOL,
        );
    }
}

#[test]
fn texture_matmul_scratch_textures_are_shared_by_nearby_shapes() {
    // Clips of many lengths must not each get their own packed-operand textures: sides round
    // up to powers of two, so lengths 70..=90 share one pair, and every result stays right.
    use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
    let be = GpuBackend::new(&GpuOptions {
        kernels: Some(gpu_texture_kernels().kernels()),
        ..Default::default()
    })
    .unwrap();
    let mut after_first = None;
    for frames in 70..=90 {
        let out = matmul_case(&be, &[32, 96], Transpose::No, &[96, frames], Transpose::No, None);
        compare(
            &format!("frames {frames}"),
            out,
            matmul_case(&cpu(), &[32, 96], Transpose::No, &[96, frames], Transpose::No, None),
            RTOL,
            ATOL,
        );
        let bytes = be.scratch_texture_bytes();
        assert!(
            bytes > 0 || be.adapter_info().subgroup_min_size != 8,
            "the texture kernel did not run"
        );
        assert_eq!(
            *after_first.get_or_insert(bytes),
            bytes,
            "frames {frames}: scratch textures grew"
        );
    }
}
