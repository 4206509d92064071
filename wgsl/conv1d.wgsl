// Temporal convolution over [batch, channels, time], stride 1, "same" length, zero or reflect
// padding, optional dilation; the lowering to matmul (im2col, col2im, fold_borders) also reads
// and writes [channels, batch, time]. Forward and both backward halves side by side; the bias
// gradient is a reduction (reduce.wgsl). Launcher: src/backend/gpu/ops/conv1d.rs.
// Reference: src/backend/cpu/conv1d.rs; the padding rule mirrors ops/conv1d.rs::source_index.

struct Params {
    batch: u32,
    c_in: u32,
    c_out: u32,
    time: u32,
    kernel: u32,
    dilation: u32,
    padding: u32, // 0 zero, 1 reflect
    flags: u32,   // 1: has bias; 2: x and dx are [C, B, T]; 4: col2im and fold_borders add into dx;
                  // 8: im2col takes the taps mirrored (k reads the offset of K-1-k)
    // im2col writes out_time frames per row, frame t reading source frame t + in_shift + offset
    // (weight_taps: out_time floats per row of its output);
    // fold_borders reads rows of out_time frames, frame s at s + in_shift. The forward's im2col
    // has out_time = time and in_shift = 0.
    out_time: u32,
    in_shift: i32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read> dy: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;
// vec4 views of the same bindings, for im2col4 and col2im4
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> dy4: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> out4: array<vec4<f32>>;

const WG: u32 = 64u;

// Offset of kernel tap k from the centre, in frames.
fn tap_offset(k: u32) -> i32 {
    return (i32(k) - i32(P.kernel / 2u)) * i32(P.dilation);
}

// Where the frames of batch item bi, input channel c start in x (and dx): [B, C, T], or [C, B, T]
// with flag 2 (ops/conv1d.rs::ConvLayout).
fn x_row_start(bi: u32, c: u32) -> u32 {
    if ((P.flags & 2u) != 0u) { return (c * P.batch + bi) * P.time; }
    return (bi * P.c_in + c) * P.time;
}

// Frame that padded position i reads, or -1 for a zero.
fn source_frame(i: i32) -> i32 {
    let t = i32(P.time);
    if (i >= 0 && i < t) { return i; }
    if (P.padding == 0u) { return -1; }
    return select(2 * (t - 1) - i, -i, i < 0);
}

// y[b, o, t] = bias[o] + Σ_c Σ_k w[o, c, k] · x[b, c, src(t + off_k)]
@compute @workgroup_size(64)
fn conv1d_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_out * P.time) { return; }
    let t = idx % P.time;
    let o = (idx / P.time) % P.c_out;
    let bi = idx / (P.time * P.c_out);
    var acc = 0.0;
    if ((P.flags & 1u) != 0u) { acc = bias[o]; }
    for (var c = 0u; c < P.c_in; c++) {
        let x_row = (bi * P.c_in + c) * P.time;
        let w_row = (o * P.c_in + c) * P.kernel;
        for (var k = 0u; k < P.kernel; k++) {
            let s = source_frame(i32(t) + tap_offset(k));
            if (s >= 0) { acc += w[w_row + k] * x[x_row + u32(s)]; }
        }
    }
    out[idx] = acc;
}

// dx[b, c, s] = Σ_o Σ_k w[o, c, k] · Σ_{t : src(t + off_k) = s} dy[b, o, t]
// Gather form (no atomics): padded positions that read frame s are s itself, and with reflect
// padding also -s (when s > 0) and 2(T-1) - s (when s < T-1).
@compute @workgroup_size(64)
fn conv1d_backward_input(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in * P.time) { return; }
    let s = i32(idx % P.time);
    let c = (idx / P.time) % P.c_in;
    let bi = idx / (P.time * P.c_in);
    let t_len = i32(P.time);
    var acc = 0.0;
    for (var o = 0u; o < P.c_out; o++) {
        let dy_row = (bi * P.c_out + o) * P.time;
        let w_row = (o * P.c_in + c) * P.kernel;
        for (var k = 0u; k < P.kernel; k++) {
            let off = tap_offset(k);
            let wk = w[w_row + k];
            var t = s - off;
            if (t >= 0 && t < t_len) { acc += wk * dy[dy_row + u32(t)]; }
            if (P.padding == 1u) {
                if (s > 0) {
                    t = -s - off;
                    if (t >= 0 && t < t_len) { acc += wk * dy[dy_row + u32(t)]; }
                }
                if (s < t_len - 1) {
                    t = 2 * (t_len - 1) - s - off;
                    if (t >= 0 && t < t_len) { acc += wk * dy[dy_row + u32(t)]; }
                }
            }
        }
    }
    out[idx] = acc;
}

