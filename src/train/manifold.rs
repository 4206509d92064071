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

use glam::{DQuat, DVec3};
use serde::Serialize;

use super::checkpoint;
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::eval::contact_pr::{
    contact_pr, smooth_predictor_ceiling, PrCounts, WITHOUT_SINGLE_FRAME_PHASES,
};
use crate::eval::motion_metrics::{foot_skating, Skating};
use crate::models::manifold::{Manifold, ManifoldConfig, PositionTerm};
use crate::motion::clip::{Clip, Pose};
use crate::motion::contact::foot_contacts;
use crate::motion::dataset::{ProcessedClip, Split};
use crate::motion::features::{self, Features, Reconstruction, RootStart, FEATURES_PER_JOINT};
use crate::motion::windows::{window_starts, NormStats};
use crate::nn::checkpoint::CheckpointMeta;
use crate::optim::adamw::AdamWConfig;
use crate::optim::AdamW;
use crate::rng::Rng;

pub struct ManifoldSet {
    pub source: String,
    pub credit: String,
    pub joints: usize,
    pub train: Vec<ProcessedClip>,
    pub test: Vec<ProcessedClip>,
    /// A clip on the set's skeleton (cm, 30 fps), for turning features back into rotations.
    pub template: Clip,
}

impl ManifoldSet {
    /// All clips must share one skeleton (the manifold's width is 12·J).
    pub fn new(
        clips: Vec<ProcessedClip>,
        template: Clip,
        source: String,
        credit: String,
    ) -> Result<Self> {
        let joints = template.skeleton.len();
        if let Some(c) = clips.iter().find(|c| c.joints != joints) {
            return Err(Error::Invalid(format!(
                "clip {} has {} joints, the set's skeleton {joints}: a manifold needs one skeleton",
                c.name, c.joints
            )));
        }
        let (train, test) = clips.into_iter().partition(|c| c.split == Split::Train);
        Ok(ManifoldSet { source, credit, joints, train, test, template })
    }

    /// A manifold of `features` per frame fits this set's skeleton (12 per joint), or the error
    /// naming both joint counts; `what`: "trained" or "evaluated", for the message.
    pub fn check_width(&self, features: usize, what: &str) -> Result<()> {
        let f = self.joints * FEATURES_PER_JOINT;
        if features == f {
            return Ok(());
        }
        Err(Error::Invalid(format!(
            "the manifold reads {features} features ({} joints) and {} has {} joints ({f} features): a manifold is {what} on clips of one skeleton, its own",
            features / FEATURES_PER_JOINT,
            self.source,
            self.joints
        )))
    }

    pub fn norms(&self) -> (NormStats, NormStats) {
        let f = self.joints * FEATURES_PER_JOINT;
        let motion = NormStats::compute(self.train.iter().flat_map(|c| c.motion.chunks(f)), f, 3);
        let hip = NormStats::compute(self.train.iter().flat_map(|c| c.hip.chunks(3)), 3, 1);
        (motion, hip)
    }
}

/// Windows [N, T, F] and [N, T, 3], normalised.
fn windows(
    clips: &[ProcessedClip],
    f: usize,
    t: usize,
    stride: usize,
    norms: &(NormStats, NormStats),
) -> (usize, Vec<f32>, Vec<f32>) {
    let (mut n, mut motion, mut hip) = (0, Vec::new(), Vec::new());
    for c in clips {
        for s in window_starts(c.frames, t, stride) {
            for fr in s..s + t {
                let mut m = c.motion[fr * f..(fr + 1) * f].to_vec();
                norms.0.normalise(&mut m);
                motion.extend(m);
                let mut h = c.hip[fr * 3..fr * 3 + 3].to_vec();
                norms.1.normalise(&mut h);
                hip.extend(h);
            }
            n += 1;
        }
    }
    (n, motion, hip)
}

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
    let (n, motion, hip) = windows(&set.train, f, t, opts.stride, &norms);
    if n < opts.batch {
        return Err(Error::Invalid(format!(
            "{n} training windows of {t} frames, fewer than one batch of {}",
            opts.batch
        )));
    }
    progress(Progress::Start { steps_per_epoch: n / opts.batch, windows: n });
    let b = opts.batch;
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
            let losses = model.train_step(
                be,
                &mut opt,
                &be.from_slice(&mb, &[b, t, f])?,
                &be.from_slice(&hb, &[b, t, 3])?,
                seed,
                position.as_ref(),
                contacts.as_ref(),
            )?;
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

