//! Table 5's rows that are ours (style, contact and trajectory interpolation at factors 0.5 and
//! 1.0), Table 2's comparison with the "constrain foot velocity" ablation, and Table 4's with
//! and without style loss, all from the same measurement: held-out clips as content, each with
//! a source clip of another style, transferred one factor at a time.
//!
//! Per row: trajectory XZ (cm) and Angle (rad) errors against the trajectory reference (the
//! source's hip signal at factor 1.0, the average of source and content at 0.5, the content's
//! for the rows that keep the content's path); contact precision and recall (supplement §3.2)
//! of the output's Eq. 2 contacts against the contact reference (the source's Eq. 2 contacts at
//! factor 1.0; at 0.5, Table 5's rule: f_δ on the output's own hip signal; the content's for
//! rows that keep its timing); Fv (see `motion_metrics`); and, given a style classifier, FMD
//! and SA (see `fmd`) against the target style: the style source's for the style rows, the
//! content's otherwise.
use serde::Serialize;

use super::contact_pr::{
    contact_pr, smooth_predictor_ceiling, PrCounts, WITHOUT_SINGLE_FRAME_PHASES,
};
use super::fmd::{fmd, style_accuracy, style_confusion};
use super::motion_metrics::{foot_skating, trajectory_error, Skating};
use crate::backend::Backend;
use crate::error::Result;
use crate::models::bundle::TransferModels;
use crate::motion::contact::foot_contacts;
use crate::motion::features::Reconstruction;
use crate::motion::foot_lock::{mean_hips_height, resting_toe_height, StanceGeometry};
use crate::motion::windows::looped_rows;
use crate::reconstruct::reconstruct;
use crate::transfer::{
    decode_cm, onto_own_floor, path_hips_height, put_feet, stylise_features, ContactTiming,
    LatentOptions, LockSource, PathSource, PreparedClip, Sources, Weights,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Factor {
    Style,
    Contact,
    Trajectory,
    /// Not a transfer: each content clip encoded and decoded by the frozen manifold with its
    /// own hip signal (`reconstruct`), measured against its own style, contacts and path. It
    /// shows how much of a clip's style, contact and foot placement the decoder the generator
    /// works through keeps at best, so a row above it points at the manifold, not the generator.
    ManifoldReconstruction,
}

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub factor: Factor,
    pub weight: f32,
    pub transfers: usize,
    pub trajectory_xz_cm: f64,
    pub trajectory_angle_rad: f64,
    pub contacts: PrCounts,
    pub precision: f64,
    pub recall: f64,
    /// The contact recall an output smooth at one frame could reach at best: the row's ground
    /// truth without its 1-frame phases ([`smooth_predictor_ceiling`]).
    pub recall_ceiling: f64,
    pub fv: f64,
    pub fmd: Option<f64>,
    pub style_accuracy: Option<f64>,
    /// With a classifier: `[target][predicted]` counts of the transfers (see [`style_confusion`]),
    /// which show which target styles SA misses and what they are taken for.
    pub style_confusion: Option<Vec<Vec<usize>>>,
}

/// What the style classifier says about a clip's motion features ([frames, F], not
/// normalised): its style probabilities and per-frame feature rows.
pub type StyleProbe<'a> = &'a dyn Fn(&[f32], usize) -> Result<(Vec<f32>, Vec<Vec<f64>>)>;

#[derive(Clone, Debug, Serialize)]
pub struct Table {
    pub rows: Vec<Row>,
    /// Fv of the held-out clips themselves
    pub dataset_fv: f64,
    pub clips: usize,
}

/// Loops a per-frame sequence to `n` frames (sources are read beside the content this way).
fn looped<T: Clone>(v: &[T], n: usize) -> Vec<T> {
    (0..n).map(|i| v[i % v.len()].clone()).collect()
}

/// Table 5's rows that are ours, in order.
pub const TABLE5_ROWS: [(Factor, f32); 6] = [
    (Factor::Style, 0.5),
    (Factor::Style, 1.0),
    (Factor::Contact, 0.5),
    (Factor::Contact, 1.0),
    (Factor::Trajectory, 0.5),
    (Factor::Trajectory, 1.0),
];
/// The manifold's own reconstruction, the reference row printed under Table 5's.
pub const MANIFOLD_REFERENCE_ROW: (Factor, f32) = (Factor::ManifoldReconstruction, 0.0);
/// The one row Tables 2 and 4 compare models on: style transfer at factor 1.0.
pub const STYLE_TRANSFER_ROW: [(Factor, f32); 1] = [(Factor::Style, 1.0)];

