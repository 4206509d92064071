//! Training the style-transfer generator (supplement §1.2.2, Eq. 3) through the frozen CVAE
//! decoder and the frozen contact function f_δ.
//!
//! Each step draws B pairs of windows (A, B) from clips of different styles and runs the
//! generator once on a stacked batch of three cases, named by their (style, contact,
//! trajectory) sources:
//!   case 0, (A, A, A): reconstruction;
//!   case 1, (B, A, A): H_scc of Eq. 3 — style from B, contact timing and path from A;
//!   case 2, (B, B, A): H_ssc of Eq. 3 — style and contact timing from B, path from A.
//! Losses, each a mean, with their default weights:
//!   reconstruction (1.0): L1 between case 0's decoded motion features and A's (normalised);
//!   hip reconstruction (1.0): L1 between case 0's hip signal and A's;
//!   trajectory (1.0): L1 between every case's hip signal and A's, both averaged over blocks of
//!     8 frames, so the path follows the trajectory source while the within-step oscillation
//!     that sets contact timing is left to the contact source;
//!   contact, Eq. 3 (1.0): MSE between f_δ of each case's hip and f_δ of its contact source's
//!     hip: ‖f_δ(H_scc) − f_δ(h_A)‖² + ‖f_δ(H_ssc) − f_δ(h_B)‖² (and case 0 against h_A);
//!     in Table 2's ablation (the generator's `direct_output`, which has no manifold), f_δ(H)
//!     is replaced, as §3.3.1 says, by contact states from foot velocity
//!     ([`FootVelocityContacts`]), compared the same way with its contact source's;
//!   style (off; `style_weight` turns it on, Table 4's "+ Style loss"): L1 between the style
//!     encoder's code of the decoded output and that of its style source;
//!   foot planting (off by default, `FOOT_PLANTING_WEIGHT`; not in the paper): for every case,
//!     the horizontal slip of each foot's ankle and toe over the floor from frame to frame
//!     (cm/frame, not squared: [`FootSlip::planting_with`]; FK of the decoded rotations placed by the output hip,
//!     as the rotation-based reconstruction that Fv and Eq. 2 measure places them), weighted by
//!     the larger of f_δ's contact probability of that foot from the case's own output hip and
//!     Fv's height weight of the joint, both held fixed (so the term cannot be lowered by moving
//!     the contacts); this pulls z towards the decoder's planted feet at the timing Eq. 3 sets.
//!     With `foot_lift` (off by default) the gradient also runs through the height weight where
//!     it is the larger, so a foot in the air that skims the floor is lifted as well as slowed;
//!   latent cycle (off by default; not in the paper): for every case, L1 between z and the
//!     frozen encoder's μ of the motion z decodes to, μ held fixed. Cases 1 and 2 have no
//!     target for their motion, and their z drifts off the latents the encoder gives real
//!     clips, where the decoded legs glide with the body instead of following the hip; this
//!     learns what `transfer::project_latent` applies at inference.
//! No smoothness term: the frozen decoder already produces smooth motion from the manifold.
use std::path::{Path, PathBuf};

use super::checkpoint;
use crate::backend::{Activation, Backend, TensorMeta, Transpose};
use crate::error::{Error, Result};
use crate::models::bundle::{FrozenFingerprints, TransferConfig, TransferModels};
use crate::models::foot_slip::FootSlip;
use crate::motion::clip::Clip;
use crate::motion::dataset::ProcessedClip;
use crate::motion::features::FEATURES_PER_JOINT;
use crate::motion::windows::{window_starts, NormStats};
use crate::nn::checkpoint::CheckpointMeta;
use crate::nn::ParamSet;
use crate::optim::adamw::AdamWConfig;
use crate::optim::{AdamW, LossScale};
use crate::rng::Rng;

