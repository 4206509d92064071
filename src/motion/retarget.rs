//! Retargeting a clip onto another skeleton through the role map (`motion::skeleton`).
//!
//! Rest poses differ between rigs (Bandai's lies along X, CMU's stands in a T), so rotations are
//! not copied. The source's role joints give bone *directions*, and the target's joints are
//! swung, starting from a reference pose on the target (a natural pose of its own, frame by
//! frame), by the smallest rotation that points each bone the source's way; the reference
//! supplies the twist that a direction cannot. Per frame:
//! - the hips: the rotation that takes the reference's (hips → neck, right hip → left hip) pair
//!   of directions to the source's, and the source's hips position times the ratio of the two
//!   skeletons' leg lengths, so that strides stay in step with the legs; the whole result is
//!   then levelled so that its floor estimate is the source's;
//! - the spine: the joints strictly between the hips and the neck share the swing that points
//!   hips → neck the source's way, in equal parts;
//! - each limb bone from a role joint to the next one down (hip → knee → ankle → toe,
//!   shoulder → elbow → wrist, neck → head) points along the source's;
//! - every other joint (clavicles, hands, toes' ends, extra spine or twist joints) keeps its
//!   local rotation from the reference.
//!
//! Different leg proportions make a planted foot creep, so [`retarget_planted`] then pins each
//! foot through the source's contact phases (Eq. 2, `motion::foot_lock`).
//! Both clips must be in cm with the floor at 0 (`features::prepare`); the result has the
//! source's frames and frame rate, on the target skeleton and the reference's channel layout.
use glam::{DMat3, DQuat, DVec3};

use super::bvh::Channel;
use super::clip::{fk, Clip, Pose};
use super::contact::{debounce, foot_contacts, MIN_PHASE_FRAMES};
use super::foot_lock::lock_feet;
use super::skeleton::{Role, Skeleton};

/// Limb bones aimed along the source's, parents first.
const LIMB_BONES: [(Role, Role); 11] = [
    (Role::LeftHip, Role::LeftKnee),
    (Role::LeftKnee, Role::LeftAnkle),
    (Role::LeftAnkle, Role::LeftToe),
    (Role::RightHip, Role::RightKnee),
    (Role::RightKnee, Role::RightAnkle),
    (Role::RightAnkle, Role::RightToe),
    (Role::LeftShoulder, Role::LeftElbow),
    (Role::LeftElbow, Role::LeftWrist),
    (Role::RightShoulder, Role::RightElbow),
    (Role::RightElbow, Role::RightWrist),
    (Role::Neck, Role::Head),
];

/// Mean hip-to-ankle bone path of the two legs.
pub fn leg_length(s: &Skeleton) -> f64 {
    0.5 * (s.path_length(s.role(Role::LeftHip), s.role(Role::LeftAnkle)) + s.path_length(s.role(Role::RightHip), s.role(Role::RightAnkle)))
}

/// An orthonormal frame whose first axis is `a` and whose second lies in the plane of `a`, `b`.
fn frame(a: DVec3, b: DVec3) -> Option<DMat3> {
    let e1 = a.try_normalize()?;
    let e2 = (b - e1 * e1.dot(b)).try_normalize()?;
    Some(DMat3::from_cols(e1, e2, e1.cross(e2)))
}

/// Sets joint j's global rotation to `global` by changing its local rotation.
fn set_global(s: &Skeleton, pose: &Pose, l_rot: &mut [DQuat], j: usize, global: DQuat) {
    let parent = s.parents[j].map_or(DQuat::IDENTITY, |p| pose.rotations[p]);
    l_rot[j] = (parent.inverse() * global).normalize();
}

/// Swings joint j by `turn` (a global rotation about the joint).
fn swing(s: &Skeleton, pose: &Pose, l_rot: &mut [DQuat], j: usize, turn: DQuat) {
    set_global(s, pose, l_rot, j, (turn * pose.rotations[j]).normalize());
}

/// The source retargeted onto `reference`'s skeleton (see the module doc). Frame f uses the
/// reference's frame f, or its last frame where it is shorter.
pub fn retarget(source: &Clip, reference: &Clip) -> Clip {
    retarget_posed(source, &source.poses(), reference)
}

