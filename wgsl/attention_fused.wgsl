// Multi-head attention's core in three kernels, for adapters with 8-lane subgroups (lavapipe):
// per head of width dh = 4·DH4 (at most 32), P = softmax(scale·Q·Kᵀ, masked), O = P·V, and the
// backward. Launcher: src/backend/gpu/ops/attention.rs (`head_attention`). Reference: the same
// ops composed (src/backend/ops/attention.rs, `composed_head_attention`), which the CPU backend
// and other adapters run.
//
// Why fused: composed, a head's products are batched matmuls of 80×80×16 whose operands must be
// packed per head and padded (K = 16 → 32, 80 → 96), with a softmax pass and head split and merge
// passes between them. On lavapipe those packs and passes, each a per-lane memory pass, took more
// time than the arithmetic. Here Q, K, V, dO, dQ, dK and dV stay in their [B, T, D] layouts (head h
// is columns h·dh .. h·dh + dh of every row), and only P (and dS in the backward) is written.
//
// One workgroup is one subgroup of 8 lanes. In the forward and in `head_attention_backward_q`
// lane l owns query row t = 8·wid.x + l of item wid.y = b·H + h; in `head_attention_backward_kv`
// it owns key row s. The rows the lanes iterate over (keys, or queries) are loaded 8 at a time,
// one per lane, and subgroupShuffle hands each lane's row to all the others: on lavapipe a
// storage load whose address differs across lanes is a per-lane loop, and a shuffle is one
// permute. Lanes past the last row run along (clamped to it) so that every shuffle has all 8
// lanes, and store nothing.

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
// Tk is a multiple of 4: rows of P and dS are read and written as vec4s (per-lane memory
// accesses are what these kernels cost on lavapipe, and a vec4 costs about as much as a float)
override TK4: bool = false;

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> q4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> k4: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> v4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> mask: array<f32>;
// forward: P [B·H, Tq, Tk] and O [B, Tq, D]
// backward: P, dO [B, Tq, D], dS [B·H, Tq, Tk] (written by backward_q, read by backward_kv)
// P and dS are declared as vec4s and read or written as such where Tk is a multiple of 4 (TK4),
// else one component at a time (their buffers come in 256-byte granules, so the last vec4 of a
// length that is no multiple of 4 is still inside).
@group(0) @binding(5) var<storage, read_write> probs_out4: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> o4: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> probs4: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read> do4: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> ds_out4: array<vec4<f32>>;
// backward_kv reads P and dS down a column, one float per lane
@group(0) @binding(14) var<storage, read> probs_column: array<f32>;
@group(0) @binding(15) var<storage, read> ds_column: array<f32>;// backward_q: dQ; backward_kv: dK and dV
@group(0) @binding(11) var<storage, read_write> dq4: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read_write> dk4: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read_write> dv4: array<vec4<f32>>;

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
    o4[at] = r.lo[0];
    if (DH4 > 1u) { o4[at + 1u] = r.lo[1]; }
    if (DH4 > 2u) { o4[at + 2u] = r.lo[2]; }
    if (DH4 > 3u) { o4[at + 3u] = r.lo[3]; }
    if (DH4 > 4u) { o4[at + 4u] = r.hi[0]; }
    if (DH4 > 5u) { o4[at + 5u] = r.hi[1]; }
    if (DH4 > 6u) { o4[at + 6u] = r.hi[2]; }
    if (DH4 > 7u) { o4[at + 7u] = r.hi[3]; }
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
// into a round trip through memory per lane (measured: 4.3 ms a forward at 64 heads × 80 × 80,
// as slow as the composed ops). Rows past the end take part with weight 0.

// Pass 1 of the forward: the running maximum of the kept scores.
fn max_step(m: f32, q: Row, k_mine: Row, kept_mine: u32, j: u32) -> f32 {
    let kept = subgroupShuffle(kept_mine, j) != 0u;
    return select(m, max(m, P.scale * row_dot(q, row_from_lane(k_mine, j))), kept);
}

// Pass 2: the running sum of exp(score − m).
fn sum_step(sum: f32, q: Row, k_mine: Row, kept_mine: u32, m: f32, j: u32) -> f32 {
    let kept = subgroupShuffle(kept_mine, j) != 0u;
    let score = P.scale * row_dot(q, row_from_lane(k_mine, j));
    return sum + select(0.0, exp(score - m), kept);
}