/// What a generator checkpoint's config records of its training, beside the model
/// (`TransferConfig::training`): the loss weights.
pub fn training_record(weights: &LossWeights) -> serde_json::Map<String, serde_json::Value> {
    let mut record = serde_json::Map::new();
    record.insert(
        "weights".into(),
        serde_json::to_value(weights).expect("loss weights are plain numbers"),
    );
    record
}

/// Frames averaged together by the trajectory loss.
pub const TRAJECTORY_BLOCK: usize = 8;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossWeights {
    pub reconstruction: f32,
    pub hip_reconstruction: f32,
    pub trajectory: f32,
    pub contact: f32,
    /// Table 4's "+ Style loss"; None leaves it out (the paper's choice)
    pub style: Option<f32>,
    /// the foot-planting term (0: off, as in checkpoints from before it)
    #[serde(default)]
    pub foot_planting: f32,
    /// the foot-planting term's gradient through Fv's height weight, where that weight is the
    /// larger ([`FootSlip::planting_by_contact`]; 0: off, as in checkpoints from before it)
    #[serde(default)]
    pub foot_lift: f32,
    /// the latent-cycle term (not in the paper; 0: off, as in checkpoints from before it): L1
    /// between the generator's z and the manifold encoder's reading μ of the motion z decodes
    /// to, the reading held fixed. It is `transfer::project_latent` learned instead of applied.
    #[serde(default)]
    pub latent_cycle: f32,
}

/// The default weight of the foot-planting term: off, as in the paper. The shipped Bandai
/// generator's last 1,200 steps ran with it at 0.05 (models/README.md).
pub const FOOT_PLANTING_WEIGHT: f32 = 0.0;

impl LossWeights {
    /// Every weight times `s` (the losses' gradients times `s`, for loss scaling).
    pub fn scaled(&self, s: f32) -> LossWeights {
        LossWeights {
            reconstruction: self.reconstruction * s,
            hip_reconstruction: self.hip_reconstruction * s,
            trajectory: self.trajectory * s,
            contact: self.contact * s,
            style: self.style.map(|w| w * s),
            foot_planting: self.foot_planting * s,
            foot_lift: self.foot_lift * s,
            latent_cycle: self.latent_cycle * s,
        }
    }
}

impl Default for LossWeights {
    fn default() -> Self {
        LossWeights {
            reconstruction: 1.0,
            hip_reconstruction: 1.0,
            trajectory: 1.0,
            contact: 1.0,
            style: None,
            foot_planting: FOOT_PLANTING_WEIGHT,
            foot_lift: 0.0,
            latent_cycle: 0.0,
        }
    }
}

/// Speed (cm/frame) at which the ablation's soft contact state reaches 0. Eq. 2's own threshold
/// (√0.02 ≈ 0.14 cm/frame) is too narrow a band to give a sliding foot any gradient, so the
/// soft state is wider: 2 cm/frame, 60 cm/s.
pub const FOOT_CONTACT_SPEED: f32 = 2.0;

/// Table 2's "constrain foot velocity" contact states: per foot joint j (ankles and toes),
/// c_j = HardSigmoid(3 − 6·‖v_j‖²/V²), which is 1 for a still foot and 0 from ‖v_j‖ = V
/// (`FOOT_CONTACT_SPEED`) up; v_j is the joint's velocity feature in cm/frame. On the device:
/// v = motion·S + mean (S picks the 12 velocity channels and multiplies by their std), then
/// x = (v ⊙ v)·G + 3 (G sums each joint's 3 squares, times −6/V²), c = HardSigmoid(x).
pub struct FootVelocityContacts<B: Backend> {
    /// [F, 12]
    select: B::Tensor,
    /// [12]
    mean: B::Tensor,
    /// [12, 4]
    sum_squares: B::Tensor,
    /// [4], all 3
    offset: B::Tensor,
}

/// What the backward needs.
pub struct FootContactCache<B: Backend> {
    velocity: B::Tensor,
    pre_activation: B::Tensor,
    input_shape: Vec<usize>,
}

