// The fast matmul for aligned shapes: C = op(A)·op(B) (+ bias) (+ C), batched, with every
// load and store a vec4. Launcher: src/backend/gpu/ops/matmul.rs (which falls back to
// matmul.wgsl when a size is not a multiple of 4). Reference: src/backend/cpu/matmul.rs.
//
// Each invocation computes a 4×16 block of C in 16 vec4 registers, stepping k by 4. Per step it
// loads a 4×4 block of op(A) and a 4×16 block of op(B) as vec4s along whichever dimension is
// contiguous in memory, and turns them the right way with 4×4 register transposes (TA, TB).
// No workgroup memory and no barriers: on CPU-type adapters (lavapipe) those cost more than they
// save. Requires K % 4 = 0, N % 4 = 0, and M % 4 = 0 when A is transposed.
// Backward: dA and dB are this same kernel with other transposes (dX = dY·W, dW = dYᵀ·X;
// see src/nn/linear.rs), so there is no separate backward entry point.

override TA: bool = false; // A stored [K, M] (else [M, K])
override TB: bool = false; // B stored [N, K] (else [K, N])

struct Params {
    m: u32,
    n: u32,
    k: u32,
    flags: u32, // 1: add bias, 2: add into C, 4: sum all batch items into one C, 8: bias by row, 16: tall blocks
    a_batch_stride4: u32, // in vec4s
    b_batch_stride4: u32,
    c_batch_stride4: u32,
    batch: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> a: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> c: array<vec4<f32>>;

const ROWS: u32 = 4u;  // rows of C per invocation
const COLS: u32 = 16u; // columns of C per invocation (4 vec4s)

// Workgroups of 64 invocations, each computing one 4 × 16 block of C. Normally they are 8 × 8
// blocks: 32 rows × 128 columns of C. For N ≤ 16 (flag 16, "tall") one invocation already spans
// every column, so 8 × 8 would leave 7 of every 8 lanes (consecutive x) idle: there they are
// 1 × 64 blocks, 256 rows × 16 columns. One entry point serves both, since each pipeline costs
// lavapipe seconds to compile at its first dispatch.
@compute @workgroup_size(8, 8, 1)
fn matmul_vec4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(local_invocation_index) lidx: u32) {
    // one call site: the block is inlined wherever it is called
    let tall = (P.flags & 16u) != 0u;
    let x = select(wid.x * 8u + lid.x, wid.x, tall);
    let y = select(wid.y * 8u + lid.y, wid.y * 64u + lidx, tall);
    matmul_block(vec3<u32>(x, y, wid.z));
}

