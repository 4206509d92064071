//! Retargeting a clip onto another skeleton through the role map (`motion::skeleton`).
//!
//! Rest poses differ between rigs (Bandai's lies along X, CMU's stands in a T), so rotations are
//! not copied. The source's role joints give bone *directions*, and the target's joints are
//! swung, starting from a reference pose on the target (a natural pose of its own, frame by
//! frame), by the smallest rotation that points each bone the source's way; the reference
//! supplies the twist that a direction cannot. Per frame:
//! - the hips: the rotation that takes the reference's (hips → neck, right hip → left hip) pair
//!   of directions to the source's, and a translation that puts the midpoint of the hip joints
//!   on the source's, mapped into the target's body ([`BodyMap`]: scaled by the ratio of leg
//!   lengths, the ankles' ground level onto the target's), so that strides stay in step with
//!   the legs;
//! - the spine: the joints strictly between the hips and the neck share the swing that points
//!   hips → neck the source's way, in equal parts;
//! - each limb bone from a role joint to the next one down (hip → knee, ankle → toe,
//!   shoulder → elbow, neck → head) points along the source's (the shins by the leg IK below,
//!   the forearms by the elbow's hinge);
//! - the legs: two-bone IK puts each ankle where the source's is from its hip joint, scaled by
//!   that leg's ratio of lengths, so a planted source foot stays planted (to a few mm over a
//!   stance where the two sides' ratios differ) and a straight leg stays straight; the foot bone
//!   (ankle → toe) points the source's way, its pitch moved from the source rig's flat-foot
//!   pitch to the target's ([`FootRest`]; Bandai's foot bone slopes 41° down when the sole is
//!   flat, CMU's 15°), so a flat foot stays flat rather than on tiptoe;
//! - the forearms point along the source's ([`aim_hinged`]);
//! - knees and elbows only bend about the reference's hinge (the normal of its two bones), and
//!   the hip or shoulder joint turns the limb's plane onto the source's, so the thigh's and
//!   upper arm's twist follows the source's bend rather than the reference's (a knee turned by
//!   shortest arcs left the hinge by 3–5°, far outside any mocap knee, and the manifold
//!   decoded such clips with gliding feet);
//! - a clavicle (the shoulder's parent, when off the spine on both skeletons) points along the
//!   source's;
//! - every other joint (hands, toes' ends, fingers, extra spine or twist joints) keeps
//!   its local rotation from the reference.
//!
//! Every mapping is invertible and measured on the clips themselves, so a round trip onto
//! another skeleton and back (with the input as the reference) returns the input
//! (`tests/retarget_rigs.rs`). Both clips must be in cm with the floor at 0
//! (`features::prepare`); the result has the source's frames and frame rate, on the target
//! skeleton and the reference's channel layout.
use glam::{DQuat, DVec3};

use super::bvh::Channel;
use super::clip::{fk, Clip, Pose};
use super::foot_lock::{ankle_ground_levels, frame, reach, HINGE_SHOWN_RAD};
use super::skeleton::{Role, Skeleton};

/// Limb bones aimed along the source's, parents first. The shins and forearms are not: knees
/// and elbows keep the reference's hinge, and the limb IK below bends them about it.
const LIMB_BONES: [(Role, Role); 7] = [
    (Role::LeftHip, Role::LeftKnee),
    (Role::LeftAnkle, Role::LeftToe),
    (Role::RightHip, Role::RightKnee),
    (Role::RightAnkle, Role::RightToe),
    (Role::LeftShoulder, Role::LeftElbow),
    (Role::RightShoulder, Role::RightElbow),
    (Role::Neck, Role::Head),
];

/// Arms as (shoulder, elbow, wrist), their forearms aimed by [`aim_hinged`].
const ARMS: [[Role; 3]; 2] = [
    [Role::LeftShoulder, Role::LeftElbow, Role::LeftWrist],
    [Role::RightShoulder, Role::RightElbow, Role::RightWrist],
];

