// Mixing over skeleton-graph nodes (the node half of a graph convolution; with one slice, body-
// part pooling and unpooling), forward and backward side by side.
// Launcher: src/backend/gpu/ops/graph.rs. Reference: src/backend/cpu/graph.rs.
// x is [R, N_in, K·C], A and M are [K, N_out, N_in], y is [R, N_out, C]:
//   y[r, i, c] = Σ_k Σ_j A[k, i, j]·M[k, i, j]·x[r, j, k·C + c].
// Every kernel is one invocation per output element with plain loops: the graphs are small
// (tens of nodes), so there is nothing worth staging in workgroup memory. No atomics.

struct Params {
    rows: u32,
    slices: u32,
    nodes_out: u32,
    nodes_in: u32,
    channels: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> adjacency: array<f32>;
@group(0) @binding(3) var<storage, read> importance: array<f32>;
@group(0) @binding(4) var<storage, read> dy: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>; // y, dx, or dM (accumulated)

const WG: u32 = 64u;

fn edge(k: u32, i: u32, j: u32) -> u32 {
    return (k * P.nodes_out + i) * P.nodes_in + j;
}

@compute @workgroup_size(64)
fn graph_mix_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let n = P.rows * P.nodes_out * P.channels;
    let kc = P.slices * P.channels;
    for (var e = linear_index(wg, nwg, lid, WG); e < n; e += index_stride(nwg, WG)) {
        let c = e % P.channels;
        let i = (e / P.channels) % P.nodes_out;
        let r = e / (P.channels * P.nodes_out);
        var acc = 0.0;
        for (var k = 0u; k < P.slices; k++) {
            for (var j = 0u; j < P.nodes_in; j++) {
                // skeleton graphs are sparse (a handful of neighbours per slice) and the lanes of
                // a workgroup share i, so skipping absent edges is a uniform branch
                let a = adjacency[edge(k, i, j)];
                if (a == 0.0) { continue; }
                acc += a * importance[edge(k, i, j)] * x[(r * P.nodes_in + j) * kc + k * P.channels + c];
            }
        }
        out[e] = acc;
    }
}

// dx[r, j, k·C + c] = Σ_i A·M[k, i, j]·dy[r, i, c]
@compute @workgroup_size(64)
fn graph_mix_backward_input(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let kc = P.slices * P.channels;
    let n = P.rows * P.nodes_in * kc;
    for (var e = linear_index(wg, nwg, lid, WG); e < n; e += index_stride(nwg, WG)) {
        let c = e % P.channels;
        let k = (e / P.channels) % P.slices;
        let j = (e / kc) % P.nodes_in;
        let r = e / (kc * P.nodes_in);
        var acc = 0.0;
        for (var i = 0u; i < P.nodes_out; i++) {
            let a = adjacency[edge(k, i, j)];
            if (a == 0.0) { continue; }
            acc += a * importance[edge(k, i, j)] * dy[(r * P.nodes_out + i) * P.channels + c];
        }
        out[e] = acc;
    }
}

// The same two kernels four channels at a time, for C a multiple of 4 (every graph conv of the
// models): one vec4 load of x or dy per edge instead of four scalar ones, and a quarter of the
// index arithmetic. On lavapipe a load whose address differs across lanes costs about as much
// for a vec4 as for one float, and so do the adjacency and importance loads, now shared by four
// channels.
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> dy4: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> out4: array<vec4<f32>>;

@compute @workgroup_size(64)
fn graph_mix_forward4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let c4n = P.channels / 4u;
    let n = P.rows * P.nodes_out * c4n;
    let kc4 = P.slices * c4n;
    for (var e = linear_index(wg, nwg, lid, WG); e < n; e += index_stride(nwg, WG)) {
        let c4 = e % c4n;
        let i = (e / c4n) % P.nodes_out;
        let r = e / (c4n * P.nodes_out);
        var acc = vec4<f32>(0.0);
        for (var k = 0u; k < P.slices; k++) {
            for (var j = 0u; j < P.nodes_in; j++) {
                let a = adjacency[edge(k, i, j)];
                if (a == 0.0) { continue; }
                acc += a * importance[edge(k, i, j)] * x4[(r * P.nodes_in + j) * kc4 + k * c4n + c4];
            }
        }
        out4[e] = acc;
    }
}

