// Multi-head attention's core in three kernels, for adapters with 8-lane subgroups (lavapipe):
// per head of width dh = 4·DH4 (at most 32), P = softmax(scale·Q·Kᵀ, masked), O = P·V, and the
// backward. Launcher: src/backend/gpu/ops/attention.rs (`head_attention`). Reference: the same
// ops composed (src/backend/ops/attention.rs, `composed_head_attention`), which the CPU backend
// and other adapters run.
//
// Why fused: composed, a head's products are batched matmuls of 80×80×16 whose operands must be
// packed per head and padded (K = 16 → 32, 80 → 96), with a softmax pass and head split and merge
// passes between them. On lavapipe those packs and passes, each a per-lane memory pass, took more
// time than the arithmetic. Here Q, K, V, O, dO and the gradients stay in their [B, T, D] layouts
// (head h is columns h·dh .. h·dh + dh of every row), and P is never stored: the forward keeps
// each query row's log-sum-exp L (one float), and the backward recomputes P = exp(scale·q·k − L)
// where it needs it, as FlashAttention does. Recomputing costs dh multiply-adds; storing and
// reloading P cost per-lane memory accesses, which are what lavapipe is slow at.
//
// One workgroup is one subgroup of 8 lanes. In the forward and in `head_attention_backward_q`
// lane l owns query row t = 8·wid.x + l of item wid.y = b·H + h; in `head_attention_backward_kv`
// it owns key row s. The rows the lanes iterate over (keys and values, or queries and dO) are
// loaded 8 at a time, one per lane, and subgroupShuffle hands each lane's row to all the others:
// a shuffle by a constant lane is one permute on lavapipe. Lanes past the last row run along
// (clamped to it) so that every shuffle has all 8 lanes, and store nothing.
//
// The iterated rows come from textures that the launcher fills from the [B, T, D] tensors (a
// copy where rows are a multiple of 256 bytes): lavapipe loads a storage-buffer vec4 whose
// address differs across lanes one lane at a time, with a bounds check and a branch each, and
// fetches a texel for all 8 lanes in one call. The three kernels took a third less time so
// (docs/benchmarks.md, "Attention's iterated rows from textures").

const LANES: u32 = 8u;

struct Params {
    batch: u32,
    tq: u32,
    tk: u32,
    heads: u32,
    d4: u32,       // D / 4: vec4s per row of q, k, v
    has_mask: u32, // 1: mask [B, Tk], 1 keeps a key
    scale: f32,
    _pad: u32,
}

// dh / 4, 1 ..= 8
override DH4: u32 = 4u;


@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> q4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> k4: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> v4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> mask: array<f32>;
// forward: O [B, Tq, D] and L [B·H, Tq]
@group(0) @binding(5) var<storage, read_write> o_out4: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> lse_out: array<f32>;
// backward: O, L, dO [B, Tq, D]
@group(0) @binding(7) var<storage, read> o4: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read> lse: array<f32>;
@group(0) @binding(9) var<storage, read> do4: array<vec4<f32>>;
// Δ = dO·O of each query row [B·H, Tq]: backward_q writes it, backward_kv reads it
@group(0) @binding(10) var<storage, read_write> delta_out: array<f32>;
@group(0) @binding(14) var<storage, read> delta: array<f32>;
// backward_q: dQ; backward_kv: dK and dV
@group(0) @binding(11) var<storage, read_write> dq4: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read_write> dk4: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read_write> dv4: array<vec4<f32>>;

// The iterated rows: layer b, texel (c, t) holds columns 4c .. 4c+3 of row t. The forward and
// backward_q read K and V here, backward_kv Q and dO.
@group(0) @binding(15) var rows_a: texture_storage_2d_array<rgba32float, read>;
@group(0) @binding(16) var rows_b: texture_storage_2d_array<rgba32float, read>;

// One head's row: columns 4c .. 4c+3 in lo[c] (c < 4) and hi[c - 4]. Named matrices rather than
// an array: lavapipe keeps a dynamically indexed array in memory. Columns past dh stay zero.
struct Row {
    lo: mat4x4<f32>,
    hi: mat4x4<f32>,
}

// WGSL has no pointers to storage buffers as arguments, so one loader per buffer; the DH4 tests
// fold away when the pipeline is created.
fn load_q(at: u32) -> Row {
    var r = Row();
    r.lo[0] = q4[at];
    if (DH4 > 1u) { r.lo[1] = q4[at + 1u]; }
    if (DH4 > 2u) { r.lo[2] = q4[at + 2u]; }
    if (DH4 > 3u) { r.lo[3] = q4[at + 3u]; }
    if (DH4 > 4u) { r.hi[0] = q4[at + 4u]; }
    if (DH4 > 5u) { r.hi[1] = q4[at + 5u]; }
    if (DH4 > 6u) { r.hi[2] = q4[at + 6u]; }
    if (DH4 > 7u) { r.hi[3] = q4[at + 7u]; }
    return r;
}

