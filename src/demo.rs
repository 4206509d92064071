//! The built-in job: train the contact net on the synthetic gait set and evaluate it on held-out
//! synthetic windows. It is what the README's first command runs until the real pipeline lands,
//! and what the GPU-vs-CPU training test compares.
use std::time::Instant;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::models::{ContactNet, ContactNetConfig};
use crate::motion::synth::gait_batch;
use crate::optim::adamw::AdamWConfig;
use crate::optim::AdamW;
use crate::rng::Rng;

#[derive(Clone, Debug)]
pub struct DemoOptions {
    pub config: ContactNetConfig,
    pub steps: usize,
    pub batch: usize,
    pub frames: usize,
    pub seed: u64,
    pub optimiser: AdamWConfig,
    /// Read the loss back every this many steps (each read is a GPU round trip).
    pub log_every: usize,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            config: ContactNetConfig::paper(),
            steps: 300,
            batch: 32,
            frames: 60,
            seed: 1,
            // The paper's lr of 1e-4 needs thousands of steps; the demo uses 3e-3 so that a
            // few hundred steps show learning. Weight decay as in the paper.
            optimiser: AdamWConfig { clip_norm: Some(1.0), ..AdamWConfig::new(3e-3, 1e-2) },
            log_every: 25,
        }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct DemoReport {
    pub device: String,
    /// (step, loss) at each logged step.
    pub losses: Vec<(usize, f32)>,
    /// Fraction of held-out frames whose contact state (threshold 0.5) is right, per foot.
    pub test_accuracy: f32,
    pub train_frames_per_s: f64,
}

/// Trains and returns the loss at every logged step. Data are drawn from `seed`, so two backends
/// given the same options see identical batches and identical initial weights.
pub fn run<B: Backend>(
    be: &B,
    opts: &DemoOptions,
    mut on_log: impl FnMut(usize, f32),
) -> Result<DemoReport> {
    let model = ContactNet::new(be, opts.config.clone(), opts.seed)?;
    let mut opt = AdamW::new(be, &model, opts.optimiser)?;
    let mut data_rng = Rng::new(opts.seed ^ 0xDA7A);
    let mut losses = Vec::new();
    let shape_h = [opts.batch, opts.config.in_channels, opts.frames];
    let shape_c = [opts.batch, opts.config.out_channels, opts.frames];
    let start = Instant::now();
    for step in 1..=opts.steps {
        let b = gait_batch(&mut data_rng, opts.batch, opts.frames);
        let hip = be.from_slice(&b.hip, &shape_h)?;
        let labels = be.from_slice(&b.contacts, &shape_c)?;
        let loss = model.train_step(be, &mut opt, &hip, &labels)?;
        if step % opts.log_every.max(1) == 0 || step == opts.steps || step == 1 {
            let l = be.to_vec(&loss)?[0];
            if !l.is_finite() {
                return Err(Error::NonFinite(format!("training loss is {l} at step {step}")));
            }
            losses.push((step, l));
            on_log(step, l);
        } else {
            be.flush()?;
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let mut test_rng = Rng::new(opts.seed ^ 0x7E57);
    let test = gait_batch(&mut test_rng, 64, opts.frames);
    let (pred, _) = model
        .forward(be, &be.from_slice(&test.hip, &[64, opts.config.in_channels, opts.frames])?)?;
    let pred = be.to_vec(&pred)?;
    let correct =
        pred.iter().zip(&test.contacts).filter(|(p, t)| ((**p > 0.5) as u8 as f32) == **t).count();
    Ok(DemoReport {
        device: be.device_name(),
        losses,
        test_accuracy: correct as f32 / pred.len() as f32,
        train_frames_per_s: (opts.steps * opts.batch * opts.frames) as f64 / elapsed,
    })
}