impl<B: Backend> FootVelocityContacts<B> {
    /// `feet`: the joints of `motion::contact::foot_joints`.
    pub fn new(be: &B, feet: [usize; 4], norm: &NormStats) -> Result<Self> {
        let f = norm.std.len();
        let (mut select, mut mean) = (vec![0f32; f * 12], vec![0f32; 12]);
        for (k, &j) in feet.iter().enumerate() {
            for c in 0..3 {
                let channel = j * FEATURES_PER_JOINT + 3 + c;
                select[channel * 12 + 3 * k + c] = norm.std[channel];
                mean[3 * k + c] = norm.mean[channel];
            }
        }
        let mut sum_squares = vec![0f32; 12 * 4];
        for r in 0..12 {
            sum_squares[r * 4 + r / 3] = -6.0 / (FOOT_CONTACT_SPEED * FOOT_CONTACT_SPEED);
        }
        Ok(FootVelocityContacts {
            select: be.from_slice(&select, &[f, 12])?,
            mean: be.from_slice(&mean, &[12])?,
            sum_squares: be.from_slice(&sum_squares, &[12, 4])?,
            offset: be.from_slice(&[3.0; 4], &[4])?,
        })
    }

    /// motion [N, T, F] (normalised) → the 12 velocity channels of the feet in cm/frame,
    /// [N·T, 12].
    fn velocity(&self, be: &B, motion: &B::Tensor) -> Result<B::Tensor> {
        let shape = motion.shape();
        let rows = shape[..shape.len() - 1].iter().product();
        let flat = be.reshape(motion, &[rows, shape[shape.len() - 1]])?;
        be.matmul(&flat, Transpose::No, &self.select, Transpose::No, Some(&self.mean))
    }

    /// motion [N, T, F] (normalised) → contact states [N·T, 4].
    pub fn forward(&self, be: &B, motion: &B::Tensor) -> Result<(B::Tensor, FootContactCache<B>)> {
        let shape = motion.shape().to_vec();
        let velocity = self.velocity(be, motion)?;
        let pre_activation = be.matmul(
            &be.mul(&velocity, &velocity)?,
            Transpose::No,
            &self.sum_squares,
            Transpose::No,
            Some(&self.offset),
        )?;
        let contacts = be.activation(Activation::HardSigmoid, &pre_activation)?;
        Ok((contacts, FootContactCache { velocity, pre_activation, input_shape: shape }))
    }

    /// dL/dmotion in the input's shape.
    pub fn backward(
        &self,
        be: &B,
        cache: &FootContactCache<B>,
        d_contacts: &B::Tensor,
    ) -> Result<B::Tensor> {
        let d_pre =
            be.activation_backward(Activation::HardSigmoid, &cache.pre_activation, d_contacts)?;
        let d_squares =
            be.matmul(&d_pre, Transpose::No, &self.sum_squares, Transpose::Yes, None)?;
        let d_velocity = be.mul(&be.scale(&cache.velocity, 2.0)?, &d_squares)?;
        let d_flat = be.matmul(&d_velocity, Transpose::No, &self.select, Transpose::Yes, None)?;
        be.reshape(&d_flat, &cache.input_shape)
    }
}

/// One step's inputs, already normalised, on the host. `b` pairs; tensors of 3·b items stack the
/// three cases.
pub struct StepData {
    pub b: usize,
    pub frames: usize,
    pub features: usize,
    /// [3b, T, F], hips zeroed: (A; B; B)
    pub style: Vec<f32>,
    /// [3b, T, F], hips zeroed: (A; A; B)
    pub contact: Vec<f32>,
    /// [3b, T, 3]: (A; A; A)
    pub trajectory: Vec<f32>,
    /// [b, T, F]: A, as the reconstruction target
    pub target_motion: Vec<f32>,
    /// [3b, 3, T] in f_δ's normalisation: the contact sources' hips (A; A; B)
    pub contact_hip: Vec<f32>,
}