fn load_k(at: u32) -> Row {
    var r = Row();
    r.lo[0] = k4[at];
    if (DH4 > 1u) { r.lo[1] = k4[at + 1u]; }
    if (DH4 > 2u) { r.lo[2] = k4[at + 2u]; }
    if (DH4 > 3u) { r.lo[3] = k4[at + 3u]; }
    if (DH4 > 4u) { r.hi[0] = k4[at + 4u]; }
    if (DH4 > 5u) { r.hi[1] = k4[at + 5u]; }
    if (DH4 > 6u) { r.hi[2] = k4[at + 6u]; }
    if (DH4 > 7u) { r.hi[3] = k4[at + 7u]; }
    return r;
}

fn load_v(at: u32) -> Row {
    var r = Row();
    r.lo[0] = v4[at];
    if (DH4 > 1u) { r.lo[1] = v4[at + 1u]; }
    if (DH4 > 2u) { r.lo[2] = v4[at + 2u]; }
    if (DH4 > 3u) { r.lo[3] = v4[at + 3u]; }
    if (DH4 > 4u) { r.hi[0] = v4[at + 4u]; }
    if (DH4 > 5u) { r.hi[1] = v4[at + 5u]; }
    if (DH4 > 6u) { r.hi[2] = v4[at + 6u]; }
    if (DH4 > 7u) { r.hi[3] = v4[at + 7u]; }
    return r;
}

fn load_o(at: u32) -> Row {
    var r = Row();
    r.lo[0] = o4[at];
    if (DH4 > 1u) { r.lo[1] = o4[at + 1u]; }
    if (DH4 > 2u) { r.lo[2] = o4[at + 2u]; }
    if (DH4 > 3u) { r.lo[3] = o4[at + 3u]; }
    if (DH4 > 4u) { r.hi[0] = o4[at + 4u]; }
    if (DH4 > 5u) { r.hi[1] = o4[at + 5u]; }
    if (DH4 > 6u) { r.hi[2] = o4[at + 6u]; }
    if (DH4 > 7u) { r.hi[3] = o4[at + 7u]; }
    return r;
}

fn load_do(at: u32) -> Row {
    var r = Row();
    r.lo[0] = do4[at];
    if (DH4 > 1u) { r.lo[1] = do4[at + 1u]; }
    if (DH4 > 2u) { r.lo[2] = do4[at + 2u]; }
    if (DH4 > 3u) { r.lo[3] = do4[at + 3u]; }
    if (DH4 > 4u) { r.hi[0] = do4[at + 4u]; }
    if (DH4 > 5u) { r.hi[1] = do4[at + 5u]; }
    if (DH4 > 6u) { r.hi[2] = do4[at + 6u]; }
    if (DH4 > 7u) { r.hi[3] = do4[at + 7u]; }
    return r;
}

// Row t of batch item b from an iterated-rows texture, the head's columns from texel col on.
fn load_texture_row(tex: texture_storage_2d_array<rgba32float, read>, b: u32, t: u32, col: u32) -> Row {
    var r = Row();
    r.lo[0] = textureLoad(tex, vec2<u32>(col, t), b);
    if (DH4 > 1u) { r.lo[1] = textureLoad(tex, vec2<u32>(col + 1u, t), b); }
    if (DH4 > 2u) { r.lo[2] = textureLoad(tex, vec2<u32>(col + 2u, t), b); }
    if (DH4 > 3u) { r.lo[3] = textureLoad(tex, vec2<u32>(col + 3u, t), b); }
    if (DH4 > 4u) { r.hi[0] = textureLoad(tex, vec2<u32>(col + 4u, t), b); }
    if (DH4 > 5u) { r.hi[1] = textureLoad(tex, vec2<u32>(col + 5u, t), b); }
    if (DH4 > 6u) { r.hi[2] = textureLoad(tex, vec2<u32>(col + 6u, t), b); }
    if (DH4 > 7u) { r.hi[3] = textureLoad(tex, vec2<u32>(col + 7u, t), b); }
    return r;
}

