//! Training and evaluating the contact function f_δ (supplement §1.2.1, §3.2).
//!
//! Input: the hip signal h of a window, normalised per dimension; labels: Eq. 2 contacts of the
//! two feet. Loss: binary cross-entropy of the HardSigmoid output against the labels (the labels
//! are binary, and BCE's gradient does not vanish where HardSigmoid saturates the way MSE's
//! does). Optimiser: AdamW, lr 1e-4 and weight decay 1e-2 as in the paper. Every training window
//! is also used mirrored: mirroring the world in x maps h = (v_x, v_z, ω) to (−v_x, v_z, −ω) and
//! swaps the feet, exactly. With `reverse_augment` every clip is also used time-reversed, which
//! turns a walk into a backward walk with the same stances (h(t) → −h(T−2−t), contacts
//! c(t) → c(T−2−t): the velocity at a frame is the step to the next one). The net reads the hip
//! velocity in the unit of its config's `hip_units` (leg lengths per second for the shipped
//! net), so that actors of other sizes, files in other units and clips at other frame rates
//! (all resampled to 30 fps first) read alike.
use std::path::PathBuf;
use std::time::Instant;

use super::checkpoint;
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::eval::contact_eval::{calibrate_threshold, evaluate, ContactEval};
use crate::eval::contact_pr::{ContactClip, PrCounts};
use crate::eval::sets::ContactSet;
use crate::models::{ContactNet, ContactNetConfig};
use crate::motion::windows::{window_starts, NormStats};
use crate::nn::checkpoint::CheckpointMeta;
use crate::optim::adamw::AdamWConfig;
use crate::optim::{AdamW, LossScale};
use crate::rng::Rng;

/// Training windows in the network's layout: input [N, C, T] (normalised) and labels [N, 2, T].
pub struct Windows {
    pub n: usize,
    pub frames: usize,
    pub hip: Vec<f32>,
    pub labels: Vec<f32>,
}

pub fn windows(
    clips: &[ContactClip],
    config: &ContactNetConfig,
    norm: &NormStats,
    frames: usize,
    stride: usize,
    mirror: bool,
) -> Windows {
    let mut w = Windows { n: 0, frames, hip: Vec::new(), labels: Vec::new() };
    let (ch, signs) = (config.in_channels, config.input.mirror_signs());
    for c in clips {
        let x = config.input_rows(&c.hip, c.leg_cm, 1.0);
        for s in window_starts(c.frames(), frames, stride) {
            for mirrored in [false, true].into_iter().take(if mirror { 2 } else { 1 }) {
                let feet = if mirrored { [1, 0] } else { [0, 1] };
                for d in 0..ch {
                    let flip = if mirrored { signs[d] } else { 1.0 };
                    w.hip.extend(
                        (s..s + frames)
                            .map(|t| (flip * x[t * ch + d] - norm.mean[d]) / norm.std[d]),
                    );
                }
                for &foot in &feet {
                    w.labels.extend((s..s + frames).map(|t| c.contacts[t][foot] as u8 as f32));
                }
                w.n += 1;
            }
        }
    }
    w
}

#[derive(Clone, Debug)]
pub struct TrainOptions {
    pub config: ContactNetConfig,
    pub epochs: usize,
    pub batch: usize,
    pub seed: u64,
    pub optimiser: AdamWConfig,
    pub frames: usize,
    pub stride: usize,
    pub out: PathBuf,
    pub resume: Option<PathBuf>,
    /// Stop after this many steps in total (for short runs); None trains all epochs.
    pub max_steps: Option<u64>,
    /// Read the loss back every this many steps.
    pub log_every: u64,
    /// Scale each training window's hip XZ velocity by a factor from U[0.5, 1.5], the range of
    /// the scale test (not in the paper, which trains without it).
    pub scale_augment: bool,
    /// Also train on every clip played backwards (backward walks, exact labels).
    pub reverse_augment: bool,
    /// Standard deviation of Gaussian noise added to the normalised input (0: none).
    pub input_noise: f32,
    /// Loss scaling: off for f32 matmuls, dynamic for f16 ones (`GPU_STYLE_F16=matmul`).
    pub loss_scale: LossScale,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            config: ContactNetConfig::paper(),
            epochs: 30,
            batch: 64,
            seed: 1,
            optimiser: AdamWConfig::new(1e-4, 1e-2),
            frames: 60,
            stride: 15,
            out: PathBuf::from("contact_net.safetensors"),
            resume: None,
            max_steps: None,
            log_every: 20,
            scale_augment: false,
            reverse_augment: false,
            input_noise: 0.0,
            loss_scale: LossScale::off(),
        }
    }
}