// dw[o, c, k] += Σ_b Σ_t dy[b, o, t] · x[b, c, src(t + off_k)]
@compute @workgroup_size(64)
fn conv1d_backward_weight(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.c_out * P.c_in * P.kernel) { return; }
    let k = idx % P.kernel;
    let c = (idx / P.kernel) % P.c_in;
    let o = idx / (P.kernel * P.c_in);
    let off = tap_offset(k);
    var acc = 0.0;
    for (var bi = 0u; bi < P.batch; bi++) {
        let dy_row = (bi * P.c_out + o) * P.time;
        let x_row = (bi * P.c_in + c) * P.time;
        for (var t = 0u; t < P.time; t++) {
            let s = source_frame(i32(t) + off);
            if (s >= 0) { acc += dy[dy_row + t] * x[x_row + u32(s)]; }
        }
    }
    out[idx] = out[idx] + acc;
}

// The lowering to matmul used wherever the column buffer fits (ops/conv1d.rs):
// cols[c·K + k, b·T + t] = x[b, c, src(t + off_k)], so that with dy' = dy as [Cout, B·T],
// y' = W·cols, dW += dy'·colsᵀ and dcols = Wᵀ·dy' are matmuls with B·T columns.
// Backward of im2col (dcols in dy): dx[b, c, s] = Σ_k Σ_{t : src(t + off_k) = s} dcols[c·K + k, b·T + t],
// gathered over the same candidate positions as conv1d_backward_input. One invocation per
// (channel, batch item), looping over frames.
@compute @workgroup_size(64)
fn col2im(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in) { return; }
    let bi = idx % P.batch;
    let c = idx / P.batch;
    let out_row = x_row_start(bi, c);
    for (var su = 0u; su < P.time; su++) { col2im_store(out_row + su, col2im_frame(c, bi, i32(su))); }
}

// col2im's and fold_borders' store of one frame of dx: written, or added into dx (flag 4).
fn col2im_store(at: u32, v: f32) {
    if ((P.flags & 4u) != 0u) { out[at] = out[at] + v; } else { out[at] = v; }
}

// Invocation idx of im2col: row c·K + k of the columns for batch item b (idx = (c·K + k)·B + b),
// its tap offset, and where its input row and output row start.
struct Im2colRow { off: i32, x_row: u32, out_row: u32 }

fn im2col_row(idx: u32) -> Im2colRow {
    let bi = idx % P.batch;
    let ck = idx / P.batch;
    let c = ck / P.kernel;
    var k = ck % P.kernel;
    if ((P.flags & 8u) != 0u) { k = P.kernel - 1u - k; }
    return Im2colRow(P.in_shift + tap_offset(k), x_row_start(bi, c), ck * P.batch * P.out_time + bi * P.out_time);
}

// One invocation per (row c·K + k, batch item), looping over time: on CPU-type adapters integer
// division per element costs more than the copy, so indices are split once per row.
@compute @workgroup_size(64)
fn im2col(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in * P.kernel) { return; }
    let row = im2col_row(idx);
    for (var t = 0u; t < P.out_time; t++) {
        let s = source_frame(i32(t) + row.off);
        var v = 0.0;
        if (s >= 0) { v = x[row.x_row + u32(s)]; }
        out[row.out_row + t] = v;
    }
}

// The same two lowerings four frames at a time, for T a multiple of 4 (rows then start on vec4
// boundaries). lavapipe loads a vec4 per lane for about the cost of one float, so a frame group
// away from the edges reads two aligned vec4s and shifts them, where im2col and col2im load
// every frame by itself. Groups that touch the padding take the per-frame path in loops of
// their own: lavapipe runs both sides of a branch whenever it cannot prove the branch uniform,
// so one loop with an edge test in it paid for the per-frame path in every group.

