//! The style classifier behind FMD and SA (issue 7; RSMT's is not public): a temporal conv
//! encoder over motion features, a per-frame feature head (FMD's features) and a style head.
//!
//! motion [B, T, F] → channels-first [B, F, T] → conv(F → C, k5) → ReLU → conv(C → C, k5) →
//! ReLU → conv(C → E, k3) = per-frame features [B, E, T] → mean over time → Linear(E → S) →
//! softmax. Trained with the Brier score (MSE between the softmax and the one-hot style): our
//! loss kernels have no cross-entropy, and the softmax kernel with its backward is already there.
use std::path::Path;

use crate::backend::{Activation, Backend, Conv1dSpec, Padding, TensorMeta};
use crate::error::{Error, Result};
use crate::motion::windows::NormStats;
use crate::nn::activation::ActivationCache;
use crate::nn::checkpoint::CheckpointMeta;
use crate::nn::conv1d::Conv1dCache;
use crate::nn::linear::LinearCache;
use crate::nn::{ActivationLayer, Conv1d, Linear, Param, ParamSet};
use crate::optim::{AdamW, LossScale};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClassifierConfig {
    pub features: usize,
    pub frames: usize,
    pub channels: usize,
    /// width of the per-frame features that FMD compares
    pub embedding: usize,
    pub styles: Vec<String>,
}

pub struct StyleClassifier<B: Backend> {
    pub config: ClassifierConfig,
    convs: [Conv1d<B>; 3],
    head: Linear<B>,
}

pub struct ClassifierCache<B: Backend> {
    convs: Vec<(Conv1dCache<B>, Option<ActivationCache<B>>)>,
    head: LinearCache<B>,
    probabilities: B::Tensor,
    frames: usize,
}

const RELU: ActivationLayer = ActivationLayer(Activation::Relu);

impl<B: Backend> StyleClassifier<B> {
    pub fn new(be: &B, config: ClassifierConfig, seed: u64) -> Result<Self> {
        let mut rng = Rng::new(seed);
        let spec = Conv1dSpec::new(Padding::Reflect);
        let (f, c, e) = (config.features, config.channels, config.embedding);
        Ok(StyleClassifier {
            convs: [
                Conv1d::new(be, "conv0", f, c, 5, spec, &mut rng)?,
                Conv1d::new(be, "conv1", c, c, 5, spec, &mut rng)?,
                Conv1d::new(be, "conv2", c, e, 3, spec, &mut rng)?,
            ],
            head: Linear::new(be, "head", e, config.styles.len(), &mut rng)?,
            config,
        })
    }

    /// motion [B, T, F] (normalised) → (per-frame features [B, E, T], style probabilities [B, S]).
    pub fn forward(
        &self,
        be: &B,
        motion: &B::Tensor,
    ) -> Result<(B::Tensor, B::Tensor, ClassifierCache<B>)> {
        let s = motion.shape().to_vec();
        if s.len() != 3 || s[2] != self.config.features {
            return Err(Error::shape(
                "style classifier",
                format!("motion {s:?}, expected [B, T, {}]", self.config.features),
            ));
        }
        let mut h = be.transpose_last2(motion)?;
        let mut convs = Vec::new();
        for (i, conv) in self.convs.iter().enumerate() {
            let (y, cc) = conv.forward(be, &h)?;
            if i < 2 {
                let (y, ac) = RELU.forward(be, &y)?;
                h = y;
                convs.push((cc, Some(ac)));
            } else {
                h = y;
                convs.push((cc, None));
            }
        }
        let (b, e, t) = (s[0], self.config.embedding, s[1]);
        let pooled = be.reshape(
            &be.pool_time(&be.reshape(&h, &[b * e, t, 1])?, t, 1.0 / t as f32)?,
            &[b, e],
        )?;
        let (logits, head) = self.head.forward(be, &pooled)?;
        let probabilities = be.softmax(&logits, 1.0, None)?;
        Ok((h, probabilities.clone(), ClassifierCache { convs, head, probabilities, frames: t }))
    }

    /// Brier-score step on one-hot targets [B, S]; returns the loss tensor.
    pub fn train_step(
        &self,
        be: &B,
        opt: &mut AdamW<B>,
        motion: &B::Tensor,
        one_hot: &B::Tensor,
    ) -> Result<B::Tensor> {
        Ok(self.train_step_scaled(be, opt, motion, one_hot, &mut LossScale::off())?.0)
    }

