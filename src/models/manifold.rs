//! The CVAE motion manifold (supplement §1.2.2, after MLD): (hip h, latent z) → motion.
//!
//! Encoder: Linear(12·J → d) on the frames; 2·n_z learned tokens (n_z for μ, n_z for logσ²)
//! prepended; a learned positional embedding; a skip transformer with self-attention. The
//! first n_z outputs are μ, the next n_z logσ², so z ∈ R^{n_z × d}.
//! Decoder: Linear(3 → d) on the hip signal, a learned positional embedding, a skip transformer
//! whose blocks cross-attend from the hip tokens (queries) to z (keys and values) and have a
//! feed-forward block, then Linear(d → 12·J).
//! Loss: SmoothL1 on the normalised features, plus kl_weight·KL(μ, logσ²) against N(0, I) (KL
//! averaged over all latent elements), plus the joint-position term
//! position_weight·SmoothL1(FK(ŷ)/s, FK(x)/s) ([`PositionTerm`]): every joint's position by
//! forward kinematics from the decoded rotations and the skeleton's offsets, in the root frame
//! (the hip signal that places the root frame in the world is the decoder's input, not its
//! output), scaled by s = the RMS of the stored positions' stds so that 1 is one standard
//! deviation as in the feature term. It ties the rotations, which the rotation-based
//! reconstruction uses, to the positions. With it, the joint-velocity term
//! joint_velocity_weight·SmoothL1(ΔFK(ŷ)/s_v, ΔFK(x)/s_v), Δ the difference of consecutive
//! frames (cm/frame) and s_v the RMS of the stored velocities' stds: per-frame position errors
//! that do not move together are jitter, the foot skating that Fv and the contact precision of
//! the reconstruction measure. Both weights are 1 in the presets and 0 in checkpoints from
//! before the terms existed. With them, the foot-contact term (RSMT's manifold has one, at 0.1)
//! foot_contact_weight·mean over the target's Eq. 2 contact frames of each ankle and toe of
//! ‖ΔFK(ŷ) − ΔFK(x)‖² in cm²/frame², or with `foot_contact_penalty` absolute the mean of
//! |ΔFK(ŷ) − ΔFK(x)| per channel in cm/frame ([`PositionTerm::forward_backward`]): Eq. 2 calls a foot
//! planted below 0.14 cm a frame, far inside one s_v, where the SmoothL1 velocity term has
//! almost no pull, so without it the decoded feet creep where the source's are planted.
//!
//! The frame-level variant (supplement §2.1, Table 4's "Frame-Level"): z = z^{1..T} with
//! z^i ∈ R^{frame_latent}. Its encoder has no latent tokens: Linear(d → 2·frame_latent) on each
//! frame's output gives μ^i and logσ²^i. Its decoder's query is Linear(concat(z^i, h^i) → d),
//! and its keys and values are `latent_tokens` learned phase vectors of width d.
use crate::backend::{expect_shape, Backend, TensorMeta};
use crate::error::{Error, Result};
use crate::motion::contact::{foot_joints, ContactThresholds};
use crate::motion::features::FEATURES_PER_JOINT;
use crate::motion::skeleton::Skeleton;
use crate::motion::windows::NormStats;
use crate::nn::checkpoint::CheckpointMeta;
use crate::nn::kinematics::ForwardKinematics;
use crate::nn::linear::LinearCache;
use crate::nn::positional::PositionalEmbedding;
use crate::nn::transformer::{SkipCache, SkipTransformer};
use crate::nn::{Linear, Param, ParamSet};
use crate::optim::{AdamW, LossScale};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ManifoldConfig {
    /// 12·J motion features per frame
    pub features: usize,
    pub frames: usize,
    pub d: usize,
    /// blocks of each skip transformer (odd)
    pub layers: usize,
    pub heads: usize,
    pub ff: usize,
    /// n_z: latent tokens of width d
    pub latent_tokens: usize,
    pub kl_weight: f32,
    /// the frame-level variant: per-frame latents, `latent_tokens` learned phase keys
    #[serde(default)]
    pub frame_level: bool,
    /// width of each frame's latent z^i in the frame-level variant
    #[serde(default = "default_frame_latent")]
    pub frame_latent: usize,
    /// weight of the joint-position term (0: off)
    #[serde(default)]
    pub position_weight: f32,
    /// weight of the joint-velocity term, which comes with the position term (0: off)
    #[serde(default)]
    pub joint_velocity_weight: f32,
    /// weight of the foot-contact term, which comes with the position term (0: off)
    #[serde(default)]
    pub foot_contact_weight: f32,
    /// how the foot-contact term penalises a slip: squared (cm²/frame², the default and every
    /// checkpoint's before the choice existed) or absolute (cm/frame)
    #[serde(default)]
    pub foot_contact_penalty: SlipPenalty,
}

