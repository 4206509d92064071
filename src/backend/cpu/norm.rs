use super::{CpuBackend, CpuTensor};
use crate::backend::ops::norm::{instance_dims, layer_norm_dims};
use crate::backend::{expect_shape, NormOps, TensorMeta};
use crate::error::Result;

impl NormOps for CpuBackend {
    fn layer_norm(
        &self,
        x: &CpuTensor,
        gamma: &CpuTensor,
        beta: &CpuTensor,
        eps: f32,
    ) -> Result<(CpuTensor, CpuTensor, CpuTensor)> {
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

    fn layer_norm_backward(
        &self,
        x: &CpuTensor,
        gamma: &CpuTensor,
        mean: &CpuTensor,
        rstd: &CpuTensor,
        dy: &CpuTensor,
        param_grads: Option<(&CpuTensor, &CpuTensor)>,
    ) -> Result<CpuTensor> {
        let (rows, d) =
            layer_norm_dims("layer_norm_backward", x.shape(), gamma.shape(), gamma.shape())?;
        expect_shape("layer_norm_backward", "dy", dy.shape(), x.shape())?;
        if let Some((dgamma, dbeta)) = param_grads {
            expect_shape("layer_norm_backward", "dgamma", dgamma.shape(), &[d])?;
            expect_shape("layer_norm_backward", "dbeta", dbeta.shape(), &[d])?;
        }
        expect_shape("layer_norm_backward", "mean", mean.shape(), &[rows])?;
        let (xv, g, mv, sv, gy) = (
            x.read().clone(),
            gamma.read().clone(),
            mean.read().clone(),
            rstd.read().clone(),
            dy.read().clone(),
        );
        let mut dx = vec![0f32; xv.len()];
        let mut grads = param_grads.map(|(dg, db)| (dg.write_guard(), db.write_guard()));
        for r in 0..rows {
            let xhat: Vec<f32> = (0..d).map(|k| (xv[r * d + k] - mv[r]) * sv[r]).collect();
            let dxhat: Vec<f32> = (0..d).map(|k| gy[r * d + k] * g[k]).collect();
            let mean_dxhat = dxhat.iter().sum::<f32>() / d as f32;
            let mean_dxhat_xhat =
                dxhat.iter().zip(&xhat).map(|(a, b)| a * b).sum::<f32>() / d as f32;
            for k in 0..d {
                dx[r * d + k] = sv[r] * (dxhat[k] - mean_dxhat - xhat[k] * mean_dxhat_xhat);
                if let Some((dg, db)) = grads.as_mut() {
                    dg[k] += gy[r * d + k] * xhat[k];
                    db[k] += gy[r * d + k];
                }
            }
        }
        drop(grads);
        Ok(self.tensor(dx, x.shape()))
    }

    fn instance_norm(&self, x: &CpuTensor, eps: f32) -> Result<(CpuTensor, CpuTensor, CpuTensor)> {
        let (b, t, c) = instance_dims("instance_norm", x.shape(), &[])?;
        let xv = x.read();
        let (mut y, mut mean, mut rstd) =
            (vec![0f32; xv.len()], vec![0f32; b * c], vec![0f32; b * c]);
        for bi in 0..b {
            for ch in 0..c {
                let at = |f: usize| xv[(bi * t + f) * c + ch];
                let m = (0..t).map(at).sum::<f32>() / t as f32;
                let var = (0..t).map(|f| (at(f) - m) * (at(f) - m)).sum::<f32>() / t as f32;
                let s = 1.0 / (var + eps).sqrt();
                for f in 0..t {
                    y[(bi * t + f) * c + ch] = (at(f) - m) * s;
                }
                mean[bi * c + ch] = m;
                rstd[bi * c + ch] = s;
            }
        }
        Ok((self.tensor(y, x.shape()), self.tensor(mean, &[b, c]), self.tensor(rstd, &[b, c])))
    }

    fn instance_norm_backward(
        &self,
        x: &CpuTensor,
        mean: &CpuTensor,
        rstd: &CpuTensor,
        dy: &CpuTensor,
    ) -> Result<CpuTensor> {
        let (b, t, c) =
            instance_dims("instance_norm_backward", x.shape(), &[mean.shape(), rstd.shape()])?;
        expect_shape("instance_norm_backward", "dy", dy.shape(), x.shape())?;
        let (xv, mv, sv, gy) = (x.read(), mean.read(), rstd.read(), dy.read());
        let mut dx = vec![0f32; xv.len()];
        for bi in 0..b {
            for ch in 0..c {
                let (m, s) = (mv[bi * c + ch], sv[bi * c + ch]);
                let idx = |f: usize| (bi * t + f) * c + ch;
                let mean_dy = (0..t).map(|f| gy[idx(f)]).sum::<f32>() / t as f32;
                let mean_dy_xhat =
                    (0..t).map(|f| gy[idx(f)] * (xv[idx(f)] - m) * s).sum::<f32>() / t as f32;
                for f in 0..t {
                    dx[idx(f)] = s * (gy[idx(f)] - mean_dy - (xv[idx(f)] - m) * s * mean_dy_xhat);
                }
            }
        }
        Ok(self.tensor(dx, x.shape()))
    }

    fn adain(&self, xhat: &CpuTensor, gamma: &CpuTensor, beta: &CpuTensor) -> Result<CpuTensor> {
        let (_, t, c) = instance_dims("adain", xhat.shape(), &[gamma.shape(), beta.shape()])?;
        let (xv, g, bv) = (xhat.read(), gamma.read(), beta.read());
        let y = xv.iter().enumerate().map(|(e, &v)| {
            let (bi, ch) = (e / (t * c), e % c);
            v * (1.0 + g[bi * c + ch]) + bv[bi * c + ch]
        });
        Ok(self.tensor(y.collect(), xhat.shape()))
    }

    fn adain_backward(
        &self,
        xhat: &CpuTensor,
        gamma: &CpuTensor,
        dy: &CpuTensor,
    ) -> Result<(CpuTensor, CpuTensor, CpuTensor)> {
        let (b, t, c) = instance_dims("adain_backward", xhat.shape(), &[gamma.shape()])?;
        expect_shape("adain_backward", "dy", dy.shape(), xhat.shape())?;
        let (xv, g, gy) = (xhat.read(), gamma.read(), dy.read());
        let mut dx = vec![0f32; xv.len()];
        let (mut dg, mut db) = (vec![0f32; b * c], vec![0f32; b * c]);
        for e in 0..xv.len() {
            let (bi, ch) = (e / (t * c), e % c);
            dx[e] = gy[e] * (1.0 + g[bi * c + ch]);
            dg[bi * c + ch] += gy[e] * xv[e];
            db[bi * c + ch] += gy[e];
        }
        Ok((self.tensor(dx, xhat.shape()), self.tensor(dg, &[b, c]), self.tensor(db, &[b, c])))
    }
}