// Frames t0 + shift .. t0 + shift + 3 of a row whose frame t0 is vec4 a0 (t0 a multiple of 4),
// from the vec4s v0 = a0 + ⌊shift/4⌋ and v1 = v0 + 1, r = shift mod 4 (selects, not a switch:
// no branch for lavapipe to run every side of).
fn shift4(v0: vec4<f32>, v1: vec4<f32>, r: u32) -> vec4<f32> {
    let s1 = vec4(v0.y, v0.z, v0.w, v1.x);
    let s2 = vec4(v0.z, v0.w, v1.x, v1.y);
    let s3 = vec4(v0.w, v1.x, v1.y, v1.z);
    return select(select(select(v0, s1, r == 1u), s2, r == 2u), s3, r == 3u);
}

// One float through the vec4 views (an entry point may use only one view of a binding)
fn x_at(i: u32) -> f32 { return x4[i / 4u][i % 4u]; }
fn dy_at(i: u32) -> f32 { return dy4[i / 4u][i % 4u]; }

// ⌊i/4⌋ and i mod 4 (in 0..3) of a signed offset
fn floor_div4(i: i32) -> i32 { return (i - (((i % 4) + 4) % 4)) / 4; }
fn mod4(i: i32) -> u32 { return u32(((i % 4) + 4) % 4); }

// Frame group g (frames 4g .. 4g+3) of im2col's row for tap offset off, frame by frame.
fn im2col_group_by_frame(x_row: u32, g: u32, off: i32) -> vec4<f32> {
    var v = vec4<f32>(0.0);
    for (var i = 0u; i < 4u; i++) {
        let s = source_frame(i32(4u * g + i) + off);
        if (s >= 0) { v[i] = x_at(x_row + u32(s)); }
    }
    return v;
}

@compute @workgroup_size(64)
fn im2col4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in * P.kernel) { return; }
    let row = im2col_row(idx);
    let off = row.off;
    let x_row = row.x_row;
    let out_row = row.out_row;
    let groups = i32(P.out_time / 4u);
    // groups whose frames 4g + off .. 4g + off + 3 all lie inside the clip: g_lo <= g < g_hi
    let g_lo = u32(clamp(-floor_div4(off), 0, groups));
    let g_hi = u32(clamp(floor_div4(i32(P.time) - 4 - off) + 1, i32(g_lo), groups));
    let q = floor_div4(off);
    let r = mod4(off);
    for (var g = 0u; g < g_lo; g++) { out4[out_row / 4u + g] = im2col_group_by_frame(x_row, g, off); }
    for (var g = g_lo; g < g_hi; g++) {
        let a = u32(i32(x_row / 4u + g) + q);
        out4[out_row / 4u + g] = shift4(x4[a], x4[a + select(0u, 1u, r != 0u)], r);
    }
    for (var g = g_hi; g < u32(groups); g++) { out4[out_row / 4u + g] = im2col_group_by_frame(x_row, g, off); }
}

// im2col4 with all K taps of one (channel, batch item) in one invocation, for kernel sizes known
// when the pipeline is made (TAPS, DILATION, MIRRORED: the transposed product's columns, source
// frames shifted by -reach and taps mirrored). Each frame group loads the few vec4s that its K
// taps read once into a window, where im2col4 loads two per tap: lavapipe loads per lane, so
// the loads, not the copies, are what an im2col costs there.
override TAPS: u32 = 1u;
override DILATION: u32 = 1u;
override MIRRORED: bool = false;
// the window's size: the launcher uses this entry point for taps at most 4·(WINDOW - 2) frames
// apart (ops/conv1d.rs, IM2COL_WINDOW_FRAMES)
const WINDOW: u32 = 8u;

fn tap_offset_fixed(k: u32) -> i32 {
    let reach = i32(TAPS / 2u) * i32(DILATION);
    let kk = select(k, TAPS - 1u - k, MIRRORED);
    return (i32(kk) - i32(TAPS / 2u)) * i32(DILATION) - select(0, reach, MIRRORED);
}

