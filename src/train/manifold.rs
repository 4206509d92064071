//! Training and evaluating the CVAE manifold (supplement §1.2.2, §3.3.2).
//!
//! Windows of T frames of the motion features (normalised per 3-dim group) and the hip signal
//! (normalised per dimension) train the CVAE on SmoothL1 + kl_weight·KL + the joint-position
//! term through FK on the set's skeleton (`models::manifold`). Evaluation encodes each
//! held-out window, decodes its μ with the window's own hip signal, and turns the features back
//! into joint rotations by each of the three reconstructions; it reports the mean distance of
//! global joint positions (cm) from the same reconstruction of the source window, and the
//! contact precision-recall of the reconstructed feet against the source's Eq. 2 contacts.
use std::path::PathBuf;

use super::checkpoint;
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::eval::sets::{manifold_windows, ManifoldSet};
use crate::models::manifold::{Manifold, ManifoldConfig, PositionTerm};
use crate::motion::windows::NormStats;
use crate::nn::checkpoint::CheckpointMeta;
use crate::optim::adamw::AdamWConfig;
use crate::optim::{AdamW, LossScale};
use crate::rng::Rng;

#[derive(Clone, Debug)]
pub struct TrainOptions {
    pub epochs: usize,
    pub batch: usize,
    pub seed: u64,
    pub stride: usize,
    pub optimiser: AdamWConfig,
    pub out: PathBuf,
    pub resume: Option<PathBuf>,
    pub max_steps: Option<u64>,
    pub log_every: u64,
    /// Loss scaling: off for f32 matmuls, dynamic for f16 ones (`GPU_STYLE_F16=matmul`).
    pub loss_scale: LossScale,
}

pub enum Progress {
    Start {
        steps_per_epoch: usize,
        windows: usize,
    },
    /// `position`, `joint_velocity`: the FK terms, when they are on
    /// `foot_contact`: that term (cm²/frame²), when it is on and the batch had contacts
    Step {
        step: u64,
        reconstruction: f32,
        kl: f32,
        position: Option<f32>,
        joint_velocity: Option<f32>,
        foot_contact: Option<f32>,
    },
    Epoch {
        epoch: usize,
        step: u64,
    },
}

/// Returns the model, its step count and the (motion, hip) normalisation it was trained with.
pub fn train<B: Backend>(
    be: &B,
    set: &ManifoldSet,
    config: &ManifoldConfig,
    opts: &TrainOptions,
    mut progress: impl FnMut(Progress),
) -> Result<(Manifold<B>, u64, (NormStats, NormStats))> {
    set.check_width(config.features, "trained")?;
    let f = config.features;
    let model = Manifold::new(be, config.clone(), opts.seed)?;
    let mut opt = AdamW::new(be, &model, opts.optimiser)?;
    let mut norms = set.norms();
    let mut first_epoch = 0;
    if let Some(path) = &opts.resume {
        let meta = checkpoint::load(be, &model, Some(&mut opt), path)?;
        norms = (
            meta.output_norm.clone().ok_or_else(|| {
                Error::Invalid(format!("{}: no motion normalisation", path.display()))
            })?,
            meta.input_norm,
        );
        first_epoch = meta.epoch;
    }
    let position = if config.position_weight > 0.0 {
        Some(PositionTerm::new(be, &set.template.skeleton, &norms.0, config)?)
    } else {
        None
    };
    let t = config.frames;
    let (n, motion, hip) = manifold_windows(&set.train, f, t, opts.stride, &norms);
    if n < opts.batch {
        return Err(Error::Invalid(format!(
            "{n} training windows of {t} frames, fewer than one batch of {}",
            opts.batch
        )));
    }
    progress(Progress::Start { steps_per_epoch: n / opts.batch, windows: n });
    let b = opts.batch;
    let mut loss_scale = opts.loss_scale;
    'epochs: for epoch in first_epoch..opts.epochs {
        let mut order: Vec<usize> = (0..n).collect();
        Rng::new(opts.seed ^ (epoch as u64).wrapping_mul(0x9E37)).shuffle(&mut order);
        for chunk in order.chunks_exact(b) {
            // checked before the step, so that a run resumed at its step limit takes none
            if opts.max_steps.is_some_and(|m| opt.step >= m) {
                save(be, &model, &opt, &norms, set, config, epoch, &opts.out)?;
                break 'epochs;
            }
            let mut mb = Vec::with_capacity(b * t * f);
            let mut hb = Vec::with_capacity(b * t * 3);
            for &i in chunk {
                mb.extend_from_slice(&motion[i * t * f..(i + 1) * t * f]);
                hb.extend_from_slice(&hip[i * t * 3..(i + 1) * t * 3]);
            }
            let seed = (opt.step as u32).wrapping_mul(2_654_435_761) ^ opts.seed as u32;
            let contacts = match &position {
                Some(term) => term.foot_contacts(be, &mb, b, t)?,
                None => None,
            };
            let (losses, applied) = model.train_step_scaled(
                be,
                &mut opt,
                &be.from_slice(&mb, &[b, t, f])?,
                &be.from_slice(&hb, &[b, t, 3])?,
                seed,
                position.as_ref(),
                contacts.as_ref(),
                &mut loss_scale,
            )?;
            if !applied {
                continue; // an overflow of the scaled loss: the scale was lowered
            }
            let step = opt.step;
            if step % opts.log_every == 0 {
                let mut named =
                    vec![("reconstruction", &losses.reconstruction), ("KL", &losses.kl)];
                if let (Some(p), Some(v)) = (&losses.position, &losses.joint_velocity) {
                    named.push(("joint position", p));
                    named.push(("joint velocity", v));
                }
                if let Some(c) = &losses.foot_contact {
                    named.push(("foot contact", c));
                }
                let v =
                    super::read_losses_or_stop(be, &model, "manifold", &named, step, &opts.out)?;
                let foot_contact = losses.foot_contact.as_ref().map(|_| v[v.len() - 1]);
                progress(Progress::Step {
                    step,
                    reconstruction: v[0],
                    kl: v[1],
                    position: v.get(2).copied(),
                    joint_velocity: v.get(3).copied(),
                    foot_contact,
                });
            } else {
                be.flush()?;
            }
        }
        save(be, &model, &opt, &norms, set, config, epoch + 1, &opts.out)?;
        progress(Progress::Epoch { epoch: epoch + 1, step: opt.step });
    }
    Ok((model, opt.step, norms))
}

#[allow(clippy::too_many_arguments)]
fn save<B: Backend>(
    be: &B,
    model: &Manifold<B>,
    opt: &AdamW<B>,
    norms: &(NormStats, NormStats),
    set: &ManifoldSet,
    config: &ManifoldConfig,
    epoch: usize,
    out: &std::path::Path,
) -> Result<()> {
    let meta = CheckpointMeta {
        model: "manifold".into(),
        config: serde_json::to_value(config).map_err(|e| Error::Invalid(e.to_string()))?,
        input_norm: norms.1.clone(),
        output_norm: Some(norms.0.clone()),
        step: opt.step,
        epoch,
        dataset: set.source.clone(),
        split: "9:1 by clip: test when FNV-1a(file name) % 10 == 0".into(),
        code_revision: crate::nn::checkpoint::CODE_REVISION.into(),
        data_credit: set.credit.clone(),
        metrics: serde_json::Value::Null,
    };
    checkpoint::save(be, model, Some(opt), &meta, out)
}