/// One reconstruction method's figures.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct MethodEval {
    /// mean distance of global joint positions from the source window's, cm
    pub position_error_cm: f64,
    pub contacts: PrCounts,
    /// foot skating of the reconstruction (see `eval::motion_metrics`)
    pub skating: Skating,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct ManifoldEval {
    pub windows: usize,
    pub rotation: MethodEval,
    pub position: MethodEval,
    pub velocity: MethodEval,
    /// foot skating of the source windows themselves
    pub dataset_skating: Skating,
    /// The recall a reconstruction smooth at one frame could reach at best: the source
    /// windows' own contacts without their 1-frame phases
    /// ([`crate::eval::contact_pr::smooth_predictor_ceiling`]).
    pub contact_recall_ceiling: f64,
}

fn poses(positions: Vec<Vec<DVec3>>) -> Vec<Pose> {
    positions
        .into_iter()
        .map(|p| Pose { rotations: vec![DQuat::IDENTITY; p.len()], positions: p })
        .collect()
}

/// Reconstruction error and contact precision-recall over non-overlapping test windows.
pub fn evaluate<B: Backend>(
    be: &B,
    model: &Manifold<B>,
    norms: &(NormStats, NormStats),
    set: &ManifoldSet,
) -> Result<ManifoldEval> {
    set.check_width(model.config.features, "evaluated")?;
    let (t, f) = (model.config.frames, model.config.features);
    let start = RootStart { position: [0.0; 3], yaw: 0.0 };
    let mut e = ManifoldEval::default();
    let mut sums = [0f64; 3];
    let mut counts = 0f64;
    let mut truths = Vec::new();
    for c in &set.test {
        let (_, all_motion, all_hip) = windows(std::slice::from_ref(c), f, t, t, norms);
        for (w, s) in window_starts(c.frames, t, t).into_iter().enumerate() {
            let (motion, hip) =
                (&all_motion[w * t * f..(w + 1) * t * f], &all_hip[w * t * 3..(w + 1) * t * 3]);
            let (mu, _, _) = model.encode(be, &be.from_slice(motion, &[1, t, f])?)?;
            let (y, _) = model.decode(be, &be.from_slice(hip, &[1, t, 3])?, &mu)?;
            let mut pred = be.to_vec(&y)?;
            for row in pred.chunks_mut(f) {
                norms.0.denormalise(row);
            }
            let raw_hip = c.hip[s * 3..(s + t) * 3].to_vec();
            let source = Features {
                frames: t,
                joints: set.joints,
                motion: c.motion[s * f..(s + t) * f].to_vec(),
                hip: raw_hip.clone(),
                start,
            };
            let predicted =
                Features { frames: t, joints: set.joints, motion: pred, hip: raw_hip, start };
            let truth_contacts: Vec<[bool; 2]> = c.contacts[s * 2..(s + t) * 2]
                .chunks(2)
                .map(|x| [x[0] > 0.5, x[1] > 0.5])
                .collect();
            for (k, method) in
                [Reconstruction::Rotation, Reconstruction::Position, Reconstruction::Velocity]
                    .into_iter()
                    .enumerate()
            {
                let a = features::positions(&features::decode(&source, &set.template, method));
                let b = features::positions(&features::decode(&predicted, &set.template, method));
                let dist: f64 = a
                    .iter()
                    .zip(&b)
                    .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (*p - *q).length()))
                    .sum::<f64>()
                    / (t * set.joints) as f64;
                sums[k] += dist;
                let skel = &set.template.skeleton;
                if k == 0 {
                    e.dataset_skating.add(foot_skating(skel, &poses(a)));
                }
                let b = poses(b);
                let pr = contact_pr(&foot_contacts(skel, &b), &truth_contacts);
                let m = match k {
                    0 => &mut e.rotation,
                    1 => &mut e.position,
                    _ => &mut e.velocity,
                };
                m.contacts.add(pr);
                m.skating.add(foot_skating(skel, &b));
            }
            truths.push(truth_contacts);
            counts += 1.0;
        }
    }
    e.contact_recall_ceiling =
        smooth_predictor_ceiling(&truths, WITHOUT_SINGLE_FRAME_PHASES).recall();
    e.windows = counts as usize;
    let n = counts.max(1.0);
    e.rotation.position_error_cm = sums[0] / n;
    e.position.position_error_cm = sums[1] / n;
    e.velocity.position_error_cm = sums[2] / n;
    Ok(e)
}
