// Softmax over the last dimension for attention scores, forward and backward: scaled,
// numerically stable (the row maximum is subtracted), with an optional key-padding mask.
// Launcher: src/backend/gpu/ops/attention.rs. Reference: src/backend/cpu/attention.rs.
// One invocation per row (heads × queries × batch rows), looping over the keys.

struct Params {
    rows: u32,
    len: u32,
    scale: f32,
    rows_per_item: u32, // 0: no mask
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;     // scores, or y in backward
@group(0) @binding(2) var<storage, read> mask: array<f32>;  // [items, len]: 1 keep, 0 pad
@group(0) @binding(3) var<storage, read> dy: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;

const WG: u32 = 64u;

fn keep(r: u32, k: u32) -> bool {
    if (P.rows_per_item == 0u) { return true; }
    return mask[(r / P.rows_per_item) * P.len + k] > 0.5;
}

@compute @workgroup_size(64)
fn softmax_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let base = r * P.len;
    var m = -3.4e38;
    var any = false;
    for (var k = 0u; k < P.len; k++) {
        if (keep(r, k)) { m = max(m, P.scale * x[base + k]); any = true; }
    }
    var sum = 0.0;
    for (var k = 0u; k < P.len; k++) {
        var e = 0.0;
        if (any && keep(r, k)) { e = exp(P.scale * x[base + k] - m); }
        out[base + k] = e;
        sum += e;
    }
    if (any) {
        let inv = 1.0 / sum;
        for (var k = 0u; k < P.len; k++) { out[base + k] = out[base + k] * inv; }
    }
}

// dx = scale·y ⊙ (dy − Σ_k dy·y), with y in x
@compute @workgroup_size(64)
fn softmax_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let base = r * P.len;
    var dot = 0.0;
    for (var k = 0u; k < P.len; k++) { dot += x[base + k] * dy[base + k]; }
    for (var k = 0u; k < P.len; k++) { out[base + k] = P.scale * x[base + k] * (dy[base + k] - dot); }
}

// The same two kernels for rows whose length is a multiple of 4 (the models' sequences): vec4
// loads and stores of scores, mask and gradients. On lavapipe a per-lane vec4 load costs about
// as much as one float, and the mask's row index is computed once per four keys.
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> mask4: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> dy4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> out4: array<vec4<f32>>;

fn keep4(r: u32, k4: u32) -> vec4<bool> {
    if (P.rows_per_item == 0u) { return vec4<bool>(true); }
    return mask4[(r / P.rows_per_item) * (P.len / 4u) + k4] > vec4<f32>(0.5);
}

@compute @workgroup_size(64)
fn softmax_forward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let n4 = P.len / 4u;
    let base = r * n4;
    var m4 = vec4<f32>(-3.4e38);
    var found = false;
    for (var k4 = 0u; k4 < n4; k4++) {
        let kept = keep4(r, k4);
        m4 = select(m4, max(m4, P.scale * x4[base + k4]), kept);
        found = found || any(kept);
    }
    let m = max(max(m4.x, m4.y), max(m4.z, m4.w));
    var sum4 = vec4<f32>(0.0);
    for (var k4 = 0u; k4 < n4; k4++) {
        let kept = keep4(r, k4) & vec4<bool>(found);
        let e = select(vec4<f32>(0.0), exp(P.scale * x4[base + k4] - m), kept);
        out4[base + k4] = e;
        sum4 += e;
    }
    if (found) {
        let inv = 1.0 / (sum4.x + sum4.y + sum4.z + sum4.w);
        for (var k4 = 0u; k4 < n4; k4++) { out4[base + k4] = out4[base + k4] * inv; }
    }
}

@compute @workgroup_size(64)
fn softmax_backward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let n4 = P.len / 4u;
    let base = r * n4;
    var d = 0.0;
    for (var k4 = 0u; k4 < n4; k4++) { d += dot(x4[base + k4], dy4[base + k4]); }
    for (var k4 = 0u; k4 < n4; k4++) { out4[base + k4] = P.scale * x4[base + k4] * (dy4[base + k4] - vec4<f32>(d)); }
}
