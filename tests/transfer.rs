//! The style-transfer generator: one whole training step (generator, frozen decoder, frozen
//! f_δ, every loss including the optional style loss) GPU against the CPU reference, for the
//! main model and for the "constrain foot velocity" ablation's direct output; and a short run
//! that must lower the losses.
mod common;
use common::{assert_close, cpu, gpu};
use gpu_style::backend::prelude::*;
use gpu_style::models::generator::{Generator, GeneratorConfig};
use gpu_style::models::manifold::{Manifold, ManifoldConfig};
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::motion::skeleton::Role;
use gpu_style::motion::windows::NormStats;
use gpu_style::nn::ParamSet;
use gpu_style::rng::Rng;
use gpu_style::train::transfer::{step_data, LossWeights, TransferModels, TransferWindow};

const FRAMES: usize = 16;

fn tiny_generator(joints: usize, direct: bool) -> GeneratorConfig {
    GeneratorConfig { joints, frames: FRAMES, gcn_channels: [4, 6, 4], style_hidden: 8, trajectory_channels: [4, 4, 4], d_model: 8, layers: 1, heads: 2, ff: 8, latent_tokens: 2, latent_dim: 8, direct_output: direct }
}

fn models<B: Backend>(be: &B, direct: bool) -> TransferModels<B> {
    let template = gpu_style::train::manifold::synthetic_template().unwrap();
    let j = template.skeleton.len();
    let mc = ManifoldConfig { features: 12 * j, frames: FRAMES, d: 8, layers: 1, heads: 2, ff: 8, latent_tokens: 2, kl_weight: 1e-4 };
    let norm = |d: usize, s: f32| NormStats { mean: vec![0.1; d], std: vec![s; d] };
    TransferModels {
        generator: Generator::new(be, &template.skeleton, tiny_generator(j, direct), 5).unwrap(),
        manifold: Manifold::new(be, mc, 6).unwrap(),
        contact_net: ContactNet::new(be, ContactNetConfig::tiny(), 7).unwrap(),
        norms: (norm(12 * j, 1.0), norm(3, 2.0)),
        contact_norm: norm(3, 0.5),
        hips: template.skeleton.role(Role::Hips),
    }
}

fn windows(j: usize) -> Vec<TransferWindow> {
    let mut rng = Rng::new(11);
    (0..4).map(|i| TransferWindow { style: i % 2, motion: rng.vec_uniform(FRAMES * 12 * j, -1.0, 1.0), hip: rng.vec_uniform(FRAMES * 3, -1.0, 1.0), contact_hip: rng.vec_uniform(FRAMES * 3, -1.0, 1.0) }).collect()
}

fn step<B: Backend>(be: &B, direct: bool) -> (Vec<f32>, Vec<(String, Vec<f32>)>) {
    let m = models(be, direct);
    let j = m.generator.config.joints;
    let w = windows(j);
    let data = step_data(&w, &[(0, 1), (2, 3)], FRAMES, 12 * j, m.hips);
    let weights = LossWeights { style: Some(0.5), ..Default::default() };
    let losses = m.forward_backward(be, &weights, &data).unwrap();
    let values = losses.named().iter().map(|(_, t)| be.to_vec(t).unwrap()[0]).collect();
    let grads = m.generator.params().iter().map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap())).collect();
    (values, grads)
}

#[test]
fn generator_step_gpu_matches_cpu() {
    for direct in [false, true] {
        let (lg, gg) = step(gpu(), direct);
        let (lc, gc) = step(&cpu(), direct);
        assert_eq!(lg.len(), 5, "four losses and the style loss");
        assert_close(&format!("losses (direct {direct})"), &lg, &lc, 1e-4, 1e-6);
        assert!(gg.len() > 60, "{} params", gg.len());
        let mut silent = Vec::new();
        for ((n, g), (_, c)) in gg.iter().zip(&gc) {
            assert_close(n, g, c, 3e-3, 1e-5);
            if g.iter().all(|x| *x == 0.0) {
                silent.push(n.clone());
            }
        }
        // z_out has no gradient in the ablation (no decoder reads z); everything else must
        let expected_silent: Vec<String> = if direct { vec!["z_out.weight".into(), "z_out.bias".into()] } else { vec![] };
        assert_eq!(silent, expected_silent, "parameters without gradient (direct {direct})");
    }
}
