// Reductions, their backward (broadcast), and the global-norm gradient clip, which is a reduction
// followed by a rescale. Launcher: src/backend/gpu/ops/reduce.rs and ops/optim.rs.
// Reference: src/backend/cpu/reduce.rs. Sums are deterministic: fixed chunks, fixed order.

struct Params {
    outer: u32,
    mid: u32,
    inner: u32,
    flags: u32, // 1: add into y, 2: square each element first
    n: u32,
    chunk: u32,
    s: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;

const WG: u32 = 64u;

fn term(v: f32) -> f32 {
    return select(v, v * v, (P.flags & 2u) != 0u);
}

fn term4(v: vec4<f32>) -> vec4<f32> {
    return select(v, v * v, vec4<bool>((P.flags & 2u) != 0u));
}

// y[m] (+)= s · Σ_{o,i} x[o, m, i] for x viewed as [outer, mid, inner]
@compute @workgroup_size(64)
fn sum_outer_inner(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let m = linear_index(wg, nwg, lid, WG);
    if (m >= P.mid) { return; }
    var acc = 0.0;
    for (var o = 0u; o < P.outer; o++) {
        let base = (o * P.mid + m) * P.inner;
        for (var i = 0u; i < P.inner; i++) { acc += term(x[base + i]); }
    }
    acc *= P.s;
    if ((P.flags & 1u) != 0u) { acc += y[m]; }
    y[m] = acc;
}

// First pass of a sum over the outer and inner axes with few columns (a bias gradient over rows,
// or over batch and time), where one invocation per column would leave the work to one or two
// workgroups, that is one or two threads of a CPU-type adapter: y[c·mid + m] = Σ x[o, m, i]
// over the rows o of chunk c (P.chunk rows each) and every i. The launcher then sums the chunks
// with sum_outer_inner. P.n holds the number of chunks.
@compute @workgroup_size(64)
fn sum_rows_partials(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let g = linear_index(wg, nwg, lid, WG);
    if (g >= P.n * P.mid) { return; }
    let m = g % P.mid;
    let c = g / P.mid;
    let end = min((c + 1u) * P.chunk, P.outer);
    var acc = 0.0;
    for (var o = c * P.chunk; o < end; o++) {
        let base = (o * P.mid + m) * P.inner;
        for (var i = 0u; i < P.inner; i++) { acc += term(x[base + i]); }
    }
    y[g] = acc;
}

// sum_rows_partials four columns at a time, where inner = 1 and mid is a multiple of 4 (the
// models' bias gradients): vec4 loads along the row, a quarter of the per-lane loads, which are
// what a column sum costs on lavapipe. P.n holds the number of chunks.
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> y4: array<vec4<f32>>;

@compute @workgroup_size(64)
fn sum_rows_partials4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let g = linear_index(wg, nwg, lid, WG);
    let mid4 = P.mid / 4u;
    if (g >= P.n * mid4) { return; }
    let m4 = g % mid4;
    let c = g / mid4;
    let end = min((c + 1u) * P.chunk, P.outer);
    var acc = vec4<f32>(0.0);
    for (var o = c * P.chunk; o < end; o++) {
        acc += term4(x4[o * mid4 + m4]);
    }
    y4[g] = acc;
}

// First pass of a full sum: y[g] = Σ x[g·chunk .. min((g+1)·chunk, n)] for g < outer
@compute @workgroup_size(64)
fn sum_partials(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let g = linear_index(wg, nwg, lid, WG);
    if (g >= P.outer) { return; }
    let start = g * P.chunk;
    let end = min(start + P.chunk, P.n);
    var acc = 0.0;
    for (var i = start; i < end; i++) { acc += term(x[i]); }
    y[g] = acc;
}

// Backward of sum and mean: y[i] = s · x[0] (x is dL/d(sum))
@compute @workgroup_size(64)
fn broadcast_scalar(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = P.s * x[0];
    }
}

// From the summed squares in x[0]: y = (norm, min(1, max_norm / (norm + 1e-6))), max_norm = s
@compute @workgroup_size(1)
fn clip_coefficient() {
    let norm = sqrt(x[0]);
    y[0] = norm;
    y[1] = min(1.0, P.s / (norm + 1e-6));
}

// Gradient clipping's rescale: y[i] *= x[1] (the coefficient above)
@compute @workgroup_size(64)
fn scale_by_coefficient(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.n; i += index_stride(nwg, WG)) {
        y[i] = y[i] * x[1];
    }
}
