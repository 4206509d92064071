//! Training the style classifier (see `models::classifier`) and measuring its accuracy.
use std::path::PathBuf;

use super::checkpoint;
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::models::classifier::{ClassifierConfig, StyleClassifier};
use crate::motion::dataset::ProcessedClip;
use crate::motion::features::FEATURES_PER_JOINT;
use crate::motion::windows::{window_starts, NormStats};
use crate::nn::checkpoint::CheckpointMeta;
use crate::optim::adamw::AdamWConfig;
use crate::optim::{AdamW, LossScale};
use crate::rng::Rng;

/// Labelled windows [T, F] (normalised) with their style index.
pub fn windows(
    clips: &[ProcessedClip],
    styles: &[String],
    frames: usize,
    stride: usize,
    norm: &NormStats,
) -> Vec<(usize, Vec<f32>)> {
    let mut out = Vec::new();
    for c in clips {
        let Some(style) = c.style.as_ref().and_then(|s| styles.iter().position(|x| x == s)) else {
            continue;
        };
        let f = c.joints * FEATURES_PER_JOINT;
        for s in window_starts(c.frames, frames, stride) {
            let mut m = c.motion[s * f..(s + frames) * f].to_vec();
            for row in m.chunks_mut(f) {
                norm.normalise(row);
            }
            out.push((style, m));
        }
    }
    out
}

/// Fraction of windows whose most probable style is their own.
pub fn accuracy<B: Backend>(
    be: &B,
    net: &StyleClassifier<B>,
    windows: &[(usize, Vec<f32>)],
) -> Result<f64> {
    let (t, f) = (net.config.frames, net.config.features);
    let mut right = 0;
    for chunk in windows.chunks(64) {
        let data: Vec<f32> = chunk.iter().flat_map(|(_, m)| m.clone()).collect();
        let (_, p, _) = net.forward(be, &be.from_slice(&data, &[chunk.len(), t, f])?)?;
        let p = be.to_vec(&p)?;
        let s = net.config.styles.len();
        for (i, (label, _)) in chunk.iter().enumerate() {
            let row = &p[i * s..(i + 1) * s];
            let best = (0..s).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap_or(0);
            right += (best == *label) as usize;
        }
    }
    Ok(right as f64 / windows.len().max(1) as f64)
}

pub struct TrainOptions {
    pub frames: usize,
    pub steps: u64,
    pub batch: usize,
    pub lr: f32,
    pub seed: u64,
    pub out: PathBuf,
    /// Loss scaling: off for f32 matmuls, dynamic for f16 ones (`GPU_STYLE_F16=matmul`).
    pub loss_scale: LossScale,
}

/// Trains on the training clips, reports test accuracy, saves the checkpoint; returns
/// (train accuracy, test accuracy).
pub fn train<B: Backend>(
    be: &B,
    train: &[ProcessedClip],
    test: &[ProcessedClip],
    source: &str,
    credit: &str,
    opts: &TrainOptions,
    mut log: impl FnMut(String),
) -> Result<(f64, f64)> {
    let mut styles: Vec<String> = train.iter().filter_map(|c| c.style.clone()).collect();
    styles.sort();
    styles.dedup();
    if styles.len() < 2 {
        return Err(Error::Invalid(format!(
            "{} styles in the training clips: a style classifier needs at least 2 labelled styles",
            styles.len()
        )));
    }
    let f = train[0].joints * FEATURES_PER_JOINT;
    let norm = NormStats::compute(train.iter().flat_map(|c| c.motion.chunks(f)), f, 3);
    let config = ClassifierConfig {
        features: f,
        frames: opts.frames,
        channels: 64,
        embedding: 32,
        styles: styles.clone(),
    };
    let net = StyleClassifier::new(be, config.clone(), opts.seed)?;
    let mut opt = AdamW::new(be, &net, AdamWConfig::new(opts.lr, 1e-2))?;
    let train_w = windows(train, &styles, opts.frames, opts.frames / 4, &norm);
    let test_w = windows(test, &styles, opts.frames, opts.frames / 2, &norm);
    if train_w.len() < opts.batch {
        return Err(Error::Invalid(format!(
            "{} training windows, fewer than a batch",
            train_w.len()
        )));
    }
    log(format!(
        "{} styles ({}), {} training windows, {} test windows",
        styles.len(),
        styles.join(", "),
        train_w.len(),
        test_w.len()
    ));
    let mut rng = Rng::new(opts.seed);
    let s = styles.len();
    let mut loss_scale = opts.loss_scale;
    while opt.step < opts.steps {
        let idx: Vec<usize> = (0..opts.batch).map(|_| rng.below(train_w.len())).collect();
        let data: Vec<f32> = idx.iter().flat_map(|&i| train_w[i].1.clone()).collect();
        let mut onehot = vec![0f32; opts.batch * s];
        for (k, &i) in idx.iter().enumerate() {
            onehot[k * s + train_w[i].0] = 1.0;
        }
        let (loss, applied) = net.train_step_scaled(
            be,
            &mut opt,
            &be.from_slice(&data, &[opts.batch, opts.frames, f])?,
            &be.from_slice(&onehot, &[opts.batch, s])?,
            &mut loss_scale,
        )?;
        if !applied {
            continue; // an overflow of the scaled loss: the scale was lowered
        }
        if opt.step % 50 == 0 {
            let v = super::read_losses_or_stop(
                be,
                &net,
                "classifier",
                &[("Brier", &loss)],
                opt.step,
                &opts.out,
            )?;
            log(format!("step {}: Brier {:.4}", opt.step, v[0]));
        } else {
            be.flush()?;
        }
    }
    let sample: Vec<(usize, Vec<f32>)> =
        (0..test_w.len().min(2000)).map(|_| train_w[rng.below(train_w.len())].clone()).collect();
    let (train_acc, test_acc) = (accuracy(be, &net, &sample)?, accuracy(be, &net, &test_w)?);
    let meta = CheckpointMeta {
        model: "classifier".into(),
        config: serde_json::to_value(&config).map_err(|e| Error::Invalid(e.to_string()))?,
        input_norm: norm,
        output_norm: None,
        step: opt.step,
        epoch: 0,
        dataset: source.into(),
        split: "9:1 by clip: test when FNV-1a(file name) % 10 == 0".into(),
        code_revision: crate::nn::checkpoint::CODE_REVISION.into(),
        data_credit: credit.into(),
        metrics: serde_json::json!({"train_window_accuracy": train_acc, "test_window_accuracy": test_acc, "test_windows": test_w.len()}),
    };
    checkpoint::save(be, &net, Some(&opt), &meta, &opts.out)?;
    Ok((train_acc, test_acc))
}
