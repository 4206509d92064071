//! Foot contacts by the supplement's Eq. 2: a foot joint is in contact at frame i when
//! ‖p(i+1) − p(i)‖² < ε_v and its height above the estimated floor is below ε_H. ε_v is applied
//! to the squared per-frame displacement in cm at 30 fps (as RSMT does): 0.02 cm² per frame²,
//! about 4.2 cm/s. A foot (left, right) is in contact when its ankle or its toe is.
use super::clip::Pose;
use super::skeleton::{Role, Skeleton};

pub const EPS_V_CM2_PER_FRAME2: f64 = 0.02;
pub const EPS_H_CM: f64 = 10.0;

/// The joints whose motion Eq. 2 reads: left ankle, left toe, right ankle, right toe.
pub fn foot_joints(s: &Skeleton) -> [usize; 4] {
    [s.role(Role::LeftAnkle), s.role(Role::LeftToe), s.role(Role::RightAnkle), s.role(Role::RightToe)]
}

/// Eq. 2 for one foot joint at one frame: its squared displacement to the next frame (cm²) and
/// its height above the floor (cm).
pub fn planted(displacement_sq: f64, height: f64) -> bool {
    displacement_sq < EPS_V_CM2_PER_FRAME2 && height < EPS_H_CM
}

/// Per frame, (left, right) contact. Poses must be in cm at 30 fps with the floor at 0.
pub fn foot_contacts(s: &Skeleton, poses: &[Pose]) -> Vec<[bool; 2]> {
    foot_contacts_within(s, poses, EPS_V_CM2_PER_FRAME2, EPS_H_CM)
}

/// Eq. 2 with other thresholds: squared displacement per frame (cm²) and height (cm).
pub fn foot_contacts_within(s: &Skeleton, poses: &[Pose], eps_v: f64, eps_h: f64) -> Vec<[bool; 2]> {
    let [la, lt, ra, rt] = foot_joints(s);
    let feet = [[la, lt], [ra, rt]];
    let n = poses.len();
    (0..n)
        .map(|i| {
            // the last frame has no successor: use the step into it
            let (a, b) = if i + 1 < n { (i, i + 1) } else { (i.saturating_sub(1), i) };
            feet.map(|joints| {
                joints.iter().any(|&j| {
                    let d = poses[b].positions[j] - poses[a].positions[j];
                    d.length_squared() < eps_v && poses[i].positions[j].y < eps_h
                })
            })
        })
        .collect()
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
