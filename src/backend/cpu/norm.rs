use super::{CpuBackend, CpuTensor};
use crate::backend::ops::norm::layer_norm_dims;
use crate::backend::{expect_shape, NormOps, TensorMeta};
use crate::error::Result;

impl NormOps for CpuBackend {
    fn layer_norm(&self, x: &CpuTensor, gamma: &CpuTensor, beta: &CpuTensor, eps: f32) -> Result<(CpuTensor, CpuTensor, CpuTensor)> {
        let (rows, d) = layer_norm_dims("layer_norm", x.shape(), gamma.shape(), beta.shape())?;
        let (xv, g, b) = (x.read(), gamma.read(), beta.read());
        let mut y = vec![0f32; xv.len()];
        let (mut mean, mut rstd) = (vec![0f32; rows], vec![0f32; rows]);
        for r in 0..rows {
            let row = &xv[r * d..(r + 1) * d];
            let m = row.iter().sum::<f32>() / d as f32;
            let var = row.iter().map(|v| (v - m) * (v - m)).sum::<f32>() / d as f32;
            let s = 1.0 / (var + eps).sqrt();
            for k in 0..d {
                y[r * d + k] = (row[k] - m) * s * g[k] + b[k];
            }
            mean[r] = m;
            rstd[r] = s;
        }
        Ok((self.tensor(y, x.shape()), self.tensor(mean, &[rows]), self.tensor(rstd, &[rows])))
    }

    fn layer_norm_backward(&self, x: &CpuTensor, gamma: &CpuTensor, mean: &CpuTensor, rstd: &CpuTensor, dy: &CpuTensor, dgamma: &CpuTensor, dbeta: &CpuTensor) -> Result<CpuTensor> {
        let (rows, d) = layer_norm_dims("layer_norm_backward", x.shape(), gamma.shape(), dgamma.shape())?;
        expect_shape("layer_norm_backward", "dy", dy.shape(), x.shape())?;
        expect_shape("layer_norm_backward", "mean", mean.shape(), &[rows])?;
        let (xv, g, mv, sv, gy) = (x.read().clone(), gamma.read().clone(), mean.read().clone(), rstd.read().clone(), dy.read().clone());
        let mut dx = vec![0f32; xv.len()];
        let (mut dg, mut db) = (dgamma.write_guard(), dbeta.write_guard());
        for r in 0..rows {
            let xhat: Vec<f32> = (0..d).map(|k| (xv[r * d + k] - mv[r]) * sv[r]).collect();
            let dxhat: Vec<f32> = (0..d).map(|k| gy[r * d + k] * g[k]).collect();
            let mean_dxhat = dxhat.iter().sum::<f32>() / d as f32;
            let mean_dxhat_xhat = dxhat.iter().zip(&xhat).map(|(a, b)| a * b).sum::<f32>() / d as f32;
            for k in 0..d {
                dx[r * d + k] = sv[r] * (dxhat[k] - mean_dxhat - xhat[k] * mean_dxhat_xhat);
                dg[k] += gy[r * d + k] * xhat[k];
                db[k] += gy[r * d + k];
            }
        }
        Ok(self.tensor(dx, x.shape()))
    }
}