/// The foot-contact term's penalty on the decoded foot's slip where the target's is planted.
///
/// Eq. 2 calls a foot planted below 0.14 cm a frame. A squared penalty's pull shrinks with the
/// slip, so it leaves many slips just above that threshold; an absolute one pulls each slip
/// towards 0 as hard at 0.15 cm a frame as at 1, which is what the contact precision and recall
/// of the reconstruction count.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SlipPenalty {
    /// mean over the contact frames' displacement channels of (decoded − target)², cm²/frame²
    #[default]
    Squared,
    /// mean of |decoded − target|, cm/frame
    Absolute,
}

impl SlipPenalty {
    /// The unit the term is reported in.
    pub fn unit(self) -> &'static str {
        match self {
            SlipPenalty::Squared => "cm²/frame²",
            SlipPenalty::Absolute => "cm/frame",
        }
    }
}

impl std::str::FromStr for SlipPenalty {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "squared" => Ok(SlipPenalty::Squared),
            "absolute" => Ok(SlipPenalty::Absolute),
            other => Err(Error::Invalid(format!(
                "unknown foot-contact penalty '{other}': squared or absolute"
            ))),
        }
    }
}

/// The presets' foot-contact weight. The term is in cm²/frame², so a foot that slips by
/// Eq. 2's own threshold (0.02 cm²/frame², 0.14 cm a frame) costs 0.02·weight: about what a
/// one-std error of the features costs in their SmoothL1 term at this weight.
pub const FOOT_CONTACT_WEIGHT: f32 = 1.0;

fn default_frame_latent() -> usize {
    8
}

impl ManifoldConfig {
    /// The paper's: 9 layers, d = 256, z = 8×256, 4 heads, feed-forward 4d.
    pub fn paper(features: usize, frames: usize) -> Self {
        ManifoldConfig {
            features,
            frames,
            d: 256,
            layers: 9,
            heads: 4,
            ff: 1024,
            latent_tokens: 8,
            kl_weight: 1e-4,
            frame_level: false,
            frame_latent: 8,
            position_weight: 1.0,
            joint_velocity_weight: 1.0,
            foot_contact_weight: FOOT_CONTACT_WEIGHT,
            foot_contact_penalty: SlipPenalty::Squared,
        }
    }
    /// A manifold small enough to train on lavapipe.
    pub fn small(features: usize, frames: usize) -> Self {
        ManifoldConfig {
            features,
            frames,
            d: 64,
            layers: 3,
            heads: 4,
            ff: 256,
            latent_tokens: 8,
            kl_weight: 1e-4,
            frame_level: false,
            frame_latent: 8,
            position_weight: 1.0,
            joint_velocity_weight: 1.0,
            foot_contact_weight: FOOT_CONTACT_WEIGHT,
            foot_contact_penalty: SlipPenalty::Squared,
        }
    }
    /// The same sizes with per-frame latents z^i ∈ R⁸ and 8 phase keys.
    pub fn frame_level(mut self) -> Self {
        self.frame_level = true;
        self
    }
    /// The latent's shape per item: [n_z, d], or [T, frame_latent] for the frame-level variant.
    pub fn latent_shape(&self) -> [usize; 2] {
        if self.frame_level {
            [self.frames, self.frame_latent]
        } else {
            [self.latent_tokens, self.d]
        }
    }
}

pub struct Manifold<B: Backend> {
    pub config: ManifoldConfig,
    enc_in: Linear<B>,
    /// the global latent tokens (μ then logσ²), or, frame-level, the phase keys of the decoder
    enc_tokens: Param<B>,
    enc_pos: PositionalEmbedding<B>,
    encoder: SkipTransformer<B>,
    /// frame-level only: Linear(d → 2·frame_latent) on each frame's encoding
    enc_out: Option<Linear<B>>,
    dec_in: Linear<B>,
    dec_pos: PositionalEmbedding<B>,
    decoder: SkipTransformer<B>,
    dec_out: Linear<B>,
}

