//! The style-transfer generator (supplement §1.2.2): style GCNs, contact GCNs, AdaIN, the
//! trajectory CNN and a transformer that outputs the hip signal h and the manifold latent z,
//! which the frozen CVAE decoder turns into motion.
//!
//! Shapes (T frames, J joints, F = 12·J features, P = 5 body parts):
//! - Both GCN encoders: [B, T, J, 12] → GCN block at joint level (3 hop slices) → pool to mid
//!   nodes and halve time → GCN block at mid level (2 slices) → pool to body parts → GCN block
//!   at part level (2 slices) → [B, T/2, P, C]. The contact encoder uses instance norm in its
//!   blocks, the style encoder none (as Motion Puzzle's content and style encoders). The
//!   inputs' hips joint features are zeroed by the caller (the supplement: "we exclude the hip
//!   from M_s and M_c").
//! - Style code: the style encoder's output averaged over time, [B, P·C], then an MLP
//!   (Linear, LeakyReLU, Linear) to (γ, β), each [B, P·C].
//! - AdaIN: (1 + γ)·IN(contact code) + β, per body-part channel.
//! - Trajectory CNN on the trajectory source's hip signal only: three blocks (16, 32, 32
//!   channels), each a linear layer (a kernel-1 conv) and three residual kernel-3 convs, each
//!   block followed by average pooling ×2: [B, 3, T] → [B, 32, T/8], upsampled ×4 to T/2. It
//!   carries the coarse path; the fine hip oscillation that sets contact timing comes from the
//!   contact code.
//! - Transformer: concat(AdaIN output, trajectory features) → Linear to d → upsampled ×2 to T
//!   frames → n_z learned latent query tokens prepended → learned positional embedding → post-
//!   norm self-attention blocks → the token outputs through Linear(d → d_z) give z [B, n_z, d_z],
//!   the frame outputs through Linear(d → 3) give h [B, T, 3] (the manifold's normalised hip).
//! - The "constrain foot velocity" ablation (Table 2) has no manifold: a Linear(d → F) on the
//!   frame outputs gives the motion directly.
use crate::backend::{Activation, Backend, Conv1dSpec, Padding, TensorMeta};
use crate::error::{Error, Result};
use crate::motion::skeleton::Skeleton;
use crate::nn::activation::ActivationCache;
use crate::nn::conv1d::Conv1dCache;
use crate::nn::gcn::{GcnBlock, GcnBlockCache, GraphPool, SkeletonGraph};
use crate::nn::linear::LinearCache;
use crate::nn::positional::PositionalEmbedding;
use crate::nn::transformer::{BlockCache, TransformerBlock};
use crate::nn::{ActivationLayer, Conv1d, Linear, Param, ParamSet};
use crate::rng::Rng;

pub const BODY_PARTS: usize = 5;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeneratorConfig {
    pub joints: usize,
    /// window length; a multiple of 8 (three ×2 poolings in the trajectory CNN)
    pub frames: usize,
    /// GCN channels at the joint, mid and part levels
    pub gcn_channels: [usize; 3],
    pub style_hidden: usize,
    pub trajectory_channels: [usize; 3],
    pub d_model: usize,
    pub layers: usize,
    pub heads: usize,
    pub ff: usize,
    /// the manifold's latent: n_z tokens of width d_z
    pub latent_tokens: usize,
    pub latent_dim: usize,
    /// Table 2's ablation: no manifold, the transformer outputs the motion directly
    pub direct_output: bool,
    /// for the frame-level manifold: z is per frame, [T, latent_dim], read from the frame
    /// outputs, and there are no latent query tokens
    #[serde(default)]
    pub frame_level: bool,
}

