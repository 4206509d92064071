//! The contact function f_δ (supplement §1.2.1): hip signal h [B, 3, T] → foot contacts
//! [B, 2, T]. Five temporal convolutions with 32 hidden channels and kernels 11, 5, 5, 5, 1; the
//! first and last are plain, the middle three residual (h ← h + ReLU(conv(h))); ReLU in hidden
//! layers, HardSigmoid at the output. Smaller configs of the same shape serve as the test net.
use crate::backend::{Activation, Backend, Conv1dSpec, ConvLayout, InputGrad, Padding};
use crate::error::{Error, Result};
use crate::motion::windows::NormStats;
use crate::nn::activation::ActivationCache;
use crate::nn::checkpoint::CheckpointMeta;
use crate::nn::conv1d::Conv1dCache;
use crate::nn::{ActivationLayer, Conv1d, Param, ParamSet};
use crate::optim::{AdamW, LossScale};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactNetConfig {
    pub in_channels: usize,
    pub hidden: usize,
    pub out_channels: usize,
    /// Kernel sizes: the first layer, the residual layers, the last layer.
    pub kernels: Vec<usize>,
    pub reflect_padding: bool,
    /// A foot is in contact where the output exceeds this. Training sets it at the end to the
    /// value that maximises Contact Precision-Recall's F1 on the training split
    /// (`eval::contact_eval::calibrate_threshold`); checkpoints from before it have 0.5.
    #[serde(default = "ContactNetConfig::default_threshold")]
    pub decision_threshold: f32,
    /// After thresholding, contact and gap phases shorter than this many frames (at 30 fps)
    /// are cleared (`motion::contact::debounce`): the labels have none shorter than 3, so a
    /// 1-frame blip of the output is noise. Chosen with the threshold on the training split;
    /// 1 (every phase kept) for checkpoints from before it.
    #[serde(default = "ContactNetConfig::default_min_phase")]
    pub decision_min_phase_frames: usize,
    /// The unit of the hip XZ velocity the net reads; checkpoints from before it have cm per frame.
    #[serde(default)]
    pub hip_units: HipUnits,
    /// Which channels the net reads, made from h; checkpoints from before it read h itself.
    #[serde(default)]
    pub input: ContactInput,
    /// Read each clip twice, as it is and mirrored in x (the feet swapped back), and average
    /// the two: the mirror is an exact symmetry of the labels that training already uses
    /// (every window is also trained mirrored), so the average only removes the net's own
    /// left-right bias. It is part of the decision rule, chosen with the threshold; off for
    /// checkpoints from before it.
    #[serde(default)]
    pub mirror_average: bool,
    /// Also read each clip played backwards (a backward walk with the same stances, which
    /// training sees with `reverse` augmentation) and average, frame by frame. Part of the
    /// decision rule; off for checkpoints from before it.
    #[serde(default)]
    pub reverse_average: bool,
}

/// The channels f_δ reads, computed from the hip signal h = (v_x, v_z, ω) on the host.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactInput {
    /// h itself (3 channels), the paper's: velocity in the facing frame, yaw rate.
    #[default]
    Hip,
    /// 5 channels in the frame of the direction of travel (the hip's world velocity smoothed
    /// by a Gaussian of [`TRAVEL_SMOOTHING_FRAMES`]): lateral and forward velocity, the travel
    /// direction's turn rate, and the cosine and sine of the smoothed facing against it. h's
    /// facing comes from the hips and shoulders, which rock with every step by an amount that
    /// differs between actors, styles and retargeted rigs; in h that rocking mixes the forward
    /// speed into the lateral channel. Travel is what the feet produce, so it carries the
    /// contact timing without that rocking, and the facing angle still tells a backward or
    /// sideways walk from a forward one.
    TravelFrame,
}

/// Standard deviation (frames at 30 fps) of the Gaussian that gives the direction of travel
/// and the smoothed facing: longer than a step (15-20 frames in a walk), so the per-step sway
/// averages out.
pub const TRAVEL_SMOOTHING_FRAMES: f64 = 10.0;

