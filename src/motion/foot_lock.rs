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
use glam::{DMat3, DQuat, DVec3};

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

/// The height (cm, floor at 0) a clip's body stands on: the median over its frames of the
/// lower toe's height. A walk or a run always has a foot at or near the floor, so this reads
/// the floor under the feet without contact labels; None for a clip with no frames.
pub fn standing_toe_height(s: &Skeleton, poses: &[Pose]) -> Option<f64> {
    let [_, left_toe, _, right_toe] = foot_joints(s);
    let mut lower: Vec<f64> =
        poses.iter().map(|p| p.positions[left_toe].y.min(p.positions[right_toe].y)).collect();
    if lower.is_empty() {
        return None;
    }
    lower.sort_by(f64::total_cmp);
    Some(lower[lower.len() / 2])
}

/// The mean height (cm, floor at 0) of a clip's hips over its frames; 0 for none.
pub fn mean_hips_height(s: &Skeleton, poses: &[Pose]) -> f64 {
    let hips = s.role(Role::Hips);
    poses.iter().map(|p| p.positions[hips].y).sum::<f64>() / poses.len().max(1) as f64
}

/// The furthest [`raise_body`] is asked to move a body (cm): a larger gap between a decoded
/// body's feet and the floor is what the motion does (a jump), not a placement error.
pub const MAX_BODY_RAISE_CM: f64 = 10.0;

/// How far (cm) [`drive_feet`] lets the mean hips height of a driven body rise above its path
/// source's: the style's own share of the body's height (the generator lowered or raised the
/// hips of 15 held-out walks by up to 2.1 cm), while a body the generator stood 10 cm taller
/// than a crouching content (a boxer on the CMU rig, in a walk's style) still crouches.
pub const HIPS_HEIGHT_BAND_CM: f64 = 2.0;

