//! Attention: the masked softmax and head split kernels GPU against CPU, their backward against
//! finite differences, and a whole multi-head attention layer (self and cross, with a key
//! mask) GPU against CPU on output and every gradient, and against finite differences.
use crate::common::*;
use gpu_style::backend::prelude::*;
use gpu_style::backend::{HeadAttention, KeyMask};
use gpu_style::nn::attention::MultiHeadAttention;
use gpu_style::nn::ParamSet;
use gpu_style::rng::Rng;

fn mask<B: Backend>(be: &B, batch: usize, keys: usize) -> B::Tensor {
    // item i keeps keys < keys - i (item 2 of 3 with keys = 2 keeps none: an all-masked row)
    let m: Vec<f32> =
        (0..batch).flat_map(|i| (0..keys).map(move |k| (k + i < keys) as u8 as f32)).collect();
    be.from_slice(&m, &[batch, keys]).unwrap()
}

fn softmax_case<B: Backend>(be: &B, batch: usize, rows_per: usize, keys: usize) -> Vec<Vec<f32>> {
    let x = t(be, 1, &[batch * rows_per, keys]);
    let m = mask(be, batch, keys);
    let y = be.softmax(&x, 0.7, None).unwrap();
    let ym = be.softmax(&x, 0.7, Some(KeyMask { mask: &m, rows_per_item: rows_per })).unwrap();
    let dy = t(be, 2, &[batch * rows_per, keys]);
    let dx = be.softmax_backward(&ym, &dy, 0.7).unwrap();
    let s = be.swap_axes12(&t(be, 3, &[2, 3, 5, 7])).unwrap();
    // d = 1 with both swapped axes multiples of 4: the 4×4 block kernel (the graph convs' layout)
    let blocks = be.swap_axes12(&t(be, 4, &[3, 8, 12, 1])).unwrap();
    [y, ym, dx, s, blocks].iter().map(|x| be.to_vec(x).unwrap()).collect()
}

#[test]
fn softmax_and_head_split_gpu_match_cpu() {
    // lengths that are multiples of 4 take the vec4 kernels (8, 80: the models' sequences;
    // item 8 of 9 with 8 keys keeps none)
    for (b, r, k) in [(1, 1, 1), (3, 7, 2), (2, 5, 33), (3, 2, 257), (9, 2, 8), (2, 5, 80)] {
        let (g, c) = (softmax_case(gpu(), b, r, k), softmax_case(&cpu(), b, r, k));
        for (i, (x, y)) in g.iter().zip(&c).enumerate() {
            assert_close(&format!("softmax b{b} r{r} k{k} output {i}"), x, y, 1e-4, 1e-6);
        }
        // rows sum to 1, and masked keys get exactly 0
        let ym = &c[1];
        for row in ym.chunks(k) {
            let s: f32 = row.iter().sum();
            assert!(s == 0.0 || (s - 1.0).abs() < 1e-5, "row sum {s}");
        }
    }
    let big = cpu().from_slice(&[1000.0, 1001.0, -1000.0], &[1, 3]).unwrap();
    let y = cpu().to_vec(&cpu().softmax(&big, 1.0, None).unwrap()).unwrap();
    assert!(
        y.iter().all(|v| v.is_finite()) && (y[1] - 0.7310586).abs() < 1e-5,
        "stable for large scores: {y:?}"
    );
}

#[test]
fn softmax_backward_matches_finite_differences() {
    let be = cpu();
    let x0 = random(10, 2 * 5, -2.0, 2.0);
    let r = random(11, 2 * 5, -1.0, 1.0);
    let m = c(&[1.0, 1.0, 0.0, 1.0, 1.0], &[1, 5]);
    let f = |x: &[f32]| {
        be.to_vec(
            &be.softmax(&c(x, &[2, 5]), 0.8, Some(KeyMask { mask: &m, rows_per_item: 2 })).unwrap(),
        )
        .unwrap()
    };
    let y =
        be.softmax(&c(&x0, &[2, 5]), 0.8, Some(KeyMask { mask: &m, rows_per_item: 2 })).unwrap();
    let dx = be.softmax_backward(&y, &c(&r, &[2, 5]), 0.8).unwrap();
    fd_check("softmax", 1e-2, &x0, &r, f, &be.to_vec(&dx).unwrap());
}

fn attention_case<B: Backend>(
    be: &B,
    cross: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<(String, Vec<f32>)>) {
    let (b, tq, tk, d, h) = (2, 5, if cross { 3 } else { 5 }, 8, 2);
    let mha = MultiHeadAttention::new(be, "att", d, h, &mut Rng::new(4)).unwrap();
    let xq = t(be, 20, &[b, tq, d]);
    let xkv = if cross { t(be, 21, &[b, tk, d]) } else { xq.clone() };
    let m = mask(be, b, tk);
    mha.zero_grads(be).unwrap();
    let (y, cache) = mha.forward(be, &xq, &xkv, Some(&m)).unwrap();
    let dy = t(be, 22, &[b, tq, d]);
    let (dq, dkv) = mha.backward(be, &cache, &dy).unwrap();
    let grads =
        mha.params().iter().map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap())).collect();
    (be.to_vec(&y).unwrap(), be.to_vec(&dq).unwrap(), be.to_vec(&dkv).unwrap(), grads)
}