@compute @workgroup_size(64)
fn im2col4_taps(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in) { return; }
    let bi = idx % P.batch;
    let c = idx / P.batch;
    let x_row = x_row_start(bi, c);
    let groups = i32(P.out_time / 4u);
    let tap_rows4 = P.batch * P.out_time / 4u; // between the rows of consecutive taps
    let out0 = (c * TAPS * P.batch * P.out_time + bi * P.out_time) / 4u;
    // the lowest and highest offsets bound the groups that every tap reads inside the clip
    let off_lo = min(tap_offset_fixed(0u), tap_offset_fixed(TAPS - 1u));
    let off_hi = max(tap_offset_fixed(0u), tap_offset_fixed(TAPS - 1u));
    let g_lo = u32(clamp(-floor_div4(off_lo), 0, groups));
    let g_hi = u32(clamp(floor_div4(i32(P.time) - 4 - off_hi) + 1, i32(g_lo), groups));
    let q_lo = floor_div4(off_lo);
    // vec4s a0 .. a0 + span - 1: the highest tap reads the vec4 after its first only when it
    // starts inside one (a window never reads past the clip)
    let span = u32(floor_div4(off_hi) - q_lo) + select(1u, 2u, mod4(off_hi) != 0u);
    for (var g = 0u; g < g_lo; g++) {
        for (var k = 0u; k < TAPS; k++) { out4[out0 + k * tap_rows4 + g] = im2col_group_by_frame(x_row, g, tap_offset_fixed(k)); }
    }
    for (var g = g_lo; g < g_hi; g++) {
        var win: array<vec4<f32>, WINDOW>;
        let a0 = u32(i32(x_row / 4u + g) + q_lo);
        for (var i = 0u; i < min(span, WINDOW); i++) { win[i] = x4[a0 + i]; }
        for (var k = 0u; k < TAPS; k++) {
            let off = tap_offset_fixed(k);
            let w = u32(floor_div4(off) - q_lo);
            out4[out0 + k * tap_rows4 + g] = shift4(win[w], win[min(w + 1u, WINDOW - 1u)], mod4(off));
        }
    }
    for (var g = g_hi; g < u32(groups); g++) {
        for (var k = 0u; k < TAPS; k++) { out4[out0 + k * tap_rows4 + g] = im2col_group_by_frame(x_row, g, tap_offset_fixed(k)); }
    }
}

// Frame s of col2im's output for channel c of batch item bi, by the per-frame gather.
fn col2im_frame(c: u32, bi: u32, s: i32) -> f32 {
    let t_len = i32(P.time);
    let bt_len = P.batch * P.time;
    var sum = 0.0;
    for (var k = 0u; k < P.kernel; k++) {
        let off = tap_offset(k);
        let row = (c * P.kernel + k) * bt_len + bi * P.time;
        var t = s - off;
        if (t >= 0 && t < t_len) { sum += dy_at(row + u32(t)); }
        if (P.padding == 1u) {
            if (s > 0) {
                t = -s - off;
                if (t >= 0 && t < t_len) { sum += dy_at(row + u32(t)); }
            }
            if (s < t_len - 1) {
                t = 2 * (t_len - 1) - s - off;
                if (t >= 0 && t < t_len) { sum += dy_at(row + u32(t)); }
            }
        }
    }
    return sum;
}

fn col2im_group_by_frame(c: u32, bi: u32, g: u32) -> vec4<f32> {
    let s0 = i32(4u * g);
    return vec4(col2im_frame(c, bi, s0), col2im_frame(c, bi, s0 + 1), col2im_frame(c, bi, s0 + 2), col2im_frame(c, bi, s0 + 3));
}

// col2im4's store of four frames of dx: written, or added into dx (flag 4).
fn col2im_store4(at: u32, v: vec4<f32>) {
    if ((P.flags & 4u) != 0u) { out4[at] = out4[at] + v; } else { out4[at] = v; }
}