impl GeneratorConfig {
    /// The paper's sizes where it gives them (trajectory CNN 16/32/32, transformer d = 256 with
    /// 3 layers), Motion Puzzle's GCN widths otherwise.
    pub fn paper(joints: usize, frames: usize, latent_tokens: usize, latent_dim: usize) -> Self {
        GeneratorConfig {
            joints,
            frames,
            gcn_channels: [64, 128, 256],
            style_hidden: 256,
            trajectory_channels: [16, 32, 32],
            d_model: 256,
            layers: 3,
            heads: 4,
            ff: 1024,
            latent_tokens,
            latent_dim,
            direct_output: false,
            frame_level: false,
        }
    }
    /// Small enough to train on lavapipe.
    pub fn small(joints: usize, frames: usize, latent_tokens: usize, latent_dim: usize) -> Self {
        GeneratorConfig {
            joints,
            frames,
            gcn_channels: [16, 32, 32],
            style_hidden: 64,
            trajectory_channels: [16, 32, 32],
            d_model: 64,
            layers: 3,
            heads: 4,
            ff: 128,
            latent_tokens,
            latent_dim,
            direct_output: false,
            frame_level: false,
        }
    }
    /// Latent query tokens of the transformer (none for a frame-level manifold).
    pub fn query_tokens(&self) -> usize {
        if self.frame_level {
            0
        } else {
            self.latent_tokens
        }
    }
    pub fn features(&self) -> usize {
        self.joints * 12
    }
    pub fn code_width(&self) -> usize {
        BODY_PARTS * self.gcn_channels[2]
    }
    fn check(&self) -> Result<()> {
        if self.frames < 8 || !self.frames.is_multiple_of(8) {
            return Err(Error::Invalid(format!(
                "the generator's window ({} frames) must be a positive multiple of 8",
                self.frames
            )));
        }
        Ok(())
    }
}

const LEAKY: ActivationLayer = ActivationLayer(Activation::LeakyRelu(0.2));

/// The three-level GCN encoder shared in shape by the style and contact branches.
pub struct GraphEncoder<B: Backend> {
    blocks: [GcnBlock<B>; 3],
    pool_mid: GraphPool<B>,
    pool_part: GraphPool<B>,
}

pub struct GraphEncoderCache<B: Backend> {
    blocks: Vec<GcnBlockCache<B>>,
    /// input shapes of the two graph poolings and of the time pooling
    pool_mid_in: Vec<usize>,
    time_pool_in: Vec<usize>,
    pool_part_in: Vec<usize>,
}

impl<B: Backend> GraphEncoder<B> {
    fn new(
        be: &B,
        name: &str,
        graph: &SkeletonGraph,
        c: &GeneratorConfig,
        instance_norm: bool,
        rng: &mut Rng,
    ) -> Result<Self> {
        let ch = c.gcn_channels;
        let [joint, mid, part] = &graph.levels;
        Ok(GraphEncoder {
            blocks: [
                GcnBlock::new(
                    be,
                    &format!("{name}.joint"),
                    joint,
                    3,
                    12,
                    ch[0],
                    5,
                    instance_norm,
                    rng,
                )?,
                GcnBlock::new(
                    be,
                    &format!("{name}.mid"),
                    mid,
                    2,
                    ch[0],
                    ch[1],
                    5,
                    instance_norm,
                    rng,
                )?,
                GcnBlock::new(
                    be,
                    &format!("{name}.part"),
                    part,
                    2,
                    ch[1],
                    ch[2],
                    3,
                    instance_norm,
                    rng,
                )?,
            ],
            pool_mid: GraphPool::new(be, mid)?,
            pool_part: GraphPool::new(be, part)?,
        })
    }

