//! Launcher for wgsl/kinematics.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::kinematics::fk_dims;
use crate::backend::{expect_shape, KinematicsOps, TensorMeta};
use crate::error::Result;

super::uniform!(KinematicsParams mirrors "kinematics"::"Params" { frames: u32, joints: u32, _pad0: u32, _pad1: u32 });

impl KinematicsOps for GpuBackend {
    fn fk_positions(
        &self,
        features: &GpuTensor,
        rig: &GpuTensor,
        denorm: &GpuTensor,
    ) -> Result<(GpuTensor, GpuTensor)> {
        let (n, joints) = fk_dims("fk_positions", features.shape(), rig.shape(), denorm.shape())?;
        let pos = self.empty(&[n, joints, 3], "fk positions")?;
        let rot = self.empty(&[n, joints, 9], "fk global rotations")?;
        self.launch(
            &KernelId::new("kinematics", "fk_forward"),
            &KinematicsParams { frames: n as u32, joints: joints as u32, ..Default::default() },
            &[
                (1, features.buffer()),
                (2, rig.buffer()),
                (3, denorm.buffer()),
                (4, pos.buffer()),
                (5, rot.buffer()),
            ],
            grid_1d(n, 64),
        )?;
        Ok((pos, rot))
    }

    fn fk_positions_backward(
        &self,
        features: &GpuTensor,
        rig: &GpuTensor,
        denorm: &GpuTensor,
        global_rot: &GpuTensor,
        d_positions: &GpuTensor,
    ) -> Result<GpuTensor> {
        let (n, joints) =
            fk_dims("fk_positions_backward", features.shape(), rig.shape(), denorm.shape())?;
        expect_shape("fk_positions_backward", "global_rot", global_rot.shape(), &[n, joints, 9])?;
        expect_shape("fk_positions_backward", "d_positions", d_positions.shape(), &[n, joints, 3])?;
        let dx = self.empty(features.shape(), "fk dx")?;
        self.launch(
            &KernelId::new("kinematics", "fk_backward"),
            &KinematicsParams { frames: n as u32, joints: joints as u32, ..Default::default() },
            &[
                (1, features.buffer()),
                (2, rig.buffer()),
                (3, denorm.buffer()),
                (4, d_positions.buffer()),
                (5, global_rot.buffer()),
                (6, dx.buffer()),
            ],
            grid_1d(n, 64),
        )?;
        Ok(dx)
    }
}
