//! Launcher for wgsl/graph.wgsl.
use super::super::{grid_1d, GpuBackend, GpuTensor};
use super::vec4_rows_entry;
use crate::backend::gpu::pipelines::KernelId;
use crate::backend::ops::graph::{graph_dims, GraphDims};
use crate::backend::{expect_shape, GraphOps, TensorMeta};
use crate::error::Result;

/// Rows per partial sum of the importance gradient (ROW_CHUNK in wgsl/graph.wgsl).
const ROW_CHUNK: usize = 16;

super::uniform!(GraphParams mirrors "graph"::"Params" {
    rows: u32, slices: u32, nodes_out: u32, nodes_in: u32, channels: u32, _pad0: u32, _pad1: u32, _pad2: u32,
});

fn params(g: &GraphDims) -> GraphParams {
    GraphParams {
        rows: g.rows as u32,
        slices: g.slices as u32,
        nodes_out: g.nodes_out as u32,
        nodes_in: g.nodes_in as u32,
        channels: g.channels as u32,
        ..Default::default()
    }
}

impl GraphOps for GpuBackend {
    fn graph_mix(
        &self,
        x: &GpuTensor,
        adjacency: &GpuTensor,
        importance: &GpuTensor,
    ) -> Result<GpuTensor> {
        let g = graph_dims("graph_mix", x.shape(), adjacency.shape(), importance.shape())?;
        let y = self.empty(&[g.rows, g.nodes_out, g.channels], "graph_mix output")?;
        let (entry, per_invocation) =
            vec4_rows_entry("graph_mix_forward", "graph_mix_forward4", g.channels);
        self.launch(
            &KernelId::new("graph", entry),
            &params(&g),
            &[(1, x.buffer()), (2, adjacency.buffer()), (3, importance.buffer()), (5, y.buffer())],
            self.grid_elementwise(y.numel() / per_invocation),
        )?;
        Ok(y)
    }

    fn graph_mix_backward(
        &self,
        x: &GpuTensor,
        adjacency: &GpuTensor,
        importance: &GpuTensor,
        dy: &GpuTensor,
        d_importance: Option<&GpuTensor>,
    ) -> Result<GpuTensor> {
        let g = graph_dims("graph_mix_backward", x.shape(), adjacency.shape(), importance.shape())?;
        expect_shape("graph_mix_backward", "dy", dy.shape(), &[g.rows, g.nodes_out, g.channels])?;
        let dx = self.empty(x.shape(), "graph_mix dx")?;
        let (entry, per_invocation) =
            vec4_rows_entry("graph_mix_backward_input", "graph_mix_backward_input4", g.channels);
        self.launch(
            &KernelId::new("graph", entry),
            &params(&g),
            &[
                (2, adjacency.buffer()),
                (3, importance.buffer()),
                (4, dy.buffer()),
                (5, dx.buffer()),
            ],
            self.grid_elementwise(dx.numel() / per_invocation),
        )?;
        if let Some(dm) = d_importance {
            expect_shape("graph_mix_backward", "d_importance", dm.shape(), adjacency.shape())?;
            // partial sums over chunks of ROW_CHUNK rows (wgsl/graph.wgsl), then their sum
            let chunks = g.rows.div_ceil(ROW_CHUNK);
            let partial =
                self.empty(&[adjacency.numel(), chunks], "graph_mix importance partial sums")?;
            self.launch(
                &KernelId::new(
                    "graph",
                    if g.channels % 4 == 0 {
                        "graph_mix_backward_importance_partial4"
                    } else {
                        "graph_mix_backward_importance_partial"
                    },
                ),
                &params(&g),
                &[
                    (1, x.buffer()),
                    (2, adjacency.buffer()),
                    (4, dy.buffer()),
                    (5, partial.buffer()),
                ],
                grid_1d(partial.numel(), 64),
            )?;
            self.launch(
                &KernelId::new("graph", "graph_mix_backward_importance"),
                &params(&g),
                &[(2, adjacency.buffer()), (4, partial.buffer()), (5, dm.buffer())],
                grid_1d(adjacency.numel(), 64),
            )?;
        }
        Ok(dx)
    }
}
