//! AdamW and gradient clipping by global norm, GPU against CPU.
use crate::common::*;
use gpu_style::backend::{AdamWHyper, Backend, ElementwiseOps, OptimOps, TensorMeta, TensorOps};

/// Three steps on gradients multiplied by `loss_scale`, read back at `grad_scale`.
fn adamw_case<B: Backend>(be: &B, n: usize, loss_scale: f32, grad_scale: f32) -> Vec<Vec<f32>> {
    let p = t(be, 60, &[n]);
    let m = be.zeros(&[n]).unwrap();
    let v = be.zeros(&[n]).unwrap();
    for step in 1..=3 {
        let g = be.scale(&t(be, 60 + step, &[n]), loss_scale).unwrap();
        let h =
            AdamWHyper { grad_scale, ..AdamWHyper::at_step(1e-2, 1e-2, 0.9, 0.999, 1e-8, step) };
        be.adamw_step(&p, &g, &m, &v, &h).unwrap();
    }
    vec![read(be, &p), read(be, &m), read(be, &v)]
}

#[test]
fn adamw_three_steps() {
    for n in [1, 33, 257] {
        compare(
            &format!("adamw n{n}"),
            adamw_case(gpu(), n, 1.0, 1.0),
            adamw_case(&cpu(), n, 1.0, 1.0),
            1e-4,
            1e-6,
        );
    }
}

#[test]
fn adamw_unscales_the_gradients_of_a_scaled_loss() {
    // gradients of a loss scaled by 2^16, read at 2^-16: the unscaled steps, on both backends
    let s = 65536.0;
    for n in [1, 257] {
        let plain = adamw_case(&cpu(), n, 1.0, 1.0);
        compare(
            &format!("unscaled cpu n{n}"),
            adamw_case(&cpu(), n, s, 1.0 / s),
            plain.clone(),
            1e-5,
            1e-7,
        );
        compare(&format!("unscaled gpu n{n}"), adamw_case(gpu(), n, s, 1.0 / s), plain, 1e-4, 1e-6);
    }
}

fn clip_case<B: Backend>(be: &B, max_norm: f32) -> Vec<Vec<f32>> {
    let a = t(be, 70, &[7, 33]);
    let b = t(be, 71, &[257]);
    let c = t(be, 72, &[1]);
    let nc = be.clip_grad_norm(&[&a, &b, &c], max_norm).unwrap();
    vec![read(be, &nc), read(be, &a), read(be, &b), read(be, &c)]
}

#[test]
fn grad_clip_by_global_norm() {
    for max_norm in [0.5, 1e6] {
        let g = clip_case(gpu(), max_norm);
        compare(&format!("clip {max_norm}"), g.clone(), clip_case(&cpu(), max_norm), 1e-4, 1e-5);
        // the clipped norm is max_norm when clipping happened, else unchanged
        let total: f32 = g[1..].iter().flatten().map(|x| x * x).sum::<f32>().sqrt();
        let expected = g[0][0].min(max_norm);
        assert!(
            (total - expected).abs() < 1e-3 * expected.max(1.0),
            "norm after clip {total}, expected {expected}"
        );
    }
}

#[test]
fn a_scaled_step_with_overflowed_gradients_is_skipped_and_the_scale_lowered() {
    use gpu_style::nn::{Param, ParamSet};
    use gpu_style::optim::{adamw::AdamWConfig, AdamW, LossScale};
    struct One<B: Backend>(Param<B>);
    impl<B: Backend> ParamSet<B> for One<B> {
        fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
            f(&self.0)
        }
    }
    let be = gpu();
    let value = random(80, 33, -1.0, 1.0);
    // a weight whose gradient is `g`, and its optimiser
    let with_grad = |g: &[f32]| {
        let p = One(Param::from_vec(be, "w", &value, &[33]).unwrap());
        be.accumulate(&p.0.grad, &be.from_slice(g, &[33]).unwrap(), 1.0).unwrap();
        let opt = AdamW::new(be, &p, AdamWConfig::new(1e-2, 0.0)).unwrap();
        (p, opt)
    };
    let mut scale = LossScale::dynamic();
    let s = scale.scale;
    // an overflow: no step, the weights as they were, the scale halved
    let mut g = random(81, 33, -1.0, 1.0);
    g[7] = f32::INFINITY;
    let (p, mut opt) = with_grad(&g);
    assert!(!opt.step_scaled(be, &p, &mut scale).unwrap());
    assert_eq!((opt.step, scale.scale, scale.skipped), (0, s / 2.0, 1));
    assert_eq!(read(be, &p.0.value), value);
    // finite gradients of the loss times S: the step of the unscaled gradients
    let g = random(82, 33, -1.0, 1.0);
    let (scaled, mut opt) = with_grad(&g.iter().map(|x| x * scale.scale).collect::<Vec<_>>());
    assert!(opt.step_scaled(be, &scaled, &mut scale).unwrap());
    let (plain, mut opt) = with_grad(&g);
    opt.step(be, &plain).unwrap();
    assert_close("scaled step", &read(be, &scaled.0.value), &read(be, &plain.0.value), 1e-5, 1e-7);
    // a scale at its floor that still overflows: the run has diverged
    let mut floor = LossScale::dynamic();
    while floor.scale > LossScale::MIN {
        floor.update(f32::NAN).unwrap();
    }
    assert_eq!(floor.update(f32::NAN), None);
}

