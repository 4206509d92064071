//! `gpu-style bench`: the measuring stick. Every figure is measured in this run, with its
//! baseline (the CPU reference, or PyTorch when installed) measured beside it on the same machine.
use std::time::Instant;

use serde::Serialize;

use crate::backend::prelude::*;
use crate::backend::{Conv1dSpec, InputGrad, Padding, Transpose};
use crate::error::Result;
use crate::models::{ContactNet, ContactNetConfig};
use crate::optim::adamw::AdamWConfig;
use crate::optim::AdamW;
use crate::rng::Rng;

/// One kernel family at one shape: throughput on the GPU and on the CPU reference.
#[derive(Clone, Debug, Serialize)]
pub struct KernelFigure {
    pub family: String,
    pub shape: String,
    /// "GFLOP/s" or "GB/s"
    pub unit: &'static str,
    pub gpu: f64,
    pub cpu_reference: Option<f64>,
    pub gpu_over_cpu: Option<f64>,
}

/// Seconds per call of `f`: one warm-up call (pipeline compiles), then calls until `min_secs`
/// have passed or `max_iters` are done; the backend is finished before the clock stops.
pub fn seconds_per_call<B: Backend>(
    be: &B,
    min_secs: f64,
    max_iters: usize,
    mut f: impl FnMut() -> Result<()>,
) -> Result<f64> {
    f()?;
    be.finish()?;
    let start = Instant::now();
    let mut n = 0;
    while n < max_iters.max(1) {
        f()?;
        n += 1;
        // check the clock only after finishing a batch, so that recording stays asynchronous
        if n % 4 == 0 || n == max_iters {
            be.finish()?;
            if start.elapsed().as_secs_f64() >= min_secs {
                break;
            }
        }
    }
    be.finish()?;
    Ok(start.elapsed().as_secs_f64() / n as f64)
}

fn random_tensor<B: Backend>(be: &B, shape: &[usize], seed: u64) -> Result<B::Tensor> {
    let n = shape.iter().product();
    be.from_slice(&Rng::new(seed).vec_uniform(n, -1.0, 1.0), shape)
}

