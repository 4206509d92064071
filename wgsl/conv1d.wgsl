// Temporal convolution over [batch, channels, time], stride 1, "same" length, zero or reflect
// padding, optional dilation. Forward and both backward halves side by side; the bias gradient is
// a reduction (reduce.wgsl). Launcher: src/backend/gpu/ops/conv1d.rs.
// Reference: src/backend/cpu/conv1d.rs; the padding rule mirrors ops/conv1d.rs::source_index.

struct Params {
    batch: u32,
    c_in: u32,
    c_out: u32,
    time: u32,
    kernel: u32,
    dilation: u32,
    padding: u32, // 0 zero, 1 reflect
    flags: u32,   // 1: has bias
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read> dy: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

const WG: u32 = 64u;

// Offset of kernel tap k from the centre, in frames.
fn tap_offset(k: u32) -> i32 {
    return (i32(k) - i32(P.kernel / 2u)) * i32(P.dilation);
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
    let t_len = i32(P.time);
    let bt_len = P.batch * P.time;
    let out_row = (bi * P.c_in + c) * P.time;
    for (var su = 0u; su < P.time; su++) {
        let s = i32(su);
        var acc = 0.0;
        for (var k = 0u; k < P.kernel; k++) {
            let off = tap_offset(k);
            let row = (c * P.kernel + k) * bt_len + bi * P.time;
            var t = s - off;
            if (t >= 0 && t < t_len) { acc += dy[row + u32(t)]; }
            if (P.padding == 1u) {
                if (s > 0) {
                    t = -s - off;
                    if (t >= 0 && t < t_len) { acc += dy[row + u32(t)]; }
                }
                if (s < t_len - 1) {
                    t = 2 * (t_len - 1) - s - off;
                    if (t >= 0 && t < t_len) { acc += dy[row + u32(t)]; }
                }
            }
        }
        out[out_row + su] = acc;
    }
}

// One invocation per (row c·K + k, batch item), looping over time: on CPU-type adapters integer
// division per element costs more than the copy, so indices are split once per row.
@compute @workgroup_size(64)
fn im2col(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.batch * P.c_in * P.kernel) { return; }
    let bi = idx % P.batch;
    let ck = idx / P.batch;
    let c = ck / P.kernel;
    let off = tap_offset(ck % P.kernel);
    let x_row = (bi * P.c_in + c) * P.time;
    let out_row = ck * P.batch * P.time + bi * P.time;
    for (var t = 0u; t < P.time; t++) {
        let s = source_frame(i32(t) + off);
        var v = 0.0;
        if (s >= 0) { v = x[x_row + u32(s)]; }
        out[out_row + t] = v;
    }
}
