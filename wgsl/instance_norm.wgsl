// Instance norm over time and AdaIN, forward and backward side by side.
// Launcher: src/backend/gpu/ops/instance_norm.rs. Reference: src/backend/cpu/norm.rs.
// x is [B, T, C]; each (b, c) is normalised over its T frames (non-affine), then AdaIN applies
// the style's per-item scale and shift: y = x̂·(1 + γ[b, c]) + β[b, c]. One invocation per
// (b, c) for the statistics and dx; one per element for AdaIN's forward and dx̂.

const WG: u32 = 64u;

struct InstanceParams {
    batch: u32,
    frames: u32,
    channels: u32,
    eps: f32,
}

@group(0) @binding(0) var<uniform> Q: InstanceParams;
@group(0) @binding(1) var<storage, read> in_a: array<f32>;          // x, or x̂
@group(0) @binding(2) var<storage, read> in_b: array<f32>;          // dy, or γ
@group(0) @binding(3) var<storage, read> in_c: array<f32>;          // β, or dy
@group(0) @binding(4) var<storage, read_write> out_a: array<f32>;   // x̂ / y / dx
@group(0) @binding(5) var<storage, read_write> stat_mean: array<f32>; // mean, or dγ
@group(0) @binding(6) var<storage, read_write> stat_rstd: array<f32>; // rstd, or dβ

@compute @workgroup_size(64)
fn instance_norm_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let bc = linear_index(wg, nwg, lid, WG);
    if (bc >= Q.batch * Q.channels) { return; }
    let b = bc / Q.channels;
    let c = bc % Q.channels;
    let base = b * Q.frames * Q.channels + c;
    var m = 0.0;
    for (var f = 0u; f < Q.frames; f++) { m += in_a[base + f * Q.channels]; }
    m /= f32(Q.frames);
    var v = 0.0;
    for (var f = 0u; f < Q.frames; f++) { let d = in_a[base + f * Q.channels] - m; v += d * d; }
    let s = 1.0 / sqrt(v / f32(Q.frames) + Q.eps);
    for (var f = 0u; f < Q.frames; f++) { out_a[base + f * Q.channels] = (in_a[base + f * Q.channels] - m) * s; }
    stat_mean[bc] = m;
    stat_rstd[bc] = s;
}

// dx = rstd·(dy − mean(dy) − x̂·mean(dy·x̂)), means over the T frames of (b, c)
@compute @workgroup_size(64)
fn instance_norm_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let bc = linear_index(wg, nwg, lid, WG);
    if (bc >= Q.batch * Q.channels) { return; }
    let b = bc / Q.channels;
    let c = bc % Q.channels;
    let base = b * Q.frames * Q.channels + c;
    let m = stat_mean[bc];
    let s = stat_rstd[bc];
    var a = 0.0;
    var g = 0.0;
    for (var f = 0u; f < Q.frames; f++) {
        let i = base + f * Q.channels;
        a += in_b[i];
        g += in_b[i] * (in_a[i] - m) * s;
    }
    a /= f32(Q.frames);
    g /= f32(Q.frames);
    for (var f = 0u; f < Q.frames; f++) {
        let i = base + f * Q.channels;
        out_a[i] = s * (in_b[i] - a - (in_a[i] - m) * s * g);
    }
}

// y = x̂·(1 + γ) + β
@compute @workgroup_size(64)
fn adain_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let n = Q.batch * Q.frames * Q.channels;
    for (var e = linear_index(wg, nwg, lid, WG); e < n; e += index_stride(nwg, WG)) {
        let bc = (e / (Q.frames * Q.channels)) * Q.channels + e % Q.channels;
        out_a[e] = in_a[e] * (1.0 + in_b[bc]) + in_c[bc];
    }
}

// dx̂ = dy·(1 + γ); dγ = Σ_t dy·x̂ and dβ = Σ_t dy, one invocation per (b, c)
@compute @workgroup_size(64)
fn adain_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let bc = linear_index(wg, nwg, lid, WG);
    if (bc >= Q.batch * Q.channels) { return; }
    let b = bc / Q.channels;
    let c = bc % Q.channels;
    let base = b * Q.frames * Q.channels + c;
    let scale = 1.0 + in_b[bc];
    var dg = 0.0;
    var db = 0.0;
    for (var f = 0u; f < Q.frames; f++) {
        let i = base + f * Q.channels;
        let d = in_c[i];
        out_a[i] = d * scale;
        dg += d * in_a[i];
        db += d;
    }
    stat_mean[bc] = dg;
    stat_rstd[bc] = db;
}
