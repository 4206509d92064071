//! Launcher for wgsl/conv1d.wgsl. Convolutions are lowered to matmul through a column buffer
//! (im2col) wherever that buffer fits one storage binding: the matmul kernels run several times
//! faster than the direct kernels (measured on lavapipe: 0.44 GFLOP/s direct at f_δ's shapes).
//! On the texture matmul, channel-major convolutions with 32-channel multiples skip the column
//! buffer: the product reads x itself at each tap's shift (`implicit`). The direct kernels
//! remain for inputs too large to lower. The bias gradient is a reduction over
//! batch and time.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use super::layout::swap01;
use super::matmul::{matmul_row_bias, record_conv_texture, ConvOperand, ConvWeights, Epilogue};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::gpu::MatmulChoice;
use crate::backend::ops::conv1d::{
    conv1d_backward_through_composed, conv1d_dims, conv1d_residual_composed, Conv1dDims, Padding,
    SAVED_COLUMNS_MAX_BYTES,
};
use crate::backend::{
    expect_shape, Activation, Conv1dOps, Conv1dSpec, ConvLayout, ElementwiseOps, InputGrad,
    MatmulOps, ReduceOps, TensorMeta, TensorOps, Transpose,
};
use crate::error::{Error, Result};

super::uniform!(Conv1dParams mirrors "conv1d"::"Params" {
    batch: u32, c_in: u32, c_out: u32, time: u32, kernel: u32, dilation: u32,
    /// 0 zero, 1 reflect
    padding: u32,
    /// 1: has bias; 2: x and dx channel-major; 4: col2im and fold_borders add into dx; 8:
    /// im2col mirrors the taps
    flags: u32,
    /// im2col's frames per output row and the shift of its source frames; fold_borders' frames
    /// per input row and where frame 0 sits in it
    out_time: u32, in_shift: i32, _pad0: u32, _pad1: u32,
});

const FLAG_BIAS: u32 = 1;
const FLAG_CHANNEL_MAJOR: u32 = 2;
const FLAG_ADD_INTO: u32 = 4;
const FLAG_MIRRORED_TAPS: u32 = 8;

/// The flag that tells the kernels x's layout.
fn layout_flag(spec: Conv1dSpec) -> u32 {
    match spec.layout {
        ConvLayout::BatchMajor => 0,
        ConvLayout::ChannelMajor => FLAG_CHANNEL_MAJOR,
    }
}

fn params(d: &Conv1dDims, spec: Conv1dSpec, flags: u32) -> Conv1dParams {
    Conv1dParams {
        batch: d.batch as u32,
        c_in: d.c_in as u32,
        c_out: d.c_out as u32,
        time: d.time as u32,
        kernel: d.kernel as u32,
        dilation: spec.dilation as u32,
        padding: spec.padding.kernel_id(),
        flags: flags | layout_flag(spec),
        out_time: d.time as u32,
        ..Default::default()
    }
}

/// Whether the convolution is lowered to matmul: its column buffer [Cin·K, B·T] fits one
/// binding (and the adapter's kernel choice lowers convolutions).
fn lowers(be: &GpuBackend, d: &Conv1dDims) -> bool {
    let n = d.batch * d.time * d.c_in * d.kernel;
    (n * 4) as u64 <= be.limits().max_storage_buffer_binding_size && be.kernels().conv_as_matmul
}

/// Whether channel-major x is its own column buffer: a 1-wide kernel reads each frame itself.
fn x_is_columns(d: &Conv1dDims, spec: Conv1dSpec) -> bool {
    d.kernel == 1 && spec.layout == ConvLayout::ChannelMajor
}

/// The column buffer [Cin·K, B·T] where the convolution [`lowers`], else None (use the direct
/// kernels).
fn im2col(
    be: &GpuBackend,
    x: &GpuTensor,
    d: &Conv1dDims,
    spec: Conv1dSpec,
) -> Result<Option<GpuTensor>> {
    if !lowers(be, d) {
        return Ok(None);
    }
    let shape = [d.c_in * d.kernel, d.batch * d.time];
    if x_is_columns(d, spec) {
        return Ok(Some(be.reshape(x, &shape)?));
    }
    let cols = be.empty(&shape, "conv1d columns")?;
    launch_im2col(be, x, &cols, d, spec, params(d, spec, 0))?;
    Ok(Some(cols))
}

/// The widest tap span (frames from the first tap to the last) that `im2col4_taps` takes: its
/// window holds WINDOW = 8 vec4s.
const IM2COL_WINDOW_FRAMES: usize = 24;