/// The loss tensors of one step, still on the device.
pub struct StepLosses<B: Backend> {
    pub reconstruction: B::Tensor,
    pub hip_reconstruction: B::Tensor,
    pub trajectory: B::Tensor,
    pub contact: B::Tensor,
    pub style: Option<B::Tensor>,
    pub foot_planting: Option<B::Tensor>,
    pub latent_cycle: Option<B::Tensor>,
}

impl<B: Backend> StepLosses<B> {
    pub fn named(&self) -> Vec<(&'static str, &B::Tensor)> {
        let mut v = vec![
            ("reconstruction", &self.reconstruction),
            ("hip", &self.hip_reconstruction),
            ("trajectory", &self.trajectory),
            ("contact", &self.contact),
        ];
        if let Some(s) = &self.style {
            v.push(("style", s));
        }
        if let Some(p) = &self.foot_planting {
            v.push(("foot planting", p));
        }
        if let Some(c) = &self.latent_cycle {
            v.push(("latent cycle", c));
        }
        v
    }
}

/// A generator bundle with what its training losses derive from the skeleton: the ablation's
/// foot-velocity contact states and the foot-planting term's FK. It reads as the bundle it
/// wraps (`Deref`), so the training loop names the networks as inference does.
pub struct TrainingModels<B: Backend> {
    pub models: TransferModels<B>,
    /// the ablation's contact states from the velocity features of Eq. 2's foot joints, built
    /// once for the manifold's normalisation
    pub foot_velocity: FootVelocityContacts<B>,
    /// the foot-planting term's slip of the decoded feet, through FK on the model's skeleton
    pub foot_slip: FootSlip<B>,
}

impl<B: Backend> std::ops::Deref for TrainingModels<B> {
    type Target = TransferModels<B>;
    fn deref(&self) -> &TransferModels<B> {
        &self.models
    }
}

impl<B: Backend> TrainingModels<B> {
    /// `models` with the losses' extras, on the skeleton the models were built on.
    pub fn new(be: &B, models: TransferModels<B>) -> Result<Self> {
        let feet = crate::motion::contact::foot_joints(&models.skeleton);
        let foot_velocity = FootVelocityContacts::new(be, feet, &models.norms.0)?;
        let foot_slip = FootSlip::new(be, &models.skeleton, &models.norms.0, feet)?;
        Ok(TrainingModels { models, foot_velocity, foot_slip })
    }

    /// hip in the manifold's normalisation [N, T, 3] → f_δ's, as x·scale + shift per dimension.
    fn hip_conversion(&self, be: &B, n: usize, t: usize) -> Result<(B::Tensor, B::Tensor)> {
        let (m, f) = (&self.norms.1, &self.contact_norm);
        let scale: Vec<f32> = (0..3).map(|k| m.std[k] / f.std[k]).collect();
        let shift: Vec<f32> = (0..3).map(|k| (m.mean[k] - f.mean[k]) / f.std[k]).collect();
        let rep = |v: &[f32]| (0..n * t).flat_map(|_| v.to_vec()).collect::<Vec<f32>>();
        Ok((be.from_slice(&rep(&scale), &[n, t, 3])?, be.from_slice(&rep(&shift), &[n, t, 3])?))
    }

    fn hips_mask(&self, be: &B, n: usize, t: usize, f: usize) -> Result<B::Tensor> {
        let mut row = vec![1f32; f];
        row[self.hips * FEATURES_PER_JOINT..(self.hips + 1) * FEATURES_PER_JOINT].fill(0.0);
        be.from_slice(&(0..n * t).flat_map(|_| row.clone()).collect::<Vec<f32>>(), &[n, t, f])
    }

