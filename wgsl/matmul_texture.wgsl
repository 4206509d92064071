// The matmul for CPU-type adapters (lavapipe): C = op(A)·op(B) (+ bias) (+ C), batched, with
// both operands read through textures. Launcher: src/backend/gpu/ops/matmul.rs. Reference:
// src/backend/cpu/matmul.rs.
//
// Why textures: lavapipe (Mesa 25.0) loads a storage-buffer element whose address differs across
// a subgroup's lanes one lane at a time, with a branch and a bounds check each, so the vec4
// kernel spends most of its time loading. A texel fetch goes through the texture unit's code,
// which fetches 8 lanes' texels at once. Measured at 1024³: about 19 GFLOP/s against 5.5 for
// wgsl/matmul_vec4.wgsl with sampled textures, 29.5 with the storage-texture reads and
// multiply-add chains below (docs/benchmarks.md, "What lavapipe makes of the texture matmul").
//
// Two entry points:
// - `pack` (and `pack_vec4`) writes op(X) of one operand, any transpose and any size, into a 2-D array texture of
//   rgba32f texels: texel (x, y) of layer b holds op(X_b)(y, 4x .. 4x+3), zero past the edges.
//   A is packed as rows of k, B as rows of k too (op(B) transposed): texel (x, k) holds
//   op(B)(k, 4x .. 4x+3), four columns of C.
// - `matmul_texture`: one workgroup is one subgroup of LANES = 8 lanes (lavapipe's SIMD width)
//   and computes a 32×32 tile of C. Lane l owns columns 4·(8·tile + l) .. +3 and all 32 rows, in
//   8 mat4x4 accumulators (4 rows each). The lanes share A: each fetches a different group of 4
//   k for the 32 rows, and subgroupShuffle hands lane j's values to everyone, so each A texel is
//   fetched once per subgroup rather than once per lane. The launcher pads K to a multiple of
//   4·LANES and M to a multiple of 32 in the packed textures, so the loop needs no edge checks.
// The launcher copies an operand whose stored rows are a multiple of 64 floats and whose K needs
// no padding into its texture (a memcpy) instead of packing it: untransposed A and B in these
// layouts, transposed ones in the A_KMAJOR / B_NMAJOR layouts below. Reading a row-major A from its buffer
// in place of packing it was tried and measured slower at every model shape but one (each lane
// then loads its A texels itself, once per 32 columns of C): 7.8 against 9.5 GFLOP/s at
// 1024×64×64, 2.1 against 3.4 for attention scores (64 × 64×16×64).
// Backward: dA and dB are this kernel with other transposes, packed differently.

const LANES: u32 = 8u;
const TILE: u32 = 32u;

struct PackParams {
    rows: u32,         // of op(X)
    cols: u32,
    row_stride: u32,   // op(X)(i, p) = x[layer · batch_stride + i · row_stride + p · col_stride]
    col_stride: u32,
    batch_stride: u32,
    width: u32,        // texels of the packed texture
    height: u32,
    layers: u32,
}

@group(0) @binding(0) var<uniform> PK: PackParams;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(1) var<storage, read> src4: array<vec4<f32>>;
@group(0) @binding(2) var packed: texture_storage_2d_array<rgba32float, write>;

// Any strides and sizes, one element at a time: each invocation writes texel (x, y).
@compute @workgroup_size(8, 8, 1)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    let layer = gid.z;
    if (x >= PK.width || y >= PK.height || layer >= PK.layers) { return; }
    var v = vec4<f32>(0.0);
    if (y < PK.rows) {
        let base = layer * PK.batch_stride + y * PK.row_stride;
        for (var q = 0u; q < 4u; q++) {
            let p = 4u * x + q;
            if (p < PK.cols) { v[q] = src[base + p * PK.col_stride]; }
        }
    }
    textureStore(packed, vec2<u32>(x, y), layer, v);
}

// A layout contiguous along rows (ROWS_CONTIGUOUS: row_stride 1) or along columns (col_stride 1),
// with that count and every other stride a multiple of 4: each invocation writes the texels
// (x, 4y .. 4y+3) from four vec4 loads (per-lane loads are what packing costs on lavapipe, and a
// vec4 costs little more than one float).
override ROWS_CONTIGUOUS: bool = false;