/// How far above the floor a rig's ankles sit when the foot is down, and how the foot bone
/// (ankle → toe) is pitched then: measured on a clip (cm, floor at 0), so on the rig as it
/// moves. Each ankle's ground level is its 5th-percentile height; the feet standing are those
/// within [`STANDING_BAND_CM`] of the lower one (both in a walk, the lower foot of a one-frame
/// pose). The ground level is the mean of theirs (a mean, so that one leg a little longer than
/// the other leaves it where it was), and the flat pitch the median pitch over the frames where
/// a standing foot's ankle is within [`FLAT_BAND_CM`] of its own level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootRest {
    pub ankle_ground_cm: f64,
    pub flat_pitch_rad: f64,
}

/// Frames whose ankle is this close to its ground level count as foot-flat.
pub const FLAT_BAND_CM: f64 = 1.0;

/// A foot whose ground level is this close to the lower foot's stands (see [`FootRest`]).
pub const STANDING_BAND_CM: f64 = 2.0;

/// Elevation of a direction above the horizontal (negative: pointing down).
fn pitch(d: DVec3) -> f64 {
    d.y.atan2(DVec3::new(d.x, 0.0, d.z).length())
}

/// The elevation map from one rig's feet to another's: within [`FOOT_BAND_RAD`] of the flat
/// pitch it is a shift (`from_flat` onto `to_flat`, so foot angles to the floor carry over), and
/// beyond it a linear ramp to straight up or down, so a pointed foot stays pointed. It is
/// monotone and symmetric in the two rigs, so its inverse is the map with them swapped.
fn map_elevation(e: f64, from_flat: f64, to_flat: f64) -> f64 {
    use std::f64::consts::FRAC_PI_2;
    let band = FOOT_BAND_RAD.min(0.9 * (FRAC_PI_2 - from_flat.abs().max(to_flat.abs())));
    let knots = [
        (-FRAC_PI_2, -FRAC_PI_2),
        (from_flat - band, to_flat - band),
        (from_flat + band, to_flat + band),
        (FRAC_PI_2, FRAC_PI_2),
    ];
    let e = e.clamp(-FRAC_PI_2, FRAC_PI_2);
    for w in knots.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if e <= x1 {
            return y0 + (e - x0) * (y1 - y0) / (x1 - x0).max(1e-12);
        }
    }
    e
}

/// How far from the flat pitch [`map_elevation`] shifts foot angles unchanged: 45°.
pub const FOOT_BAND_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// `d` with its elevation mapped by [`map_elevation`], heading kept; None for a vertical `d`.
fn pitched(d: DVec3, from_flat: f64, to_flat: f64) -> Option<DVec3> {
    let h = DVec3::new(d.x, 0.0, d.z).try_normalize()?;
    let e = map_elevation(pitch(d), from_flat, to_flat);
    Some(h * e.cos() + DVec3::Y * e.sin())
}

impl FootRest {
    pub fn of(s: &Skeleton, poses: &[Pose]) -> FootRest {
        let feet = [
            (s.role(Role::LeftAnkle), s.role(Role::LeftToe)),
            (s.role(Role::RightAnkle), s.role(Role::RightToe)),
        ];
        let levels = ankle_ground_levels(s, poses);
        let lowest = levels[0].min(levels[1]);
        let standing: Vec<usize> =
            (0..2).filter(|&k| levels[k] <= lowest + STANDING_BAND_CM).collect();
        let ground = standing.iter().map(|&k| levels[k]).sum::<f64>() / standing.len() as f64;
        let mut flat: Vec<f64> = poses
            .iter()
            .flat_map(|p| {
                standing
                    .iter()
                    .filter(|&&k| p.positions[feet[k].0].y <= levels[k] + FLAT_BAND_CM)
                    .map(|&k| pitch(p.positions[feet[k].1] - p.positions[feet[k].0]))
            })
            .collect();
        flat.sort_by(f64::total_cmp);
        FootRest {
            ankle_ground_cm: if ground.is_finite() { ground } else { 0.0 },
            flat_pitch_rad: flat.get(flat.len() / 2).copied().unwrap_or(0.0),
        }
    }
}

/// The map of positions from the source's body into the target's: scaled about the source's
/// ankle ground level by the ratio of leg lengths, that level put on the target's.
#[derive(Clone, Copy, Debug)]
pub struct BodyMap {
    pub scale: f64,
    pub from: FootRest,
    pub to: FootRest,
}