/// What the loop tells its caller as it goes.
pub enum Progress {
    Start {
        steps_per_epoch: usize,
        windows: usize,
        first_step: u64,
    },
    Step {
        step: u64,
        epoch: usize,
        loss: f32,
        frames_per_s: f64,
    },
    Epoch {
        epoch: usize,
        step: u64,
        eval: ContactEval,
    },
    /// The decision threshold chosen on the training clips (with their counts there), and the
    /// test split's figures under it.
    Calibrated {
        threshold: f32,
        train: PrCounts,
        eval: ContactEval,
    },
}

#[derive(Debug)]
pub struct TrainReport {
    pub steps: u64,
    pub last_loss: f32,
    pub eval: ContactEval,
}

pub fn train<B: Backend>(
    be: &B,
    set: &ContactSet,
    opts: &TrainOptions,
    mut progress: impl FnMut(Progress),
) -> Result<TrainReport> {
    // NaN inputs must be refused here: on the GPU, ReLU's max(NaN, 0) returns 0, so they would
    // not even show in the loss
    for c in set.train.iter().chain(&set.test) {
        if let Some(i) = c.hip.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite(format!(
                "clip {}: hip signal value {} at frame {} is not finite",
                c.name,
                c.hip[i],
                i / 3
            )));
        }
    }
    let mut net = ContactNet::new(be, opts.config.clone(), opts.seed)?;
    let mut opt = AdamW::new(be, &net, opts.optimiser)?;
    let reversed: Vec<ContactClip> = if opts.reverse_augment {
        set.train.iter().map(ContactClip::reversed).collect()
    } else {
        Vec::new()
    };
    let (mut norm, mut first_epoch) = (set.input_norm(&opts.config, &reversed), 0);
    if let Some(path) = &opts.resume {
        let meta = checkpoint::load(be, &net, Some(&mut opt), path)?;
        let saved: Option<ContactNetConfig> = serde_json::from_value(meta.config.clone()).ok();
        if meta.model != "contact_net"
            || !saved.as_ref().is_some_and(|c| c.same_architecture(&opts.config))
        {
            return Err(Error::Invalid(format!(
                "{}: a {} checkpoint with config {}, not this contact net",
                path.display(),
                meta.model,
                meta.config
            )));
        }
        norm = meta.input_norm;
        first_epoch = meta.epoch;
    }
    let train_clips: Vec<ContactClip> = set.train.iter().cloned().chain(reversed).collect();
    let data = windows(&train_clips, &opts.config, &norm, opts.frames, opts.stride, true);
    if data.n < opts.batch {
        return Err(Error::Invalid(format!(
            "{} training windows of {} frames, fewer than one batch of {}",
            data.n, opts.frames, opts.batch
        )));
    }
    let steps_per_epoch = data.n / opts.batch;
    progress(Progress::Start { steps_per_epoch, windows: data.n, first_step: opt.step });
    let (t, b, ch) = (opts.frames, opts.batch, opts.config.in_channels);
    let mut last_loss = f32::NAN;
    let started = Instant::now();
    let start_step = opt.step;
    let mut last_epoch = first_epoch;
    let mut loss_scale = opts.loss_scale;
    'epochs: for epoch in first_epoch..opts.epochs {
        let mut order: Vec<usize> = (0..data.n).collect();
        let mut rng = Rng::new(opts.seed.wrapping_mul(1_000_003).wrapping_add(epoch as u64));
        rng.shuffle(&mut order);
        for chunk in order.chunks_exact(b) {
            // checked before the step, so that a run resumed at its step limit takes none
            if opts.max_steps.is_some_and(|m| opt.step >= m) {
                last_epoch = epoch;
                break 'epochs;
            }
            let mut hip = Vec::with_capacity(b * ch * t);
            let mut labels = Vec::with_capacity(b * 2 * t);
            for &i in chunk {
                let start = hip.len();
                hip.extend_from_slice(&data.hip[i * ch * t..(i + 1) * ch * t]);
                if opts.scale_augment {
                    // on normalised values: x' = (s·(x·std + mean) − mean) / std, XZ only
                    let s = rng.range(0.5, 1.5);
                    for d in 0..2 {
                        for x in &mut hip[start + d * t..start + (d + 1) * t] {
                            *x = (s * (*x * norm.std[d] + norm.mean[d]) - norm.mean[d])
                                / norm.std[d];
                        }
                    }
                }
                if opts.input_noise > 0.0 {
                    for x in &mut hip[start..] {
                        *x += opts.input_noise * rng.normal();
                    }
                }
                labels.extend_from_slice(&data.labels[i * 2 * t..(i + 1) * 2 * t]);
            }
            let (loss, applied) = net.train_step_scaled(
                be,
                &mut opt,
                &be.from_slice(&hip, &[b, ch, t])?,
                &be.from_slice(&labels, &[b, 2, t])?,
                &mut loss_scale,
            )?;
            if !applied {
                continue; // an overflow of the scaled loss: the scale was lowered
            }
            let step = opt.step;
            if step % opts.log_every == 0 {
                let l = super::read_losses_or_stop(
                    be,
                    &net,
                    "the contact net's",
                    &[("loss", &loss)],
                    step,
                    &opts.out,
                )?[0];
                last_loss = l;
                let fps =
                    ((step - start_step) as usize * b * t) as f64 / started.elapsed().as_secs_f64();
                progress(Progress::Step { step, epoch, loss: l, frames_per_s: fps });
            } else {
                be.flush()?;
            }
        }
        let eval = evaluate(be, &net, &norm, &set.test, opts.seed)?;
        save(be, &net, &opt, &norm, set, opts, epoch + 1, &eval)?;
        progress(Progress::Epoch { epoch: epoch + 1, step: opt.step, eval });
        last_epoch = epoch + 1;
    }
    // the decision rule is chosen once, on the finished weights and the training clips
    let (at, min_phase, train_counts) = calibrate_threshold(be, &net, &norm, &set.train)?;
    net.config.decision_threshold = at;
    net.config.decision_min_phase_frames = min_phase;
    let eval = evaluate(be, &net, &norm, &set.test, opts.seed)?;
    save(be, &net, &opt, &norm, set, opts, last_epoch, &eval)?;
    progress(Progress::Calibrated { threshold: at, train: train_counts, eval });
    Ok(TrainReport { steps: opt.step, last_loss, eval })
}

#[allow(clippy::too_many_arguments)]
fn save<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    opt: &AdamW<B>,
    norm: &NormStats,
    set: &ContactSet,
    opts: &TrainOptions,
    epoch: usize,
    eval: &ContactEval,
) -> Result<()> {
    let meta = CheckpointMeta {
        model: "contact_net".into(),
        config: serde_json::to_value(&net.config).map_err(|e| Error::Invalid(e.to_string()))?,
        input_norm: norm.clone(),
        output_norm: None,
        step: opt.step,
        epoch,
        dataset: set.source.clone(),
        split: "9:1 by clip: test when FNV-1a(file name) % 10 == 0".into(),
        code_revision: crate::nn::checkpoint::CODE_REVISION.into(),
        data_credit: set.credit.clone(),
        metrics: serde_json::to_value(eval).unwrap_or_default(),
    };
    checkpoint::save(be, net, Some(opt), &meta, &opts.out)
}
