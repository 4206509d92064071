// Elementwise arithmetic; forward and backward entry points side by side.
// Launcher: src/backend/gpu/ops/elementwise.rs. Reference: src/backend/cpu/elementwise.rs.

struct Params {
    n: u32,
    s: f32,
    period: u32, // add_broadcast: the numel of b
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> c: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;
@group(0) @binding(5) var<storage, read_write> y2: array<f32>;
// The same buffers four floats at a time, for add_scaled4 (the launcher's n is then a count of
// vec4s): lavapipe loads per lane, so one vec4 costs about what one float does.
@group(0) @binding(1) var<storage, read> a4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> b4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> y4: array<vec4<f32>>;

const WG: u32 = 64u;

// y = a + s·b (plain add with s = 1, residual add with the block's scale)
@compute @workgroup_size(64)
fn add_scaled(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = a[i] + P.s * b[i];
    }
}

@compute @workgroup_size(64)
fn add_scaled4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y4[i] = a4[i] + P.s * b4[i];
    }
}

// backward of add_scaled, with dy in a: y = dL/da = dy, y2 = dL/db = s·dy
@compute @workgroup_size(64)
fn add_scaled_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = a[i];
        y2[i] = P.s * a[i];
    }
}

// y = a ⊙ b
@compute @workgroup_size(64)
fn mul(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = a[i] * b[i];
    }
}

// backward of mul, with dy in c: y = dL/da = dy ⊙ b, y2 = dL/db = dy ⊙ a
@compute @workgroup_size(64)
fn mul_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = c[i] * b[i];
        y2[i] = c[i] * a[i];
    }
}

// y = s·a (its backward is the same kernel with dy as a)
@compute @workgroup_size(64)
fn scale(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = P.s * a[i];
    }
}

// y += s·a: gradient accumulation
@compute @workgroup_size(64)
fn accumulate(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = y[i] + P.s * a[i];
    }
}

// y = s
@compute @workgroup_size(64)
fn fill(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = P.s;
    }
}

// y = a + b[i mod period]: b broadcast over the leading dimension (positional embeddings); the
// backward of b is a reduction over the batch (reduce.wgsl)
@compute @workgroup_size(64)
fn add_broadcast(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = a[i] + b[i % P.period];
    }
}