impl ContactInput {
    pub fn channels(self) -> usize {
        match self {
            ContactInput::Hip => 3,
            ContactInput::TravelFrame => 5,
        }
    }
    /// Per channel, the sign that mirroring the world in x gives it (the feet swap).
    pub fn mirror_signs(self) -> &'static [f32] {
        match self {
            ContactInput::Hip => &[-1.0, 1.0, -1.0],
            ContactInput::TravelFrame => &[-1.0, 1.0, -1.0, 1.0, -1.0],
        }
    }
    /// Frames × channels from h (frames × 3, XZ velocity already in the net's unit).
    pub fn from_hip(self, hip: &[f32]) -> Vec<f32> {
        match self {
            ContactInput::Hip => hip.to_vec(),
            ContactInput::TravelFrame => travel_frame(hip),
        }
    }
}

/// See [`ContactInput::TravelFrame`]. Integrates the yaw rate into a world facing, turns the
/// velocity into the world, smooths it and the facing, and reads the velocity back in the
/// smoothed travel frame.
fn travel_frame(hip: &[f32]) -> Vec<f32> {
    let n = hip.len() / 3;
    let mut yaw = 0f64;
    let mut world = Vec::with_capacity(n);
    let mut facing = Vec::with_capacity(n);
    for t in 0..n {
        let (vx, vz) = (hip[t * 3] as f64, hip[t * 3 + 1] as f64);
        let (s, c) = yaw.sin_cos();
        // the facing frame's x (lateral) and z (forward) axes in the world at this yaw
        world.push((c * vx + s * vz, -s * vx + c * vz));
        facing.push((s, c));
        yaw += hip[t * 3 + 2] as f64;
    }
    let radius = (3.0 * TRAVEL_SMOOTHING_FRAMES).ceil() as isize;
    let weights: Vec<f64> = (-radius..=radius)
        .map(|k| {
            (-(k * k) as f64 / (2.0 * TRAVEL_SMOOTHING_FRAMES * TRAVEL_SMOOTHING_FRAMES)).exp()
        })
        .collect();
    let smooth = |v: &[(f64, f64)], t: usize| {
        let mut acc = (0.0, 0.0);
        for (i, k) in (-radius..=radius).enumerate() {
            let j = (t as isize + k).clamp(0, n as isize - 1) as usize;
            acc.0 += weights[i] * v[j].0;
            acc.1 += weights[i] * v[j].1;
        }
        acc
    };
    let norm2 = |v: (f64, f64)| (v.0 * v.0 + v.1 * v.1).sqrt();
    let mut travel = Vec::with_capacity(n);
    let mut face = Vec::with_capacity(n);
    for t in 0..n {
        let f = smooth(&facing, t);
        let f = {
            let l = norm2(f).max(1e-9);
            (f.0 / l, f.1 / l)
        };
        let v = smooth(&world, t);
        // standing still has no direction of travel: lean on the facing as the speed fades
        let lean = 0.05;
        let d = (v.0 + lean * f.0, v.1 + lean * f.1);
        let l = norm2(d).max(1e-9);
        travel.push((d.0 / l, d.1 / l));
        face.push(f);
    }
    let mut out = Vec::with_capacity(n * 5);
    for t in 0..n {
        let (dx, dz) = travel[t]; // forward axis of the travel frame; lateral is (dz, -dx)
        let (wx, wz) = world[t];
        let lateral = wx * dz - wz * dx;
        let forward = wx * dx + wz * dz;
        let next = travel[(t + 1).min(n - 1)];
        let prev = travel[t.saturating_sub(1)];
        let span = ((t + 1).min(n - 1) - t.saturating_sub(1)).max(1) as f64;
        // turn rate: the signed angle from the previous travel direction to the next, per frame
        let turn =
            (prev.1 * next.0 - prev.0 * next.1).atan2(prev.0 * next.0 + prev.1 * next.1) / span;
        let (fx, fz) = face[t];
        let cos = fx * dx + fz * dz;
        let sin = fx * dz - fz * dx;
        out.extend([lateral as f32, forward as f32, turn as f32, cos as f32, sin as f32]);
    }
    out
}