    /// Forward and backward of one step (every grad zeroed first); returns the losses.
    pub fn forward_backward(&self, be: &B, w: &LossWeights, d: &StepData) -> Result<StepLosses<B>> {
        let (b, t, f) = (d.b, d.frames, d.features);
        let n = 3 * b;
        self.generator.zero_grads(be)?;
        self.manifold.zero_grads(be)?;
        self.contact_net.zero_grads(be)?;
        let style = be.from_slice(&d.style, &[n, t, f])?;
        let contact = be.from_slice(&d.contact, &[n, t, f])?;
        let trajectory = be.from_slice(&d.trajectory, &[n, t, 3])?;
        let (out, cache) = self.generator.forward(be, &style, &contact, &trajectory)?;
        let (motion, decoded) = match &out.motion {
            Some(m) => (m.clone(), None),
            None => {
                let (y, dc) = self.manifold.decode(be, &out.hip, &out.z)?;
                (y, Some(dc))
            }
        };

        // reconstruction of case 0, as a slice of the stacked batch
        let flat = be.reshape(&motion, &[1, n * t * f])?;
        let case0 = be.slice_last(&flat, 0, b * t * f)?;
        let target = be.from_slice(&d.target_motion, &[1, b * t * f])?;
        let reconstruction = be.l1(&case0, &target)?;
        let d_case0 = be.l1_backward(&case0, &target, w.reconstruction)?;
        let mut d_motion =
            be.reshape(&be.slice_last_backward(&d_case0, n * t * f, 0)?, &[n, t, f])?;

        let hip_flat = be.reshape(&out.hip, &[1, n * t * 3])?;
        let hip0 = be.slice_last(&hip_flat, 0, b * t * 3)?;
        let target_hip = be.reshape(
            &be.slice_last(&be.reshape(&trajectory, &[1, n * t * 3])?, 0, b * t * 3)?,
            &[1, b * t * 3],
        )?;
        let hip_reconstruction = be.l1(&hip0, &target_hip)?;
        let d_hip0 = be.l1_backward(&hip0, &target_hip, w.hip_reconstruction)?;
        let mut d_hip = be.reshape(&be.slice_last_backward(&d_hip0, n * t * 3, 0)?, &[n, t, 3])?;

        // trajectory: block averages of the hip signal against the trajectory source's
        let pooled = be.avg_pool_time(&out.hip, TRAJECTORY_BLOCK)?;
        let pooled_target = be.avg_pool_time(&trajectory, TRAJECTORY_BLOCK)?;
        let traj = be.l1(&pooled, &pooled_target)?;
        let d_pooled = be.l1_backward(&pooled, &pooled_target, w.trajectory)?;
        d_hip = be.add(&d_hip, &be.avg_pool_time_backward(&d_pooled, TRAJECTORY_BLOCK, t)?)?;

        let mut foot_planting = None;
        let contact_loss = if decoded.is_some() {
            // Eq. 3 through the frozen f_δ
            let (scale, shift) = self.hip_conversion(be, n, t)?;
            let hip_f = be.transpose_last2(&be.add(&be.mul(&out.hip, &scale)?, &shift)?)?;
            let (pred, fc) = self.contact_net.forward(be, &hip_f)?;
            let (target_contacts, _) =
                self.contact_net.forward(be, &be.from_slice(&d.contact_hip, &[n, 3, t])?)?;
            let loss = be.mse(&pred, &target_contacts)?;
            let d_pred = be.mse_backward(&pred, &target_contacts, w.contact)?;
            let d_hip_f = self.contact_net.backward(be, &fc, &d_pred)?;
            d_hip = be.add(&d_hip, &be.mul(&be.transpose_last2(&d_hip_f)?, &scale)?)?;
            if w.foot_planting > 0.0 {
                // the decoded feet held still where the output's own hip says they are down
                let (l, d_m) = self.foot_slip.planting(
                    be,
                    &motion,
                    &out.hip,
                    &self.norms.1,
                    &pred,
                    w.foot_planting,
                    w.foot_lift,
                )?;
                d_motion = be.add(&d_motion, &d_m)?;
                foot_planting = Some(l);
            }
            loss
        } else {
            // Table 2's ablation: contact states from foot velocity, against the contact source's
            let feet = &self.foot_velocity;
            let (pred, fc) = feet.forward(be, &motion)?;
            let (target_contacts, _) = feet.forward(be, &contact)?;
            let loss = be.mse(&pred, &target_contacts)?;
            let d_pred = be.mse_backward(&pred, &target_contacts, w.contact)?;
            d_motion = be.add(&d_motion, &feet.backward(be, &fc, &d_pred)?)?;
            loss
        };

        // optional style loss on the decoded output (hips zeroed, as the encoder's inputs)
        let style_loss = match w.style {
            Some(ws) => {
                let mask = self.hips_mask(be, n, t, f)?;
                let (code, sc) = self.generator.style_code(be, &be.mul(&motion, &mask)?)?;
                let l = be.l1(&code, &out.style_code)?;
                let d_code = be.l1_backward(&code, &out.style_code, ws)?;
                let d_m = self.generator.style_code_backward(be, &sc, &d_code)?;
                d_motion = be.add(&d_motion, &be.mul(&d_m, &mask)?)?;
                Some(l)
            }
            None => None,
        };

        // the latent cycle: z pulled towards the encoder's reading of its own decode, which
        // the gradient does not flow through (the frozen encoder is a target here, as the
        // inference-time projection uses it)
        let mut latent_cycle = None;
        let mut d_z_cycle = None;
        if w.latent_cycle > 0.0 && decoded.is_some() {
            let (reading, _, _) = self.manifold.encode(be, &motion)?;
            latent_cycle = Some(be.l1(&out.z, &reading)?);
            d_z_cycle = Some(be.l1_backward(&out.z, &reading, w.latent_cycle)?);
        }

        let d_z = match &decoded {
            Some(dc) => {
                let (d_hip_dec, d_z) = self.manifold.decode_backward(be, dc, &d_motion)?;
                d_hip = be.add(&d_hip, &d_hip_dec)?;
                Some(match &d_z_cycle {
                    Some(c) => be.add(&d_z, c)?,
                    None => d_z,
                })
            }
            None => None,
        };
        let direct = if decoded.is_none() { Some(&d_motion) } else { None };
        self.generator.backward(be, &cache, &d_hip, d_z.as_ref(), direct, None)?;
        Ok(StepLosses {
            reconstruction,
            hip_reconstruction,
            trajectory: traj,
            contact: contact_loss,
            style: style_loss,
            foot_planting,
            latent_cycle,
        })
    }
}