pub struct EncodeCache<B: Backend> {
    enc_in: LinearCache<B>,
    encoder: SkipCache<B>,
    enc_out: Option<LinearCache<B>>,
    batch: usize,
}

pub struct DecodeCache<B: Backend> {
    dec_in: LinearCache<B>,
    decoder: SkipCache<B>,
    dec_out: LinearCache<B>,
}

impl<B: Backend> Manifold<B> {
    pub fn new(be: &B, config: ManifoldConfig, seed: u64) -> Result<Self> {
        let mut rng = Rng::new(seed);
        let c = &config;
        let (d, nz) = (c.d, c.latent_tokens);
        // frame-level: no latent tokens in the encoder; the same parameter holds the phase keys
        let (tokens, enc_len) =
            if c.frame_level { (nz, c.frames) } else { (2 * nz, 2 * nz + c.frames) };
        Ok(Manifold {
            enc_in: Linear::new(be, "enc_in", c.features, d, &mut rng)?,
            enc_tokens: Param::from_vec(
                be,
                "enc_tokens",
                &rng.vec_normal(tokens * d, if c.frame_level { 1.0 } else { 0.02 }),
                &[tokens, d],
            )?,
            enc_pos: PositionalEmbedding::learned(be, "enc_pos", enc_len, d, &mut rng)?,
            encoder: SkipTransformer::new(
                be, "encoder", c.layers, d, c.heads, c.ff, true, false, &mut rng,
            )?,
            enc_out: if c.frame_level {
                Some(Linear::new(be, "enc_out", d, 2 * c.frame_latent, &mut rng)?)
            } else {
                None
            },
            dec_in: Linear::new(
                be,
                "dec_in",
                if c.frame_level { 3 + c.frame_latent } else { 3 },
                d,
                &mut rng,
            )?,
            dec_pos: PositionalEmbedding::learned(be, "dec_pos", c.frames, d, &mut rng)?,
            decoder: SkipTransformer::new(
                be, "decoder", c.layers, d, c.heads, c.ff, false, true, &mut rng,
            )?,
            dec_out: Linear::new(be, "dec_out", d, c.features, &mut rng)?,
            config,
        })
    }

    fn token_cols(&self) -> usize {
        2 * self.config.latent_tokens * self.config.d
    }

    /// motion [B, T, 12·J] → (μ, logσ²), each [B, n_z, d].
    pub fn encode(
        &self,
        be: &B,
        motion: &B::Tensor,
    ) -> Result<(B::Tensor, B::Tensor, EncodeCache<B>)> {
        let c = &self.config;
        let s = motion.shape();
        if s.len() != 3 || s[1] != c.frames || s[2] != c.features {
            return Err(Error::shape(
                "manifold encode",
                format!("motion {s:?}, expected [B, {}, {}]", c.frames, c.features),
            ));
        }
        let (b, t, d, nz) = (s[0], c.frames, c.d, c.latent_tokens);
        let (x, enc_in) = self.enc_in.forward(be, motion)?;
        if c.frame_level {
            let seq = self.enc_pos.forward(be, &x)?;
            let (h, encoder) = self.encoder.forward(be, &seq, None, None)?;
            let (y, enc_out) =
                self.enc_out.as_ref().expect("frame-level encoder output").forward(be, &h)?;
            let mu = be.slice_last(&y, 0, c.frame_latent)?;
            let logvar = be.slice_last(&y, c.frame_latent, c.frame_latent)?;
            return Ok((
                mu,
                logvar,
                EncodeCache { enc_in, encoder, enc_out: Some(enc_out), batch: b },
            ));
        }
        let tokens = be.add_broadcast(
            &be.zeros(&[b, self.token_cols()])?,
            &be.reshape(&self.enc_tokens.value, &[self.token_cols()])?,
        )?;
        let seq = be.concat_last(&tokens, &be.reshape(&x, &[b, t * d])?)?;
        let seq = self.enc_pos.forward(be, &be.reshape(&seq, &[b, 2 * nz + t, d])?)?;
        let (h, encoder) = self.encoder.forward(be, &seq, None, None)?;
        let flat = be.reshape(&h, &[b, (2 * nz + t) * d])?;
        let mu = be.reshape(&be.slice_last(&flat, 0, nz * d)?, &[b, nz, d])?;
        let logvar = be.reshape(&be.slice_last(&flat, nz * d, nz * d)?, &[b, nz, d])?;
        Ok((mu, logvar, EncodeCache { enc_in, encoder, enc_out: None, batch: b }))
    }