@compute @workgroup_size(64)
fn col2im4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in) { return; }
    let bi = idx % P.batch;
    let c = idx / P.batch;
    let bt_len = P.batch * P.time;
    let out4_row = x_row_start(bi, c) / 4u;
    let groups = i32(P.time / 4u);
    // groups of frames s0 .. s0+3 with s0 > reach and s0 + 3 < T - 1 - reach (reach: the widest
    // tap offset) read only t = s - off inside the clip and no reflected position
    let reach = i32(P.kernel / 2u) * i32(P.dilation);
    let g_lo = u32(clamp(floor_div4(reach) + 1, 0, groups));
    let g_hi = u32(clamp(floor_div4(i32(P.time) - 5 - reach) + 1, i32(g_lo), groups));
    for (var g = 0u; g < g_lo; g++) { col2im_store4(out4_row + g, col2im_group_by_frame(c, bi, g)); }
    for (var g = g_lo; g < g_hi; g++) {
        var acc = vec4<f32>(0.0);
        for (var k = 0u; k < P.kernel; k++) {
            let off = tap_offset(k);
            let row4 = ((c * P.kernel + k) * bt_len + bi * P.time) / 4u;
            let a = u32(i32(row4 + g) + floor_div4(-off));
            let r = mod4(-off);
            acc += shift4(dy4[a], dy4[a + select(0u, 1u, r != 0u)], r);
        }
        col2im_store4(out4_row + g, acc);
    }
    for (var g = g_hi; g < u32(groups); g++) { col2im_store4(out4_row + g, col2im_group_by_frame(c, bi, g)); }
}

// The input gradient of a lowered convolution from the transposed product (ops/conv1d.rs):
// e = Wᵀ-as-[Cin, Cout·K] times the columns of dy with mirrored taps, over the padded frames
// -reach .. T-1+reach (row r of e holds padded frame r + in_shift, in_shift = -reach, rows of
// out_time frames, channel-major). Frame s of dx gathers e at s itself and, with reflect
// padding, at the mirrored padded frames -s and 2(T-1) - s that read it. One invocation per
// (channel, batch item); frame groups away from the borders read e with two aligned vec4s.
fn fold_frame(e_row: u32, s: i32) -> f32 {
    let t_len = i32(P.time);
    let reach = -P.in_shift;
    var sum = dy_at(e_row + u32(s + reach));
    if (P.padding == 1u) {
        if (s > 0 && s <= reach) { sum += dy_at(e_row + u32(reach - s)); }
        if (s < t_len - 1 && s >= t_len - 1 - reach) { sum += dy_at(e_row + u32(2 * (t_len - 1) - s + reach)); }
    }
    return sum;
}

@compute @workgroup_size(64)
fn fold_borders(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in) { return; }
    let bi = idx % P.batch;
    let c = idx / P.batch;
    let e_row = (c * P.batch + bi) * P.out_time;
    let out_row = x_row_start(bi, c);
    for (var su = 0u; su < P.time; su++) { col2im_store(out_row + su, fold_frame(e_row, i32(su))); }
}

fn fold_group_by_frame(e_row: u32, g: u32) -> vec4<f32> {
    let s0 = i32(4u * g);
    return vec4(fold_frame(e_row, s0), fold_frame(e_row, s0 + 1), fold_frame(e_row, s0 + 2), fold_frame(e_row, s0 + 3));
}

// T and out_time multiples of 4.
@compute @workgroup_size(64)
fn fold_borders4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in) { return; }
    let bi = idx % P.batch;
    let c = idx / P.batch;
    let e_row = (c * P.batch + bi) * P.out_time;
    let out4_row = x_row_start(bi, c) / 4u;
    let groups = i32(P.time / 4u);
    let reach = -P.in_shift;
    // groups of frames s0 .. s0+3 with s0 > reach and s0 + 3 < T - 1 - reach read e only at s + reach
    let g_lo = u32(clamp(floor_div4(reach) + 1, 0, groups));
    let g_hi = u32(clamp(floor_div4(i32(P.time) - 5 - reach) + 1, i32(g_lo), groups));
    let q = floor_div4(reach);
    let r = mod4(reach);
    for (var g = 0u; g < g_lo; g++) { col2im_store4(out4_row + g, fold_group_by_frame(e_row, g)); }
    for (var g = g_lo; g < g_hi; g++) {
        let a = u32(i32(e_row / 4u + g) + q);
        col2im_store4(out4_row + g, shift4(dy4[a], dy4[a + select(0u, 1u, r != 0u)], r));
    }
    for (var g = g_hi; g < u32(groups); g++) { col2im_store4(out4_row + g, fold_group_by_frame(e_row, g)); }
}