/// Training windows of one clip, normalised.
pub struct TransferWindow {
    pub style: usize,
    /// [T, F] in the manifold's normalisation
    pub motion: Vec<f32>,
    /// [T, 3] in the manifold's normalisation
    pub hip: Vec<f32>,
    /// [3, T] in f_δ's normalisation
    pub contact_hip: Vec<f32>,
}

/// Cuts clips into windows and labels each with its style's index (clips without a style label
/// get their own index, so that pairs still differ).
pub fn windows(
    clips: &[ProcessedClip],
    frames: usize,
    stride: usize,
    norms: &(NormStats, NormStats),
    contact_norm: &NormStats,
) -> Vec<TransferWindow> {
    let mut styles: Vec<String> = Vec::new();
    let mut out = Vec::new();
    for c in clips {
        let label = c.style.clone().unwrap_or_else(|| c.name.clone());
        let style = styles.iter().position(|s| *s == label).unwrap_or_else(|| {
            styles.push(label);
            styles.len() - 1
        });
        let f = c.joints * FEATURES_PER_JOINT;
        for s in window_starts(c.frames, frames, stride) {
            let mut motion = c.motion[s * f..(s + frames) * f].to_vec();
            for row in motion.chunks_mut(f) {
                norms.0.normalise(row);
            }
            let mut hip = c.hip[s * 3..(s + frames) * 3].to_vec();
            let mut contact_hip = vec![0f32; 3 * frames];
            for (fr, row) in hip.chunks_mut(3).enumerate() {
                let mut raw = row.to_vec();
                contact_norm.normalise(&mut raw);
                for k in 0..3 {
                    contact_hip[k * frames + fr] = raw[k];
                }
                norms.1.normalise(row);
            }
            out.push(TransferWindow { style, motion, hip, contact_hip });
        }
    }
    out
}

