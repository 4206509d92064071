use super::{CpuBackend, CpuTensor};
use crate::backend::ops::graph::graph_dims;
use crate::backend::{expect_shape, GraphOps, TensorMeta};
use crate::error::Result;

impl GraphOps for CpuBackend {
    fn graph_mix(
        &self,
        x: &CpuTensor,
        adjacency: &CpuTensor,
        importance: &CpuTensor,
    ) -> Result<CpuTensor> {
        let g = graph_dims("graph_mix", x.shape(), adjacency.shape(), importance.shape())?;
        let (xv, a, m) = (x.read(), adjacency.read(), importance.read());
        let (kc, c) = (g.slices * g.channels, g.channels);
        let mut y = vec![0f32; g.rows * g.nodes_out * c];
        for r in 0..g.rows {
            for i in 0..g.nodes_out {
                for k in 0..g.slices {
                    for j in 0..g.nodes_in {
                        let w = a[(k * g.nodes_out + i) * g.nodes_in + j]
                            * m[(k * g.nodes_out + i) * g.nodes_in + j];
                        if w == 0.0 {
                            continue;
                        }
                        for ch in 0..c {
                            y[(r * g.nodes_out + i) * c + ch] +=
                                w * xv[(r * g.nodes_in + j) * kc + k * c + ch];
                        }
                    }
                }
            }
        }
        Ok(self.tensor(y, &[g.rows, g.nodes_out, c]))
    }

    fn graph_mix_backward(
        &self,
        x: &CpuTensor,
        adjacency: &CpuTensor,
        importance: &CpuTensor,
        dy: &CpuTensor,
        d_importance: Option<&CpuTensor>,
    ) -> Result<CpuTensor> {
        let g = graph_dims("graph_mix_backward", x.shape(), adjacency.shape(), importance.shape())?;
        expect_shape("graph_mix_backward", "dy", dy.shape(), &[g.rows, g.nodes_out, g.channels])?;
        let (xv, a, m, gy) = (
            x.read().clone(),
            adjacency.read().clone(),
            importance.read().clone(),
            dy.read().clone(),
        );
        let (kc, c) = (g.slices * g.channels, g.channels);
        let mut dx = vec![0f32; xv.len()];
        let mut dm = vec![0f32; a.len()];
        for k in 0..g.slices {
            for i in 0..g.nodes_out {
                for j in 0..g.nodes_in {
                    let e = (k * g.nodes_out + i) * g.nodes_in + j;
                    if a[e] == 0.0 {
                        continue;
                    }
                    let mut acc = 0f32;
                    for r in 0..g.rows {
                        for ch in 0..c {
                            let (yi, xi) = (
                                (r * g.nodes_out + i) * c + ch,
                                (r * g.nodes_in + j) * kc + k * c + ch,
                            );
                            dx[xi] += a[e] * m[e] * gy[yi];
                            acc += gy[yi] * xv[xi];
                        }
                    }
                    dm[e] = a[e] * acc;
                }
            }
        }
        if let Some(d) = d_importance {
            expect_shape("graph_mix_backward", "d_importance", d.shape(), adjacency.shape())?;
            for (o, v) in d.write_guard().iter_mut().zip(dm) {
                *o += v;
            }
        }
        Ok(self.tensor(dx, x.shape()))
    }
}