/// Records im2col of `x` into `cols` with `p` (the forward's, or the transposed product's with
/// its shifted, mirrored taps): all of a row's taps in one invocation where T and the output
/// length are multiples of 4 and the taps fit its window, else one invocation per tap.
fn launch_im2col(
    be: &GpuBackend,
    x: &GpuTensor,
    cols: &GpuTensor,
    d: &Conv1dDims,
    spec: Conv1dSpec,
    p: Conv1dParams,
) -> Result<()> {
    let four = d.time.is_multiple_of(4) && p.out_time.is_multiple_of(4);
    let bindings = [(1, x.buffer()), (5, cols.buffer())];
    if four && (d.kernel - 1) * spec.dilation <= IM2COL_WINDOW_FRAMES {
        let id = KernelId::new("conv1d", "im2col4_taps")
            .with("TAPS", d.kernel as f64)
            .with("DILATION", spec.dilation as f64)
            .with("MIRRORED", (p.flags & FLAG_MIRRORED_TAPS != 0) as u8 as f64);
        return be.launch(&id, &p, &bindings, grid_1d(d.batch * d.c_in, 64));
    }
    be.launch(
        &KernelId::new("conv1d", if four { "im2col4" } else { "im2col" }),
        &p,
        &bindings,
        grid_1d(d.batch * d.c_in * d.kernel, 64),
    )
}

/// Whether dL/dx goes through the transposed product (`input_grad_transposed`) rather than
/// dcols = Wᵀ·dy and col2im: where Cin fills a 32-row tile of the texture kernel, the product
/// [Cin, Cout·K]·[Cout·K, B·(T + 2·reach)] has K times fewer rows of output than dcols
/// [Cin·K, Cout]·[Cout, B·T] for about the same work. Measured on lavapipe (f_δ's residual
/// layers, 32 channels, K = 5, B·T = 3840): the dcols product took 3.3 ms in a step's profile
/// against 1.75 ms for the forward-shaped one, and col2im 2.0 ms.
fn transposed_input_grad(be: &GpuBackend, d: &Conv1dDims, spec: Conv1dSpec) -> bool {
    let ext = extended_frames(d, spec);
    let cols = (d.c_out * d.kernel * d.batch * ext * 4) as u64;
    d.kernel > 1 && d.c_in >= 32 && cols <= be.limits().max_storage_buffer_binding_size
}

/// Frames from an output frame to its first tap's (and, the kernel being odd, to its last's).
fn reach(d: &Conv1dDims, spec: Conv1dSpec) -> usize {
    (d.kernel / 2) * spec.dilation
}

/// The padded frames -reach .. T-1+reach that the transposed product covers, rounded up to a
/// multiple of 4 where T is one (the four-frame kernels' rows then start on vec4 boundaries).
fn extended_frames(d: &Conv1dDims, spec: Conv1dSpec) -> usize {
    let ext = d.time + 2 * reach(d, spec);
    if d.time.is_multiple_of(4) {
        ext.next_multiple_of(4)
    } else {
        ext
    }
}

/// dL/dx of a lowered convolution as a convolution of dy: e = W'·cols'(dy), with W' = w as
/// [Cin, Cout·K] (w with its two leading axes swapped) and cols' the zero-padded columns of dy
/// with mirrored taps over the padded frames -reach .. T-1+reach; then frame s of dx gathers e
/// at s and, with reflect padding, at the padded frames that read s (`fold_borders`).
fn input_grad_transposed(
    be: &GpuBackend,
    d: &Conv1dDims,
    spec: Conv1dSpec,
    w: &GpuTensor,
    dy: &GpuTensor,
    dx: &GpuTensor,
    add_into: bool,
) -> Result<()> {
    let reach = reach(d, spec) as i32;
    let ext = extended_frames(d, spec);
    let four = d.time.is_multiple_of(4);
    // dy's columns: dy has Cout channels, read with zero padding
    let cols = be.empty(&[d.c_out * d.kernel, d.batch * ext], "conv1d transposed columns")?;
    let dy_dims = Conv1dDims { c_in: d.c_out, c_out: d.c_in, ..*d };
    let im2col_params = Conv1dParams {
        padding: Padding::Zero.kernel_id(),
        flags: layout_flag(spec) | FLAG_MIRRORED_TAPS,
        out_time: ext as u32,
        in_shift: -reach,
        ..params(&dy_dims, spec, 0)
    };
    launch_im2col(be, dy, &cols, &dy_dims, spec, im2col_params)?;
    let w_swapped = swap01(be, w)?;
    let w_t = be.reshape(&w_swapped, &[d.c_in, d.c_out * d.kernel])?;
    let e = be.matmul(&w_t, Transpose::No, &cols, Transpose::No, None)?;
    let fold_params = Conv1dParams {
        flags: layout_flag(spec) | if add_into { FLAG_ADD_INTO } else { 0 },
        out_time: ext as u32,
        in_shift: -reach,
        ..params(d, spec, 0)
    };
    be.launch(
        &KernelId::new("conv1d", if four { "fold_borders4" } else { "fold_borders" }),
        &fold_params,
        &[(4, e.buffer()), (5, dx.buffer())],
        grid_1d(d.batch * d.c_in, 64),
    )
}