    /// motion [B, T, 12·J] → code [B, T/2, P·C].
    fn forward(
        &self,
        be: &B,
        motion: &B::Tensor,
        joints: usize,
    ) -> Result<(B::Tensor, GraphEncoderCache<B>)> {
        let s = motion.shape().to_vec();
        let (b, t) = (s[0], s[1]);
        let (h, c0) = self.blocks[0].forward(be, &be.reshape(motion, &[b, t, joints, 12])?)?;
        let pool_mid_in = h.shape().to_vec();
        let h = self.pool_mid.forward(be, &h)?;
        let hs = h.shape().to_vec();
        let time_pool_in = vec![b, t, hs[2] * hs[3]];
        let h = be.avg_pool_time(&be.reshape(&h, &time_pool_in)?, 2)?;
        let h = be.reshape(&h, &[b, t / 2, hs[2], hs[3]])?;
        let (h, c1) = self.blocks[1].forward(be, &h)?;
        let pool_part_in = h.shape().to_vec();
        let h = self.pool_part.forward(be, &h)?;
        let (h, c2) = self.blocks[2].forward(be, &h)?;
        let hs = h.shape().to_vec();
        Ok((
            be.reshape(&h, &[b, t / 2, hs[2] * hs[3]])?,
            GraphEncoderCache { blocks: vec![c0, c1, c2], pool_mid_in, time_pool_in, pool_part_in },
        ))
    }

    /// Adds the encoder's gradients; returns dL/dmotion [B, T, 12·J].
    fn backward(&self, be: &B, c: &GraphEncoderCache<B>, d_code: &B::Tensor) -> Result<B::Tensor> {
        let pp = &c.pool_part_in;
        let d = be.reshape(d_code, &[pp[0], pp[1], BODY_PARTS, d_code.shape()[2] / BODY_PARTS])?;
        let d = self.blocks[2].backward(be, &c.blocks[2], &d)?;
        let d = self.pool_part.backward(be, pp, &d)?;
        let d = self.blocks[1].backward(be, &c.blocks[1], &d)?;
        let tp = &c.time_pool_in;
        let d =
            be.avg_pool_time_backward(&be.reshape(&d, &[tp[0], tp[1] / 2, tp[2]])?, 2, tp[1])?;
        let pm = &c.pool_mid_in;
        let mid_shape = [pm[0], pm[1], tp[2] / pm[3], pm[3]];
        let d = self.pool_mid.backward(be, pm, &be.reshape(&d, &mid_shape)?)?;
        let d = self.blocks[0].backward(be, &c.blocks[0], &d)?;
        be.reshape(&d, &[pm[0], pm[1], pm[2] * 12])
    }
}

impl<B: Backend> ParamSet<B> for GraphEncoder<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        for b in &self.blocks {
            b.visit_params(f);
        }
    }
}

/// One trajectory CNN block: linear (kernel-1 conv), three residual kernel-3 convs, pool ×2.
struct TrajectoryBlock<B: Backend> {
    linear: Conv1d<B>,
    residual: [Conv1d<B>; 3],
}

struct TrajectoryBlockCache<B: Backend> {
    linear: Conv1dCache<B>,
    linear_act: ActivationCache<B>,
    residual: Vec<(Conv1dCache<B>, ActivationCache<B>)>,
    pool_in: Vec<usize>,
}

impl<B: Backend> TrajectoryBlock<B> {
    fn new(be: &B, name: &str, c_in: usize, c: usize, rng: &mut Rng) -> Result<Self> {
        let spec = Conv1dSpec::new(Padding::Reflect);
        Ok(TrajectoryBlock {
            linear: Conv1d::new(be, &format!("{name}.linear"), c_in, c, 1, spec, rng)?,
            residual: [0, 1, 2]
                .map(|i| Conv1d::new(be, &format!("{name}.residual{i}"), c, c, 3, spec, rng))
                .into_iter()
                .collect::<Result<Vec<_>>>()?
                .try_into()
                .map_err(|_| Error::Invalid("three residual convs".into()))?,
        })
    }
    /// [B, C_in, T] → [B, C, T/2]
    fn forward(&self, be: &B, x: &B::Tensor) -> Result<(B::Tensor, TrajectoryBlockCache<B>)> {
        let (h, linear) = self.linear.forward(be, x)?;
        let (mut h, linear_act) = LEAKY.forward(be, &h)?;
        let mut residual = Vec::new();
        for conv in &self.residual {
            let (r, cc) = conv.forward(be, &h)?;
            let (r, ac) = LEAKY.forward(be, &r)?;
            h = be.add(&h, &r)?;
            residual.push((cc, ac));
        }
        let s = h.shape().to_vec();
        let pool_in = vec![s[0] * s[1], s[2], 1];
        let y = be.avg_pool_time(&be.reshape(&h, &pool_in)?, 2)?;
        Ok((
            be.reshape(&y, &[s[0], s[1], s[2] / 2])?,
            TrajectoryBlockCache { linear, linear_act, residual, pool_in },
        ))
    }
    fn backward(&self, be: &B, c: &TrajectoryBlockCache<B>, dy: &B::Tensor) -> Result<B::Tensor> {
        let p = &c.pool_in;
        let ds = dy.shape().to_vec();
        let mut d = be.reshape(
            &be.avg_pool_time_backward(&be.reshape(dy, &[p[0], p[1] / 2, 1])?, 2, p[1])?,
            &[ds[0], ds[1], p[1]],
        )?;
        for (conv, (cc, ac)) in self.residual.iter().zip(&c.residual).rev() {
            let dr = conv.backward(be, cc, &LEAKY.backward(be, ac, &d)?)?;
            d = be.add(&d, &dr)?;
        }
        let d = LEAKY.backward(be, &c.linear_act, &d)?;
        self.linear.backward(be, &c.linear, &d)
    }
}

