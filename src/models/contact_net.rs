//! The contact function f_δ (supplement §1.2.1): hip signal h [B, 3, T] → foot contacts
//! [B, 2, T]. Five temporal convolutions with 32 hidden channels and kernels 11, 5, 5, 5, 1; the
//! first and last are plain, the middle three residual (h ← h + ReLU(conv(h))); ReLU in hidden
//! layers, HardSigmoid at the output. Smaller configs of the same shape serve as the test net.
use crate::backend::{Activation, Backend, Conv1dSpec, Padding};
use crate::error::{Error, Result};
use crate::nn::activation::ActivationCache;
use crate::nn::conv1d::Conv1dCache;
use crate::nn::{ActivationLayer, Conv1d, Param, ParamSet};
use crate::optim::AdamW;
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
    /// (`train::contact::calibrate_threshold`); checkpoints from before it have 0.5.
    #[serde(default = "ContactNetConfig::default_threshold")]
    pub decision_threshold: f32,
}

impl ContactNetConfig {
    /// The paper's f_δ.
    pub fn paper() -> Self {
        ContactNetConfig { in_channels: 3, hidden: 32, out_channels: 2, kernels: vec![11, 5, 5, 5, 1], reflect_padding: true, decision_threshold: 0.5 }
    }
    /// A small net of the same shape, for tests and the golden file.
    pub fn tiny() -> Self {
        ContactNetConfig { in_channels: 3, hidden: 8, out_channels: 2, kernels: vec![5, 3, 3, 1], reflect_padding: true, decision_threshold: 0.5 }
    }
    /// A clip must be longer than this many frames (the widest kernel) for the net to read it;
    /// shorter ones are refused or skipped by the callers in `train::contact`.
    pub fn min_clip_frames(&self) -> usize {
        self.kernels.iter().max().copied().unwrap_or(1)
    }
    fn default_threshold() -> f32 {
        0.5
    }
    /// Whether a checkpoint of `other` has this net's shape (the decision threshold aside,
    /// which training recalibrates).
    pub fn same_architecture(&self, other: &ContactNetConfig) -> bool {
        ContactNetConfig { decision_threshold: self.decision_threshold, ..other.clone() } == *self
    }
    fn spec(&self) -> Conv1dSpec {
        Conv1dSpec { padding: if self.reflect_padding { Padding::Reflect } else { Padding::Zero }, dilation: 1 }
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
            return Err(Error::Invalid("a contact net needs at least a first and a last layer".into()));
        }
        let mut rng = Rng::new(seed);
        let spec = config.spec();
        let k = &config.kernels;
        let first = Conv1d::new(be, "first", config.in_channels, config.hidden, k[0], spec, &mut rng)?;
        let residual = k[1..k.len() - 1]
            .iter()
            .enumerate()
            .map(|(i, &ks)| Conv1d::new(be, &format!("residual{i}"), config.hidden, config.hidden, ks, spec, &mut rng))
            .collect::<Result<_>>()?;
        let last = Conv1d::new(be, "last", config.hidden, config.out_channels, k[k.len() - 1], spec, &mut rng)?;
        Ok(ContactNet { config, first, residual, last })
    }

    pub fn forward(&self, be: &B, hip: &B::Tensor) -> Result<(B::Tensor, ContactNetCache<B>)> {
        let (h, first) = self.first.forward(be, hip)?;
        let (mut h, first_relu) = RELU.forward(be, &h)?;
        let mut residual = Vec::with_capacity(self.residual.len());
        for layer in &self.residual {
            let (branch, conv_cache) = layer.forward(be, &h)?;
            let (branch, relu_cache) = RELU.forward(be, &branch)?;
            h = be.add(&h, &branch)?;
            residual.push((conv_cache, relu_cache));
        }
        let (logits, last) = self.last.forward(be, &h)?;
        let (contacts, output_sigmoid) = HARD_SIGMOID.forward(be, &logits)?;
        Ok((contacts, ContactNetCache { first, first_relu, residual, last, output_sigmoid }))
    }

    /// Adds every parameter's gradient; returns dL/dhip.
    pub fn backward(&self, be: &B, cache: &ContactNetCache<B>, d_contacts: &B::Tensor) -> Result<B::Tensor> {
        let d = HARD_SIGMOID.backward(be, &cache.output_sigmoid, d_contacts)?;
        let mut d = self.last.backward(be, &cache.last, &d)?;
        for (layer, (conv_cache, relu_cache)) in self.residual.iter().zip(&cache.residual).rev() {
            let d_branch = RELU.backward(be, relu_cache, &d)?;
            let d_branch = layer.backward(be, conv_cache, &d_branch)?;
            d = be.add(&d, &d_branch)?;
        }
        let d = RELU.backward(be, &cache.first_relu, &d)?;
        self.first.backward(be, &cache.first, &d)
    }

    /// One training step against contact labels with binary cross-entropy, recorded without any
    /// readback: zero grads, forward, loss, backward, AdamW. Returns the loss tensor.
    pub fn train_step(&self, be: &B, opt: &mut AdamW<B>, hip: &B::Tensor, labels: &B::Tensor) -> Result<B::Tensor> {
        self.zero_grads(be)?;
        let (pred, cache) = self.forward(be, hip)?;
        let loss = be.bce(&pred, labels)?;
        let d_pred = be.bce_backward(&pred, labels, 1.0)?;
        self.backward(be, &cache, &d_pred)?;
        opt.step(be, self)?;
        Ok(loss)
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
