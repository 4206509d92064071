//! Foot locking: a post-process (not in the paper; Aberman et al.'s bracketed Table 5 figures use
//! one like it) that holds each foot still through its contact phases, as a mocap clean-up does.
//!
//! In a phase, the ankle is pinned where the free ankle is halfway through it; the toe follows
//! the foot's free roll until it comes down (the first frame within [`TOE_DOWN_CM`] of its lowest height in the
//! phase) and is pinned there, the foot turned about the ankle to reach it. So a heel strike
//! still rolls onto the sole, and from then on neither joint slides. Where the free foot then
//! pitches toe-down for push-off, the toe stays pinned and the ankle rises with that pitch (a
//! heel-off about the toe, not a toe turning into the floor). With a ground height, each
//! phase's pins are moved up or down (at most [`MAX_GROUNDING_CM`]) so the toe rests at that
//! height: a decoded foot that hovers or sinks while in contact stands on the floor. Two-bone IK
//! bends the leg to the ankle pin, keeping the knee in the leg's current bending plane. The
//! blends into and out of each phase take [`BLEND_FRAMES`], so nothing pops. Before the lock,
//! [`clear_swing`] lifts swinging toes that skim the floor.
use glam::{DQuat, DVec3};

use super::clip::{Clip, Pose};
use super::contact::{foot_contacts, foot_joints, phases};
use super::skeleton::{Role, Skeleton};

pub const BLEND_FRAMES: usize = 3;

/// A toe within this height of its lowest in a phase has come down, and is pinned.
pub const TOE_DOWN_CM: f64 = 0.5;

/// The furthest grounding moves a phase's pins: a foot further off the floor than this is
/// where the motion puts it. A phase given by a contact clip's timeline may fall where the
/// decoded foot is still in the air, so this allows a swing's height.
pub const MAX_GROUNDING_CM: f64 = 20.0;

/// The height (cm, floor at 0) a clip's toes rest at when the contact labels find that foot
/// down (`contact::foot_contacts`): the median over those frames, or None when none are. A
/// skeleton's toe joint sits some way above the sole, so this is the height locked toes are
/// grounded at for outputs on that skeleton.
pub fn resting_toe_height(s: &Skeleton, poses: &[Pose]) -> Option<f64> {
    let [_, left_toe, _, right_toe] = foot_joints(s);
    let contacts = foot_contacts(s, poses);
    let mut heights: Vec<f64> = poses
        .iter()
        .zip(&contacts)
        .flat_map(|(p, c)| {
            [(c[0], left_toe), (c[1], right_toe)]
                .into_iter()
                .filter(|(down, _)| *down)
                .map(|(_, j)| p.positions[j].y)
        })
        .collect();
    if heights.is_empty() {
        return None;
    }
    heights.sort_by(f64::total_cmp);
    Some(heights[heights.len() / 2])
}

/// Hip, knee, ankle and toe joints of the left leg, then the right.
fn leg_joints(s: &Skeleton) -> [[usize; 4]; 2] {
    [
        [Role::LeftHip, Role::LeftKnee, Role::LeftAnkle, Role::LeftToe],
        [Role::RightHip, Role::RightKnee, Role::RightAnkle, Role::RightToe],
    ]
    .map(|l| l.map(|r| s.role(r)))
}

/// The least height (cm) above its resting height that a swinging toe moving at
/// [`SWING_FULL_SPEED_CM_PER_S`] or faster keeps.
pub const SWING_CLEARANCE_CM: f64 = 2.5;

/// Below this horizontal speed a toe out of contact needs no clearance (the physical contact
/// labels' speed threshold: a foot this slow may be rolling on or off the floor).
pub const SWING_FREE_SPEED_CM_PER_S: f64 = 30.0;

/// From this horizontal speed on, a toe out of contact keeps the whole [`SWING_CLEARANCE_CM`].
pub const SWING_FULL_SPEED_CM_PER_S: f64 = 90.0;

/// How fast a swing's lift may grow with the time from the nearest contact frame (cm per
/// second): a foot leaving or reaching the floor is raised gradually, not popped up.
pub const SWING_LIFT_RATE_CM_PER_S: f64 = 45.0;

