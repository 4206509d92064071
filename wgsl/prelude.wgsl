// Prepended to every kernel file by src/backend/gpu/pipelines.rs (and by the naga validation
// test), so each family file can use these helpers: index helpers, and the pointwise
// activations with their derivatives.

// Linear invocation index for 1-D work spread over a 2-D grid of workgroups: one grid dimension
// holds at most 65535 workgroups, so large tensors wrap into y.
fn linear_index(wg: vec3<u32>, nwg: vec3<u32>, lid: u32, size: u32) -> u32 {
    return (wg.y * nwg.x + wg.x) * size + lid;
}

// Grid-stride iteration for 1-D kernels: invocation g handles g, g + S, g + 2S, … where S is the
// number of invocations launched. Launchers cap the grid (see gpu::grid_1d): on CPU-type
// adapters each workgroup costs about a microsecond and a half of scheduling, so a few hundred
// workgroups that loop beat tens of thousands that don't.
fn index_stride(nwg: vec3<u32>, size: u32) -> u32 {
    return nwg.x * nwg.y * size;
}

// ⌊n / d⌋ from n and 1/d, and 0 where 1/d is 0, with no division: lavapipe divides lane by lane.
// Exact for n < 2^21 (the launchers' sizes: textures are at most 16,384 texels a side).
fn quotient(n: u32, inv_d: f32) -> u32 {
    return u32((f32(n) + 0.5) * inv_d);
}

// Pointwise activations and their derivatives, four values at a time, by id (`act`: 0 ReLU,
// 1 LeakyReLU with `slope`, 2 GELU (erf form), 3 HardSigmoid; `Activation::kernel_id` in
// src/backend/ops/activation.rs). Used by wgsl/activation.wgsl and by the texture matmul's
// epilogue, which applies one as it stores a linear layer's output. Callers pass an override
// constant as `act`, so each pipeline keeps only its own branch. Reference:
// src/backend/cpu/activation.rs.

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

fn activation_value(act: u32, slope: f32, v: vec4<f32>) -> vec4<f32> {
    if (act == 0u) { return max(v, vec4<f32>(0.0)); }
    if (act == 1u) { return select(slope * v, v, v > vec4<f32>(0.0)); }
    if (act == 2u) { return v * 0.5 * (1.0 + erf_approx4(v * 0.70710678)); }
    return clamp(v + 3.0, vec4<f32>(0.0), vec4<f32>(6.0)) / 6.0;
}

fn activation_derivative(act: u32, slope: f32, v: vec4<f32>) -> vec4<f32> {
    if (act == 0u) { return select(vec4<f32>(0.0), vec4<f32>(1.0), v > vec4<f32>(0.0)); }
    if (act == 1u) { return select(vec4<f32>(slope), vec4<f32>(1.0), v > vec4<f32>(0.0)); }
    if (act == 2u) {
        let cdf = 0.5 * (1.0 + erf_approx4(v * 0.70710678));
        let pdf = exp(-0.5 * v * v) * 0.3989423;
        return cdf + v * pdf;
    }
    return select(vec4<f32>(0.0), vec4<f32>(1.0 / 6.0), v > vec4<f32>(-3.0) & v < vec4<f32>(3.0));
}
