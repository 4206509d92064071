//! Foot contact labels: the supplement's Eq. 2 in stated physical units.
//!
//! Eq. 2 calls a foot joint planted at frame i when its velocity is below ε_v and its height
//! above the floor is below ε_H; a foot (left, right) is planted when its ankle or its toe is.
//! Every clip is first converted to cm and resampled to 30 fps ([`crate::motion::features::prepare`]),
//! so the thresholds below are physical whatever the source's unit or frame rate.
//!
//! Two readings are kept ([`LabelRule`]):
//! - **physical** (the default): speed below 30 cm/s, height below 6 cm above that joint's own
//!   ground level in the clip (the ankle joint sits at another height above the sole on each
//!   rig), then phases of 1 or 2 frames removed. `docs/contacts.md`
//!   holds the measurements behind these values: stance fractions on walks and runs, the share
//!   of short phases, and the labels' ceiling under a half-frame shift of the sampling.
//! - **literal**: the paper's ε_v = 0.02 read as cm² per frame² at 30 fps (about 4.2 cm/s, as
//!   RSMT does) and ε_H = 10 cm above the clip's floor, no clean-up. On real mocap it flickers:
//!   a planted foot creeps past 4 cm/s for a frame, and walks come out at about a third stance.
use serde::{Deserialize, Serialize};

use super::clip::Pose;
use super::skeleton::{Role, Skeleton};

/// The literal reading's thresholds: squared displacement per frame at 30 fps (cm²) and height (cm).
pub const EPS_V_CM2_PER_FRAME2: f64 = 0.02;
pub const EPS_H_CM: f64 = 10.0;
/// The rate the thresholds are stated at; clips are resampled to it before labelling.
pub const LABEL_FPS: f64 = 30.0;

/// Which reading of Eq. 2 makes the labels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelRule {
    #[default]
    Physical,
    Literal,
}

impl LabelRule {
    pub fn parse(name: &str) -> crate::error::Result<Self> {
        match name {
            "physical" => Ok(LabelRule::Physical),
            "literal" => Ok(LabelRule::Literal),
            other => Err(crate::error::Error::Invalid(format!(
                "unknown contact label rule '{other}': physical or literal"
            ))),
        }
    }
    pub fn thresholds(self) -> ContactThresholds {
        match self {
            LabelRule::Physical => ContactThresholds::PHYSICAL,
            LabelRule::Literal => ContactThresholds::LITERAL,
        }
    }
}

/// Eq. 2's thresholds in physical units, at [`LABEL_FPS`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ContactThresholds {
    /// A foot joint faster than this (its displacement to the next frame, times 30) is moving.
    pub speed_cm_per_s: f64,
    /// A foot joint higher than this above its ground level is lifted.
    pub height_cm: f64,
    /// Ground level per joint: its own low percentile over the clip (true), or the clip's
    /// floor for every joint (false, the literal reading).
    pub per_joint_ground: bool,
    /// Contact and gap phases shorter than this many frames are flipped ([`debounce`]); 1 keeps
    /// every phase.
    pub min_phase_frames: usize,
}

impl ContactThresholds {
    pub const PHYSICAL: ContactThresholds = ContactThresholds {
        speed_cm_per_s: 30.0,
        height_cm: 6.0,
        per_joint_ground: true,
        min_phase_frames: 3,
    };
    pub const LITERAL: ContactThresholds = ContactThresholds {
        // sqrt(0.02) cm per frame at 30 fps
        speed_cm_per_s: 4.242_640_687_119_285,
        height_cm: EPS_H_CM,
        per_joint_ground: false,
        min_phase_frames: 1,
    };
}

/// The joints whose motion Eq. 2 reads: left ankle, left toe, right ankle, right toe.
pub fn foot_joints(s: &Skeleton) -> [usize; 4] {
    [
        s.role(Role::LeftAnkle),
        s.role(Role::LeftToe),
        s.role(Role::RightAnkle),
        s.role(Role::RightToe),
    ]
}

