use glam::{Mat3, Vec3};

use super::{CpuBackend, CpuTensor};
use crate::backend::ops::kinematics::fk_dims;
use crate::backend::{expect_shape, KinematicsOps, TensorMeta};
use crate::error::Result;

/// Gram-Schmidt of two columns into a rotation (columns b1, b2, b1 × b2); the same formula as
/// `motion::features::from_6d`, without its fallbacks for degenerate input.
fn rotation_6d(a1: Vec3, a2: Vec3) -> Mat3 {
    let b1 = a1 / a1.length();
    let u2 = a2 - b1 * b1.dot(a2);
    let b2 = u2 / u2.length();
    Mat3::from_cols(b1, b2, b1.cross(b2))
}

/// Backward of [`rotation_6d`]: (da1, da2) from dR.
fn rotation_6d_backward(a1: Vec3, a2: Vec3, d: Mat3) -> (Vec3, Vec3) {
    let (n1, b1) = (a1.length(), a1 / a1.length());
    let u2 = a2 - b1 * b1.dot(a2);
    let (n2, b2) = (u2.length(), u2 / u2.length());
    // b3 = b1 × b2
    let mut db1 = d.x_axis + b2.cross(d.z_axis);
    let db2 = d.y_axis + d.z_axis.cross(b1);
    let du2 = (db2 - b2 * b2.dot(db2)) / n2;
    let da2 = du2 - b1 * b1.dot(du2);
    db1 -= du2 * b1.dot(a2) + a2 * b1.dot(du2);
    let da1 = (db1 - b1 * b1.dot(db1)) / n1;
    (da1, da2)
}

fn denormalised(x: &[f32], denorm: &[f32], f: usize, k: usize) -> f32 {
    x[k] * denorm[k] + denorm[f + k]
}

fn vec3_at(x: &[f32], denorm: &[f32], f: usize, k: usize) -> Vec3 {
    Vec3::new(
        denormalised(x, denorm, f, k),
        denormalised(x, denorm, f, k + 1),
        denormalised(x, denorm, f, k + 2),
    )
}

impl KinematicsOps for CpuBackend {
    fn fk_positions(
        &self,
        features: &CpuTensor,
        rig: &CpuTensor,
        denorm: &CpuTensor,
    ) -> Result<(CpuTensor, CpuTensor)> {
        let (n, joints) = fk_dims("fk_positions", features.shape(), rig.shape(), denorm.shape())?;
        let (x, rig, dn) = (features.read(), rig.read(), denorm.read());
        let f = 12 * joints;
        let mut pos = vec![0f32; n * joints * 3];
        let mut rot = vec![0f32; n * joints * 9];
        for r in 0..n {
            let row = &x[r * f..(r + 1) * f];
            let mut g = vec![Mat3::IDENTITY; joints];
            let mut p = vec![Vec3::ZERO; joints];
            for j in 0..joints {
                let local =
                    rotation_6d(vec3_at(row, &dn, f, 12 * j + 6), vec3_at(row, &dn, f, 12 * j + 9));
                let parent = rig[4 * j];
                if parent < 0.0 {
                    g[j] = local;
                    p[j] = vec3_at(row, &dn, f, 12 * j);
                } else {
                    let q = parent as usize;
                    let offset = Vec3::new(rig[4 * j + 1], rig[4 * j + 2], rig[4 * j + 3]);
                    p[j] = p[q] + g[q] * offset;
                    g[j] = g[q] * local;
                }
                pos[(r * joints + j) * 3..(r * joints + j) * 3 + 3]
                    .copy_from_slice(&p[j].to_array());
                rot[(r * joints + j) * 9..(r * joints + j) * 9 + 9]
                    .copy_from_slice(&g[j].to_cols_array());
            }
        }
        Ok((self.tensor(pos, &[n, joints, 3]), self.tensor(rot, &[n, joints, 9])))
    }

    fn fk_positions_backward(
        &self,
        features: &CpuTensor,
        rig: &CpuTensor,
        denorm: &CpuTensor,
        global_rot: &CpuTensor,
        d_positions: &CpuTensor,
    ) -> Result<CpuTensor> {
        let (n, joints) =
            fk_dims("fk_positions_backward", features.shape(), rig.shape(), denorm.shape())?;
        expect_shape("fk_positions_backward", "global_rot", global_rot.shape(), &[n, joints, 9])?;
        expect_shape("fk_positions_backward", "d_positions", d_positions.shape(), &[n, joints, 3])?;
        let (x, rig, dn, gr, dp) =
            (features.read(), rig.read(), denorm.read(), global_rot.read(), d_positions.read());
        let f = 12 * joints;
        let mut dx = vec![0f32; n * f];
        for r in 0..n {
            let row = &x[r * f..(r + 1) * f];
            let g = |j: usize| {
                Mat3::from_cols_slice(&gr[(r * joints + j) * 9..(r * joints + j) * 9 + 9])
            };
            let mut d_g = vec![Mat3::ZERO; joints];
            let mut d_p: Vec<Vec3> = (0..joints)
                .map(|j| Vec3::from_slice(&dp[(r * joints + j) * 3..(r * joints + j) * 3 + 3]))
                .collect();
            for j in (0..joints).rev() {
                let (a1, a2) = (vec3_at(row, &dn, f, 12 * j + 6), vec3_at(row, &dn, f, 12 * j + 9));
                let parent = rig[4 * j];
                let d_local = if parent < 0.0 {
                    for c in 0..3 {
                        dx[r * f + 12 * j + c] = d_p[j][c] * dn[12 * j + c];
                    }
                    d_g[j]
                } else {
                    let q = parent as usize;
                    let offset = Vec3::new(rig[4 * j + 1], rig[4 * j + 2], rig[4 * j + 3]);
                    let local = rotation_6d(a1, a2);
                    let (dpj, dgj) = (d_p[j], d_g[j]);
                    d_p[q] += dpj;
                    // dG_q += dP_j ⊗ o_j + dG_j · R_jᵀ
                    d_g[q] += Mat3::from_cols(dpj * offset.x, dpj * offset.y, dpj * offset.z)
                        + dgj * local.transpose();
                    g(q).transpose() * dgj
                };
                let (da1, da2) = rotation_6d_backward(a1, a2, d_local);
                for c in 0..3 {
                    dx[r * f + 12 * j + 6 + c] = da1[c] * dn[12 * j + 6 + c];
                    dx[r * f + 12 * j + 9 + c] = da2[c] * dn[12 * j + 9 + c];
                }
            }
        }
        Ok(self.tensor(dx, &[n, f]))
    }
}