// The 4 × 16 block of C at (gid.y · ROWS, gid.x · COLS) of batch item gid.z.
fn matmul_block(gid: vec3<u32>) {
    let row0 = gid.y * ROWS;
    let col0 = gid.x * COLS;
    if (row0 >= P.m || col0 >= P.n) { return; }
    let sum_batch = (P.flags & 4u) != 0u;
    let batches = select(1u, P.batch, sum_batch);
    let k4 = P.k / 4u;
    let m4 = P.m / 4u;
    let n4 = P.n / 4u;

    // Clamped indices: out-of-range rows and columns read valid memory and are not stored.
    var rows: array<u32, 4>;
    for (var i = 0u; i < 4u; i++) { rows[i] = min(row0 + i, P.m - 1u); }
    var colv: array<u32, 4>; // first column of each vec4 of columns
    for (var j = 0u; j < 4u; j++) { colv[j] = min(col0 + 4u * j, P.n - 4u); }

    var acc: array<vec4<f32>, 16>; // acc[i * 4 + j]: row i, columns colv[j] .. colv[j] + 3
    for (var bz = 0u; bz < batches; bz++) {
        let bi = select(gid.z, bz, sum_batch);
        let a_base = bi * P.a_batch_stride4;
        let b_base = bi * P.b_batch_stride4;
        for (var p4 = 0u; p4 < k4; p4++) {
            let p = p4 * 4u;
            // a_blk[i] = op(A)(row i, p .. p+3)
            var a_blk: array<vec4<f32>, 4>;
            if (TA) {
                // stored [K, M]: one vec4 holds 4 rows at one k (M % 4 = 0, so row0 ≤ M − 4)
                let r4 = row0 / 4u;
                let t = transpose(mat4x4<f32>(
                    a[a_base + (p + 0u) * m4 + r4],
                    a[a_base + (p + 1u) * m4 + r4],
                    a[a_base + (p + 2u) * m4 + r4],
                    a[a_base + (p + 3u) * m4 + r4]));
                for (var i = 0u; i < 4u; i++) { a_blk[i] = t[i]; }
            } else {
                for (var i = 0u; i < 4u; i++) { a_blk[i] = a[a_base + rows[i] * k4 + p4]; }
            }
            if (TB) {
                // stored [N, K]: one vec4 holds 4 k at one column; transpose 4 columns at a time
                for (var j = 0u; j < 4u; j++) {
                    let t = transpose(mat4x4<f32>(
                        b[b_base + (colv[j] + 0u) * k4 + p4],
                        b[b_base + (colv[j] + 1u) * k4 + p4],
                        b[b_base + (colv[j] + 2u) * k4 + p4],
                        b[b_base + (colv[j] + 3u) * k4 + p4]));
                    for (var kk = 0u; kk < 4u; kk++) {
                        for (var i = 0u; i < 4u; i++) { acc[i * 4u + j] += a_blk[i][kk] * t[kk]; }
                    }
                }
            } else {
                // stored [K, N]: one vec4 holds 4 columns at one k; keep one k's row live at a time
                for (var kk = 0u; kk < 4u; kk++) {
                    let brow = b_base + (p + kk) * n4;
                    for (var j = 0u; j < 4u; j++) {
                        let bv = b[brow + colv[j] / 4u];
                        for (var i = 0u; i < 4u; i++) { acc[i * 4u + j] += a_blk[i][kk] * bv; }
                    }
                }
            }
        }
    }

    let c_base = select(gid.z, 0u, sum_batch) * P.c_batch_stride4;
    // One store site in loops whose trip counts depend on M and N, so the compiler cannot
    // unroll them: lavapipe expands every storage access into a bounds-checked branch per lane,
    // and sixteen unrolled stores (with their bias and C reads) made up three quarters of this
    // kernel's LLVM IR and most of its 7 s first compile. Only the accumulator selection repeats.
    let rows_here = min(ROWS, P.m - row0);
    let vecs_here = min(COLS / 4u, (P.n - col0) / 4u);
    for (var i = 0u; i < rows_here; i++) {
        let r = row0 + i;
        for (var j = 0u; j < vecs_here; j++) {
            let col = col0 + 4u * j;
            let idx = c_base + r * n4 + col / 4u;
            var v = acc[0];
            switch i * 4u + j {
                case 1u: { v = acc[1]; }
                case 2u: { v = acc[2]; }
                case 3u: { v = acc[3]; }
                case 4u: { v = acc[4]; }
                case 5u: { v = acc[5]; }
                case 6u: { v = acc[6]; }
                case 7u: { v = acc[7]; }
                case 8u: { v = acc[8]; }
                case 9u: { v = acc[9]; }
                case 10u: { v = acc[10]; }
                case 11u: { v = acc[11]; }
                case 12u: { v = acc[12]; }
                case 13u: { v = acc[13]; }
                case 14u: { v = acc[14]; }
                case 15u: { v = acc[15]; }
                default: {}
            }
            if ((P.flags & 1u) != 0u) {
                if ((P.flags & 8u) != 0u) {
                    v += vec4<f32>(bias[r]);
                } else {
                    v += vec4<f32>(bias[col], bias[col + 1u], bias[col + 2u], bias[col + 3u]);
                }
            }
            if ((P.flags & 2u) != 0u) { v += c[idx]; }
            c[idx] = v;
        }
    }
}
