//! Forward kinematics as a layer: normalised motion features → joint positions in the root frame
//! (cm), with its backward, for the manifold's joint-position loss (the op and its math:
//! `backend::ops::kinematics`). It has no parameters; the skeleton's topology, rest offsets and
//! the features' normalisation live on the device.
use crate::backend::{Backend, TensorMeta};
use crate::error::{Error, Result};
use crate::motion::features::{root_chain, FEATURES_PER_JOINT};
use crate::motion::skeleton::Skeleton;
use crate::motion::windows::NormStats;

pub struct ForwardKinematics<B: Backend> {
    /// [J, 4]: parent (−1 for the hips and their ancestors), rest offset
    pub rig: B::Tensor,
    /// [2, 12·J]: std, mean of the features
    pub denorm: B::Tensor,
    pub joints: usize,
}

/// What the backward needs: the input (as [N, 12·J]) and the global rotations of the forward.
pub struct FkCache<B: Backend> {
    features: B::Tensor,
    global_rot: B::Tensor,
    input_shape: Vec<usize>,
}

/// The rig table of a skeleton: per joint (parent or −1, offset x, y, z).
pub fn rig_table(s: &Skeleton) -> Vec<f32> {
    let chain = root_chain(s);
    (0..s.len())
        .flat_map(|j| {
            let parent = if chain[j] { -1.0 } else { s.parents[j].map_or(-1.0, |p| p as f32) };
            let o = s.offsets[j];
            [parent, o.x as f32, o.y as f32, o.z as f32]
        })
        .collect()
}

impl<B: Backend> ForwardKinematics<B> {
    /// For features normalised by `norm` (None: features already in cm and 6D).
    pub fn new(be: &B, skeleton: &Skeleton, norm: Option<&NormStats>) -> Result<Self> {
        Self::from_rig(be, &rig_table(skeleton), norm)
    }

    /// From a rig table (see [`rig_table`]); joints must come parents first.
    pub fn from_rig(be: &B, rig: &[f32], norm: Option<&NormStats>) -> Result<Self> {
        let joints = rig.len() / 4;
        let f = joints * FEATURES_PER_JOINT;
        if let Some(j) = (0..joints).find(|&j| rig[4 * j] >= j as f32) {
            return Err(Error::Invalid(format!(
                "joint {j} comes before its parent {}: forward kinematics needs parents first",
                rig[4 * j]
            )));
        }
        let mut denorm = vec![1f32; f];
        denorm.extend(std::iter::repeat_n(0f32, f));
        if let Some(n) = norm {
            if n.std.len() != f {
                return Err(Error::Invalid(format!("a normalisation of {} features for a skeleton of {joints} joints ({f} features)", n.std.len())));
            }
            denorm[..f].copy_from_slice(&n.std);
            denorm[f..].copy_from_slice(&n.mean);
        }
        Ok(ForwardKinematics {
            rig: be.from_slice(rig, &[joints, 4])?,
            denorm: be.from_slice(&denorm, &[2, f])?,
            joints,
        })
    }

    /// features [..., 12·J] → positions [N, J, 3] with N the product of the leading dims.
    pub fn forward(&self, be: &B, features: &B::Tensor) -> Result<(B::Tensor, FkCache<B>)> {
        let shape = features.shape().to_vec();
        let f = self.joints * FEATURES_PER_JOINT;
        let n = shape.iter().product::<usize>() / f.max(1);
        let flat = be.reshape(features, &[n, f])?;
        let (positions, global_rot) = be.fk_positions(&flat, &self.rig, &self.denorm)?;
        Ok((positions, FkCache { features: flat, global_rot, input_shape: shape }))
    }

    /// dL/dfeatures, in the input's shape.
    pub fn backward(
        &self,
        be: &B,
        cache: &FkCache<B>,
        d_positions: &B::Tensor,
    ) -> Result<B::Tensor> {
        let d = be.fk_positions_backward(
            &cache.features,
            &self.rig,
            &self.denorm,
            &cache.global_rot,
            d_positions,
        )?;
        be.reshape(&d, &cache.input_shape)
    }
}
