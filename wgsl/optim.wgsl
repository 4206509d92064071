// AdamW with decoupled weight decay and bias correction, in place, one element per invocation.
// Launcher: src/backend/gpu/ops/optim.rs. Reference: src/backend/cpu/optim.rs.

struct Params {
    n: u32,
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    weight_decay: f32,
    bias_correction1: f32, // 1 − β1^t
    bias_correction2: f32, // 1 − β2^t
    grad_scale: f32,       // 1, or 1/S for the gradients of a loss scaled by S
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> grad: array<f32>;
@group(0) @binding(2) var<storage, read_write> param: array<f32>;
@group(0) @binding(3) var<storage, read_write> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> v: array<f32>;

const WG: u32 = 64u;

@compute @workgroup_size(64)
fn adamw_step(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        let g = grad[i] * P.grad_scale;
        var p = param[i] * (1.0 - P.lr * P.weight_decay);
        let mi = P.beta1 * m[i] + (1.0 - P.beta1) * g;
        let vi = P.beta2 * v[i] + (1.0 - P.beta2) * g * g;
        p -= (P.lr / P.bias_correction1) * mi / (sqrt(vi) / sqrt(P.bias_correction2) + P.eps);
        m[i] = mi;
        v[i] = vi;
        param[i] = p;
    }
}
