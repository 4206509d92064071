//! Left-right mirroring through the role map. The world is reflected in x (M = diag(−1, 1, 1)).
//! Joint frames need their own reflection S: rigs whose bones lie along a local axis (Bandai's
//! along x) mirror left and right offsets in another axis than the world. S is the axis
//! reflection under which every offset maps onto its partner's. Then, for each joint j with
//! partner j':
//!   local rotation   L'_{j'} = S·L_j·S        local translation  T'_{j'} = S·T_j
//!   skeleton root    G'      = M·G·S          position           P'  = M·P
//! which makes every global position exactly M·P, and mirroring twice the identity.
use glam::{DMat3, DQuat, DVec3};

use super::clip::Clip;
use crate::error::{Error, Result};

fn reflect(axis: usize) -> DMat3 {
    let mut d = DVec3::ONE;
    d[axis] = -1.0;
    DMat3::from_diagonal(d)
}

/// The joint-frame reflection of a skeleton, or an error if it is not left-right symmetric.
pub fn local_reflection(clip: &Clip) -> Result<DMat3> {
    let s = &clip.skeleton;
    let partners = s.mirror_partners();
    let scale = s.offsets.iter().map(|o| o.length()).fold(0.0, f64::max).max(1e-9);
    let mut best = (f64::INFINITY, 0);
    for axis in 0..3 {
        let r = reflect(axis);
        let err = (0..s.len())
            .map(|j| (r * s.offsets[j] - s.offsets[partners[j]]).length())
            .fold(0.0, f64::max);
        if err < best.0 {
            best = (err, axis);
        }
    }
    // real rigs are a few percent asymmetric (CMU's up to 4%); the mirrored clip gets mirrored
    // offsets, so its positions are exact reflections all the same
    if best.0 > 0.1 * scale {
        return Err(Error::Invalid(format!(
            "cannot mirror this skeleton: its left and right offsets differ by up to {:.2} (of bones up to {scale:.2}) under every axis reflection",
            best.0
        )));
    }
    Ok(reflect(best.1))
}

pub fn mirror(clip: &Clip) -> Result<Clip> {
    let s_mat = local_reflection(clip)?;
    let m_mat = reflect(0);
    let partners = clip.skeleton.mirror_partners();
    let conj =
        |a: DMat3, q: DQuat, b: DMat3| DQuat::from_mat3(&(a * DMat3::from_quat(q) * b)).normalize();
    let mut out = clip.clone();
    for f in 0..clip.frames() {
        for j in 0..clip.skeleton.len() {
            let p = partners[j];
            if clip.skeleton.parents[j].is_none() {
                out.rotations[f][p] = conj(m_mat, clip.rotations[f][j], s_mat);
                out.translations[f][p] = m_mat * clip.translations[f][j];
            } else {
                out.rotations[f][p] = conj(s_mat, clip.rotations[f][j], s_mat);
                out.translations[f][p] = s_mat * clip.translations[f][j];
            }
        }
    }
    for j in 0..clip.skeleton.len() {
        let p = partners[j];
        out.skeleton.offsets[p] = s_mat * clip.skeleton.offsets[j];
        out.skeleton.end_sites[p] = clip.skeleton.end_sites[j].map(|e| s_mat * e);
    }
    Ok(out)
}