/// A matmul case: (label, m, k, n, ta, tb).
pub type MatmulCase = (&'static str, usize, usize, usize, Transpose, Transpose);

pub fn matmul_cases(quick: bool) -> Vec<MatmulCase> {
    use Transpose::*;
    let mut v: Vec<MatmulCase> =
        vec![("square", 256, 256, 256, No, No), ("square", 512, 512, 512, No, No)];
    if !quick {
        v.push(("square", 1024, 1024, 1024, No, No));
    }
    // the shapes of the models: rows = batch 32 × 60 frames
    v.push(("linear x·Wᵀ (1920 rows, 256→256)", 1920, 256, 256, No, Yes));
    v.push(("linear dW = dyᵀ·x (256→256)", 256, 1920, 256, Yes, No));
    v.push(("feed-forward (1920 rows, 256→1024)", 1920, 256, 1024, No, Yes));
    v
}

pub fn matmul_gflops<B: Backend>(be: &B, c: &MatmulCase, budget: f64) -> Result<f64> {
    let (_, m, k, n, ta, tb) = *c;
    batched_matmul_gflops(be, 1, m, k, n, ta, tb, budget)
}

/// GFLOP/s of `batch` independent matmuls op(A)·op(B) in one call (2-D operands for batch 1).
#[allow(clippy::too_many_arguments)]
pub fn batched_matmul_gflops<B: Backend>(
    be: &B,
    batch: usize,
    m: usize,
    k: usize,
    n: usize,
    ta: Transpose,
    tb: Transpose,
    budget: f64,
) -> Result<f64> {
    let (a_dims, b_dims) = (
        if ta == Transpose::No { [m, k] } else { [k, m] },
        if tb == Transpose::No { [k, n] } else { [n, k] },
    );
    let with_batch = |d: [usize; 2]| if batch == 1 { d.to_vec() } else { vec![batch, d[0], d[1]] };
    let a = random_tensor(be, &with_batch(a_dims), 1)?;
    let b = random_tensor(be, &with_batch(b_dims), 2)?;
    let s = seconds_per_call(be, budget, 50, || be.matmul(&a, ta, &b, tb, None).map(|_| ()))?;
    Ok(2.0 * (batch * m * n * k) as f64 / s / 1e9)
}

/// conv1d forward (and forward + backward) at the contact net's shapes.
pub fn conv_gflops<B: Backend>(
    be: &B,
    batch: usize,
    cin: usize,
    cout: usize,
    time: usize,
    k: usize,
    backward: bool,
    budget: f64,
) -> Result<f64> {
    let spec = Conv1dSpec::new(Padding::Reflect);
    let x = random_tensor(be, &[batch, cin, time], 3)?;
    let w = random_tensor(be, &[cout, cin, k], 4)?;
    let bias = random_tensor(be, &[cout], 5)?;
    let dy = random_tensor(be, &[batch, cout, time], 6)?;
    let dw = be.zeros(&[cout, cin, k])?;
    let db = be.zeros(&[cout])?;
    let s = seconds_per_call(be, budget, 50, || {
        let (_, saved) = be.conv1d_saving(&x, &w, Some(&bias), spec)?;
        if backward {
            be.conv1d_backward(
                &x,
                saved.as_ref(),
                &w,
                &dy,
                spec,
                Some(&dw),
                Some(&db),
                InputGrad::New,
            )?;
        }
        Ok(())
    })?;
    let flops = 2.0 * (batch * cout * time * cin * k) as f64 * if backward { 3.0 } else { 1.0 };
    Ok(flops / s / 1e9)
}

/// Multi-head self-attention (`nn::attention`, projections included), forward and backward, on
/// [batch, t, d]: GFLOP/s counting the four projections (4·2·B·T·d² forward), the scores and
/// the weighted sum (2·2·B·T²·d forward), and twice each for the backward.
pub fn attention_gflops<B: Backend>(
    be: &B,
    batch: usize,
    t: usize,
    d: usize,
    heads: usize,
    budget: f64,
) -> Result<f64> {
    use crate::nn::attention::MultiHeadAttention;
    let mha = MultiHeadAttention::new(be, "bench", d, heads, &mut crate::rng::Rng::new(1))?;
    let x = random_tensor(be, &[batch, t, d], 20)?;
    let dy = random_tensor(be, &[batch, t, d], 21)?;
    let s = seconds_per_call(be, budget, 50, || {
        let (_, cache) = mha.forward(be, &x, &x, None)?;
        mha.backward(be, &cache, &dy).map(|_| ())
    })?;
    let forward = 8.0 * (batch * t * d * d) as f64 + 4.0 * (batch * t * t * d) as f64;
    Ok(3.0 * forward / s / 1e9)
}

/// Layer norm forward and backward over [rows, d]: GB/s (x read twice and dy once, y and dx
/// written once each).
pub fn layer_norm_gbps<B: Backend>(be: &B, rows: usize, d: usize, budget: f64) -> Result<f64> {
    let ln = crate::nn::norm::LayerNorm::new(be, "bench", d)?;
    let x = random_tensor(be, &[rows, d], 22)?;
    let dy = random_tensor(be, &[rows, d], 23)?;
    let s = seconds_per_call(be, budget, 100, || {
        let (_, cache) = ln.forward(be, &x)?;
        ln.backward(be, &cache, &dy).map(|_| ())
    })?;
    Ok(20.0 * (rows * d) as f64 / s / 1e9)
}

/// Skeleton-graph mixing (the node half of a graph conv) forward and backward with the edge
/// importance gradient, on `rows` rows of the synthetic skeleton's joints: GFLOP/s of the dense
/// count 2·R·K·N²·C per pass, three passes.
pub fn graph_mix_gflops<B: Backend>(
    be: &B,
    rows: usize,
    slices: usize,
    channels: usize,
    budget: f64,
) -> Result<f64> {
    let template = crate::motion::synth::template_clip()?;
    let graph = crate::nn::gcn::SkeletonGraph::new(&template.skeleton);
    let level = &graph.levels[0];
    let n = template.skeleton.len();
    let adjacency = be.from_slice(&level.hop_adjacency(slices), &[slices, n, n])?;
    let importance = be.from_slice(&vec![1.0; slices * n * n], &[slices, n, n])?;
    let d_importance = be.zeros(&[slices, n, n])?;
    let x = random_tensor(be, &[rows, n, slices * channels], 24)?;
    let dy = random_tensor(be, &[rows, n, channels], 25)?;
    let s = seconds_per_call(be, budget, 50, || {
        be.graph_mix(&x, &adjacency, &importance)?;
        be.graph_mix_backward(&x, &adjacency, &importance, &dy, Some(&d_importance)).map(|_| ())
    })?;
    Ok(3.0 * 2.0 * (rows * slices * n * n * channels) as f64 / s / 1e9)
}

/// Forward kinematics of the features (`nn::kinematics`) forward and backward, on `frames`
/// frames of the synthetic skeleton: million frames per second.
pub fn fk_mframes_per_s<B: Backend>(be: &B, frames: usize, budget: f64) -> Result<f64> {
    let template = crate::motion::synth::template_clip()?;
    let fk = crate::nn::kinematics::ForwardKinematics::new(be, &template.skeleton, None)?;
    let j = template.skeleton.len();
    let x = random_tensor(be, &[frames, 12 * j], 26)?;
    let dp = random_tensor(be, &[frames, j, 3], 27)?;
    let s = seconds_per_call(be, budget, 50, || {
        let (_, cache) = fk.forward(be, &x)?;
        fk.backward(be, &cache, &dp).map(|_| ())
    })?;
    Ok(frames as f64 / s / 1e6)
}

/// Elementwise add: GB/s moved (two reads, one write).
pub fn add_gbps<B: Backend>(be: &B, n: usize, budget: f64) -> Result<f64> {
    let a = random_tensor(be, &[n], 7)?;
    let b = random_tensor(be, &[n], 8)?;
    let s = seconds_per_call(be, budget, 100, || be.add(&a, &b).map(|_| ()))?;
    Ok(12.0 * n as f64 / s / 1e9)
}

/// Milliseconds per f_δ training step (forward, BCE, backward, AdamW; no readback).
pub fn contact_train_step_ms<B: Backend>(
    be: &B,
    batch: usize,
    frames: usize,
    budget: f64,
) -> Result<f64> {
    let net = ContactNet::new(be, ContactNetConfig::paper(), 1)?;
    let mut opt = AdamW::new(be, &net, AdamWConfig::new(1e-4, 1e-2))?;
    let hip = random_tensor(be, &[batch, 3, frames], 9)?;
    let labels: Vec<f32> = Rng::new(10)
        .vec_uniform(batch * 2 * frames, 0.0, 1.0)
        .iter()
        .map(|v| (*v > 0.5) as u8 as f32)
        .collect();
    let labels = be.from_slice(&labels, &[batch, 2, frames])?;
    let s = seconds_per_call(be, budget, 200, || {
        net.train_step(be, &mut opt, &hip, &labels).map(|_| ())
    })?;
    Ok(s * 1e3)
}

/// Milliseconds for one f_δ forward of one clip, including the upload and the readback.
pub fn contact_inference_ms<B: Backend>(be: &B, frames: usize, budget: f64) -> Result<f64> {
    let net = ContactNet::new(be, ContactNetConfig::paper(), 1)?;
    let hip = Rng::new(11).vec_uniform(3 * frames, -1.0, 1.0);
    let s = seconds_per_call(be, budget, 200, || {
        let x = be.from_slice(&hip, &[1, 3, frames])?;
        let (y, _) = net.forward(be, &x)?;
        be.to_vec(&y).map(|_| ())
    })?;
    Ok(s * 1e3)
}

/// The manifold the benchmarks time and the PyTorch baseline mirrors: the small preset (or the
/// paper's) on the synthetic skeleton, 64 frames, seed 1, with unit feature normalisation.
pub struct BenchManifold<B: Backend> {
    pub model: crate::models::manifold::Manifold<B>,
    pub skeleton: crate::motion::skeleton::Skeleton,
    pub norm: crate::motion::windows::NormStats,
}

pub const BENCH_MANIFOLD_FRAMES: usize = 64;

impl<B: Backend> BenchManifold<B> {
    pub fn new(be: &B) -> Result<Self> {
        Self::of_preset(be, false)
    }

    /// The small preset, or with `paper` the paper's (d = 256, 9 layers).
    pub fn of_preset(be: &B, paper: bool) -> Result<Self> {
        use crate::models::manifold::{Manifold, ManifoldConfig};
        let skeleton = crate::motion::synth::template_clip()?.skeleton;
        let (f, t) = (skeleton.len() * 12, BENCH_MANIFOLD_FRAMES);
        let cfg = if paper { ManifoldConfig::paper(f, t) } else { ManifoldConfig::small(f, t) };
        let norm = crate::motion::windows::NormStats {
            mean: vec![0.0; cfg.features],
            std: vec![1.0; cfg.features],
        };
        Ok(BenchManifold { model: Manifold::new(be, cfg, 1)?, skeleton, norm })
    }
}

/// Milliseconds per manifold training step ([`BenchManifold`], batch × 64 frames: encode,
/// reparameterise, decode, SmoothL1 + KL + the joint-position, joint-velocity and foot-contact
/// terms through FK, backward, AdamW).
pub fn manifold_train_step_ms<B: Backend>(be: &B, batch: usize, budget: f64) -> Result<f64> {
    let mut step = manifold_trainer(be, batch, false)?;
    let s = seconds_per_call(be, budget, 50, &mut step)?;
    Ok(s * 1e3)
}

/// One training step of [`BenchManifold`] (small or paper preset) on fixed random windows of
/// `batch` × 64 frames, as a closure that runs one more step each call.
pub fn manifold_trainer<B: Backend>(
    be: &B,
    batch: usize,
    paper: bool,
) -> Result<impl FnMut() -> Result<()> + '_> {
    use crate::models::manifold::PositionTerm;
    let BenchManifold { model: m, skeleton, norm } = BenchManifold::of_preset(be, paper)?;
    let (t, f) = (BENCH_MANIFOLD_FRAMES, m.config.features);
    let position = PositionTerm::new(be, &skeleton, &norm, &m.config)?;
    let mut opt = AdamW::new(be, &m, AdamWConfig::new(1e-4, 1e-2))?;
    let motion_host = Rng::new(12).vec_uniform(batch * t * f, -1.0, 1.0);
    let motion = be.from_slice(&motion_host, &[batch, t, f])?;
    let hip = random_tensor(be, &[batch, t, 3], 13)?;
    // unit-normalised random features: some feet fall under Eq. 2's thresholds
    let contacts = position.foot_contacts(be, &motion_host, batch, t)?;
    let mut seed = 0;
    Ok(move || {
        seed += 1;
        m.train_step(be, &mut opt, &motion, &hip, seed, Some(&position), contacts.as_ref())
            .map(|_| ())
    })
}