/// Everything the backward pass needs from one generator forward.
pub struct GeneratorCache<B: Backend> {
    /// None where a blend took that factor whole from its source (inference only: there is no
    /// backward through such a forward)
    style: Option<GraphEncoderCache<B>>,
    style_mlp: Option<(LinearCache<B>, ActivationCache<B>, LinearCache<B>)>,
    contact: Option<GraphEncoderCache<B>>,
    /// (instance-norm input, mean, rstd), x̂ and γ of the AdaIN
    adain: (B::Tensor, B::Tensor, B::Tensor, B::Tensor, B::Tensor),
    trajectory: Vec<TrajectoryBlockCache<B>>,
    mix: LinearCache<B>,
    blocks: Vec<BlockCache<B>>,
    z_out: LinearCache<B>,
    hip_out: LinearCache<B>,
    motion_out: Option<LinearCache<B>>,
    batch: usize,
}

/// A generator forward's outputs: the manifold's normalised hip and latent, or (the ablation)
/// the motion directly.
pub struct GeneratorOutput<B: Backend> {
    pub hip: B::Tensor,
    pub z: B::Tensor,
    pub motion: Option<B::Tensor>,
    /// the style encoder's time-averaged output [B, P·C] (the style code before the MLP); the
    /// blend's style code where the blend took the style whole
    pub style_code: B::Tensor,
}

pub struct Generator<B: Backend> {
    pub config: GeneratorConfig,
    style_encoder: GraphEncoder<B>,
    style_mlp: (Linear<B>, Linear<B>),
    contact_encoder: GraphEncoder<B>,
    trajectory: Vec<TrajectoryBlock<B>>,
    mix: Linear<B>,
    tokens: Param<B>,
    positional: PositionalEmbedding<B>,
    blocks: Vec<TransformerBlock<B>>,
    z_out: Linear<B>,
    hip_out: Linear<B>,
    motion_out: Option<Linear<B>>,
}