/// Swing clearance: out of its contact phases, a toe that moves fast along the floor is lifted
/// (the whole foot, through the leg's IK) to at least `toe_rest` (the height a planted toe rests
/// at, cm, floor at 0) plus a clearance that grows with its horizontal speed, from 0 at
/// [`SWING_FREE_SPEED_CM_PER_S`] to [`SWING_CLEARANCE_CM`] at [`SWING_FULL_SPEED_CM_PER_S`].
///
/// Why: a decoded swing often skims the floor with its toe at a few mm for up to a third of
/// the frames, where mocap lifts it within a frame or two. That is a drag a viewer sees and the
/// main source of Fv in locked outputs (docs/results.md): the locked contact phases themselves
/// hardly slide. The lift is spread over the neighbouring swing frames so that it starts and
/// ends smoothly, grows at most at [`SWING_LIFT_RATE_CM_PER_S`] from the nearest contact frame,
/// and never enters a contact phase.
pub fn clear_swing(clip: &mut Clip, contacts: &[[bool; 2]], toe_rest: f64) {
    let s = clip.skeleton.clone();
    let legs = leg_joints(&s);
    let frames = clip.frames().min(contacts.len());
    if frames < 3 {
        return;
    }
    let fps = clip.fps;
    let poses = clip.poses();
    let mut lifts = [vec![0f64; frames], vec![0f64; frames]];
    for (k, leg) in legs.iter().enumerate() {
        let toe: Vec<DVec3> = poses.iter().take(frames).map(|p| p.positions[leg[3]]).collect();
        let speed = |f: usize| {
            let (a, b) = (f.saturating_sub(1), (f + 1).min(frames - 1));
            let d = toe[b] - toe[a];
            (d.x * d.x + d.z * d.z).sqrt() * fps / (b - a) as f64
        };
        let need: Vec<f64> = (0..frames)
            .map(|f| {
                if contacts[f][k] {
                    return 0.0;
                }
                let ramp = ((speed(f) - SWING_FREE_SPEED_CM_PER_S)
                    / (SWING_FULL_SPEED_CM_PER_S - SWING_FREE_SPEED_CM_PER_S))
                    .clamp(0.0, 1.0);
                // smoothstep, so the clearance sets in without a kink
                let ramp = ramp * ramp * (3.0 - 2.0 * ramp);
                (toe_rest + SWING_CLEARANCE_CM * ramp - toe[f].y).max(0.0)
            })
            .collect();
        // spread each frame's need over its swing neighbours (a 5-frame triangle), so the
        // foot rises and sets down over a few frames
        let in_swing = |f: usize| !contacts[f][k];
        // frames to the nearest contact frame, by a pass each way
        let mut to_contact = vec![frames; frames];
        for f in 0..frames {
            if !in_swing(f) {
                to_contact[f] = 0;
            } else if f > 0 {
                to_contact[f] = to_contact[f - 1].saturating_add(1).min(frames);
            }
        }
        for f in (0..frames.saturating_sub(1)).rev() {
            to_contact[f] = to_contact[f].min(to_contact[f + 1] + 1);
        }
        for f in 0..frames {
            if !in_swing(f) {
                continue;
            }
            let (mut sum, mut weight) = (0.0, 0.0);
            for (d, w) in [(-2i64, 1.0), (-1, 2.0), (0, 3.0), (1, 2.0), (2, 1.0)] {
                let g = f as i64 + d;
                if g >= 0 && (g as usize) < frames {
                    sum += w * need[g as usize];
                    weight += w;
                }
            }
            // never below the frame's own need (the spread only adds), but no more than the
            // lift rate allows this close to a contact frame
            let most = SWING_LIFT_RATE_CM_PER_S / fps * to_contact[f] as f64;
            lifts[k][f] = (sum / weight).max(need[f]).min(most);
        }
    }
    for (k, leg) in legs.into_iter().enumerate() {
        for f in 0..frames {
            let lift = lifts[k][f];
            if lift > 1e-3 {
                let goal = poses[f].positions[leg[2]] + DVec3::Y * lift;
                reach(&s, &poses[f], &mut clip.rotations[f], leg, goal, None, None);
            }
        }
    }
}