super::uniform!(StridedParams mirrors "conv1d"::"StridedParams" {
    channels: u32, batch: u32, time: u32,
    /// S = T / 4: frame t of an item is component t / S of its texel t % S
    item_cols: u32,
    /// S + 2·halo
    item_texels: u32,
    halo: u32,
    /// stride_pack: texels per channel, 0 zero / 1 reflect padding
    row_texels: u32, padding: u32,
    /// unstride: 1 add into dst, 2 fold the reflected frames back
    flags: u32,
    reach: u32,
    inv_item_texels: f32,
    /// unstride with a residual sum: the LeakyReLU slope
    act_slope: f32,
});

const UNSTRIDE_ADD_INTO: u32 = 1;
const UNSTRIDE_FOLD: u32 = 2;
const WEIGHTS_TAPS_MAJOR: u32 = 16;
const WEIGHTS_TRANSPOSED_MIRRORED: u32 = 32;

/// Implicit convolution: the texture matmul reads x through a strided texture at each tap's
/// shift (wgsl/conv1d.wgsl, `stride_pack`; `ConvOperand` in ./matmul.rs) instead of from
/// im2col's columns, which hold every frame K times and cost lavapipe a per-lane store for
/// each. Texel u of batch item b holds frames u, u+S, u+2S, u+3S (S = T/4), so a tap's shift
/// of the four frames a lane of the kernel reads is a shift of whole texels. Taken for
/// channel-major convolutions on the texture kernel where each product's taps fill whole steps
/// of its k loop (Cin and Cout multiples of 32) and T is a multiple of 4: f_δ's residual layers.
fn implicit(be: &GpuBackend, d: &Conv1dDims, spec: Conv1dSpec) -> bool {
    spec.layout == ConvLayout::ChannelMajor
        && d.kernel > 1
        && d.c_in.is_multiple_of(32)
        && d.c_out.is_multiple_of(32)
        && d.time.is_multiple_of(4)
        && reach(d, spec) < d.time
        && be.subgroup_is(super::matmul::TEXTURE_LANES)
        && be.kernels().conv_as_matmul
        && be.kernels().matmul == MatmulChoice::Texture
        && !be.kernels().f16_matmul
        && [Geometry::forward(d, spec).row_texels, Geometry::input_grad(d, spec).1.row_texels]
            .iter()
            .all(|&w| w <= be.limits().max_texture_dimension_2d)
}

/// A strided layout of [channels, B, T] (see `implicit`): items of `item_texels` texels, frame
/// group 0 of item b at texel b·item_texels + halo.
#[derive(Clone, Copy, Debug)]
struct Geometry {
    item_cols: u32,
    item_texels: u32,
    halo: u32,
    row_texels: u32,
}

impl Geometry {
    fn new(batch: usize, time: usize, halo: usize, slack_items: usize) -> Geometry {
        let s = time / 4;
        let item_texels = s + 2 * halo;
        Geometry {
            item_cols: s as u32,
            item_texels: item_texels as u32,
            halo: halo as u32,
            // rows of a multiple of 16 texels (256 bytes), so that a copy fills the texture
            row_texels: ((batch + slack_items) * item_texels).next_multiple_of(16) as u32,
        }
    }
    /// x's, for the forward and the weight gradient: a halo of the taps' reach. The weight
    /// gradient's k loop runs over the frame groups padded to a multiple of 8 texels, so x has
    /// zero items past the last for those k (zero in dy) to read.
    fn forward(d: &Conv1dDims, spec: Conv1dSpec) -> Geometry {
        Geometry::new(d.batch, d.time, reach(d, spec), Geometry::k_spare_items(d))
    }
    /// The zero items past the last that the weight gradient's k loop reads.
    fn k_spare_items(d: &Conv1dDims) -> usize {
        7usize.div_ceil(d.time / 4) + 1
    }
    /// The input gradient as a convolution of dy: its output (over the padded frames where
    /// reflect padding folds them back) and dy's layout, whose halo covers the output's and the
    /// taps' reach.
    fn input_grad(d: &Conv1dDims, spec: Conv1dSpec) -> (Geometry, Geometry) {
        let reach = reach(d, spec);
        let out_halo = if spec.padding == Padding::Reflect { reach } else { 0 };
        (
            Geometry::new(d.batch, d.time, out_halo, 0),
            Geometry::new(d.batch, d.time, out_halo + reach, Geometry::k_spare_items(d)),
        )
    }
    /// The kernel's `pos_offset` for an output with halo `out_halo` read from this layout: the
    /// texel that the first tap reads for item 0's frame group 0 (this halo, less the output's,
    /// less the reach to the first tap).
    fn pos_offset(&self, out_halo: u32, first_tap: u32) -> u32 {
        self.halo - out_halo - first_tap
    }
    /// `x` in this layout as the implicit product's B, for C's columns in items of
    /// `out_cols` frame groups with halo `out_halo`.
    fn operand<'a>(
        &self,
        x: &'a GpuTensor,
        rows: usize,
        out_cols: u32,
        out_halo: u32,
        d: &Conv1dDims,
        spec: Conv1dSpec,
    ) -> ConvOperand<'a> {
        ConvOperand {
            x,
            rows: rows as u32,
            row_texels: self.row_texels,
            item_cols: out_cols,
            item_texels: self.item_texels,
            pos_offset: self.pos_offset(out_halo, reach(d, spec) as u32),
            tap_step: spec.dilation as u32,
        }
    }
    /// The strided kernels' uniform for `channels` rows of this layout.
    fn params(&self, channels: usize, d: &Conv1dDims) -> StridedParams {
        StridedParams {
            channels: channels as u32,
            batch: d.batch as u32,
            time: d.time as u32,
            item_cols: self.item_cols,
            item_texels: self.item_texels,
            halo: self.halo,
            row_texels: self.row_texels,
            inv_item_texels: 1.0 / self.item_texels as f32,
            ..Default::default()
        }
    }
}