impl BodyMap {
    pub fn between(
        source: &Skeleton,
        source_poses: &[Pose],
        target: &Skeleton,
        target_poses: &[Pose],
    ) -> BodyMap {
        BodyMap {
            scale: target.leg_length() / source.leg_length().max(1e-9),
            from: FootRest::of(source, source_poses),
            to: FootRest::of(target, target_poses),
        }
    }

    pub fn position(&self, p: DVec3) -> DVec3 {
        DVec3::new(
            p.x * self.scale,
            (p.y - self.from.ankle_ground_cm) * self.scale + self.to.ankle_ground_cm,
            p.z * self.scale,
        )
    }

    /// The foot bone's direction on the target for the source's `d`.
    pub fn foot_direction(&self, d: DVec3) -> Option<DVec3> {
        pitched(d, self.from.flat_pitch_rad, self.to.flat_pitch_rad)
    }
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
    let source_poses = source.poses();
    let (ss, ts) = (&source.skeleton, &reference.skeleton);
    let map = BodyMap::between(ss, &source_poses, ts, &reference.poses());
    let (spine, source_spine) = (ts.spine_chain(), ss.spine_chain());
    // the joint that carries the hips' translation: the hips if they have position channels
    let hips = ts.role(Role::Hips);
    let hips_move =
        reference.layout.get(hips).is_some_and(|j| j.channels.contains(&Channel::Xposition))
            || ts.parents[hips].is_none();
    let mut rotations = Vec::with_capacity(source.frames());
    let mut translations = Vec::with_capacity(source.frames());
    let at = |p: &Pose, s: &Skeleton, r: Role| p.positions[s.role(r)];
    for (f, src) in source_poses.iter().enumerate() {
        let rf = f.min(reference.frames() - 1);
        let (mut l_rot, mut l_trans) =
            (reference.rotations[rf].clone(), reference.translations[rf].clone());

        // the hips: orientation from (up the spine, across the hips), position scaled
        let pose = fk(ts, &l_rot, &l_trans);
        let reference_frame = frame(
            at(&pose, ts, Role::Neck) - at(&pose, ts, Role::Hips),
            at(&pose, ts, Role::LeftHip) - at(&pose, ts, Role::RightHip),
        );
        let source_frame = frame(
            at(src, ss, Role::Neck) - at(src, ss, Role::Hips),
            at(src, ss, Role::LeftHip) - at(src, ss, Role::RightHip),
        );
        if let (Some(u), Some(v)) = (reference_frame, source_frame) {
            let turn = DQuat::from_mat3(&(v * u.transpose()));
            swing(ts, &pose, &mut l_rot, hips, turn);
        }
        let pose = fk(ts, &l_rot, &l_trans);
        // placed by the midpoint of the hip joints, the legs' tops, so that a leg the source
        // holds straight is just long enough on the target
        let legs_top =
            |p: &Pose, s: &Skeleton| 0.5 * (at(p, s, Role::LeftHip) + at(p, s, Role::RightHip));
        move_hips(
            ts,
            &pose,
            &mut l_trans,
            hips_move,
            map.position(legs_top(src, ss)) - legs_top(&pose, ts),
        );

        // the spine: equal shares of the swing that points hips → neck the source's way
        let neck = ts.role(Role::Neck);
        let between = &spine[1..spine.len().saturating_sub(1)];
        if let Some(d) = (at(src, ss, Role::Neck) - at(src, ss, Role::Hips)).try_normalize() {
            for (i, &j) in between.iter().enumerate() {
                let pose = fk(ts, &l_rot, &l_trans);
                let (h, n) = (pose.positions[hips], pose.positions[neck]);
                let wanted = h + d * (n - h).length();
                if let (Some(from), Some(to)) = (
                    (n - pose.positions[j]).try_normalize(),
                    (wanted - pose.positions[j]).try_normalize(),
                ) {
                    let share = 1.0 / (between.len() - i) as f64;
                    swing(
                        ts,
                        &pose,
                        &mut l_rot,
                        j,
                        DQuat::IDENTITY.slerp(DQuat::from_rotation_arc(from, to), share),
                    );
                }
            }
        }

        // the clavicles (a shoulder's parent off the spine, on both skeletons): aimed along the
        // source's, so the shoulder line (and the facing read from it) follows the source's
        // shrug and not the reference's
        for shoulder in [Role::LeftShoulder, Role::RightShoulder] {
            let (sh_t, sh_s) = (ts.role(shoulder), ss.role(shoulder));
            let (Some(ct), Some(cs)) = (
                ts.parents[sh_t].filter(|c| !spine.contains(c)),
                ss.parents[sh_s].filter(|c| !source_spine.contains(c)),
            ) else {
                continue;
            };
            let pose = fk(ts, &l_rot, &l_trans);
            if let (Some(from), Some(to)) = (
                (pose.positions[sh_t] - pose.positions[ct]).try_normalize(),
                (src.positions[sh_s] - src.positions[cs]).try_normalize(),
            ) {
                swing(ts, &pose, &mut l_rot, ct, DQuat::from_rotation_arc(from, to));
            }
        }

        // the limbs, parents first
        for (a, b) in LIMB_BONES {
            let pose = fk(ts, &l_rot, &l_trans);
            let (ja, jb) = (ts.role(a), ts.role(b));
            if let (Some(from), Some(to)) = (
                (pose.positions[jb] - pose.positions[ja]).try_normalize(),
                (at(src, ss, b) - at(src, ss, a)).try_normalize(),
            ) {
                swing(ts, &pose, &mut l_rot, ja, DQuat::from_rotation_arc(from, to));
            }
        }

        // the legs: each ankle onto the source's, mapped; the foot bone the source's way,
        // pitched from one rig's flat foot to the other's
        for leg in [
            [Role::LeftHip, Role::LeftKnee, Role::LeftAnkle, Role::LeftToe],
            [Role::RightHip, Role::RightKnee, Role::RightAnkle, Role::RightToe],
        ] {
            let pose = fk(ts, &l_rot, &l_trans);
            let joints = leg.map(|r| ts.role(r));
            let (hip, knee, ankle) =
                (at(src, ss, leg[0]), at(src, ss, leg[1]), at(src, ss, leg[2]));
            // the ankle: the source's, from its leg's top, scaled by this leg's ratio of
            // lengths, so that it is always within reach (CMU's legs differ by 2% between the
            // sides, Bandai's not at all) and the way back is exact; a source ankle at rest
            // stays at rest but for the ratio's difference from the body's, a creep of a few
            // mm over a stance
            let (top, top_s) = (pose.positions[joints[0]], hip);
            let ratio = ts.path_length(joints[0], joints[2])
                / ss.path_length(ss.role(leg[0]), ss.role(leg[2])).max(1e-9);
            let goal = top + (ankle - top_s) * ratio;
            let toe_goal = map.foot_direction(at(src, ss, leg[3]) - ankle).map(|d| {
                goal + d * (pose.positions[joints[3]] - pose.positions[joints[2]]).length()
            });
            // the knee bends the way the source's does, across its own hip-to-ankle line
            let line = (ankle - hip).normalize_or(DVec3::NEG_Y);
            let bend = (knee - hip) - line * (knee - hip).dot(line);
            reach(ts, &pose, &mut l_rot, joints, goal, toe_goal, Some(bend));
        }

        // the forearms: along the source's, the elbow bent only about the reference's hinge
        // and the upper arm twisted about itself to carry the hinge's plane onto the source's
        for [shoulder, elbow, wrist] in ARMS {
            if let Some(d) = (at(src, ss, wrist) - at(src, ss, elbow)).try_normalize() {
                let joints = [shoulder, elbow, wrist].map(|r| ts.role(r));
                aim_hinged(ts, &mut l_rot, &l_trans, joints, d);
            }
        }
        rotations.push(l_rot);
        translations.push(l_trans);
    }
    Clip {
        skeleton: ts.clone(),
        fps: source.fps,
        rotations,
        translations,
        layout: reference.layout.clone(),
        units_to_cm: 1.0,
    }
}

