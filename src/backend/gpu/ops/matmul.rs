//! Launcher for the matmul kernels: wgsl/matmul.wgsl (scalar), wgsl/matmul_vec4.wgsl (vec4
//! loads), wgsl/matmul_texture.wgsl (operands packed into textures, for CPU-type adapters),
//! wgsl/matmul_tiled.wgsl (workgroup-memory tiles, for GPUs) and wgsl/matmul_f16.wgsl (f16
//! operands, f32 sums, where `KernelChoice::f16_matmul` asks). Transposes become strides of op(A)
//! and op(B) (TA/TB constants in the vec4 kernel; the packing in the texture kernel).
use std::time::Instant;

use super::super::autotune::bucket;
use super::super::MatmulChoice;
use super::super::{GpuBackend, GpuTensor, LastFill, Resource, ScratchTexture, ScratchTextures};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::matmul::{
    add_row_sums, check_accumulate_target, expect_row_sums, matmul_activation_composed,
    matmul_activation_grad_composed, matmul_dims, matmul_out_shape, MatmulDims, MatmulOps,
    Transpose,
};
use crate::backend::{expect_shape, Activation, ReduceOps, TensorMeta, TensorOps};
use crate::error::{Error, Result};

super::uniform!(
    /// wgsl/matmul.wgsl's uniform, and wgsl/matmul_tiled.wgsl's and wgsl/matmul_f16.wgsl's
    /// (the same fields; matmul_f16's `to_f16` reads its count from `m`).
    MatmulParams mirrors "matmul"::"Params" {
        m: u32, n: u32, k: u32,
        /// 1: add bias, 2: add into C, 4: sum all batch items into one C, 8: bias by row
        flags: u32,
        a_row_stride: u32, a_col_stride: u32, b_row_stride: u32, b_col_stride: u32,
        a_batch_stride: u32, b_batch_stride: u32, c_batch_stride: u32, batch: u32,
    }
);

super::uniform!(MatmulVec4Params mirrors "matmul_vec4"::"Params" {
    m: u32, n: u32, k: u32,
    /// as MatmulParams', and 16: tall blocks
    flags: u32,
    /// in vec4s
    a_batch_stride4: u32,
    b_batch_stride4: u32,
    c_batch_stride4: u32,
    batch: u32,
});

super::uniform!(MatmulTextureParams mirrors "matmul_texture"::"Params" {
    m: u32, n: u32,
    /// padded K / 4, a multiple of the subgroup width
    k_texels: u32,
    flags: u32,
    batch: u32,
    /// 0 when one A serves every batch item
    a_layer_step: u32,
    b_layer_step: u32,
    c_batch_stride: u32,
    /// An implicit convolution's B (`ConvOperand`); `NOT_A_CONVOLUTION` for every other product
    item_cols: u32,
    item_texels: u32,
    pos_offset: u32,
    tap_rows: u32,
    tap_step: u32,
    inv_item_cols: f32,
    a_item_texels: u32,
    a_pos_offset: u32,
    inv_tap_texels: f32,
    inv_tap_rows: f32,
    /// the epilogue's LeakyReLU slope ([`Epilogue`])
    act_slope: f32,
    /// A flat operand's stored rows ([`FlatOperand`]): texels per row, and rows
    a_flat_texels: u32,
    a_flat_rows: u32,
    b_flat_texels: u32,
    b_flat_rows: u32,
    _pad2: u32,
});

impl MatmulTextureParams {
    /// The convolution fields of a product that is not one: every B position the plain one.
    const NOT_A_CONVOLUTION: MatmulTextureParams = MatmulTextureParams {
        m: 0,
        n: 0,
        k_texels: 0,
        flags: 0,
        batch: 0,
        a_layer_step: 0,
        b_layer_step: 0,
        c_batch_stride: 0,
        item_cols: u32::MAX,
        item_texels: 0,
        pos_offset: 0,
        tap_rows: u32::MAX,
        tap_step: 0,
        inv_item_cols: 0.0,
        a_item_texels: 0,
        a_pos_offset: 0,
        inv_tap_texels: 0.0,
        inv_tap_rows: 0.0,
        act_slope: 0.0,
        a_flat_texels: 0,
        a_flat_rows: 0,
        b_flat_texels: 0,
        b_flat_rows: 0,
        _pad2: 0,
    };
}

/// What the texture kernel does to C as it stores it (its EPILOGUE constant): a linear layer's
/// activation fused into the product, forward or backward ([`MatmulOps::matmul_activation`],
/// [`MatmulOps::matmul_activation_grad`]), or an implicit convolution's taps-major weight
/// gradient added into dw's own layout.
#[derive(Clone, Copy)]
pub(crate) enum Epilogue<'a> {
    None,
    /// C is z; `y` gets act(z).
    Activation {
        act: Activation,
        y: &'a GpuTensor,
    },
    /// C = (the product) ⊙ act'(z).
    ActivationGrad {
        act: Activation,
        z: &'a GpuTensor,
    },
    /// The product's columns, taps-major ([K, Cin]), added into C = dw [Cout, Cin, K].
    AddTapsMajor,
}

impl Epilogue<'_> {
    /// The EPILOGUE constant.
    fn mode(&self) -> u32 {
        match self {
            Epilogue::None => 0,
            Epilogue::Activation { .. } => 1,
            Epilogue::ActivationGrad { .. } => 2,
            Epilogue::AddTapsMajor => 3,
        }
    }
    /// The activation and the act_io binding's tensor, for the activation epilogues.
    fn activation(&self) -> Option<(Activation, &GpuTensor)> {
        match *self {
            Epilogue::Activation { act, y } => Some((act, y)),
            Epilogue::ActivationGrad { act, z } => Some((act, z)),
            Epilogue::None | Epilogue::AddTapsMajor => None,
        }
    }
}

super::uniform!(
    /// op(X)(i, p) = x[layer · batch_stride + i · row_stride + p · col_stride], packed into a
    /// texture of width × height texels and `layers` layers.
    PackParams mirrors "matmul_texture"::"PackParams" {
        rows: u32, cols: u32, row_stride: u32, col_stride: u32, batch_stride: u32,
        width: u32, height: u32, layers: u32,
    }
);

/// Outputs per invocation (TM×TN in the kernel) and invocations per workgroup side.
const TILE: u32 = 4;
const WG_SIDE: u32 = 8;

const FLAG_BIAS: u32 = 1;
const FLAG_ACCUMULATE: u32 = 2;
const FLAG_SUM_BATCH: u32 = 4;
const FLAG_ROW_BIAS: u32 = 8;
/// The vec4 kernel's 1 × 64 blocks of invocations (for N ≤ 16).
const FLAG_VEC4_TALL: u32 = 16;

/// Whether the vec4 kernel (wgsl/matmul_vec4.wgsl) can run these sizes.
/// The row and column strides of op(A) and op(B) in their stored row-major operands, for an
/// M×K by K×N product: op(A)(i, p) = a[i·row + p·col] and op(B)(p, j) = b[p·row + j·col].
fn operand_strides(ta: Transpose, tb: Transpose, m: u32, n: u32, k: u32) -> [(u32, u32); 2] {
    let a = if ta == Transpose::No { (k, 1) } else { (1, m) };
    let b = if tb == Transpose::No { (n, 1) } else { (1, k) };
    [a, b]
}

