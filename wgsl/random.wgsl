// Seeded randomness on the device: dropout and the reparameterisation, forward and backward.
// Random numbers are a hash of (seed, element index), so backward regenerates them.
// Launcher: src/backend/gpu/ops/random.rs. Reference: src/backend/cpu/random.rs and
// src/backend/ops/random.rs (pcg_hash, uniform, normal).

struct Params {
    n: u32,
    seed: u32,
    p: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<storage, read_write> y2: array<f32>;

const WG: u32 = 64u;

fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn rand_uniform(i: u32) -> f32 {
    return f32(pcg_hash(i ^ pcg_hash(P.seed)) >> 8u) / 16777216.0;
}

fn rand_normal(i: u32) -> f32 {
    let u1 = max(rand_uniform(i * 2u), 1e-7);
    let u2 = rand_uniform(i * 2u + 1u);
    return sqrt(-2.0 * log(u1)) * cos(6.2831853 * u2);
}

// y = a·m/(1 − p), m = [uniform(i) ≥ p]; the backward is this kernel on dy
@compute @workgroup_size(64)
fn dropout(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = select(0.0, a[i] / (1.0 - P.p), rand_uniform(i) >= P.p);
    }
}

// z = μ + exp(½·logσ²)·ε with μ in a, logσ² in b
@compute @workgroup_size(64)
fn reparameterize(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = a[i] + exp(0.5 * b[i]) * rand_normal(i);
    }
}

// backward, with dz in a and logσ² in b: y = dμ = dz, y2 = dlogσ² = dz·ε·½·exp(½·logσ²)
@compute @workgroup_size(64)
fn reparameterize_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = a[i];
        y2[i] = a[i] * rand_normal(i) * 0.5 * exp(0.5 * b[i]);
    }
}
