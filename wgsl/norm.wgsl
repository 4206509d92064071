// Layer norm over the last dimension, forward and backward side by side.
// Launcher: src/backend/gpu/ops/norm.rs. Reference: src/backend/cpu/norm.rs.
// One invocation per row (forward, dx) or per column (dγ, dβ): deterministic, no atomics.

struct Params {
    rows: u32,
    d: u32,
    eps: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> gamma: array<f32>;
@group(0) @binding(3) var<storage, read> beta_or_dy: array<f32>; // β in forward, dy in backward
@group(0) @binding(4) var<storage, read_write> y: array<f32>;      // y, or dx
@group(0) @binding(5) var<storage, read_write> mean: array<f32>;
@group(0) @binding(6) var<storage, read_write> rstd: array<f32>;
@group(0) @binding(7) var<storage, read_write> dgamma: array<f32>;
@group(0) @binding(8) var<storage, read_write> dbeta: array<f32>;

const WG: u32 = 64u;

@compute @workgroup_size(64)
fn layer_norm_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let base = r * P.d;
    var m = 0.0;
    for (var k = 0u; k < P.d; k++) { m += x[base + k]; }
    m /= f32(P.d);
    var v = 0.0;
    for (var k = 0u; k < P.d; k++) { let c = x[base + k] - m; v += c * c; }
    let s = 1.0 / sqrt(v / f32(P.d) + P.eps);
    for (var k = 0u; k < P.d; k++) { y[base + k] = (x[base + k] - m) * s * gamma[k] + beta_or_dy[k]; }
    mean[r] = m;
    rstd[r] = s;
}

// dx = rstd·(dx̂ − mean(dx̂) − x̂·mean(dx̂·x̂)) with x̂ = (x − mean)·rstd and dx̂ = dy·γ
@compute @workgroup_size(64)
fn layer_norm_backward_input(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let base = r * P.d;
    let m = mean[r];
    let s = rstd[r];
    var a = 0.0;
    var b = 0.0;
    for (var k = 0u; k < P.d; k++) {
        let dxh = beta_or_dy[base + k] * gamma[k];
        a += dxh;
        b += dxh * (x[base + k] - m) * s;
    }
    a /= f32(P.d);
    b /= f32(P.d);
    for (var k = 0u; k < P.d; k++) {
        let xh = (x[base + k] - m) * s;
        y[base + k] = s * (beta_or_dy[base + k] * gamma[k] - a - xh * b);
    }
}

// dγ[k] += Σ_r dy·x̂, dβ[k] += Σ_r dy, in workgroups of PARAMS_WG columns: a CPU-type adapter
// runs each workgroup on one thread, and the models' norms have 16 to 64 columns, which in one
// workgroup of 64 left every other thread idle (lavapipe, the manifold step: 0.34 ms a dispatch
// in one workgroup of 16 vec4 columns).
const PARAMS_WG: u32 = 8u;

@compute @workgroup_size(8)
fn layer_norm_backward_params(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let k = linear_index(wg, nwg, lid, PARAMS_WG);
    if (k >= P.d) { return; }
    var g = 0.0;
    var bsum = 0.0;
    for (var r = 0u; r < P.rows; r++) {
        let dyv = beta_or_dy[r * P.d + k];
        g += dyv * (x[r * P.d + k] - mean[r]) * rstd[r];
        bsum += dyv;
    }
    dgamma[k] = dgamma[k] + g;
    dbeta[k] = dbeta[k] + bsum;
}

// The same three kernels four columns at a time, for d a multiple of 4 (every layer norm of the
// models): vec4 loads and stores of x, γ, β or dy, y or dx, dγ and dβ. On lavapipe a per-lane
// vec4 load costs about as much as one float.
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> gamma4: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> beta_or_dy4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> y4: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> dgamma4: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> dbeta4: array<vec4<f32>>;

fn sum4(v: vec4<f32>) -> f32 {
    return v.x + v.y + v.z + v.w;
}

@compute @workgroup_size(64)
fn layer_norm_forward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let d4 = P.d / 4u;
    let base = r * d4;
    var acc = vec4<f32>(0.0);
    for (var k = 0u; k < d4; k++) { acc += x4[base + k]; }
    let m = sum4(acc) / f32(P.d);
    var vacc = vec4<f32>(0.0);
    for (var k = 0u; k < d4; k++) { let c = x4[base + k] - vec4<f32>(m); vacc += c * c; }
    let s = 1.0 / sqrt(sum4(vacc) / f32(P.d) + P.eps);
    for (var k = 0u; k < d4; k++) { y4[base + k] = (x4[base + k] - vec4<f32>(m)) * s * gamma4[k] + beta_or_dy4[k]; }
    mean[r] = m;
    rstd[r] = s;
}

@compute @workgroup_size(64)
fn layer_norm_backward_input4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let d4 = P.d / 4u;
    let base = r * d4;
    let m = vec4<f32>(mean[r]);
    let s = rstd[r];
    var a4 = vec4<f32>(0.0);
    var b4 = vec4<f32>(0.0);
    for (var k = 0u; k < d4; k++) {
        let dxh = beta_or_dy4[base + k] * gamma4[k];
        a4 += dxh;
        b4 += dxh * (x4[base + k] - m) * s;
    }
    let a = sum4(a4) / f32(P.d);
    let b = sum4(b4) / f32(P.d);
    for (var k = 0u; k < d4; k++) {
        let xh = (x4[base + k] - m) * s;
        y4[base + k] = s * (beta_or_dy4[base + k] * gamma4[k] - vec4<f32>(a) - xh * b);
    }
}

@compute @workgroup_size(8)
fn layer_norm_backward_params4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let k = linear_index(wg, nwg, lid, PARAMS_WG);
    let d4 = P.d / 4u;
    if (k >= d4) { return; }
    var g = vec4<f32>(0.0);
    var bsum = vec4<f32>(0.0);
    for (var r = 0u; r < P.rows; r++) {
        let dyv = beta_or_dy4[r * d4 + k];
        g += dyv * (x4[r * d4 + k] - vec4<f32>(mean[r])) * rstd[r];
        bsum += dyv;
    }
    dgamma4[k] = dgamma4[k] + g;
    dbeta4[k] = dbeta4[k] + bsum;
}

// layer_norm_forward4 of x = a + r (a residual into its norm), which it also stores: one pass
// fewer than an add followed by the norm. Four columns at a time, d a multiple of 4.
@group(0) @binding(9) var<storage, read> residual4: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> sum4_out: array<vec4<f32>>;

@compute @workgroup_size(64)
fn add_layer_norm_forward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.rows) { return; }
    let d4 = P.d / 4u;
    let base = r * d4;
    var acc = vec4<f32>(0.0);
    for (var k = 0u; k < d4; k++) {
        let v = x4[base + k] + residual4[base + k];
        sum4_out[base + k] = v;
        acc += v;
    }
    let m = sum4(acc) / f32(P.d);
    var vacc = vec4<f32>(0.0);
    for (var k = 0u; k < d4; k++) { let c = sum4_out[base + k] - vec4<f32>(m); vacc += c * c; }
    let s = 1.0 / sqrt(sum4(vacc) / f32(P.d) + P.eps);
    for (var k = 0u; k < d4; k++) { y4[base + k] = (sum4_out[base + k] - vec4<f32>(m)) * s * gamma4[k] + beta_or_dy4[k]; }
    mean[r] = m;
    rstd[r] = s;
}
