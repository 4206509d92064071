//! matmul, every kernel variant (scalar, vec4, tiled, texture, autotuned, f16), GPU against CPU.
use crate::common::*;
use gpu_style::backend::gpu::GpuTensor;
use gpu_style::backend::{Backend, TensorMeta, Transpose};

/// A backend of the test's own with the texture kernel forced (`gpu_texture_kernels`'s
/// choice), for tests that look at its scratch textures or its recorded commands.
fn own_texture_backend() -> gpu_style::backend::gpu::GpuBackend {
    use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
    GpuBackend::new(&GpuOptions {
        kernels: Some(gpu_texture_kernels().kernels()),
        ..Default::default()
    })
    .unwrap()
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
fn narrow_products_with_long_k_split_k_and_match_the_reference() {
    // an output of one workgroup's tile and K of 1024 or more: partial products over chunks of
    // K, summed (f_δ's last layer's weight gradient, 2 × 3840 × 32 with B transposed), with and
    // without bias (a bias keeps the one-pass kernel), every transpose, K that only 8 or 4
    // chunks divide
    use Transpose::*;
    for (m, k, n) in [(2, 3840, 32), (5, 1032, 7), (32, 2048, 32), (3, 1028, 3)] {
        for (ta, tb) in [(No, No), (No, Yes), (Yes, No), (Yes, Yes)] {
            let a_shape = if ta == No { [m, k] } else { [k, m] };
            let b_shape = if tb == No { [k, n] } else { [n, k] };
            for bias in [None, Some(n)] {
                compare(
                    &format!("split K {m}×{k}×{n} {ta:?}{tb:?} bias {bias:?}"),
                    matmul_case(gpu(), &a_shape, ta, &b_shape, tb, bias),
                    matmul_case(&cpu(), &a_shape, ta, &b_shape, tb, bias),
                    RTOL,
                    1e-3,
                );
            }
        }
    }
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
    // rows of 12 floats: read in the flat layout, no pack pass
    assert!(kernels.iter().any(|k| k.contains("_FLAT=1")), "{kernels:?}");
}

#[test]
fn narrow_products_leave_the_texture_kernel_on_lavapipe() {
    // With the default kernels of a CPU-type adapter, products with 8 columns or fewer go to the
    // scalar kernel and those with 16 rows or fewer to the vec4 kernel; attention's per-head
    // products (80 tokens × head width 16) and a wide linear stay on textures.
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
    let on_textures =
        |names: &[String]| names.iter().any(|k| k.starts_with("matmul_texture::matmul_texture"));
    let scores_times_values =
        kernels_of(&[16, 80, 80], Transpose::No, &[16, 80, 16], Transpose::No);
    assert!(on_textures(&scores_times_values), "{scores_times_values:?}");
    let scores = kernels_of(&[16, 80, 16], Transpose::No, &[16, 80, 16], Transpose::Yes);
    assert!(on_textures(&scores), "{scores:?}");
    let eight_wide = kernels_of(&[80, 64, 16], Transpose::No, &[80, 8, 16], Transpose::Yes);
    assert!(
        eight_wide.iter().any(|k| k.starts_with("matmul::")) && !on_textures(&eight_wide),
        "{eight_wide:?}"
    );
    let sixteen_rows = kernels_of(&[16, 80], Transpose::No, &[80, 256], Transpose::No);
    assert!(
        sixteen_rows.iter().any(|k| k.starts_with("matmul_vec4::")) && !on_textures(&sixteen_rows),
        "{sixteen_rows:?}"
    );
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
    // that texture size left them, and an untransposed B zeroes its rows past K. Fill the textures with NaN through a full-size matmul first:
    // a result that read those rows would be NaN.
    use gpu_style::backend::{MatmulOps, TensorOps};
    use Transpose::*;
    let be = own_texture_backend();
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
    // K = 33 padded to 64: untransposed B (n = 64) is copied and its padding rows 33..64
    // zeroed, where the NaN product left NaN (NaN · 0 would still be NaN)
    let nan = be.from_slice(&vec![f32::NAN; 64 * 64], &[64, 64]).unwrap();
    be.matmul(&nan, No, &nan, No, None).unwrap();
    let (m, k, n) = (40, 33, 64);
    let out = matmul_case(&be, &[m, k], No, &[k, n], No, Some(n));
    assert!(out.iter().flatten().all(|v| v.is_finite()), "stale K padding of a copied B reached C");
    compare(
        "after NaN, K padded",
        out,
        matmul_case(&cpu(), &[m, k], No, &[k, n], No, Some(n)),
        RTOL,
        ATOL,
    );
}

#[test]
fn texture_matmul_reuses_an_operand_texture_only_while_nothing_changed() {
    // Consecutive products that read one buffer the same way share its texture: the second
    // records no copy of it. A product that writes into the operand, or an upload into it,
    // ends that.
    use gpu_style::backend::prelude::*;
    let be = own_texture_backend();
    if be.adapter_info().subgroup_min_size != 8 {
        return; // the texture kernel runs only with 8-lane subgroups
    }
    let no = Transpose::No;
    let (x0, w1, w2) = (t(&be, 1, &[64, 64]), t(&be, 2, &[64, 64]), t(&be, 3, &[64, 64]));
    let x = be.matmul(&x0, no, &w1, no, None).unwrap();
    let commands = |f: &dyn Fn() -> GpuTensor| {
        let before = be.commands_recorded();
        let y = f();
        (y, be.commands_recorded() - before)
    };
    // x·w2 copies both operands; x·w1 then copies only w1 (and dispatches)
    let (y1, first) = commands(&|| be.matmul(&x, no, &w2, no, None).unwrap());
    let (y2, second) = commands(&|| be.matmul(&x, no, &w1, no, None).unwrap());
    assert_eq!((first, second), (3, 2), "x's texture was not reused by the second product");
    // x += x·w1 writes x while reading it, so the next product copies x again
    be.matmul_accumulate(&x, no, &w1, no, &x).unwrap();
    let (y3, third) = commands(&|| be.matmul(&x, no, &w2, no, None).unwrap());
    assert_eq!(third, 3, "a product that wrote x left its old texture in use");
    // so does an upload into x, even with nothing queued (a direct write, not a command)
    be.finish().unwrap();
    let new_x = (0..64 * 64).map(|i| ((i % 13) as f32 - 6.0) / 8.0).collect::<Vec<_>>();
    be.write(&x, &new_x).unwrap();
    let y4 = be.matmul(&x, no, &w2, no, None).unwrap();
    let c = cpu();
    let (cx0, cw1, cw2) = (t(&c, 1, &[64, 64]), t(&c, 2, &[64, 64]), t(&c, 3, &[64, 64]));
    let cx = c.matmul(&cx0, no, &cw1, no, None).unwrap();
    let cx_updated = c.add(&cx, &c.matmul(&cx, no, &cw1, no, None).unwrap()).unwrap();
    compare(
        "reused operand textures",
        vec![read(&be, &y1), read(&be, &y2), read(&be, &y3), read(&be, &y4)],
        vec![
            read(&c, &c.matmul(&cx, no, &cw2, no, None).unwrap()),
            read(&c, &c.matmul(&cx, no, &cw1, no, None).unwrap()),
            read(&c, &c.matmul(&cx_updated, no, &cw2, no, None).unwrap()),
            read(
                &c,
                &c.matmul(&c.from_slice(&new_x, &[64, 64]).unwrap(), no, &cw2, no, None).unwrap(),
            ),
        ],
        RTOL,
        ATOL,
    );
}

#[test]
fn texture_matmul_scratch_textures_are_shared_by_nearby_shapes() {
    // Clips of many lengths must not each get their own operand textures: sides round up to
    // powers of two, so lengths 70..=90 share a few (B's rows of 72, 76, .. 88 floats are read
    // in the flat layout, whose textures are 16 texels wide and 128 or 256 high), and every
    // result stays right.
    let be = own_texture_backend();
    let mut sizes = std::collections::BTreeSet::new();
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
        sizes.insert(bytes);
    }
    assert!(sizes.len() <= 3, "scratch textures grew with the length: {sizes:?}");
}

