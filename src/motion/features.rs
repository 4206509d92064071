//! The paper's motion representation (supplement §1.1, after Holden et al. 2016) and its inverse,
//! side by side so that a change to one is seen next to the other.
//!
//! Every frame is expressed in a forward-facing root frame: origin under the hips on the floor,
//! yaw from the across vector of hips and shoulders (Gaussian-smoothed over time). Per joint the
//! frame holds 12 numbers, in this order:
//!   p (3)  position in the root frame, cm
//!   v (3)  velocity: next frame's position minus this one's, in this frame's root frame, cm/frame
//!   r (6)  rotation as the first two columns of its matrix (Zhang et al. 2018): the local
//!          (parent-relative) rotation, except for the hips and their ancestors, whose rotation
//!          is global and expressed in the root frame.
//! The hip signal h = (root XZ velocity in the root frame, cm/frame; yaw rate, rad/frame).
//! All math runs in f64 and is stored as f32. Clips must be in cm at 30 fps with the floor at 0
//! (see [`prepare`]).
use glam::{DMat3, DQuat, DVec3};

use super::clip::{fk, Clip, Pose};
use super::skeleton::{Role, Skeleton};

pub const FEATURES_PER_JOINT: usize = 12;
pub const HIP_DIM: usize = 3;
/// Standard deviation, in frames, of the Gaussian that smooths the facing direction.
pub const FACING_SMOOTHING_FRAMES: f64 = 2.0;

/// Where the root frame starts, to put a reconstruction back in the world.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RootStart {
    pub position: [f64; 3],
    pub yaw: f64,
}

#[derive(Clone, Debug)]
pub struct Features {
    pub frames: usize,
    pub joints: usize,
    /// frames × 12·J
    pub motion: Vec<f32>,
    /// frames × 3
    pub hip: Vec<f32>,
    pub start: RootStart,
}

/// The frame rate the whole pipeline runs at (the paper's data, and Eq. 2's thresholds, are 30 fps).
pub const PIPELINE_FPS: f64 = 30.0;

/// Converts to cm, resamples to 30 fps and puts the floor at height 0. Returns the clip and its
/// global poses.
pub fn prepare(mut clip: Clip) -> (Clip, Vec<Pose>, super::clip::UnitReport, f64) {
    let units = clip.convert_to_cm();
    let mut clip = clip.resample(PIPELINE_FPS);
    let poses = clip.poses();
    let floor = clip.floor_height(&poses);
    let root = clip.skeleton.root();
    for f in &mut clip.translations {
        f[root].y -= floor;
    }
    let poses = clip.poses();
    (clip, poses, units, floor)
}

/// The hips and their ancestors: their rotations are stored in the root frame, not locally.
pub fn root_chain(s: &Skeleton) -> Vec<bool> {
    let mut chain = vec![false; s.len()];
    for j in std::iter::once(s.role(Role::Hips)).chain(s.above_hips()) {
        chain[j] = true;
    }
    chain
}

fn yaw_rotation(yaw: f64) -> DQuat {
    DQuat::from_rotation_y(yaw)
}

fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

fn to_6d(q: DQuat) -> [f64; 6] {
    let m = DMat3::from_quat(q);
    [m.x_axis.x, m.x_axis.y, m.x_axis.z, m.y_axis.x, m.y_axis.y, m.y_axis.z]
}

/// Gram-Schmidt from two (possibly unnormalised, non-orthogonal) columns back to a rotation.
pub fn from_6d(r: &[f32]) -> DQuat {
    let a = DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64).normalize_or(DVec3::X);
    let c1 = DVec3::new(r[3] as f64, r[4] as f64, r[5] as f64);
    let b = (c1 - a * a.dot(c1)).normalize_or(a.any_orthonormal_vector());
    DQuat::from_mat3(&DMat3::from_cols(a, b, a.cross(b))).normalize()
}

/// Facing yaw per frame: forward = across × up with across = (left − right) of hips and
/// shoulders, smoothed by a Gaussian over time.
pub fn facing_yaw(s: &Skeleton, poses: &[Pose]) -> Vec<f64> {
    let (lh, rh, ls, rs) = (
        s.role(Role::LeftHip),
        s.role(Role::RightHip),
        s.role(Role::LeftShoulder),
        s.role(Role::RightShoulder),
    );
    let forward: Vec<DVec3> = poses
        .iter()
        .map(|p| {
            let across = (p.positions[lh] - p.positions[rh]) + (p.positions[ls] - p.positions[rs]);
            let f = across.cross(DVec3::Y);
            DVec3::new(f.x, 0.0, f.z).normalize_or(DVec3::Z)
        })
        .collect();
    let radius = (3.0 * FACING_SMOOTHING_FRAMES).ceil() as isize;
    let n = forward.len() as isize;
    (0..n)
        .map(|t| {
            let mut acc = DVec3::ZERO;
            for k in -radius..=radius {
                let i = (t + k).clamp(0, n - 1) as usize;
                let w = (-(k * k) as f64
                    / (2.0 * FACING_SMOOTHING_FRAMES * FACING_SMOOTHING_FRAMES))
                    .exp();
                acc += forward[i] * w;
            }
            acc.x.atan2(acc.z)
        })
        .collect()
}