/// The paper manifold preset trained for a number of steps: what `scripts/gpu-check.sh`
/// reports for a real GPU.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PaperManifoldFigure {
    pub steps: usize,
    pub batch: usize,
    pub frames: usize,
    /// the first step alone: pipeline compilation and first allocations
    pub first_step_ms: f64,
    /// mean over the steps after the first, each finished on the device
    pub ms_per_step: f64,
    pub windows_per_s: f64,
    /// the most device memory the buffer pool held during the steps (tensors, weights, AdamW
    /// moments; pipelines and staging buffers come on top)
    pub peak_device_mib: f64,
}

/// [`PaperManifoldFigure`] on the GPU backend: `steps` (≥ 2) steps of `batch` windows.
pub fn paper_manifold_training(
    be: &crate::backend::gpu::GpuBackend,
    batch: usize,
    steps: usize,
) -> Result<PaperManifoldFigure> {
    let steps = steps.max(2);
    be.reset_pool_peak();
    let mut step = manifold_trainer(be, batch, true)?;
    let first = std::time::Instant::now();
    step()?;
    be.finish()?;
    let first_step_ms = first.elapsed().as_secs_f64() * 1e3;
    let rest = std::time::Instant::now();
    for _ in 1..steps {
        step()?;
    }
    be.finish()?;
    let ms_per_step = rest.elapsed().as_secs_f64() * 1e3 / (steps - 1) as f64;
    drop(step);
    Ok(PaperManifoldFigure {
        steps,
        batch,
        frames: BENCH_MANIFOLD_FRAMES,
        first_step_ms,
        ms_per_step,
        windows_per_s: batch as f64 / (ms_per_step / 1e3),
        peak_device_mib: be.pool_stats().bytes_peak as f64 / (1 << 20) as f64,
    })
}