/// Points the bone below a hinge joint (elbow → wrist) along `wanted`, without moving the bone
/// above it (shoulder → elbow) or bending the hinge off its axis: the upper joint turns about
/// its own bone until the hinge's plane (the normal of the two bones as they stand) holds
/// `wanted`, then the hinge bends within it. A hinge within [`HINGE_SHOWN_RAD`] of straight
/// shows no axis, and the lower bone is then aimed by the shortest arc.
fn aim_hinged(
    s: &Skeleton,
    l_rot: &mut [DQuat],
    l_trans: &[DVec3],
    [upper, hinge, end]: [usize; 3],
    wanted: DVec3,
) {
    let pose = fk(s, l_rot, l_trans);
    let (a, b, c) = (pose.positions[upper], pose.positions[hinge], pose.positions[end]);
    let (Some(u), Some(lower)) = ((b - a).try_normalize(), (c - b).try_normalize()) else {
        return;
    };
    let normal = |v: DVec3| {
        u.cross(v).try_normalize().filter(|_| u.cross(v).length() > HINGE_SHOWN_RAD.sin())
    };
    let (Some(axis_now), Some(axis_wanted)) = (normal(lower), normal(wanted)) else {
        swing(s, &pose, l_rot, hinge, DQuat::from_rotation_arc(lower, wanted));
        return;
    };
    // the twist about the upper bone that takes the hinge's axis onto the wanted plane's normal
    let angle = u.dot(axis_now.cross(axis_wanted)).atan2(axis_now.dot(axis_wanted));
    let twist = DQuat::from_axis_angle(u, angle);
    swing(s, &pose, l_rot, upper, twist);
    let pose = fk(s, l_rot, l_trans);
    let bend = u.angle_between(wanted) - u.angle_between(twist * lower);
    swing(s, &pose, l_rot, hinge, DQuat::from_axis_angle(axis_wanted, bend));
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

/// The reference pose for a model trained on `clips` (on `template`'s skeleton): the training
/// frame standing on both feet whose joint rotations lie nearest the clips' mean, each rotation
/// channel counted in its standard deviations over the clips (the units the manifold reads
/// them in). A retargeted clip keeps its reference's twists, hands, head, toes and spine curve,
/// so an unusual reference puts every retargeted clip outside the data: the first frame of
/// the first clip, a run's forward lean with the hips 14 cm below a stand, did. `None` when no
/// clip has frames.
pub fn neutral_pose(clips: &[super::dataset::ProcessedClip], template: &Clip) -> Option<Clip> {
    use super::features::{decode, Features, Reconstruction, FEATURES_PER_JOINT};
    let f = template.skeleton.len() * FEATURES_PER_JOINT;
    let clips: Vec<_> = clips.iter().filter(|c| c.joints * FEATURES_PER_JOINT == f).collect();
    let norm =
        super::windows::NormStats::compute(clips.iter().flat_map(|c| c.motion.chunks(f)), f, 3);
    let rotation_channels: Vec<usize> = (0..f).filter(|k| k % FEATURES_PER_JOINT >= 6).collect();
    let distance = |row: &[f32]| -> f64 {
        rotation_channels
            .iter()
            .map(|&k| ((row[k] - norm.mean[k]) / norm.std[k]) as f64)
            .map(|z| z * z)
            .sum()
    };
    let standing = |c: &super::dataset::ProcessedClip, t: usize| {
        c.contacts.get(2 * t..2 * t + 2).is_some_and(|s| s[0] > 0.5 && s[1] > 0.5)
    };
    let frames = || clips.iter().flat_map(|c| (0..c.frames).map(move |t| (*c, t)));
    let best = |only_standing: bool| {
        frames()
            .filter(|&(c, t)| !only_standing || standing(c, t))
            .map(|(c, t)| (distance(&c.motion[t * f..(t + 1) * f]), c, t))
            .min_by(|a, b| a.0.total_cmp(&b.0))
    };
    let (_, clip, t) = best(true).or_else(|| best(false))?;
    let one = Features {
        frames: 1,
        joints: clip.joints,
        motion: clip.motion[t * f..(t + 1) * f].to_vec(),
        hip: vec![0.0; 3],
        start: clip.start,
    };
    Some(decode(&one, template, Reconstruction::Rotation))
}