/// x [channels, B, T] (channel-major) in strided layout `g`, as [channels, row_texels · 4].
/// With `through` = (act, z), x ⊙ act'(z) in that layout (z shaped as x): dy of a residual
/// branch from dL/d(the sum).
fn stride_pack(
    be: &GpuBackend,
    x: &GpuTensor,
    channels: usize,
    d: &Conv1dDims,
    g: Geometry,
    padding: Padding,
    through: Option<(Activation, &GpuTensor)>,
) -> Result<GpuTensor> {
    let out = be.empty(&[channels, g.row_texels as usize * 4], "conv1d strided input")?;
    let p = StridedParams {
        padding: padding.kernel_id(),
        act_slope: through.map_or(0.0, |(act, _)| act.slope()),
        ..g.params(channels, d)
    };
    let mut id = KernelId::new("conv1d", "stride_pack");
    if let Some((act, _)) = through {
        id = id.with("THROUGH", 1.0).with("THROUGH_ACT", act.kernel_id() as f64);
    }
    // z is in every stride_pack pipeline's layout: without it x stands in
    let z = through.map_or(x, |(_, z)| z);
    be.launch(
        &id,
        &p,
        &[(1, x.buffer()), (2, z.buffer()), (5, out.buffer())],
        [g.row_texels.div_ceil(64), channels as u32, 1],
    )?;
    Ok(out)
}

/// A residual branch's sum, formed as its convolution's output y is unstrided:
/// `sum` = `skip` + act(y), skip and sum shaped as y.
#[derive(Clone, Copy)]
struct ResidualSum<'a> {
    skip: &'a GpuTensor,
    act: Activation,
    sum: &'a GpuTensor,
}

/// A product's output e [channels, 4 · B · item_texels] over strided layout `g`
/// into dst [channels, B, T], added where `add_into`, with the reflected frames folded back
/// where `fold_reach` is Some, and a residual sum beside it where `residual` is Some.
#[allow(clippy::too_many_arguments)]
fn unstride(
    be: &GpuBackend,
    e: &GpuTensor,
    channels: usize,
    d: &Conv1dDims,
    g: Geometry,
    fold_reach: Option<usize>,
    dst: &GpuTensor,
    add_into: bool,
    residual: Option<ResidualSum<'_>>,
) -> Result<()> {
    let p = StridedParams {
        flags: if add_into { UNSTRIDE_ADD_INTO } else { 0 }
            | if fold_reach.is_some() { UNSTRIDE_FOLD } else { 0 },
        reach: fold_reach.unwrap_or(0) as u32,
        act_slope: residual.map_or(0.0, |r| r.act.slope()),
        ..g.params(channels, d)
    };
    let mut id = KernelId::new("conv1d", "unstride");
    if let Some(r) = residual {
        id = id.with("RESIDUAL", 1.0).with("RESIDUAL_ACT", r.act.kernel_id() as f64);
    }
    // the skip and the sum are in every unstride pipeline's layout: without them e and dst
    // stand in (read-only and read-write bindings, as those are)
    let (skip, sum) = residual.map_or((e, dst), |r| (r.skip, r.sum));
    be.launch(
        &id,
        &p,
        &[(1, skip.buffer()), (4, e.buffer()), (5, dst.buffer()), (6, sum.buffer())],
        grid_1d(channels * d.batch, 64),
    )
}

/// w [Cout, Cin, K] rearranged into the implicit product's A by wgsl/conv1d.wgsl's
/// `weight_taps` (`mode`: taps-major [Cout, K, Cin] for the forward, or the input gradient's
/// [Cin, K, Cout] with the taps mirrored), in rows of K·(channels) floats padded to a multiple of
/// 64, which are copied into the matmul's texture (the padding is never read).
fn weights_as_product(
    be: &GpuBackend,
    d: &Conv1dDims,
    w: &GpuTensor,
    mode: u32,
) -> Result<GpuTensor> {
    let (rows, k) = match mode {
        WEIGHTS_TAPS_MAJOR => (d.c_out, d.kernel * d.c_in),
        _ => (d.c_in, d.kernel * d.c_out),
    };
    let row = k.next_multiple_of(64);
    let out = be.empty(&[rows, row], "conv1d taps-major weights")?;
    let p = Conv1dParams {
        c_in: d.c_in as u32,
        c_out: d.c_out as u32,
        kernel: d.kernel as u32,
        flags: mode,
        out_time: row as u32,
        ..Default::default()
    };
    be.launch(
        &KernelId::new("conv1d", "weight_taps"),
        &p,
        &[(2, w.buffer()), (5, out.buffer())],
        [(d.c_in as u32).div_ceil(64), d.c_out as u32, 1],
    )?;
    Ok(out)
}

