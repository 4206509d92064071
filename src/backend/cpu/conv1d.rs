use super::{CpuBackend, CpuTensor};
use crate::backend::ops::conv1d::{conv1d_dims, source_index};
use crate::backend::{expect_shape, Conv1dOps, Conv1dSpec, InputGrad, TensorMeta};
use crate::error::Result;

impl Conv1dOps for CpuBackend {
    fn conv1d(
        &self,
        x: &CpuTensor,
        w: &CpuTensor,
        bias: Option<&CpuTensor>,
        spec: Conv1dSpec,
    ) -> Result<CpuTensor> {
        let d = conv1d_dims("conv1d", x.shape(), w.shape(), spec)?;
        if let Some(b) = bias {
            expect_shape("conv1d", "bias", b.shape(), &[d.c_out])?;
        }
        let (xv, wv) = (x.read(), w.read());
        let bv = bias.map(|b| b.read().clone());
        let half = (d.kernel / 2) as isize;
        let x_row = |b, c| spec.layout.row_start(b, c, d.batch, d.c_in, d.time);
        let y_row = |b, o| spec.layout.row_start(b, o, d.batch, d.c_out, d.time);
        let mut y = vec![0.0f32; d.batch * d.c_out * d.time];
        for b in 0..d.batch {
            for o in 0..d.c_out {
                for t in 0..d.time {
                    let mut acc = bv.as_ref().map_or(0.0, |bv| bv[o]);
                    for c in 0..d.c_in {
                        for k in 0..d.kernel {
                            let i = t as isize + (k as isize - half) * spec.dilation as isize;
                            if let Some(s) = source_index(i, d.time, spec.padding) {
                                acc += wv[(o * d.c_in + c) * d.kernel + k] * xv[x_row(b, c) + s];
                            }
                        }
                    }
                    y[y_row(b, o) + t] = acc;
                }
            }
        }
        Ok(self.tensor(y, &spec.layout.shape(d.batch, d.c_out, d.time)))
    }

    fn conv1d_backward(
        &self,
        x: &CpuTensor,
        _saved: Option<&CpuTensor>, // the reference convolves directly and saves nothing
        w: &CpuTensor,
        dy: &CpuTensor,
        spec: Conv1dSpec,
        dw: Option<&CpuTensor>,
        dbias: Option<&CpuTensor>,
        dx_mode: InputGrad<'_, CpuTensor>,
    ) -> Result<Option<CpuTensor>> {
        let d = conv1d_dims("conv1d_backward", x.shape(), w.shape(), spec)?;
        let y_shape = spec.layout.shape(d.batch, d.c_out, d.time);
        expect_shape("conv1d_backward", "dy", dy.shape(), &y_shape)?;
        if let InputGrad::AddTo(into) = dx_mode {
            expect_shape("conv1d_backward", "dx", into.shape(), x.shape())?;
        }
        if let Some(dw) = dw {
            expect_shape("conv1d_backward", "dw", dw.shape(), w.shape())?;
        }
        let (xv, wv, gv) = (x.read().clone(), w.read().clone(), dy.read().clone());
        let half = (d.kernel / 2) as isize;
        let x_row = |b, c| spec.layout.row_start(b, c, d.batch, d.c_in, d.time);
        let y_row = |b, o| spec.layout.row_start(b, o, d.batch, d.c_out, d.time);
        let mut dx = vec![0.0f32; xv.len()];
        {
            let mut dwv = dw.map(|dw| dw.write_guard());
            // Scatter form: the transpose of the forward's gather, one term per (b, o, t, c, k).
            for b in 0..d.batch {
                for o in 0..d.c_out {
                    for t in 0..d.time {
                        let g = gv[y_row(b, o) + t];
                        for c in 0..d.c_in {
                            for k in 0..d.kernel {
                                let i = t as isize + (k as isize - half) * spec.dilation as isize;
                                if let Some(s) = source_index(i, d.time, spec.padding) {
                                    let wi = (o * d.c_in + c) * d.kernel + k;
                                    let xi = x_row(b, c) + s;
                                    dx[xi] += wv[wi] * g;
                                    if let Some(dwv) = dwv.as_mut() {
                                        dwv[wi] += xv[xi] * g;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        if let Some(db) = dbias {
            expect_shape("conv1d_backward", "dbias", db.shape(), &[d.c_out])?;
            let mut dbv = db.write_guard();
            for b in 0..d.batch {
                for o in 0..d.c_out {
                    dbv[o] += gv[y_row(b, o)..y_row(b, o) + d.time].iter().sum::<f32>();
                }
            }
        }
        match dx_mode {
            InputGrad::New => Ok(Some(self.tensor(dx, x.shape()))),
            InputGrad::AddTo(into) => {
                for (acc, v) in into.write_guard().iter_mut().zip(&dx) {
                    *acc += v;
                }
                Ok(None)
            }
            InputGrad::Skip => Ok(None),
        }
    }
}