// ---- Implicit convolution (launcher: `implicit` in src/backend/gpu/ops/conv1d.rs) ----
// Channel-major x [C, B, T] in a strided layout: texel u of batch item b holds frames u, u+S,
// u+2S, u+3S of that item (S = T / 4), with `halo` texels before frame group 0 and after the
// last, holding the frames a tap shifted past the group reads (the neighbouring quarter's, or
// padding at the clip's ends). The texture matmul reads it at each tap's shift in place of
// im2col's columns, which hold every frame K times; this holds it 1 + 2·halo / S times.

struct StridedParams {
    channels: u32,
    batch: u32,
    time: u32,
    item_cols: u32,       // S: an item's frame t is component t / S of its texel t % S
    item_texels: u32,     // texels per item: S + 2·halo
    halo: u32,
    row_texels: u32,      // stride_pack: texels per channel (zero past the last item)
    padding: u32,         // stride_pack: frames before 0 and past T-1 are 0 zero, 1 reflected
    flags: u32,           // unstride: 1 add into dst; 2 fold the reflected frames back (the
                          // input gradient of reflect padding)
    reach: u32,           // unstride with flag 2: the padded frames on each side
    inv_item_texels: f32, // stride_pack: 1 / item_texels (texel → item without a division)
    act_slope: f32,       // unstride with RESIDUAL, stride_pack with THROUGH: the LeakyReLU slope
}

@group(0) @binding(0) var<uniform> SP: StridedParams;

// unstride with RESIDUAL (a residual branch, `conv1d_residual_saving`): beside y, sum4_out gets
// skip + act(y), skip at binding 1 in y's layout, where an add-activation pass would load y
// back (f_δ's residual layers: 0.5 ms a pass on lavapipe). RESIDUAL_ACT: the activation's id
// (wgsl/prelude.wgsl, `activation_value`).
override RESIDUAL: bool = false;
override RESIDUAL_ACT: u32 = 0u;
@group(0) @binding(6) var<storage, read_write> sum4_out: array<vec4<f32>>;

// stride_pack with THROUGH (a residual branch's backward, `conv1d_backward_through`): x is
// dL/d act(z), and each value is multiplied by act'(z), z at binding 2 in x's layout, so that
// dy = x ⊙ act'(z) needs no pass of its own. THROUGH_ACT: the activation's id.
override THROUGH: bool = false;
override THROUGH_ACT: u32 = 0u;
@group(0) @binding(2) var<storage, read> through_z: array<f32>;

// x [C, B, T] (binding 1) → out4 [C, row_texels] (binding 5), one texel per invocation.
@compute @workgroup_size(64)
fn stride_pack(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let c = gid.y;
    if (i >= SP.row_texels || c >= SP.channels) { return; }
    var v = vec4<f32>(0.0);
    var z = vec4<f32>(0.0);
    let b = quotient(i, SP.inv_item_texels);
    if (b < SP.batch) {
        let u = i32(i - b * SP.item_texels) - i32(SP.halo);
        let row = (c * SP.batch + b) * SP.time;
        let t_end = i32(SP.time);
        for (var q = 0; q < 4; q++) {
            var t = q * i32(SP.item_cols) + u;
            if (SP.padding == 1u) { t = select(select(t, 2 * (t_end - 1) - t, t >= t_end), -t, t < 0); }
            if (t >= 0 && t < t_end) {
                v[q] = x[row + u32(t)];
                if (THROUGH) { z[q] = through_z[row + u32(t)]; }
            }
        }
    }
    // frames outside the clip stay 0 (0 · act'(0))
    if (THROUGH) { v *= activation_derivative(THROUGH_ACT, SP.act_slope, z); }
    out4[c * SP.row_texels + i] = v;
}

// e at frame group u_e (halo included) and quarter q of item b, channel c: e is a product's
// C [channels, 4 · batch · item_texels] over the strided layout (binding 4).
fn strided_e(c: u32, b: u32, q: u32, u_e: u32) -> f32 {
    return dy[((c * SP.batch + b) * SP.item_texels + u_e) * 4u + q];
}

