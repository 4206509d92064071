//! Skeleton graph convolution after Motion Puzzle (Jang et al. 2022; facts in
//! `../shared/design/peers.md`), at three graph levels: joints, "mid" nodes (pairs of
//! consecutive joints of one body part) and the five body parts.
//!
//! Graph features are [B, T, N, C]. A graph conv is a linear layer to K·C_out channels followed
//! by `graph_mix` over K adjacency slices: slice k joins nodes k hops apart (k = 0 is the node
//! itself), each row normalised by its degree (D⁻¹A), times a learnable edge importance
//! (initialised to 1). A temporal conv per node follows (reflect padding). Pooling between
//! levels is `graph_mix` with one slice holding the group-average matrix, and a fixed
//! importance of ones; time is halved by average pooling where a level asks for it.
use super::activation::ActivationCache;
use super::conv1d::Conv1dCache;
use super::linear::LinearCache;
use super::{ActivationLayer, Conv1d, Linear, Param, ParamSet};
use crate::backend::{Activation, Backend, Conv1dSpec, Padding, TensorMeta};
use crate::error::{Error, Result};
use crate::motion::skeleton::Skeleton;
use crate::rng::Rng;

/// One level of the graph: its undirected edges and, for the levels above joints, which node
/// of the level below each of its members came from.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphLevel {
    pub nodes: usize,
    pub edges: Vec<(usize, usize)>,
    /// for every node of the level below, the node of this level that pools it (empty at the
    /// joint level)
    pub pooled_from: Vec<usize>,
}

impl GraphLevel {
    /// [K, N, N]: slice k has 1/deg_k(i) where hop(i, j) = k.
    pub fn hop_adjacency(&self, slices: usize) -> Vec<f32> {
        let n = self.nodes;
        let mut hop = vec![usize::MAX; n * n];
        for s in 0..n {
            hop[s * n + s] = 0;
            let mut frontier = vec![s];
            let mut d = 0;
            while !frontier.is_empty() {
                d += 1;
                let mut next = Vec::new();
                for &u in &frontier {
                    for &(a, b) in &self.edges {
                        for (x, y) in [(a, b), (b, a)] {
                            if x == u && hop[s * n + y] == usize::MAX {
                                hop[s * n + y] = d;
                                next.push(y);
                            }
                        }
                    }
                }
                frontier = next;
            }
        }
        let mut a = vec![0f32; slices * n * n];
        for k in 0..slices {
            for i in 0..n {
                let deg = (0..n).filter(|&j| hop[i * n + j] == k).count();
                for j in 0..n {
                    if hop[i * n + j] == k {
                        a[(k * n + i) * n + j] = 1.0 / deg as f32;
                    }
                }
            }
        }
        a
    }

    /// [1, N, N_below]: the group average.
    pub fn pool_matrix(&self) -> Vec<f32> {
        let below = self.pooled_from.len();
        let mut m = vec![0f32; self.nodes * below];
        for g in 0..self.nodes {
            let members: Vec<usize> = (0..below).filter(|&j| self.pooled_from[j] == g).collect();
            for &j in &members {
                m[g * below + j] = 1.0 / members.len() as f32;
            }
        }
        m
    }
}

/// Joints → mid nodes → body parts, from a skeleton's tree and its roles.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonGraph {
    pub levels: [GraphLevel; 3],
}

impl SkeletonGraph {
    pub fn new(s: &Skeleton) -> Self {
        let n = s.len();
        let joint_edges: Vec<(usize, usize)> =
            (0..n).filter_map(|j| s.parents[j].map(|p| (p, j))).collect();
        let parts = s.body_parts();
        let depth = s.depths();
        // mid nodes: each part's joints in order of depth, in consecutive pairs
        let mut mid_of = vec![0usize; n];
        let mut mid_part = Vec::new();
        for part in 0..5 {
            let mut members: Vec<usize> = (0..n).filter(|&j| parts[j] == part).collect();
            members.sort_by_key(|&j| (depth[j], j));
            for (rank, &j) in members.iter().enumerate() {
                if rank % 2 == 0 {
                    mid_part.push(part);
                }
                mid_of[j] = mid_part.len() - 1;
            }
        }
        let lift = |edges: &[(usize, usize)], map: &[usize]| {
            let mut e: Vec<(usize, usize)> = edges
                .iter()
                .map(|&(a, b)| (map[a], map[b]))
                .filter(|(a, b)| a != b)
                .map(|(a, b)| (a.min(b), a.max(b)))
                .collect();
            e.sort();
            e.dedup();
            e
        };
        let mid_edges = lift(&joint_edges, &mid_of);
        let part_edges = lift(&mid_edges, &mid_part);
        SkeletonGraph {
            levels: [
                GraphLevel { nodes: n, edges: joint_edges, pooled_from: Vec::new() },
                GraphLevel { nodes: mid_part.len(), edges: mid_edges, pooled_from: mid_of },
                GraphLevel { nodes: 5, edges: part_edges, pooled_from: mid_part },
            ],
        }
    }
}