/// How the hip signal's XZ velocity reaches f_δ. The yaw rate is rad per frame at 30 fps in both.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HipUnits {
    /// cm per frame at 30 fps, the paper's h: a taller actor walking alike reads faster.
    #[default]
    CmPerFrame,
    /// Leg lengths per second ([`crate::motion::skeleton::Skeleton::leg_length`]): the same gait
    /// reads the same on any body size, unit and rig.
    LegLengthsPerSecond,
}

impl HipUnits {
    /// The factor from cm per frame at 30 fps to these units, for a body of leg length `leg_cm`.
    pub fn per_cm_per_frame(self, leg_cm: f64) -> f32 {
        match self {
            HipUnits::CmPerFrame => 1.0,
            HipUnits::LegLengthsPerSecond => {
                (crate::motion::features::PIPELINE_FPS / leg_cm.max(1.0)) as f32
            }
        }
    }
}

impl ContactNetConfig {
    /// The paper's f_δ.
    pub fn paper() -> Self {
        ContactNetConfig {
            in_channels: 3,
            hidden: 32,
            out_channels: 2,
            kernels: vec![11, 5, 5, 5, 1],
            reflect_padding: true,
            decision_threshold: 0.5,
            decision_min_phase_frames: 1,
            hip_units: HipUnits::CmPerFrame,
            input: ContactInput::Hip,
            mirror_average: false,
            reverse_average: false,
        }
    }
    /// f_δ as shipped: the paper's net reading leg lengths per second, each clip read also
    /// mirrored and backwards.
    pub fn body_normalised() -> Self {
        let input = ContactInput::TravelFrame;
        ContactNetConfig {
            hip_units: HipUnits::LegLengthsPerSecond,
            input,
            in_channels: input.channels(),
            mirror_average: true,
            reverse_average: true,
            ..Self::paper()
        }
    }
    /// The net's input rows (frames × channels, before normalisation) for a raw hip signal (cm
    /// per frame at 30 fps) of a body with leg length `leg_cm`, its XZ velocity scaled by
    /// `velocity_scale` (the scale test; 1 for none).
    pub fn input_rows(&self, hip: &[f32], leg_cm: f64, velocity_scale: f32) -> Vec<f32> {
        let k = self.hip_units.per_cm_per_frame(leg_cm) * velocity_scale;
        let h: Vec<f32> = hip.chunks(3).flat_map(|h| [h[0] * k, h[1] * k, h[2]]).collect();
        self.input.from_hip(&h)
    }
    /// A small net of the same shape, for tests and the golden file.
    pub fn tiny() -> Self {
        ContactNetConfig {
            in_channels: 3,
            hidden: 8,
            out_channels: 2,
            kernels: vec![5, 3, 3, 1],
            reflect_padding: true,
            decision_threshold: 0.5,
            decision_min_phase_frames: 1,
            hip_units: HipUnits::CmPerFrame,
            input: ContactInput::Hip,
            mirror_average: false,
            reverse_average: false,
        }
    }
    /// A clip must be longer than this many frames (the widest kernel) for the net to read it;
    /// shorter ones are refused or skipped by the callers in `train::contact`.
    pub fn min_clip_frames(&self) -> usize {
        self.kernels.iter().max().copied().unwrap_or(1)
    }
    fn default_threshold() -> f32 {
        0.5
    }
    fn default_min_phase() -> usize {
        1
    }
    /// Whether a checkpoint of `other` has this net's shape (the decision rule aside, which
    /// training recalibrates).
    pub fn same_architecture(&self, other: &ContactNetConfig) -> bool {
        ContactNetConfig {
            decision_threshold: self.decision_threshold,
            decision_min_phase_frames: self.decision_min_phase_frames,
            mirror_average: self.mirror_average,
            reverse_average: self.reverse_average,
            ..other.clone()
        } == *self
    }
    /// Whether the net reads the raw hip signal h itself (the paper's f_δ), as the generator's
    /// training feeds it on the device; nets in other units or channels are read on the host
    /// through [`Self::input_rows`] only.
    pub fn reads_raw_hip(&self) -> bool {
        self.input == ContactInput::Hip && self.hip_units == HipUnits::CmPerFrame
    }
    /// The layers run channel-major ([C, B, T]): their products read and write that layout, so
    /// no layer transposes its input or output, and the 1-wide last layer reads its input as
    /// its column buffer.
    fn spec(&self) -> Conv1dSpec {
        Conv1dSpec {
            layout: ConvLayout::ChannelMajor,
            ..Conv1dSpec::new(if self.reflect_padding { Padding::Reflect } else { Padding::Zero })
        }
    }
}