fn vec4_ok(d: &MatmulDims, ta: Transpose) -> bool {
    d.k.is_multiple_of(4) && d.n.is_multiple_of(4) && (ta == Transpose::No || d.m.is_multiple_of(4))
}

fn record_vec4(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    bias: Option<&GpuTensor>,
    c: &GpuTensor,
    flags: u32,
) -> Result<()> {
    let (m, n, k) = (d.m as u32, d.n as u32, d.k as u32);
    let a_batch = if d.a_broadcast { 0 } else { m * k / 4 };
    let b_batch = if d.b_broadcast { 0 } else { k * n / 4 };
    let z = if flags & FLAG_SUM_BATCH != 0 { 1 } else { d.batch as u32 };
    // invocations of 4 rows × 16 columns: 8 × 8 to a workgroup, or 1 × 64 where one invocation
    // spans every column
    let tall = n <= 16;
    let groups = if tall { [1, m.div_ceil(256), z] } else { [n.div_ceil(128), m.div_ceil(32), z] };
    let flags = if tall { flags | FLAG_VEC4_TALL } else { flags };
    let params = MatmulVec4Params {
        m,
        n,
        k,
        flags,
        a_batch_stride4: a_batch,
        b_batch_stride4: b_batch,
        c_batch_stride4: m * n / 4,
        batch: d.batch as u32,
    };
    let id = KernelId::new("matmul_vec4", "matmul_vec4")
        .with("TA", (ta == Transpose::Yes) as u8 as f64)
        .with("TB", (tb == Transpose::Yes) as u8 as f64);
    let bias_buf = bias.map_or(be.placeholder(), |t| t.buffer());
    be.launch_variant(
        &id,
        if tall { "tall" } else { "wide" },
        &params,
        &[(1, a.buffer()), (2, b.buffer()), (3, bias_buf), (4, c.buffer())],
        groups,
    )
}

/// The texture kernel's subgroup width, output tile side and K padding (wgsl/matmul_texture.wgsl).
pub(crate) const TEXTURE_LANES: u32 = 8;
const TEXTURE_TILE: u32 = 32;
const TEXTURE_K_STEP: u32 = 4 * TEXTURE_LANES;

/// The texture kernel's padded sizes for these dims: K to a multiple of [`TEXTURE_K_STEP`], M
/// and N to multiples of [`TEXTURE_TILE`], and the layers of each operand.
struct TextureDims {
    kp: u32,
    mp: u32,
    np: u32,
    a_layers: u32,
    b_layers: u32,
}

/// The padded sizes, or None where the default layouts exceed the adapter's texture limits.
fn texture_extents(be: &GpuBackend, d: &MatmulDims) -> Option<TextureDims> {
    let (m, n, k) = (d.m as u32, d.n as u32, d.k as u32);
    let t = TextureDims {
        kp: k.div_ceil(TEXTURE_K_STEP) * TEXTURE_K_STEP,
        mp: m.div_ceil(TEXTURE_TILE) * TEXTURE_TILE,
        np: n.div_ceil(TEXTURE_TILE) * TEXTURE_TILE,
        a_layers: if d.a_broadcast { 1 } else { d.batch as u32 },
        b_layers: if d.b_broadcast { 1 } else { d.batch as u32 },
    };
    let lim = be.limits();
    let side = lim.max_texture_dimension_2d;
    let fits = t.kp <= side
        && t.mp <= side
        && t.np / 4 <= side
        && t.a_layers.max(t.b_layers) <= lim.max_texture_array_layers;
    fits.then_some(t)
}

/// Whether the texture kernel can run these sizes here: 8-lane subgroups and textures in limits.
fn texture_ok(be: &GpuBackend, d: &MatmulDims) -> bool {
    be.subgroup_is(TEXTURE_LANES) && texture_extents(be, d).is_some()
}

/// The dims and flags the texture kernel runs a product with: as given where its textures fit
/// the adapter, else an unbatched product too tall or too deep for one texture as a batch of
/// chunks that fit. Rows split into layers against one B need A untransposed (each chunk of rows
/// is then contiguous, and C's rows with them); K split into layers that the kernel sums
/// (FLAG_SUM_BATCH) needs A transposed and B untransposed (each chunk of k is then a contiguous
/// block of both). The models' per-joint linears (B·T·J = 29184 rows) need it: on the vec4
/// kernel, where they went before, they ran at 2–3 GFLOP/s. None where neither fits.
fn texture_plan(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    flags: u32,
) -> Option<(MatmulDims, u32)> {
    if !be.subgroup_is(TEXTURE_LANES) {
        return None;
    }
    let fits = |c: &MatmulDims| texture_extents(be, c).is_some();
    if fits(d) {
        return Some((*d, flags));
    }
    if d.batch != 1 || flags & (FLAG_SUM_BATCH | FLAG_ROW_BIAS) != 0 {
        return None;
    }
    let layers = be.limits().max_texture_array_layers as usize;
    // the fewest equal chunks (2 or more, one per texture layer) of a length `len` whose
    // product, as `split` makes it from the chunk count, fits one texture
    let first_fit = |len: usize, split: &dyn Fn(usize) -> MatmulDims| {
        (2..=layers.min(len)).filter(|c| len.is_multiple_of(*c)).map(split).find(fits)
    };
    match (ta, tb) {
        (Transpose::No, _) => first_fit(d.m, &|c| MatmulDims {
            batch: c,
            m: d.m / c,
            a_broadcast: false,
            b_broadcast: true,
            ..*d
        })
        .map(|rows| (rows, flags)),
        (Transpose::Yes, Transpose::No) => first_fit(d.k, &|c| MatmulDims {
            batch: c,
            k: d.k / c,
            a_broadcast: false,
            b_broadcast: false,
            ..*d
        })
        .map(|depth| (depth, flags | FLAG_SUM_BATCH)),
        _ => None,
    }
}

/// Writes op(X) (rows × cols, element (i, p) at x[b·batch_stride + i·row_stride + p·col_stride])
/// into `dst`, zero-padded to its extent. Layouts contiguous along rows or columns, with sizes
/// and strides that allow it, take the vec4 entry point.
#[allow(clippy::too_many_arguments)]
fn pack(
    be: &GpuBackend,
    x: &GpuTensor,
    rows: u32,
    cols: u32,
    row_stride: u32,
    col_stride: u32,
    batch_stride: u32,
    extent: [u32; 3],
    dst: &wgpu::TextureView,
) -> Result<()> {
    let [width, height, layers] = extent;
    let params =
        PackParams { rows, cols, row_stride, col_stride, batch_stride, width, height, layers };
    let bindings = [(1, Resource::Buffer(x.buffer())), (2, Resource::Texture(dst))];
    let aligned = |v: u32| v.is_multiple_of(4);
    let along_cols =
        col_stride == 1 && aligned(cols) && aligned(row_stride) && aligned(batch_stride);
    let along_rows =
        row_stride == 1 && aligned(rows) && aligned(col_stride) && aligned(batch_stride);
    if along_cols || along_rows {
        let id = KernelId::new("matmul_texture", "pack_vec4")
            .with("ROWS_CONTIGUOUS", along_rows as u8 as f64);
        return be.launch_resources(
            &id,
            &params,
            &bindings,
            [width.div_ceil(8), height.div_ceil(32), layers],
        );
    }
    be.launch_resources(
        &KernelId::new("matmul_texture", "pack"),
        &params,
        &bindings,
        [width.div_ceil(8), height.div_ceil(8), layers],
    )
}