    pub fn encode_backward(
        &self,
        be: &B,
        c: &EncodeCache<B>,
        d_mu: &B::Tensor,
        d_logvar: &B::Tensor,
    ) -> Result<()> {
        let (b, t, d, nz) = (c.batch, self.config.frames, self.config.d, self.config.latent_tokens);
        if let (Some(out), Some(oc)) = (&self.enc_out, &c.enc_out) {
            let d_y = be.concat_last(d_mu, d_logvar)?;
            let d_h = out.backward(be, oc, &d_y)?;
            let (d_seq, _) = self.encoder.backward(be, &c.encoder, &d_h)?;
            self.enc_in.backward(be, &c.enc_in, &self.enc_pos.backward(be, &d_seq)?)?;
            return Ok(());
        }
        let full = (2 * nz + t) * d;
        let d_h = be.add(
            &be.slice_last_backward(&be.reshape(d_mu, &[b, nz * d])?, full, 0)?,
            &be.slice_last_backward(&be.reshape(d_logvar, &[b, nz * d])?, full, nz * d)?,
        )?;
        let (d_seq, _) =
            self.encoder.backward(be, &c.encoder, &be.reshape(&d_h, &[b, 2 * nz + t, d])?)?;
        let d_seq = be.reshape(&self.enc_pos.backward(be, &d_seq)?, &[b, full])?;
        let d_tokens = be.slice_last(&d_seq, 0, self.token_cols())?;
        be.sum_outer_inner(
            &d_tokens,
            b,
            self.token_cols(),
            1,
            &be.reshape(&self.enc_tokens.grad, &[self.token_cols()])?,
            true,
        )?;
        let d_x = be.slice_last(&d_seq, self.token_cols(), t * d)?;
        self.enc_in.backward(be, &c.enc_in, &be.reshape(&d_x, &[b, t, d])?)?;
        Ok(())
    }

    /// (hip [B, T, 3], z [B, n_z, d]) → motion [B, T, 12·J].
    /// Frame-level: z is [B, T, frame_latent] and the memory is the phase keys.
    pub fn decode(
        &self,
        be: &B,
        hip: &B::Tensor,
        z: &B::Tensor,
    ) -> Result<(B::Tensor, DecodeCache<B>)> {
        let c = &self.config;
        let [zt, zd] = c.latent_shape();
        let (zs, hs) = (z.shape(), hip.shape());
        if zs.len() != 3
            || zs[1..] != [zt, zd]
            || hs.len() != 3
            || hs[0] != zs[0]
            || hs[1..] != [c.frames, 3]
        {
            return Err(Error::shape(
                "manifold decode",
                format!(
                    "hip {hs:?} and z {zs:?}, expected [B, {}, 3] and [B, {zt}, {zd}]",
                    c.frames
                ),
            ));
        }
        let (q, dec_in, memory) = if c.frame_level {
            let (q, dec_in) = self.dec_in.forward(be, &be.concat_last(z, hip)?)?;
            let b = zs[0];
            let n = c.latent_tokens * c.d;
            let keys =
                be.add_broadcast(&be.zeros(&[b, n])?, &be.reshape(&self.enc_tokens.value, &[n])?)?;
            (q, dec_in, be.reshape(&keys, &[b, c.latent_tokens, c.d])?)
        } else {
            let (q, dec_in) = self.dec_in.forward(be, hip)?;
            (q, dec_in, z.clone())
        };
        let q = self.dec_pos.forward(be, &q)?;
        let (h, decoder) = self.decoder.forward(be, &q, Some(&memory), None)?;
        let (y, dec_out) = self.dec_out.forward(be, &h)?;
        Ok((y, DecodeCache { dec_in, decoder, dec_out }))
    }

