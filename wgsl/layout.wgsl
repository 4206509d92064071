// Layout ops. swap01 exchanges the two leading axes of [A, B, C] → [B, A, C]; it is its own
// backward (apply it again with A and B exchanged). concat/slice along the last dimension are
// each other's backward; add_broadcast's backward is a reduction (reduce.wgsl).
// Launcher: src/backend/gpu/ops/layout.rs and ops/conv1d.rs. Reference: src/backend/cpu/layout.rs.

// swap01 reads a, b, c; copy_columns reads all six
struct Params {
    a: u32,
    b: u32,
    c: u32,
    d: u32,
    e: u32,
    f: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> y4: array<vec4<f32>>;

const WG: u32 = 64u;

// y[j, i, k] = x[i, j, k] for x of shape [a, b, c]. One invocation per (i, j) row of c
// elements: integer division per element costs more than the copy on CPU-type adapters.
@compute @workgroup_size(64)
fn swap01(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.a * P.b) { return; }
    let j = idx % P.b;
    let i = idx / P.b;
    let src = (i * P.b + j) * P.c;
    let dst = (j * P.a + i) * P.c;
    for (var k = 0u; k < P.c; k++) { y[dst + k] = x[src + k]; }
}

// Row-wise copies for concat and slice: y[r, f + k] = x[r, e + k] for k < d, for rows r < a,
// with x rows b wide and y rows c wide.
@compute @workgroup_size(64)
fn copy_columns(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let r = linear_index(wg, nwg, lid, WG);
    if (r >= P.a) { return; }
    for (var k = 0u; k < P.d; k++) {
        y[r * P.c + P.f + k] = x[r * P.b + P.e + k];
    }
}

// [a, b, c, d] → [a, c, b, d] (split or merge attention heads); its own backward. One invocation
// per (i, j, k) row of d elements.
@compute @workgroup_size(64)
fn swap_axes12(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.a * P.b * P.c) { return; }
    let k = idx % P.c;
    let j = (idx / P.c) % P.b;
    let i = idx / (P.c * P.b);
    let src = ((i * P.b + j) * P.c + k) * P.d;
    let dst = ((i * P.c + k) * P.b + j) * P.d;
    for (var e = 0u; e < P.d; e++) { y[dst + e] = x[src + e]; }
}

// swap_axes12 with d = 1 (a batch of transposes, [a, b, c] → [a, c, b]: the graph convs' frames ↔
// channels) for b and c multiples of 4: one invocation per 4×4 block, four vec4 loads, a
// transpose in registers and four vec4 stores, where the row kernel above moves one float per
// invocation and pays its index arithmetic for each.
@compute @workgroup_size(64)
fn swap_axes12_blocks4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let b4 = P.b / 4u;
    let c4 = P.c / 4u;
    let idx = linear_index(wg, nwg, lid, WG);
    if (idx >= P.a * b4 * c4) { return; }
    let k4 = idx % c4;
    let j4 = (idx / c4) % b4;
    let i = idx / (c4 * b4);
    // column r of m: x[i, 4·j4 + r, 4·k4 .. 4·k4 + 3]
    let src = (i * P.b + 4u * j4) * c4 + k4;
    let m = transpose(mat4x4<f32>(x4[src], x4[src + c4], x4[src + 2u * c4], x4[src + 3u * c4]));
    // column q of m now: x[i, 4·j4 .. 4·j4 + 3, 4·k4 + q], which is y[i, 4·k4 + q, 4·j4 ..]
    let dst = (i * P.c + 4u * k4) * b4 + j4;
    y4[dst] = m[0];
    y4[dst + b4] = m[1];
    y4[dst + 2u * b4] = m[2];
    y4[dst + 3u * b4] = m[3];
}