/// `rows_wanted`: which (factor, weight) rows to measure. `pairs`: (content, source) indices into `clips`. `contact_of_hip` is f_δ on a raw hip signal.
/// `styles[i]`: clip i's index among the classifier's styles, for FMD and SA with `probe`.
/// With `foot_lock`, outputs are foot-locked through that source's contacts (as the transfer
/// command writes them) before they are measured; `projection` is [`Weights::projection`] for
/// every transfer (0: the paper's output). `progress(done, total)` is called after each
/// transfer.
#[allow(clippy::too_many_arguments)]
pub fn evaluate<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    rows_wanted: &[(Factor, f32)],
    clips: &[PreparedClip],
    pairs: &[(usize, usize)],
    contact_of_hip: &dyn Fn(&[f32]) -> Result<Vec<[bool; 2]>>,
    probe: Option<(StyleProbe, &[Option<usize>], usize)>,
    foot_lock: Option<LockSource>,
    latent: LatentOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Table> {
    let (total, mut done) = (rows_wanted.len() * pairs.len(), 0);
    let mut dataset = Skating::default();
    // each clip's own contacts, the height its planted toes rest at (where a lock grounds),
    // and where it stands and how it swings (contact control's feet)
    let mut own_contacts = Vec::with_capacity(clips.len());
    let mut resting_toes = Vec::with_capacity(clips.len());
    let mut geometries = Vec::with_capacity(clips.len());
    let mut hips_heights = Vec::with_capacity(clips.len());
    let mut own_poses = Vec::with_capacity(clips.len());
    for c in clips {
        let poses = c.clip.poses();
        dataset.add(foot_skating(&c.clip.skeleton, &poses));
        own_contacts.push(foot_contacts(&c.clip.skeleton, &poses));
        resting_toes.push(resting_toe_height(&c.clip.skeleton, &poses));
        geometries.push(StanceGeometry::of(&c.clip.skeleton, &poses));
        hips_heights.push(mean_hips_height(&c.clip.skeleton, &poses));
        // kept only where the lock stands each phase where the content's foot stands
        own_poses.push(if foot_lock.is_some() { poses } else { Vec::new() });
    }
    // the classifier's features of the real clips, by style
    let real: Option<Vec<Vec<Vec<f64>>>> = match &probe {
        Some((f, styles, n)) => {
            let mut by_style = vec![Vec::new(); *n];
            for (c, s) in clips.iter().zip(styles.iter()) {
                if let Some(s) = s {
                    by_style[*s].extend(f(&c.features.motion, c.features.frames)?.1);
                }
            }
            Some(by_style)
        }
        None => None,
    };
    let mut rows = Vec::new();
    for &(factor, weight) in rows_wanted {
        let (mut xz, mut angle, mut pr, mut fv) =
            (0.0, 0.0, PrCounts::default(), Skating::default());
        let mut out_features: Vec<Vec<Vec<f64>>> =
            vec![Vec::new(); probe.as_ref().map(|p| p.2).unwrap_or(0)];
        let mut predictions = Vec::new();
        let mut truths = Vec::new();
        for &(ci, si) in pairs {
            done += 1;
            progress(done, total);
            let (content, source) = (&clips[ci], &clips[si]);
            let n = content.features.frames;
            let (style, contact, trajectory) = match factor {
                Factor::Style => (weight, 0.0, 0.0),
                Factor::Contact => (0.0, weight, 0.0),
                Factor::Trajectory => (0.0, 0.0, weight),
                Factor::ManifoldReconstruction => (0.0, 0.0, 0.0),
            };
            // the contact source's rows at the source's own rate, as the paper's truth takes it
            let w = Weights {
                style,
                contact,
                trajectory,
                latent,
                path: PathSource::Generator,
                contact_timing: ContactTiming::Own,
            };
            let f = match factor {
                Factor::ManifoldReconstruction => {
                    reconstruct(be, &m.manifold, &m.norms, &content.features)?
                }
                _ => {
                    let src = Sources {
                        content,
                        style: source,
                        contact: Some(source),
                        trajectory: Some(source),
                    };
                    stylise_features(be, m, &src, w)?
                }
            };
            // measured as the features were made: cm, floor at 0
            let mut cm = decode_cm(content, &f, Reconstruction::Rotation);
            // locked as `gpu-style transfer` writes them (a contact source's rows by contact
            // control)
            if let Some(source) = foot_lock {
                let timeline =
                    source.timeline(&cm, &own_contacts[ci], Some(&own_contacts[si]), w, || {
                        contact_of_hip(&f.hip)
                    })?;
                let hips = path_hips_height(
                    content,
                    hips_heights[ci],
                    Some((&clips[si], hips_heights[si])),
                    w,
                );
                put_feet(
                    &mut cm,
                    &own_poses[ci],
                    &timeline,
                    geometries[ci].as_ref(),
                    resting_toes[ci],
                    Some(hips),
                );
            } else if factor != Factor::ManifoldReconstruction {
                // a raw output stands on its own floor, as `gpu-style transfer` writes it
                onto_own_floor(&mut cm);
            }
            let poses = cm.poses();
            fv.add(foot_skating(&cm.skeleton, &poses));
            let predicted = foot_contacts(&cm.skeleton, &poses);
            let truth = match (factor, weight == 1.0) {
                (Factor::Contact, true) => looped(&own_contacts[si], n),
                (Factor::Contact, false) => contact_of_hip(&f.hip)?,
                _ => own_contacts[ci].clone(),
            };
            pr.add(contact_pr(&predicted, &truth));
            truths.push(truth);
            let source_hip = looped_rows(&source.features.hip, 3, 0, n);
            let reference: Vec<f32> = match factor {
                Factor::Trajectory => content
                    .features
                    .hip
                    .iter()
                    .zip(&source_hip)
                    .map(|(c, s)| c * (1.0 - weight) + s * weight)
                    .collect(),
                _ => content.features.hip.clone(),
            };
            let (e_xz, e_angle) = trajectory_error(&f.hip, &reference);
            xz += e_xz;
            angle += e_angle;
            if let Some((probe_fn, styles, _)) = &probe {
                let target = if factor == Factor::Style { styles[si] } else { styles[ci] };
                if let Some(target) = target {
                    let (p, feats) = probe_fn(&f.motion, f.frames)?;
                    let best = (0..p.len()).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap_or(0);
                    predictions.push((best, target));
                    out_features[target].extend(feats);
                }
            }
        }
        let k = pairs.len().max(1) as f64;
        let (fmd_v, sa, confusion) = match &real {
            Some(r) => (
                Some(fmd(&out_features, r)),
                Some(style_accuracy(&predictions)),
                Some(style_confusion(&predictions, r.len())),
            ),
            None => (None, None, None),
        };
        rows.push(Row {
            factor,
            weight,
            transfers: pairs.len(),
            trajectory_xz_cm: xz / k,
            trajectory_angle_rad: angle / k,
            contacts: pr,
            precision: pr.precision(),
            recall: pr.recall(),
            recall_ceiling: smooth_predictor_ceiling(&truths, WITHOUT_SINGLE_FRAME_PHASES).recall(),
            fv: fv.fv(),
            fmd: fmd_v,
            style_accuracy: sa,
            style_confusion: confusion,
        });
    }
    Ok(Table { rows, dataset_fv: dataset.fv(), clips: clips.len() })
}