// Pass 3's weight p = exp(score − m) / sum of key s0 + j.
fn weight_step(q: Row, k_mine: Row, kept_mine: u32, m: f32, inv: f32, j: u32) -> f32 {
    let kept = subgroupShuffle(kept_mine, j) != 0u;
    return select(0.0, exp(P.scale * row_dot(q, row_from_lane(k_mine, j)) - m) * inv, kept);
}

// Eight consecutive entries of a row of P from row offset `at` (key s0), where they exist.
fn store_probs_eight(at: u32, s0: u32, lo: vec4<f32>, hi: vec4<f32>) {
    if (TK4) {
        // at is a multiple of 4, and the keys come in fours
        probs_out4[at / 4u] = lo;
        if (s0 + 4u < P.tk) { probs_out4[at / 4u + 1u] = hi; }
        return;
    }
    for (var i = 0u; i < 8u; i++) {
        if (s0 + i >= P.tk) { return; }
        probs_out4[(at + i) / 4u][(at + i) % 4u] = select(lo[i % 4u], hi[i % 4u], i >= 4u);
    }
}

// The same for dS.
fn store_ds_eight(at: u32, s0: u32, lo: vec4<f32>, hi: vec4<f32>) {
    if (TK4) {
        ds_out4[at / 4u] = lo;
        if (s0 + 4u < P.tk) { ds_out4[at / 4u + 1u] = hi; }
        return;
    }
    for (var i = 0u; i < 8u; i++) {
        if (s0 + i >= P.tk) { return; }
        ds_out4[(at + i) / 4u][(at + i) % 4u] = select(lo[i % 4u], hi[i % 4u], i >= 4u);
    }
}

// Three passes over the keys, each recomputing the scores (dh multiply-adds, cheaper here than
// storing and reloading them): the row maximum, the sum of exponentials, then P and O.
@compute @workgroup_size(8, 1, 1)
fn head_attention_forward(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let item = wid.y;
    let b = item / P.heads;
    let col = (item % P.heads) * DH4;
    let t = wid.x * LANES + lane;
    let live = t < P.tq;
    let q = load_q((b * P.tq + min(t, P.tq - 1u)) * P.d4 + col);
    var m = -3.4e38;
    var found = 0u;
    for (var s0 = 0u; s0 < P.tk; s0 += LANES) {
        let k_mine = load_k((b * P.tk + min(s0 + lane, P.tk - 1u)) * P.d4 + col);
        let kept_mine = select(0u, 1u, key_kept(b, s0 + lane));
        found |= subgroupOr(kept_mine);
        m = max_step(m, q, k_mine, kept_mine, 0u);
        m = max_step(m, q, k_mine, kept_mine, 1u);
        m = max_step(m, q, k_mine, kept_mine, 2u);
        m = max_step(m, q, k_mine, kept_mine, 3u);
        m = max_step(m, q, k_mine, kept_mine, 4u);
        m = max_step(m, q, k_mine, kept_mine, 5u);
        m = max_step(m, q, k_mine, kept_mine, 6u);
        m = max_step(m, q, k_mine, kept_mine, 7u);
    }
    var sum = 0.0;
    for (var s0 = 0u; s0 < P.tk; s0 += LANES) {
        let k_mine = load_k((b * P.tk + min(s0 + lane, P.tk - 1u)) * P.d4 + col);
        let kept_mine = select(0u, 1u, key_kept(b, s0 + lane));
        sum = sum_step(sum, q, k_mine, kept_mine, m, 0u);
        sum = sum_step(sum, q, k_mine, kept_mine, m, 1u);
        sum = sum_step(sum, q, k_mine, kept_mine, m, 2u);
        sum = sum_step(sum, q, k_mine, kept_mine, m, 3u);
        sum = sum_step(sum, q, k_mine, kept_mine, m, 4u);
        sum = sum_step(sum, q, k_mine, kept_mine, m, 5u);
        sum = sum_step(sum, q, k_mine, kept_mine, m, 6u);
        sum = sum_step(sum, q, k_mine, kept_mine, m, 7u);
    }
    // a row whose keys are all masked is all 0, as in the composed softmax
    let inv = select(0.0, 1.0 / sum, found != 0u);
    var o = Row();
    let prow = (item * P.tq + min(t, P.tq - 1u)) * P.tk;
    for (var s0 = 0u; s0 < P.tk; s0 += LANES) {
        let at = (b * P.tk + min(s0 + lane, P.tk - 1u)) * P.d4 + col;
        let k_mine = load_k(at);
        let v_mine = load_v(at);
        let kept_mine = select(0u, 1u, key_kept(b, s0 + lane));
        let lo = vec4(
            weight_step(q, k_mine, kept_mine, m, inv, 0u),
            weight_step(q, k_mine, kept_mine, m, inv, 1u),
            weight_step(q, k_mine, kept_mine, m, inv, 2u),
            weight_step(q, k_mine, kept_mine, m, inv, 3u));
        let hi = vec4(
            weight_step(q, k_mine, kept_mine, m, inv, 4u),
            weight_step(q, k_mine, kept_mine, m, inv, 5u),
            weight_step(q, k_mine, kept_mine, m, inv, 6u),
            weight_step(q, k_mine, kept_mine, m, inv, 7u));
        if (live) { store_probs_eight(prow + s0, s0, lo, hi); }
        o = row_axpy(o, lo.x, row_from_lane(v_mine, 0u));
        o = row_axpy(o, lo.y, row_from_lane(v_mine, 1u));
        o = row_axpy(o, lo.z, row_from_lane(v_mine, 2u));
        o = row_axpy(o, lo.w, row_from_lane(v_mine, 3u));
        o = row_axpy(o, hi.x, row_from_lane(v_mine, 4u));
        o = row_axpy(o, hi.y, row_from_lane(v_mine, 5u));
        o = row_axpy(o, hi.z, row_from_lane(v_mine, 6u));
        o = row_axpy(o, hi.w, row_from_lane(v_mine, 7u));
    }
    if (live) { store_o((b * P.tq + t) * P.d4 + col, o); }
}

