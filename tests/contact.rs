//! The contact function f_δ end to end: the metric, a training step GPU against CPU, a short
//! training run that must learn, checkpoints that resume, and a NaN that stops training without
//! touching the last good checkpoint.
mod common;
use common::{assert_close, cpu, gpu, random};
use gpu_style::backend::Backend;
use gpu_style::eval::contact_pr::{contact_pr, smooth_predictor_ceiling};
use gpu_style::eval::sets::ContactSet;
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::nn::ParamSet;
use gpu_style::optim::adamw::AdamWConfig;
use gpu_style::train::contact::{self, TrainOptions};
use gpu_style::Error;

fn seq(l: &str, r: &str) -> Vec<[bool; 2]> {
    l.chars().zip(r.chars()).map(|(a, b)| [a == 'x', b == 'x']).collect()
}

#[test]
fn contact_precision_recall_counts_state_changes_within_one_frame() {
    let truth = seq("..xxxx....xxxx..", "xx....xxxx......");
    assert_eq!(contact_pr(&truth, &truth).precision(), 1.0);
    let c = contact_pr(&truth, &truth);
    assert_eq!((c.predicted, c.truth, c.matched), (7, 7, 7));
    // every change one frame late still matches; two frames late does not
    let late1 = seq("...xxxx....xxxx.", ".xx....xxxx.....");
    assert_eq!(contact_pr(&late1, &truth).matched, 7);
    let late2 = seq("....xxxx....xxxx", "..xx....xxxx....");
    let c = contact_pr(&late2, &truth);
    assert_eq!(c.matched, 0);
    assert_eq!(c.recall(), 0.0);
    // a spurious blip adds two predicted changes that match nothing
    let blip = seq("..xxxx.x..xxxx..", "xx....xxxx......");
    let c = contact_pr(&blip, &truth);
    assert_eq!((c.predicted, c.matched), (9, 7));
    assert!((c.precision() - 7.0 / 9.0).abs() < 1e-12);
    // a landing never matches a lift-off
    let inverted = seq("xx....xxxx....xx", "..xxxx....xxxxxx");
    assert_eq!(contact_pr(&inverted, &truth).matched, 0);
}

#[test]
fn smooth_predictor_ceiling_counts_what_flicker_holds() {
    // left: a stance with a one-frame gap in it (2 changes of flicker) and a one-frame blip
    // (2 more); right: clean. 9 true changes, 4 of them from phases shorter than 2 frames.
    let truth = seq("..xxx.xx....x..", "xxx....xxxx....");
    let c = smooth_predictor_ceiling(std::slice::from_ref(&truth), 2);
    assert_eq!((c.truth, c.predicted, c.matched), (9, 5, 5));
    assert_eq!(c.precision(), 1.0);
    assert!((c.recall() - 5.0 / 9.0).abs() < 1e-12);
    // a clean sequence has nothing to lose
    let clean = seq("..xxxx....xxxx..", "xx....xxxx......");
    assert_eq!(smooth_predictor_ceiling(&[clean], 3).recall(), 1.0);
    // and the F1 of a perfect prediction is 1
    assert_eq!(contact_pr(&truth, &truth).f1(), 1.0);
}

fn paper_step<B: Backend>(be: &B) -> (f32, Vec<(String, Vec<f32>)>) {
    let net = ContactNet::new(be, ContactNetConfig::paper(), 3).unwrap();
    let (b, t) = (3, 60);
    let hip = be.from_slice(&random(1, b * 3 * t, -2.0, 2.0), &[b, 3, t]).unwrap();
    let labels: Vec<f32> =
        random(2, b * 2 * t, 0.0, 1.0).iter().map(|x| (*x > 0.5) as u8 as f32).collect();
    let labels = be.from_slice(&labels, &[b, 2, t]).unwrap();
    net.zero_grads(be).unwrap();
    let (pred, cache) = net.forward(be, &hip).unwrap();
    let loss = be.bce(&pred, &labels).unwrap();
    net.backward(be, &cache, &be.bce_backward(&pred, &labels, 1.0).unwrap()).unwrap();
    (
        be.to_vec(&loss).unwrap()[0],
        net.params().iter().map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap())).collect(),
    )
}