/// Stacks pairs (A, B) into one step's three cases.
pub fn step_data(
    windows: &[TransferWindow],
    pairs: &[(usize, usize)],
    frames: usize,
    features: usize,
    hips: usize,
) -> StepData {
    let zero_hips = |m: &[f32]| {
        let mut m = m.to_vec();
        for row in m.chunks_mut(features) {
            row[hips * FEATURES_PER_JOINT..(hips + 1) * FEATURES_PER_JOINT].fill(0.0);
        }
        m
    };
    let (mut style, mut contact, mut trajectory, mut target_motion, mut contact_hip) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    // case order: all case-0 items, then case 1, then case 2
    for case in 0..3 {
        for &(a, b) in pairs {
            let (wa, wb) = (&windows[a], &windows[b]);
            style.extend(zero_hips(if case == 0 { &wa.motion } else { &wb.motion }));
            contact.extend(zero_hips(if case == 2 { &wb.motion } else { &wa.motion }));
            trajectory.extend_from_slice(&wa.hip);
            contact_hip.extend_from_slice(if case == 2 {
                &wb.contact_hip
            } else {
                &wa.contact_hip
            });
            if case == 0 {
                target_motion.extend_from_slice(&wa.motion);
            }
        }
    }
    StepData {
        b: pairs.len(),
        frames,
        features,
        style,
        contact,
        trajectory,
        target_motion,
        contact_hip,
    }
}

/// Random pairs of windows of different styles.
pub fn draw_pairs(windows: &[TransferWindow], b: usize, rng: &mut Rng) -> Vec<(usize, usize)> {
    (0..b)
        .map(|_| {
            let a = rng.below(windows.len());
            let mut other = rng.below(windows.len());
            for _ in 0..32 {
                if windows[other].style != windows[a].style {
                    break;
                }
                other = rng.below(windows.len());
            }
            (a, other)
        })
        .collect()
}

#[derive(Clone, Debug)]
pub struct TrainOptions {
    pub steps: u64,
    pub batch: usize,
    pub seed: u64,
    pub stride: usize,
    pub optimiser: AdamWConfig,
    pub weights: LossWeights,
    pub out: PathBuf,
    pub resume: Option<PathBuf>,
    pub log_every: u64,
    pub save_every: u64,
    /// Loss scaling: off for f32 matmuls, dynamic for f16 ones (`GPU_STYLE_F16=matmul`).
    pub loss_scale: LossScale,
}