    /// [`Self::train_step`] on the loss scaled by `loss_scale` ([`AdamW::step_scaled`]);
    /// also returns whether the step was applied (false: skipped for an overflow).
    pub fn train_step_scaled(
        &self,
        be: &B,
        opt: &mut AdamW<B>,
        motion: &B::Tensor,
        one_hot: &B::Tensor,
        loss_scale: &mut LossScale,
    ) -> Result<(B::Tensor, bool)> {
        self.zero_grads(be)?;
        let (_, p, c) = self.forward(be, motion)?;
        let loss = be.mse(&p, one_hot)?;
        let d_p = be.mse_backward(&p, one_hot, loss_scale.scale)?;
        let d_logits = be.softmax_backward(&c.probabilities, &d_p, 1.0)?;
        let d_pooled = self.head.backward(be, &c.head, &d_logits)?;
        let (b, e, t) = (d_pooled.shape()[0], self.config.embedding, c.frames);
        let mut d = be.reshape(
            &be.upsample_time(&be.reshape(&d_pooled, &[b * e, 1, 1])?, t, 1.0 / t as f32)?,
            &[b, e, t],
        )?;
        for (conv, (cc, ac)) in self.convs.iter().zip(&c.convs).rev() {
            if let Some(ac) = ac {
                d = RELU.backward(be, ac, &d)?;
            }
            d = conv.backward(be, cc, &d)?;
        }
        let applied = opt.step_scaled(be, self, loss_scale)?;
        Ok((loss, applied))
    }
}

impl<B: Backend> ParamSet<B> for StyleClassifier<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        for c in &self.convs {
            c.visit_params(f);
        }
        self.head.visit_params(f);
    }
}

/// The shipped (or any) style classifier with its input normalisation and metadata.
pub fn load<B: Backend>(
    be: &B,
    path: &Path,
) -> Result<(StyleClassifier<B>, NormStats, CheckpointMeta)> {
    let meta = crate::nn::checkpoint::read_meta(path)?;
    if meta.model != "classifier" {
        return Err(Error::Invalid(format!(
            "{}: a {} checkpoint, not a style classifier",
            path.display(),
            meta.model
        )));
    }
    let config: ClassifierConfig = serde_json::from_value(meta.config.clone())
        .map_err(|e| Error::Invalid(format!("{}: bad config ({e})", path.display())))?;
    let net = StyleClassifier::new(be, config, 0)?;
    crate::nn::checkpoint::load_weights(be, &net, path)?;
    Ok((net, meta.input_norm.clone(), meta))
}

/// The classifier over a whole clip ([frames, F] raw features, at least one window): style
/// probabilities averaged over windows covering it, and per-frame features (every 4th frame of
/// each window, so overlapping windows do not dominate).
pub fn probe<B: Backend>(
    be: &B,
    net: &StyleClassifier<B>,
    norm: &NormStats,
    motion: &[f32],
    frames: usize,
) -> Result<(Vec<f32>, Vec<Vec<f64>>)> {
    let (t, f, e) = (net.config.frames, net.config.features, net.config.embedding);
    if frames < t || motion.len() != frames * f {
        return Err(Error::Invalid(format!(
            "the classifier needs at least {t} frames of {f} features, got {frames} frames of {}",
            motion.len() / frames.max(1)
        )));
    }
    let starts = crate::motion::windows::cover(frames, t);
    let mut data = Vec::with_capacity(starts.len() * t * f);
    for &s in &starts {
        for fr in s..s + t {
            let mut row = motion[fr * f..(fr + 1) * f].to_vec();
            norm.normalise(&mut row);
            data.extend(row);
        }
    }
    let (feats, p, _) = net.forward(be, &be.from_slice(&data, &[starts.len(), t, f])?)?;
    let (feats, p) = (be.to_vec(&feats)?, be.to_vec(&p)?);
    let s = net.config.styles.len();
    let mut mean = vec![0f32; s];
    for w in 0..starts.len() {
        for k in 0..s {
            mean[k] += p[w * s + k] / starts.len() as f32;
        }
    }
    let mut rows = Vec::new();
    for w in 0..starts.len() {
        for fr in (0..t).step_by(4) {
            rows.push((0..e).map(|c| feats[(w * e + c) * t + fr] as f64).collect());
        }
    }
    Ok((mean, rows))
}