@compute @workgroup_size(8, 8, 1)
fn pack_vec4(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y0 = 4u * gid.y;
    let layer = gid.z;
    if (x >= PK.width || y0 >= PK.height || layer >= PK.layers) { return; }
    let base = layer * PK.batch_stride;
    var block = mat4x4<f32>(); // column r: texel (x, y0 + r)
    if (ROWS_CONTIGUOUS) {
        // a vec4 holds rows y0 .. y0+3 of one column: load the 4 columns, then transpose
        if (y0 < PK.rows) {
            var cols4 = mat4x4<f32>();
            for (var q = 0u; q < 4u; q++) {
                let p = 4u * x + q;
                if (p < PK.cols) { cols4[q] = src4[(base + p * PK.col_stride + y0) / 4u]; }
            }
            block = transpose(cols4);
        }
    } else {
        // a vec4 holds one texel
        if (4u * x < PK.cols) {
            for (var r = 0u; r < 4u; r++) {
                let y = y0 + r;
                if (y < PK.rows) { block[r] = src4[(base + y * PK.row_stride) / 4u + x]; }
            }
        }
    }
    for (var r = 0u; r < 4u; r++) {
        if (y0 + r < PK.height) { textureStore(packed, vec2<u32>(x, y0 + r), layer, block[r]); }
    }
}