    /// Adds the decoder's gradients; returns (dL/dhip, dL/dz). The style-transfer generator
    /// trains through the frozen decoder with both.
    pub fn decode_backward(
        &self,
        be: &B,
        c: &DecodeCache<B>,
        dy: &B::Tensor,
    ) -> Result<(B::Tensor, B::Tensor)> {
        let d_h = self.dec_out.backward(be, &c.dec_out, dy)?;
        let (d_q, d_z) = self.decoder.backward(be, &c.decoder, &d_h)?;
        let d_q = self.dec_pos.backward(be, &d_q)?;
        let d_in = self.dec_in.backward(be, &c.dec_in, &d_q)?;
        let d_memory =
            d_z.ok_or_else(|| Error::Invalid("the decoder returned no memory gradient".into()))?;
        let cfg = &self.config;
        if cfg.frame_level {
            // the memory is the phase keys: their gradient sums over the batch
            let b = d_memory.shape()[0];
            let n = cfg.latent_tokens * cfg.d;
            be.sum_outer_inner(
                &be.reshape(&d_memory, &[b, n])?,
                b,
                n,
                1,
                &be.reshape(&self.enc_tokens.grad, &[n])?,
                true,
            )?;
            return Ok((
                be.slice_last(&d_in, cfg.frame_latent, 3)?,
                be.slice_last(&d_in, 0, cfg.frame_latent)?,
            ));
        }
        Ok((d_in, d_memory))
    }

    /// Forward and backward of one batch (grads zeroed first); returns the losses, still on the
    /// device. `position` adds the joint-position terms, and `contacts` (the batch's
    /// [`PositionTerm::foot_contacts`]) the foot-contact term.
    pub fn forward_backward(
        &self,
        be: &B,
        motion: &B::Tensor,
        hip: &B::Tensor,
        seed: u32,
        position: Option<&PositionTerm<B>>,
        contacts: Option<&FootContacts<B>>,
    ) -> Result<ManifoldLosses<B>> {
        self.forward_backward_scaled(be, motion, hip, seed, position, contacts, 1.0)
    }

    /// [`Self::forward_backward`] with every gradient multiplied by `loss_scale` (the
    /// gradients of the loss times S; the losses returned are unscaled).
    #[allow(clippy::too_many_arguments)]
    pub fn forward_backward_scaled(
        &self,
        be: &B,
        motion: &B::Tensor,
        hip: &B::Tensor,
        seed: u32,
        position: Option<&PositionTerm<B>>,
        contacts: Option<&FootContacts<B>>,
        loss_scale: f32,
    ) -> Result<ManifoldLosses<B>> {
        self.zero_grads(be)?;
        let (mu, logvar, ec) = self.encode(be, motion)?;
        let z = be.reparameterize(&mu, &logvar, seed)?;
        let (y, dc) = self.decode(be, hip, &z)?;
        let reconstruction = be.smooth_l1(&y, motion)?;
        let kl = be.kl_normal(&mu, &logvar)?;
        let mut d_y = be.smooth_l1_backward(&y, motion, 1.0)?;
        let (position, joint_velocity, foot_contact) = match position {
            Some(term) => {
                let terms = term.forward_backward(be, &y, motion, contacts)?;
                d_y = be.add(&d_y, &terms.d_y)?;
                (Some(terms.position), Some(terms.velocity), terms.foot_contact)
            }
            None => (None, None, None),
        };
        if loss_scale != 1.0 {
            d_y = be.scale(&d_y, loss_scale)?;
        }
        let (_, d_z) = self.decode_backward(be, &dc, &d_y)?;
        let (d_mu, d_lv) = be.reparameterize_backward(&logvar, &d_z, seed)?;
        let (k_mu, k_lv) =
            be.kl_normal_backward(&mu, &logvar, self.config.kl_weight * loss_scale)?;
        self.encode_backward(be, &ec, &be.add(&d_mu, &k_mu)?, &be.add(&d_lv, &k_lv)?)?;
        Ok(ManifoldLosses { reconstruction, kl, position, joint_velocity, foot_contact })
    }

    /// One AdamW step on a batch; the reparameterisation noise comes from `seed`.
    #[allow(clippy::too_many_arguments)]
    pub fn train_step(
        &self,
        be: &B,
        opt: &mut AdamW<B>,
        motion: &B::Tensor,
        hip: &B::Tensor,
        seed: u32,
        position: Option<&PositionTerm<B>>,
        contacts: Option<&FootContacts<B>>,
    ) -> Result<ManifoldLosses<B>> {
        let (losses, _) = self.train_step_scaled(
            be,
            opt,
            motion,
            hip,
            seed,
            position,
            contacts,
            &mut LossScale::off(),
        )?;
        Ok(losses)
    }

