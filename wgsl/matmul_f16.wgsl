enable f16;
// C = op(A)·op(B) (+ bias) (+ C), batched, with A and B stored in f16 and every product summed
// in f32: half the bytes of the operands for a rounding of each operand to 11 significant bits
// (a relative error of at most 2^-11 per element, about 5e-4). Only built where the adapter has
// SHADER_F16, and only run where GpuOptions asks for f16 matmuls (GPU_STYLE_F16=matmul); f32
// (wgsl/matmul.wgsl) stays the reference. The same Params, strides and flags as matmul.wgsl,
// whose 4×4 register blocks this mirrors; `to_f16` writes the f16 copies.
// No backward entry point, as for matmul.wgsl: a matmul's gradients are matmuls (dA = dC·op(B)ᵀ,
// dB = op(A)ᵀ·dC, summed into the gradient with the accumulate flag), which the launcher records
// through this same kernel with transposed strides (tests/ops/matmul.rs covers every transpose
// and the accumulate path). Training refuses it (`gpu-style train`): f16 gradients want f32
// master weights and loss scaling, which are not built.
// Launcher: src/backend/gpu/ops/matmul.rs. Reference: src/backend/cpu/matmul.rs.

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
    batch: u32, // to_f16: the element count is m
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> a: array<f16>;
@group(0) @binding(2) var<storage, read> b: array<f16>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> c: array<f32>;
// to_f16's source and destination
@group(0) @binding(5) var<storage, read> source: array<f32>;
@group(0) @binding(6) var<storage, read_write> packed: array<f16>;

const TM: u32 = 4u;
const TN: u32 = 4u;
const WG: u32 = 64u;

// packed[i] = f16(source[i]) for i < P.m (values beyond f16's ±65504 become ±inf)
@compute @workgroup_size(64)
fn to_f16(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    for (var i = linear_index(wg, nwg, lid, WG); i < P.m; i += index_stride(nwg, WG)) {
        packed[i] = f16(source[i]);
    }
}

@compute @workgroup_size(8, 8, 1)
fn matmul_f16(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row0 = gid.y * TM;
    let col0 = gid.x * TN;
    if (row0 >= P.m || col0 >= P.n) { return; }
    let sum_batch = (P.flags & 4u) != 0u;
    let batches = select(1u, P.batch, sum_batch);

    var rows: array<u32, 4>;
    var cols: array<u32, 4>;
    for (var i = 0u; i < TM; i++) { rows[i] = min(row0 + i, P.m - 1u); }
    for (var j = 0u; j < TN; j++) { cols[j] = min(col0 + j, P.n - 1u); }

    var acc: array<vec4<f32>, 4>;
    for (var bz = 0u; bz < batches; bz++) {
        let bi = select(gid.z, bz, sum_batch);
        let a_base = bi * P.a_batch_stride;
        let b_base = bi * P.b_batch_stride;
        for (var p = 0u; p < P.k; p++) {
            let bk = b_base + p * P.b_row_stride;
            let bv = vec4<f32>(
                f32(b[bk + cols[0] * P.b_col_stride]),
                f32(b[bk + cols[1] * P.b_col_stride]),
                f32(b[bk + cols[2] * P.b_col_stride]),
                f32(b[bk + cols[3] * P.b_col_stride]));
            let ak = a_base + p * P.a_col_stride;
            for (var i = 0u; i < TM; i++) {
                acc[i] += f32(a[ak + rows[i] * P.a_row_stride]) * bv;
            }
        }
    }

    let c_base = select(gid.z, 0u, sum_batch) * P.c_batch_stride;
    for (var i = 0u; i < TM; i++) {
        let r = row0 + i;
        if (r >= P.m) { break; }
        for (var j = 0u; j < TN; j++) {
            let col = col0 + j;
            if (col >= P.n) { break; }
            let idx = c_base + r * P.n + col;
            var v = acc[i][j];
            if ((P.flags & 1u) != 0u) { v += bias[select(col, r, (P.flags & 8u) != 0u)]; }
            if ((P.flags & 2u) != 0u) { v += c[idx]; }
            c[idx] = v;
        }
    }
}