// Eight consecutive entries of a row of P from row offset `at` (key s0), 0 past Tk.
fn load_eight(at: u32, s0: u32) -> mat2x4<f32> {
    var r = mat2x4<f32>();
    if (TK4) {
        r[0] = probs4[at / 4u];
        if (s0 + 4u < P.tk) { r[1] = probs4[at / 4u + 1u]; }
        return r;
    }
    for (var i = 0u; i < 8u; i++) {
        if (s0 + i < P.tk) { r[i / 4u][i % 4u] = probs4[(at + i) / 4u][(at + i) % 4u]; }
    }
    return r;
}

// dO·V of key s0 + j
fn dp_step(d_o: Row, v_mine: Row, j: u32) -> f32 {
    return row_dot(d_o, row_from_lane(v_mine, j));
}

// dQ and dS for the lane's query row: Δ = Σ_s P·(dO·V_s) = dO·O first, then
// dS = scale·P·(dO·V_s − Δ) and dQ = Σ_s dS·K_s.
@compute @workgroup_size(8, 1, 1)
fn head_attention_backward_q(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let item = wid.y;
    let b = item / P.heads;
    let col = (item % P.heads) * DH4;
    let t = wid.x * LANES + lane;
    let live = t < P.tq;
    let tc = min(t, P.tq - 1u);
    let d_o = load_do((b * P.tq + tc) * P.d4 + col);
    let prow = (item * P.tq + tc) * P.tk;
    var delta = 0.0;
    for (var s0 = 0u; s0 < P.tk; s0 += LANES) {
        let v_mine = load_v((b * P.tk + min(s0 + lane, P.tk - 1u)) * P.d4 + col);
        let p = load_eight(prow + s0, s0);
        let dp_lo = vec4(dp_step(d_o, v_mine, 0u), dp_step(d_o, v_mine, 1u), dp_step(d_o, v_mine, 2u), dp_step(d_o, v_mine, 3u));
        let dp_hi = vec4(dp_step(d_o, v_mine, 4u), dp_step(d_o, v_mine, 5u), dp_step(d_o, v_mine, 6u), dp_step(d_o, v_mine, 7u));
        delta += dot(p[0], dp_lo) + dot(p[1], dp_hi);
    }
    var dq = Row();
    for (var s0 = 0u; s0 < P.tk; s0 += LANES) {
        let at = (b * P.tk + min(s0 + lane, P.tk - 1u)) * P.d4 + col;
        let k_mine = load_k(at);
        let v_mine = load_v(at);
        let p = load_eight(prow + s0, s0);
        let dp_lo = vec4(dp_step(d_o, v_mine, 0u), dp_step(d_o, v_mine, 1u), dp_step(d_o, v_mine, 2u), dp_step(d_o, v_mine, 3u));
        let dp_hi = vec4(dp_step(d_o, v_mine, 4u), dp_step(d_o, v_mine, 5u), dp_step(d_o, v_mine, 6u), dp_step(d_o, v_mine, 7u));
        let ds_lo = P.scale * p[0] * (dp_lo - vec4(delta));
        let ds_hi = P.scale * p[1] * (dp_hi - vec4(delta));
        if (live) { store_ds_eight(prow + s0, s0, ds_lo, ds_hi); }
        dq = row_axpy(dq, ds_lo.x, row_from_lane(k_mine, 0u));
        dq = row_axpy(dq, ds_lo.y, row_from_lane(k_mine, 1u));
        dq = row_axpy(dq, ds_lo.z, row_from_lane(k_mine, 2u));
        dq = row_axpy(dq, ds_lo.w, row_from_lane(k_mine, 3u));
        dq = row_axpy(dq, ds_hi.x, row_from_lane(k_mine, 4u));
        dq = row_axpy(dq, ds_hi.y, row_from_lane(k_mine, 5u));
        dq = row_axpy(dq, ds_hi.z, row_from_lane(k_mine, 6u));
        dq = row_axpy(dq, ds_hi.w, row_from_lane(k_mine, 7u));
    }
    if (live) { store_dq((b * P.tq + t) * P.d4 + col, dq); }
}