/// Milliseconds for one manifold decode of a 64-frame window ([`BenchManifold`]): hip signal and
/// z uploaded, features read back.
pub fn manifold_decode_ms<B: Backend>(be: &B, budget: f64) -> Result<f64> {
    let m = BenchManifold::new(be)?.model;
    let [zt, zd] = m.config.latent_shape();
    let t = BENCH_MANIFOLD_FRAMES;
    let (hip, z) =
        (Rng::new(14).vec_uniform(t * 3, -1.0, 1.0), Rng::new(15).vec_uniform(zt * zd, -1.0, 1.0));
    let s = seconds_per_call(be, budget, 100, || {
        let (y, _) =
            m.decode(be, &be.from_slice(&hip, &[1, t, 3])?, &be.from_slice(&z, &[1, zt, zd])?)?;
        be.to_vec(&y).map(|_| ())
    })?;
    Ok(s * 1e3)
}

/// Random-initialised transfer models (small presets) on the synthetic skeleton, 64 frames.
pub fn transfer_models<B: Backend>(be: &B) -> Result<crate::models::bundle::TransferModels<B>> {
    use crate::models::generator::{Generator, GeneratorConfig};
    use crate::models::manifold::{Manifold, ManifoldConfig};
    use crate::motion::windows::NormStats;
    let template = crate::motion::synth::template_clip()?;
    let j = template.skeleton.len();
    let mc = ManifoldConfig::small(12 * j, 64);
    let gc = GeneratorConfig::small(j, 64, mc.latent_tokens, mc.d);
    let unit = |d: usize| NormStats { mean: vec![0.0; d], std: vec![1.0; d] };
    crate::models::bundle::TransferModels::assemble(
        &template.skeleton,
        Generator::new(be, &template.skeleton, gc, 1)?,
        Manifold::new(be, mc, 2)?,
        ContactNet::new(be, ContactNetConfig::paper(), 3)?,
        ((unit(12 * j), unit(3)), unit(3)),
        None,
    )
}