#[test]
fn attention_layer_gpu_matches_cpu() {
    for cross in [false, true] {
        let (yg, qg, kg, gg) = attention_case(gpu(), cross);
        let (yc, qc, kc, gc) = attention_case(&cpu(), cross);
        assert_close("attention y", &yg, &yc, 1e-4, 1e-5);
        assert_close("attention dx_q", &qg, &qc, 1e-3, 1e-5);
        assert_close("attention dx_kv", &kg, &kc, 1e-3, 1e-5);
        for ((n, g), (_, c)) in gg.iter().zip(&gc) {
            assert_close(n, g, c, 1e-3, 1e-5);
        }
    }
}

#[test]
fn attention_layer_backward_matches_finite_differences() {
    let be = cpu();
    let (b, tq, tk, d) = (1, 3, 4, 4);
    let mha = MultiHeadAttention::new(&be, "att", d, 2, &mut Rng::new(8)).unwrap();
    let xq0 = random(30, b * tq * d, -1.0, 1.0);
    let xkv0 = random(31, b * tk * d, -1.0, 1.0);
    let r = random(32, b * tq * d, -1.0, 1.0);
    let m = c(&[1.0, 1.0, 1.0, 0.0], &[1, 4]);
    let run = |q: &[f32], kv: &[f32]| {
        be.to_vec(&mha.forward(&be, &c(q, &[b, tq, d]), &c(kv, &[b, tk, d]), Some(&m)).unwrap().0)
            .unwrap()
    };
    mha.zero_grads(&be).unwrap();
    let (_, cache) =
        mha.forward(&be, &c(&xq0, &[b, tq, d]), &c(&xkv0, &[b, tk, d]), Some(&m)).unwrap();
    let (dq, dkv) = mha.backward(&be, &cache, &c(&r, &[b, tq, d])).unwrap();
    fd_check("attention dx_q", 1e-2, &xq0, &r, |q| run(q, &xkv0), &be.to_vec(&dq).unwrap());
    fd_check("attention dx_kv", 1e-2, &xkv0, &r, |kv| run(&xq0, kv), &be.to_vec(&dkv).unwrap());
    let wq = mha.params()[0];
    let w0 = be.to_vec(&wq.value).unwrap();
    let g = be.to_vec(&wq.grad).unwrap();
    fd_check(
        "attention dW_q",
        1e-2,
        &w0,
        &r,
        |w| {
            be.write(&wq.value, w).unwrap();
            let y = run(&xq0, &xkv0);
            be.write(&wq.value, &w0).unwrap();
            y
        },
        &g,
    );
}

fn positional_case<B: Backend>(be: &B) -> Vec<Vec<f32>> {
    use gpu_style::nn::positional::PositionalEmbedding;
    let x = t(be, 40, &[3, 7, 6]);
    let learned = PositionalEmbedding::learned(be, "pe", 7, 6, &mut Rng::new(2)).unwrap();
    let sin = PositionalEmbedding::sinusoidal(be, 7, 6).unwrap();
    let y1 = learned.forward(be, &x).unwrap();
    let y2 = sin.forward(be, &x).unwrap();
    learned.zero_grads(be).unwrap();
    let dy = t(be, 41, &[3, 7, 6]);
    let dx = learned.backward(be, &dy).unwrap();
    let g = &learned.params()[0].grad;
    [y1, y2, dx, g.clone()].iter().map(|x| be.to_vec(x).unwrap()).collect()
}

#[test]
fn positional_embeddings_gpu_match_cpu() {
    let (g, c) = (positional_case(gpu()), positional_case(&cpu()));
    for (i, (a, b)) in g.iter().zip(&c).enumerate() {
        assert_close(&format!("positional output {i}"), a, b, 1e-5, 1e-6);
    }
    // the table gradient is the batch sum of dy
    let dy = random(41, 3 * 7 * 6, -1.0, 1.0);
    let expected: Vec<f32> = (0..42).map(|i| dy[i] + dy[42 + i] + dy[84 + i]).collect();
    assert_close("table gradient", &c[3], &expected, 1e-5, 1e-6);
    let table = gpu_style::nn::positional::sinusoidal_table(3, 4);
    assert_eq!(table[0..4], [0.0, 1.0, 0.0, 1.0]);
    assert!((table[4] - 1f32.sin()).abs() < 1e-6);
}

type BlockOut = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<(String, Vec<f32>)>);