// The lane's key column of P and of dS at query t, or 0 past Tq (the chunk's rows past the end).
fn p_column_at(item: u32, t: u32, s: u32) -> f32 {
    let at = (item * P.tq + min(t, P.tq - 1u)) * P.tk + s;
    return select(0.0, probs_column[at], t < P.tq);
}

fn ds_column_at(item: u32, t: u32, s: u32) -> f32 {
    let at = (item * P.tq + min(t, P.tq - 1u)) * P.tk + s;
    return select(0.0, ds_column[at], t < P.tq);
}

// The dK and dV sums over one query row t of the chunk (lane j's).
struct KeyGrads {
    dk: Row,
    dv: Row,
}

fn kv_step(g: KeyGrads, q_mine: Row, do_mine: Row, item: u32, t: u32, s: u32, j: u32) -> KeyGrads {
    var r = g;
    r.dk = row_axpy(g.dk, ds_column_at(item, t, s), row_from_lane(q_mine, j));
    r.dv = row_axpy(g.dv, p_column_at(item, t, s), row_from_lane(do_mine, j));
    return r;
}

// dK = Σ_t dS·Q_t and dV = Σ_t P·dO_t for the lane's key row.
@compute @workgroup_size(8, 1, 1)
fn head_attention_backward_kv(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let item = wid.y;
    let b = item / P.heads;
    let col = (item % P.heads) * DH4;
    let s = wid.x * LANES + lane;
    let sc = min(s, P.tk - 1u);
    var g = KeyGrads();
    for (var t0 = 0u; t0 < P.tq; t0 += LANES) {
        let at = (b * P.tq + min(t0 + lane, P.tq - 1u)) * P.d4 + col;
        let q_mine = load_q(at);
        let do_mine = load_do(at);
        g = kv_step(g, q_mine, do_mine, item, t0, sc, 0u);
        g = kv_step(g, q_mine, do_mine, item, t0 + 1u, sc, 1u);
        g = kv_step(g, q_mine, do_mine, item, t0 + 2u, sc, 2u);
        g = kv_step(g, q_mine, do_mine, item, t0 + 3u, sc, 3u);
        g = kv_step(g, q_mine, do_mine, item, t0 + 4u, sc, 4u);
        g = kv_step(g, q_mine, do_mine, item, t0 + 5u, sc, 5u);
        g = kv_step(g, q_mine, do_mine, item, t0 + 6u, sc, 6u);
        g = kv_step(g, q_mine, do_mine, item, t0 + 7u, sc, 7u);
    }
    if (s < P.tk) {
        let at = (b * P.tk + s) * P.d4 + col;
        store_dk(at, g.dk);
        store_dv(at, g.dv);
    }
}
