//! A motion clip: a skeleton with local rotations and translations per frame. FK, unit
//! detection, floor estimation and resampling live here.
use std::path::Path;

use glam::{DQuat, DVec3};
use serde::Serialize;

use super::bvh::{Bvh, BvhJoint};
use super::skeleton::{Role, RoleMapping, Skeleton};
use crate::error::{Error, Result};

#[derive(Clone, Debug)]
pub struct Clip {
    pub skeleton: Skeleton,
    pub fps: f64,
    /// [frame][joint] local rotation relative to the parent.
    pub rotations: Vec<Vec<DQuat>>,
    /// [frame][joint] local translation from the parent (the offset, or the position channels).
    pub translations: Vec<Vec<DVec3>>,
    /// The BVH joints (channel layouts), so that a clip is written back in its own layout.
    pub layout: Vec<BvhJoint>,
    /// Centimetres per unit of the source file (1 once converted).
    pub units_to_cm: f64,
}

/// Global joint positions and rotations of one frame.
#[derive(Clone, Debug)]
pub struct Pose {
    pub positions: Vec<DVec3>,
    pub rotations: Vec<DQuat>,
}

#[derive(Clone, Debug, Serialize)]
pub struct UnitReport {
    /// "cm", "m", "mm", "inch", "dm" or "unknown (scaled to 180 cm)"
    pub unit: String,
    /// The factor applied to reach centimetres.
    pub scale: f64,
    /// Bone path length toe → hips → head, in the file's units.
    pub height_in_file_units: f64,
}

impl Clip {
    pub fn from_bvh(bvh: &Bvh, mapping: Option<&RoleMapping>, source: &str) -> Result<Clip> {
        if bvh.values.is_empty() {
            return Err(Error::Invalid(format!("{source}: the clip has no frames")));
        }
        let skeleton = Skeleton::new(
            bvh.joints.iter().map(|j| j.name.clone()).collect(),
            bvh.joints.iter().map(|j| j.parent).collect(),
            bvh.joints.iter().map(|j| j.offset).collect(),
            bvh.joints.iter().map(|j| j.end_site).collect(),
            mapping,
            source,
        )?;
        let mut rotations = Vec::with_capacity(bvh.values.len());
        let mut translations = Vec::with_capacity(bvh.values.len());
        for f in 0..bvh.values.len() {
            let (r, t) = bvh.decode_frame(f);
            rotations.push(r);
            translations
                .push(t.iter().zip(&skeleton.offsets).map(|(t, o)| t.unwrap_or(*o)).collect());
        }
        Ok(Clip {
            skeleton,
            fps: 1.0 / bvh.frame_time,
            rotations,
            translations,
            layout: bvh.joints.clone(),
            units_to_cm: 1.0,
        })
    }

    pub fn read(path: &Path, mapping: Option<&RoleMapping>) -> Result<Clip> {
        let bvh = Bvh::read(path)?;
        Clip::from_bvh(&bvh, mapping, &path.display().to_string())
    }

    pub fn frames(&self) -> usize {
        self.rotations.len()
    }

    /// Forward kinematics with glam quaternions.
    pub fn pose(&self, f: usize) -> Pose {
        fk(&self.skeleton, &self.rotations[f], &self.translations[f])
    }

    pub fn poses(&self) -> Vec<Pose> {
        (0..self.frames()).map(|f| self.pose(f)).collect()
    }

    /// Writes the clip in its own channel layout.
    pub fn to_bvh(&self) -> Bvh {
        let mut joints = self.layout.clone();
        for (j, joint) in joints.iter_mut().enumerate() {
            joint.offset = self.skeleton.offsets[j];
            joint.end_site = self.skeleton.end_sites[j];
        }
        let values = (0..self.frames())
            .map(|f| Bvh::encode_frame(&joints, &self.rotations[f], &self.translations[f]))
            .collect();
        Bvh { joints, frame_time: 1.0 / self.fps, values }
    }

    /// Detects the unit from the skeleton's height and scales to centimetres. The height is the
    /// length of the bone path from a toe up through the hips to the head, which does not depend
    /// on the rest pose (Bandai's rest pose lies along X, CMU's stands in a T).
    pub fn convert_to_cm(&mut self) -> UnitReport {
        let height = self
            .skeleton
            .path_length(self.skeleton.role(Role::LeftToe), self.skeleton.role(Role::Head));
        // a human's toe-to-head bone path is 130-260 cm, whatever rig it is on
        let (unit, scale) = [
            ("cm", 1.0),
            ("m", 100.0),
            ("mm", 0.1),
            ("inch", 2.54),
            ("CMU ASF unit (1/0.45 inch)", 2.54 / 0.45),
            ("dm", 10.0),
        ]
        .into_iter()
        .find(|(_, k)| (130.0..=260.0).contains(&(height * k)))
        .map(|(u, k)| (u.to_string(), k))
        .unwrap_or_else(|| {
            (
                "unknown (scaled to 180 cm)".to_string(),
                if height > 0.0 { 180.0 / height } else { 1.0 },
            )
        });
        self.scale(scale);
        UnitReport { unit, scale, height_in_file_units: height }
    }