#[test]
fn f16_matmul_is_within_its_rounding_bound() {
    // Operands rounded to f16 (11 significant bits: a relative error of at most 2^-11 each),
    // products summed in f32: with |a|, |b| ≤ 1 every output is off by at most 2·2^-11 per
    // term, K·2^-10 in all (the f32 sums' own error is far below it). Every transpose, with
    // bias and the accumulate path, and a batched product.
    use Transpose::*;
    let be = gpu_f16_matmul();
    if !be.kernels().f16_matmul {
        eprintln!(
            "NOTE: {} has no SHADER_F16; the f16 matmul does not apply",
            be.adapter_info().name
        );
        return;
    }
    be.enable_profiling().unwrap();
    let mut worst_share = 0f32;
    for &(m, k, n) in &[(1, 1, 1), (7, 33, 5), (33, 7, 257), (65, 129, 33), (64, 256, 64)] {
        for (ta, tb) in [(No, No), (No, Yes), (Yes, No), (Yes, Yes)] {
            let a_shape = if ta == No { [m, k] } else { [k, m] };
            let b_shape = if tb == No { [k, n] } else { [n, k] };
            let got = matmul_case(be, &a_shape, ta, &b_shape, tb, Some(n));
            let want = matmul_case(&cpu(), &a_shape, ta, &b_shape, tb, Some(n));
            let bound = k as f32 * 2f32.powi(-10);
            for (g, w) in got.iter().flatten().zip(want.iter().flatten()) {
                let off = (g - w).abs();
                assert!(off <= bound, "m{m} k{k} n{n} {ta:?}{tb:?}: off by {off}, bound {bound}");
                worst_share = worst_share.max(off / bound);
            }
        }
    }
    let got = matmul_case(be, &[3, 7, 33], Yes, &[7, 65], No, Some(65));
    let want = matmul_case(&cpu(), &[3, 7, 33], Yes, &[7, 65], No, Some(65));
    for (g, w) in got.iter().flatten().zip(want.iter().flatten()) {
        assert!((g - w).abs() <= 7.0 * 2f32.powi(-10), "batched: {g} against {w}");
    }
    let kernels: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
    assert!(kernels.iter().any(|k| k.contains("matmul_f16::matmul_f16")), "{kernels:?}");
    assert!(kernels.iter().any(|k| k.contains("matmul_f16::to_f16")), "{kernels:?}");
    eprintln!("f16 matmul: the largest error is {worst_share:.3} of its bound");
}