/// A row-major [layers, rows, row_floats] tensor in scratch texture `slot`: texel (c, t) of
/// layer l holds floats 4c .. 4c+3 of row t, by a copy where rows are a multiple of 256 bytes,
/// else by a pack pass (`row_floats` a multiple of 4). Attention's fused kernels read the rows
/// they iterate over this way.
pub(crate) fn rows_texture(
    be: &GpuBackend,
    textures: &mut ScratchTextures,
    slot: u8,
    x: &GpuTensor,
    [layers, rows, row_floats]: [u32; 3],
) -> Result<ScratchTexture> {
    let (extent, fill) = OperandPlan {
        rows,
        cols: row_floats,
        padded: [rows, row_floats, layers],
        transposed_layout: false,
        copy: copyable(row_floats),
        flat: None,
        zero_rest: false,
        strides: (row_floats, 1),
    }
    .fill();
    fill_texture(be, textures, slot, x, extent, fill)
}

/// Whether a row-major tensor with rows of `row_floats` can be copied straight into a texture:
/// a copy's rows must be a multiple of 256 bytes.
fn copyable(row_floats: u32) -> bool {
    row_floats.is_multiple_of(64)
}

/// How an operand reaches its texture: a copy of its stored rows (`rows` rows of `texels`
/// texels, row-major, layer after layer; the texture's rows from `rows` to its height zeroed
/// where `zero_rest`), or a pack pass of op(X) (`rows` × `cols`, element (i, p) at
/// i·row_stride + p·col_stride).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Fill {
    Copy { texels: u32, rows: u32, zero_rest: bool },
    Pack { rows: u32, cols: u32, row_stride: u32, col_stride: u32 },
}

/// Scratch texture `slot`, at least `extent` = [width, height, layers], filled from `x`.
fn fill_texture(
    be: &GpuBackend,
    textures: &mut ScratchTextures,
    slot: u8,
    x: &GpuTensor,
    extent: [u32; 3],
    fill: Fill,
) -> Result<ScratchTexture> {
    let tex = textures.get(be, slot, extent[0], extent[1], extent[2])?;
    match fill {
        Fill::Copy { texels, rows, zero_rest } => {
            be.copy_to_texture(x, &tex.texture, texels * 16, [texels, rows, extent[2]], 0)?;
            let pad = extent[1] - rows;
            if zero_rest && pad > 0 {
                // from a cleared buffer: a memset and a memcpy on lavapipe, where a pack pass
                // loads every element lane by lane
                let zeros = be.zeros(&[(texels * 4 * pad * extent[2]) as usize])?;
                be.copy_to_texture(
                    &zeros,
                    &tex.texture,
                    texels * 16,
                    [texels, pad, extent[2]],
                    rows,
                )?;
            }
        }
        Fill::Pack { rows, cols, row_stride, col_stride } => {
            pack(be, x, rows, cols, row_stride, col_stride, rows * cols, extent, &tex.view)?
        }
    }
    Ok(tex)
}

/// Records the texture matmul. Each operand reaches its texture by a plain copy (a memcpy on
/// lavapipe) where its stored layout is one the kernel reads, else by a pack pass:
/// - A untransposed, rows of K: the default layout (texel (x, i) = A(i, 4x ..)).
/// - A transposed (op(A) = Aᵀ, A stored K × M): copied in the A_KMAJOR layout.
/// - B untransposed (stored K × N): the default layout.
/// - B transposed (op(B) = Bᵀ, B stored N × K): copied in the B_NMAJOR layout.
///
/// A copy leaves the texture's padding as it was, so it is used only where K needs no padding
/// (stale K padding in both operands could multiply garbage into C), except for untransposed B,
/// whose K padding rows the copy zeroes (A is then packed, with zeros in its K padding: f_δ's
/// first convolution, K = 33, packed its [33, 3840] columns in 0.96 ms of a loaded step); stale
/// rows past M or columns past N reach only the rows and columns of C that are not stored. The backward
/// matmuls (dX = dY·Wᵀ, dW = Xᵀ·dY) are the transposed cases, so at the models' sizes no
/// operand is packed.
#[allow(clippy::too_many_arguments)]
fn record_texture(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    bias: Option<&GpuTensor>,
    c: &GpuTensor,
    flags: u32,
    row_sums: Option<&GpuTensor>,
    epilogue: Epilogue<'_>,
) -> Result<()> {
    let Some((d, flags)) = texture_plan(be, d, ta, tb, flags) else {
        return Err(Error::shape(
            "matmul",
            format!("{}×{}×{} (batch {}) exceeds the texture limits", d.m, d.k, d.n, d.batch),
        ));
    };
    let d = &d;
    let t = texture_extents(be, d).expect("texture_plan returns dims that fit");
    let (m, n, k) = (d.m as u32, d.n as u32, d.k as u32);
    let side = be.limits().max_texture_dimension_2d;
    let k_unpadded = k == t.kp;
    let a_copy = k_unpadded && copyable(if ta == Transpose::No { k } else { m });
    // untransposed B is copied with its K padding zeroed (`Fill::Copy::zero_rest`)
    let b_copy = (k_unpadded || tb == Transpose::No)
        && copyable(if tb == Transpose::No { n } else { k })
        && (tb == Transpose::No || t.np <= side);
    // stored as [M, K] or [K, M], and [K, N] or [N, K]
    let a_stored = if ta == Transpose::No { (m, k) } else { (k, m) };
    let b_stored = if tb == Transpose::No { (k, n) } else { (n, k) };
    let a_flat = (!a_copy).then(|| FlatOperand::of(be, a, t.a_layers, a_stored)).flatten();
    let b_flat = (!b_copy).then(|| FlatOperand::of(be, b, t.b_layers, b_stored)).flatten();
    let a_kmajor = (a_copy || a_flat.is_some()) && ta == Transpose::Yes;
    let b_nmajor = (b_copy || b_flat.is_some()) && tb == Transpose::Yes;
    // held until the dispatch is recorded
    let mut textures = be.scratch_textures();
    let [(a_row, a_col), (b_row, b_col)] = operand_strides(ta, tb, m, n, k);
    // op(A) is m × k; op(B) is laid out as k × n (texel (x, k) = op(B)(k, 4x ..))
    let (a_extent, a_fill) = OperandPlan {
        rows: m,
        cols: k,
        padded: [t.mp, t.kp, t.a_layers],
        transposed_layout: a_kmajor,
        copy: a_copy,
        flat: a_flat,
        zero_rest: false,
        strides: (a_row, a_col),
    }
    .fill();
    let (b_extent, b_fill) = OperandPlan {
        rows: k,
        cols: n,
        padded: [t.kp, t.np, t.b_layers],
        transposed_layout: b_nmajor,
        copy: b_copy,
        flat: b_flat,
        zero_rest: true,
        strides: (b_row, b_col),
    }
    .fill();
    // whether nothing was recorded since the previous texture matmul's dispatch, so that its
    // textures still hold what it filled them with
    let unchanged_since = be.commands_recorded();
    let a_tex = reuse_or_fill(be, &mut textures, 0, a, a_extent, a_fill, unchanged_since)?;
    let b_tex = reuse_or_fill(be, &mut textures, 1, b, b_extent, b_fill, unchanged_since)?;
    let sum_batch = flags & FLAG_SUM_BATCH != 0;
    let params = MatmulTextureParams {
        m,
        n,
        k_texels: t.kp / 4,
        flags,
        batch: d.batch as u32,
        a_layer_step: (!d.a_broadcast) as u32,
        b_layer_step: (!d.b_broadcast) as u32,
        c_batch_stride: m * n,
        act_slope: epilogue.activation().map_or(0.0, |(act, _)| act.slope()),
        a_flat_texels: a_flat.map_or(0, |f| f.row_texels),
        a_flat_rows: a_flat.map_or(0, |f| f.rows),
        b_flat_texels: b_flat.map_or(0, |f| f.row_texels),
        b_flat_rows: b_flat.map_or(0, |f| f.rows),
        ..MatmulTextureParams::NOT_A_CONVOLUTION
    };
    let groups =
        [t.np / 4 / TEXTURE_LANES, t.mp / TEXTURE_TILE, if sum_batch { 1 } else { d.batch as u32 }];
    let operands = [(a, a_tex, a_extent, a_fill), (b, b_tex, b_extent, b_fill)];
    let layouts = [
        OperandLayout { transposed: a_kmajor, flat: a_flat.is_some() },
        OperandLayout { transposed: b_nmajor, flat: b_flat.is_some() },
    ];
    dispatch_texture(
        be,
        &mut textures,
        layouts,
        &params,
        groups,
        operands,
        bias,
        c,
        row_sums,
        epilogue,
    )
}

