// Pointwise activations, selected by the ACT override constant (one pipeline per activation).
// Backward reads the forward's input x. Launcher: src/backend/gpu/ops/activation.rs.
// Reference: src/backend/cpu/activation.rs (activation_scalar).

override ACT: u32 = 0u; // 0 ReLU, 1 LeakyReLU, 2 GELU (erf form), 3 HardSigmoid

struct Params {
    n: u32,
    slope: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> dy: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
// The same buffers four floats at a time, for the *4 entry points (n a multiple of 4, bound by
// the launcher to n / 4 vec4s): lavapipe loads per lane, so one vec4 costs about what one float
// does.
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> dy4: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> out4: array<vec4<f32>>;

const WG: u32 = 64u;

// Abramowitz & Stegun 7.1.26, |error| < 1.5e-7; the CPU reference uses the same polynomial.
fn erf_approx(v: f32) -> f32 {
    let t = 1.0 / (1.0 + 0.3275911 * abs(v));
    let poly = ((((1.0614054 * t - 1.4531521) * t + 1.4214138) * t - 0.28449674) * t + 0.2548296) * t;
    let r = 1.0 - poly * exp(-v * v);
    return select(r, -r, v < 0.0);
}

fn erf_approx4(v: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(erf_approx(v.x), erf_approx(v.y), erf_approx(v.z), erf_approx(v.w));
}

// Four values at once; the scalar entry points use lane x.
fn act_value(v: vec4<f32>) -> vec4<f32> {
    if (ACT == 0u) { return max(v, vec4<f32>(0.0)); }
    if (ACT == 1u) { return select(P.slope * v, v, v > vec4<f32>(0.0)); }
    if (ACT == 2u) { return v * 0.5 * (1.0 + erf_approx4(v * 0.70710678)); }
    return clamp(v + 3.0, vec4<f32>(0.0), vec4<f32>(6.0)) / 6.0;
}

fn act_derivative(v: vec4<f32>) -> vec4<f32> {
    if (ACT == 0u) { return select(vec4<f32>(0.0), vec4<f32>(1.0), v > vec4<f32>(0.0)); }
    if (ACT == 1u) { return select(vec4<f32>(P.slope), vec4<f32>(1.0), v > vec4<f32>(0.0)); }
    if (ACT == 2u) {
        let cdf = 0.5 * (1.0 + erf_approx4(v * 0.70710678));
        let pdf = exp(-0.5 * v * v) * 0.3989423;
        return cdf + v * pdf;
    }
    return select(vec4<f32>(0.0), vec4<f32>(1.0 / 6.0), v > vec4<f32>(-3.0) & v < vec4<f32>(3.0));
}

@compute @workgroup_size(64)
fn activation_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out[i] = act_value(vec4<f32>(x[i])).x;
    }
}

@compute @workgroup_size(64)
fn activation_forward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out4[i] = act_value(x4[i]);
    }
}

// skip + act(x), skip bound in dy's place: a residual block's output in one pass
@compute @workgroup_size(64)
fn add_activation_forward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out4[i] = dy4[i] + act_value(x4[i]);
    }
}

@compute @workgroup_size(64)
fn activation_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out[i] = dy[i] * act_derivative(vec4<f32>(x[i])).x;
    }
}

@compute @workgroup_size(64)
fn activation_backward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        out4[i] = dy4[i] * act_derivative(x4[i]);
    }
}
