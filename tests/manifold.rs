//! The CVAE manifold: a whole forward and backward GPU against CPU (every loss, the joint-position
//! term through FK included, and every parameter's gradient), and a short run that must fit a fixed batch.
mod common;
use common::{assert_close, cpu, gpu, random};
use gpu_style::backend::prelude::*;
use gpu_style::models::manifold::{Manifold, ManifoldConfig, PositionTerm, SlipPenalty};
use gpu_style::motion::windows::NormStats;
use gpu_style::nn::kinematics::ForwardKinematics;
use gpu_style::nn::ParamSet;
use gpu_style::optim::adamw::AdamWConfig;
use gpu_style::optim::AdamW;

fn tiny() -> ManifoldConfig {
    ManifoldConfig {
        features: 24,
        frames: 6,
        d: 8,
        layers: 3,
        heads: 2,
        ff: 16,
        latent_tokens: 2,
        kl_weight: 1e-2,
        frame_level: false,
        frame_latent: 8,
        position_weight: 0.5,
        joint_velocity_weight: 0.7,
        foot_contact_weight: 0.3,
        foot_contact_penalty: SlipPenalty::Squared,
    }
}

fn batch<B: Backend>(be: &B, cfg: &ManifoldConfig, b: usize) -> (B::Tensor, B::Tensor) {
    let motion = be
        .from_slice(&planted_motion(1, b, cfg.frames, cfg.features), &[b, cfg.frames, cfg.features])
        .unwrap();
    let hip =
        be.from_slice(&random(2, b * cfg.frames * 3, -1.0, 1.0), &[b, cfg.frames, 3]).unwrap();
    (motion, hip)
}

/// Random normalised features (tiny()'s layout and [`position_term`]'s normalisation) whose
/// foot, joint 1, is planted by Eq. 2 on every other frame: its stored velocity is 0 cm (the
/// normalised value that undoes the mean 0.1) and its height 0.1 + 2·u < 10 cm.
fn planted_motion(seed: u64, b: usize, t: usize, f: usize) -> Vec<f32> {
    let mut m = random(seed, b * t * f, -1.0, 1.0);
    for frame in (0..b * t).step_by(2) {
        for c in 0..3 {
            m[frame * f + 12 + 3 + c] = -0.05;
        }
    }
    m
}

/// The joint-position term for tiny()'s two joints: a root and a child 3 cm off it, features
/// normalised by std 2 and mean 0.1.
fn position_term<B: Backend>(be: &B, cfg: &ManifoldConfig) -> PositionTerm<B> {
    let norm = NormStats { mean: vec![0.1; cfg.features], std: vec![2.0; cfg.features] };
    let fk =
        ForwardKinematics::from_rig(be, &[-1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 3.0, -0.5], Some(&norm))
            .unwrap();
    PositionTerm::with_kinematics(fk, &norm, cfg, &[1]).unwrap()
}

/// (reconstruction, KL, joint position, joint velocity, foot contact) losses and every gradient.
fn step<B: Backend>(
    be: &B,
    frame_level: bool,
    foot_contact_penalty: SlipPenalty,
) -> (Vec<f32>, Vec<(String, Vec<f32>)>) {
    let cfg = ManifoldConfig { frame_level, frame_latent: 3, foot_contact_penalty, ..tiny() };
    let m = Manifold::new(be, cfg.clone(), 3).unwrap();
    let (motion, hip) = batch(be, &cfg, 2);
    let term = position_term(be, &cfg);
    let contacts = term
        .foot_contacts(be, &be.to_vec(&motion).unwrap(), 2, cfg.frames)
        .unwrap()
        .expect("the batch has planted frames");
    let l = m.forward_backward(be, &motion, &hip, 17, Some(&term), Some(&contacts)).unwrap();
    let grads = m.params().iter().map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap())).collect();
    let losses = [
        &l.reconstruction,
        &l.kl,
        l.position.as_ref().unwrap(),
        l.joint_velocity.as_ref().unwrap(),
        l.foot_contact.as_ref().unwrap(),
    ]
    .iter()
    .map(|t| be.to_vec(t).unwrap()[0])
    .collect();
    (losses, grads)
}

#[test]
fn manifold_step_gpu_matches_cpu() {
    // the global-token CVAE and the frame-level variant (per-frame z, learned phase keys), and
    // the global one with the absolute foot-contact penalty
    for (frame_level, penalty) in [
        (false, SlipPenalty::Squared),
        (true, SlipPenalty::Squared),
        (false, SlipPenalty::Absolute),
    ] {
        let (lg, gg) = step(gpu(), frame_level, penalty);
        let (lc, gc) = step(&cpu(), frame_level, penalty);
        assert_close(
            "reconstruction, KL, joint position, joint velocity, foot contact",
            &lg,
            &lc,
            1e-4,
            1e-6,
        );
        assert!(lg[2] > 0.0 && lg[3] > 0.0 && lg[4] > 0.0, "the joint-position terms are {lg:?}");
        assert!(gg.len() > 40, "{} params", gg.len());
        for ((n, g), (_, c)) in gg.iter().zip(&gc) {
            assert_close(
                &format!("{n} (frame level {frame_level}, {penalty:?})"),
                g,
                c,
                2e-3,
                1e-5,
            );
            assert!(
                g.iter().any(|x| *x != 0.0),
                "{n} received no gradient (frame level {frame_level}, {penalty:?})"
            );
        }
    }
}