fn row_dot(a: Row, b: Row) -> f32 {
    var s = dot(a.lo[0], b.lo[0]);
    if (DH4 > 1u) { s += dot(a.lo[1], b.lo[1]); }
    if (DH4 > 2u) { s += dot(a.lo[2], b.lo[2]); }
    if (DH4 > 3u) { s += dot(a.lo[3], b.lo[3]); }
    if (DH4 > 4u) { s += dot(a.hi[0], b.hi[0]); }
    if (DH4 > 5u) { s += dot(a.hi[1], b.hi[1]); }
    if (DH4 > 6u) { s += dot(a.hi[2], b.hi[2]); }
    if (DH4 > 7u) { s += dot(a.hi[3], b.hi[3]); }
    return s;
}

// c·x
fn row_scale(x: Row, c: f32) -> Row {
    var r = x;
    r.lo = x.lo * c;
    if (DH4 > 4u) { r.hi = x.hi * c; }
    return r;
}

// acc + w·x
fn row_axpy(acc: Row, w: f32, x: Row) -> Row {
    var r = acc;
    r.lo = acc.lo + x.lo * w;
    if (DH4 > 4u) { r.hi = acc.hi + x.hi * w; }
    return r;
}

// Lane j's row, in every lane.
fn row_from_lane(x: Row, j: u32) -> Row {
    var r = Row();
    r.lo[0] = subgroupShuffle(x.lo[0], j);
    if (DH4 > 1u) { r.lo[1] = subgroupShuffle(x.lo[1], j); }
    if (DH4 > 2u) { r.lo[2] = subgroupShuffle(x.lo[2], j); }
    if (DH4 > 3u) { r.lo[3] = subgroupShuffle(x.lo[3], j); }
    if (DH4 > 4u) { r.hi[0] = subgroupShuffle(x.hi[0], j); }
    if (DH4 > 5u) { r.hi[1] = subgroupShuffle(x.hi[1], j); }
    if (DH4 > 6u) { r.hi[2] = subgroupShuffle(x.hi[2], j); }
    if (DH4 > 7u) { r.hi[3] = subgroupShuffle(x.hi[3], j); }
    return r;
}

// One storer per output buffer, as for the loaders.
fn store_o(at: u32, r: Row) {
    o_out4[at] = r.lo[0];
    if (DH4 > 1u) { o_out4[at + 1u] = r.lo[1]; }
    if (DH4 > 2u) { o_out4[at + 2u] = r.lo[2]; }
    if (DH4 > 3u) { o_out4[at + 3u] = r.lo[3]; }
    if (DH4 > 4u) { o_out4[at + 4u] = r.hi[0]; }
    if (DH4 > 5u) { o_out4[at + 5u] = r.hi[1]; }
    if (DH4 > 6u) { o_out4[at + 6u] = r.hi[2]; }
    if (DH4 > 7u) { o_out4[at + 7u] = r.hi[3]; }
}

fn store_dq(at: u32, r: Row) {
    dq4[at] = r.lo[0];
    if (DH4 > 1u) { dq4[at + 1u] = r.lo[1]; }
    if (DH4 > 2u) { dq4[at + 2u] = r.lo[2]; }
    if (DH4 > 3u) { dq4[at + 3u] = r.lo[3]; }
    if (DH4 > 4u) { dq4[at + 4u] = r.hi[0]; }
    if (DH4 > 5u) { dq4[at + 5u] = r.hi[1]; }
    if (DH4 > 6u) { dq4[at + 6u] = r.hi[2]; }
    if (DH4 > 7u) { dq4[at + 7u] = r.hi[3]; }
}

fn store_dk(at: u32, r: Row) {
    dk4[at] = r.lo[0];
    if (DH4 > 1u) { dk4[at + 1u] = r.lo[1]; }
    if (DH4 > 2u) { dk4[at + 2u] = r.lo[2]; }
    if (DH4 > 3u) { dk4[at + 3u] = r.lo[3]; }
    if (DH4 > 4u) { dk4[at + 4u] = r.hi[0]; }
    if (DH4 > 5u) { dk4[at + 5u] = r.hi[1]; }
    if (DH4 > 6u) { dk4[at + 6u] = r.hi[2]; }
    if (DH4 > 7u) { dk4[at + 7u] = r.hi[3]; }
}

fn store_dv(at: u32, r: Row) {
    dv4[at] = r.lo[0];
    if (DH4 > 1u) { dv4[at + 1u] = r.lo[1]; }
    if (DH4 > 2u) { dv4[at + 2u] = r.lo[2]; }
    if (DH4 > 3u) { dv4[at + 3u] = r.lo[3]; }
    if (DH4 > 4u) { dv4[at + 4u] = r.hi[0]; }
    if (DH4 > 5u) { dv4[at + 5u] = r.hi[1]; }
    if (DH4 > 6u) { dv4[at + 6u] = r.hi[2]; }
    if (DH4 > 7u) { dv4[at + 7u] = r.hi[3]; }
}

