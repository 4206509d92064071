//! A whole model's training, GPU against CPU, from identical initialisation and data.
mod common;
use common::{assert_close, cpu, gpu, random};
use gpu_style::backend::Backend;
use gpu_style::demo::{self, DemoOptions};
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::nn::ParamSet;

/// One forward/backward: the loss and every parameter's gradient.
fn loss_and_grads<B: Backend>(be: &B) -> (f32, Vec<(String, Vec<f32>)>) {
    let net = ContactNet::new(be, ContactNetConfig::tiny(), 5).unwrap();
    let (bs, time) = (4, 33);
    let hip = be.from_slice(&random(1, bs * 3 * time, -2.0, 2.0), &[bs, 3, time]).unwrap();
    let labels: Vec<f32> =
        random(2, bs * 2 * time, 0.0, 1.0).iter().map(|x| (*x > 0.5) as u8 as f32).collect();
    let labels = be.from_slice(&labels, &[bs, 2, time]).unwrap();
    net.zero_grads(be).unwrap();
    let (pred, cache) = net.forward(be, &hip).unwrap();
    let loss = be.bce(&pred, &labels).unwrap();
    let d = be.bce_backward(&pred, &labels, 1.0).unwrap();
    net.backward(be, &cache, &d).unwrap();
    let grads =
        net.params().iter().map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap())).collect();
    (be.to_vec(&loss).unwrap()[0], grads)
}

#[test]
fn one_step_loss_and_every_grad_match() {
    let (lg, gg) = loss_and_grads(gpu());
    let (lc, gc) = loss_and_grads(&cpu());
    assert_close("loss", &[lg], &[lc], 1e-5, 1e-6);
    for ((name, g), (_, c)) in gg.iter().zip(&gc) {
        assert_close(name, g, c, 1e-3, 1e-5);
    }
}

/// 50 AdamW steps of the small conv net on both backends. Tolerance: each logged loss agrees
/// within 1e-3 relative (plus 1e-4 absolute). f32 reassociation differs between the backends, and
/// the difference grows through training; measured here it stays far below this.
#[test]
fn fifty_steps_loss_curves_match() {
    let opts = DemoOptions {
        config: ContactNetConfig::tiny(),
        steps: 50,
        batch: 8,
        frames: 33,
        seed: 9,
        log_every: 1,
        ..DemoOptions::default()
    };
    let g = demo::run(gpu(), &opts, |_, _| {}).unwrap();
    let c = demo::run(&cpu(), &opts, |_, _| {}).unwrap();
    assert_eq!(g.losses.len(), 50);
    let gl: Vec<f32> = g.losses.iter().map(|l| l.1).collect();
    let cl: Vec<f32> = c.losses.iter().map(|l| l.1).collect();
    assert_close("loss curve", &gl, &cl, 1e-3, 1e-4);
    let max_rel = gl.iter().zip(&cl).map(|(a, b)| ((a - b) / b).abs()).fold(0.0f32, f32::max);
    eprintln!("max relative loss difference over 50 steps: {max_rel:e}");
    assert!(gl[49] < gl[0], "training lowered the loss: {} → {}", gl[0], gl[49]);
}