/// Moves the whole body of `clip` (whose global poses are `poses`) up by `dy` cm (down where
/// negative), through the lowest joint from the hips up that has a Y position channel (the one
/// whose translation the file keeps), and `poses` with it; a clip with no such joint is left
/// as it is.
pub fn raise_body(clip: &mut Clip, poses: &mut [Pose], dy: f64) {
    use super::bvh::Channel;
    let s = &clip.skeleton;
    let mut carrier = Some(s.role(Role::Hips));
    while let Some(j) = carrier {
        if clip.layout.get(j).is_some_and(|l| l.channels.contains(&Channel::Yposition)) {
            break;
        }
        carrier = s.parents[j];
    }
    let Some(j) = carrier else { return };
    let parent = s.parents[j];
    // the carrier and every joint below it move by the same world offset; rotations stay
    let below: Vec<bool> = (0..s.len())
        .map(|mut k| loop {
            if k == j {
                break true;
            }
            match s.parents[k] {
                Some(p) => k = p,
                None => break false,
            }
        })
        .collect();
    for (f, pose) in poses.iter_mut().enumerate().take(clip.frames()) {
        let up = match parent {
            Some(p) => pose.rotations[p].inverse() * DVec3::Y * dy,
            None => DVec3::Y * dy,
        };
        clip.translations[f][j] += up;
        for (x, _) in pose.positions.iter_mut().zip(&below).filter(|(_, b)| **b) {
            x.y += dy;
        }
    }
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
pub const SWING_FULL_SPEED_CM_PER_S: f64 = 60.0;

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
                let goal =
                    if heel_off { toe_pin - (free_toe[f] - free_ankle[f]) } else { ankle_pin };
                // once the toe is down, a body that walks on out of the leg's reach lifts the
                // heel about the pinned toe rather than dragging the foot
                ankle_goal[f] = Some(if f >= down {
                    self::heel_off(&poses[f], [hip, knee, ankle, toe], goal, toe_pin)
                } else {
                    goal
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
///
/// The knee only turns about its own hinge axis, the normal of the plane of thigh and shin as
/// they stand, and everything else (aiming the leg, turning its plane towards `bend`) is the
/// hip's turn. A knee turned by shortest arcs picks up twist and sideways bend that no mocap
/// knee has: retargeted onto the Bandai skeleton, whose knees are hinges to 0.2°, such knees
/// were 3–5° off the hinge, tens of the data's standard deviations, and the manifold decoded
/// those clips with gliding feet (Fv 1.9 cm a frame against 0.27 for the clip itself).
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
    let (thigh_bone, shin_bone) = (b - a, c - b);
    let (l1, l2) = (thigh_bone.length(), shin_bone.length());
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
    // the knee: about its hinge, to the angle between thigh and shin that spans d; a knee
    // within HINGE_SHOWN_RAD of straight shows no reliable axis, and is bent across the bend
    // direction, towards w
    let hinge = thigh_bone
        .cross(shin_bone)
        .try_normalize()
        .filter(|_| thigh_bone.cross(shin_bone).length() > HINGE_SHOWN_RAD.sin() * l1 * l2)
        .or_else(|| w.cross(shin_bone).try_normalize())
        .unwrap_or(DVec3::X);
    let bend_now = thigh_bone.angle_between(shin_bone);
    let bend_wanted = ((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0).acos();
    let knee_turn = DQuat::from_axis_angle(hinge, bend_wanted - bend_now);
    let bent_ankle = b + knee_turn * shin_bone;
    // the hip: the bent leg's (ankle, knee) pair onto the goal's, the knee on the w side
    let cos = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let new_knee = a + l1 * (cos * u + (1.0 - cos * cos).sqrt() * w);
    let new_ankle = a + u * d;
    let leg_turn = match (frame(bent_ankle - a, b - a), frame(new_ankle - a, new_knee - a)) {
        (Some(from), Some(to)) => DQuat::from_mat3(&(to * from.transpose())),
        _ => DQuat::from_rotation_arc(
            (bent_ankle - a).normalize_or(u),
            (new_ankle - a).normalize_or(u),
        ),
    }
    .normalize();
    let g = |j: usize| pose.rotations[j];
    let parent_rot = |j: usize| s.parents[j].map_or(DQuat::IDENTITY, |p| pose.rotations[p]);
    let thigh = (leg_turn * g(hip)).normalize();
    let shin = (leg_turn * knee_turn * g(knee)).normalize();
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

/// The bend (radians) from which a knee or elbow shows its hinge axis (the normal of its two
/// bones): below it, a little noise in a straight limb would turn the axis anywhere.
pub const HINGE_SHOWN_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// An orthonormal frame whose first axis is `a` and whose second lies in the plane of `a`, `b`.
pub fn frame(a: DVec3, b: DVec3) -> Option<DMat3> {
    let e1 = a.try_normalize()?;
    let e2 = (b - e1 * e1.dot(b)).try_normalize()?;
    Some(DMat3::from_cols(e1, e2, e1.cross(e2)))
}

/// Samples of a swing profile over its normalised time, both ends included.
pub const SWING_SAMPLES: usize = 17;

/// How one joint (an ankle or a toe) moves through a swing, over the swing's normalised time
/// u ∈ [0, 1] from the last frame of one contact phase to the first of the next, at
/// [`SWING_SAMPLES`] even steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingProfile {
    /// The share of the way (along the horizontal line from the swing's start to its end)
    /// the joint has come: 0 at the start, 1 at the end.
    pub progress: [f64; SWING_SAMPLES],
    /// Its height above the straight line between its heights at the two ends (cm).
    pub rise_cm: [f64; SWING_SAMPLES],
}

impl SwingProfile {
    /// A swing with no clip to measure: a smoothstep along the way and a half-sine rise.
    fn plain(rise_cm: f64) -> SwingProfile {
        let u = |i: usize| i as f64 / (SWING_SAMPLES - 1) as f64;
        SwingProfile {
            progress: std::array::from_fn(|i| u(i) * u(i) * (3.0 - 2.0 * u(i))),
            rise_cm: std::array::from_fn(|i| rise_cm * (std::f64::consts::PI * u(i)).sin()),
        }
    }

    /// (progress, rise) at normalised time `u`, between the samples linearly.
    fn at(&self, u: f64) -> (f64, f64) {
        let x = u.clamp(0.0, 1.0) * (SWING_SAMPLES - 1) as f64;
        let i = (x as usize).min(SWING_SAMPLES - 2);
        let t = x - i as f64;
        let lerp = |a: &[f64; SWING_SAMPLES]| a[i] + (a[i + 1] - a[i]) * t;
        (lerp(&self.progress), lerp(&self.rise_cm))
    }
}

/// Where a clip's feet stand relative to its body at mid-stance, and how they swing: what
/// [`drive_feet`] places and moves a foot by. Measured on a clip by its contact labels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StanceGeometry {
    /// Per foot (left, right), the ankle's and the toe's mean place at the middle of the
    /// clip's contact phases: x across the body (towards the left hip), y the height above
    /// the floor, z along the body's heading; x and z from the hips.
    pub mid_stance: [[DVec3; 2]; 2],
    /// Per foot, the ankle's and the toe's mean swing profile over the clip's swings (the
    /// heel rising first and the toe last, as the clip's own gait does).
    pub swing: [[SwingProfile; 2]; 2],
    /// The clip's [`standing_toe_height`] (cm): how high its body stands over its feet.
    pub standing_toe_cm: f64,
}

/// The body's horizontal frame at a pose: across (from the right hip to the left) and ahead.
fn body_frame(s: &Skeleton, pose: &Pose) -> (DVec3, DVec3) {
    let across = pose.positions[s.role(Role::LeftHip)] - pose.positions[s.role(Role::RightHip)];
    let across = DVec3::new(across.x, 0.0, across.z).normalize_or(DVec3::X);
    (across, across.cross(DVec3::Y))
}

impl StanceGeometry {
    /// The geometry of `poses` (cm, 30 fps, floor at 0); None where a foot has no contact
    /// phase to measure.
    pub fn of(s: &Skeleton, poses: &[Pose]) -> Option<StanceGeometry> {
        let contacts = foot_contacts(s, poses);
        let hips = s.role(Role::Hips);
        let legs = leg_joints(s);
        let mut mid_stance = [[DVec3::ZERO; 2]; 2];
        let plain = SwingProfile::plain(DEFAULT_SWING_LIFT * s.leg_length());
        let mut swing = [[plain; 2]; 2];
        for (k, leg) in legs.iter().enumerate() {
            let ph = phases(&contacts, k);
            if ph.is_empty() {
                return None;
            }
            for (slot, joint) in [(0, leg[2]), (1, leg[3])] {
                let mut sum = DVec3::ZERO;
                for p in &ph {
                    let pose = &poses[(p.start + p.end - 1) / 2];
                    let (across, ahead) = body_frame(s, pose);
                    let d = pose.positions[joint] - pose.positions[hips];
                    sum += DVec3::new(d.dot(across), pose.positions[joint].y, d.dot(ahead));
                }
                mid_stance[k][slot] = sum / ph.len() as f64;
                // the swings between two phases that travel (a step, not a shuffle in place),
                // each resampled to the profile's samples, then averaged
                let profiles: Vec<SwingProfile> = ph
                    .windows(2)
                    .filter_map(|w| {
                        let (from, to) = (w[0].end - 1, w[1].start);
                        let (a, b) = (poses[from].positions[joint], poses[to].positions[joint]);
                        let way = DVec3::new(b.x - a.x, 0.0, b.z - a.z);
                        if way.length() < MIN_STEP_CM {
                            return None;
                        }
                        let at = |u: f64| {
                            let x = from as f64 + u * (to - from) as f64;
                            let (i, t) = (x.floor() as usize, x - x.floor());
                            let j = (i + 1).min(to);
                            poses[i].positions[joint].lerp(poses[j].positions[joint], t)
                        };
                        let mut profile = SwingProfile {
                            progress: [0.0; SWING_SAMPLES],
                            rise_cm: [0.0; SWING_SAMPLES],
                        };
                        for i in 0..SWING_SAMPLES {
                            let u = i as f64 / (SWING_SAMPLES - 1) as f64;
                            let p = at(u);
                            let progress = (p - a).dot(way) / way.length_squared();
                            profile.progress[i] = progress;
                            profile.rise_cm[i] = p.y - (a.y + (b.y - a.y) * u);
                        }
                        Some(profile)
                    })
                    .collect();
                if !profiles.is_empty() {
                    let n = profiles.len() as f64;
                    swing[k][slot] = SwingProfile {
                        progress: std::array::from_fn(|i| {
                            profiles.iter().map(|p| p.progress[i]).sum::<f64>() / n
                        }),
                        rise_cm: std::array::from_fn(|i| {
                            profiles.iter().map(|p| p.rise_cm[i]).sum::<f64>() / n
                        }),
                    };
                }
            }
        }
        let standing_toe_cm = standing_toe_height(s, poses)?;
        Some(StanceGeometry { mid_stance, swing, standing_toe_cm })
    }

    /// Foot k's ankle and toe at mid-stance under the body at `pose`.
    fn pins(&self, s: &Skeleton, pose: &Pose, k: usize) -> [DVec3; 2] {
        place_under(s, pose, self.mid_stance[k])
    }
}

/// Ankle and toe places given relative to the body (x across, y height, z ahead; x and z from
/// the hips) put under the body at `pose`.
fn place_under(s: &Skeleton, pose: &Pose, relative: [DVec3; 2]) -> [DVec3; 2] {
    let (across, ahead) = body_frame(s, pose);
    let hips = pose.positions[s.role(Role::Hips)];
    relative.map(|o| DVec3::new(hips.x, 0.0, hips.z) + across * o.x + ahead * o.z + DVec3::Y * o.y)
}

/// Foot k's ankle and toe at `pose` relative to its body, as [`place_under`] reads them.
fn relative_to_body(s: &Skeleton, pose: &Pose, leg: [usize; 4]) -> [DVec3; 2] {
    let (across, ahead) = body_frame(s, pose);
    let hips = pose.positions[s.role(Role::Hips)];
    [leg[2], leg[3]].map(|j| {
        let d = pose.positions[j] - hips;
        DVec3::new(d.dot(across), pose.positions[j].y, d.dot(ahead))
    })
}

/// Where [`drive_feet`] stands a foot in a contact phase.
#[derive(Clone, Copy)]
pub enum Stands<'a> {
    /// The geometry's mean mid-stance place, under the body: for a timeline from another clip,
    /// whose phases do not line up with any of the content's.
    Mean,
    /// Where the foot of these poses (the same skeleton, frame for frame with the clip driven)
    /// stands relative to its body at the same frame: for the clip's own timeline, so that a
    /// wide stance stays wide and a narrow one narrow.
    Of(&'a [Pose]),
}

/// A swing's rise where a clip has no swing to measure it by, in leg lengths.
pub const DEFAULT_SWING_LIFT: f64 = 0.12;

/// A clip's swing that moves its foot less than this (cm) is a shuffle in place, and does
/// not set the swing profile.
pub const MIN_STEP_CM: f64 = 10.0;

/// The least rise of a driven swing's ankle or toe away from its ends (cm): enough that the
/// contact labels (6 cm, 30 cm/s) see the foot leave the floor however short the step.
pub const MIN_SWING_LIFT_CM: f64 = 3.0;

/// How fast a driven swing's ankle and toe at least rise from the floor and come down to it
/// (cm/s): half again the contact labels' 30 cm/s, so that the frames next to a phase read as
/// moving.
pub const SWING_LEAVE_CM_PER_S: f64 = 45.0;

/// Contact control's feet: each foot stands exactly through the contact phases of `contacts`
/// and swings between them, whatever the decoded foot was doing. In a phase the ankle and toe
/// stand where `geometry` puts a foot at mid-stance under the body at the phase's middle
/// frame (or later, where the leg could not reach that stand as the phase begins), the heel
/// lifting about the toe where the body walks on out of the leg's reach; between two phases they travel from one stand to the next (a smoothstep, so they
/// leave and land at rest) and rise by the geometry's swing heights on a half sine. Before the
/// first phase and after the last, the foot travels from and to its decoded place. Two-bone IK
/// bends each leg to its foot. First the whole body is raised or lowered (at most
/// [`MAX_BODY_RAISE_CM`]) so that it stands over its feet as the clip the geometry was measured
/// on does ([`standing_toe_height`]): a decoded body whose feet sink into the floor (by about
/// 2 cm on the CMU rig after the retarget back) would otherwise have its feet lifted onto the
/// floor by bending its knees, and stand lower than the network made it. With
/// `hips_height_cm` (the path source's mean hips height), a body whose mean hips stand higher
/// than [`HIPS_HEIGHT_BAND_CM`] above it is lowered to that, the knees bending to keep the
/// stands: a crouching path source gives a crouch whatever the style. A body lower than its
/// path source is not raised beyond its stand: its legs could not reach the floor.
///
/// Why not [`lock_feet`] through the contact clip's timeline: a lock holds the decoded foot
/// where the timeline says it is down, but where the decoded foot is planted through the
/// timeline's swing it stays planted, and where it swings through the timeline's stance it is
/// dragged to the pin: the output's contact changes missed the timeline's (P/R 0.42 / 0.60 on
/// six held-out Bandai pairs). A foot moved by the timeline itself changes contact exactly
/// where the timeline does.
pub fn drive_feet(
    clip: &mut Clip,
    contacts: &[[bool; 2]],
    geometry: &StanceGeometry,
    stands: Stands,
    hips_height_cm: Option<f64>,
) {
    let s = clip.skeleton.clone();
    let frames = clip.frames().min(contacts.len());
    if frames == 0 {
        return;
    }
    let mut poses = clip.poses();
    if let Some(own) = standing_toe_height(&s, &poses) {
        let stand = (geometry.standing_toe_cm - own).clamp(-MAX_BODY_RAISE_CM, MAX_BODY_RAISE_CM);
        let mean = mean_hips_height(&s, &poses);
        // lowered into the band, never raised into it: a lower body still reaches its stands
        // by bending the knees, a higher one would stand on tiptoe or hang its feet
        let raised = match hips_height_cm {
            Some(h) => (mean + stand).min(h + HIPS_HEIGHT_BAND_CM),
            None => mean + stand,
        };
        raise_body(clip, &mut poses, raised - mean);
    }
    let poses = poses;
    for (k, leg) in leg_joints(&s).into_iter().enumerate() {
        let ph = phases(&contacts[..frames], k);
        if ph.is_empty() {
            continue;
        }
        // each phase's stand: under the body at its middle frame, or at the first later frame
        // whose stand the leg reaches at the phase's first frame (a long stance on a fast
        // body would otherwise land out of reach; its end lifts the heel, `heel_off`)
        let length = |f: usize| {
            (poses[f].positions[leg[1]] - poses[f].positions[leg[0]]).length()
                + (poses[f].positions[leg[2]] - poses[f].positions[leg[1]]).length()
        };
        let pins: Vec<[DVec3; 2]> = ph
            .iter()
            .map(|p| {
                let at = |m: usize| match stands {
                    Stands::Of(reference) if m < reference.len() => {
                        place_under(&s, &poses[m], relative_to_body(&s, &reference[m], leg))
                    }
                    _ => geometry.pins(&s, &poses[m], k),
                };
                let reached = |m: usize| {
                    (at(m)[0] - poses[p.start].positions[leg[0]]).length()
                        <= 0.999 * length(p.start)
                };
                let middle = (p.start + p.end - 1) / 2;
                at((middle..p.end).find(|&m| reached(m)).unwrap_or(middle))
            })
            .collect();
        let free = |f: usize| [poses[f].positions[leg[2]], poses[f].positions[leg[3]]];
        // a decoded foot that the raise put below the floor rises to the stand's height
        let not_below = |free: [DVec3; 2], stand: [DVec3; 2]| {
            [0, 1].map(|j| DVec3 { y: free[j].y.max(stand[j].y), ..free[j] })
        };
        let swing = &geometry.swing[k];
        // from `a` (at frame `from`) to `b` (at frame `to`), by the geometry's profile: frame
        // `from` is still at `a`, so the foot's first moving frame is the one after a phase's
        // last. The rise is at least a ramp from either end at SWING_LEAVE_CM_PER_S, so that
        // the foot visibly leaves the floor in the swing's first frame and reaches it only in
        // the next phase's, however slowly the profile starts. The ramp climbs to the
        // profile's own peak (at least MIN_SWING_LIFT_CM): stopped at 3 cm below a profile
        // that was still rising slowly, a toe held its height for a frame while it barely
        // moved ahead, the contact labels read that frame as a stand and filled the frames
        // before it, and the stance ran up to 3 frames past the timeline's (a contact-control
        // foot 0.055 past its clip's stance on a held-out Bandai walk; 0.004 climbing on)
        let ramp = SWING_LEAVE_CM_PER_S / clip.fps;
        let peak = swing.map(|j| j.rise_cm.iter().copied().fold(MIN_SWING_LIFT_CM, f64::max));
        let travel = |a: [DVec3; 2], b: [DVec3; 2], from: usize, to: usize, f: usize| {
            let u = ((f - from) as f64 / (to - from).max(1) as f64).clamp(0.0, 1.0);
            let leaving = ramp * (f - from).min(to.saturating_sub(f)) as f64;
            [0, 1].map(|j| {
                let floor_rise = leaving.min(peak[j]);
                let (progress, rise) = swing[j].at(u);
                let flat = a[j].lerp(b[j], progress);
                DVec3::new(flat.x, a[j].y + (b[j].y - a[j].y) * u + rise.max(floor_rise), flat.z)
            })
        };
        // the standing frames first (the heel lifted where the leg cannot reach the stand),
        // so that a swing leaves from the pose the foot really has at the phase's last frame
        let mut goals: Vec<Option<[DVec3; 2]>> = vec![None; frames];
        for (p, pin) in ph.iter().zip(&pins) {
            for f in p.clone() {
                goals[f] = Some([heel_off(&poses[f], leg, pin[0], pin[1]), pin[1]]);
            }
        }
        let stand = |g: &[Option<[DVec3; 2]>], f: usize| g[f].expect("a standing frame");
        // a swinging foot keeps the toe at its height: the foot turned so that the toe, a
        // foot's length from the ankle, is at that height, towards the toe's place
        let toe_at_height = |f: usize, [ankle, toe]: [DVec3; 2]| {
            let length = (poses[f].positions[leg[3]] - poses[f].positions[leg[2]]).length();
            let rise = (toe.y - ankle.y).clamp(-length, length);
            let ahead = DVec3::new(toe.x - ankle.x, 0.0, toe.z - ankle.z);
            let toe = ahead.try_normalize().map_or(toe, |ahead| {
                ankle + ahead * (length * length - rise * rise).sqrt() + DVec3::Y * rise
            });
            [ankle, toe]
        };
        for f in 0..frames {
            if goals[f].is_some() {
                continue;
            }
            let next = ph.iter().position(|p| f < p.end).unwrap_or(ph.len());
            let swing = if next == 0 {
                let to = stand(&goals, ph[0].start);
                travel(not_below(free(0), to), to, 0, ph[0].start, f)
            } else if next == ph.len() {
                let last = ph[ph.len() - 1].end;
                let from = stand(&goals, last - 1);
                travel(from, not_below(free(frames - 1), from), last, frames - 1, f)
            } else {
                let (from, to) = (ph[next - 1].end, ph[next].start);
                travel(stand(&goals, from - 1), stand(&goals, to), from, to, f)
            };
            goals[f] = Some(toe_at_height(f, swing));
        }
        for (f, goal) in goals.into_iter().enumerate() {
            let [ankle, toe] = goal.expect("every frame has a goal");
            reach(&s, &poses[f], &mut clip.rotations[f], leg, ankle, Some(toe), None);
        }
    }
}

/// The greatest heel lift [`heel_off`] turns a foot by (radians; 70°).
pub const MAX_HEEL_OFF: f64 = 70.0 * std::f64::consts::PI / 180.0;

/// A standing foot's ankle goal that the leg can reach: `ankle` where the hip reaches it,
/// otherwise the ankle turned up about the planted `toe` (the heel lifting, as a push-off
/// does) by the least angle, in 2° steps up to [`MAX_HEEL_OFF`], that brings it within the
/// leg's length, or the nearest the turn gets it. A body that has walked on past its planted
/// foot so keeps the toe down instead of dragging the whole foot.
fn heel_off(
    pose: &Pose,
    [hip, knee, ankle_joint, _]: [usize; 4],
    ankle: DVec3,
    toe: DVec3,
) -> DVec3 {
    let at = pose.positions[hip];
    let length = (pose.positions[knee] - at).length()
        + (pose.positions[ankle_joint] - pose.positions[knee]).length();
    let reach_of = |a: DVec3| (a - at).length();
    if reach_of(ankle) <= length * 0.999 {
        return ankle;
    }
    let heel = ankle - toe;
    let axis = DVec3::new(heel.x, 0.0, heel.z).cross(DVec3::Y).normalize_or_zero();
    if axis == DVec3::ZERO {
        return ankle;
    }
    let (mut best, mut best_reach) = (ankle, reach_of(ankle));
    let steps = (MAX_HEEL_OFF / 2f64.to_radians()).round() as usize;
    for i in 1..=steps {
        let turned =
            toe + DQuat::from_axis_angle(axis, i as f64 * MAX_HEEL_OFF / steps as f64) * heel;
        let r = reach_of(turned);
        if r < best_reach {
            (best, best_reach) = (turned, r);
        }
        if r <= length * 0.999 {
            break;
        }
    }
    best
}

/// Each ankle's ground level (its 5th-percentile height, `contact::ground_level`), left and
/// right, of poses in cm with the floor at 0.
pub fn ankle_ground_levels(s: &Skeleton, poses: &[Pose]) -> [f64; 2] {
    [Role::LeftAnkle, Role::RightAnkle].map(|r| super::contact::ground_level(poses, s.role(r)))
}

/// Moves each foot of `clip` (cm, floor at 0) by a constant height, the left up by `shift` and
/// the right down by it, through two-bone IK on every frame (the foot's pitch kept); where a
/// leg cannot reach, it straightens towards the goal.
pub fn shift_feet_apart(clip: &mut Clip, shift: f64) {
    let s = clip.skeleton.clone();
    let legs = [
        ([Role::LeftHip, Role::LeftKnee, Role::LeftAnkle, Role::LeftToe], shift),
        ([Role::RightHip, Role::RightKnee, Role::RightAnkle, Role::RightToe], -shift),
    ];
    for f in 0..clip.frames() {
        // one pose serves both legs: each leg's IK turns only its own joints
        let pose = super::clip::fk(&s, &clip.rotations[f], &clip.translations[f]);
        for (leg, dy) in legs {
            let joints = leg.map(|r| s.role(r));
            let up = DVec3::Y * dy;
            let (ankle, toe) = (pose.positions[joints[2]], pose.positions[joints[3]]);
            reach(&s, &pose, &mut clip.rotations[f], joints, ankle + up, Some(toe + up), None);
        }
    }
}

/// A difference between two clips' left-minus-right ankle ground levels below this (cm) is left
/// alone by [`level_feet_like`]: a symmetric rig's feet read 0.0–0.2 cm apart.
pub const FEET_LEVEL_TOLERANCE_CM: f64 = 0.5;

/// Legs differing by less than this share of their mean length count as equal in
/// [`level_feet_like`].
pub const UNEQUAL_LEGS: f64 = 0.005;

/// On a skeleton whose legs differ in length by [`UNEQUAL_LEGS`] or more, sets the two feet of
/// `clip` (cm, floor at 0) at the heights relative to each other that
/// `content` (the same skeleton, same units) holds its own at, the mean of the two kept:
/// [`shift_feet_apart`] by half the difference of their left-minus-right ankle ground levels.
/// Returns the shift (cm, left up), 0 where the difference is within [`FEET_LEVEL_TOLERANCE_CM`]
/// or the legs are equal.
///
/// Why only there: an ankle's ground level also moves with the foot's pitch at stance, which is
/// style (Bandai's elderly outputs stand 0.5 cm higher on one ankle than the content), and only
/// unequal legs give retargeting a floor offset to leave. Why at all: on a rig whose legs differ in length (CMU's right leg is 2% longer), retargeting scales
/// each ankle from its hip by its own leg's ratio, so that the way back is exact. A content
/// standing level on both feet then reaches the model's skeleton with one foot 1 cm up and the
/// other 1 cm down, and the network, which has only seen level feet, decodes them level; on the
/// way back the longer leg's foot lands 1 cm below the content's floor and the shorter one 1 cm
/// above it, through every frame (measured: ankles 2.0 cm apart against the content's 0.0).
pub fn level_feet_like(clip: &mut Clip, content: &[Pose]) -> f64 {
    let s = &clip.skeleton;
    let leg = |hip: Role, ankle: Role| s.path_length(s.role(hip), s.role(ankle));
    let (left, right) =
        (leg(Role::LeftHip, Role::LeftAnkle), leg(Role::RightHip, Role::RightAnkle));
    if (left - right).abs() < UNEQUAL_LEGS * 0.5 * (left + right) {
        return 0.0;
    }
    let [cl, cr] = ankle_ground_levels(s, content);
    let [ol, or] = ankle_ground_levels(s, &clip.poses());
    let shift = ((cl - cr) - (ol - or)) / 2.0;
    if !shift.is_finite() || 2.0 * shift.abs() < FEET_LEVEL_TOLERANCE_CM {
        return 0.0;
    }
    shift_feet_apart(clip, shift);
    shift
}