#[test]
fn paper_contact_net_step_matches_cpu() {
    let (lg, gg) = paper_step(gpu());
    let (lc, gc) = paper_step(&cpu());
    assert_close("loss", &[lg], &[lc], 1e-5, 1e-6);
    for ((name, g), (_, c)) in gg.iter().zip(&gc) {
        assert_close(name, g, c, 1e-3, 1e-5);
    }
}

fn short_options(out: &std::path::Path) -> TrainOptions {
    TrainOptions {
        epochs: 100,
        batch: 32,
        max_steps: Some(250),
        out: out.to_path_buf(),
        // clipped: unclipped, 3e-3 diverged on some seeds (P/R from 0.34 to 0.93 over seeds
        // 1 to 6); clipped at 1.0 with 1e-3, seeds 1 to 6 read P 0.83 to 0.93, R 0.79 to 0.90
        optimiser: AdamWConfig { clip_norm: Some(1.0), ..AdamWConfig::new(1e-3, 1e-2) },
        log_every: 25,
        ..Default::default()
    }
}

/// 250 steps of batch 32 on the built-in synthetic set (lr 1e-3, gradients clipped at 1.0) must
/// reach contact precision and recall of at least 0.6 on its held-out clips (measured: 0.79 to
/// 0.93 over seeds 1 to 6, so a change of rounding does not decide the outcome).
#[test]
fn short_synthetic_training_learns_and_resumes() {
    let dir = std::env::temp_dir().join(format!("gpu-style-contact-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("net.safetensors");
    let set = ContactSet::synthetic(10, 4).unwrap();
    let report = contact::train(gpu(), &set, &short_options(&out), |_| {}).unwrap();
    let [p, r, _, _] = report.eval.table_row();
    eprintln!("synthetic 250 steps: P {p:.3} R {r:.3} over {} test clips", report.eval.clips);
    assert!(report.eval.clips > 0);
    assert!(p >= 0.6 && r >= 0.6, "P {p:.3} R {r:.3}");
    let meta = gpu_style::nn::checkpoint::read_meta(&out).unwrap();
    assert_eq!(meta.step, 250);
    // the decision threshold was chosen on the training clips: it does at least as well there
    // as 0.5, and the saved config carries it
    let (mut net, norm, _) = gpu_style::models::contact_net::load(gpu(), &out).unwrap();
    let chosen = net.config.decision_threshold;
    assert!(gpu_style::eval::contact_eval::THRESHOLD_GRID.contains(&chosen), "{chosen}");
    let f1_on_train = |net: &ContactNet<_>| {
        let mut c = gpu_style::eval::contact_pr::PrCounts::default();
        for clip in &set.train {
            c.add(contact_pr(
                &gpu_style::models::contact_net::predict(
                    gpu(),
                    net,
                    &norm,
                    &clip.hip,
                    clip.leg_cm,
                    1.0,
                )
                .unwrap(),
                &clip.contacts,
            ));
        }
        c.f1()
    };
    let at_chosen = f1_on_train(&net);
    net.config.decision_threshold = 0.5;
    let at_half = f1_on_train(&net);
    eprintln!("threshold {chosen}: training F1 {at_chosen:.3} (0.5: {at_half:.3})");
    assert!(at_chosen >= at_half, "{at_chosen} < {at_half}");
    assert_eq!(meta.model, "contact_net");
    assert!(meta.data_credit.contains("synthetic"));
    // resuming continues the step count from the checkpoint
    let resumed = dir.join("resumed.safetensors");
    let mut opts = short_options(&resumed);
    opts.resume = Some(out.clone());
    opts.max_steps = Some(260);
    let again = contact::train(gpu(), &set, &opts, |_| {}).unwrap();
    assert_eq!(again.steps, 260);
    // and a run resumed at its step limit takes no step
    let at_limit = dir.join("at_limit.safetensors");
    let mut opts = short_options(&at_limit);
    opts.resume = Some(out.clone());
    let none = contact::train(gpu(), &set, &opts, |_| {}).unwrap();
    assert_eq!(none.steps, 250, "a run resumed at its 250-step limit went on");
    // the saved model predicts the same on both backends
    let (net_g, norm, _) = gpu_style::models::contact_net::load(gpu(), &out).unwrap();
    let (net_c, _, _) = gpu_style::models::contact_net::load(&cpu(), &out).unwrap();
    let clip = &set.test[0];
    assert_eq!(
        gpu_style::models::contact_net::predict(gpu(), &net_g, &norm, &clip.hip, clip.leg_cm, 1.0)
            .unwrap(),
        gpu_style::models::contact_net::predict(&cpu(), &net_c, &norm, &clip.hip, clip.leg_cm, 1.0)
            .unwrap()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn nan_stops_training_and_keeps_the_checkpoint() {
    let dir = std::env::temp_dir().join(format!("gpu-style-nan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("net.safetensors");
    let mut set = ContactSet::synthetic(2, 9).unwrap();
    let mut opts = short_options(&out);
    opts.max_steps = Some(5);
    opts.log_every = 1;
    contact::train(gpu(), &set, &opts, |_| {}).unwrap();
    let before = std::fs::read(&out).unwrap();
    // a learning rate that makes the weights overflow: the loss turns non-finite mid-run
    opts.max_steps = Some(50);
    opts.optimiser.lr = 1e30;
    let err = contact::train(gpu(), &set, &opts, |_| {}).unwrap_err();
    assert!(matches!(err, Error::NonFinite(_)), "{err}");
    assert!(err.to_string().contains("last good checkpoint"), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), before, "the checkpoint is untouched");
    // NaN in the data is refused before training, naming the clip
    opts.optimiser.lr = 3e-3;
    let name = set.train[0].name.clone();
    set.train[0].hip[3] = f32::NAN;
    let err = contact::train(gpu(), &set, &opts, |_| {}).unwrap_err();
    assert!(matches!(err, Error::NonFinite(_)) && err.to_string().contains(&name), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), before);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn scale_augmented_training_runs_and_checkpoints() {
    let dir = std::env::temp_dir().join(format!("gpu-style-aug-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("net.safetensors");
    let set = ContactSet::synthetic(2, 11).unwrap();
    let mut opts = short_options(&out);
    opts.max_steps = Some(10);
    opts.log_every = 5;
    opts.scale_augment = true;
    let r = contact::train(gpu(), &set, &opts, |_| {}).unwrap();
    assert_eq!(r.steps, 10);
    assert!(r.last_loss.is_finite());
    assert_eq!(gpu_style::nn::checkpoint::read_meta(&out).unwrap().step, 10);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mirror_averaged_contacts_are_exactly_mirror_symmetric() {
    use gpu_style::models::contact_net::probabilities;
    use gpu_style::motion::windows::NormStats;
    // an untrained net is left-right biased; the average over the clip and its mirror is not
    for config in [ContactNetConfig::paper(), ContactNetConfig::body_normalised()] {
        let mut net = ContactNet::new(gpu(), config, 3).unwrap();
        let c = net.config.in_channels;
        let norm = NormStats { mean: vec![0.0; c], std: vec![1.0; c] };
        let t = 80;
        // a walk that weaves and turns, in cm per frame
        let hip: Vec<f32> = (0..t)
            .flat_map(|f| {
                let f = f as f32;
                [0.8 * (f * 0.21).sin(), 4.0 + 0.6 * (f * 0.42).cos(), 0.02 * (f * 0.05).sin()]
            })
            .collect();
        let mirrored: Vec<f32> = hip.chunks(3).flat_map(|h| [-h[0], h[1], -h[2]]).collect();
        let swap = |p: &[f32]| -> Vec<f32> { p[t..].iter().chain(&p[..t]).copied().collect() };
        net.config.mirror_average = false;
        let (a, b) = (
            probabilities(gpu(), &net, &norm, &hip, 85.0, 1.0).unwrap(),
            probabilities(gpu(), &net, &norm, &mirrored, 85.0, 1.0).unwrap(),
        );
        let bias = a.iter().zip(swap(&b)).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
        assert!(
            bias > 1e-3,
            "{:?}: the untrained net is already symmetric ({bias})",
            net.config.input
        );
        net.config.mirror_average = true;
        let (a, b) = (
            probabilities(gpu(), &net, &norm, &hip, 85.0, 1.0).unwrap(),
            probabilities(gpu(), &net, &norm, &mirrored, 85.0, 1.0).unwrap(),
        );
        assert_close("the mirrored clip's contacts, feet swapped", &a, &swap(&b), 1e-4, 1e-5);
    }
}

#[test]
fn reverse_averaged_contacts_read_a_clip_and_its_reversal_alike() {
    use gpu_style::models::contact_net::probabilities;
    use gpu_style::motion::windows::NormStats;
    let mut net = ContactNet::new(gpu(), ContactNetConfig::body_normalised(), 5).unwrap();
    let c = net.config.in_channels;
    let norm = NormStats { mean: vec![0.0; c], std: vec![1.0; c] };
    let t = 120;
    let hip: Vec<f32> = (0..t)
        .flat_map(|f| {
            let f = f as f32;
            [0.5 * (f * 0.3).sin(), 3.0 + 1.2 * (f * 0.35).cos(), 0.03 * (f * 0.07).cos()]
        })
        .collect();
    // played backwards: h(t) → −h(T−2−t), T − 1 frames; frame f is its frame T−2−f
    let reversed: Vec<f32> =
        (0..t - 1).flat_map(|f| hip[(t - 2 - f) * 3..(t - 1 - f) * 3].iter().map(|v| -v)).collect();
    let m = t - 1;
    // away from the ends, which the reflect padding reads differently at other lengths
    let interior = 30..t - 30;
    let gap = |a: &[f32], b: &[f32]| {
        interior
            .clone()
            .flat_map(|f| (0..2).map(move |k| (k, f)))
            .map(|(k, f)| (a[k * t + f] - b[k * m + (m - 1 - f)]).abs())
            .fold(0f32, f32::max)
    };
    net.config.reverse_average = false;
    let once = gap(
        &probabilities(gpu(), &net, &norm, &hip, 85.0, 1.0).unwrap(),
        &probabilities(gpu(), &net, &norm, &reversed, 85.0, 1.0).unwrap(),
    );
    net.config.reverse_average = true;
    let averaged = gap(
        &probabilities(gpu(), &net, &norm, &hip, 85.0, 1.0).unwrap(),
        &probabilities(gpu(), &net, &norm, &reversed, 85.0, 1.0).unwrap(),
    );
    assert!(once > 1e-3, "the untrained net already reads a reversal alike ({once})");
    assert!(averaged < 1e-4, "a clip and its reversal differ by {averaged} with the average");
}

/// f_δ trained with f16 matmuls (both operands rounded to f16, f32 sums) and dynamic loss
/// scaling, f32 weights and moments, learns as the same run in f32 does: 250 steps at lr 1e-3
/// with gradients clipped at 1.0 on the built-in synthetic set at the size `train contact`
/// uses, the mean training loss of the last 50 steps within 15% of the f32 run's and held-out
/// P/R within 0.1 (measured over seeds 1 to 4: losses within 5% of each other, P within 0.034;
/// unclipped, the f32 run alone moved by 0.11 in P with a change of summation order).
#[test]
fn f16_training_with_loss_scaling_learns_as_f32_does() {
    use gpu_style::optim::LossScale;
    let f16 = common::gpu_f16_matmul();
    if !f16.kernels().f16_matmul {
        eprintln!("NOTE: the adapter has no SHADER_F16; f16 training did not run");
        return;
    }
    let dir = std::env::temp_dir().join(format!("gpu-style-contact-f16-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let set = ContactSet::synthetic(24, 4).unwrap();
    let run = |be: &gpu_style::backend::gpu::GpuBackend, loss_scale, name: &str| {
        let opts = TrainOptions { loss_scale, log_every: 1, ..short_options(&dir.join(name)) };
        let mut losses = Vec::new();
        let report = contact::train(be, &set, &opts, |p| {
            if let contact::Progress::Step { loss, .. } = p {
                losses.push(loss)
            }
        })
        .unwrap();
        assert_eq!(report.steps, 250, "{name}: skipped steps are taken again, to the step limit");
        let last = &losses[losses.len() - 50..];
        (report.eval.table_row(), last.iter().sum::<f32>() / last.len() as f32)
    };
    let ([p32, r32, _, _], loss32) = run(gpu(), LossScale::off(), "f32.safetensors");
    let ([p16, r16, _, _], loss16) = run(f16, LossScale::dynamic(), "f16.safetensors");
    std::fs::remove_dir_all(&dir).ok();
    eprintln!(
        "250 steps: f32 loss {loss32:.3} P {p32:.3} R {r32:.3}; f16 with loss scaling loss \
         {loss16:.3} P {p16:.3} R {r16:.3}"
    );
    assert!(loss16 <= 1.15 * loss32, "f16 loss {loss16:.3} against f32's {loss32:.3}");
    assert!((p16 - p32).abs() <= 0.1 && (r16 - r32).abs() <= 0.1);
}
