//! How good a contact labelling is, without any network: stance fractions per foot, the share of
//! short phases, and the labels' own ceiling under a sub-frame shift of the sampling. These are
//! the measurements behind [`crate::motion::contact::ContactThresholds::PHYSICAL`]
//! (`gpu-style analyze contact-labels`, `docs/contacts.md`).
use serde::Serialize;

use super::contact_pr::{contact_pr, PrCounts};
use crate::motion::clip::Clip;
use crate::motion::contact::{foot_contacts_by, phases, ContactThresholds};
use crate::motion::features::PIPELINE_FPS;

/// What a clip's motion is, read from its file name: the breakdowns of `eval contact` and
/// `analyze contact-labels` group by it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ContentKind {
    Walk,
    Turn,
    Run,
    Backward,
    Sideways,
    Other,
}

impl ContentKind {
    /// From a file name or a content label ("walk-turn-left", "WalkBack", "01_01", …). Backward
    /// and sideways are checked before turns, turns before runs and walks.
    pub fn of_name(name: &str) -> ContentKind {
        let n = name.to_ascii_lowercase();
        let has = |words: &[&str]| words.iter().any(|w| n.contains(w));
        if has(&["back"]) {
            ContentKind::Backward
        } else if has(&["side", "strafe", "sidestep"])
            || (has(&["walk"]) && !has(&["turn"]) && has(&["-left", "-right", "_left", "_right"]))
        {
            ContentKind::Sideways
        } else if has(&["turn"]) {
            ContentKind::Turn
        } else if has(&["run", "jog", "dash", "sprint"]) {
            ContentKind::Run
        } else if has(&["walk", "locomotion", "gait"]) {
            ContentKind::Walk
        } else {
            ContentKind::Other
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            ContentKind::Walk => "walk",
            ContentKind::Turn => "turn",
            ContentKind::Run => "run",
            ContentKind::Backward => "backward",
            ContentKind::Sideways => "sideways",
            ContentKind::Other => "other",
        }
    }
}

/// Label statistics summed over clips.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct LabelStats {
    pub clips: usize,
    /// Sum over clips of the mean stance fraction of the two feet (divide by `clips`).
    stance_sum: f64,
    pub phases: usize,
    /// Contact and gap phases of 1 or 2 frames that do not touch the clip's ends.
    pub short_phases: usize,
    /// The labels of the clip sampled half a frame later, matched against these ones.
    pub shift: PrCounts,
}

impl LabelStats {
    pub fn mean_stance(&self) -> f64 {
        self.stance_sum / self.clips.max(1) as f64
    }
    pub fn short_phase_share(&self) -> f64 {
        self.short_phases as f64 / self.phases.max(1) as f64
    }
    pub fn add(&mut self, o: &LabelStats) {
        self.clips += o.clips;
        self.stance_sum += o.stance_sum;
        self.phases += o.phases;
        self.short_phases += o.short_phases;
        self.shift.add(o.shift);
    }

    /// One clip as `features::prepare` leaves it (cm, 30 fps, floor at 0).
    pub fn of_clip(clip: &Clip, th: &ContactThresholds) -> LabelStats {
        debug_assert!((clip.fps - PIPELINE_FPS).abs() < 1e-6, "labels are stated at 30 fps");
        let labels = foot_contacts_by(&clip.skeleton, &clip.poses(), th);
        let shifted = foot_contacts_by(&clip.skeleton, &shift_half_frame(clip).poses(), th);
        let n = labels.len();
        let mut s = LabelStats { clips: 1, ..Default::default() };
        s.stance_sum = (0..2)
            .map(|k| labels.iter().filter(|c| c[k]).count() as f64 / n.max(1) as f64)
            .sum::<f64>()
            / 2.0;
        for k in 0..2 {
            // contact phases and the gaps between them
            let down = phases(&labels, k);
            let inverted: Vec<[bool; 2]> = labels.iter().map(|c| [!c[0], !c[1]]).collect();
            let up = phases(&inverted, k);
            for p in down.iter().chain(&up) {
                s.phases += 1;
                if p.len() <= 2 && p.start > 0 && p.end < n {
                    s.short_phases += 1;
                }
            }
        }
        // the shifted clip's frame i lies at i + 0.5: compare it with frame i (the change frames
        // are then at most half a frame apart plus what the labeller itself moves)
        let m = n.min(shifted.len());
        s.shift = contact_pr(&shifted[..m], &labels[..m]);
        s
    }
}

/// The clip sampled half a frame later (slerp and lerp between neighbours), one frame shorter.
pub fn shift_half_frame(clip: &Clip) -> Clip {
    let n = clip.frames().saturating_sub(1).max(1);
    let at = |f: usize| (f.min(clip.frames() - 1), (f + 1).min(clip.frames() - 1));
    let rotations = (0..n)
        .map(|f| {
            let (a, b) = at(f);
            clip.rotations[a]
                .iter()
                .zip(&clip.rotations[b])
                .map(|(p, q)| p.slerp(*q, 0.5))
                .collect()
        })
        .collect();
    let translations = (0..n)
        .map(|f| {
            let (a, b) = at(f);
            clip.translations[a]
                .iter()
                .zip(&clip.translations[b])
                .map(|(p, q)| p.lerp(*q, 0.5))
                .collect()
        })
        .collect();
    Clip { rotations, translations, ..clip.clone() }
}