/// Clip (cm, 30 fps, floor at 0) → features.
pub fn encode(clip: &Clip, poses: &[Pose]) -> Features {
    let s = &clip.skeleton;
    let (t_len, j_len) = (poses.len(), s.len());
    let hips = s.role(Role::Hips);
    let chain = root_chain(s);
    let yaw = facing_yaw(s, poses);
    let root_pos: Vec<DVec3> =
        poses.iter().map(|p| DVec3::new(p.positions[hips].x, 0.0, p.positions[hips].z)).collect();
    let mut motion = vec![0f32; t_len * j_len * FEATURES_PER_JOINT];
    let mut hip = vec![0f32; t_len * HIP_DIM];
    for t in 0..t_len {
        let q_inv = yaw_rotation(yaw[t]).inverse();
        let next = (t + 1).min(t_len - 1);
        let prev_for_last = if t + 1 < t_len { t } else { t.saturating_sub(1) };
        for j in 0..j_len {
            let o = (t * j_len + j) * FEATURES_PER_JOINT;
            let p = q_inv * (poses[t].positions[j] - root_pos[t]);
            // the last frame has no successor: repeat the previous velocity
            let (a, b) = if t + 1 < t_len { (t, next) } else { (prev_for_last, t) };
            let v =
                yaw_rotation(yaw[a]).inverse() * (poses[b].positions[j] - poses[a].positions[j]);
            let r = if chain[j] { q_inv * poses[t].rotations[j] } else { clip.rotations[t][j] };
            let r6 = to_6d(r);
            let vals = [p.x, p.y, p.z, v.x, v.y, v.z, r6[0], r6[1], r6[2], r6[3], r6[4], r6[5]];
            for (k, x) in vals.iter().enumerate() {
                motion[o + k] = *x as f32;
            }
        }
        let (a, b) = if t + 1 < t_len { (t, t + 1) } else { (t.saturating_sub(1), t) };
        let d = yaw_rotation(yaw[a]).inverse() * (root_pos[b] - root_pos[a]);
        hip[t * HIP_DIM] = d.x as f32;
        hip[t * HIP_DIM + 1] = d.z as f32;
        hip[t * HIP_DIM + 2] = wrap_angle(yaw[b] - yaw[a]) as f32;
    }
    let start = RootStart { position: root_pos[0].to_array(), yaw: yaw[0] };
    Features { frames: t_len, joints: j_len, motion, hip, start }
}

/// The root trajectory integrated from h: positions and yaw per frame.
pub fn integrate_root(hip: &[f32], frames: usize, start: RootStart) -> (Vec<DVec3>, Vec<f64>) {
    let mut pos = vec![DVec3::from_array(start.position); frames];
    let mut yaw = vec![start.yaw; frames];
    for t in 0..frames.saturating_sub(1) {
        let h = &hip[t * HIP_DIM..(t + 1) * HIP_DIM];
        pos[t + 1] = pos[t] + yaw_rotation(yaw[t]) * DVec3::new(h[0] as f64, 0.0, h[1] as f64);
        yaw[t + 1] = yaw[t] + h[2] as f64;
    }
    (pos, yaw)
}

/// The supplement's three ways back from features to joint rotations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Reconstruction {
    /// FK from the rotations alone.
    Rotation,
    /// Positions with Eq. 1's bone-length correction, rotations re-aimed at them, then FK.
    Position,
    /// Positions integrated from velocities from the first frame, then as Position.
    Velocity,
}

fn feature(f: &Features, t: usize, j: usize) -> &[f32] {
    let o = (t * f.joints + j) * FEATURES_PER_JOINT;
    &f.motion[o..o + FEATURES_PER_JOINT]
}

fn v3(x: &[f32]) -> DVec3 {
    DVec3::new(x[0] as f64, x[1] as f64, x[2] as f64)
}