/// [`retarget`] with the source's global poses already computed.
fn retarget_posed(source: &Clip, source_poses: &[Pose], reference: &Clip) -> Clip {
    let (ss, ts) = (&source.skeleton, &reference.skeleton);
    let scale = leg_length(ts) / leg_length(ss).max(1e-9);
    let spine = ts.spine_chain();
    // the joint that carries the hips' translation: the hips if they have position channels
    let hips = ts.role(Role::Hips);
    let hips_move = reference.layout.get(hips).is_some_and(|j| j.channels.contains(&Channel::Xposition)) || ts.parents[hips].is_none();
    let mut rotations = Vec::with_capacity(source.frames());
    let mut translations = Vec::with_capacity(source.frames());
    let at = |p: &Pose, s: &Skeleton, r: Role| p.positions[s.role(r)];
    for (f, src) in source_poses.iter().enumerate() {
        let rf = f.min(reference.frames() - 1);
        let (mut l_rot, mut l_trans) = (reference.rotations[rf].clone(), reference.translations[rf].clone());

        // the hips: orientation from (up the spine, across the hips), position scaled
        let pose = fk(ts, &l_rot, &l_trans);
        let reference_frame = frame(at(&pose, ts, Role::Neck) - at(&pose, ts, Role::Hips), at(&pose, ts, Role::LeftHip) - at(&pose, ts, Role::RightHip));
        let source_frame = frame(at(src, ss, Role::Neck) - at(src, ss, Role::Hips), at(src, ss, Role::LeftHip) - at(src, ss, Role::RightHip));
        if let (Some(u), Some(v)) = (reference_frame, source_frame) {
            let turn = DQuat::from_mat3(&(v * u.transpose()));
            swing(ts, &pose, &mut l_rot, hips, turn);
        }
        let pose = fk(ts, &l_rot, &l_trans);
        move_hips(ts, &pose, &mut l_trans, hips_move, at(src, ss, Role::Hips) * scale - pose.positions[hips]);

        // the spine: equal shares of the swing that points hips → neck the source's way
        let neck = ts.role(Role::Neck);
        let between = &spine[1..spine.len().saturating_sub(1)];
        if let Some(d) = (at(src, ss, Role::Neck) - at(src, ss, Role::Hips)).try_normalize() {
            for (i, &j) in between.iter().enumerate() {
                let pose = fk(ts, &l_rot, &l_trans);
                let (h, n) = (pose.positions[hips], pose.positions[neck]);
                let wanted = h + d * (n - h).length();
                if let (Some(from), Some(to)) = ((n - pose.positions[j]).try_normalize(), (wanted - pose.positions[j]).try_normalize()) {
                    let share = 1.0 / (between.len() - i) as f64;
                    swing(ts, &pose, &mut l_rot, j, DQuat::IDENTITY.slerp(DQuat::from_rotation_arc(from, to), share));
                }
            }
        }

        // the limbs, parents first
        for (a, b) in LIMB_BONES {
            let pose = fk(ts, &l_rot, &l_trans);
            let (ja, jb) = (ts.role(a), ts.role(b));
            if let (Some(from), Some(to)) = ((pose.positions[jb] - pose.positions[ja]).try_normalize(), (at(src, ss, b) - at(src, ss, a)).try_normalize()) {
                swing(ts, &pose, &mut l_rot, ja, DQuat::from_rotation_arc(from, to));
            }
        }
        rotations.push(l_rot);
        translations.push(l_trans);
    }
    let mut out = Clip { skeleton: ts.clone(), fps: source.fps, rotations, translations, layout: reference.layout.clone(), units_to_cm: 1.0 };
    // feet differ in build (the ankle's height over the sole, the toe joint's place), so the
    // result is levelled: its floor estimate is put where the source's is
    let out_poses = out.poses();
    let shift = source.floor_height(source_poses) - out.floor_height(&out_poses);
    // a translation leaves the rotations that move_hips reads as they were
    for (l_trans, pose) in out.translations.iter_mut().zip(&out_poses) {
        move_hips(ts, pose, l_trans, hips_move, DVec3::new(0.0, shift, 0.0));
    }
    out
}

/// Moves the hips by `delta` (global): through their own translation where they have position
/// channels, else through the root's.
fn move_hips(s: &Skeleton, pose: &Pose, l_trans: &mut [DVec3], hips_move: bool, delta: DVec3) {
    let hips = s.role(Role::Hips);
    if hips_move {
        let parent_rot = s.parents[hips].map_or(DQuat::IDENTITY, |p| pose.rotations[p]);
        l_trans[hips] += parent_rot.inverse() * delta;
    } else {
        l_trans[s.root()] += delta;
    }
}

/// [`retarget`], then each foot pinned through the source's contact phases.
pub fn retarget_planted(source: &Clip, reference: &Clip) -> Clip {
    let poses = source.poses();
    let mut out = retarget_posed(source, &poses, reference);
    let contacts = debounce(&foot_contacts(&source.skeleton, &poses), MIN_PHASE_FRAMES);
    lock_feet(&mut out, &contacts, None);
    out
}
