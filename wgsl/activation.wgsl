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

// The activations themselves (erf_approx, activation_value, activation_derivative) are in
// wgsl/prelude.wgsl, shared with the texture matmul's fused epilogue.
fn act_value(v: vec4<f32>) -> vec4<f32> {
    return activation_value(ACT, P.slope, v);
}

fn act_derivative(v: vec4<f32>) -> vec4<f32> {
    return activation_derivative(ACT, P.slope, v);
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