/// `contacts[t][k]`: foot k (left, right) is down at frame t. The clip is in cm with the floor
/// at 0 (as `features::decode` returns it); `ground`: the toe height a planted foot rests at
/// (see [`resting_toe_height`]), None to leave heights as they are.
pub fn lock_feet(clip: &mut Clip, contacts: &[[bool; 2]], ground: Option<f64>) {
    let s = clip.skeleton.clone();
    let legs = leg_joints(&s);
    let frames = clip.frames().min(contacts.len());
    // the free poses, once: locking one leg leaves the other's joints where they were
    let poses = clip.poses();
    for (k, [hip, knee, ankle, toe]) in legs.into_iter().enumerate() {
        let free_ankle: Vec<DVec3> = poses.iter().map(|p| p.positions[ankle]).collect();
        let free_toe: Vec<DVec3> = poses.iter().map(|p| p.positions[toe]).collect();
        // every frame's ankle goal and, where pinned, toe goal: pinned in phases, blended
        // into and out of them
        let mut ankle_goal: Vec<Option<DVec3>> = vec![None; frames];
        let mut toe_goal: Vec<Option<DVec3>> = vec![None; frames];
        for phase in phases(&contacts[..frames], k) {
            let (start, end) = (phase.start, phase.end);
            // pinned where the free foot is halfway through the phase, so that the leg reaches
            // the pin from the body's place at either end of it
            let anchor = (start + end) / 2;
            // where the toe is with the ankle pinned and the foot's own free rotation
            let rolled_toe = |f: usize| free_ankle[anchor] + (free_toe[f] - free_ankle[f]);
            let lowest = phase.clone().map(|f| rolled_toe(f).y).fold(f64::INFINITY, f64::min);
            let down =
                phase.clone().find(|&f| rolled_toe(f).y <= lowest + TOE_DOWN_CM).unwrap_or(start);
            let lift = ground.map_or(0.0, |g| {
                (g - rolled_toe(down).y).clamp(-MAX_GROUNDING_CM, MAX_GROUNDING_CM)
            });
            let shift = DVec3::Y * lift;
            let ankle_pin = free_ankle[anchor] + shift;
            let toe_pin = rolled_toe(down) + shift;
            // into the phase: the free ankle blends onto the pin; frames another phase's
            // blend-out holds are left to it
            for (i, f) in (start.saturating_sub(BLEND_FRAMES)..start).enumerate() {
                if ankle_goal[f].is_none() {
                    let a = (i + 1) as f64 / (BLEND_FRAMES + 1) as f64;
                    ankle_goal[f] = Some(free_ankle[f].lerp(ankle_pin, a));
                }
            }
            for f in phase {
                // before the toe is down the foot rolls freely about the pinned ankle; once it
                // is, both stay; where the free foot then pitches toe-down (the heel lifting
                // for push-off) the toe stays pinned and the ankle rises with the foot's free
                // pitch, instead of the toe turning into the floor about a pinned ankle
                let heel_off = f > down && rolled_toe(f).y < toe_pin.y;
                ankle_goal[f] = Some(if heel_off {
                    toe_pin - (free_toe[f] - free_ankle[f])
                } else {
                    ankle_pin
                });
                toe_goal[f] = (f >= down).then_some(toe_pin);
            }
            let exit_ankle = ankle_goal[end - 1].unwrap_or(ankle_pin);
            for (i, f) in (end..(end + BLEND_FRAMES).min(frames)).enumerate() {
                let a = (i + 1) as f64 / (BLEND_FRAMES + 1) as f64;
                ankle_goal[f] = Some(exit_ankle.lerp(free_ankle[f], a));
                toe_goal[f] = Some(toe_pin.lerp(free_toe[f], a));
            }
        }
        // out of the phases, a decoded toe below the ground a planted toe rests at is lifted
        // to it (the foot kept as it is): a swinging foot does not pass through the floor
        if let Some(g) = ground {
            for f in 0..frames {
                if ankle_goal[f].is_none() && free_toe[f].y < g {
                    ankle_goal[f] = Some(free_ankle[f] + DVec3::Y * (g - free_toe[f].y));
                }
            }
        }
        for f in 0..frames {
            if let Some(goal) = ankle_goal[f] {
                reach(
                    &s,
                    &poses[f],
                    &mut clip.rotations[f],
                    [hip, knee, ankle, toe],
                    goal,
                    toe_goal[f],
                    None,
                );
            }
        }
    }
}

