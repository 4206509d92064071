//! Temporal 1-D convolution over [batch, channels, time] (or [channels, batch, time]), stride 1,
//! "same" output length.
use super::super::{Activation, ActivationOps, TensorOps};
use crate::error::{Error, Result};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Padding {
    Zero,
    /// PyTorch's `padding_mode="reflect"`: x[-i] = x[i], x[T-1+i] = x[T-1-i].
    Reflect,
}

impl Padding {
    pub fn kernel_id(self) -> u32 {
        match self {
            Padding::Zero => 0,
            Padding::Reflect => 1,
        }
    }
}

/// How a convolution's input and output are laid out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ConvLayout {
    /// [batch, channels, time], PyTorch's.
    #[default]
    BatchMajor,
    /// [channels, batch, time]: the layout a lowered convolution's product reads and writes
    /// (columns b·T + t), so a stack of convolutions in it runs no transposes between layers,
    /// and a 1-wide kernel needs no column buffer at all.
    ChannelMajor,
}

impl ConvLayout {
    /// Where the frames of (batch item b, channel c) start, for `batch` items of `channels`.
    pub fn row_start(
        self,
        b: usize,
        c: usize,
        batch: usize,
        channels: usize,
        time: usize,
    ) -> usize {
        match self {
            ConvLayout::BatchMajor => (b * channels + c) * time,
            ConvLayout::ChannelMajor => (c * batch + b) * time,
        }
    }
    /// The shape of `batch` items of `channels` over `time` frames.
    pub fn shape(self, batch: usize, channels: usize, time: usize) -> [usize; 3] {
        match self {
            ConvLayout::BatchMajor => [batch, channels, time],
            ConvLayout::ChannelMajor => [channels, batch, time],
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv1dSpec {
    pub padding: Padding,
    pub dilation: usize,
    pub layout: ConvLayout,
}

impl Conv1dSpec {
    /// Dilation 1, batch-major.
    pub fn new(padding: Padding) -> Self {
        Conv1dSpec { padding, dilation: 1, layout: ConvLayout::BatchMajor }
    }
}

impl Default for Conv1dSpec {
    fn default() -> Self {
        Conv1dSpec::new(Padding::Zero)
    }
}

/// What `conv1d_backward` does with dL/dx.
#[derive(Debug)]
pub enum InputGrad<'a, T> {
    /// Returns it as a new tensor.
    New,
    /// Adds it into this tensor (x's shape) and returns nothing: a residual block's gradient
    /// sums its branch and its skip this way without an add of its own.
    AddTo(&'a T),
    /// Computes none (the first layer of a net, whose input needs no gradient).
    Skip,
}

// by hand: a derive would ask T: Copy, and only the reference is copied
impl<T> Clone for InputGrad<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for InputGrad<'_, T> {}

/// Resolved sizes of a conv1d call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv1dDims {
    pub batch: usize,
    pub c_in: usize,
    pub c_out: usize,
    pub time: usize,
    pub kernel: usize,
}

pub trait Conv1dOps: TensorOps {
    /// x [B, Cin, T], w [Cout, Cin, K] (K odd), bias [Cout] → y [B, Cout, T]; x [Cin, B, T] →
    /// y [Cout, B, T] with `spec.layout` channel-major.
    fn conv1d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        spec: Conv1dSpec,
    ) -> Result<Self::Tensor>;
    /// conv1d for a forward whose backward follows: also returns what `conv1d_backward` can
    /// reuse instead of recomputing (the GPU backend keeps its im2col columns, where they take
    /// at most [`SAVED_COLUMNS_MAX_BYTES`]). The default keeps nothing.
    fn conv1d_saving(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        spec: Conv1dSpec,
    ) -> Result<(Self::Tensor, Option<Self::Tensor>)> {
        Ok((self.conv1d(x, w, bias, spec)?, None))
    }
    /// [`Self::conv1d_saving`] of a residual branch with Cin = Cout: y = conv(x) and
    /// x + act(y), returned as (y, sum, saved). The GPU's implicit convolutions form the sum as
    /// they lay y out, where an add-activation pass would load y back.
    fn conv1d_residual_saving(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        spec: Conv1dSpec,
        act: Activation,
    ) -> Result<(Self::Tensor, Self::Tensor, Option<Self::Tensor>)>
    where
        Self: ActivationOps,
    {
        conv1d_residual_composed(self, x, w, bias, spec, act)
    }
    /// [`Self::conv1d_backward`] with dy = d ⊙ act'(z): the backward of a residual branch
    /// x + act(z), z = conv(x) ([`Self::conv1d_residual_saving`]), from d = dL/d(the sum). The
    /// GPU's implicit convolutions apply act' as they lay dy out for their products, where an
    /// activation-backward pass would store dy first.
    #[allow(clippy::too_many_arguments)]
    fn conv1d_backward_through(
        &self,
        x: &Self::Tensor,
        saved: Option<&Self::Tensor>,
        w: &Self::Tensor,
        d: &Self::Tensor,
        (act, z): (Activation, &Self::Tensor),
        spec: Conv1dSpec,
        dw: Option<&Self::Tensor>,
        dbias: Option<&Self::Tensor>,
        dx: InputGrad<'_, Self::Tensor>,
    ) -> Result<Option<Self::Tensor>>
    where
        Self: ActivationOps,
    {
        conv1d_backward_through_composed(self, x, saved, w, d, (act, z), spec, dw, dbias, dx)
    }
    /// dL/dx as `dx` asks (returned for [`InputGrad::New`], else None), and adds dL/dw into `dw`
    /// and dL/dbias into `dbias`, each where given (`None` for frozen weights, whose gradients
    /// then are not computed). `saved` is what `conv1d_saving` returned for this x and spec, if
    /// anything.
    #[allow(clippy::too_many_arguments)]
    fn conv1d_backward(
        &self,
        x: &Self::Tensor,
        saved: Option<&Self::Tensor>,
        w: &Self::Tensor,
        dy: &Self::Tensor,
        spec: Conv1dSpec,
        dw: Option<&Self::Tensor>,
        dbias: Option<&Self::Tensor>,
        dx: InputGrad<'_, Self::Tensor>,
    ) -> Result<Option<Self::Tensor>>;
}

/// [`Conv1dOps::conv1d_residual_saving`] as the convolution and then an add-activation pass: the
/// CPU reference's, and the GPU's where the convolution is not implicit.
pub fn conv1d_residual_composed<B: Conv1dOps + ActivationOps + ?Sized>(
    be: &B,
    x: &B::Tensor,
    w: &B::Tensor,
    bias: Option<&B::Tensor>,
    spec: Conv1dSpec,
    act: Activation,
) -> Result<(B::Tensor, B::Tensor, Option<B::Tensor>)> {
    let (y, saved) = be.conv1d_saving(x, w, bias, spec)?;
    let sum = be.add_activation(act, x, &y)?;
    Ok((y, sum, saved))
}

/// [`Conv1dOps::conv1d_backward_through`] as an activation-backward pass and then the
/// convolution's backward: the CPU reference's, and the GPU's where the convolution is not
/// implicit.
#[allow(clippy::too_many_arguments)]
pub fn conv1d_backward_through_composed<B: Conv1dOps + ActivationOps + ?Sized>(
    be: &B,
    x: &B::Tensor,
    saved: Option<&B::Tensor>,
    w: &B::Tensor,
    d: &B::Tensor,
    (act, z): (Activation, &B::Tensor),
    spec: Conv1dSpec,
    dw: Option<&B::Tensor>,
    dbias: Option<&B::Tensor>,
    dx: InputGrad<'_, B::Tensor>,
) -> Result<Option<B::Tensor>> {
    let dy = be.activation_backward(act, z, d)?;
    be.conv1d_backward(x, saved, w, &dy, spec, dw, dbias, dx)
}

/// The largest im2col column buffer a training forward keeps for its backward (16 MiB). Keeping
/// it saves lowering x again (f_δ's step: 5 of its 10 im2col dispatches) at the cost of K
/// times the input's memory until the backward; larger ones are recomputed, so that the memory
/// peak of big models does not grow.
pub const SAVED_COLUMNS_MAX_BYTES: usize = 16 << 20;

/// Shape check shared by both backends.
pub fn conv1d_dims(
    op: &'static str,
    x: &[usize],
    w: &[usize],
    spec: Conv1dSpec,
) -> Result<Conv1dDims> {
    let bad = |why: String| Error::shape(op, format!("x {x:?}, w {w:?}: {why}"));
    if x.len() != 3 || w.len() != 3 {
        return Err(bad(match spec.layout {
            ConvLayout::BatchMajor => "x must be [B, Cin, T] and w [Cout, Cin, K]".into(),
            ConvLayout::ChannelMajor => "x must be [Cin, B, T] and w [Cout, Cin, K]".into(),
        }));
    }
    let (batch, c_in) = match spec.layout {
        ConvLayout::BatchMajor => (x[0], x[1]),
        ConvLayout::ChannelMajor => (x[1], x[0]),
    };
    if c_in != w[1] {
        return Err(bad(format!("x has {c_in} channels, w expects {}", w[1])));
    }
    if w[2].is_multiple_of(2) {
        return Err(bad(format!("kernel size {} is even; only odd sizes keep the length", w[2])));
    }
    if spec.dilation == 0 {
        return Err(bad("dilation must be at least 1".into()));
    }
    let pad = (w[2] / 2) * spec.dilation;
    if spec.padding == Padding::Reflect && pad >= x[2].max(1) {
        return Err(bad(format!(
            "reflect padding {pad} needs more than {pad} frames, got {}",
            x[2]
        )));
    }
    if x.iter().chain(w.iter()).any(|&d| d == 0) {
        return Err(bad("empty tensor".into()));
    }
    Ok(Conv1dDims { batch, c_in, c_out: w[0], time: x[2], kernel: w[2] })
}

/// Where padded position `i` (may be negative or past the end) reads from, or None for a zero.
/// The one definition of the padding rule on the CPU; `wgsl/conv1d.wgsl` mirrors it.
pub fn source_index(i: isize, time: usize, padding: Padding) -> Option<usize> {
    let t = time as isize;
    if (0..t).contains(&i) {
        return Some(i as usize);
    }
    match padding {
        Padding::Zero => None,
        Padding::Reflect => {
            let r = if i < 0 { -i } else { 2 * (t - 1) - i };
            Some(r as usize)
        }
    }
}