pub enum Progress {
    Start { windows: usize, params: usize },
    Step { step: u64, losses: Vec<(&'static str, f32)>, seconds_per_step: f64 },
    Saved { step: u64 },
}

/// The training clips with a template clip for their skeleton.
pub struct TransferSet {
    pub source: String,
    pub credit: String,
    pub template: Clip,
    pub train: Vec<ProcessedClip>,
    pub test: Vec<ProcessedClip>,
}

impl TransferSet {
    pub fn new(
        clips: Vec<ProcessedClip>,
        template: Clip,
        source: String,
        credit: String,
    ) -> Result<Self> {
        let (train, test) = crate::eval::sets::split_on_one_skeleton(
            clips,
            template.skeleton.len(),
            "the generator",
        )?;
        Ok(TransferSet { source, credit, template, train, test })
    }
}

pub fn train<B: Backend>(
    be: &B,
    set: &TransferSet,
    models: &TrainingModels<B>,
    tc: &TransferConfig,
    opts: &TrainOptions,
    mut progress: impl FnMut(Progress),
) -> Result<u64> {
    let c = &models.generator.config;
    let (t, f) = (c.frames, c.features());
    let mut opt = AdamW::new(be, &models.generator, opts.optimiser)?;
    if let Some(path) = &opts.resume {
        let meta = checkpoint::load(be, &models.generator, Some(&mut opt), path)?;
        let saved: TransferConfig = serde_json::from_value(meta.config)
            .map_err(|e| Error::Invalid(format!("{}: bad config ({e})", path.display())))?;
        if saved.generator != *c {
            return Err(Error::Invalid(format!(
                "{}: trained with another generator config; resume with the same preset",
                path.display()
            )));
        }
    }
    let windows = windows(&set.train, t, opts.stride, &models.norms, &models.contact_norm);
    if windows.len() < 2 {
        return Err(Error::Invalid(format!(
            "{} training windows of {t} frames: too few to pair",
            windows.len()
        )));
    }
    progress(Progress::Start { windows: windows.len(), params: models.generator.num_params() });
    // the frozen networks do not change: fingerprint them once for every save
    let tc = &TransferConfig {
        frozen_fingerprints: Some(FrozenFingerprints::of(be, models)?),
        ..tc.clone()
    };
    let mut rng = Rng::new(opts.seed ^ opt.step.wrapping_mul(0x9E37_79B9));
    let mut last = std::time::Instant::now();
    let mut loss_scale = opts.loss_scale;
    while opt.step < opts.steps {
        let pairs = draw_pairs(&windows, opts.batch, &mut rng);
        let data = step_data(&windows, &pairs, t, f, models.hips);
        // every gradient's seed is a loss weight, so the weights times S scale the loss
        let weights = opts.weights.scaled(loss_scale.scale);
        let losses = models.forward_backward(be, &weights, &data)?;
        if !opt.step_scaled(be, &models.generator, &mut loss_scale)? {
            continue; // an overflow of the scaled loss: the scale was lowered
        }
        let step = opt.step;
        if step % opts.log_every == 0 || step == opts.steps {
            let named = losses.named();
            let v = super::read_losses_or_stop(
                be,
                &models.generator,
                "transfer",
                &named,
                step,
                &opts.out,
            )?;
            let dt = last.elapsed().as_secs_f64() / opts.log_every as f64;
            last = std::time::Instant::now();
            progress(Progress::Step {
                step,
                losses: named.iter().map(|(n, _)| *n).zip(v).collect(),
                seconds_per_step: dt,
            });
        } else {
            be.flush()?;
        }
        if step % opts.save_every == 0 || step == opts.steps {
            save(be, models, &opt, set, tc, &opts.out)?;
            progress(Progress::Saved { step });
        }
    }
    Ok(opt.step)
}

fn save<B: Backend>(
    be: &B,
    models: &TrainingModels<B>,
    opt: &AdamW<B>,
    set: &TransferSet,
    tc: &TransferConfig,
    out: &Path,
) -> Result<()> {
    let meta = CheckpointMeta {
        model: "transfer".into(),
        config: serde_json::to_value(tc).map_err(|e| Error::Invalid(e.to_string()))?,
        input_norm: models.norms.1.clone(),
        output_norm: Some(models.norms.0.clone()),
        step: opt.step,
        epoch: 0,
        dataset: set.source.clone(),
        split: "9:1 by clip: test when FNV-1a(file name) % 10 == 0".into(),
        code_revision: crate::nn::checkpoint::CODE_REVISION.into(),
        data_credit: set.credit.clone(),
        metrics: serde_json::Value::Null,
    };
    checkpoint::save(be, &models.generator, Some(opt), &meta, out)
}