#[test]
fn texture_matmul_runs_products_too_tall_or_deep_for_one_texture_in_chunks() {
    // A product whose rows (or K) exceed the adapter's texture side runs on the texture kernel
    // as a batch of chunks: rows split into layers against one B (with bias and the += path),
    // or K split into layers that the kernel sums (A transposed, as in a weight gradient).
    let be = own_texture_backend();
    let info = be.adapter_info();
    if !(info.subgroup_min_size == 8 && info.subgroup_max_size == 8) {
        eprintln!("NOTE: {} has no 8-lane subgroups; the texture matmul does not apply", info.name);
        return;
    }
    let side = be.limits().max_texture_dimension_2d as usize;
    let long = 3 * side; // needs at least three chunks
    for (a_shape, ta, b_shape, tb, bias) in [
        (vec![long, 20], Transpose::No, vec![20, 12], Transpose::No, Some(12)),
        (vec![long, 12], Transpose::No, vec![24, 12], Transpose::Yes, None),
        (vec![long, 24], Transpose::Yes, vec![long, 12], Transpose::No, None),
    ] {
        be.enable_profiling().unwrap();
        let name = format!("chunked texture {a_shape:?} {ta:?} · {b_shape:?} {tb:?}");
        let out = matmul_case(&be, &a_shape, ta, &b_shape, tb, bias);
        compare(&name, out, matmul_case(&cpu(), &a_shape, ta, &b_shape, tb, bias), RTOL, 1e-3);
        let kernels: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
        assert!(
            kernels.iter().any(|k| k.contains("matmul_texture::matmul_texture")),
            "{name}: {kernels:?}"
        );
    }
    // K too deep with A untransposed: its chunks of k are not contiguous, so this product must
    // not be chunked that way; whichever kernel runs it, it matches the reference
    let (a_shape, b_shape) = ([24, long], [long, 12]);
    compare(
        "deep K, A untransposed",
        matmul_case(&be, &a_shape, Transpose::No, &b_shape, Transpose::No, None),
        matmul_case(&cpu(), &a_shape, Transpose::No, &b_shape, Transpose::No, None),
        RTOL,
        1e-3,
    );
}