/// Graph conv: Linear(C_in → K·C_out) then `graph_mix` with the level's hop adjacency.
pub struct GraphConv<B: Backend> {
    pub linear: Linear<B>,
    pub importance: Param<B>,
    adjacency: B::Tensor,
    nodes: usize,
    c_out: usize,
}

pub struct GraphConvCache<B: Backend> {
    linear: LinearCache<B>,
    mixed_input: B::Tensor,
    shape: [usize; 4],
}

impl<B: Backend> GraphConv<B> {
    pub fn new(
        be: &B,
        name: &str,
        level: &GraphLevel,
        slices: usize,
        c_in: usize,
        c_out: usize,
        rng: &mut Rng,
    ) -> Result<Self> {
        let n = level.nodes;
        Ok(GraphConv {
            linear: Linear::new(be, &format!("{name}.linear"), c_in, slices * c_out, rng)?,
            importance: Param::from_vec(
                be,
                format!("{name}.importance"),
                &vec![1.0; slices * n * n],
                &[slices, n, n],
            )?,
            adjacency: be.from_slice(&level.hop_adjacency(slices), &[slices, n, n])?,
            nodes: n,
            c_out,
        })
    }

    /// x [B, T, N, C_in] → [B, T, N, C_out].
    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<(B::Tensor, GraphConvCache<B>)> {
        let s = x.shape();
        if s.len() != 4 || s[2] != self.nodes {
            return Err(Error::shape(
                "graph conv",
                format!("input {s:?}, expected [B, T, {}, C]", self.nodes),
            ));
        }
        let (h, linear) = self.linear.forward(be, x)?;
        let mixed_input = be.reshape(&h, &[s[0] * s[1], self.nodes, h.shape()[3]])?;
        let y = be.graph_mix(&mixed_input, &self.adjacency, &self.importance.value)?;
        let shape = [s[0], s[1], self.nodes, self.c_out];
        Ok((be.reshape(&y, &shape)?, GraphConvCache { linear, mixed_input, shape }))
    }

    pub fn backward(&self, be: &B, c: &GraphConvCache<B>, dy: &B::Tensor) -> Result<B::Tensor> {
        let [b, t, n, co] = c.shape;
        let dy = be.reshape(dy, &[b * t, n, co])?;
        let d_mixed = be.graph_mix_backward(
            &c.mixed_input,
            &self.adjacency,
            &self.importance.value,
            &dy,
            Some(&self.importance.grad),
        )?;
        let d_h = be.reshape(&d_mixed, &[b, t, n, c.mixed_input.shape()[2]])?;
        self.linear.backward(be, &c.linear, &d_h)
    }
}

impl<B: Backend> ParamSet<B> for GraphConv<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        self.linear.visit_params(f);
        f(&self.importance);
    }
}

/// Group-average pooling from one level to the next (no parameters).
pub struct GraphPool<B: Backend> {
    matrix: B::Tensor,
    ones: B::Tensor,
    nodes_in: usize,
    nodes_out: usize,
}

impl<B: Backend> GraphPool<B> {
    pub fn new(be: &B, to: &GraphLevel) -> Result<Self> {
        let (n_out, n_in) = (to.nodes, to.pooled_from.len());
        Ok(GraphPool {
            matrix: be.from_slice(&to.pool_matrix(), &[1, n_out, n_in])?,
            ones: be.from_slice(&vec![1.0; n_out * n_in], &[1, n_out, n_in])?,
            nodes_in: n_in,
            nodes_out: n_out,
        })
    }
    /// [B, T, N_in, C] → [B, T, N_out, C].
    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<B::Tensor> {
        let s = x.shape().to_vec();
        let y = be.graph_mix(
            &be.reshape(x, &[s[0] * s[1], self.nodes_in, s[3]])?,
            &self.matrix,
            &self.ones,
        )?;
        be.reshape(&y, &[s[0], s[1], self.nodes_out, s[3]])
    }
    pub fn backward(&self, be: &B, input_shape: &[usize], dy: &B::Tensor) -> Result<B::Tensor> {
        let s = input_shape;
        let x_like = be.zeros(&[s[0] * s[1], self.nodes_in, s[3]])?;
        let dx = be.graph_mix_backward(
            &x_like,
            &self.matrix,
            &self.ones,
            &be.reshape(dy, &[s[0] * s[1], self.nodes_out, s[3]])?,
            None,
        )?;
        be.reshape(&dx, s)
    }
}

/// A temporal conv applied to every node separately: [B, T, N, C] → [B, T, N, C_out].
pub struct NodeTemporalConv<B: Backend> {
    pub conv: Conv1d<B>,
}

pub struct NodeTemporalConvCache<B: Backend> {
    conv: Conv1dCache<B>,
    shape: [usize; 4],
}