/// A joint's ground level in a clip: the 5th percentile of its height over the frames, so that
/// a few frames of noise do not set it.
pub fn ground_level(poses: &[Pose], joint: usize) -> f64 {
    let mut h: Vec<f64> = poses.iter().map(|p| p.positions[joint].y).collect();
    if h.is_empty() {
        return 0.0;
    }
    h.sort_by(f64::total_cmp);
    h[(h.len() as f64 * 0.05) as usize]
}

/// Per frame, (left, right) contact by the default rule. Poses must be in cm at 30 fps with the
/// floor at 0 (see `features::prepare`).
pub fn foot_contacts(s: &Skeleton, poses: &[Pose]) -> Vec<[bool; 2]> {
    foot_contacts_by(s, poses, &ContactThresholds::PHYSICAL)
}

/// Per frame, (left, right) contact under `th`. Poses in cm at 30 fps, floor at 0.
pub fn foot_contacts_by(s: &Skeleton, poses: &[Pose], th: &ContactThresholds) -> Vec<[bool; 2]> {
    let joints = foot_joints(s);
    let ground =
        joints.map(|j| if th.per_joint_ground { ground_level(poses, j).max(0.0) } else { 0.0 });
    let n = poses.len();
    let raw: Vec<[bool; 2]> = (0..n)
        .map(|i| {
            // the last frame has no successor: use the step into it
            let (a, b) = if i + 1 < n { (i, i + 1) } else { (i.saturating_sub(1), i) };
            let planted = |k: usize| {
                let j = joints[k];
                let d = poses[b].positions[j] - poses[a].positions[j];
                th.planted(d.length_squared(), poses[i].positions[j].y - ground[k])
            };
            [planted(0) || planted(1), planted(2) || planted(3)]
        })
        .collect();
    if th.min_phase_frames > 1 {
        debounce(&raw, th.min_phase_frames)
    } else {
        raw
    }
}

impl ContactThresholds {
    /// One foot joint at one frame: its squared displacement to the next frame (cm², at 30
    /// fps) and its height above its ground level (cm). Per-joint tests without a whole clip
    /// around them (the manifold's contact term) use it; [`foot_contacts_by`] is the same test.
    pub fn planted(&self, displacement_sq: f64, height_above_ground: f64) -> bool {
        displacement_sq < (self.speed_cm_per_s / LABEL_FPS).powi(2)
            && height_above_ground < self.height_cm
    }
}

/// Frames shorter than this are flicker, not a step or a lift: see [`debounce`].
pub const MIN_PHASE_FRAMES: usize = 3;

/// Contacts with gaps and blips shorter than `min_frames` removed (gaps filled first), for
/// counting steps: a planted foot that creeps past ε_v for a frame has not taken a step.
pub fn debounce(contacts: &[[bool; 2]], min_frames: usize) -> Vec<[bool; 2]> {
    let mut out = contacts.to_vec();
    for k in 0..2 {
        for want in [false, true] {
            // runs of `want` shorter than min_frames (not touching the ends) are flipped
            let mut i = 0;
            while i < out.len() {
                let start = i;
                while i < out.len() && out[i][k] == want {
                    i += 1;
                }
                if i > start && start > 0 && i < out.len() && i - start < min_frames {
                    for c in &mut out[start..i] {
                        c[k] = !want;
                    }
                }
                if i == start {
                    i += 1;
                }
            }
        }
    }
    out
}

/// Foot k's contact phases: the runs of frames in contact, in order.
pub fn phases(contacts: &[[bool; 2]], k: usize) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut t = 0;
    while t < contacts.len() {
        if contacts[t][k] {
            let start = t;
            while t < contacts.len() && contacts[t][k] {
                t += 1;
            }
            out.push(start..t);
        } else {
            t += 1;
        }
    }
    out
}

/// Per foot: fraction of frames in contact (raw), and steps: contact onsets after [`debounce`].
pub fn stance_stats(contacts: &[[bool; 2]]) -> [(f64, usize); 2] {
    let clean = debounce(contacts, MIN_PHASE_FRAMES);
    [0, 1].map(|k| {
        let down = contacts.iter().filter(|c| c[k]).count();
        let onsets = clean.windows(2).filter(|w| !w[0][k] && w[1][k]).count();
        (down as f64 / contacts.len().max(1) as f64, onsets)
    })
}