/// Four params of different sizes, stepped three times by the optimiser with clipping at
/// `clip`: the large one in a launch of its own, the two small ones after it gathered into one
/// launch over moments stored end to end, and the first alone.
fn optimiser_case<B: Backend>(be: &B, clip: Option<f32>) -> Vec<Vec<f32>> {
    use gpu_style::nn::{Param, ParamSet};
    use gpu_style::optim::{adamw::AdamWConfig, AdamW};
    struct Four<B: Backend>([Param<B>; 4]);
    impl<B: Backend> ParamSet<B> for Four<B> {
        fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
            self.0.iter().for_each(f)
        }
    }
    let shapes: [&[usize]; 4] = [&[7, 33], &[257, 256], &[257], &[1]];
    let params = shapes.map(|s| {
        let n = s.iter().product();
        Param::from_vec(be, "w", &random(90 + n as u64, n, -1.0, 1.0), s).unwrap()
    });
    let model = Four(params);
    let mut opt =
        AdamW::new(be, &model, AdamWConfig { clip_norm: clip, ..AdamWConfig::new(1e-2, 1e-2) })
            .unwrap();
    for step in 0..3u64 {
        for (i, p) in model.0.iter().enumerate() {
            be.write(&p.grad, &random(100 + 10 * step + i as u64, p.value.numel(), -2.0, 2.0))
                .unwrap();
        }
        opt.step(be, &model).unwrap();
    }
    let mut out: Vec<Vec<f32>> = model.0.iter().map(|p| read(be, &p.value)).collect();
    for (m, v) in opt.moments_host(be).unwrap() {
        out.extend([m, v]);
    }
    out
}

/// The same four params stepped one at a time by `adamw_step`, clipped by `clip_grad_norm`
/// over their separate gradients: what the grouped launches must equal.
fn per_param_case(clip: Option<f32>) -> Vec<Vec<f32>> {
    let be = cpu();
    let shapes: [usize; 4] = [7 * 33, 257 * 256, 257, 1];
    let p: Vec<_> = shapes
        .iter()
        .map(|&n| be.from_slice(&random(90 + n as u64, n, -1.0, 1.0), &[n]).unwrap())
        .collect();
    let mv: Vec<_> =
        shapes.iter().map(|&n| (be.zeros(&[n]).unwrap(), be.zeros(&[n]).unwrap())).collect();
    for step in 0..3u64 {
        let g: Vec<_> = shapes
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                be.from_slice(&random(100 + 10 * step + i as u64, n, -2.0, 2.0), &[n]).unwrap()
            })
            .collect();
        if let Some(max) = clip {
            be.clip_grad_norm(&g.iter().collect::<Vec<_>>(), max).unwrap();
        }
        let h = AdamWHyper::at_step(1e-2, 1e-2, 0.9, 0.999, 1e-8, step + 1);
        for ((p, g), (m, v)) in p.iter().zip(&g).zip(&mv) {
            be.adamw_step(p, g, m, v, &h).unwrap();
        }
    }
    let mut out: Vec<Vec<f32>> = p.iter().map(|p| read(&be, p)).collect();
    for (m, v) in &mv {
        out.extend([read(&be, m), read(&be, v)]);
    }
    out
}

#[test]
fn the_optimiser_steps_params_in_grouped_launches_as_one_at_a_time() {
    for clip in [None, Some(0.5)] {
        let reference = per_param_case(clip);
        compare(
            &format!("optimiser cpu, clip {clip:?}"),
            optimiser_case(&cpu(), clip),
            reference.clone(),
            1e-5,
            1e-6,
        );
        compare(
            &format!("optimiser gpu, clip {clip:?}"),
            optimiser_case(gpu(), clip),
            reference,
            1e-4,
            1e-6,
        );
    }
}
