//! Contact Precision-Recall (supplement §3.2). State-change frames are the frames where a foot
//! lands or lifts off (its contact state differs from the previous frame's). A predicted change
//! matches a ground-truth change of the same foot and the same kind (landing or lift-off) less
//! than 2 frames away at 30 fps (|Δ| ≤ 1); matching is one-to-one, nearest first. Precision is
//! matched / predicted changes, recall matched / ground-truth changes, both summed over clips.
use serde::Serialize;

use crate::motion::contact::debounce;
use crate::motion::dataset::ProcessedClip;

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PrCounts {
    pub predicted: usize,
    pub truth: usize,
    pub matched: usize,
}

impl PrCounts {
    pub fn precision(&self) -> f64 {
        if self.predicted == 0 {
            if self.truth == 0 {
                1.0
            } else {
                0.0
            }
        } else {
            self.matched as f64 / self.predicted as f64
        }
    }
    pub fn recall(&self) -> f64 {
        if self.truth == 0 {
            1.0
        } else {
            self.matched as f64 / self.truth as f64
        }
    }
    /// The harmonic mean of precision and recall (0 when both are 0).
    pub fn f1(&self) -> f64 {
        let (p, r) = (self.precision(), self.recall());
        if p + r > 0.0 {
            2.0 * p * r / (p + r)
        } else {
            0.0
        }
    }
    pub fn add(&mut self, o: PrCounts) {
        self.predicted += o.predicted;
        self.truth += o.truth;
        self.matched += o.matched;
    }
}

/// Frames where foot `k` changes state, with the new state.
fn changes(c: &[[bool; 2]], k: usize) -> Vec<(usize, bool)> {
    (1..c.len()).filter(|&i| c[i][k] != c[i - 1][k]).map(|i| (i, c[i][k])).collect()
}

/// The frames (less than `2` apart) within which a predicted change counts as the true one.
pub const MATCH_TOLERANCE_FRAMES: usize = 1;

pub fn contact_pr(predicted: &[[bool; 2]], truth: &[[bool; 2]]) -> PrCounts {
    let mut out = PrCounts::default();
    for k in 0..2 {
        let (p, t) = (changes(predicted, k), changes(truth, k));
        out.predicted += p.len();
        out.truth += t.len();
        let mut used = vec![false; t.len()];
        // nearest pairs first, so a close match is never taken by a farther one
        let mut pairs: Vec<(usize, usize, usize)> = Vec::new();
        for (i, &(fp, sp)) in p.iter().enumerate() {
            for (j, &(ft, st)) in t.iter().enumerate() {
                let d = fp.abs_diff(ft);
                if sp == st && d <= MATCH_TOLERANCE_FRAMES {
                    pairs.push((d, i, j));
                }
            }
        }
        pairs.sort();
        let mut taken = vec![false; p.len()];
        for (_, i, j) in pairs {
            if !taken[i] && !used[j] {
                taken[i] = true;
                used[j] = true;
                out.matched += 1;
            }
        }
    }
    out
}

/// The `min_frames` of [`smooth_predictor_ceiling`] that removes single-frame phases only, the
/// ceiling the evaluations report beside their contact recall.
pub const WITHOUT_SINGLE_FRAME_PHASES: usize = 2;

/// The best a predictor that never makes a contact or gap phase shorter than `min_frames` can
/// do: the ground truth itself with those phases removed ([`debounce`]), scored against the
/// ground truth. Its precision is 1; its recall bounds the recall of any output that is smooth
/// at that scale, as a network reading only the hip signal is. Eq. 2 on real mocap flickers
/// (a planted foot creeping past ε_v for one frame makes two changes), and this measures how
/// much of the metric those flickers hold.
pub fn smooth_predictor_ceiling(truths: &[Vec<[bool; 2]>], min_frames: usize) -> PrCounts {
    let mut out = PrCounts::default();
    for t in truths {
        out.add(contact_pr(&debounce(t, min_frames), t));
    }
    out
}

/// One clip's hip signal (frames × 3, raw) and contacts.
#[derive(Clone, Debug)]
pub struct ContactClip {
    pub name: String,
    /// cm per frame at 30 fps, and rad per frame
    pub hip: Vec<f32>,
    pub contacts: Vec<[bool; 2]>,
    /// The actor's leg length (cm), for nets that read the hip in leg lengths.
    pub leg_cm: f64,
    /// The skeleton it came on, for breakdowns by rig (empty: the dataset's one).
    pub rig: String,
}

impl ContactClip {
    pub fn from_processed(c: &ProcessedClip) -> Self {
        ContactClip {
            name: c.name.clone(),
            hip: c.hip.clone(),
            contacts: c.contacts.chunks(2).map(|x| [x[0] > 0.5, x[1] > 0.5]).collect(),
            leg_cm: c.leg_cm,
            rig: String::new(),
        }
    }
    pub fn frames(&self) -> usize {
        self.contacts.len()
    }
    /// The same motion played backwards, one frame shorter: a backward walk with the same
    /// stances: h(t) → −h(T−2−t), c(t) → c(T−2−t), as the velocity at a frame is the step to the
    /// next one.
    pub fn reversed(&self) -> ContactClip {
        let n = self.frames();
        let m = n.saturating_sub(1);
        let src = |t: usize| n.saturating_sub(2).saturating_sub(t).min(n.saturating_sub(1));
        ContactClip {
            name: format!("{} (reversed)", self.name),
            hip: (0..m)
                .flat_map(|t| {
                    let i = src(t);
                    [-self.hip[i * 3], -self.hip[i * 3 + 1], -self.hip[i * 3 + 2]]
                })
                .collect(),
            contacts: (0..m).map(|t| self.contacts[src(t)]).collect(),
            leg_cm: self.leg_cm,
            rig: self.rig.clone(),
        }
    }
}