/// The implicit forward: y [Cout, B, T] and x in its strided layout, kept for the backward;
/// with `residual`, its sum beside y.
fn implicit_forward(
    be: &GpuBackend,
    x: &GpuTensor,
    w: &GpuTensor,
    bias: Option<&GpuTensor>,
    d: &Conv1dDims,
    spec: Conv1dSpec,
    residual: Option<ResidualSum<'_>>,
) -> Result<(GpuTensor, GpuTensor)> {
    let g = Geometry::forward(d, spec);
    let x_strided = stride_pack(be, x, d.c_in, d, g, spec.padding, None)?;
    let a = weights_as_product(be, d, w, WEIGHTS_TAPS_MAJOR)?;
    let n = 4 * d.batch * g.item_cols as usize;
    let e = be.empty(&[d.c_out, n], "conv1d strided output")?;
    let b = g.operand(&x_strided, d.c_in, g.item_cols, 0, d, spec);
    let dims = [d.c_out as u32, (d.kernel * d.c_in) as u32, n as u32];
    record_conv_texture(be, ConvWeights::Taps(&a), dims, &b, bias, &e, None, Epilogue::None)?;
    let y = be.empty(&[d.c_out, d.batch, d.time], "conv1d output")?;
    let g_out = Geometry::new(d.batch, d.time, 0, 0);
    unstride(be, &e, d.c_out, d, g_out, None, &y, false, residual)?;
    Ok((y, x_strided))
}

/// The implicit backward: dW (+ db) from dy and x's strided layout (`saved`, the implicit
/// forward's, or packed again from x), and dx as a convolution of dy with the mirrored,
/// transposed weights. With `through` = (act, z), dy is the given one ⊙ act'(z), formed as it
/// is laid out; that needs dw (without it the bias gradient sums dy itself).
#[allow(clippy::too_many_arguments)]
fn implicit_backward(
    be: &GpuBackend,
    x: &GpuTensor,
    saved: Option<&GpuTensor>,
    w: &GpuTensor,
    dy: &GpuTensor,
    d: &Conv1dDims,
    spec: Conv1dSpec,
    dw: Option<&GpuTensor>,
    dbias: Option<&GpuTensor>,
    dx: Option<(&GpuTensor, bool)>,
    through: Option<(Activation, &GpuTensor)>,
) -> Result<()> {
    if through.is_some() && dw.is_none() {
        return Err(Error::Invalid("implicit_backward through an activation needs dw".into()));
    }
    if dw.is_none() {
        if let Some(db) = dbias {
            be.sum_outer_inner(dy, 1, d.c_out, d.batch * d.time, db, true)?;
        }
        if dx.is_none() {
            return Ok(());
        }
    }
    // dy in the input gradient's strided layout, which the weight gradient reads too
    let (out_g, dy_g) = Geometry::input_grad(d, spec);
    let dy_strided = stride_pack(be, dy, d.c_out, d, dy_g, Padding::Zero, through)?;
    if let Some(dw) = dw {
        // dW [Cout, K, Cin] = dy · (x at each tap's shift)ᵀ, summed over the frame groups
        let g = Geometry::forward(d, spec);
        let x_strided = match saved {
            Some(s) => {
                let want = [d.c_in, g.row_texels as usize * 4];
                expect_shape("conv1d_backward", "saved strided input", s.shape(), &want)?;
                s.clone()
            }
            None => stride_pack(be, x, d.c_in, d, g, spec.padding, None)?,
        };
        let b = g.operand(&x_strided, d.c_in, g.item_cols, 0, d, spec);
        let a = ConvWeights::StridedDy {
            dy: &dy_strided,
            row_texels: dy_g.row_texels,
            item_texels: dy_g.item_texels,
            pos_offset: dy_g.halo,
        };
        // the product [Cout, K·Cin] is taps-major; its store adds it into dw [Cout, Cin, K]
        let n = d.kernel * d.c_in;
        // k: the frame groups (the kernel pads them to its k step; dy is zero past them)
        let dims = [d.c_out as u32, 4 * d.batch as u32 * g.item_cols, n as u32];
        record_conv_texture(be, a, dims, &b, None, dw, dbias, Epilogue::AddTapsMajor)?;
    }
    let Some((dx, add_into)) = dx else { return Ok(()) };
    // e over the output's frames (and the padded ones reflect padding folds back) =
    // Σ_taps W'·dy at the mirrored taps' shifts, dy zero outside its frames
    let a = weights_as_product(be, d, w, WEIGHTS_TRANSPOSED_MIRRORED)?;
    let b = dy_g.operand(&dy_strided, d.c_out, out_g.item_texels, out_g.halo, d, spec);
    let n = 4 * d.batch * out_g.item_texels as usize;
    let e = be.empty(&[d.c_in, n], "conv1d strided input gradient")?;
    let dims = [d.c_in as u32, (d.kernel * d.c_out) as u32, n as u32];
    record_conv_texture(be, ConvWeights::Taps(&a), dims, &b, None, &e, None, Epilogue::None)?;
    let fold = (spec.padding == Padding::Reflect).then_some(reach(d, spec));
    unstride(be, &e, d.c_in, d, out_g, fold, dx, add_into, None)
}