/// C += op(A)·op(B) with the row sums of op(A) added into a non-zero s.
fn row_sums_case<B: Backend>(
    be: &B,
    a_shape: &[usize],
    ta: Transpose,
    b_shape: &[usize],
    tb: Transpose,
    c_shape: &[usize],
) -> Vec<Vec<f32>> {
    let (a, b) = (t(be, 11, a_shape), t(be, 12, b_shape));
    let m =
        if ta == Transpose::No { a_shape[a_shape.len() - 2] } else { a_shape[a_shape.len() - 1] };
    let (c, sums) = (t(be, 13, c_shape), t(be, 14, &[m]));
    be.matmul_accumulate_row_sums(&a, ta, &b, tb, &c, &sums).unwrap();
    vec![read(be, &c), read(be, &sums)]
}

#[test]
fn matmul_row_sums_match_the_reference_on_every_kernel() {
    use gpu_style::backend::{MatmulOps, TensorOps};
    use Transpose::*;
    // (a, ta, b, tb, c): a linear layer's weight gradient (dyᵀ·x) and a lowered convolution's
    // (dy·colsᵀ), awkward and copyable sizes, and a batch summed into one C
    let cases: Vec<(Vec<usize>, Transpose, Vec<usize>, Transpose, Vec<usize>)> = vec![
        (vec![70, 45], Yes, vec![70, 36], No, vec![45, 36]),
        (vec![128, 64], Yes, vec![128, 64], No, vec![64, 64]),
        (vec![45, 70], No, vec![36, 70], Yes, vec![45, 36]),
        (vec![32, 256], No, vec![160, 256], Yes, vec![32, 160]),
        (vec![33, 20], No, vec![20, 40], No, vec![33, 40]),
        (vec![4, 70, 9], Yes, vec![4, 70, 66], No, vec![9, 66]),
    ];
    for (label, be) in [
        ("default", gpu()),
        ("simple", gpu_simple_kernels()),
        ("tiled", gpu_tiled_kernels()),
        ("texture", gpu_texture_kernels()),
    ] {
        for (a, ta, b, tb, c) in &cases {
            compare(
                &format!("row sums ({label}) {a:?} {ta:?} · {b:?} {tb:?}"),
                row_sums_case(be, a, *ta, b, *tb, c),
                row_sums_case(&cpu(), a, *ta, b, *tb, c),
                RTOL,
                ATOL,
            );
        }
    }
    // on lavapipe the texture kernel sums them, also for products split into chunks, and
    // ignores the stale rows past M of a copied A
    let be = own_texture_backend();
    if be.adapter_info().subgroup_max_size != 8 {
        eprintln!("NOTE: no 8-lane subgroups; the texture kernel's row sums do not apply");
        return;
    }
    let nan = be.from_slice(&vec![f32::NAN; 64 * 64], &[64, 64]).unwrap();
    be.matmul(&nan, No, &nan, No, None).unwrap();
    let long = 3 * be.limits().max_texture_dimension_2d as usize;
    for (a, ta, b, tb, c) in [
        (vec![40, 64], No, vec![64, 40], No, vec![40, 40]),
        (vec![long, 24], Yes, vec![long, 12], No, vec![24, 12]),
    ] {
        be.enable_profiling().unwrap();
        let name = format!("texture row sums {a:?} {ta:?} · {b:?} {tb:?}");
        let out = row_sums_case(&be, &a, ta, &b, tb, &c);
        compare(&name, out, row_sums_case(&cpu(), &a, ta, &b, tb, &c), RTOL, 1e-3);
        let kernels: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
        assert!(kernels.iter().any(|k| k.contains("ROW_SUMS=1")), "{name}: {kernels:?}");
    }
}

/// (z, act(z)) of x·Wᵀ + b by `matmul_activation`, and `matmul_activation_grad`'s
/// (dy·W) ⊙ act'(z) for that z.
fn activation_epilogue_case<B: Backend>(
    be: &B,
    act: gpu_style::backend::Activation,
    rows: usize,
    d_in: usize,
    d_out: usize,
) -> Vec<Vec<f32>> {
    let (x, w, bias) = (t(be, 21, &[rows, d_in]), t(be, 22, &[d_out, d_in]), t(be, 23, &[d_out]));
    let (z, y) =
        be.matmul_activation(&x, Transpose::No, &w, Transpose::Yes, Some(&bias), act).unwrap();
    // the gradient of a second layer [d_out → d_in] reading y: dy [rows, d_in] · W2 [d_in, d_out]
    let (dy, w2) = (t(be, 24, &[rows, d_in]), t(be, 25, &[d_in, d_out]));
    let dz = be.matmul_activation_grad(&dy, Transpose::No, &w2, Transpose::No, &z, act).unwrap();
    vec![read(be, &z), read(be, &y), read(be, &dz)]
}

