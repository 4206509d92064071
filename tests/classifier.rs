//! The style classifier: one training step GPU against the CPU reference (loss and every
//! gradient), and a short run that separates two synthetic styles.
mod common;
use common::{assert_close, cpu, gpu, random};
use gpu_style::backend::prelude::*;
use gpu_style::models::classifier::{ClassifierConfig, StyleClassifier};
use gpu_style::nn::ParamSet;
use gpu_style::optim::adamw::AdamWConfig;
use gpu_style::optim::AdamW;

fn config() -> ClassifierConfig {
    ClassifierConfig {
        features: 24,
        frames: 12,
        channels: 8,
        embedding: 4,
        styles: vec!["a".into(), "b".into(), "c".into()],
    }
}

fn step<B: Backend>(be: &B) -> (f32, Vec<(String, Vec<f32>)>) {
    let net = StyleClassifier::new(be, config(), 3).unwrap();
    // lr 0: the step leaves the weights, so the grads read after it are this step's
    let mut opt = AdamW::new(be, &net, AdamWConfig::new(0.0, 0.0)).unwrap();
    let x = be.from_slice(&random(1, 2 * 12 * 24, -1.0, 1.0), &[2, 12, 24]).unwrap();
    let y = be.from_slice(&[1.0, 0.0, 0.0, 0.0, 0.0, 1.0], &[2, 3]).unwrap();
    let loss = net.train_step(be, &mut opt, &x, &y).unwrap();
    (
        be.to_vec(&loss).unwrap()[0],
        net.params().iter().map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap())).collect(),
    )
}

#[test]
fn classifier_step_gpu_matches_cpu() {
    let (lg, gg) = step(gpu());
    let (lc, gc) = step(&cpu());
    assert_close("Brier", &[lg], &[lc], 1e-4, 1e-7);
    for ((n, g), (_, c)) in gg.iter().zip(&gc) {
        assert_close(n, g, c, 2e-3, 1e-6);
        assert!(g.iter().any(|x| *x != 0.0), "{n} received no gradient");
    }
}

#[test]
fn classifier_separates_synthetic_styles() {
    use gpu_style::train::classifier::{train, TrainOptions};
    let clips = gpu_style::eval::sets::synthetic_clips(3, 5).unwrap();
    let (tr, te): (Vec<_>, Vec<_>) =
        clips.iter().cloned().partition(|c| c.name.ends_with("0.bvh") || c.name.ends_with("1.bvh"));
    let out = std::env::temp_dir()
        .join(format!("gpu-style-classifier-{}.safetensors", std::process::id()));
    let opts = TrainOptions {
        frames: 32,
        steps: 60,
        batch: 16,
        lr: 1e-3,
        seed: 1,
        out: out.clone(),
        loss_scale: gpu_style::optim::LossScale::off(),
    };
    let (train_acc, test_acc) =
        train(gpu(), &tr, &te, "synthetic", "synthetic", &opts, |_| {}).unwrap();
    assert!(train_acc > 0.9 && test_acc > 0.8, "accuracy train {train_acc} test {test_acc}");
    let (net, _, meta) = gpu_style::models::classifier::load(gpu(), &out).unwrap();
    assert_eq!(net.config.styles.len(), 6);
    assert!(meta.metrics["test_window_accuracy"].as_f64().unwrap() > 0.8);
    let _ = std::fs::remove_file(out);
}