    /// [`Self::train_step`] on the loss scaled by `loss_scale` ([`AdamW::step_scaled`]);
    /// also returns whether the step was applied (false: skipped for an overflow).
    #[allow(clippy::too_many_arguments)]
    pub fn train_step_scaled(
        &self,
        be: &B,
        opt: &mut AdamW<B>,
        motion: &B::Tensor,
        hip: &B::Tensor,
        seed: u32,
        position: Option<&PositionTerm<B>>,
        contacts: Option<&FootContacts<B>>,
        loss_scale: &mut LossScale,
    ) -> Result<(ManifoldLosses<B>, bool)> {
        let losses = self.forward_backward_scaled(
            be,
            motion,
            hip,
            seed,
            position,
            contacts,
            loss_scale.scale,
        )?;
        let applied = opt.step_scaled(be, self, loss_scale)?;
        Ok((losses, applied))
    }
}

/// One step's losses (unweighted), as device scalars.
pub struct ManifoldLosses<B: Backend> {
    pub reconstruction: B::Tensor,
    pub kl: B::Tensor,
    /// the joint-position and joint-velocity terms before their weights, when they are on
    pub position: Option<B::Tensor>,
    pub joint_velocity: Option<B::Tensor>,
    /// the foot-contact term before its weight, when it is on and the batch has contacts
    pub foot_contact: Option<B::Tensor>,
}

/// The joint-position, joint-velocity and foot-contact terms of the loss (see the module doc).
pub struct PositionTerm<B: Backend> {
    fk: ForwardKinematics<B>,
    /// 1/s and 1/s_v (the RMS of the stored positions' and velocities' stds, cm and cm/frame)
    inv_scale: f32,
    inv_velocity_scale: f32,
    weight: f32,
    velocity_weight: f32,
    foot_contact_weight: f32,
    foot_contact_penalty: SlipPenalty,
    /// the joints whose Eq. 2 contacts the foot-contact term reads (ankles and toes)
    feet: Vec<usize>,
    /// the features' normalisation, to read the target's foot heights and velocities in cm
    norm: NormStats,
}

/// The Eq. 2 contacts of a batch's target foot joints, in the layout of the velocity term
/// ([B, 3J, T−1]): 1 on a foot joint's three channels at each frame i where that joint of the
/// target is in contact from frame i to i+1, else 0.
pub struct FootContacts<B: Backend> {
    pub mask: B::Tensor,
    /// how many mask elements are 1 (three per planted joint and frame)
    pub count: usize,
}

/// The position, velocity and foot-contact terms (unweighted) and their weighted dL/dy.
pub struct PositionLosses<B: Backend> {
    pub position: B::Tensor,
    pub velocity: B::Tensor,
    pub foot_contact: Option<B::Tensor>,
    pub d_y: B::Tensor,
}

/// RMS over joints of the stds of one 3-channel group of the features (0: p, 3: v).
fn rms_std(norm: &NormStats, joints: usize, first: usize) -> f64 {
    let stds: Vec<f64> = (0..joints)
        .flat_map(|j| norm.std[12 * j + first..12 * j + first + 3].iter().map(|&s| s as f64))
        .collect();
    (stds.iter().map(|s| s * s).sum::<f64>() / stds.len().max(1) as f64).sqrt()
}

impl<B: Backend> PositionTerm<B> {
    /// For features of `skeleton` normalised by `norm`, with the config's three weights.
    pub fn new(
        be: &B,
        skeleton: &Skeleton,
        norm: &NormStats,
        config: &ManifoldConfig,
    ) -> Result<Self> {
        Self::with_kinematics(
            ForwardKinematics::new(be, skeleton, Some(norm))?,
            norm,
            config,
            &foot_joints(skeleton),
        )
    }

    pub fn with_kinematics(
        fk: ForwardKinematics<B>,
        norm: &NormStats,
        config: &ManifoldConfig,
        feet: &[usize],
    ) -> Result<Self> {
        let (s, s_v) = (rms_std(norm, fk.joints, 0), rms_std(norm, fk.joints, 3));
        if !(s > 0.0 && s_v > 0.0) {
            return Err(Error::Invalid("the position or velocity features have no spread: the joint-position terms need a scale".into()));
        }
        if let Some(&j) = feet.iter().find(|&&j| j >= fk.joints) {
            return Err(Error::Invalid(format!(
                "foot joint {j} is not one of the skeleton's {} joints",
                fk.joints
            )));
        }
        Ok(PositionTerm {
            inv_scale: (1.0 / s) as f32,
            inv_velocity_scale: (1.0 / s_v) as f32,
            weight: config.position_weight,
            velocity_weight: config.joint_velocity_weight,
            foot_contact_weight: config.foot_contact_weight,
            foot_contact_penalty: config.foot_contact_penalty,
            feet: feet.to_vec(),
            norm: norm.clone(),
            fk,
        })
    }

