// Matmul with workgroup-memory tiles, the variant for discrete GPUs: C = op(A)·op(B) (+ bias)
// (+ C), batched, any sizes and transposes (the same strides and flags as matmul.wgsl).
// Backward: dA and dB are this same kernel with other transposes (dX = dY·W, dW = dYᵀ·X;
// see src/nn/linear.rs), so there is no separate backward entry point.
// Launcher: src/backend/gpu/ops/matmul.rs. Reference: src/backend/cpu/matmul.rs.
//
// A workgroup of 16×16 invocations computes a 64×64 tile of C, each invocation 4×4 outputs in
// registers. K is walked in steps of 16: the workgroup stages a 64×16 slab of op(A) and a 16×64
// slab of op(B) in workgroup memory (each invocation loads 4 of each), then every invocation
// reads its rows and columns from there. On GPUs this turns 64 global loads per output into 2;
// on CPU-type adapters the barriers cost more than that saves.

struct Params {
    m: u32,
    n: u32,
    k: u32,
    flags: u32, // 1: add bias, 2: add into C, 4: sum all batch items into one C, 8: bias by row
    a_row_stride: u32,
    a_col_stride: u32,
    b_row_stride: u32,
    b_col_stride: u32,
    a_batch_stride: u32,
    b_batch_stride: u32,
    c_batch_stride: u32,
    batch: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> c: array<f32>;

const TILE: u32 = 64u;
const KSTEP: u32 = 16u;

var<workgroup> slab_a: array<f32, 1024>; // [KSTEP][TILE]: slab_a[p * 64 + i] = op(A)(row0 + i, k0 + p)
var<workgroup> slab_b: array<f32, 1024>; // [KSTEP][TILE]: slab_b[p * 64 + j] = op(B)(k0 + p, col0 + j)

@compute @workgroup_size(16, 16, 1)
fn matmul_tiled(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let row0 = wg.y * TILE;
    let col0 = wg.x * TILE;
    let sum_batch = (P.flags & 4u) != 0u;
    let batches = select(1u, P.batch, sum_batch);
    var acc: array<vec4<f32>, 4>;
    for (var bz = 0u; bz < batches; bz++) {
        let bi = select(wg.z, bz, sum_batch);
        let a_base = bi * P.a_batch_stride;
        let b_base = bi * P.b_batch_stride;
        for (var k0 = 0u; k0 < P.k; k0 += KSTEP) {
            // 256 invocations stage 1024 values of each slab, 4 each; out-of-range reads are 0
            for (var e = 0u; e < 4u; e++) {
                let idx = li * 4u + e;
                let p = idx / TILE;
                let x = idx % TILE;
                let kk = k0 + p;
                let r = row0 + x;
                let cc = col0 + x;
                var va = 0.0;
                if (r < P.m && kk < P.k) { va = a[a_base + r * P.a_row_stride + kk * P.a_col_stride]; }
                slab_a[idx] = va;
                var vb = 0.0;
                if (cc < P.n && kk < P.k) { vb = b[b_base + kk * P.b_row_stride + cc * P.b_col_stride]; }
                slab_b[idx] = vb;
            }
            workgroupBarrier();
            for (var p = 0u; p < KSTEP; p++) {
                let av = vec4<f32>(slab_a[p * TILE + lid.y * 4u], slab_a[p * TILE + lid.y * 4u + 1u], slab_a[p * TILE + lid.y * 4u + 2u], slab_a[p * TILE + lid.y * 4u + 3u]);
                let bv = vec4<f32>(slab_b[p * TILE + lid.x * 4u], slab_b[p * TILE + lid.x * 4u + 1u], slab_b[p * TILE + lid.x * 4u + 2u], slab_b[p * TILE + lid.x * 4u + 3u]);
                for (var i = 0u; i < 4u; i++) { acc[i] += av[i] * bv; }
            }
            workgroupBarrier();
        }
    }
    let c_base = select(wg.z, 0u, sum_batch) * P.c_batch_stride;
    for (var i = 0u; i < 4u; i++) {
        let r = row0 + lid.y * 4u + i;
        if (r >= P.m) { break; }
        for (var j = 0u; j < 4u; j++) {
            let col = col0 + lid.x * 4u + j;
            if (col >= P.n) { break; }
            let idx = c_base + r * P.n + col;
            var v = acc[i][j];
            if ((P.flags & 1u) != 0u) { v += bias[select(col, r, (P.flags & 8u) != 0u)]; }
            if ((P.flags & 2u) != 0u) { v += c[idx]; }
            c[idx] = v;
        }
    }
}
