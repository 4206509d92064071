//! Forward kinematics of the motion features (the paper's representation, `motion::features`),
//! for the manifold's joint-position loss: every joint's position in the root frame, from the
//! decoded rotations and the skeleton's rest offsets.
//!
//! features is [N, 12·J] (N frames) in normalised units; x·std + mean (`denorm` = [2, 12·J],
//! row 0 std, row 1 mean) gives each joint's (p, v, r6) in cm and 6D. `rig` is [J, 4]: per joint
//! its parent index (as f32) and its rest offset (cm); a parent of −1 marks the hips and their
//! ancestors, whose rotation r6 is already in the root frame and whose position is their p.
//! Joints come parents first (BVH order). For the others:
//!   R_j = M(r6_j)  (Gram-Schmidt of the two columns, as `features::from_6d`)
//!   G_j = G_q · R_j,  P_j = P_q + G_q · o_j   (q the parent)
//! Output: P [N, J, 3] (cm) and the cached global rotations G [N, J, 9] (column-major), which the
//! backward reads instead of recomputing the chain.
//! Backward, per frame from the leaves up, with accumulators dG, dP:
//!   dP_q += dP_j,  dG_q += dP_j ⊗ o_j + dG_j · R_jᵀ,  dR_j = G_qᵀ · dG_j,
//! then through Gram-Schmidt to dr6_j, and dp_j = dP_j for chain joints; every gradient is
//! times std back into normalised units. v gets no gradient.
use super::super::TensorOps;
use crate::error::{Error, Result};

/// The most joints a skeleton may have for the FK kernel (its per-frame accumulators are private
/// arrays of this length).
pub const FK_MAX_JOINTS: usize = 128;

pub trait KinematicsOps: TensorOps {
    /// Returns (positions [N, J, 3], global rotations [N, J, 9]).
    fn fk_positions(
        &self,
        features: &Self::Tensor,
        rig: &Self::Tensor,
        denorm: &Self::Tensor,
    ) -> Result<(Self::Tensor, Self::Tensor)>;
    /// dL/dfeatures [N, 12·J] from dL/dpositions [N, J, 3].
    fn fk_positions_backward(
        &self,
        features: &Self::Tensor,
        rig: &Self::Tensor,
        denorm: &Self::Tensor,
        global_rot: &Self::Tensor,
        d_positions: &Self::Tensor,
    ) -> Result<Self::Tensor>;
}

/// (frames N, joints J), checked.
pub fn fk_dims(
    op: &'static str,
    features: &[usize],
    rig: &[usize],
    denorm: &[usize],
) -> Result<(usize, usize)> {
    if rig.len() != 2 || rig[1] != 4 || rig[0] == 0 || rig[0] > FK_MAX_JOINTS {
        return Err(Error::shape(
            op,
            format!("rig {rig:?} must be [J, 4] with 1 ≤ J ≤ {FK_MAX_JOINTS}"),
        ));
    }
    let j = rig[0];
    if features.len() != 2 || features[1] != 12 * j {
        return Err(Error::shape(
            op,
            format!("features {features:?} must be [N, {}] for {j} joints", 12 * j),
        ));
    }
    if denorm != [2, 12 * j] {
        return Err(Error::shape(op, format!("denorm {denorm:?} must be [2, {}]", 12 * j)));
    }
    Ok((features[0], j))
}
