//! Evaluating f_δ: Contact Precision-Recall over clips (supplement §3.2), plain and under the
//! scale test, optionally debounced; the decision threshold chosen on training clips; a folder
//! of plain BVH files as an evaluation set; and the breakdown by content and rig that
//! `gpu-style eval contact` prints.
use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::eval::contact_labels::ContentKind;
use crate::eval::contact_pr::{contact_pr, ContactClip, PrCounts};
use crate::models::contact_net::{decide, predict, probabilities};
use crate::models::ContactNet;
use crate::motion::clip::Clip;
use crate::motion::contact::{debounce, LabelRule};
use crate::motion::dataset;
use crate::motion::skeleton::RoleMapping;
use crate::motion::windows::NormStats;
use crate::rng::Rng;

/// The shortest kept phases [`calibrate_threshold`] tries with each threshold.
pub const MIN_PHASE_GRID: [usize; 3] = [1, 2, 3];

/// The thresholds [`calibrate_threshold`] tries.
pub const THRESHOLD_GRID: [f32; 11] = [0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7];

/// The decision threshold and shortest kept phase that maximise the F1 of Contact
/// Precision-Recall (plain, no scale test) over `clips`, with the counts they give. BCE fits probabilities per frame, but the
/// metric counts state changes: where a foot's stance is short or its labels flicker the net's
/// output peaks below 0.5 and the whole step goes unpredicted. On Bandai's training split 0.4
/// beats 0.5 in both precision and recall. Choose it on training clips, not the test split.
pub fn calibrate_threshold<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    clips: &[ContactClip],
) -> Result<(f32, usize, PrCounts)> {
    let min = net.config.min_clip_frames();
    let usable: Vec<&ContactClip> = clips.iter().filter(|c| c.frames() > min).collect();
    let outputs = usable
        .iter()
        .map(|c| probabilities(be, net, norm, &c.hip, c.leg_cm, 1.0))
        .collect::<Result<Vec<_>>>()?;
    let mut best: Option<(f32, usize, PrCounts)> = None;
    for at in THRESHOLD_GRID {
        for min_phase in MIN_PHASE_GRID {
            let mut counts = PrCounts::default();
            for (c, p) in usable.iter().zip(&outputs) {
                counts.add(contact_pr(&decide(p, at, min_phase), &c.contacts));
            }
            if best.as_ref().is_none_or(|(_, _, b)| counts.f1() > b.f1()) {
                best = Some((at, min_phase, counts));
            }
        }
    }
    best.ok_or_else(|| {
        Error::Invalid(format!(
            "no clip longer than {min} frames to calibrate the contact net's threshold on"
        ))
    })
}

/// [`calibrate_threshold`] on `clips`, written into the config of the model file at `path`:
/// the calibrated config, and the training counts it reaches.
pub fn calibrate_into<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    clips: &[ContactClip],
    path: &std::path::Path,
) -> Result<(crate::models::ContactNetConfig, PrCounts)> {
    let (at, min_phase, counts) = calibrate_threshold(be, net, norm, clips)?;
    let calibrated = crate::models::ContactNetConfig {
        decision_threshold: at,
        decision_min_phase_frames: min_phase,
        ..net.config.clone()
    };
    crate::nn::checkpoint::update_meta(path, |m| {
        m.config = serde_json::to_value(&calibrated).map_err(|e| Error::Invalid(e.to_string()))?;
        Ok(())
    })?;
    Ok((calibrated, counts))
}

#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct ContactEval {
    pub plain: PrCounts,
    /// With the hip XZ velocity of each clip scaled by a factor drawn from U[0.5, 1.5].
    pub scaled: PrCounts,
    pub clips: usize,
}

impl ContactEval {
    pub fn table_row(&self) -> [f64; 4] {
        [self.plain.precision(), self.plain.recall(), self.scaled.precision(), self.scaled.recall()]
    }
}

/// Contact Precision-Recall over clips, plain and under the scale test (seeded factors).
pub fn evaluate<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    clips: &[ContactClip],
    seed: u64,
) -> Result<ContactEval> {
    evaluate_debounced(be, net, norm, clips, seed, 0)
}

