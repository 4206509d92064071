// Loss terms and gradients. The per-element terms are summed by reduce.wgsl (scaled by 1/n), so a
// loss is two dispatches and stays on the device. Launcher: src/backend/gpu/ops/loss.rs.
// Reference: src/backend/cpu/loss.rs.

struct Params {
    n: u32,
    s: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> pred: array<f32>;
@group(0) @binding(2) var<storage, read> truth: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

const WG: u32 = 64u;

@compute @workgroup_size(64)
fn mse_terms(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        let d = pred[i] - truth[i];
        out[i] = d * d;
    }
}

// dL/dpred of weight·mean((p − t)²), with s = 2·weight / n
@compute @workgroup_size(64)
fn mse_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out[i] = P.s * (pred[i] - truth[i]);
    }
}

// −t·log p − (1 − t)·log(1 − p), logs clamped at −100 (PyTorch's BCELoss)
@compute @workgroup_size(64)
fn bce_terms(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        let p = pred[i];
        let t = truth[i];
        out[i] = -(t * max(log(p), -100.0) + (1.0 - t) * max(log(1.0 - p), -100.0));
    }
}

// dL/dpred of weight·mean(BCE), with s = weight / n; denominator floored at 1e-12 as PyTorch
@compute @workgroup_size(64)
fn bce_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        let p = pred[i];
        out[i] = P.s * (p - truth[i]) / max(p * (1.0 - p), 1e-12);
    }
}

// mean(|p − t|) terms and gradient (s = weight / n; sign(0) = 0 as PyTorch)
@compute @workgroup_size(64)
fn l1_terms(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out[i] = abs(pred[i] - truth[i]);
    }
}

@compute @workgroup_size(64)
fn l1_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out[i] = P.s * sign(pred[i] - truth[i]);
    }
}

// SmoothL1 with β = 1: 0.5·d² where |d| < 1, else |d| − 0.5; gradient clamp(d, −1, 1)
@compute @workgroup_size(64)
fn smooth_l1_terms(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        let d = abs(pred[i] - truth[i]);
        out[i] = select(d - 0.5, 0.5 * d * d, d < 1.0);
    }
}

@compute @workgroup_size(64)
fn smooth_l1_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out[i] = P.s * clamp(pred[i] - truth[i], -1.0, 1.0);
    }
}

// KL(N(μ, σ²) ‖ N(0, I)) terms with μ in pred and logσ² in truth: −½(1 + lv − μ² − e^lv)
@compute @workgroup_size(64)
fn kl_normal_terms(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        let m = pred[i];
        let lv = truth[i];
        out[i] = -0.5 * (1.0 + lv - m * m - exp(lv));
    }
}

// its gradient: out = dμ = s·μ, out2 = dlogσ² = s·½(e^lv − 1)
@group(0) @binding(4) var<storage, read_write> out2: array<f32>;

@compute @workgroup_size(64)
fn kl_normal_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out[i] = P.s * pred[i];
        out2[i] = P.s * 0.5 * (exp(truth[i]) - 1.0);
    }
}