/// Whether a forward keeps `cols` (im2col's columns or the implicit form's strided x) for its
/// backward: at most [`SAVED_COLUMNS_MAX_BYTES`].
fn fits_saved(cols: &GpuTensor) -> bool {
    cols.shape().iter().product::<usize>() * 4 <= SAVED_COLUMNS_MAX_BYTES
}

/// The tensors of a backward, for its shape checks.
struct BackwardTensors<'a> {
    x: &'a GpuTensor,
    w: &'a GpuTensor,
    dy: &'a GpuTensor,
    dw: Option<&'a GpuTensor>,
    dbias: Option<&'a GpuTensor>,
    dx: InputGrad<'a, GpuTensor>,
}

/// The backward's dims, after checking every gradient's shape against x, w and the spec.
fn backward_dims(
    op: &'static str,
    t: &BackwardTensors<'_>,
    spec: Conv1dSpec,
) -> Result<Conv1dDims> {
    let d = conv1d_dims(op, t.x.shape(), t.w.shape(), spec)?;
    expect_shape(op, "dy", t.dy.shape(), &spec.layout.shape(d.batch, d.c_out, d.time))?;
    if let Some(dw) = t.dw {
        expect_shape(op, "dw", dw.shape(), t.w.shape())?;
    }
    if let Some(db) = t.dbias {
        expect_shape(op, "dbias", db.shape(), &[d.c_out])?;
    }
    if let InputGrad::AddTo(into) = t.dx {
        expect_shape(op, "dx", into.shape(), t.x.shape())?;
    }
    Ok(d)
}

/// The spec's convolution in the batch-major layout, for the direct kernels.
fn batch_major(spec: Conv1dSpec) -> Conv1dSpec {
    Conv1dSpec { layout: ConvLayout::BatchMajor, ..spec }
}

/// The forward, and the im2col columns where it lowered x to them.
fn conv1d_forward(
    be: &GpuBackend,
    x: &GpuTensor,
    w: &GpuTensor,
    bias: Option<&GpuTensor>,
    spec: Conv1dSpec,
) -> Result<(GpuTensor, Option<GpuTensor>)> {
    let d = conv1d_dims("conv1d", x.shape(), w.shape(), spec)?;
    if let Some(b) = bias {
        expect_shape("conv1d", "bias", b.shape(), &[d.c_out])?;
    }
    if implicit(be, &d, spec) {
        let (y, x_strided) = implicit_forward(be, x, w, bias, &d, spec, None)?;
        return Ok((y, Some(x_strided)));
    }
    if let Some(cols) = im2col(be, x, &d, spec)? {
        let w2 = be.reshape(w, &[d.c_out, d.c_in * d.kernel])?;
        let y = matmul_row_bias(be, &w2, Transpose::No, &cols, Transpose::No, bias)?;
        let y = be.reshape(&y, &[d.c_out, d.batch, d.time])?;
        let y = match spec.layout {
            ConvLayout::BatchMajor => swap01(be, &y)?,
            ConvLayout::ChannelMajor => y,
        };
        return Ok((y, Some(cols)));
    }
    if spec.layout == ConvLayout::ChannelMajor {
        // the direct kernel reads batch-major x: transpose around it
        let (y, _) = conv1d_forward(be, &swap01(be, x)?, w, bias, batch_major(spec))?;
        return Ok((swap01(be, &y)?, None));
    }
    let y = be.empty(&[d.batch, d.c_out, d.time], "conv1d output")?;
    let bias_buf = bias.map_or(be.placeholder(), |b| b.buffer());
    be.launch(
        &KernelId::new("conv1d", "conv1d_forward"),
        &params(&d, spec, if bias.is_some() { FLAG_BIAS } else { 0 }),
        &[(1, x.buffer()), (2, w.buffer()), (3, bias_buf), (5, y.buffer())],
        grid_1d(d.batch * d.c_out * d.time, 64),
    )?;
    Ok((y, None))
}