    /// Frame `frame` alone, as a one-frame clip (a reference pose), or None past the end.
    pub fn single_frame(&self, frame: usize) -> Option<Clip> {
        Some(Clip {
            rotations: vec![self.rotations.get(frame)?.clone()],
            translations: vec![self.translations.get(frame)?.clone()],
            ..self.clone()
        })
    }

    /// A clip in cm with the floor at 0 put back at a file's floor (cm) and units, the inverse
    /// of what `features::prepare` did to that file.
    pub fn to_file_units(&mut self, floor_cm: f64, units_to_cm: f64) {
        let root = self.skeleton.root();
        for f in &mut self.translations {
            f[root].y += floor_cm;
        }
        self.scale(1.0 / units_to_cm);
    }

    pub fn scale(&mut self, k: f64) {
        for o in &mut self.skeleton.offsets {
            *o *= k;
        }
        for e in self.skeleton.end_sites.iter_mut().flatten() {
            *e *= k;
        }
        for f in &mut self.translations {
            for t in f.iter_mut() {
                *t *= k;
            }
        }
        self.units_to_cm *= k;
    }

    /// The floor height: a low percentile over frames of the lowest foot joint, robust to a few
    /// frames of noise (after Motion Puzzle's soft minimum over foot heights).
    pub fn floor_height(&self, poses: &[Pose]) -> f64 {
        let s = &self.skeleton;
        let feet =
            [Role::LeftAnkle, Role::LeftToe, Role::RightAnkle, Role::RightToe].map(|r| s.role(r));
        floor_of_lows(
            poses
                .iter()
                .map(|p| feet.iter().map(|&j| p.positions[j].y).fold(f64::INFINITY, f64::min))
                .collect(),
        )
    }

    /// Back from the pipeline's rate to a file's `fps` and `frames`: [`Clip::resample`], then the
    /// last pose held for the frames that the round trip through the lower rate cut from the
    /// end (at most one pipeline frame's worth, 3 frames at 120 fps from 30).
    pub fn resample_to_file(&self, fps: f64, frames: usize) -> Clip {
        let mut clip = self.resample(fps);
        let short = frames.saturating_sub(clip.frames());
        if clip.frames() > 0 && short > 0 && short <= (fps / self.fps).ceil() as usize {
            let (r, t) = (
                clip.rotations[clip.frames() - 1].clone(),
                clip.translations[clip.frames() - 1].clone(),
            );
            clip.rotations.extend(std::iter::repeat_n(r, short));
            clip.translations.extend(std::iter::repeat_n(t, short));
        }
        clip
    }

    /// Resamples to `fps` (slerp for rotations, lerp for translations), keeping the duration.
    pub fn resample(&self, fps: f64) -> Clip {
        if (fps - self.fps).abs() < 1e-6 * fps || self.frames() < 2 {
            return Clip { fps, ..self.clone() };
        }
        let duration = (self.frames() - 1) as f64 / self.fps;
        // a Frame Time written with 7 digits (0.0333333) must not lose the last frame to rounding
        let n = (duration * fps + 1e-3).floor() as usize + 1;
        let mut rotations = Vec::with_capacity(n);
        let mut translations = Vec::with_capacity(n);
        for i in 0..n {
            let x = i as f64 / fps * self.fps;
            let f0 = (x.floor() as usize).min(self.frames() - 1);
            let f1 = (f0 + 1).min(self.frames() - 1);
            let a = x - f0 as f64;
            rotations.push(
                self.rotations[f0]
                    .iter()
                    .zip(&self.rotations[f1])
                    .map(|(q0, q1)| q0.slerp(*q1, a))
                    .collect(),
            );
            translations.push(
                self.translations[f0]
                    .iter()
                    .zip(&self.translations[f1])
                    .map(|(t0, t1)| t0.lerp(*t1, a))
                    .collect(),
            );
        }
        Clip { rotations, translations, fps, ..self.clone() }
    }
}

/// The floor under a clip from its lowest foot joint's height in each frame ([`Clip::floor_height`]):
/// the 5th percentile, so a few frames of noise or a foot through the floor do not set it.
pub fn floor_of_lows(mut lows: Vec<f64>) -> f64 {
    if lows.is_empty() {
        return 0.0;
    }
    lows.sort_by(f64::total_cmp);
    lows[(lows.len() as f64 * 0.05) as usize]
}

/// Global positions and rotations from local ones; parents precede children in every skeleton.
pub fn fk(s: &Skeleton, local_rot: &[DQuat], local_trans: &[DVec3]) -> Pose {
    let n = s.len();
    let mut positions = vec![DVec3::ZERO; n];
    let mut rotations = vec![DQuat::IDENTITY; n];
    for j in 0..n {
        match s.parents[j] {
            None => {
                positions[j] = local_trans[j];
                rotations[j] = local_rot[j];
            }
            Some(p) => {
                positions[j] = positions[p] + rotations[p] * local_trans[j];
                rotations[j] = (rotations[p] * local_rot[j]).normalize();
            }
        }
    }
    Pose { positions, rotations }
}