fn block_case<B: Backend>(be: &B) -> BlockOut {
    use gpu_style::nn::transformer::TransformerBlock;
    let (b, t_len, tm, d) = (2, 5, 3, 8);
    let block = TransformerBlock::new(be, "blk", d, 2, 16, true, true, &mut Rng::new(12)).unwrap();
    let x = t(be, 50, &[b, t_len, d]);
    let mem = t(be, 51, &[b, tm, d]);
    let m = mask(be, b, t_len);
    block.zero_grads(be).unwrap();
    let (y, cache) = block.forward(be, &x, Some(&mem), Some(&m)).unwrap();
    let (dx, dmem) = block.backward(be, &cache, &t(be, 52, &[b, t_len, d])).unwrap();
    let grads =
        block.params().iter().map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap())).collect();
    (be.to_vec(&y).unwrap(), be.to_vec(&dx).unwrap(), be.to_vec(&dmem.unwrap()).unwrap(), grads)
}

#[test]
fn transformer_block_gpu_matches_cpu() {
    let (yg, xg, mg, gg) = block_case(gpu());
    let (yc, xc, mc, gc) = block_case(&cpu());
    assert_close("block y", &yg, &yc, 1e-4, 1e-5);
    assert_close("block dx", &xg, &xc, 1e-3, 1e-4);
    assert_close("block dmemory", &mg, &mc, 1e-3, 1e-4);
    assert_eq!(
        gg.len(),
        2 * 8 + 2 * 2 + 4 + 2,
        "self and cross attention (4 linears each), 3 norms, 2 linears"
    );
    for ((n, g), (_, c)) in gg.iter().zip(&gc) {
        assert_close(n, g, c, 1e-3, 1e-4);
    }
}

#[test]
fn transformer_block_backward_matches_finite_differences() {
    use gpu_style::nn::transformer::TransformerBlock;
    let be = cpu();
    let (b, t_len, tm, d) = (1, 3, 2, 4);
    let block = TransformerBlock::new(&be, "blk", d, 2, 8, true, true, &mut Rng::new(13)).unwrap();
    let x0 = random(60, b * t_len * d, -1.0, 1.0);
    let m0 = random(61, b * tm * d, -1.0, 1.0);
    let r = random(62, b * t_len * d, -1.0, 1.0);
    let run = |x: &[f32], m: &[f32]| {
        be.to_vec(
            &block.forward(&be, &c(x, &[b, t_len, d]), Some(&c(m, &[b, tm, d])), None).unwrap().0,
        )
        .unwrap()
    };
    block.zero_grads(&be).unwrap();
    let (_, cache) =
        block.forward(&be, &c(&x0, &[b, t_len, d]), Some(&c(&m0, &[b, tm, d])), None).unwrap();
    let (dx, dm) = block.backward(&be, &cache, &c(&r, &[b, t_len, d])).unwrap();
    fd_check("block dx", 1e-2, &x0, &r, |x| run(x, &m0), &be.to_vec(&dx).unwrap());
    fd_check("block dmemory", 1e-2, &m0, &r, |m| run(&x0, m), &be.to_vec(&dm.unwrap()).unwrap());
}

/// O and the three input gradients of `head_attention` on random projections, masked and
/// not (item i keeps the keys before Tk − i).
fn head_attention_case<B: Backend>(
    be: &B,
    (b, tq, tk, d, h): (usize, usize, usize, usize, usize),
) -> Vec<Vec<f32>> {
    let (q, k, v) = (t(be, 30, &[b, tq, d]), t(be, 31, &[b, tk, d]), t(be, 32, &[b, tk, d]));
    let d_out = t(be, 33, &[b, tq, d]);
    let m = mask(be, b, tk);
    let mut out = Vec::new();
    for key_mask in [None, Some(&m)] {
        let x = HeadAttention { q: &q, k: &k, v: &v, key_mask, heads: h, scale: 0.6 };
        let (o, saved) = be.head_attention(&x).unwrap();
        let (dq, dk, dv) = be.head_attention_backward(&x, &o, &saved, &d_out).unwrap();
        out.extend([o, dq, dk, dv].iter().map(|x| be.to_vec(x).unwrap()));
    }
    out
}

#[test]
fn fused_head_attention_matches_the_composed_ops() {
    // head widths 4 ..= 32 (DH4 1 ..= 8: both register halves), Tq ≠ Tk, lengths that are no
    // multiple of the 8 lanes, one head and several, all keys masked (item 2 of 3 with Tk = 2);
    // (2, 80, 80, 64, 4) has the small manifold's sequence and head width
    let shapes = [
        (3, 5, 2, 8, 2),
        (2, 6, 12, 16, 2),
        (2, 5, 3, 8, 2),
        (3, 9, 13, 16, 4),
        (3, 17, 8, 32, 1),
        (2, 8, 11, 40, 2),
        (3, 3, 9, 64, 2),
        (2, 80, 80, 64, 4),
    ];
    for shape in shapes {
        let want = head_attention_case(&cpu(), shape);
        for (name, be) in [("fused", gpu()), ("composed", gpu_simple_kernels())] {
            let names = ["o", "dq", "dk", "dv"];
            for (i, (g, c)) in head_attention_case(be, shape).iter().zip(&want).enumerate() {
                let what = format!("{name} {shape:?} {}{}", names[i % 4], ["", " masked"][i / 4]);
                assert_close(&what, g, c, 1e-4, 1e-5);
            }
        }
    }
}