/// Milliseconds per generator training step: `pairs` pairs, so 3 × pairs windows of 64 frames
/// through the generator, the frozen decoder and f_δ, with backward and AdamW.
pub fn transfer_train_step_ms<B: Backend>(be: &B, pairs: usize, budget: f64) -> Result<f64> {
    use crate::train::transfer::{
        draw_pairs, step_data, LossWeights, TrainingModels, TransferWindow,
    };
    let m = TrainingModels::new(be, transfer_models(be)?)?;
    let f = m.generator.config.features();
    let mut rng = Rng::new(14);
    let windows: Vec<TransferWindow> = (0..8)
        .map(|i| TransferWindow {
            style: i % 3,
            motion: rng.vec_uniform(64 * f, -1.0, 1.0),
            hip: rng.vec_uniform(64 * 3, -1.0, 1.0),
            contact_hip: rng.vec_uniform(64 * 3, -1.0, 1.0),
        })
        .collect();
    let mut opt = AdamW::new(be, &m.generator, AdamWConfig::new(1e-4, 1e-4))?;
    let s = seconds_per_call(be, budget, 50, || {
        let data = step_data(&windows, &draw_pairs(&windows, pairs, &mut rng), 64, f, m.hips);
        m.forward_backward(be, &LossWeights::default(), &data)?;
        opt.step(be, &m.generator).map(|_| ())
    })?;
    Ok(s * 1e3)
}

/// Milliseconds to stylise a 10 s clip (300 frames at 30 fps): features in, blended features
/// out (windows, generator, frozen decoder, readback), with the small presets, random weights;
/// the latent treated as `latent` says (`LatentOptions::DEFAULT` is what `transfer` does).
pub fn transfer_clip_ms<B: Backend>(
    be: &B,
    budget: f64,
    latent: crate::transfer::LatentOptions,
) -> Result<f64> {
    use crate::motion::synth::{self, GaitParams, SynthStyle};
    use crate::transfer::{stylise_features, PreparedClip, Sources, Weights};
    let m = transfer_models(be)?;
    let clip = |style: SynthStyle, seed: u64| -> Result<PreparedClip> {
        let c = synth::generate(style, GaitParams::for_style(style), 300, seed)?;
        Ok(PreparedClip::new(
            &style.name(),
            crate::motion::clip::Clip::from_bvh(&c.bvh, None, "synth")?,
        ))
    };
    let (content, style) = (clip(SynthStyle::Neutral, 1)?, clip(SynthStyle::Proud, 2)?);
    let src = Sources { content: &content, style: &style, contact: None, trajectory: None };
    let s = seconds_per_call(be, budget, 20, || {
        stylise_features(be, &m, &src, Weights { latent, ..Weights::new(1.0, 1.0, 1.0) })
            .map(|_| ())
    })?;
    Ok(s * 1e3)
}