pub struct ContactNet<B: Backend> {
    pub config: ContactNetConfig,
    first: Conv1d<B>,
    residual: Vec<Conv1d<B>>,
    last: Conv1d<B>,
}

/// Activations kept for backward, in forward order.
pub struct ContactNetCache<B: Backend> {
    first: Conv1dCache<B>,
    first_relu: ActivationCache<B>,
    residual: Vec<(Conv1dCache<B>, ActivationCache<B>)>,
    last: Conv1dCache<B>,
    output_sigmoid: ActivationCache<B>,
}

const RELU: ActivationLayer = ActivationLayer(Activation::Relu);
const HARD_SIGMOID: ActivationLayer = ActivationLayer(Activation::HardSigmoid);

impl<B: Backend> ContactNet<B> {
    pub fn new(be: &B, config: ContactNetConfig, seed: u64) -> Result<Self> {
        if config.kernels.len() < 2 {
            return Err(Error::Invalid(
                "a contact net needs at least a first and a last layer".into(),
            ));
        }
        let mut rng = Rng::new(seed);
        let spec = config.spec();
        let k = &config.kernels;
        let first =
            Conv1d::new(be, "first", config.in_channels, config.hidden, k[0], spec, &mut rng)?;
        let residual = k[1..k.len() - 1]
            .iter()
            .enumerate()
            .map(|(i, &ks)| {
                Conv1d::new(
                    be,
                    &format!("residual{i}"),
                    config.hidden,
                    config.hidden,
                    ks,
                    spec,
                    &mut rng,
                )
            })
            .collect::<Result<_>>()?;
        let last = Conv1d::new(
            be,
            "last",
            config.hidden,
            config.out_channels,
            k[k.len() - 1],
            spec,
            &mut rng,
        )?;
        Ok(ContactNet { config, first, residual, last })
    }

    /// hip [B, C, T] → contacts [B, 2, T].
    pub fn forward(&self, be: &B, hip: &B::Tensor) -> Result<(B::Tensor, ContactNetCache<B>)> {
        let (h, first) = self.first.forward(be, &be.swap_leading2(hip)?)?;
        let (mut h, first_relu) = RELU.forward(be, &h)?;
        let mut residual = Vec::with_capacity(self.residual.len());
        for layer in &self.residual {
            let (sum, conv_cache, relu_cache) = layer.forward_residual(be, &h, RELU)?;
            h = sum;
            residual.push((conv_cache, relu_cache));
        }
        let (logits, last) = self.last.forward(be, &h)?;
        let (contacts, output_sigmoid) = HARD_SIGMOID.forward(be, &logits)?;
        let cache = ContactNetCache { first, first_relu, residual, last, output_sigmoid };
        Ok((be.swap_leading2(&contacts)?, cache))
    }

    /// Adds every parameter's gradient; returns dL/dhip.
    pub fn backward(
        &self,
        be: &B,
        cache: &ContactNetCache<B>,
        d_contacts: &B::Tensor,
    ) -> Result<B::Tensor> {
        let d_hip = self.backward_to(be, cache, d_contacts, InputGrad::New)?.ok_or_else(|| {
            Error::Invalid("the contact net's backward returned no dL/dhip".into())
        })?;
        be.swap_leading2(&d_hip)
    }