/// Two-bone IK on one frame's local rotations `l_rot`, whose global pose (of this leg and its
/// parents) is `pose`: turns the hip and knee joints so the ankle lands on `goal` (as far as the
/// leg reaches), keeping the knee in the leg's current bending plane, or with `bend` on that
/// side of the hip-to-goal line. The foot keeps its global rotation, or with `toe_goal` is
/// turned about the ankle (the shortest turn) so the toe points at it.
pub fn reach(
    s: &Skeleton,
    pose: &Pose,
    l_rot: &mut [DQuat],
    [hip, knee, ankle, toe]: [usize; 4],
    goal: DVec3,
    toe_goal: Option<DVec3>,
    bend: Option<DVec3>,
) {
    let (a, b, c) = (pose.positions[hip], pose.positions[knee], pose.positions[ankle]);
    let (l1, l2) = ((b - a).length(), (c - b).length());
    if l1 < 1e-6 || l2 < 1e-6 {
        return;
    }
    let to_goal = goal - a;
    let d = to_goal.length().clamp((l1 - l2).abs() + 1e-4, l1 + l2 - 1e-4);
    let u = to_goal.normalize_or(DVec3::NEG_Y);
    // bend direction: the current knee's offset across the hip-to-goal line
    let across_of = |v: DVec3| v - u * v.dot(u);
    let across =
        bend.map(across_of).filter(|v| v.length() > 1e-6).unwrap_or_else(|| across_of(b - a));
    let w = across.normalize_or((c - a).cross(DVec3::Y).cross(u).normalize_or(DVec3::Z));
    let cos = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let new_knee = a + l1 * (cos * u + (1.0 - cos * cos).sqrt() * w);
    let new_ankle = a + u * d;
    let g = |j: usize| pose.rotations[j];
    let parent_rot = |j: usize| s.parents[j].map_or(DQuat::IDENTITY, |p| pose.rotations[p]);
    let thigh = (DQuat::from_rotation_arc((b - a).normalize(), (new_knee - a).normalize())
        * g(hip))
    .normalize();
    // the shin after the thigh's turn, then turned onto the new ankle
    let turned_ankle = a + (thigh * g(hip).inverse()) * (c - a);
    let shin_now = (thigh * g(hip).inverse() * g(knee)).normalize();
    let shin = (DQuat::from_rotation_arc(
        (turned_ankle - new_knee).normalize(),
        (new_ankle - new_knee).normalize(),
    ) * shin_now)
        .normalize();
    // the foot: its own global rotation, or turned so the toe (which rides along rigidly)
    // points at its goal
    let foot_offset = pose.positions[toe] - c;
    let foot = match toe_goal {
        Some(target) if foot_offset.length() > 1e-6 && (target - new_ankle).length() > 1e-6 => {
            (DQuat::from_rotation_arc(foot_offset.normalize(), (target - new_ankle).normalize())
                * g(ankle))
            .normalize()
        }
        _ => g(ankle),
    };
    // local rotations: the knee's parent chain may hold joints between hip and knee (twist
    // bones); they are kept, so the knee's local rotation is taken against its actual parent
    let knee_parent_new = if s.parents[knee] == Some(hip) {
        thigh
    } else {
        (thigh * g(hip).inverse() * parent_rot(knee)).normalize()
    };
    let ankle_parent_new = if s.parents[ankle] == Some(knee) {
        shin
    } else {
        (shin * g(knee).inverse() * parent_rot(ankle)).normalize()
    };
    l_rot[hip] = (parent_rot(hip).inverse() * thigh).normalize();
    l_rot[knee] = (knee_parent_new.inverse() * shin).normalize();
    l_rot[ankle] = (ankle_parent_new.inverse() * foot).normalize();
}