// Whether key s of batch item b takes part (inside Tk and kept by the mask).
fn key_kept(b: u32, s: u32) -> bool {
    if (s >= P.tk) { return false; }
    return P.has_mask == 0u || mask[b * P.tk + s] > 0.5;
}

// The inner loops run over the 8 rows the lanes loaded, written out as 8 calls with constant j:
// lavapipe turns a shuffle by a constant lane into one permute, but a shuffle by a loop counter
// into a round trip through memory per lane (measured: a forward at 64 heads × 80 × 80 took
// 4.3 ms so, as long as the composed ops). Rows past the end take part with weight 0.

// The forward's running state of one query row: the largest score so far, the sum of
// exp(score − m) and the sum of exp(score − m)·V.
struct Online {
    m: f32,
    l: f32,
    o: Row,
}

// Key j's score for the lane's query row, or −3.4e38 where the key does not take part.
fn score_of(q: Row, k_mine: Row, kept_mine: u32, j: u32) -> f32 {
    let kept = subgroupShuffle(kept_mine, j) != 0u;
    return select(-3.4e38, P.scale * row_dot(q, row_from_lane(k_mine, j)), kept);
}

// Key j into the sums at the block's maximum m: exp(score − m), and its V row weighted by it.
fn online_add(st: Online, score: f32, v_mine: Row, j: u32) -> Online {
    let e = select(0.0, exp(score - st.m), score > -3.4e38);
    return Online(st.m, st.l + e, row_axpy(st.o, e, row_from_lane(v_mine, j)));
}

// The 8 keys the lanes loaded into the online softmax, as FlashAttention-2 does: their scores
// first, then one rescale of the sums to the new maximum, not one per key (a multiply of O's
// row and an exp fewer per key).
fn online_block(st: Online, q: Row, k_mine: Row, v_mine: Row, kept_mine: u32) -> Online {
    let s0 = score_of(q, k_mine, kept_mine, 0u);
    let s1 = score_of(q, k_mine, kept_mine, 1u);
    let s2 = score_of(q, k_mine, kept_mine, 2u);
    let s3 = score_of(q, k_mine, kept_mine, 3u);
    let s4 = score_of(q, k_mine, kept_mine, 4u);
    let s5 = score_of(q, k_mine, kept_mine, 5u);
    let s6 = score_of(q, k_mine, kept_mine, 6u);
    let s7 = score_of(q, k_mine, kept_mine, 7u);
    let m = max(st.m, max(max(max(s0, s1), max(s2, s3)), max(max(s4, s5), max(s6, s7))));
    let c = exp(st.m - m);
    var next = Online(m, st.l * c, row_scale(st.o, c));
    next = online_add(next, s0, v_mine, 0u);
    next = online_add(next, s1, v_mine, 1u);
    next = online_add(next, s2, v_mine, 2u);
    next = online_add(next, s3, v_mine, 3u);
    next = online_add(next, s4, v_mine, 4u);
    next = online_add(next, s5, v_mine, 5u);
    next = online_add(next, s6, v_mine, 6u);
    next = online_add(next, s7, v_mine, 7u);
    return next;
}

@compute @workgroup_size(8, 1, 1)
fn head_attention_forward(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let item = wid.y;
    let b = item / P.heads;
    let col = (item % P.heads) * DH4;
    let t = wid.x * LANES + lane;
    let q = load_q((b * P.tq + min(t, P.tq - 1u)) * P.d4 + col);
    var st = Online(-3.4e38, 0.0, Row());
    for (var s0 = 0u; s0 < P.tk; s0 += LANES) {
        let sc = min(s0 + lane, P.tk - 1u);
        let k_mine = load_texture_row(rows_a, b, sc, col);
        let v_mine = load_texture_row(rows_b, b, sc, col);
        let kept_mine = select(0u, 1u, key_kept(b, s0 + lane));
        st = online_block(st, q, k_mine, v_mine, kept_mine);
    }
    if (t < P.tq) {
        // a row whose keys are all masked is all 0, as in the composed softmax, and its L is
        // so large that the backward's exp(score − L) is 0 too
        let found = st.l > 0.0;
        store_o((b * P.tq + t) * P.d4 + col, row_scale(st.o, select(0.0, 1.0 / st.l, found)));
        lse_out[item * P.tq + t] = select(3.4e38, st.m + log(st.l), found);
    }
}