struct Params {
    m: u32,
    n: u32,
    k_texels: u32,     // padded K / 4, a multiple of LANES
    flags: u32,        // 1: add bias, 2: add into C, 4: sum all batch items into one C, 8: bias by row
    batch: u32,
    a_layer_step: u32, // 0 when one A serves every batch item
    b_layer_step: u32,
    c_batch_stride: u32,
    // Implicit convolutions (src/backend/gpu/ops/conv1d.rs, `implicit`): B is a strided texture
    // of the convolution's input (texel (x, c) of batch item b holds channel c at frames u,
    // u+S, u+2S, u+3S of that item, with a halo of frames around each item), read at the
    // positions each tap shifts to, in place of im2col's columns. Every other product has
    // item_cols = tap_rows = 0xFFFFFFFF and the rest 0, which makes every position below the
    // plain one.
    item_cols: u32,      // column texels of C per batch item (S)
    item_texels: u32,    // texels per batch item in B's texture
    pos_offset: u32,     // B's texel for item 0, column texel 0, tap 0
    tap_rows: u32,       // B's rows per tap (Cin)
    tap_step: u32,       // texels between taps (the dilation)
    inv_item_cols: f32,  // 1 / item_cols (prelude's `quotient`: divisions, which lavapipe runs
                         // lane by lane, cost the manifold's small-K products 5-8% of their time)
    // The weight gradient's A (B_NMAJOR): dy in a strided layout, k texel kt (frame group
    // kt % S of item kt / S) at texel item · a_item_texels + group + a_pos_offset. The other
    // convolution products have a_item_texels = item_cols, A's texel kt itself.
    a_item_texels: u32,
    a_pos_offset: u32,
    inv_tap_texels: f32, // 1 / A's k texels per tap (Cin / 4, a multiple of LANES)
    inv_tap_rows: f32,   // 1 / tap_rows
    act_slope: f32,      // the epilogue's LeakyReLU slope
    // A_FLAT / B_FLAT: the operand's stored rows (row_texels texels each, `rows` of them), in
    // the flat layout below
    a_flat_texels: u32,
    a_flat_rows: u32,
    b_flat_texels: u32,
    b_flat_rows: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
// Read as storage textures: lavapipe's image load is a lean call (eight 16-byte loads and a
// transpose), where a sampled texel fetch also reloads the texture's descriptor fields per lane.
// Measured at 1024³ (best of four alternating runs): 20.0 → 22.7 GFLOP/s.
@group(0) @binding(1) var a_tex: texture_storage_2d_array<rgba32float, read>;
@group(0) @binding(2) var b_tex: texture_storage_2d_array<rgba32float, read>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
// C as vec4s: storage buffers come in 256-byte granules (the buffer pool), so a C whose length is
// no multiple of 4 still ends inside its buffer's last vec4
@group(0) @binding(4) var<storage, read_write> c4: array<vec4<f32>>;
// With ROW_SUMS: s[i] += Σ_k op(A)(i, k), the row sums of A beside the product. A weight
// gradient dW = dyᵀ·x gets its bias gradient Σ_rows dy this way from the A values it fetches
// anyway, instead of from a column-sum pass of its own (two launches per bias on lavapipe).
@group(0) @binding(5) var<storage, read_write> row_sums_out: array<f32>;
override ROW_SUMS: bool = false;

// A linear layer's activation fused into the store of C (where N is a multiple of 4; the
// launcher composes the ops otherwise), so that no activation pass reads C back and stores it
// again, which on lavapipe costs a per-lane load and store of every element (the manifold's
// feed-forward GELU, [1280 × 256]: 0.75 ms forward and 1.0 ms backward a dispatch). EPILOGUE 1:
// C is the pre-activation z, and act_io gets act(z) (the layer's output). EPILOGUE 2: act_io
// holds z, and C = (the product) ⊙ act'(z), the gradient at z of the product taken as
// dL/dact(z). EPILOGUE_ACT is the activation's id (wgsl/prelude.wgsl, `activation_value`).
// EPILOGUE 3: an implicit convolution's weight gradient, whose columns are taps-major (column
// tap · tap_rows + channel), added into C as a convolution's dw [m, tap_rows, taps], so that
// no pass rearranges it (wgsl/conv1d.wgsl's weight_taps, a launch a layer).
override EPILOGUE: u32 = 0u;
override EPILOGUE_ACT: u32 = 0u;
@group(0) @binding(6) var<storage, read_write> act_io: array<vec4<f32>>;

// Texels (x, y) .. (x, y+3) of one layer as the columns of a matrix: for A, column i is
// op(A)(y + i, 4x .. 4x+3); for B, column q is op(B)(y + q, 4x .. 4x+3).
fn four_rows(t: texture_storage_2d_array<rgba32float, read>, x: u32, y: u32, layer: u32) -> mat4x4<f32> {
    return mat4x4<f32>(
        textureLoad(t, vec2<u32>(x, y), layer),
        textureLoad(t, vec2<u32>(x, y + 1u), layer),
        textureLoad(t, vec2<u32>(x, y + 2u), layer),
        textureLoad(t, vec2<u32>(x, y + 3u), layer));
}

// Operand layouts (override constants, chosen by the launcher): by default A's texel (x, y) holds
// op(A)(y, 4x .. 4x+3) and B's texel (x, k) holds op(B)(k, 4x .. 4x+3), as packed above. With
// A_KMAJOR, A's texel (x, k) holds op(A)(4x .. 4x+3, k), and with B_NMAJOR, B's texel (k4, j)
// holds op(B)(4·k4 .. 4·k4+3, j). Those are the row-major layouts of a transposed operand
// (op(A) = Xᵀ with X row-major: texel (x, k) = X(k, 4x .. 4x+3)), so the launcher copies such
// an operand into its texture instead of transposing it in a pack pass. Loading four texels the
// other way and transposing the 4×4 block gives the kernel the same matrices either way.
override A_KMAJOR: bool = false;
override B_NMAJOR: bool = false;

// The flat layout (A_FLAT, B_FLAT; unbatched operands whose stored rows are no multiple of 64
// floats, such as the pose features' 228): the operand's buffer copied as it is into rows of
// FLAT_WIDTH texels, so texel (x, y) of its stored layout (rows of row_texels texels) is flat
// texel y·row_texels + x. A copy needs rows of 256 bytes, and the pack pass it replaces
// stores every texel lane by lane (the manifold's [1024 × 228] operands: about 1.2 ms a pack).
// Texels past the stored rows' ends read as zero: the K padding, and rows or columns past M or
// N (which the kernel does not store).
override A_FLAT: bool = false;
override B_FLAT: bool = false;
const FLAT_WIDTH: u32 = 16u;

fn flat_texel(t: texture_storage_2d_array<rgba32float, read>, x: u32, y: u32, row_texels: u32, rows: u32) -> vec4<f32> {
    let f = y * row_texels + x;
    let v = textureLoad(t, vec2<u32>(f % FLAT_WIDTH, f / FLAT_WIDTH), 0);
    return select(vec4<f32>(0.0), v, x < row_texels && y < rows);
}

// written out rather than a loop: lavapipe keeps loops rolled and masked
fn flat_rows(t: texture_storage_2d_array<rgba32float, read>, x: u32, y: u32, row_texels: u32, rows: u32) -> mat4x4<f32> {
    return mat4x4<f32>(
        flat_texel(t, x, y, row_texels, rows),
        flat_texel(t, x, y + 1u, row_texels, rows),
        flat_texel(t, x, y + 2u, row_texels, rows),
        flat_texel(t, x, y + 3u, row_texels, rows));
}

fn a_rows(x: u32, y: u32, layer: u32) -> mat4x4<f32> {
    if (A_FLAT) { return flat_rows(a_tex, x, y, P.a_flat_texels, P.a_flat_rows); }
    return four_rows(a_tex, x, y, layer);
}

fn b_rows(x: u32, y: u32, layer: u32) -> mat4x4<f32> {
    if (B_FLAT) { return flat_rows(b_tex, x, y, P.b_flat_texels, P.b_flat_rows); }
    return four_rows(b_tex, x, y, layer);
}

// Rows row .. row+3 of op(A) at k = 4·kt .. 4·kt+3: column i is op(A)(row + i, 4·kt .. +3).
fn a_block(kt: u32, row: u32, layer: u32) -> mat4x4<f32> {
    if (A_KMAJOR) { return transpose(a_rows(row / 4u, 4u * kt, layer)); }
    return a_rows(kt, row, layer);
}

// op(B) at k = 4·kt .. 4·kt+3 and columns 4·ct .. 4·ct+3 (column q is op(B)(4·kt + q, 4·ct .. +3)),
// from B's texel column x and first row y: x = ct, y = 4·kt by default; x = kt, y = 4·ct with
// B_NMAJOR; shifted per tap for an implicit convolution.
fn b_block(x: u32, y: u32, layer: u32) -> mat4x4<f32> {
    if (B_NMAJOR) { return transpose(b_rows(x, y, layer)); }
    return b_rows(x, y, layer);
}

// acc + b · a, column by column as chains of multiply-adds into the accumulator (column i:
// Σ_q b[q] · a[i][q]). Written this way rather than `acc += b * a`, lavapipe spills fewer
// values: the kernel's code had 910 register moves against 1,453, and 1024³ ran at 25.2 against
// 22.7 GFLOP/s (best of four alternating runs). Mesa lowers fma to a multiply and an add either way.
fn multiply_add(acc: mat4x4<f32>, b: mat4x4<f32>, a: mat4x4<f32>) -> mat4x4<f32> {
    // unrolled by hand: lavapipe keeps loops rolled and blends every value a loop carries
    return mat4x4<f32>(
        fma(b[3], vec4(a[0].w), fma(b[2], vec4(a[0].z), fma(b[1], vec4(a[0].y), fma(b[0], vec4(a[0].x), acc[0])))),
        fma(b[3], vec4(a[1].w), fma(b[2], vec4(a[1].z), fma(b[1], vec4(a[1].y), fma(b[0], vec4(a[1].x), acc[1])))),
        fma(b[3], vec4(a[2].w), fma(b[2], vec4(a[2].z), fma(b[1], vec4(a[2].y), fma(b[0], vec4(a[2].x), acc[2])))),
        fma(b[3], vec4(a[3].w), fma(b[2], vec4(a[3].z), fma(b[1], vec4(a[3].y), fma(b[0], vec4(a[3].x), acc[3])))));
}

// Lane j's copy of m, in every lane.
fn from_lane(m: mat4x4<f32>, j: u32) -> mat4x4<f32> {
    return mat4x4<f32>(subgroupShuffle(m[0], j), subgroupShuffle(m[1], j), subgroupShuffle(m[2], j), subgroupShuffle(m[3], j));
}

// Rows row .. row+3 of C at columns col .. col+3, from acc (column i = row + i).
// Where N is a multiple of 4 a lane's four columns are all inside C or all past it, and each row
// is one vec4 store (and one vec4 load when accumulating): lavapipe stores lane by lane, about
// as fast for a vec4 as for a float, and in products with small K (f_δ's convolutions: M = 32,
// K = 160) the stores of C are most of a workgroup's time.
// EPILOGUE 3: columns col .. col+3 of row r (one tap: tap_rows is a multiple of 4) added into
// dw [m, tap_rows, taps] at channels ch .. ch+3 of that tap.
fn add_taps_major(r: u32, col: u32, v: vec4<f32>) {
    let tap = quotient(col, P.inv_tap_rows);
    let ch = col - tap * P.tap_rows;
    let taps = quotient(P.n, P.inv_tap_rows);
    for (var q = 0u; q < 4u; q++) {
        let idx = (r * P.tap_rows + ch + q) * taps + tap;
        c4[idx / 4u][idx % 4u] += v[q];
    }
}

fn store_rows(row: u32, col: u32, acc: mat4x4<f32>, c_base: u32) {
    let by_row = (P.flags & 8u) != 0u;
    if (P.n % 4u == 0u) {
        if (col >= P.n) { return; }
        var bias_cols = vec4<f32>(0.0);
        if ((P.flags & 1u) != 0u && !by_row) {
            bias_cols = vec4(bias[col], bias[col + 1u], bias[col + 2u], bias[col + 3u]);
        }
        for (var i = 0u; i < 4u; i++) {
            let r = row + i;
            if (r >= P.m) { return; }
            let at = (c_base + r * P.n + col) / 4u;
            var v = acc[i] + bias_cols;
            if ((P.flags & 1u) != 0u && by_row) { v += vec4(bias[r]); }
            if (EPILOGUE == 3u) { add_taps_major(r, col, v); continue; }
            if ((P.flags & 2u) != 0u) { v += c4[at]; }
            if (EPILOGUE == 1u) { act_io[at] = activation_value(EPILOGUE_ACT, P.act_slope, v); }
            if (EPILOGUE == 2u) { v *= activation_derivative(EPILOGUE_ACT, P.act_slope, act_io[at]); }
            c4[at] = v;
        }
        return;
    }
    for (var i = 0u; i < 4u; i++) {
        let r = row + i;
        if (r >= P.m) { return; }
        for (var q = 0u; q < 4u; q++) {
            let j = col + q;
            if (j >= P.n) { break; }
            let idx = c_base + r * P.n + j;
            var v = acc[i][q];
            if ((P.flags & 1u) != 0u) { v += bias[select(j, r, by_row)]; }
            if ((P.flags & 2u) != 0u) { v += c4[idx / 4u][idx % 4u]; }
            c4[idx / 4u][idx % 4u] = v;
        }
    }
}

@compute @workgroup_size(8, 1, 1)
fn matmul_texture(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let col_texel = wid.x * LANES + lane;
    let row0 = wid.y * TILE;
    let sum_batch = (P.flags & 4u) != 0u;
    let batches = select(1u, P.batch, sum_batch);
    // acc_g holds rows row0 + 4g .. row0 + 4g + 3
    var acc0 = mat4x4<f32>(); var acc1 = mat4x4<f32>(); var acc2 = mat4x4<f32>(); var acc3 = mat4x4<f32>();
    var acc4 = mat4x4<f32>(); var acc5 = mat4x4<f32>(); var acc6 = mat4x4<f32>(); var acc7 = mat4x4<f32>();
    // this lane's share of the row sums of op(A) (ROW_SUMS): sums_g holds rows row0 + 4g .. +3
    var sums0 = vec4<f32>(); var sums1 = vec4<f32>(); var sums2 = vec4<f32>(); var sums3 = vec4<f32>();
    var sums4 = vec4<f32>(); var sums5 = vec4<f32>(); var sums6 = vec4<f32>(); var sums7 = vec4<f32>();
    // Where this lane's B texels lie. Default layout: its column texel, which for an implicit
    // convolution is frame group u of batch item `conv_item`, at B's texel for that item and u.
    let conv_item = quotient(col_texel, P.inv_item_cols);
    let lane_x = conv_item * P.item_texels + (col_texel - conv_item * P.item_cols) + P.pos_offset;
    // B_NMAJOR: this lane's 4 columns of C, which for an implicit convolution's weight gradient
    // are channels lane_row .. +3 of tap lane_tap (C's columns are taps-major)
    let lane_tap = quotient(4u * col_texel, P.inv_tap_rows);
    let lane_row = 4u * col_texel - lane_tap * P.tap_rows;
    let lane_shift = lane_tap * P.tap_step;
    for (var bz = 0u; bz < batches; bz++) {
        let item = select(wid.z, bz, sum_batch);
        let la = item * P.a_layer_step;
        let lb = item * P.b_layer_step;
        for (var p = 0u; p < P.k_texels; p += LANES) {
            // default layout: the tap of k texels p .. p+7 (one tap: tap_texels is a multiple of
            // LANES) shifts B's column and starts its rows over
            let tap = quotient(p, P.inv_tap_texels);
            let b_x = lane_x + tap * P.tap_step;
            let b_y = 4u * p - tap * P.tap_rows;
            // B_NMAJOR: k texel p's batch item and frame group (no division: lavapipe divides
            // lane by lane), then one step per j
            var k_item = quotient(p, P.inv_item_cols);
            var k_group = p - k_item * P.item_cols;
            // this lane's 4 k (texel p + lane) for all 32 rows, at its texel of a strided A
            let a_kt = p + lane;
            let a_item = quotient(a_kt, P.inv_item_cols);
            let a_x = a_item * P.a_item_texels + (a_kt - a_item * P.item_cols) + P.a_pos_offset;
            let a0 = a_block(a_x, row0, la);
            let a1 = a_block(a_x, row0 + 4u, la);
            let a2 = a_block(a_x, row0 + 8u, la);
            let a3 = a_block(a_x, row0 + 12u, la);
            let a4 = a_block(a_x, row0 + 16u, la);
            let a5 = a_block(a_x, row0 + 20u, la);
            let a6 = a_block(a_x, row0 + 24u, la);
            let a7 = a_block(a_x, row0 + 28u, la);
            // only the first column tile writes the row sums, so only it adds them up
            if (ROW_SUMS && wid.x == 0u) {
                sums0 += row_sums4(a0); sums1 += row_sums4(a1); sums2 += row_sums4(a2); sums3 += row_sums4(a3);
                sums4 += row_sums4(a4); sums5 += row_sums4(a5); sums6 += row_sums4(a6); sums7 += row_sums4(a7);
            }
            for (var j = 0u; j < LANES; j++) {
                var b: mat4x4<f32>;
                if (B_NMAJOR) {
                    b = b_block(k_item * P.item_texels + k_group + P.pos_offset + lane_shift, lane_row, lb);
                    k_group += 1u;
                    let next_item = k_group == P.item_cols;
                    k_group = select(k_group, 0u, next_item);
                    k_item = select(k_item, k_item + 1u, next_item);
                } else {
                    b = b_block(b_x, b_y + 4u * j, lb);
                }
                // column i of the product: Σ_q op(B)(k + q, cols) · op(A)(row i, k + q)
                acc0 = multiply_add(acc0, b, from_lane(a0, j));
                acc1 = multiply_add(acc1, b, from_lane(a1, j));
                acc2 = multiply_add(acc2, b, from_lane(a2, j));
                acc3 = multiply_add(acc3, b, from_lane(a3, j));
                acc4 = multiply_add(acc4, b, from_lane(a4, j));
                acc5 = multiply_add(acc5, b, from_lane(a5, j));
                acc6 = multiply_add(acc6, b, from_lane(a6, j));
                acc7 = multiply_add(acc7, b, from_lane(a7, j));
            }
        }
    }
    let c_base = select(wid.z, 0u, sum_batch) * P.c_batch_stride;
    let col = 4u * col_texel;
    // One store site in a loop whose trip count depends on M, so the compiler cannot unroll it.
    // lavapipe expands every storage access into a bounds-checked branch per lane: eight
    // unrolled copies of store_rows made up nine tenths of this kernel's LLVM IR and most of
    // its 15 s first compile. The loop costs only the accumulator selection.
    let groups = min(TILE / 4u, (P.m - min(row0, P.m) + 3u) / 4u);
    // The first column tile writes the row sums. Rows of a batch item (a tall product split
    // into row chunks) follow the items before it.
    let write_sums = ROW_SUMS && wid.x == 0u;
    let sums_base = select(wid.z, 0u, sum_batch) * P.m + row0;
    for (var g = 0u; g < groups; g++) {
        var acc = acc0;
        var part = sums0;
        switch g {
            case 1u: { acc = acc1; part = sums1; }
            case 2u: { acc = acc2; part = sums2; }
            case 3u: { acc = acc3; part = sums3; }
            case 4u: { acc = acc4; part = sums4; }
            case 5u: { acc = acc5; part = sums5; }
            case 6u: { acc = acc6; part = sums6; }
            case 7u: { acc = acc7; part = sums7; }
            default: {}
        }
        store_rows(row0 + 4u * g, col, acc, c_base);
        if (write_sums) {
            let total = subgroupAdd(part);
            // lane i < 4 writes row 4g + i
            let r = 4u * g + lane;
            if (lane < 4u && row0 + r < P.m) {
                row_sums_out[sums_base + r] += total[lane];
            }
        }
    }
}

// Σ over the 4 k of each column (one row of op(A) each) of an A block.
fn row_sums4(a: mat4x4<f32>) -> vec4<f32> {
    let one = vec4<f32>(1.0);
    return vec4(dot(a[0], one), dot(a[1], one), dot(a[2], one), dot(a[3], one));
}