/// Where dx goes: a new tensor (false), or the one given to add into (true).
fn dx_target(
    be: &GpuBackend,
    x: &GpuTensor,
    mode: InputGrad<'_, GpuTensor>,
) -> Result<Option<(GpuTensor, bool)>> {
    Ok(match mode {
        InputGrad::New => Some((be.empty(x.shape(), "conv1d dx")?, false)),
        InputGrad::AddTo(t) => Some((t.clone(), true)),
        InputGrad::Skip => None,
    })
}

impl Conv1dOps for GpuBackend {
    fn conv1d(
        &self,
        x: &GpuTensor,
        w: &GpuTensor,
        bias: Option<&GpuTensor>,
        spec: Conv1dSpec,
    ) -> Result<GpuTensor> {
        Ok(conv1d_forward(self, x, w, bias, spec)?.0)
    }

    fn conv1d_saving(
        &self,
        x: &GpuTensor,
        w: &GpuTensor,
        bias: Option<&GpuTensor>,
        spec: Conv1dSpec,
    ) -> Result<(GpuTensor, Option<GpuTensor>)> {
        let (y, cols) = conv1d_forward(self, x, w, bias, spec)?;
        Ok((y, cols.filter(fits_saved)))
    }

    fn conv1d_residual_saving(
        &self,
        x: &GpuTensor,
        w: &GpuTensor,
        bias: Option<&GpuTensor>,
        spec: Conv1dSpec,
        act: Activation,
    ) -> Result<(GpuTensor, GpuTensor, Option<GpuTensor>)> {
        let d = conv1d_dims("conv1d_residual_saving", x.shape(), w.shape(), spec)?;
        if let Some(b) = bias {
            expect_shape("conv1d_residual_saving", "bias", b.shape(), &[d.c_out])?;
        }
        if !(implicit(self, &d, spec) && d.c_in == d.c_out) {
            return conv1d_residual_composed(self, x, w, bias, spec, act);
        }
        let sum = self.empty(x.shape(), "residual sum")?;
        let residual = ResidualSum { skip: x, act, sum: &sum };
        let (y, x_strided) = implicit_forward(self, x, w, bias, &d, spec, Some(residual))?;
        Ok((y, sum, Some(x_strided).filter(fits_saved)))
    }

    fn conv1d_backward_through(
        &self,
        x: &GpuTensor,
        saved: Option<&GpuTensor>,
        w: &GpuTensor,
        d_sum: &GpuTensor,
        (act, z): (Activation, &GpuTensor),
        spec: Conv1dSpec,
        dw: Option<&GpuTensor>,
        dbias: Option<&GpuTensor>,
        dx_mode: InputGrad<'_, GpuTensor>,
    ) -> Result<Option<GpuTensor>> {
        let grads = BackwardTensors { x, w, dy: d_sum, dw, dbias, dx: dx_mode };
        let d = backward_dims("conv1d_backward_through", &grads, spec)?;
        expect_shape("conv1d_backward_through", "z", z.shape(), d_sum.shape())?;
        if !(implicit(self, &d, spec) && dw.is_some()) {
            let through = (act, z);
            return conv1d_backward_through_composed(
                self, x, saved, w, d_sum, through, spec, dw, dbias, dx_mode,
            );
        }
        let target = dx_target(self, x, dx_mode)?;
        let dx = target.as_ref().map(|(t, add_into)| (t, *add_into));
        let through = Some((act, z));
        implicit_backward(self, x, saved, w, d_sum, &d, spec, dw, dbias, dx, through)?;
        Ok(target.and_then(|(dx, add_into)| (!add_into).then_some(dx)))
    }