/// The paper's "Ours" rows of Table 5 (XZ, Angle, FMD, SA, contact P, contact R, Fv; NaN where
/// the paper gives none or the row is cut from the supplement's text), by (factor, weight).
/// The paper's XZ unit is not stated.
pub const PAPER_TABLE5: &[(Factor, f32, [f64; 7])] = &[
    (Factor::Style, 0.5, [2.2, 0.017, f64::NAN, f64::NAN, 0.889, 0.889, 0.53]),
    (Factor::Style, 1.0, [1.6, 0.014, 72.0, 0.943, 0.782, 0.799, 0.63]),
    (Factor::Contact, 0.5, [6.4, 0.034, 65.0, 0.948, 0.677, 0.660, 0.60]),
    (Factor::Contact, 1.0, [2.9, 0.031, 70.0, 0.931, 0.741, 0.784, 0.58]),
    (Factor::Trajectory, 0.5, [f64::NAN, f64::NAN, 55.0, 0.963, 0.682, 0.702, 0.46]),
];
/// The paper's Table 2 (FMD, SA): ours against constraining foot velocity.
pub const PAPER_TABLE2: &[(&str, [f64; 2])] =
    &[("Constrain velocity", [1222.0, 0.185]), ("Ours", [72.0, 0.943])];
/// The paper's Table 4 (XZ, Angle, FMD, SA, contact P, contact R, Fv): manifolds for the
/// framework, without and with the style loss.
pub const PAPER_TABLE4: &[(&str, [f64; 7])] = &[
    ("MotionPuzzle", [5.5, 0.046, 87.0, 0.920, 0.467, 0.476, 1.68]),
    ("MLD", [3.3, 0.027, 135.0, 0.751, 0.862, 0.872, 0.60]),
    ("Frame-Level", [2.5, 0.027, 194.0, 0.571, 0.919, 0.926, 0.61]),
    ("Ours", [2.4, 0.013, 85.0, 0.879, 0.849, 0.849, 0.61]),
    ("MLD + style loss", [3.2, 0.029, 282.0, 0.574, 0.804, 0.813, 0.83]),
    ("Frame-Level + style loss", [2.9, 0.036, 134.0, 0.729, 0.798, 0.841, 0.61]),
    ("Ours + style loss", [2.7, 0.023, 69.0, 0.931, 0.785, 0.802, 0.60]),
];
/// Fv of the paper's dataset (STYLE100), Table 5's caption.
pub const PAPER_DATASET_FV: f64 = 0.64;