/// How the texture kernel reads an operand: in the A_KMAJOR / B_NMAJOR layout of a transposed
/// one, and in the flat layout ([`FlatOperand`]).
#[derive(Clone, Copy)]
struct OperandLayout {
    transposed: bool,
    flat: bool,
}

/// The texture kernel's flat layout's width in texels (wgsl/matmul_texture.wgsl, FLAT_WIDTH):
/// rows of 256 bytes, which a buffer-to-texture copy needs and the buffer pool allocates in.
const FLAT_WIDTH: u32 = 16;

/// An operand read in the flat layout (A_FLAT, B_FLAT in wgsl/matmul_texture.wgsl): its buffer
/// copied as it is into rows of [`FLAT_WIDTH`] texels, where its stored rows are no multiple of
/// 256 bytes (the pose features' 228 floats) and would otherwise go through a pack pass.
#[derive(Clone, Copy, Debug)]
struct FlatOperand {
    /// texels per stored row
    row_texels: u32,
    /// stored rows
    rows: u32,
}

impl FlatOperand {
    /// The flat layout of `x`, stored as `(rows, row_floats)`, where it applies: one layer, rows
    /// of a multiple of 4 floats, a texture height within the adapter's limit, and a buffer
    /// that holds the last flat row whole (the pool's buffers are multiples of 256 bytes).
    fn of(
        be: &GpuBackend,
        x: &GpuTensor,
        layers: u32,
        (rows, row_floats): (u32, u32),
    ) -> Option<Self> {
        let flat = FlatOperand { row_texels: row_floats / 4, rows };
        let height = flat.height();
        let fits = layers == 1
            && row_floats.is_multiple_of(4)
            && height <= be.limits().max_texture_dimension_2d as u64
            && x.buffer().size() >= height * FLAT_WIDTH as u64 * 16;
        fits.then_some(flat)
    }

    /// The flat texture's height (within the adapter's limit for a [`Self::of`]).
    fn height(&self) -> u64 {
        (self.rows as u64 * self.row_texels as u64).div_ceil(FLAT_WIDTH as u64)
    }
}

/// One texture operand: its tensor, the texture it was filled into, and how.
type FilledOperand<'a> = (&'a GpuTensor, ScratchTexture, [u32; 3], Fill);

/// Records the texture kernel's dispatch over filled operands, and keeps each operand's fill for
/// the next product (`reuse_or_fill`) unless another thread recorded a command beside this
/// dispatch, or this dispatch writes the operand's buffer (as C or the row sums).
#[allow(clippy::too_many_arguments)]
fn dispatch_texture(
    be: &GpuBackend,
    textures: &mut ScratchTextures,
    [a_layout, b_layout]: [OperandLayout; 2],
    params: &MatmulTextureParams,
    groups: [u32; 3],
    [(a, a_tex, a_extent, a_fill), (b, b_tex, b_extent, b_fill)]: [FilledOperand<'_>; 2],
    bias: Option<&GpuTensor>,
    c: &GpuTensor,
    row_sums: Option<&GpuTensor>,
    epilogue: Epilogue<'_>,
) -> Result<()> {
    let bias_buf = bias.map_or(be.placeholder(), |t| t.buffer());
    let before_dispatch = be.commands_recorded();
    let mut id = KernelId::new("matmul_texture", "matmul_texture")
        .with("A_KMAJOR", a_layout.transposed as u8 as f64)
        .with("B_NMAJOR", b_layout.transposed as u8 as f64)
        .with("ROW_SUMS", row_sums.is_some() as u8 as f64);
    // products with neither keep the pipelines (and ids) they had
    if a_layout.flat {
        id = id.with("A_FLAT", 1.0);
    }
    if b_layout.flat {
        id = id.with("B_FLAT", 1.0);
    }
    if epilogue.mode() != 0 {
        id = id.with("EPILOGUE", epilogue.mode() as f64);
    }
    if let Some((act, _)) = epilogue.activation() {
        id = id.with("EPILOGUE_ACT", act.kernel_id() as f64);
    }
    // unused without an activation epilogue: C stands in, as for the row sums
    let act_io = epilogue.activation().map_or(c.buffer(), |(_, t)| t.buffer());
    be.launch_resources(
        &id,
        params,
        &[
            (1, Resource::Texture(&a_tex.view)),
            (2, Resource::Texture(&b_tex.view)),
            (3, Resource::Buffer(bias_buf)),
            (4, Resource::Buffer(c.buffer())),
            // unused without ROW_SUMS: C stands in (a read-write binding, as the placeholder
            // bound read-only for the bias may not be)
            (5, Resource::Buffer(row_sums.map_or(c.buffer(), |t| t.buffer()))),
            (6, Resource::Buffer(act_io)),
        ],
        groups,
    )?;
    let after = before_dispatch + 1;
    let keep = |x: &GpuTensor| {
        be.commands_recorded() == after
            && x.buffer() != c.buffer()
            && row_sums.is_none_or(|r| x.buffer() != r.buffer())
            && !matches!(epilogue, Epilogue::Activation { y, .. } if x.buffer() == y.buffer())
    };
    textures.last_fills = [
        keep(a).then(|| LastFill::new(a_tex, a, a_extent, a_fill, after)),
        keep(b).then(|| LastFill::new(b_tex, b, b_extent, b_fill, after)),
    ];
    Ok(())
}

/// B of an implicit convolution's product (`conv1d::implicit`): a strided buffer
/// [rows, row_texels · 4] of the convolution's input (wgsl/conv1d.wgsl, `stride_pack`), copied
/// into a texture of row_texels × rows texels, and where C's columns and each tap read it.
pub(crate) struct ConvOperand<'a> {
    pub x: &'a GpuTensor,
    /// channels (Cin): each tap's k rows
    pub rows: u32,
    pub row_texels: u32,
    /// column texels of C per batch item (the forward), or k texels of A per item (the weight
    /// gradient)
    pub item_cols: u32,
    /// texels per batch item in x
    pub item_texels: u32,
    /// x's texel for item 0, group 0, tap 0
    pub pos_offset: u32,
    /// texels between taps (the dilation)
    pub tap_step: u32,
}