    /// The foot contacts of a batch of normalised target features ([B, T, 12·J], on the host,
    /// as the training loop builds it), by the contact labels' physical test
    /// (`ContactThresholds::PHYSICAL`) on each foot joint's stored velocity (the world
    /// displacement to the next frame) and its height above its ground level in the window;
    /// None when the term is off or no foot is in contact. The shipped manifolds were trained
    /// with the literal Eq. 2 test (0.02 cm²/frame², 10 cm above the floor).
    pub fn foot_contacts(
        &self,
        be: &B,
        motion: &[f32],
        b: usize,
        t: usize,
    ) -> Result<Option<FootContacts<B>>> {
        let (j3, f) = (3 * self.fk.joints, FEATURES_PER_JOINT * self.fk.joints);
        if self.foot_contact_weight == 0.0 || t < 2 {
            return Ok(None);
        }
        expect_shape("foot contacts", "motion", &[motion.len()], &[b * t * f])?;
        let cm =
            |i: usize, k: usize| (motion[i * f + k] * self.norm.std[k] + self.norm.mean[k]) as f64;
        let mut mask = vec![0f32; b * j3 * (t - 1)];
        let mut count = 0;
        let th = ContactThresholds::PHYSICAL;
        for item in 0..b {
            for &j in &self.feet {
                let (p, v) = (FEATURES_PER_JOINT * j, FEATURES_PER_JOINT * j + 3);
                // the joint's ground level: its 5th-percentile height over the window, as the
                // labels take it over a clip
                let mut heights: Vec<f64> = (0..t).map(|i| cm(item * t + i, p + 1)).collect();
                heights.sort_by(f64::total_cmp);
                let ground = heights[(heights.len() as f64 * 0.05) as usize].max(0.0);
                for i in 0..t - 1 {
                    let frame = item * t + i;
                    let speed2 = (0..3).map(|c| cm(frame, v + c).powi(2)).sum::<f64>();
                    if th.planted(speed2, cm(frame, p + 1) - ground) {
                        for c in 0..3 {
                            mask[(item * j3 + 3 * j + c) * (t - 1) + i] = 1.0;
                        }
                        count += 3;
                    }
                }
            }
        }
        if count == 0 {
            return Ok(None);
        }
        Ok(Some(FootContacts { mask: be.from_slice(&mask, &[b, j3, t - 1])?, count }))
    }