@compute @workgroup_size(64)
fn graph_mix_backward_input4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let c4n = P.channels / 4u;
    let kc4 = P.slices * c4n;
    let n = P.rows * P.nodes_in * kc4;
    for (var e = linear_index(wg, nwg, lid, WG); e < n; e += index_stride(nwg, WG)) {
        let c4 = e % c4n;
        let k = (e / c4n) % P.slices;
        let j = (e / kc4) % P.nodes_in;
        let r = e / (kc4 * P.nodes_in);
        var acc = vec4<f32>(0.0);
        for (var i = 0u; i < P.nodes_out; i++) {
            let a = adjacency[edge(k, i, j)];
            if (a == 0.0) { continue; }
            acc += a * importance[edge(k, i, j)] * dy4[(r * P.nodes_out + i) * c4n + c4];
        }
        out4[e] = acc;
    }
}

// dM[k, i, j] += A[k, i, j]·Σ_r Σ_c dy[r, i, c]·x[r, j, k·C + c], in two passes so that the
// sum over rows (thousands: batch × frames) runs in parallel. Pass 1: one invocation per
// (edge, chunk of ROW_CHUNK rows), chunks fastest so that the lanes of an edge take its
// absent-edge branch together; partial sums into `out` as [edges, chunks]. Pass 2 (binding 4 is
// then the partial sums): one invocation per edge adds A·Σ_chunks into dM.
const ROW_CHUNK: u32 = 16u;

// Partial sum g of pass 1: edge e = (k, i, j) and its chunk's rows [start, end). present is
// false where g is past the last partial sum; absent edges get zero rows.
struct PartialSum {
    present: bool,
    k: u32,
    i: u32,
    j: u32,
    start: u32,
    end: u32,
}

fn partial_sum(g: u32) -> PartialSum {
    let chunks = (P.rows + ROW_CHUNK - 1u) / ROW_CHUNK;
    var ps = PartialSum(false, 0u, 0u, 0u, 0u, 0u);
    if (g >= P.slices * P.nodes_out * P.nodes_in * chunks) { return ps; }
    let chunk = g % chunks;
    let e = g / chunks;
    ps.present = true;
    ps.j = e % P.nodes_in;
    ps.i = (e / P.nodes_in) % P.nodes_out;
    ps.k = e / (P.nodes_in * P.nodes_out);
    ps.start = chunk * ROW_CHUNK;
    ps.end = select(ps.start, min(P.rows, (chunk + 1u) * ROW_CHUNK), adjacency[e] != 0.0);
    return ps;
}

@compute @workgroup_size(64)
fn graph_mix_backward_importance_partial(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let g = linear_index(wg, nwg, lid, WG);
    let ps = partial_sum(g);
    if (!ps.present) { return; }
    let kc = P.slices * P.channels;
    var acc = 0.0;
    for (var r = ps.start; r < ps.end; r++) {
        for (var c = 0u; c < P.channels; c++) {
            acc += dy[(r * P.nodes_out + ps.i) * P.channels + c] * x[(r * P.nodes_in + ps.j) * kc + ps.k * P.channels + c];
        }
    }
    out[g] = acc;
}

// The same partial sums for C a multiple of 4: dot products of vec4 loads.
@compute @workgroup_size(64)
fn graph_mix_backward_importance_partial4(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let g = linear_index(wg, nwg, lid, WG);
    let ps = partial_sum(g);
    if (!ps.present) { return; }
    let c4n = P.channels / 4u;
    let kc4 = P.slices * c4n;
    var acc = 0.0;
    for (var r = ps.start; r < ps.end; r++) {
        let dy_row = (r * P.nodes_out + ps.i) * c4n;
        let x_row = (r * P.nodes_in + ps.j) * kc4 + ps.k * c4n;
        for (var c4 = 0u; c4 < c4n; c4++) {
            acc += dot(dy4[dy_row + c4], x4[x_row + c4]);
        }
    }
    out[g] = acc;
}

@compute @workgroup_size(64)
fn graph_mix_backward_importance(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let e = linear_index(wg, nwg, lid, WG);
    if (e >= P.slices * P.nodes_out * P.nodes_in) { return; }
    let a = adjacency[e];
    if (a == 0.0) { return; }
    let chunks = (P.rows + ROW_CHUNK - 1u) / ROW_CHUNK;
    var acc = 0.0;
    for (var q = 0u; q < chunks; q++) {
        acc += dy[e * chunks + q];
    }
    out[e] = out[e] + a * acc;
}