// One key of the lane's query row: P = exp(score − L), dS = scale·P·(dO·V − Δ), dQ += dS·K.
fn dq_step(dq: Row, q: Row, d_o: Row, l: f32, delta: f32, k_mine: Row, v_mine: Row, kept_mine: u32, j: u32) -> Row {
    let kept = subgroupShuffle(kept_mine, j) != 0u;
    let k = row_from_lane(k_mine, j);
    let p = select(0.0, exp(P.scale * row_dot(q, k) - l), kept);
    let d_score = P.scale * p * (row_dot(d_o, row_from_lane(v_mine, j)) - delta);
    return row_axpy(dq, d_score, k);
}

// dQ for the lane's query row, with Δ = Σ_s P·(dO·V_s) = dO·O, which it also stores for
// backward_kv (one float a row, where backward_kv would load O's row for each).
@compute @workgroup_size(8, 1, 1)
fn head_attention_backward_q(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let item = wid.y;
    let b = item / P.heads;
    let col = (item % P.heads) * DH4;
    let t = wid.x * LANES + lane;
    let tc = min(t, P.tq - 1u);
    let row = (b * P.tq + tc) * P.d4 + col;
    let q = load_q(row);
    let d_o = load_do(row);
    let delta = row_dot(d_o, load_o(row));
    let l = lse[item * P.tq + tc];
    var dq = Row();
    for (var s0 = 0u; s0 < P.tk; s0 += LANES) {
        let sc = min(s0 + lane, P.tk - 1u);
        let k_mine = load_texture_row(rows_a, b, sc, col);
        let v_mine = load_texture_row(rows_b, b, sc, col);
        let kept_mine = select(0u, 1u, key_kept(b, s0 + lane));
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 0u);
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 1u);
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 2u);
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 3u);
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 4u);
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 5u);
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 6u);
        dq = dq_step(dq, q, d_o, l, delta, k_mine, v_mine, kept_mine, 7u);
    }
    if (t < P.tq) {
        store_dq(row, dq);
        delta_out[item * P.tq + t] = delta;
    }
}

// The dK and dV sums of the lane's key row.
struct KeyGrads {
    dk: Row,
    dv: Row,
}

// The query row of lane j (its Q, dO, L and Δ) against the lane's key: dK += dS·Q, dV += P·dO.
fn kv_step(g: KeyGrads, k: Row, v: Row, kept: bool, q_mine: Row, do_mine: Row, l_mine: f32, delta_mine: f32, t: u32, j: u32) -> KeyGrads {
    let q = row_from_lane(q_mine, j);
    let d_o = row_from_lane(do_mine, j);
    let l = subgroupShuffle(l_mine, j);
    let delta = subgroupShuffle(delta_mine, j);
    let p = select(0.0, exp(P.scale * row_dot(q, k) - l), kept && t < P.tq);
    let d_score = P.scale * p * (row_dot(d_o, v) - delta);
    return KeyGrads(row_axpy(g.dk, d_score, q), row_axpy(g.dv, p, d_o));
}

// dK = Σ_t dS·Q_t and dV = Σ_t P·dO_t for the lane's key row.
@compute @workgroup_size(8, 1, 1)
fn head_attention_backward_kv(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let item = wid.y;
    let b = item / P.heads;
    let col = (item % P.heads) * DH4;
    let s = wid.x * LANES + lane;
    let key = (b * P.tk + min(s, P.tk - 1u)) * P.d4 + col;
    let k = load_k(key);
    let v = load_v(key);
    let kept = key_kept(b, s);
    var g = KeyGrads(Row(), Row());
    for (var t0 = 0u; t0 < P.tq; t0 += LANES) {
        let tc = min(t0 + lane, P.tq - 1u);
        let q_mine = load_texture_row(rows_a, b, tc, col);
        let do_mine = load_texture_row(rows_b, b, tc, col);
        let l_mine = lse[item * P.tq + tc];
        let delta_mine = delta[item * P.tq + tc];
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0, 0u);
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0 + 1u, 1u);
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0 + 2u, 2u);
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0 + 3u, 3u);
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0 + 4u, 4u);
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0 + 5u, 5u);
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0 + 6u, 6u);
        g = kv_step(g, k, v, kept, q_mine, do_mine, l_mine, delta_mine, t0 + 7u, 7u);
    }
    if (s < P.tk) {
        store_dk(key, g.dk);
        store_dv(key, g.dv);
    }
}