    /// y and target [B, T, F] → the three terms and their weighted dL/dy. The foot-contact term
    /// is the mean, over the target's contact frames of each foot joint, of the squared
    /// (cm²/frame²) or absolute (cm/frame, [`SlipPenalty`]) difference between the decoded and
    /// the target per-frame displacement: the
    /// root frame's own motion is the same in both (the decoder's input), so this is the
    /// decoded foot's slip where the target's foot is planted.
    pub fn forward_backward(
        &self,
        be: &B,
        y: &B::Tensor,
        target: &B::Tensor,
        contacts: Option<&FootContacts<B>>,
    ) -> Result<PositionLosses<B>> {
        let (b, t) = (y.shape()[0], y.shape()[1]);
        let (predicted, cache) = self.fk.forward(be, y)?;
        let (wanted, _) = self.fk.forward(be, target)?;
        // positions, in units of s
        let (p_hat, p) =
            (be.scale(&predicted, self.inv_scale)?, be.scale(&wanted, self.inv_scale)?);
        let position = be.smooth_l1(&p_hat, &p)?;
        let mut d_predicted =
            be.scale(&be.smooth_l1_backward(&p_hat, &p, self.weight)?, self.inv_scale)?;
        // velocities: consecutive-frame differences along time, in units of s_v
        let j3 = 3 * self.fk.joints;
        let by_time = |x: &B::Tensor| -> Result<B::Tensor> {
            be.transpose_last2(&be.reshape(x, &[b, t, j3])?)
        };
        let difference = |x: &B::Tensor| -> Result<B::Tensor> {
            let x = by_time(x)?;
            be.scale(
                &be.add_scaled(&be.slice_last(&x, 1, t - 1)?, &be.slice_last(&x, 0, t - 1)?, -1.0)?,
                self.inv_velocity_scale,
            )
        };
        let (v_hat, v) = (difference(&predicted)?, difference(&wanted)?);
        let velocity = be.smooth_l1(&v_hat, &v)?;
        let mut d_v = be.scale(
            &be.smooth_l1_backward(&v_hat, &v, self.velocity_weight)?,
            self.inv_velocity_scale,
        )?;
        let foot_contact = match contacts {
            Some(c) => {
                expect_shape("foot-contact term", "contact mask", c.mask.shape(), v.shape())?;
                // the penalty's mean over all n elements of the masked displacements (the
                // others are 0 in both), rescaled to a mean over the contact elements and from
                // units of s_v to cm
                let s_v = 1.0 / self.inv_velocity_scale;
                let per_contact = c.mask.numel() as f32 / c.count as f32;
                let (m_hat, m) = (be.mul(&c.mask, &v_hat)?, be.mul(&c.mask, &v)?);
                // d/dv̂ of w·(the term), back to cm like d_v above
                let (loss, d_masked) = match self.foot_contact_penalty {
                    SlipPenalty::Squared => {
                        let to_mean_cm2 = per_contact * s_v * s_v;
                        (
                            be.scale(&be.mse(&m_hat, &m)?, to_mean_cm2)?,
                            be.mse_backward(&m_hat, &m, self.foot_contact_weight * to_mean_cm2)?,
                        )
                    }
                    SlipPenalty::Absolute => {
                        let to_mean_cm = per_contact * s_v;
                        (
                            be.scale(&be.l1(&m_hat, &m)?, to_mean_cm)?,
                            be.l1_backward(&m_hat, &m, self.foot_contact_weight * to_mean_cm)?,
                        )
                    }
                };
                d_v = be
                    .add(&d_v, &be.scale(&be.mul(&c.mask, &d_masked)?, self.inv_velocity_scale)?)?;
                Some(loss)
            }
            None => None,
        };
        let d_by_time = be.add_scaled(
            &be.slice_last_backward(&d_v, t, 1)?,
            &be.slice_last_backward(&d_v, t, 0)?,
            -1.0,
        )?;
        let d_from_velocity = be.reshape(&be.transpose_last2(&d_by_time)?, predicted.shape())?;
        d_predicted = be.add(&d_predicted, &d_from_velocity)?;
        Ok(PositionLosses {
            position,
            velocity,
            foot_contact,
            d_y: self.fk.backward(be, &cache, &d_predicted)?,
        })
    }
}

impl<B: Backend> ParamSet<B> for Manifold<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        self.enc_in.visit_params(f);
        f(&self.enc_tokens);
        self.enc_pos.visit_params(f);
        self.encoder.visit_params(f);
        if let Some(l) = &self.enc_out {
            l.visit_params(f);
        }
        self.dec_in.visit_params(f);
        self.dec_pos.visit_params(f);
        self.decoder.visit_params(f);
        self.dec_out.visit_params(f);
    }
}

/// Loads a trained manifold with its (motion, hip) normalisation.
/// A manifold checkpoint: the model, its (motion, hip) normalisation and its metadata.
pub fn load<B: Backend>(
    be: &B,
    path: &std::path::Path,
) -> Result<(Manifold<B>, (NormStats, NormStats), CheckpointMeta)> {
    let meta = crate::nn::checkpoint::read_meta(path)?;
    if meta.model != "manifold" {
        return Err(Error::Invalid(format!(
            "{}: a {} checkpoint, not a manifold",
            path.display(),
            meta.model
        )));
    }
    let config: ManifoldConfig = serde_json::from_value(meta.config.clone())
        .map_err(|e| Error::Invalid(format!("{}: bad config ({e})", path.display())))?;
    let model = Manifold::new(be, config, 0)?;
    crate::nn::checkpoint::load_weights(be, &model, path)?;
    let motion = meta
        .output_norm
        .clone()
        .ok_or_else(|| Error::Invalid(format!("{}: no motion normalisation", path.display())))?;
    Ok((model, (motion, meta.input_norm.clone()), meta))
}
