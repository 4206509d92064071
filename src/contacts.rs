//! Foot contacts of a whole clip, on the clip's own frame rate: f_δ's probability and decision
//! from the hip signal alone, beside the labels of Eq. 2 from the feet (`gpu-style contacts`).
//!
//! Both run at 30 fps on the clip converted to cm (the thresholds and the net are stated
//! there); each frame of the file takes the value at its own time, the probability linearly
//! interpolated and the decisions from the nearest 30 fps frame.
use serde::Serialize;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::eval::contact_pr::{contact_pr, PrCounts};
use crate::models::ContactNet;
use crate::motion::clip::Clip;
use crate::motion::contact::{foot_contacts_by, ContactThresholds};
use crate::motion::features::{self, PIPELINE_FPS};
use crate::motion::windows::NormStats;

/// One foot's timeline, one value per frame of the file.
#[derive(Clone, Debug, Serialize)]
pub struct FootTimeline {
    /// f_δ's output, 0 to 1.
    pub probability: Vec<f32>,
    /// f_δ's decision: 1 where the probability exceeds the net's decision threshold.
    pub contact: Vec<u8>,
    /// Eq. 2's label from the foot joints' motion.
    pub label: Vec<u8>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ClipContacts {
    pub clip: String,
    /// The file's frame rate and frame count: every timeline has `frames` values.
    pub fps: f64,
    pub frames: usize,
    /// The unit the file was read in ("cm", "m", "inch", …).
    pub unit: String,
    pub leg_length_cm: f64,
    pub left: FootTimeline,
    pub right: FootTimeline,
    /// f_δ's state changes against the labels' at 30 fps (§3.2: same foot and kind, within
    /// one frame).
    pub agreement: PrCounts,
}

/// f_δ and the labels for `clip` (as read from its file). `norm` is the net's stored input
/// normalisation.
pub fn clip_contacts<B: Backend>(
    be: &B,
    net: &ContactNet<B>,
    norm: &NormStats,
    labels: &ContactThresholds,
    name: &str,
    clip: Clip,
) -> Result<ClipContacts> {
    let (file_fps, file_frames) = (clip.fps, clip.frames());
    if file_frames < 2 {
        return Err(Error::Invalid(format!(
            "{name}: a clip of {file_frames} frame has no motion to read contacts from"
        )));
    }
    let (clip, poses, units, _) = features::prepare(clip);
    let min = net.config.min_clip_frames();
    if clip.frames() <= min {
        return Err(Error::Invalid(format!("{name}: {} frames at 30 fps ({:.2} s) is too short for f_δ, which needs more than {min}", clip.frames(), clip.frames() as f64 / PIPELINE_FPS)));
    }
    let encoded = features::encode(&clip, &poses);
    if let Some(i) = encoded.hip.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite(format!(
            "{name}: the hip signal is not finite at frame {} (at 30 fps)",
            i / 3
        )));
    }
    let leg = clip.skeleton.leg_length();
    let p = crate::models::contact_net::probabilities(be, net, norm, &encoded.hip, leg, 1.0)?;
    let eq2 = foot_contacts_by(&clip.skeleton, &poses, labels);
    let t = clip.frames();
    let decided = crate::models::contact_net::decide(
        &p,
        net.config.decision_threshold,
        net.config.decision_min_phase_frames,
    );
    let foot = |k: usize| {
        let prob: Vec<f32> = (0..file_frames)
            .map(|i| {
                let x = (i as f64 * PIPELINE_FPS / file_fps).min((t - 1) as f64);
                let (a, b) = (x.floor() as usize, (x.floor() as usize + 1).min(t - 1));
                let w = (x - a as f64) as f32;
                p[k * t + a] * (1.0 - w) + p[k * t + b] * w
            })
            .collect();
        let nearest = |i: usize| ((i as f64 * PIPELINE_FPS / file_fps).round() as usize).min(t - 1);
        FootTimeline {
            contact: (0..file_frames).map(|i| decided[nearest(i)][k] as u8).collect(),
            label: (0..file_frames).map(|i| eq2[nearest(i)][k] as u8).collect(),
            probability: prob,
        }
    };
    let agreement = contact_pr(&decided, &eq2);
    Ok(ClipContacts {
        clip: name.to_string(),
        fps: file_fps,
        frames: file_frames,
        unit: units.unit,
        leg_length_cm: leg,
        left: foot(0),
        right: foot(1),
        agreement,
    })
}
