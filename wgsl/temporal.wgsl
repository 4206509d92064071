// Resampling along time on [outer, T, inner]: pooling by a factor (the average, or the sum that
// is the upsample's backward) and nearest-neighbour upsampling (also the pool's backward, with
// scale 1/factor). Launcher: src/backend/gpu/ops/temporal.rs. Reference:
// src/backend/cpu/temporal.rs. One invocation per output element.

struct Params {
    outer: u32,
    frames_in: u32,
    inner: u32,
    factor: u32,
    scale: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;

const WG: u32 = 64u;

// y[o, f, i] = scale·Σ_q x[o, f·factor + q, i]
@compute @workgroup_size(64)
fn pool_time(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let frames_out = P.frames_in / P.factor;
    let n = P.outer * frames_out * P.inner;
    for (var e = linear_index(wg, nwg, lid, WG); e < n; e += index_stride(nwg, WG)) {
        let i = e % P.inner;
        let f = (e / P.inner) % frames_out;
        let o = e / (P.inner * frames_out);
        var acc = 0.0;
        for (var q = 0u; q < P.factor; q++) {
            acc += x[(o * P.frames_in + f * P.factor + q) * P.inner + i];
        }
        y[e] = acc * P.scale;
    }
}

// y[o, f, i] = scale·x[o, f / factor, i]; its backward is pool_time with scale 1
@compute @workgroup_size(64)
fn upsample_time(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let frames_out = P.frames_in * P.factor;
    let n = P.outer * frames_out * P.inner;
    for (var e = linear_index(wg, nwg, lid, WG); e < n; e += index_stride(nwg, WG)) {
        let i = e % P.inner;
        let f = (e / P.inner) % frames_out;
        let o = e / (P.inner * frames_out);
        y[e] = x[(o * P.frames_in + f / P.factor) * P.inner + i] * P.scale;
    }
}