/// As [`evaluate`], with prediction and ground truth first cleared of contact phases shorter
/// than `min_frames` ([`debounce`]; 0 leaves them as they are, the paper's definition).
pub fn evaluate_debounced<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    clips: &[ContactClip],
    seed: u64,
    min_frames: usize,
) -> Result<ContactEval> {
    let clean = |c: Vec<[bool; 2]>| if min_frames > 1 { debounce(&c, min_frames) } else { c };
    let mut rng = Rng::new(seed);
    let mut e = ContactEval::default();
    let min = net.config.min_clip_frames();
    for c in clips.iter().filter(|c| c.frames() > min) {
        let truth = clean(c.contacts.clone());
        e.plain.add(contact_pr(&clean(predict(be, net, norm, &c.hip, c.leg_cm, 1.0)?), &truth));
        let s = rng.range(0.5, 1.5);
        e.scaled.add(contact_pr(&clean(predict(be, net, norm, &c.hip, c.leg_cm, s)?), &truth));
        e.clips += 1;
    }
    Ok(e)
}

/// The BVH `files` (from `dataset::bvh_paths`), labelled by `rule` and tagged with their rig,
/// for evaluating f_δ on plain files with no dataset layout; `progress` is told each file read
/// (and why one was skipped). Fails where no clip could be read.
pub fn clips_from_files(
    files: &[PathBuf],
    mapping: Option<&RoleMapping>,
    rule: LabelRule,
    mut progress: impl FnMut(Option<String>),
) -> Result<Vec<ContactClip>> {
    if files.is_empty() {
        return Err(Error::Invalid("no .bvh files to evaluate".into()));
    }
    let mut clips = Vec::new();
    for f in files {
        match Clip::read(f, mapping) {
            Ok(c) => {
                let rig = format!(
                    "{} joints, root {}",
                    c.skeleton.len(),
                    c.skeleton.names[c.skeleton.root()]
                );
                let p = dataset::process_clip_with(c, &f.display().to_string(), None, None, rule);
                let mut clip = ContactClip::from_processed(&p);
                clip.rig = rig;
                clips.push(clip);
                progress(None);
            }
            Err(e) => progress(Some(format!("skipped {}: {e}", f.display()))),
        }
    }
    if clips.is_empty() {
        return Err(Error::Invalid(format!(
            "none of the {} .bvh files could be read",
            files.len()
        )));
    }
    Ok(clips)
}

/// Contact P/R of one group of clips: every change counted, then with phases under 3 frames
/// cleared.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ContactGroup {
    pub group: String,
    pub plain: ContactEval,
    pub debounced: ContactEval,
}

/// The groups [`breakdown`] reports: all clips, then by content kind (from the file names), then
/// by rig where the clips name theirs.
pub fn groups(clips: &[ContactClip]) -> Vec<(String, Vec<ContactClip>)> {
    let mut groups: Vec<(String, Vec<ContactClip>)> = vec![("all".into(), clips.to_vec())];
    let mut kinds: BTreeMap<ContentKind, Vec<ContactClip>> = Default::default();
    let mut rigs: BTreeMap<String, Vec<ContactClip>> = Default::default();
    for c in clips {
        kinds.entry(ContentKind::of_name(&c.name)).or_default().push(c.clone());
        rigs.entry(c.rig.clone()).or_default().push(c.clone());
    }
    groups.extend(kinds.into_iter().map(|(k, v)| (format!("content: {}", k.name()), v)));
    if rigs.len() > 1 || rigs.keys().any(|r| !r.is_empty()) {
        groups.extend(rigs.into_iter().map(|(r, v)| {
            (format!("rig: {}", if r.is_empty() { "the dataset's" } else { &r }), v)
        }));
    }
    groups
}

/// Contact P/R for each group (from [`groups`]); `progress` is told each group done.
pub fn breakdown<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    groups: Vec<(String, Vec<ContactClip>)>,
    seed: u64,
    mut progress: impl FnMut(),
) -> Result<Vec<ContactGroup>> {
    groups
        .into_iter()
        .map(|(group, v)| {
            let g = ContactGroup {
                group,
                plain: evaluate_debounced(be, net, norm, &v, seed, 0)?,
                debounced: evaluate_debounced(be, net, norm, &v, seed, 3)?,
            };
            progress();
            Ok(g)
        })
        .collect()
}