#[test]
fn manifold_fits_a_fixed_batch() {
    let g = gpu();
    let cfg = tiny();
    let m = Manifold::new(g, cfg.clone(), 5).unwrap();
    let mut opt = AdamW::new(g, &m, AdamWConfig::new(3e-3, 0.0)).unwrap();
    let (motion, hip) = batch(g, &cfg, 4);
    let first = g
        .to_vec(&m.train_step(g, &mut opt, &motion, &hip, 0, None, None).unwrap().reconstruction)
        .unwrap()[0];
    let mut last = first;
    for s in 1..120 {
        last = g
            .to_vec(
                &m.train_step(g, &mut opt, &motion, &hip, s, None, None).unwrap().reconstruction,
            )
            .unwrap()[0];
    }
    eprintln!("manifold reconstruction loss {first:.4} → {last:.4} in 120 steps");
    assert!(last < 0.6 * first, "{first} → {last}");
}

#[test]
fn short_manifold_training_lowers_the_reconstruction_error() {
    use gpu_style::eval::sets::{synthetic_clips, ManifoldSet};
    use gpu_style::motion::synth::template_clip as synthetic_template;
    use gpu_style::train::manifold::{self, TrainOptions};
    let set = ManifoldSet::new(
        synthetic_clips(4, 3).unwrap(),
        synthetic_template().unwrap(),
        "synthetic".into(),
        "ours".into(),
    )
    .unwrap();
    assert!(!set.test.is_empty() && !set.train.is_empty());
    let cfg = ManifoldConfig {
        features: set.joints * 12,
        frames: 30,
        d: 16,
        layers: 1,
        heads: 2,
        ff: 32,
        latent_tokens: 2,
        kl_weight: 1e-4,
        frame_level: false,
        frame_latent: 8,
        position_weight: 1.0,
        joint_velocity_weight: 1.0,
        foot_contact_weight: 1.0,
        foot_contact_penalty: SlipPenalty::Squared,
    };
    let dir = std::env::temp_dir().join(format!("gpu-style-manifold-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("m.safetensors");
    let opts = TrainOptions {
        epochs: 50,
        batch: 8,
        seed: 1,
        stride: 15,
        optimiser: AdamWConfig::new(3e-3, 0.0),
        out: out.clone(),
        resume: None,
        max_steps: Some(150),
        log_every: 50,
        loss_scale: gpu_style::optim::LossScale::off(),
    };
    let g = gpu();
    let untrained = Manifold::new(g, cfg.clone(), 1).unwrap();
    let before =
        gpu_style::eval::manifold_eval::evaluate(g, &untrained, &set.norms(), &set).unwrap();
    let (_, steps, _) = manifold::train(g, &set, &cfg, &opts, |_| {}).unwrap();
    assert_eq!(steps, 150);
    let (model, norms, meta) = gpu_style::models::manifold::load(g, &out).unwrap();
    assert_eq!(meta.model, "manifold");
    // resumed at its step limit, a run takes no step and leaves the weights as they were
    let at_limit = dir.join("at_limit.safetensors");
    let again = TrainOptions { resume: Some(out.clone()), out: at_limit.clone(), ..opts.clone() };
    let (_, steps_again, _) = manifold::train(g, &set, &cfg, &again, |_| {}).unwrap();
    assert_eq!(steps_again, 150, "a run resumed at its 150-step limit went on");
    let fingerprint = |p: &std::path::Path| {
        gpu_style::nn::weights::fingerprint(g, &gpu_style::models::manifold::load(g, p).unwrap().0)
            .unwrap()
    };
    assert_eq!(fingerprint(&at_limit), fingerprint(&out));
    let after = gpu_style::eval::manifold_eval::evaluate(g, &model, &norms, &set).unwrap();
    eprintln!(
        "manifold on {} synthetic test windows: rotation-based error {:.2} → {:.2} cm, position-based {:.2} → {:.2}, velocity-based {:.2} → {:.2}",
        after.windows, before.rotation.position_error_cm, after.rotation.position_error_cm, before.position.position_error_cm, after.position.position_error_cm,
        before.velocity.position_error_cm, after.velocity.position_error_cm
    );
    assert!(after.windows > 0);
    for (b, a) in [
        (before.rotation, after.rotation),
        (before.position, after.position),
        (before.velocity, after.velocity),
    ] {
        assert!(
            a.position_error_cm.is_finite() && a.position_error_cm < 0.8 * b.position_error_cm,
            "{} → {}",
            b.position_error_cm,
            a.position_error_cm
        );
    }
    // a manifold of another skeleton's width is refused by name, not at a kernel's shape check
    let other =
        Manifold::new(g, ManifoldConfig { features: (set.joints + 3) * 12, ..cfg.clone() }, 1)
            .unwrap();
    let err = gpu_style::eval::manifold_eval::evaluate(g, &other, &set.norms(), &set)
        .expect_err("a 3-joint-wider manifold was evaluated")
        .to_string();
    assert!(
        err.contains(&format!("{} joints", set.joints + 3))
            && err.contains(&format!("{} joints", set.joints)),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn joint_position_terms_match_finite_differences() {
    // the three FK terms' gradient dL/dy (L = w_p·position + w_v·velocity + w_c·foot contact)
    // on the CPU reference
    let be = cpu();
    // the foot-contact term is in cm² (or cm) of displacements of a few cm: a small weight keeps
    // L small enough for f32 differences to resolve its gradient. The absolute penalty's kink
    // at 0 is not hit: y is random, so no decoded displacement equals the target's.
    for foot_contact_penalty in [SlipPenalty::Squared, SlipPenalty::Absolute] {
        let cfg = ManifoldConfig { foot_contact_weight: 0.05, foot_contact_penalty, ..tiny() };
        let term = position_term(&be, &cfg);
        let (b, t, f) = (2, 4, cfg.features);
        let y0 = random(40, b * t * f, -1.0, 1.0);
        let target_host = planted_motion(41, b, t, f);
        let target = be.from_slice(&target_host, &[b, t, f]).unwrap();
        let contacts = term
            .foot_contacts(&be, &target_host, b, t)
            .unwrap()
            .expect("the target has planted frames");
        let loss = |y: &[f32]| {
            let l = term
                .forward_backward(
                    &be,
                    &be.from_slice(y, &[b, t, f]).unwrap(),
                    &target,
                    Some(&contacts),
                )
                .unwrap();
            let value = |x: &_| be.to_vec(x).unwrap()[0];
            vec![
                cfg.position_weight * value(&l.position)
                    + cfg.joint_velocity_weight * value(&l.velocity)
                    + cfg.foot_contact_weight * value(l.foot_contact.as_ref().unwrap()),
            ]
        };
        let d_y = term
            .forward_backward(
                &be,
                &be.from_slice(&y0, &[b, t, f]).unwrap(),
                &target,
                Some(&contacts),
            )
            .unwrap()
            .d_y;
        // L is a mean over few elements, so its gradient is small: compare 100·L, so that the
        // check's absolute tolerance (2e-3) is small against it
        let scaled: Vec<f32> = be.to_vec(&d_y).unwrap().iter().map(|g| 100.0 * g).collect();
        assert!(
            scaled.iter().map(|g| g.abs()).fold(0.0, f32::max) > 0.1,
            "the gradient is too small to check"
        );
        common::fd_check(
            &format!("joint position + velocity + foot-contact terms ({foot_contact_penalty:?})"),
            1e-2,
            &y0,
            &[100.0],
            loss,
            &scaled,
        );
    }
}

#[test]
fn foot_contacts_follow_eq2_on_the_stored_velocity_and_height() {
    let be = cpu();
    let cfg = tiny();
    let term = position_term(&be, &cfg);
    let (b, t, f) = (1, 4, cfg.features);
    // normalised by mean 0.1 and std 2: −0.05 is 0 cm, 0.5 is 1.1 cm
    let mut m = vec![0.5f32; b * t * f];
    for (frame, speed, height) in [(0, -0.05, 0.0), (1, -0.05, 6.0), (2, 0.5, 0.0)] {
        for c in 0..3 {
            m[frame * f + 15 + c] = speed;
        }
        m[frame * f + 13] = height;
    }
    let c = term.foot_contacts(&be, &m, b, t).unwrap().expect("frame 0 is planted");
    // frame 0: still and low; frame 1: still but 12.1 cm up; frame 2: moving 1.1 cm a frame
    let mask = be.to_vec(&c.mask).unwrap();
    let want: Vec<f32> = (0..6)
        .flat_map(|ch| (0..3).map(move |i| if ch >= 3 && i == 0 { 1.0 } else { 0.0 }))
        .collect();
    assert_eq!(mask, want);
    assert_eq!(c.count, 3);
    let off = position_term(&be, &ManifoldConfig { foot_contact_weight: 0.0, ..cfg });
    assert!(off.foot_contacts(&be, &m, b, t).unwrap().is_none(), "weight 0 turns the term off");
}