    fn conv1d_backward(
        &self,
        x: &GpuTensor,
        saved: Option<&GpuTensor>,
        w: &GpuTensor,
        dy: &GpuTensor,
        spec: Conv1dSpec,
        dw: Option<&GpuTensor>,
        dbias: Option<&GpuTensor>,
        dx_mode: InputGrad<'_, GpuTensor>,
    ) -> Result<Option<GpuTensor>> {
        let grads = BackwardTensors { x, w, dy, dw, dbias, dx: dx_mode };
        let d = backward_dims("conv1d_backward", &grads, spec)?;
        if implicit(self, &d, spec) {
            let target = dx_target(self, x, dx_mode)?;
            let dx = target.as_ref().map(|(t, add_into)| (t, *add_into));
            implicit_backward(self, x, saved, w, dy, &d, spec, dw, dbias, dx, None)?;
            return Ok(target.and_then(|(dx, add_into)| (!add_into).then_some(dx)));
        }
        let lowered = lowers(self, &d);
        if !lowered && spec.layout == ConvLayout::ChannelMajor {
            // the direct kernels read batch-major tensors: transpose around them
            let dx = self.conv1d_backward(
                &swap01(self, x)?,
                None,
                w,
                &swap01(self, dy)?,
                batch_major(spec),
                dw,
                dbias,
                match dx_mode {
                    InputGrad::Skip => InputGrad::Skip,
                    _ => InputGrad::New,
                },
            )?;
            let Some(dx) = dx else { return Ok(None) };
            let dx = swap01(self, &dx)?;
            if let InputGrad::AddTo(t) = dx_mode {
                self.accumulate(t, &dx, 1.0)?;
                return Ok(None);
            }
            return Ok(Some(dx));
        }
        // a lowered convolution's weight gradient sums the bias gradient beside it
        if let (Some(db), false) = (dbias, lowered && dw.is_some()) {
            match spec.layout {
                ConvLayout::BatchMajor => {
                    self.sum_outer_inner(dy, d.batch, d.c_out, d.time, db, true)?
                }
                ConvLayout::ChannelMajor => {
                    self.sum_outer_inner(dy, 1, d.c_out, d.batch * d.time, db, true)?
                }
            }
        }
        if lowered {
            let w2 = self.reshape(w, &[d.c_out, d.c_in * d.kernel])?;
            // dy as [Cout, B·T], the product's layout
            let dy2 = match spec.layout {
                ConvLayout::BatchMajor => swap01(self, dy)?,
                ConvLayout::ChannelMajor => dy.clone(),
            };
            let dy2 = self.reshape(&dy2, &[d.c_out, d.batch * d.time])?;
            // dw needs the columns of x: the forward's where it kept them; frozen weights
            // need neither
            if let Some(dw) = dw {
                let cols = match saved {
                    Some(cols) => {
                        expect_shape(
                            "conv1d_backward",
                            "saved columns",
                            cols.shape(),
                            &[d.c_in * d.kernel, d.batch * d.time],
                        )?;
                        cols.clone()
                    }
                    None => im2col(self, x, &d, spec)?.ok_or_else(|| {
                        Error::Invalid(
                            "conv1d_backward: the columns of a lowered convolution".into(),
                        )
                    })?,
                };
                let dw2 = self.reshape(dw, &[d.c_out, d.c_in * d.kernel])?;
                // dW += dy·colsᵀ, and db += Σ_(b, t) dy: the row sums of dy as [Cout, B·T]
                match dbias {
                    Some(db) => self.matmul_accumulate_row_sums(
                        &dy2,
                        Transpose::No,
                        &cols,
                        Transpose::Yes,
                        &dw2,
                        db,
                    )?,
                    None => {
                        self.matmul_accumulate(&dy2, Transpose::No, &cols, Transpose::Yes, &dw2)?
                    }
                }
            }
            if x_is_columns(&d, spec) {
                // dcols = Wᵀ·dy is dx itself
                let cols_shape = [d.c_in, d.batch * d.time];
                return match dx_mode {
                    InputGrad::New => {
                        let dx = self.matmul(&w2, Transpose::Yes, &dy2, Transpose::No, None)?;
                        Ok(Some(self.reshape(&dx, x.shape())?))
                    }
                    InputGrad::AddTo(t) => {
                        let into = self.reshape(t, &cols_shape)?;
                        self.matmul_accumulate(&w2, Transpose::Yes, &dy2, Transpose::No, &into)?;
                        Ok(None)
                    }
                    InputGrad::Skip => Ok(None),
                };
            }
            let Some((dx, add_into)) = dx_target(self, x, dx_mode)? else { return Ok(None) };
            if transposed_input_grad(self, &d, spec) {
                input_grad_transposed(self, &d, spec, w, dy, &dx, add_into)?;
                return Ok((!add_into).then_some(dx));
            }
            let dcols = self.matmul(&w2, Transpose::Yes, &dy2, Transpose::No, None)?;
            self.launch(
                &KernelId::new(
                    "conv1d",
                    if d.time.is_multiple_of(4) { "col2im4" } else { "col2im" },
                ),
                &params(&d, spec, if add_into { FLAG_ADD_INTO } else { 0 }),
                &[(4, dcols.buffer()), (5, dx.buffer())],
                grid_1d(d.batch * d.c_in, 64),
            )?;
            return Ok((!add_into).then_some(dx));
        }
        let p = params(&d, spec, 0);
        let target = dx_target(self, x, dx_mode)?;
        if let Some((dx, add_into)) = &target {
            let out = if *add_into { self.empty(x.shape(), "conv1d dx")? } else { dx.clone() };
            self.launch(
                &KernelId::new("conv1d", "conv1d_backward_input"),
                &p,
                &[(2, w.buffer()), (4, dy.buffer()), (5, out.buffer())],
                grid_1d(d.batch * d.c_in * d.time, 64),
            )?;
            if *add_into {
                self.accumulate(dx, &out, 1.0)?;
            }
        }
        if let Some(dw) = dw {
            self.launch(
                &KernelId::new("conv1d", "conv1d_backward_weight"),
                &p,
                &[(1, x.buffer()), (4, dy.buffer()), (5, dw.buffer())],
                grid_1d(d.c_out * d.c_in * d.kernel, 64),
            )?;
        }
        Ok(target.and_then(|(dx, add_into)| (!add_into).then_some(dx)))
    }
}