/// The A of an implicit convolution's product.
pub(crate) enum ConvWeights<'a> {
    /// The forward's and the input gradient's: the weights taps-major, [m, row] row-major with
    /// rows of k floats padded to a multiple of 64.
    Taps(&'a GpuTensor),
    /// The weight gradient's: dy [m, row_texels · 4] in a strided layout (`ConvOperand`'s
    /// fields), whose k texels are the frame groups of the forward's output, item by item.
    StridedDy { dy: &'a GpuTensor, row_texels: u32, item_texels: u32, pos_offset: u32 },
}

/// An implicit convolution's product on the texture kernel: C [m, n] = A [m, k] · op(B).
/// `ConvWeights::Taps`: C's column texels are the output's frame groups, item by item (the
/// forward, and the input gradient as a convolution of dy). `ConvWeights::StridedDy`: C
/// [m, taps · rows] is the weight gradient taps-major (B_NMAJOR), and `row_sums` gets Σ_k A,
/// the bias gradient.
#[allow(clippy::too_many_arguments)]
pub(crate) fn record_conv_texture(
    be: &GpuBackend,
    a: ConvWeights<'_>,
    [m, k, n]: [u32; 3],
    b: &ConvOperand<'_>,
    bias: Option<&GpuTensor>,
    c: &GpuTensor,
    row_sums: Option<&GpuTensor>,
    epilogue: Epilogue<'_>,
) -> Result<()> {
    let weight_gradient = matches!(a, ConvWeights::StridedDy { .. });
    let round = |v: u32, to: u32| v.div_ceil(to) * to;
    let (kp, mp, np) = (round(k, TEXTURE_K_STEP), round(m, TEXTURE_TILE), round(n, TEXTURE_TILE));
    let side = be.limits().max_texture_dimension_2d;
    if !be.subgroup_is(TEXTURE_LANES) || kp / 4 > side || mp > side || b.row_texels > side {
        // (a strided A's rows are checked with B's: `conv1d::implicit`)
        return Err(Error::shape(
            "conv1d",
            format!("implicit product {m}×{k}×{n} exceeds the texture limits"),
        ));
    }
    let mut textures = be.scratch_textures();
    let (a, (a_extent, a_fill), a_item_texels, a_pos_offset) = match a {
        ConvWeights::Taps(w) => {
            // rows of a multiple of 64 floats, copied whole (the kernel reads k texels only)
            let texels = (w.shape()[1] / 4) as u32;
            let fill = Fill::Copy { texels, rows: m, zero_rest: false };
            // k texel kt at texel kt (the identity in the kernel's item mapping)
            (w, ([texels, mp, 1], fill), b.item_cols, 0)
        }
        ConvWeights::StridedDy { dy, row_texels, item_texels, pos_offset } => {
            let fill = Fill::Copy { texels: row_texels, rows: m, zero_rest: false };
            (dy, ([row_texels, mp, 1], fill), item_texels, pos_offset)
        }
    };
    let b_extent = [b.row_texels, b.rows, 1];
    let b_fill = Fill::Copy { texels: b.row_texels, rows: b.rows, zero_rest: false };
    let unchanged_since = be.commands_recorded();
    let a_tex = reuse_or_fill(be, &mut textures, 0, a, a_extent, a_fill, unchanged_since)?;
    let b_tex = reuse_or_fill(be, &mut textures, 1, b.x, b_extent, b_fill, unchanged_since)?;
    let params = MatmulTextureParams {
        m,
        n,
        k_texels: kp / 4,
        flags: if bias.is_some() { FLAG_BIAS | FLAG_ROW_BIAS } else { 0 },
        batch: 1,
        a_layer_step: 0,
        b_layer_step: 0,
        c_batch_stride: m * n,
        item_cols: b.item_cols,
        item_texels: b.item_texels,
        pos_offset: b.pos_offset,
        tap_rows: b.rows,
        tap_step: b.tap_step,
        inv_item_cols: 1.0 / b.item_cols as f32,
        a_item_texels,
        a_pos_offset,
        inv_tap_texels: if weight_gradient { 0.0 } else { 4.0 / b.rows as f32 },
        inv_tap_rows: 1.0 / b.rows as f32,
        ..MatmulTextureParams::NOT_A_CONVOLUTION
    };
    let groups = [np / 4 / TEXTURE_LANES, mp / TEXTURE_TILE, 1];
    let operands = [(a, a_tex, a_extent, a_fill), (b.x, b_tex, b_extent, b_fill)];
    let layouts = [
        OperandLayout { transposed: false, flat: false },
        OperandLayout { transposed: weight_gradient, flat: false },
    ];
    dispatch_texture(
        be,
        &mut textures,
        layouts,
        &params,
        groups,
        operands,
        bias,
        c,
        row_sums,
        epilogue,
    )
}

/// How one texture-matmul operand reaches its texture. The operand is `rows` × `cols` in the
/// kernel's default layout (texel (x, r) = (r, 4x ..)): op(A) as m × k, op(B) as k × n.
/// `padded` is [rows, cols, layers] rounded to the tile.
struct OperandPlan {
    rows: u32,
    cols: u32,
    padded: [u32; 3],
    /// the A_KMAJOR / B_NMAJOR layout (texel (x, c) = (4x .., c)): always a copy
    transposed_layout: bool,
    copy: bool,
    /// the flat layout: also a copy
    flat: Option<FlatOperand>,
    /// whether a default-layout copy zeroes the rows past `rows` (untransposed B's K padding)
    zero_rest: bool,
    /// the pack pass's (row, col) strides in the stored operand
    strides: (u32, u32),
}

impl OperandPlan {
    /// The texture's extent and its fill.
    fn fill(&self) -> ([u32; 3], Fill) {
        let [rows_p, cols_p, layers] = self.padded;
        let (rows, cols) = (self.rows, self.cols);
        if let Some(flat) = self.flat {
            let height = flat.height() as u32;
            return (
                [FLAT_WIDTH, height, 1],
                Fill::Copy { texels: FLAT_WIDTH, rows: height, zero_rest: false },
            );
        }
        if self.transposed_layout {
            return (
                [rows_p / 4, cols_p, layers],
                Fill::Copy { texels: rows / 4, rows: cols, zero_rest: false },
            );
        }
        let fill = if self.copy {
            Fill::Copy { texels: cols / 4, rows, zero_rest: self.zero_rest }
        } else {
            let (row_stride, col_stride) = self.strides;
            Fill::Pack { rows, cols, row_stride, col_stride }
        };
        ([cols_p / 4, rows_p, layers], fill)
    }
}

/// Scratch texture `slot` filled from `x`, or the one the previous texture matmul filled the
/// same way from the same buffer where nothing was recorded in between (`unchanged_since`:
/// the recorder's count now). A linear layer's backward reads dy in the same texture layout for
/// dW = dyᵀ·x and then dX = dy·W, and a self-attention's three projections read x alike, so
/// the second copy of the operand is skipped (a memcpy on lavapipe, with its workers idle).
fn reuse_or_fill(
    be: &GpuBackend,
    textures: &mut ScratchTextures,
    slot: usize,
    x: &GpuTensor,
    extent: [u32; 3],
    fill: Fill,
    unchanged_since: u64,
) -> Result<ScratchTexture> {
    if let Some(last) = &textures.last_fills[slot] {
        if last.holds(x, extent, &fill, unchanged_since) {
            return Ok(last.texture.clone());
        }
    }
    fill_texture(be, textures, slot as u8, x, extent, fill)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Variant {
    Scalar,
    Vec4,
    Tiled,
    Texture,
    /// f16 operands, f32 sums (wgsl/matmul_f16.wgsl): only where [`KernelChoice::f16_matmul`]
    /// asks for it, never chosen by the autotuner (it changes the numbers, not only the time).
    F16,
}

impl Variant {
    fn name(self) -> &'static str {
        match self {
            Variant::Scalar => "scalar",
            Variant::Vec4 => "vec4",
            Variant::Tiled => "tiled",
            Variant::Texture => "texture",
            Variant::F16 => "f16",
        }
    }
    fn parse(s: &str) -> Option<Variant> {
        [Variant::Scalar, Variant::Vec4, Variant::Tiled, Variant::Texture]
            .into_iter()
            .find(|v| v.name() == s)
    }
}

pub(crate) fn record(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    bias: Option<&GpuTensor>,
    c: &GpuTensor,
    flags: u32,
) -> Result<()> {
    let variant = chosen_variant(be, d, ta, tb, a, b, flags)?;
    record_variant(be, variant, d, ta, tb, a, b, bias, c, flags)
}

/// The kernel that runs this product here.
fn chosen_variant(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    flags: u32,
) -> Result<Variant> {
    if d.batch > 65535 && flags & FLAG_SUM_BATCH == 0 {
        return Err(Error::shape("matmul", format!("batch {} exceeds 65535", d.batch)));
    }
    Ok(match be.kernels().matmul {
        _ if be.kernels().f16_matmul => Variant::F16,
        MatmulChoice::Scalar => Variant::Scalar,
        MatmulChoice::Vec4 if vec4_ok(d, ta) => Variant::Vec4,
        MatmulChoice::Vec4 => Variant::Scalar,
        MatmulChoice::Tiled => Variant::Tiled,
        MatmulChoice::Texture => texture_choice(be, d, ta, tb, flags),
        MatmulChoice::Autotune => tuned_variant(be, d, ta, tb, a, b, flags)?,
    })
}

/// The kernel under [`MatmulChoice::Texture`]: for enough work, a narrow product's buffer kernel
/// or else the texture kernel where its textures fit (in chunks if need be: [`texture_plan`]);
/// otherwise vec4 where sizes allow, else
/// scalar.
fn texture_choice(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    flags: u32,
) -> Variant {
    if d.work() >= be.kernels().texture_min_work {
        if let Some(v) = narrow_variant(be, d, ta) {
            return v;
        }
        if texture_plan(be, d, ta, tb, flags).is_some() {
            return Variant::Texture;
        }
    }
    if vec4_ok(d, ta) {
        Variant::Vec4
    } else {
        Variant::Scalar
    }
}

/// The buffer kernel that beats the texture kernel on a narrow product, if any, for CPU-type
/// adapters. The texture kernel pads M, N and K to 32, so where one of them is small most of its
/// work is padding and its packs cost as much as the product. Measured on lavapipe (2 cores,
/// 2026-12-23, two rounds, GFLOP/s; batch × m×k×n), texture / vec4 / scalar:
/// - M ≤ 16: 16×80×29184 (a graph conv's temporal conv as im2col) 2.9–3.6 / 3.3–5.0 / 3.4–6.4;
///   16×29184×80 NT (its weight gradient) 1.5–2.2 / 1.7: a buffer kernel.
/// - N or M ≤ 8: 64 × 64×16×8 0.73–0.77 / 0.92–1.12 / 0.75–0.98; 64 × 8×64×16 0.95–1.02 /
///   1.1–1.3 / 1.9–2.1: the scalar kernel.
/// - K ≤ 8, texture / vec4 / scalar: 64 × 64×8×16 (the manifold's attention) 0.81–0.94 /
///   1.4–1.5 / 1.0–1.1: vec4.
/// - N in 9..=16 with M > 8 now stays on textures: 64 × 64×64×16 5.9–6.1 / 2.7–3.2; 64 ×
///   80×80×16 (attention's P·V at head width 16) 2.5–2.6 / 2.6–2.7; 29184×48×12 2.1–4.0 /
///   2.1–3.4. So do batched products with small K: 64 × 80×16×80 (attention's scores) 3.4–4.6 /
///   1.8–1.9; 32 × 80×32×80 5.4–6.9 / 2.3–2.4. (Before the texture kernel read storage
///   textures and stored vec4s, vec4 won all of these: 64 × 80×16×80 4.0 against 7.6.)
fn narrow_variant(be: &GpuBackend, d: &MatmulDims, ta: Transpose) -> Option<Variant> {
    if !be.kernels().narrow_on_buffer_kernels {
        return None;
    }
    if d.n <= 8 || (d.n <= 16 && d.m <= 8) {
        return Some(Variant::Scalar);
    }
    if d.k <= 8 {
        return Some(if vec4_ok(d, ta) { Variant::Vec4 } else { Variant::Scalar });
    }
    (d.m <= 16 && vec4_ok(d, ta)).then_some(Variant::Vec4)
}

/// The autotune's pick for this shape bucket, measuring the candidates on first sight: each runs
/// once to warm up and three times timed, on the real inputs into a scratch output.
fn tuned_variant(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    flags: u32,
) -> Result<Variant> {
    let key = format!(
        "matmul m{} n{} k{} {}{} batch{}{}",
        bucket(d.m),
        bucket(d.n),
        bucket(d.k),
        if ta == Transpose::Yes { "T" } else { "N" },
        if tb == Transpose::Yes { "T" } else { "N" },
        bucket(d.batch),
        if vec4_ok(d, ta) { "" } else { " unaligned" }
    );
    if let Some(v) = be.autotune().get(&key).as_deref().and_then(Variant::parse) {
        return Ok(v);
    }
    let mut candidates = vec![Variant::Scalar, Variant::Tiled];
    if vec4_ok(d, ta) {
        candidates.push(Variant::Vec4);
    }
    if texture_ok(be, d) {
        candidates.push(Variant::Texture);
    }
    let scratch_shape =
        if flags & FLAG_SUM_BATCH != 0 { vec![d.m, d.n] } else { vec![d.batch, d.m, d.n] };
    let scratch = be.empty(&scratch_shape, "autotune scratch")?;
    let timed_flags = flags & FLAG_SUM_BATCH;
    let mut best = (f64::INFINITY, Variant::Scalar);
    for v in candidates {
        record_variant(be, v, d, ta, tb, a, b, None, &scratch, timed_flags)?;
        be.wait_idle()?;
        let start = Instant::now();
        for _ in 0..3 {
            record_variant(be, v, d, ta, tb, a, b, None, &scratch, timed_flags)?;
        }
        be.wait_idle()?;
        let t = start.elapsed().as_secs_f64();
        if t < best.0 {
            best = (t, v);
        }
    }
    be.autotune().put(key, best.1.name());
    Ok(best.1)
}

fn record_tiled(
    be: &GpuBackend,
    d: &MatmulDims,
    params: &MatmulParams,
    a: &GpuTensor,
    b: &GpuTensor,
    bias: Option<&GpuTensor>,
    c: &GpuTensor,
    flags: u32,
) -> Result<()> {
    let z = if flags & FLAG_SUM_BATCH != 0 { 1 } else { d.batch as u32 };
    let groups = [(d.n as u32).div_ceil(64), (d.m as u32).div_ceil(64), z];
    let bias_buf = bias.map_or(be.placeholder(), |t| t.buffer());
    be.launch(
        &KernelId::new("matmul_tiled", "matmul_tiled"),
        params,
        &[(1, a.buffer()), (2, b.buffer()), (3, bias_buf), (4, c.buffer())],
        groups,
    )
}

#[allow(clippy::too_many_arguments)]
fn record_variant(
    be: &GpuBackend,
    variant: Variant,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    bias: Option<&GpuTensor>,
    c: &GpuTensor,
    flags: u32,
) -> Result<()> {
    if let Some(chunks) = split_k_chunks(d, variant, flags) {
        return record_split_k(be, d, ta, tb, a, b, c, flags, chunks);
    }
    match variant {
        Variant::Vec4 => return record_vec4(be, d, ta, tb, a, b, bias, c, flags),
        Variant::Texture => {
            return record_texture(be, d, ta, tb, a, b, bias, c, flags, None, Epilogue::None)
        }
        _ => {}
    }
    let (m, n, k) = (d.m as u32, d.n as u32, d.k as u32);
    let [(a_row, a_col), (b_row, b_col)] = operand_strides(ta, tb, m, n, k);
    let a_batch = if d.a_broadcast { 0 } else { m * k };
    let b_batch = if d.b_broadcast { 0 } else { k * n };
    let params = MatmulParams {
        m,
        n,
        k,
        flags,
        a_row_stride: a_row,
        a_col_stride: a_col,
        b_row_stride: b_row,
        b_col_stride: b_col,
        a_batch_stride: a_batch,
        b_batch_stride: b_batch,
        c_batch_stride: m * n,
        batch: d.batch as u32,
    };
    if variant == Variant::Tiled {
        return record_tiled(be, d, &params, a, b, bias, c, flags);
    }
    let bias_buf = bias.map_or(be.placeholder(), |t| t.buffer());
    let per_group = TILE * WG_SIDE;
    let z = if flags & FLAG_SUM_BATCH != 0 { 1 } else { d.batch as u32 };
    let groups = [n.div_ceil(per_group), m.div_ceil(per_group), z];
    if variant == Variant::F16 {
        let (a16, b16) = (to_f16(be, a)?, to_f16(be, b)?);
        return be.launch(
            &KernelId::new("matmul_f16", "matmul_f16"),
            &params,
            &[(1, a16.buffer()), (2, b16.buffer()), (3, bias_buf), (4, c.buffer())],
            groups,
        );
    }
    be.launch(
        &KernelId::new("matmul", "matmul"),
        &params,
        &[(1, a.buffer()), (2, b.buffer()), (3, bias_buf), (4, c.buffer())],
        groups,
    )
}

/// The chunks of K a buffer kernel's product runs in, where its C is at most one workgroup's
/// tile and K is long: a narrow layer's weight gradient (dW = dyᵀ·x over every frame of a batch,
/// f_δ's last layer: [2 × 3840]·[3840 × 32]) otherwise runs in one workgroup, which lavapipe
/// gives to one thread. None for other products, for bias and row-bias flags, and for batches.
fn split_k_chunks(d: &MatmulDims, variant: Variant, flags: u32) -> Option<usize> {
    let tile = (TILE * WG_SIDE) as usize;
    let plain = flags & !FLAG_ACCUMULATE == 0;
    let buffer_kernel = matches!(variant, Variant::Scalar | Variant::Vec4);
    if !plain || !buffer_kernel || d.batch != 1 || d.m > tile || d.n > tile || d.k < 1024 {
        return None;
    }
    [16, 8, 4].into_iter().find(|&c| d.k.is_multiple_of(c) && d.k / c >= 128)
}

/// C (+)= op(A)·op(B) as `chunks` partial products over equal chunks of K (a batch of the
/// scalar kernel, whose strides pick each chunk out of A and B), summed into C.
#[allow(clippy::too_many_arguments)]
fn record_split_k(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    c: &GpuTensor,
    flags: u32,
    chunks: usize,
) -> Result<()> {
    let (m, n, k) = (d.m as u32, d.n as u32, d.k as u32);
    let kc = k / chunks as u32;
    // strides in the whole operands; chunk s starts at p = s·kc
    let [(a_row, a_col), (b_row, b_col)] = operand_strides(ta, tb, m, n, k);
    let params = MatmulParams {
        m,
        n,
        k: kc,
        flags: 0,
        a_row_stride: a_row,
        a_col_stride: a_col,
        b_row_stride: b_row,
        b_col_stride: b_col,
        a_batch_stride: kc * a_col,
        b_batch_stride: kc * b_row,
        c_batch_stride: m * n,
        batch: chunks as u32,
    };
    let partials = be.empty(&[chunks, d.m, d.n], "split-K partial products")?;
    let per_group = TILE * WG_SIDE;
    be.launch(
        &KernelId::new("matmul", "matmul"),
        &params,
        &[(1, a.buffer()), (2, b.buffer()), (3, be.placeholder()), (4, partials.buffer())],
        [n.div_ceil(per_group), m.div_ceil(per_group), chunks as u32],
    )?;
    let c_flat = be.reshape(c, &[d.m * d.n])?;
    be.sum_outer_inner(&partials, chunks, d.m * d.n, 1, &c_flat, flags & FLAG_ACCUMULATE != 0)
}

/// An f16 copy of `x` (two values to a 32-bit word), for the f16 matmul.
fn to_f16(be: &GpuBackend, x: &GpuTensor) -> Result<GpuTensor> {
    let n = x.numel();
    let packed = be.empty(&[n.div_ceil(2)], "f16 matmul operand")?;
    let params = MatmulParams { m: n as u32, ..Default::default() };
    be.launch(
        &KernelId::new("matmul_f16", "to_f16"),
        &params,
        &[(5, x.buffer()), (6, packed.buffer())],
        be.grid_elementwise(n),
    )?;
    Ok(packed)
}

impl MatmulOps for GpuBackend {
    fn matmul(
        &self,
        a: &GpuTensor,
        ta: Transpose,
        b: &GpuTensor,
        tb: Transpose,
        bias: Option<&GpuTensor>,
    ) -> Result<GpuTensor> {
        let d = matmul_dims("matmul", a.shape(), ta, b.shape(), tb)?;
        if let Some(bias) = bias {
            expect_shape("matmul", "bias", bias.shape(), &[d.n])?;
        }
        let c = self.empty(&matmul_out_shape(a.shape(), b.shape(), &d), "matmul output")?;
        let flags = if bias.is_some() { FLAG_BIAS } else { 0 };
        record(self, &d, ta, tb, a, b, bias, &c, flags)?;
        Ok(c)
    }

    fn matmul_accumulate(
        &self,
        a: &GpuTensor,
        ta: Transpose,
        b: &GpuTensor,
        tb: Transpose,
        c: &GpuTensor,
    ) -> Result<()> {
        let d = matmul_dims("matmul_accumulate", a.shape(), ta, b.shape(), tb)?;
        let (flags, _) = accumulate_flags("matmul_accumulate", &d, c)?;
        record(self, &d, ta, tb, a, b, None, c, flags)
    }

    fn matmul_accumulate_row_sums(
        &self,
        a: &GpuTensor,
        ta: Transpose,
        b: &GpuTensor,
        tb: Transpose,
        c: &GpuTensor,
        sums: &GpuTensor,
    ) -> Result<()> {
        let d = matmul_dims("matmul_accumulate_row_sums", a.shape(), ta, b.shape(), tb)?;
        expect_row_sums(&d, sums.shape())?;
        let (flags, sum_batch) = accumulate_flags("matmul_accumulate_row_sums", &d, c)?;
        let variant = chosen_variant(self, &d, ta, tb, a, b, flags)?;
        // the texture kernel sums each A item once into one set of rows: one C from one A, or
        // a batch summed into one C with an A per item
        let one_c = d.batch == 1 || (sum_batch && !d.a_broadcast);
        if variant == Variant::Texture && one_c {
            return record_texture(
                self,
                &d,
                ta,
                tb,
                a,
                b,
                None,
                c,
                flags,
                Some(sums),
                Epilogue::None,
            );
        }
        record_variant(self, variant, &d, ta, tb, a, b, None, c, flags)?;
        add_row_sums(self, a, ta, &d, sums)
    }

    fn matmul_activation(
        &self,
        a: &GpuTensor,
        ta: Transpose,
        b: &GpuTensor,
        tb: Transpose,
        bias: Option<&GpuTensor>,
        act: Activation,
    ) -> Result<(GpuTensor, GpuTensor)> {
        let d = matmul_dims("matmul_activation", a.shape(), ta, b.shape(), tb)?;
        if let Some(bias) = bias {
            expect_shape("matmul_activation", "bias", bias.shape(), &[d.n])?;
        }
        let flags = if bias.is_some() { FLAG_BIAS } else { 0 };
        if !fuses_epilogue(self, &d, ta, tb, a, b, flags)? {
            return matmul_activation_composed(self, a, ta, b, tb, bias, act);
        }
        let shape = matmul_out_shape(a.shape(), b.shape(), &d);
        let z = self.empty(&shape, "matmul output (pre-activation)")?;
        let y = self.empty(&shape, "matmul output (activated)")?;
        let epilogue = Epilogue::Activation { act, y: &y };
        record_texture(self, &d, ta, tb, a, b, bias, &z, flags, None, epilogue)?;
        Ok((z, y))
    }

    fn matmul_activation_grad(
        &self,
        a: &GpuTensor,
        ta: Transpose,
        b: &GpuTensor,
        tb: Transpose,
        z: &GpuTensor,
        act: Activation,
    ) -> Result<GpuTensor> {
        let d = matmul_dims("matmul_activation_grad", a.shape(), ta, b.shape(), tb)?;
        let shape = matmul_out_shape(a.shape(), b.shape(), &d);
        expect_shape("matmul_activation_grad", "z", z.shape(), &shape)?;
        if !fuses_epilogue(self, &d, ta, tb, a, b, 0)? {
            return matmul_activation_grad_composed(self, a, ta, b, tb, z, act);
        }
        let dz = self.empty(&shape, "matmul activation gradient")?;
        let epilogue = Epilogue::ActivationGrad { act, z };
        record_texture(self, &d, ta, tb, a, b, None, &dz, 0, None, epilogue)?;
        Ok(dz)
    }
}

/// Whether this product runs on the texture kernel with an activation epilogue: the kernel
/// chosen for it is the texture kernel (never under f16 matmuls), and N is a multiple of 4 (the
/// epilogue sits in the kernel's vec4 store of C).
fn fuses_epilogue(
    be: &GpuBackend,
    d: &MatmulDims,
    ta: Transpose,
    tb: Transpose,
    a: &GpuTensor,
    b: &GpuTensor,
    flags: u32,
) -> Result<bool> {
    Ok(d.n.is_multiple_of(4) && chosen_variant(be, d, ta, tb, a, b, flags)? == Variant::Texture)
}

/// The flags of C += op(A)·op(B) into `c`, and whether C sums the batch (a 2-D C under a
/// batched product).
fn accumulate_flags(op: &'static str, d: &MatmulDims, c: &GpuTensor) -> Result<(u32, bool)> {
    let sum_batch = check_accumulate_target(op, d, c.shape())?;
    Ok((FLAG_ACCUMULATE | if sum_batch && d.batch > 1 { FLAG_SUM_BATCH } else { 0 }, sum_batch))
}

/// `C = op(A)·op(B) + bias[row]` for the convolution lowering: bias indexed by the row of C
/// (an output channel) rather than by its column.
pub(crate) fn matmul_row_bias(
    be: &GpuBackend,
    a: &GpuTensor,
    ta: Transpose,
    b: &GpuTensor,
    tb: Transpose,
    bias: Option<&GpuTensor>,
) -> Result<GpuTensor> {
    let d = matmul_dims("conv1d (as matmul)", a.shape(), ta, b.shape(), tb)?;
    if let Some(bias) = bias {
        expect_shape("conv1d (as matmul)", "bias", bias.shape(), &[d.m])?;
    }
    let c = be.empty(&matmul_out_shape(a.shape(), b.shape(), &d), "conv1d output")?;
    let flags = if bias.is_some() { FLAG_BIAS | FLAG_ROW_BIAS } else { 0 };
    record(be, &d, ta, tb, a, b, bias, &c, flags)?;
    Ok(c)
}