/// Features → a clip on `template`'s skeleton and layout (cm, 30 fps, floor at 0).
pub fn decode(f: &Features, template: &Clip, method: Reconstruction) -> Clip {
    let s = &template.skeleton;
    let chain = root_chain(s);
    let (root_pos, yaw) = integrate_root(&f.hip, f.frames, f.start);
    // global target positions, for the position- and velocity-based methods
    let targets: Option<Vec<Vec<DVec3>>> = match method {
        Reconstruction::Rotation => None,
        Reconstruction::Position => Some(
            (0..f.frames)
                .map(|t| {
                    (0..f.joints)
                        .map(|j| root_pos[t] + yaw_rotation(yaw[t]) * v3(&feature(f, t, j)[0..3]))
                        .collect()
                })
                .collect(),
        ),
        Reconstruction::Velocity => {
            let mut p: Vec<Vec<DVec3>> = Vec::with_capacity(f.frames);
            p.push(
                (0..f.joints)
                    .map(|j| root_pos[0] + yaw_rotation(yaw[0]) * v3(&feature(f, 0, j)[0..3]))
                    .collect(),
            );
            for t in 1..f.frames {
                let q = yaw_rotation(yaw[t - 1]);
                let row = (0..f.joints)
                    .map(|j| p[t - 1][j] + q * v3(&feature(f, t - 1, j)[3..6]))
                    .collect();
                p.push(row);
            }
            Some(p)
        }
    };
    let mut rotations = Vec::with_capacity(f.frames);
    let mut translations = Vec::with_capacity(f.frames);
    for t in 0..f.frames {
        let q = yaw_rotation(yaw[t]);
        let mut g_rot = vec![DQuat::IDENTITY; f.joints];
        let mut g_pos = vec![DVec3::ZERO; f.joints];
        let mut l_rot = vec![DQuat::IDENTITY; f.joints];
        let mut l_trans = s.offsets.clone();
        for j in 0..f.joints {
            let x = feature(f, t, j);
            if chain[j] {
                g_rot[j] = q * from_6d(&x[6..12]);
                g_pos[j] = match &targets {
                    Some(p) => p[t][j],
                    None => root_pos[t] + q * v3(&x[0..3]),
                };
                match s.parents[j] {
                    None => {
                        l_rot[j] = g_rot[j];
                        l_trans[j] = g_pos[j];
                    }
                    Some(p) => {
                        l_rot[j] = (g_rot[p].inverse() * g_rot[j]).normalize();
                        l_trans[j] = g_rot[p].inverse() * (g_pos[j] - g_pos[p]);
                    }
                }
            } else {
                let p = s.parents[j].expect("only the root has no parent, and it is in the chain");
                l_rot[j] = from_6d(&x[6..12]);
                g_pos[j] = g_pos[p] + g_rot[p] * l_trans[j];
                g_rot[j] = (g_rot[p] * l_rot[j]).normalize();
            }
        }
        if let Some(targets) = &targets {
            aim_at_positions(s, &chain, &targets[t], &mut l_rot, &mut g_rot, &mut g_pos, &l_trans);
        }
        rotations.push(l_rot);
        translations.push(l_trans);
    }
    Clip { rotations, translations, fps: PIPELINE_FPS, ..template.clone() }
}

/// Eq. 1 from root to leaves (p_i ← b_i·(p_i − p_j)/‖p_i − p_j‖ + p_j, on the corrected parent),
/// then each joint's rotation turned by the smallest rotation that points its bone to its first
/// child at the corrected child position. The predicted rotation supplies the twist.
fn aim_at_positions(
    s: &Skeleton,
    chain: &[bool],
    targets: &[DVec3],
    l_rot: &mut [DQuat],
    g_rot: &mut [DQuat],
    g_pos: &mut [DVec3],
    l_trans: &[DVec3],
) {
    let n = s.len();
    let mut corrected = targets.to_vec();
    for j in 0..n {
        if let (Some(p), false) = (s.parents[j], chain[j]) {
            let b = l_trans[j].length();
            let d = corrected[j] - corrected[p];
            corrected[j] = corrected[p] + d.normalize_or(DVec3::Y) * b;
        }
    }
    let first_child: Vec<Option<usize>> =
        (0..n).map(|j| s.children(j).find(|&c| l_trans[c].length() > 1e-6)).collect();
    for j in 0..n {
        if !chain[j] {
            let p = s.parents[j].expect("non-chain joints have parents");
            g_pos[j] = g_pos[p] + g_rot[p] * l_trans[j];
            g_rot[j] = (g_rot[p] * l_rot[j]).normalize();
        }
        if let Some(c) = first_child[j] {
            if chain[c] {
                continue;
            }
            let from = (g_rot[j] * l_trans[c]).normalize_or(DVec3::Y);
            let to = (corrected[c] - g_pos[j]).normalize_or(from);
            let turn = DQuat::from_rotation_arc(from, to);
            if !chain[j] {
                g_rot[j] = (turn * g_rot[j]).normalize();
                let parent_rot = s.parents[j].map_or(DQuat::IDENTITY, |p| g_rot[p]);
                l_rot[j] = (parent_rot.inverse() * g_rot[j]).normalize();
            }
        }
    }
}

/// Global positions of a reconstruction, for comparison with the source poses.
pub fn positions(clip: &Clip) -> Vec<Vec<DVec3>> {
    (0..clip.frames())
        .map(|t| fk(&clip.skeleton, &clip.rotations[t], &clip.translations[t]).positions)
        .collect()
}