impl<B: Backend> NodeTemporalConv<B> {
    pub fn new(
        be: &B,
        name: &str,
        c_in: usize,
        c_out: usize,
        kernel: usize,
        rng: &mut Rng,
    ) -> Result<Self> {
        Ok(NodeTemporalConv {
            conv: Conv1d::new(
                be,
                name,
                c_in,
                c_out,
                kernel,
                Conv1dSpec::new(Padding::Reflect),
                rng,
            )?,
        })
    }
    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<(B::Tensor, NodeTemporalConvCache<B>)> {
        let s = x.shape().to_vec();
        let (b, t, n, c) = (s[0], s[1], s[2], s[3]);
        // [B, T, N·C] → [B, N·C, T] is [B·N, C, T]: channels-first per node, as conv1d wants
        let xt =
            be.reshape(&be.transpose_last2(&be.reshape(x, &[b, t, n * c])?)?, &[b * n, c, t])?;
        let (y, conv) = self.conv.forward(be, &xt)?;
        let co = y.shape()[1];
        let y = be.transpose_last2(&be.reshape(&y, &[b, n * co, t])?)?;
        Ok((be.reshape(&y, &[b, t, n, co])?, NodeTemporalConvCache { conv, shape: [b, t, n, c] }))
    }
    pub fn backward(
        &self,
        be: &B,
        cache: &NodeTemporalConvCache<B>,
        dy: &B::Tensor,
    ) -> Result<B::Tensor> {
        let [b, t, n, c] = cache.shape;
        let co = dy.shape()[3];
        let dyt =
            be.reshape(&be.transpose_last2(&be.reshape(dy, &[b, t, n * co])?)?, &[b * n, co, t])?;
        let dx = self.conv.backward(be, &cache.conv, &dyt)?;
        let dx = be.transpose_last2(&be.reshape(&dx, &[b, n * c, t])?)?;
        be.reshape(&dx, &[b, t, n, c])
    }
}

impl<B: Backend> ParamSet<B> for NodeTemporalConv<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        self.conv.visit_params(f);
    }
}

const LEAKY: ActivationLayer = ActivationLayer(Activation::LeakyRelu(0.2));

/// graph conv → temporal conv → (instance norm over time) → LeakyReLU(0.2).
pub struct GcnBlock<B: Backend> {
    pub graph: GraphConv<B>,
    pub temporal: NodeTemporalConv<B>,
    pub instance_norm: bool,
}

pub struct GcnBlockCache<B: Backend> {
    graph: GraphConvCache<B>,
    temporal: NodeTemporalConvCache<B>,
    /// (input, mean, rstd) of the instance norm
    norm: Option<(B::Tensor, B::Tensor, B::Tensor)>,
    leaky: ActivationCache<B>,
}

impl<B: Backend> GcnBlock<B> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        be: &B,
        name: &str,
        level: &GraphLevel,
        slices: usize,
        c_in: usize,
        c_out: usize,
        kernel: usize,
        instance_norm: bool,
        rng: &mut Rng,
    ) -> Result<Self> {
        Ok(GcnBlock {
            graph: GraphConv::new(be, &format!("{name}.graph"), level, slices, c_in, c_out, rng)?,
            temporal: NodeTemporalConv::new(
                be,
                &format!("{name}.temporal"),
                c_out,
                c_out,
                kernel,
                rng,
            )?,
            instance_norm,
        })
    }
    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<(B::Tensor, GcnBlockCache<B>)> {
        let (h, graph) = self.graph.forward(be, x)?;
        let (h, temporal) = self.temporal.forward(be, &h)?;
        let s = h.shape().to_vec();
        let (h, norm) = if self.instance_norm {
            let flat = be.reshape(&h, &[s[0], s[1], s[2] * s[3]])?;
            let (y, mean, rstd) = be.instance_norm(&flat, 1e-5)?;
            (be.reshape(&y, &s)?, Some((flat, mean, rstd)))
        } else {
            (h, None)
        };
        let (y, leaky) = LEAKY.forward(be, &h)?;
        Ok((y, GcnBlockCache { graph, temporal, norm, leaky }))
    }
    pub fn backward(&self, be: &B, c: &GcnBlockCache<B>, dy: &B::Tensor) -> Result<B::Tensor> {
        let mut d = LEAKY.backward(be, &c.leaky, dy)?;
        if let Some((x, mean, rstd)) = &c.norm {
            let s = d.shape().to_vec();
            d = be.reshape(
                &be.instance_norm_backward(x, mean, rstd, &be.reshape(&d, x.shape())?)?,
                &s,
            )?;
        }
        let d = self.temporal.backward(be, &c.temporal, &d)?;
        self.graph.backward(be, &c.graph, &d)
    }
}

impl<B: Backend> ParamSet<B> for GcnBlock<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        self.graph.visit_params(f);
        self.temporal.visit_params(f);
    }
}