#[test]
fn activation_epilogues_match_the_reference_and_fuse_on_the_texture_kernel() {
    use gpu_style::backend::Activation;
    let acts =
        [Activation::Relu, Activation::LeakyRelu(0.2), Activation::Gelu, Activation::HardSigmoid];
    // (rows, d_in, d_out): a feed-forward layer's shape, one off every tile, and d_out no
    // multiple of 4 (composed: the epilogue sits in the kernel's vec4 store)
    let shapes = [(128, 64, 256), (70, 33, 36), (40, 24, 9)];
    for (label, be) in
        [("default", gpu()), ("simple", gpu_simple_kernels()), ("texture", gpu_texture_kernels())]
    {
        for act in acts {
            for (rows, d_in, d_out) in shapes {
                compare(
                    &format!("activation epilogue ({label}) {act:?} {rows}×{d_in}→{d_out}"),
                    activation_epilogue_case(be, act, rows, d_in, d_out),
                    activation_epilogue_case(&cpu(), act, rows, d_in, d_out),
                    RTOL,
                    ATOL,
                );
            }
        }
    }
    // on lavapipe the fused products run, and no activation pass beside them
    let be = own_texture_backend();
    if be.adapter_info().subgroup_max_size != 8 {
        eprintln!("NOTE: no 8-lane subgroups; the texture kernel's epilogues do not apply");
        return;
    }
    be.enable_profiling().unwrap();
    activation_epilogue_case(&be, Activation::Gelu, 128, 64, 256);
    let kernels: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
    assert!(kernels.iter().any(|k| k.contains("EPILOGUE=1")), "{kernels:?}");
    assert!(kernels.iter().any(|k| k.contains("EPILOGUE=2")), "{kernels:?}");
    assert!(!kernels.iter().any(|k| k.starts_with("activation::")), "{kernels:?}");
}

#[test]
fn texture_matmul_reads_unaligned_rows_in_the_flat_layout() {
    // Operands whose stored rows are a multiple of 4 floats but not of 64 (the pose features'
    // 228) are copied whole into rows of 16 texels and read flat, every transpose, where the
    // textures hold NaN from a larger product before: a read past a stored row's end (the K
    // padding) or past the last row would reach C.
    use gpu_style::backend::{MatmulOps, TensorOps};
    use Transpose::*;
    let be = own_texture_backend();
    if be.adapter_info().subgroup_max_size != 8 {
        eprintln!("NOTE: no 8-lane subgroups; the texture kernel's flat layout does not apply");
        return;
    }
    // (m, k, n): the manifold's input projection and its gradients' shapes, and ones whose
    // operands end inside a flat row
    for (m, k, n) in [(300, 228, 64), (64, 300, 228), (228, 64, 300), (36, 44, 52)] {
        for (ta, tb) in [(No, No), (No, Yes), (Yes, No), (Yes, Yes)] {
            let nan = be.from_slice(&vec![f32::NAN; 512 * 512], &[512, 512]).unwrap();
            be.matmul(&nan, No, &nan, No, None).unwrap();
            let a_shape = if ta == No { [m, k] } else { [k, m] };
            let b_shape = if tb == No { [k, n] } else { [n, k] };
            be.enable_profiling().unwrap();
            let name = format!("flat {m}×{k}×{n} {ta:?}{tb:?}");
            let out = matmul_case(&be, &a_shape, ta, &b_shape, tb, Some(n));
            assert!(out.iter().flatten().all(|v| v.is_finite()), "{name}: stale texels reached C");
            compare(
                &name,
                out,
                matmul_case(&cpu(), &a_shape, ta, &b_shape, tb, Some(n)),
                RTOL,
                ATOL,
            );
            let kernels: Vec<String> = be.profile_report().into_iter().map(|k| k.kernel).collect();
            // stored rows: A's k or m floats, B's n or k; those of 64 are copied as they are
            let a_row = if ta == No { k } else { m };
            let b_row = if tb == No { n } else { k };
            let flat = !a_row.is_multiple_of(64) || !b_row.is_multiple_of(64);
            assert_eq!(kernels.iter().any(|k| k.contains("_FLAT=1")), flat, "{name}: {kernels:?}");
            assert!(!kernels.iter().any(|k| k.contains("::pack")), "{name}: {kernels:?}");
        }
    }
}