// Frames 4g .. 4g+3 of e's item b, channel c, with the reflected frames folded back where
// `fold`: frame t also gathers e at -t (1 ≤ t ≤ reach) and at 2(T-1) - t (T-1-reach ≤ t ≤ T-2).
fn unstride_group(c: u32, b: u32, g: u32, fold: bool) -> vec4<f32> {
    var v = vec4<f32>(0.0);
    let s = SP.item_cols;
    let last = SP.time - 1u;
    for (var i = 0u; i < 4u; i++) {
        let t = 4u * g + i;
        // t / s without a division (lavapipe divides lane by lane): t < T = 4s
        let q = u32(t >= s) + u32(t >= 2u * s) + u32(t >= 3u * s);
        v[i] = strided_e(c, b, q, t - q * s + SP.halo);
        if (fold) {
            if (t >= 1u && t <= SP.reach) { v[i] += strided_e(c, b, 0u, SP.halo - t); }
            if (t + 1u + SP.reach >= last + 1u && t + 1u <= last) {
                v[i] += strided_e(c, b, 3u, 2u * last - t - 3u * s + SP.halo);
            }
        }
    }
    return v;
}

fn unstride_store(at: u32, v: vec4<f32>) {
    if ((SP.flags & 1u) != 0u) { out4[at] += v; } else { out4[at] = v; }
    if (RESIDUAL) { sum4_out[at] = x4[at] + activation_value(RESIDUAL_ACT, SP.act_slope, v); }
}

// e (binding 4) → out4 [C, B, T] (binding 5), one (channel, item) row per invocation; T a
// multiple of 4, so S = T / 4 and the frame groups of 4 frames are the strided layout's quarters
// in order. The groups that read reflected frames run in loops of their own (lavapipe runs both
// sides of a branch that is not uniform).
@compute @workgroup_size(64)
fn unstride(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= SP.channels * SP.batch) { return; }
    let b = idx % SP.batch;
    let c = idx / SP.batch;
    let out_row = idx * (SP.time / 4u);
    let groups = SP.time / 4u;
    if ((SP.flags & 2u) == 0u) {
        for (var g = 0u; g < groups; g++) { unstride_store(out_row + g, unstride_group(c, b, g, false)); }
        return;
    }
    // groups with no frame in 1 ..= reach or T-1-reach ..= T-2
    let g_lo = min(SP.reach / 4u + 1u, groups);
    let g_hi = max(g_lo, select(0u, (SP.time - 1u - SP.reach) / 4u, SP.time >= 1u + SP.reach));
    for (var g = 0u; g < g_lo; g++) { unstride_store(out_row + g, unstride_group(c, b, g, true)); }
    for (var g = g_lo; g < g_hi; g++) { unstride_store(out_row + g, unstride_group(c, b, g, false)); }
    for (var g = g_hi; g < groups; g++) { unstride_store(out_row + g, unstride_group(c, b, g, true)); }
}

// The weights as the implicit product's A, taps-major (flags 16: w [O, C, K] → [O, K, C];
// flags 32: the input gradient's, [C, K, O] with the taps mirrored), in rows of out_time floats
// (a multiple of 64, so that they are copied into the matmul's texture). The weight gradient
// needs no pass back: the texture matmul's store adds it into dw [O, C, K] (EPILOGUE 3 in
// wgsl/matmul_texture.wgsl). One (o, c) per invocation, over its K taps: a grid of C × O, as
// lavapipe divides lane by lane.
@compute @workgroup_size(64)
fn weight_taps(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    let o = gid.y;
    if (c >= P.c_in || o >= P.c_out) { return; }
    for (var k = 0u; k < P.kernel; k++) {
        let at = (o * P.c_in + c) * P.kernel + k;
        if ((P.flags & 16u) != 0u) { out[o * P.out_time + k * P.c_in + c] = w[at]; }
        if ((P.flags & 32u) != 0u) { out[c * P.out_time + (P.kernel - 1u - k) * P.c_out + o] = w[at]; }
    }
}