/// Which source feeds each factor, and how far: weight w mixes w·(source) + (1 − w)·(content).
/// The caller supplies the content's own inputs beside each source. The style source comes as
/// its code ([`Generator::style_code`], [B, P·C]), so a caller can pool it over more of the
/// style clip than one window.
pub struct Blend<'a, B: Backend> {
    pub style: (&'a B::Tensor, f32),
    pub contact: (&'a B::Tensor, f32),
    pub trajectory: (&'a B::Tensor, f32),
}

impl<B: Backend> Generator<B> {
    pub fn new(be: &B, skeleton: &Skeleton, config: GeneratorConfig, seed: u64) -> Result<Self> {
        config.check()?;
        if skeleton.len() != config.joints {
            return Err(Error::Invalid(format!(
                "the generator is configured for {} joints, the skeleton has {}",
                config.joints,
                skeleton.len()
            )));
        }
        let mut rng = Rng::new(seed);
        let graph = SkeletonGraph::new(skeleton);
        let c = &config;
        let (d, code) = (c.d_model, c.code_width());
        let tc = c.trajectory_channels;
        Ok(Generator {
            style_encoder: GraphEncoder::new(be, "style", &graph, c, false, &mut rng)?,
            style_mlp: (
                Linear::new(be, "style_mlp.0", code, c.style_hidden, &mut rng)?,
                Linear::new(be, "style_mlp.1", c.style_hidden, 2 * code, &mut rng)?,
            ),
            contact_encoder: GraphEncoder::new(be, "contact", &graph, c, true, &mut rng)?,
            trajectory: vec![
                TrajectoryBlock::new(be, "trajectory.0", 3, tc[0], &mut rng)?,
                TrajectoryBlock::new(be, "trajectory.1", tc[0], tc[1], &mut rng)?,
                TrajectoryBlock::new(be, "trajectory.2", tc[1], tc[2], &mut rng)?,
            ],
            mix: Linear::new(be, "mix", code + tc[2], d, &mut rng)?,
            tokens: Param::from_vec(
                be,
                "tokens",
                &rng.vec_normal(c.query_tokens().max(1) * d, 0.02),
                &[c.query_tokens().max(1), d],
            )?,
            positional: PositionalEmbedding::learned(
                be,
                "positional",
                c.query_tokens() + c.frames,
                d,
                &mut rng,
            )?,
            blocks: (0..c.layers)
                .map(|i| {
                    TransformerBlock::new(
                        be,
                        &format!("transformer.{i}"),
                        d,
                        c.heads,
                        c.ff,
                        true,
                        false,
                        &mut rng,
                    )
                })
                .collect::<Result<_>>()?,
            z_out: Linear::new(be, "z_out", d, c.latent_dim, &mut rng)?,
            hip_out: Linear::new(be, "hip_out", d, 3, &mut rng)?,
            motion_out: if c.direct_output {
                Some(Linear::new(be, "motion_out", d, c.features(), &mut rng)?)
            } else {
                None
            },
            config,
        })
    }

    fn check_input(&self, what: &str, x: &B::Tensor, width: usize) -> Result<()> {
        let s = x.shape();
        if s.len() != 3 || s[1] != self.config.frames || s[2] != width {
            return Err(Error::shape(
                "generator",
                format!("{what} {s:?}, expected [B, {}, {width}]", self.config.frames),
            ));
        }
        Ok(())
    }

    /// Forward with every factor at full weight from its own source (training).
    pub fn forward(
        &self,
        be: &B,
        style: &B::Tensor,
        contact: &B::Tensor,
        trajectory: &B::Tensor,
    ) -> Result<(GeneratorOutput<B>, GeneratorCache<B>)> {
        self.forward_blend(be, style, contact, trajectory, None)
    }

    /// Forward where each factor may be interpolated with the content's own: with `blend`, the
    /// style's (γ, β), the contact code and the trajectory input are each w·source + (1 − w)·
    /// content, the content's inputs being `style`, `contact` and `trajectory` here and the
    /// sources those in `blend`. Weights 0 give the content's reconstruction.
    pub fn forward_blend(
        &self,
        be: &B,
        style: &B::Tensor,
        contact: &B::Tensor,
        trajectory: &B::Tensor,
        blend: Option<&Blend<B>>,
    ) -> Result<(GeneratorOutput<B>, GeneratorCache<B>)> {
        let c = &self.config;
        let f = c.features();
        self.check_input("style motion", style, f)?;
        self.check_input("contact motion", contact, f)?;
        self.check_input("trajectory hip", trajectory, 3)?;
        let (b, t, d, nz, code) =
            (style.shape()[0], c.frames, c.d_model, c.query_tokens(), c.code_width());
        let lerp = |own: &B::Tensor, other: &B::Tensor, w: f32| -> Result<B::Tensor> {
            be.add_scaled(&be.scale(own, 1.0 - w)?, other, w)
        };

        // A factor a blend takes whole (weight 1) does not depend on the content's own input, so
        // that input's encoder is not run: a library transfer at full weights skips two of its
        // three graph encoders.
        let whole = |w: f32| w == 1.0;

        // style: encoder → time average → MLP → (γ, β)
        let (style_code, style_cache, style_mlp, gamma_beta) = match blend {
            Some(bl) if whole(bl.style.1) => {
                (bl.style.0.clone(), None, None, self.style_parameters(be, bl.style.0)?.0)
            }
            _ => {
                let (style_code, style_cache) = self.style_code(be, style)?;
                let (mut gamma_beta, style_mlp) = self.style_parameters(be, &style_code)?;
                if let Some(bl) = blend {
                    let (other, _) = self.style_parameters(be, bl.style.0)?;
                    gamma_beta = lerp(&gamma_beta, &other, bl.style.1)?;
                }
                (style_code, Some(style_cache), Some(style_mlp), gamma_beta)
            }
        };
        let gamma = be.slice_last(&gamma_beta, 0, code)?;
        let beta = be.slice_last(&gamma_beta, code, code)?;

        // contact: encoder → instance norm → AdaIN
        let (contact_code, contact_cache) = match blend {
            Some(bl) if whole(bl.contact.1) => {
                (self.contact_encoder.forward(be, bl.contact.0, c.joints)?.0, None)
            }
            _ => {
                let (mut contact_code, contact_cache) =
                    self.contact_encoder.forward(be, contact, c.joints)?;
                if let Some(bl) = blend {
                    let (other, _) = self.contact_encoder.forward(be, bl.contact.0, c.joints)?;
                    contact_code = lerp(&contact_code, &other, bl.contact.1)?;
                }
                (contact_code, Some(contact_cache))
            }
        };
        let (xhat, mean, rstd) = be.instance_norm(&contact_code, 1e-5)?;
        let styled = be.adain(&xhat, &gamma, &beta)?;

        // trajectory CNN on the hip signal, [B, T, 3] → [B, T/2, C]
        let trajectory = match blend {
            Some(bl) => lerp(trajectory, bl.trajectory.0, bl.trajectory.1)?,
            None => trajectory.clone(),
        };
        let mut h = be.transpose_last2(&trajectory)?;
        let mut trajectory_caches = Vec::new();
        for block in &self.trajectory {
            let (y, cache) = block.forward(be, &h)?;
            h = y;
            trajectory_caches.push(cache);
        }
        let tc = c.trajectory_channels[2];
        let h = be.reshape(
            &be.upsample_time(&be.reshape(&h, &[b * tc, t / 8, 1])?, 4, 1.0)?,
            &[b, tc, t / 2],
        )?;
        let traj_features = be.transpose_last2(&h)?;

        // transformer over latent tokens and frames
        let (x, mix) = self.mix.forward(be, &be.concat_last(&styled, &traj_features)?)?;
        let x = be.upsample_time(&x, 2, 1.0)?;
        let seq = if nz == 0 {
            x
        } else {
            let tokens = be.add_broadcast(
                &be.zeros(&[b, nz * d])?,
                &be.reshape(&self.tokens.value, &[nz * d])?,
            )?;
            be.reshape(&be.concat_last(&tokens, &be.reshape(&x, &[b, t * d])?)?, &[b, nz + t, d])?
        };
        let mut h = self.positional.forward(be, &seq)?;
        let mut blocks = Vec::new();
        for block in &self.blocks {
            let (y, cache) = block.forward(be, &h, None, None)?;
            h = y;
            blocks.push(cache);
        }
        let frame_out = if nz == 0 {
            h.clone()
        } else {
            be.reshape(
                &be.slice_last(&be.reshape(&h, &[b, (nz + t) * d])?, nz * d, t * d)?,
                &[b, t, d],
            )?
        };
        // z from the latent tokens, or per frame for a frame-level manifold
        let (z, z_out) = if nz == 0 {
            self.z_out.forward(be, &frame_out)?
        } else {
            self.z_out.forward(
                be,
                &be.reshape(
                    &be.slice_last(&be.reshape(&h, &[b, (nz + t) * d])?, 0, nz * d)?,
                    &[b, nz, d],
                )?,
            )?
        };
        let (hip, hip_out) = self.hip_out.forward(be, &frame_out)?;
        let (motion, motion_out) = match &self.motion_out {
            Some(l) => {
                let (m, mc) = l.forward(be, &frame_out)?;
                (Some(m), Some(mc))
            }
            None => (None, None),
        };
        let cache = GeneratorCache {
            style: style_cache,
            style_mlp,
            contact: contact_cache,
            adain: (contact_code, mean, rstd, xhat, gamma),
            trajectory: trajectory_caches,
            mix,
            blocks,
            z_out,
            hip_out,
            motion_out,
            batch: b,
        };
        Ok((GeneratorOutput { hip, z, motion, style_code }, cache))
    }

    /// The style encoder alone: motion [B, T, F] → its time-averaged code [B, P·C] (the style
    /// loss compares the output's with the style source's).
    pub fn style_code(
        &self,
        be: &B,
        motion: &B::Tensor,
    ) -> Result<(B::Tensor, GraphEncoderCache<B>)> {
        let (b, t) = (motion.shape()[0], self.config.frames);
        let (code, cache) = self.style_encoder.forward(be, motion, self.config.joints)?;
        Ok((
            be.reshape(
                &be.pool_time(&code, t / 2, 2.0 / t as f32)?,
                &[b, self.config.code_width()],
            )?,
            cache,
        ))
    }

    /// The style MLP: style code [B, P·C] → (γ, β) concatenated, [B, 2·P·C].
    #[allow(clippy::type_complexity)]
    fn style_parameters(
        &self,
        be: &B,
        style_code: &B::Tensor,
    ) -> Result<(B::Tensor, (LinearCache<B>, ActivationCache<B>, LinearCache<B>))> {
        let (h, l0) = self.style_mlp.0.forward(be, style_code)?;
        let (h, a0) = LEAKY.forward(be, &h)?;
        let (gamma_beta, l1) = self.style_mlp.1.forward(be, &h)?;
        Ok((gamma_beta, (l0, a0, l1)))
    }

    /// Backward of `style_code`: adds the style encoder's gradients, returns dL/dmotion.
    pub fn style_code_backward(
        &self,
        be: &B,
        cache: &GraphEncoderCache<B>,
        d_code: &B::Tensor,
    ) -> Result<B::Tensor> {
        let (b, t, code) = (d_code.shape()[0], self.config.frames, self.config.code_width());
        let d = be.upsample_time(&be.reshape(d_code, &[b, 1, code])?, t / 2, 2.0 / t as f32)?;
        self.style_encoder.backward(be, cache, &d)
    }

    /// Adds every generator gradient from dL/dh, dL/dz (and, for the ablation, dL/dmotion),
    /// and dL/d(style code) when a loss reads it. The trajectory input's gradient is dropped.
    pub fn backward(
        &self,
        be: &B,
        c: &GeneratorCache<B>,
        d_hip: &B::Tensor,
        d_z: Option<&B::Tensor>,
        d_motion: Option<&B::Tensor>,
        d_style_code: Option<&B::Tensor>,
    ) -> Result<()> {
        let cfg = &self.config;
        let (b, t, d, nz, code) =
            (c.batch, cfg.frames, cfg.d_model, cfg.query_tokens(), cfg.code_width());
        let full = (nz + t) * d;
        let mut d_frame = self.hip_out.backward(be, &c.hip_out, d_hip)?;
        if let (Some(l), Some(mc), Some(dm)) = (&self.motion_out, &c.motion_out, d_motion) {
            d_frame = be.add(&d_frame, &l.backward(be, mc, dm)?)?;
        }
        let mut d_h = if nz == 0 {
            if let Some(dz) = d_z {
                d_frame = be.add(&d_frame, &self.z_out.backward(be, &c.z_out, dz)?)?;
            }
            d_frame
        } else {
            let mut d_flat =
                be.slice_last_backward(&be.reshape(&d_frame, &[b, t * d])?, full, nz * d)?;
            if let Some(dz) = d_z {
                let d_tok = self.z_out.backward(be, &c.z_out, dz)?;
                d_flat = be.add(
                    &d_flat,
                    &be.slice_last_backward(&be.reshape(&d_tok, &[b, nz * d])?, full, 0)?,
                )?;
            }
            be.reshape(&d_flat, &[b, nz + t, d])?
        };
        for (block, cache) in self.blocks.iter().zip(&c.blocks).rev() {
            d_h = block.backward(be, cache, &d_h)?.0;
        }
        let d_seq = be.reshape(&self.positional.backward(be, &d_h)?, &[b, full])?;
        let d_x = if nz == 0 {
            be.reshape(&d_seq, &[b, t, d])?
        } else {
            be.sum_outer_inner(
                &be.slice_last(&d_seq, 0, nz * d)?,
                b,
                nz * d,
                1,
                &be.reshape(&self.tokens.grad, &[nz * d])?,
                true,
            )?;
            be.reshape(&be.slice_last(&d_seq, nz * d, t * d)?, &[b, t, d])?
        };
        let d_x = be.upsample_time_backward(&d_x, 2)?;
        let d_cat = self.mix.backward(be, &c.mix, &d_x)?;
        let tc = cfg.trajectory_channels[2];
        let d_styled = be.slice_last(&d_cat, 0, code)?;
        let d_traj = be.transpose_last2(&be.slice_last(&d_cat, code, tc)?)?;
        let mut d = be.reshape(
            &be.upsample_time_backward(&be.reshape(&d_traj, &[b * tc, t / 2, 1])?, 4)?,
            &[b, tc, t / 8],
        )?;
        for (block, cache) in self.trajectory.iter().zip(&c.trajectory).rev() {
            d = block.backward(be, cache, &d)?;
        }
        // AdaIN and instance norm, then the contact encoder
        let (x, mean, rstd, xhat, gamma) = &c.adain;
        let (d_xhat, d_gamma, d_beta) = be.adain_backward(xhat, gamma, &d_styled)?;
        let d_code = be.instance_norm_backward(x, mean, rstd, &d_xhat)?;
        let (Some(style_cache), Some((l0, a0, l1)), Some(contact_cache)) =
            (&c.style, &c.style_mlp, &c.contact)
        else {
            return Err(Error::Invalid("generator backward through a forward whose blend took a factor whole (an inference forward)".into()));
        };
        self.contact_encoder.backward(be, contact_cache, &d_code)?;
        // style MLP, then the style encoder
        let d_gb = be.concat_last(&d_gamma, &d_beta)?;
        let d_h = self.style_mlp.1.backward(be, l1, &d_gb)?;
        let mut d_sc = self.style_mlp.0.backward(be, l0, &LEAKY.backward(be, a0, &d_h)?)?;
        if let Some(extra) = d_style_code {
            d_sc = be.add(&d_sc, extra)?;
        }
        self.style_code_backward(be, style_cache, &d_sc)?;
        Ok(())
    }
}

impl<B: Backend> ParamSet<B> for Generator<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        self.style_encoder.visit_params(f);
        self.style_mlp.0.visit_params(f);
        self.style_mlp.1.visit_params(f);
        self.contact_encoder.visit_params(f);
        for b in &self.trajectory {
            b.linear.visit_params(f);
            for r in &b.residual {
                r.visit_params(f);
            }
        }
        self.mix.visit_params(f);
        if self.config.query_tokens() > 0 {
            f(&self.tokens);
        }
        self.positional.visit_params(f);
        for b in &self.blocks {
            b.visit_params(f);
        }
        self.z_out.visit_params(f);
        self.hip_out.visit_params(f);
        if let Some(l) = &self.motion_out {
            l.visit_params(f);
        }
    }
}