    /// Adds every parameter's gradient, and dL/dhip (channel-major) as `d_hip` asks: training
    /// f_δ itself skips it, the generator's training needs it.
    fn backward_to(
        &self,
        be: &B,
        cache: &ContactNetCache<B>,
        d_contacts: &B::Tensor,
        d_hip: InputGrad<'_, B::Tensor>,
    ) -> Result<Option<B::Tensor>> {
        let d = be.swap_leading2(d_contacts)?;
        let d = HARD_SIGMOID.backward(be, &cache.output_sigmoid, &d)?;
        let d = self.last.backward(be, &cache.last, &d)?;
        for (layer, (conv_cache, relu_cache)) in self.residual.iter().zip(&cache.residual).rev() {
            // h + ReLU(conv(h)): the branch's input gradient is added into the skip's
            layer.backward_residual_into(
                be,
                conv_cache,
                &d,
                RELU,
                relu_cache,
                InputGrad::AddTo(&d),
            )?;
        }
        let d = RELU.backward(be, &cache.first_relu, &d)?;
        self.first.backward_into(be, &cache.first, &d, d_hip)
    }

    /// One training step against contact labels with binary cross-entropy, recorded without any
    /// readback: zero grads, forward, loss, backward, AdamW. Returns the loss tensor.
    pub fn train_step(
        &self,
        be: &B,
        opt: &mut AdamW<B>,
        hip: &B::Tensor,
        labels: &B::Tensor,
    ) -> Result<B::Tensor> {
        Ok(self.train_step_scaled(be, opt, hip, labels, &mut LossScale::off())?.0)
    }

    /// [`Self::train_step`] on the loss scaled by `loss_scale` ([`AdamW::step_scaled`]);
    /// also returns whether the step was applied (false: skipped for an overflow).
    pub fn train_step_scaled(
        &self,
        be: &B,
        opt: &mut AdamW<B>,
        hip: &B::Tensor,
        labels: &B::Tensor,
        loss_scale: &mut LossScale,
    ) -> Result<(B::Tensor, bool)> {
        self.zero_grads(be)?;
        let (pred, cache) = self.forward(be, hip)?;
        let loss = be.bce(&pred, labels)?;
        let d_pred = be.bce_backward(&pred, labels, loss_scale.scale)?;
        self.backward_to(be, &cache, &d_pred, InputGrad::Skip)?;
        let applied = opt.step_scaled(be, self, loss_scale)?;
        Ok((loss, applied))
    }
}

impl<B: Backend> ParamSet<B> for ContactNet<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        self.first.visit_params(f);
        for r in &self.residual {
            r.visit_params(f);
        }
        self.last.visit_params(f);
    }
}

// Inference: a whole clip's contacts from its hip signal, and loading a checkpoint.

/// Contacts predicted for a whole clip (any length of at least 11 frames): probabilities
/// above the net's decision threshold. `hip` is raw (cm per frame at 30 fps) and `leg_cm` the
/// body's leg length; `norm` is the net's stored input normalisation.
pub fn predict<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    hip: &[f32],
    leg_cm: f64,
    velocity_scale: f32,
) -> Result<Vec<[bool; 2]>> {
    Ok(decide(
        &probabilities(be, net, norm, hip, leg_cm, velocity_scale)?,
        net.config.decision_threshold,
        net.config.decision_min_phase_frames,
    ))
}

/// Per frame (left, right) contact from the net's output [2, T]: above `at`, then phases
/// shorter than `min_phase` frames cleared (the net's decision rule).
pub fn decide(p: &[f32], at: f32, min_phase: usize) -> Vec<[bool; 2]> {
    let t = p.len() / 2;
    let raw: Vec<[bool; 2]> = (0..t).map(|f| [p[f] > at, p[t + f] > at]).collect();
    if min_phase > 1 {
        crate::motion::contact::debounce(&raw, min_phase)
    } else {
        raw
    }
}

