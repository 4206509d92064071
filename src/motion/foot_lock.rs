//! Foot locking: a post-process (not in the paper; Aberman et al.'s bracketed Table 5 figures use
//! one like it) that pins each foot's ankle where its contact phase began and bends the leg to
//! reach it with two-bone IK, keeping the knee in the leg's current bending plane and the foot's
//! global orientation. The blend back to the free pose takes `BLEND_FRAMES` after each phase so
//! nothing pops.
use glam::{DQuat, DVec3};

use super::clip::{fk, Clip};
use super::skeleton::Role;

pub const BLEND_FRAMES: usize = 3;

/// `contacts[t][k]`: foot k (left, right) is down at frame t. The clip is in cm with the floor
/// at 0 (as `features::decode` returns it).
pub fn lock_feet(clip: &mut Clip, contacts: &[[bool; 2]]) {
    let s = clip.skeleton.clone();
    let legs = [[Role::LeftHip, Role::LeftKnee, Role::LeftAnkle], [Role::RightHip, Role::RightKnee, Role::RightAnkle]].map(|l| l.map(|r| s.role(r)));
    let frames = clip.frames().min(contacts.len());
    for (k, [hip, knee, ankle]) in legs.into_iter().enumerate() {
        // the ankle target of every frame: locked in phases, blended out after them
        let free: Vec<DVec3> = (0..frames).map(|t| fk(&s, &clip.rotations[t], &clip.translations[t]).positions[ankle]).collect();
        let mut target: Vec<Option<DVec3>> = vec![None; frames];
        let mut t = 0;
        while t < frames {
            if !contacts[t][k] {
                t += 1;
                continue;
            }
            let lock = free[t];
            while t < frames && contacts[t][k] {
                target[t] = Some(lock);
                t += 1;
            }
            for (i, f) in (t..(t + BLEND_FRAMES).min(frames)).enumerate() {
                let a = (i + 1) as f64 / (BLEND_FRAMES + 1) as f64;
                target[f] = Some(lock.lerp(free[f], a));
            }
        }
        for (f, goal) in target.iter().enumerate() {
            if let Some(goal) = goal {
                reach(clip, f, hip, knee, ankle, *goal);
            }
        }
    }
}

/// Two-bone IK at frame `f`: turns the hip and knee joints so the ankle lands on `goal` (as far
/// as the leg reaches), keeping the ankle's global rotation.
fn reach(clip: &mut Clip, f: usize, hip: usize, knee: usize, ankle: usize, goal: DVec3) {
    let s = &clip.skeleton;
    let pose = fk(s, &clip.rotations[f], &clip.translations[f]);
    let (a, b, c) = (pose.positions[hip], pose.positions[knee], pose.positions[ankle]);
    let (l1, l2) = ((b - a).length(), (c - b).length());
    if l1 < 1e-6 || l2 < 1e-6 {
        return;
    }
    let to_goal = goal - a;
    let d = to_goal.length().clamp((l1 - l2).abs() + 1e-4, l1 + l2 - 1e-4);
    let u = to_goal.normalize_or(DVec3::NEG_Y);
    // bend direction: the current knee's offset across the hip-to-goal line
    let across = (b - a) - u * (b - a).dot(u);
    let w = across.normalize_or((c - a).cross(DVec3::Y).cross(u).normalize_or(DVec3::Z));
    let cos = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let new_knee = a + l1 * (cos * u + (1.0 - cos * cos).sqrt() * w);
    let new_ankle = a + u * d;
    let g = |j: usize| pose.rotations[j];
    let parent_rot = |j: usize| s.parents[j].map_or(DQuat::IDENTITY, |p| pose.rotations[p]);
    let thigh = (DQuat::from_rotation_arc((b - a).normalize(), (new_knee - a).normalize()) * g(hip)).normalize();
    // the shin after the thigh's turn, then turned onto the new ankle
    let turned_ankle = a + (thigh * g(hip).inverse()) * (c - a);
    let shin_now = (thigh * g(hip).inverse() * g(knee)).normalize();
    let shin = (DQuat::from_rotation_arc((turned_ankle - new_knee).normalize(), (new_ankle - new_knee).normalize()) * shin_now).normalize();
    // local rotations: the knee's parent chain may hold joints between hip and knee (twist
    // bones); they are kept, so the knee's local rotation is taken against its actual parent
    let knee_parent_new = if s.parents[knee] == Some(hip) { thigh } else { (thigh * g(hip).inverse() * parent_rot(knee)).normalize() };
    let ankle_parent_new = if s.parents[ankle] == Some(knee) { shin } else { (shin * g(knee).inverse() * parent_rot(ankle)).normalize() };
    clip.rotations[f][hip] = (parent_rot(hip).inverse() * thigh).normalize();
    clip.rotations[f][knee] = (knee_parent_new.inverse() * shin).normalize();
    clip.rotations[f][ankle] = (ankle_parent_new.inverse() * g(ankle)).normalize();
}