/// The net's output for a whole clip, [2, T] (left foot, then right), from the raw hip signal
/// of a body with leg length `leg_cm`, its XZ velocity scaled by `velocity_scale` (1 for none).
/// With the config's `mirror_average` (and `reverse_average`), the average of the readings of
/// the clip's mirror image (and of the clip played backwards), mapped back onto its frames.
pub fn probabilities<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    hip: &[f32],
    leg_cm: f64,
    velocity_scale: f32,
) -> Result<Vec<f32>> {
    let t = hip.len() / 3;
    let min = net.config.min_clip_frames();
    if t <= min {
        return Err(Error::Invalid(format!(
            "a clip of {t} frames is too short for the contact net (needs more than {min})"
        )));
    }
    let forward = read(be, net, norm, hip, leg_cm, velocity_scale)?;
    if !net.config.reverse_average || t - 1 <= min {
        return Ok(forward);
    }
    // played backwards, h(t) → −h(T−2−t) and contacts c(t) → c(T−2−t) (the velocity at a
    // frame is the step to the next one): the same stances, so frame f of the clip is frame
    // T−2−f of the reversed reading; the last frame has no counterpart there
    let reversed: Vec<f32> =
        (0..t - 1).flat_map(|f| hip[(t - 2 - f) * 3..(t - 1 - f) * 3].iter().map(|v| -v)).collect();
    let backward = read(be, net, norm, &reversed, leg_cm, velocity_scale)?;
    let m = t - 1;
    Ok(per_foot(t, |foot, f| {
        let own = forward[foot * t + f];
        if f < m {
            0.5 * (own + backward[foot * m + (m - 1 - f)])
        } else {
            own
        }
    }))
}

/// A [2, T] reading (the left foot's frames, then the right's) from its value at (foot, frame).
fn per_foot(t: usize, at: impl Fn(usize, usize) -> f32) -> Vec<f32> {
    (0..2 * t).map(|i| at(i / t, i % t)).collect()
}

/// One reading of a clip ([`probabilities`] without the time reversal): the net's output, or
/// with `mirror_average` its average with the reading of the mirror image, feet swapped back.
fn read<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    hip: &[f32],
    leg_cm: f64,
    velocity_scale: f32,
) -> Result<Vec<f32>> {
    let t = hip.len() / 3;
    let c = net.config.in_channels;
    let rows = net.config.input_rows(hip, leg_cm, velocity_scale);
    let normalised = |sign: &dyn Fn(usize) -> f32| {
        let mut x = vec![0f32; c * t];
        for f in 0..t {
            for d in 0..c {
                x[d * t + f] = (rows[f * c + d] * sign(d) - norm.mean[d]) / norm.std[d];
            }
        }
        x
    };
    let mut x = normalised(&|_| 1.0);
    if !net.config.mirror_average {
        let (y, _) = net.forward(be, &be.from_slice(&x, &[1, c, t])?)?;
        return be.to_vec(&y);
    }
    // the clip and its mirror image in one batch: mirroring the world in x flips the signs of
    // the config's mirrored channels and swaps the feet
    let signs = net.config.input.mirror_signs();
    x.extend(normalised(&|d| signs[d]));
    let (y, _) = net.forward(be, &be.from_slice(&x, &[2, c, t])?)?;
    let y = be.to_vec(&y)?;
    let (own, mirrored) = y.split_at(2 * t);
    Ok(per_foot(t, |foot, f| 0.5 * (own[foot * t + f] + mirrored[(1 - foot) * t + f])))
}

/// Loads a trained contact net and its input normalisation.
/// A contact net checkpoint: the net, its input normalisation and its metadata.
pub fn load<B: Backend>(
    be: &B,
    path: &std::path::Path,
) -> Result<(ContactNet<B>, NormStats, CheckpointMeta)> {
    let meta = crate::nn::checkpoint::read_meta(path)?;
    if meta.model != "contact_net" {
        return Err(Error::Invalid(format!(
            "{}: a {} checkpoint, not a contact net",
            path.display(),
            meta.model
        )));
    }
    let config: ContactNetConfig = serde_json::from_value(meta.config.clone())
        .map_err(|e| Error::Invalid(format!("{}: bad config ({e})", path.display())))?;
    let net = ContactNet::new(be, config, 0)?;
    crate::nn::checkpoint::load_weights(be, &net, path)?;
    Ok((net, meta.input_norm.clone(), meta))
}
