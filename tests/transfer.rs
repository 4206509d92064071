//! The style-transfer generator: one whole training step (generator, frozen decoder, frozen
//! f_δ, every loss including the optional style loss) GPU against the CPU reference, for the
//! main model and for the "constrain foot velocity" ablation's direct output (with its foot
//! velocity contact term, also checked against finite differences); and a short run that must
//! lower the losses.
mod common;
use common::{assert_close, cpu, gpu};
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::prelude::*;
use gpu_style::models::bundle::TransferModels;
use gpu_style::models::generator::{Generator, GeneratorConfig};
use gpu_style::models::manifold::{Manifold, ManifoldConfig};
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::motion::skeleton::Role;
use gpu_style::motion::windows::NormStats;
use gpu_style::nn::ParamSet;
use gpu_style::rng::Rng;
use gpu_style::train::transfer::{step_data, LossWeights, TrainingModels, TransferWindow};

const FRAMES: usize = 16;

fn tiny_generator(joints: usize, direct: bool, frame_level: bool) -> GeneratorConfig {
    let latent_dim = if frame_level { 3 } else { 8 };
    GeneratorConfig {
        joints,
        frames: FRAMES,
        gcn_channels: [4, 6, 4],
        style_hidden: 8,
        trajectory_channels: [4, 4, 4],
        d_model: 8,
        layers: 1,
        heads: 2,
        ff: 8,
        latent_tokens: 2,
        latent_dim,
        direct_output: direct,
        frame_level,
    }
}

fn models<B: Backend>(be: &B, direct: bool, frame_level: bool) -> TrainingModels<B> {
    let template = gpu_style::motion::synth::template_clip().unwrap();
    let j = template.skeleton.len();
    let mc = ManifoldConfig {
        features: 12 * j,
        frames: FRAMES,
        d: 8,
        layers: 1,
        heads: 2,
        ff: 8,
        latent_tokens: 2,
        kl_weight: 1e-4,
        position_weight: 0.0,
        joint_velocity_weight: 0.0,
        foot_contact_weight: 0.0,
        foot_contact_penalty: Default::default(),
        frame_level,
        frame_latent: 3,
    };
    let norm = |d: usize, s: f32| NormStats { mean: vec![0.1; d], std: vec![s; d] };
    let bundle = TransferModels::assemble(
        &template.skeleton,
        Generator::new(be, &template.skeleton, tiny_generator(j, direct, frame_level), 5).unwrap(),
        Manifold::new(be, mc, 6).unwrap(),
        ContactNet::new(be, ContactNetConfig::tiny(), 7).unwrap(),
        ((norm(12 * j, 1.0), norm(3, 2.0)), norm(3, 0.5)),
        None,
    )
    .unwrap();
    TrainingModels::new(be, bundle).unwrap()
}

fn windows(j: usize) -> Vec<TransferWindow> {
    let mut rng = Rng::new(11);
    (0..4)
        .map(|i| TransferWindow {
            style: i % 2,
            motion: rng.vec_uniform(FRAMES * 12 * j, -1.0, 1.0),
            hip: rng.vec_uniform(FRAMES * 3, -1.0, 1.0),
            contact_hip: rng.vec_uniform(FRAMES * 3, -1.0, 1.0),
        })
        .collect()
}

fn step<B: Backend>(
    be: &B,
    direct: bool,
    frame_level: bool,
) -> (Vec<f32>, Vec<(String, Vec<f32>)>) {
    let m = models(be, direct, frame_level);
    let j = m.generator.config.joints;
    let w = windows(j);
    let data = step_data(&w, &[(0, 1), (2, 3)], FRAMES, 12 * j, m.hips);
    // every optional term on; random features put the decoded feet tens of cm apart from frame
    // to frame (a foot-planting loss in the thousands of cm²), so its weight is small enough to
    // keep its gradient at the other terms' scale, where f32 tolerances hold
    let weights = LossWeights {
        style: Some(0.5),
        foot_planting: 1e-4,
        foot_lift: 1e-4,
        latent_cycle: 0.5,
        ..Default::default()
    };
    let losses = m.forward_backward(be, &weights, &data).unwrap();
    let values = losses.named().iter().map(|(_, t)| be.to_vec(t).unwrap()[0]).collect();
    let grads = m
        .generator
        .params()
        .iter()
        .map(|p| (p.name.clone(), be.to_vec(&p.grad).unwrap()))
        .collect();
    (values, grads)
}

#[test]
fn generator_step_gpu_matches_cpu() {
    // the paper's generator, the direct-output ablation, and the generator for a frame-level
    // manifold (per-frame z, no latent query tokens)
    for (direct, frame_level) in [(false, false), (true, false), (false, true)] {
        let (lg, gg) = step(gpu(), direct, frame_level);
        let (lc, gc) = step(&cpu(), direct, frame_level);
        // the foot-planting term needs the decoder's f_δ path, which the ablation has not
        assert_eq!(
            lg.len(),
            if direct { 5 } else { 7 },
            "four losses, the style loss, foot planting and the latent cycle"
        );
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
        let expected_silent: Vec<String> =
            if direct { vec!["z_out.weight".into(), "z_out.bias".into()] } else { vec![] };
        assert_eq!(silent, expected_silent, "parameters without gradient (direct {direct})");
    }
}

// ---- inference: windows, blending, interpolation weights, bad input ----

use gpu_style::motion::clip::Clip;
use gpu_style::motion::synth::{self, GaitParams, SynthStyle};
use gpu_style::motion::windows::cover;
use gpu_style::transfer::{stylise_features, LatentOptions, PreparedClip, Sources, Weights};

fn synth_clip(style: SynthStyle, frames: usize, seed: u64) -> PreparedClip {
    let c = synth::generate(style, GaitParams::for_style(style), frames, seed).unwrap();
    PreparedClip::new(&style.name(), Clip::from_bvh(&c.bvh, None, "synth").unwrap())
}

/// Foot-velocity states on 5 joints (feet 1–4) under a random normalisation, and a random
/// normalised input of 2 × 3 frames.
struct FeetFixture {
    be: gpu_style::backend::cpu::CpuBackend,
    n: usize,
    t: usize,
    f: usize,
    norm: NormStats,
    feet: gpu_style::train::transfer::FootVelocityContacts<gpu_style::backend::cpu::CpuBackend>,
    x0: Vec<f32>,
}

impl FeetFixture {
    fn new() -> Self {
        let be = cpu();
        let (n, t, f) = (2, 3, 12 * 5);
        let norm = NormStats {
            mean: common::random(1, f, -0.2, 0.2),
            std: common::random(2, f, 0.3, 0.8),
        };
        let feet = gpu_style::train::transfer::FootVelocityContacts::new(&be, [1, 2, 3, 4], &norm)
            .unwrap();
        FeetFixture { x0: common::random(3, n * t * f, -1.0, 1.0), be, n, t, f, norm, feet }
    }

    /// One frame whose foot joint k (of 4) has velocity channel c at `cm(k, c)` cm/frame.
    fn velocity_row(&self, cm: impl Fn(usize, usize) -> f32) -> Vec<f32> {
        let mut row = vec![0f32; self.f];
        for (k, j) in [1usize, 2, 3, 4].into_iter().enumerate() {
            for c in 0..3 {
                let ch = j * 12 + 3 + c;
                row[ch] = (cm(k, c) - self.norm.mean[ch]) / self.norm.std[ch];
            }
        }
        row
    }
}

#[test]
fn foot_velocity_contacts_match_finite_differences() {
    let fx = FeetFixture::new();
    let (be, n, t, f, feet, x0) = (&fx.be, fx.n, fx.t, fx.f, &fx.feet, &fx.x0);
    let r = common::random(4, n * t * 4, -1.0, 1.0);
    let run = |x: &[f32]| {
        be.to_vec(&feet.forward(be, &be.from_slice(x, &[n, t, f]).unwrap()).unwrap().0).unwrap()
    };
    let states = run(x0);
    assert!(
        states.iter().all(|c| (0.0..=1.0).contains(c))
            && states.iter().any(|c| *c > 0.0 && *c < 1.0),
        "{states:?}"
    );
    let (_, cache) = feet.forward(be, &be.from_slice(x0, &[n, t, f]).unwrap()).unwrap();
    let dx = be
        .to_vec(&feet.backward(be, &cache, &be.from_slice(&r, &[n * t, 4]).unwrap()).unwrap())
        .unwrap();
    common::fd_check("foot velocity contact states", 1e-3, x0, &r, run, &dx);
    // a still foot is in contact, one at the threshold speed (along x) is not
    let states_of = |speed: f32| {
        let row = fx.velocity_row(|k, c| if c == 0 && k % 2 == 0 { speed } else { 0.0 });
        be.to_vec(&feet.forward(be, &be.from_slice(&row, &[1, 1, f]).unwrap()).unwrap().0).unwrap()
    };
    assert_close("still feet", &states_of(0.0), &[1.0; 4], 0.0, 1e-5);
    let speed = gpu_style::train::transfer::FOOT_CONTACT_SPEED;
    assert_close(
        "ankles at the threshold speed",
        &states_of(speed),
        &[0.0, 1.0, 0.0, 1.0],
        0.0,
        1e-5,
    );
}

#[test]
fn foot_slip_of_a_clips_own_motion_is_what_its_velocity_features_store() {
    // FK of the rotations and the clip's own hip signal give each foot joint's world
    // displacement; the velocity features store it directly (a turning, limping clip, so that
    // the yaw term and uneven steps count)
    use gpu_style::models::foot_slip::FootSlip;
    use gpu_style::motion::contact::foot_joints;
    let be = cpu();
    let mut p = GaitParams::for_style(SynthStyle::Limping);
    p.turn_rate = 25f64.to_radians();
    let c = synth::generate(SynthStyle::Limping, p, 40, 41).unwrap();
    let clip = PreparedClip::new("turning", Clip::from_bvh(&c.bvh, None, "synth").unwrap());
    let (t, j) = (clip.features.frames, clip.features.joints);
    let f = 12 * j;
    let unit = NormStats { mean: vec![0.0; f], std: vec![1.0; f] };
    let feet = foot_joints(&clip.clip.skeleton);
    let slip = FootSlip::new(&be, &clip.clip.skeleton, &unit, feet).unwrap();
    let (d, heights, _) = slip
        .slip(&be, &be.from_slice(&clip.features.motion, &[1, t, f]).unwrap(), &clip.features.hip)
        .unwrap();
    let d = be.to_vec(&d).unwrap();
    let stored: Vec<f32> = (0..8)
        .flat_map(|slot| (0..t - 1).map(move |fr| (slot, fr)))
        .map(|(slot, fr)| {
            clip.features.motion
                [fr * f + 12 * feet[slot / 2] + 3 + if slot % 2 == 0 { 0 } else { 2 }]
        })
        .collect();
    assert!(stored.iter().any(|v| v.abs() > 1.0), "the clip's feet move");
    assert_close("foot slip against the stored velocities (cm/frame)", &d, &stored, 0.0, 2e-3);
    let stored_heights: Vec<f32> =
        (0..t).flat_map(|fr| feet.map(|k| clip.features.motion[fr * f + 12 * k + 1])).collect();
    assert_close("foot heights (cm)", &heights, &stored_heights, 0.0, 2e-3);
}

/// Three-frame windows of a synthetic walk for the foot-slip terms' checks, normalised by the
/// walk's own statistics and jittered, so the poses are plausible (random 6D features give
/// ill-conditioned rotations and feet metres apart) while the feet still move.
struct SlipCase {
    be: CpuBackend,
    slip: gpu_style::models::foot_slip::FootSlip<CpuBackend>,
    clip: PreparedClip,
    norm: NormStats,
    /// features per frame
    f: usize,
}

/// frames per window
const SLIP_FRAMES: usize = 3;

impl SlipCase {
    fn new() -> SlipCase {
        use gpu_style::motion::contact::foot_joints;
        let be = cpu();
        let template = gpu_style::motion::synth::template_clip().unwrap();
        let clip = synth_clip(SynthStyle::Neutral, 40, 42);
        let f = 12 * template.skeleton.len();
        let norm = NormStats::compute(clip.features.motion.chunks(f), f, 3);
        let slip = gpu_style::models::foot_slip::FootSlip::new(
            &be,
            &template.skeleton,
            &norm,
            foot_joints(&template.skeleton),
        )
        .unwrap();
        SlipCase { be, slip, clip, norm, f }
    }

    /// frames start.. of the walk's features, normalised, plus `noise`
    fn window(&self, start: usize, noise: &[f32]) -> Vec<f32> {
        let f = self.f;
        self.clip.features.motion[start * f..(start + SLIP_FRAMES) * f]
            .chunks(f)
            .flat_map(|row| {
                let mut r = row.to_vec();
                self.norm.normalise(&mut r);
                r
            })
            .zip(noise)
            .map(|(x, e)| x + e)
            .collect()
    }

    /// the hip signal (cm/frame) of frames start..
    fn hip(&self, start: usize) -> Vec<f32> {
        self.clip.features.hip[3 * start..3 * (start + SLIP_FRAMES)].to_vec()
    }
}

#[test]
fn foot_planting_matches_finite_differences_and_counts_only_weighted_joints() {
    let case = SlipCase::new();
    let (be, slip) = (&case.be, &case.slip);
    let (n, t, f) = (1, SLIP_FRAMES, case.f);
    let x0 = case.window(10, &common::random(3, n * t * f, -0.2, 0.2));
    let hip = case.hip(10);
    let w = common::random(5, n * 4 * (t - 1), 0.0, 1.0);
    let run = |x: &[f32]| {
        be.to_vec(
            &slip
                .planting_with(be, &be.from_slice(x, &[n, t, f]).unwrap(), &hip, &w, 1.0)
                .unwrap()
                .0,
        )
        .unwrap()
    };
    let dx = be
        .to_vec(
            &slip
                .planting_with(be, &be.from_slice(&x0, &[n, t, f]).unwrap(), &hip, &w, 1.0)
                .unwrap()
                .1,
        )
        .unwrap();
    // a small step: a slip's length has a kink at zero, which a wide difference straddles
    common::fd_check("foot planting", 1e-3, &x0, &[1.0], run, &dx);
    // the loss is the W-weighted mean of the joints' slip lengths: slots 2j, 2j + 1 of the slip
    // [N, 8, T − 1] are joint j's (x, z)
    let x = be.from_slice(&x0, &[n, t, f]).unwrap();
    let d = be.to_vec(&slip.slip(be, &x, &hip).unwrap().0).unwrap();
    let t1 = t - 1;
    let length = |j: usize, fr: usize| {
        let (a, b) = (d[2 * j * t1 + fr], d[(2 * j + 1) * t1 + fr]);
        (a * a + b * b).sqrt()
    };
    let want = (0..4)
        .flat_map(|j| (0..t1).map(move |fr| (j, fr)))
        .map(|(j, fr)| w[j * t1 + fr] * length(j, fr))
        .sum::<f32>()
        / w.iter().sum::<f32>();
    assert_close("weighted mean", &run(&x0), &[want], 1e-5, 1e-5);
    // one joint-frame weighted: the loss is that joint's slip alone
    let mut one = vec![0f32; w.len()];
    one[3] = 0.5; // joint 1, frame 1
    let only = be.to_vec(&slip.planting_with(be, &x, &hip, &one, 1.0).unwrap().0).unwrap()[0];
    assert_close("one joint", &[only], &[length(1, 1)], 1e-5, 1e-5);
}

/// Heights read above each item's own floor (`FootHeights::own_floor`, as refinement reads
/// them) do not move with the body: the whole body standing 1.5 cm higher gives the same term
/// and gradient, where read above the decoder's floor it lifts skimming feet out of Fv's band.
#[test]
fn foot_heights_above_their_own_floor_do_not_move_with_the_body() {
    use gpu_style::models::foot_slip::FootHeights;
    let case = SlipCase::new();
    let (be, slip) = (&case.be, &case.slip);
    let (n, t, f) = (1, SLIP_FRAMES, case.f);
    let hip = case.hip(10);
    let x = be.from_slice(&case.window(10, &common::random(6, n * t * f, -0.05, 0.05)), &[n, t, f]);
    let x = x.unwrap();
    let heights = slip.slip(be, &x, &hip).unwrap().1;
    assert!(
        heights[..4 * (t - 1)].iter().any(|&y| y > 0.0 && y < 2.0),
        "the window has a foot joint in the floor band: {heights:?}"
    );
    // every foot in the air by f_δ: each weight is Fv's height weight
    let p = vec![0f32; n * 2 * t];
    let up = vec![1.5f32; n * t * 4];
    let term = |h: FootHeights| {
        let (l, d) = slip.planting_by_contact(be, &x, &hip, &p, h, 1.0, 1.0).unwrap();
        (be.to_vec(&l).unwrap(), be.to_vec(&d).unwrap())
    };
    let own = |raised| FootHeights { raised, own_floor: true };
    let decoders = |raised| FootHeights { raised, own_floor: false };
    let ((l0, d0), (l1, d1)) = (term(own(None)), term(own(Some(&up))));
    assert_close("own floor, loss", &l1, &l0, 1e-5, 1e-6);
    assert_close("own floor, gradient", &d1, &d0, 1e-4, 1e-6);
    let ((l2, _), (l3, _)) = (term(decoders(None)), term(decoders(Some(&up))));
    assert!(
        (l2[0] - l3[0]).abs() > 1e-4,
        "above the decoder's floor a raised body reads otherwise: {} against {}",
        l3[0],
        l2[0]
    );
}

#[test]
fn foot_lift_matches_finite_differences_and_lifts_skimming_feet() {
    use gpu_style::eval::motion_metrics::skating_weight;
    let case = SlipCase::new();
    let (be, slip) = (&case.be, &case.slip);
    let (n, t, f) = (1, SLIP_FRAMES, case.f);
    let noise = common::random(4, n * t * f, -0.05, 0.05);
    let (window, hip_of) = (|start| case.window(start, &noise), |start| case.hip(start));
    let heights_of = |x: &[f32], hip: &[f32]| {
        slip.slip(be, &be.from_slice(x, &[n, t, f]).unwrap(), hip).unwrap().1
    };
    // a window where some foot joint skims the floor band (0 < y < H) in the frames weighed
    let in_band = |h: &[f32]| h[..4 * (t - 1)].iter().filter(|&&y| y > 0.2 && y < 2.3).count();
    let start = (0..case.clip.features.hip.len() / 3 - t)
        .max_by_key(|&s| in_band(&heights_of(&window(s), &hip_of(s))))
        .unwrap();
    let (x0, hip) = (window(start), hip_of(start));
    assert!(in_band(&heights_of(&x0, &hip)) >= 2, "the test window has feet in the floor band");
    // f_δ says every foot is in the air: every weight is the height weight
    let p = vec![0f32; n * 2 * t];
    let total = |x: &[f32]| -> f64 {
        heights_of(x, &hip)[..4 * (t - 1)].iter().map(|&y| skating_weight(y as f64)).sum()
    };
    let (total0, m0) = (total(&x0), be.from_slice(&x0, &[n, t, f]).unwrap());
    // the term holds Σ W fixed: as a function of x its loss is Σ W(x)·|d(x)| / Σ W(x0)
    let run = |x: &[f32]| {
        let m = be.from_slice(x, &[n, t, f]).unwrap();
        let l = slip
            .planting_by_contact(
                be,
                &m,
                &hip,
                &p,
                gpu_style::models::foot_slip::FootHeights::default(),
                1.0,
                1.0,
            )
            .unwrap()
            .0;
        vec![(be.to_vec(&l).unwrap()[0] as f64 * total(x) / total0) as f32]
    };
    let grad = |lift| {
        be.to_vec(
            &slip
                .planting_by_contact(
                    be,
                    &m0,
                    &hip,
                    &p,
                    gpu_style::models::foot_slip::FootHeights::default(),
                    1.0,
                    lift,
                )
                .unwrap()
                .1,
        )
        .unwrap()
    };
    let (lifted, held) = (grad(1.0), grad(0.0));
    // the FK runs in f32, so its loss carries ~1e-5 of noise: a step of 1e-3 would read it as
    // a gradient of 5e-3
    common::fd_check("foot lift", 5e-3, &x0, &[1.0], run, &lifted);
    // the lift adds a gradient, and it raises the feet: moving down it, the weighted feet rise
    let step: Vec<f32> =
        x0.iter().zip(lifted.iter().zip(&held)).map(|(x, (a, b))| x - 0.05 * (a - b)).collect();
    let (before, after) = (heights_of(&x0, &hip), heights_of(&step, &hip));
    let rise: f32 = (0..4 * (t - 1))
        .filter(|&k| before[k] > 0.0 && before[k] < 2.5)
        .map(|k| after[k] - before[k])
        .sum();
    assert!(rise > 0.0, "a step against the lift's gradient raises the skimming feet ({rise} cm)");
}

#[test]
fn windows_cover_every_frame() {
    assert_eq!(cover(64, 64), vec![0]);
    assert_eq!(cover(100, 64), vec![0, 32, 36]);
    assert_eq!(cover(128, 64), vec![0, 32, 64]);
}

#[test]
fn weight_zero_gives_the_content_reconstruction() {
    let be = gpu();
    let m = gpu_style::bench::transfer_models(be).unwrap();
    let content = synth_clip(SynthStyle::Neutral, 150, 1);
    let style = synth_clip(SynthStyle::Proud, 90, 2);
    let contact = synth_clip(SynthStyle::Limping, 120, 3);
    let trajectory = synth_clip(SynthStyle::Bouncy, 200, 4);
    let own = Sources { content: &content, style: &content, contact: None, trajectory: None };
    let zero = Weights::new(0.0, 0.0, 0.0);
    // the content's own reconstruction: every factor from the content (its style code per
    // window, where a style source lends its middle window)
    let reference = stylise_features(be, &m, &own, zero).unwrap();
    assert_eq!(reference.frames, 150, "a clip longer than the window comes back whole");
    let others = Sources {
        content: &content,
        style: &style,
        contact: Some(&contact),
        trajectory: Some(&trajectory),
    };
    let at_zero = stylise_features(be, &m, &others, zero).unwrap();
    assert_close(
        "weights 0 with other sources vs the content alone",
        &at_zero.motion,
        &reference.motion,
        1e-4,
        1e-4,
    );
    assert_close("hip at weights 0", &at_zero.hip, &reference.hip, 1e-4, 1e-4);
    // each factor alone changes the output
    for w in [
        Weights { style: 1.0, ..zero },
        Weights { contact: 1.0, ..zero },
        Weights { trajectory: 1.0, ..zero },
    ] {
        let out = stylise_features(be, &m, &others, w).unwrap();
        let diff = out
            .motion
            .iter()
            .zip(&reference.motion)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(diff > 1e-3, "{w:?} left the output unchanged (max diff {diff})");
    }
}

#[test]
fn transfer_refuses_bad_input_with_clear_errors() {
    let be = gpu();
    let m = gpu_style::bench::transfer_models(be).unwrap();
    let content = synth_clip(SynthStyle::Neutral, 90, 1);
    let src = Sources { content: &content, style: &content, contact: None, trajectory: None };
    let e = stylise_features(be, &m, &src, Weights::new(1.5, 1.0, 1.0)).unwrap_err().to_string();
    assert!(e.contains("--style-weight 1.5 is outside [0, 1]"), "{e}");
    let e =
        stylise_features(be, &m, &src, Weights::new(1.0, f32::NAN, 1.0)).unwrap_err().to_string();
    assert!(e.contains("--contact-weight"), "{e}");
}

#[test]
fn short_style_contact_and_content_clips_are_looped() {
    let be = gpu();
    let m = gpu_style::bench::transfer_models(be).unwrap();
    let content = synth_clip(SynthStyle::Neutral, 90, 1);
    for frames in [1, 10, 40] {
        let short = synth_clip(SynthStyle::Proud, frames, 2);
        let src = Sources {
            content: &content,
            style: &short,
            contact: Some(&short),
            trajectory: Some(&short),
        };
        let f = stylise_features(be, &m, &src, Weights::new(1.0, 1.0, 1.0)).unwrap();
        assert_eq!(
            f.frames, content.features.frames,
            "a {frames}-frame source: the output has the content's length"
        );
        assert!(f.motion.iter().all(|x| x.is_finite()), "a {frames}-frame source: finite output");
    }
    // a content shorter than the model's window comes back at its own length
    let short_content = synth_clip(SynthStyle::Neutral, 20, 3);
    let src = Sources { content: &short_content, style: &content, contact: None, trajectory: None };
    let f = stylise_features(be, &m, &src, Weights::new(1.0, 1.0, 1.0)).unwrap();
    assert_eq!((f.frames, f.motion.len()), (20, 20 * m.generator.config.features()));
}

#[test]
fn a_frame_time_of_seven_digits_keeps_every_frame() {
    // 64 frames at 0.0333333 s last 2.1333 s: resampling to 30 fps must not round one away
    let c = synth::generate(SynthStyle::Neutral, GaitParams::for_style(SynthStyle::Neutral), 64, 1)
        .unwrap();
    let mut bvh = c.bvh.clone();
    bvh.frame_time = 0.0333333;
    let clip = Clip::from_bvh(&bvh, None, "synth").unwrap();
    assert_eq!(clip.resample(30.0).frames(), 64);
    assert_eq!(PreparedClip::new("x", clip).features.frames, 64);
}

#[test]
fn content_features_come_back_on_the_content_skeleton_in_its_units() {
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::features::Reconstruction;
    let c = synth_clip(SynthStyle::Bouncy, 120, 9);
    // a file in metres with the floor 5 cm up: the output must come back in metres, on that floor
    let mut raw = Clip::from_bvh(
        &synth::generate(SynthStyle::Bouncy, GaitParams::for_style(SynthStyle::Bouncy), 120, 9)
            .unwrap()
            .bvh,
        None,
        "synth",
    )
    .unwrap();
    let root = raw.skeleton.parents.iter().position(|p| p.is_none()).unwrap();
    for f in &mut raw.translations {
        f[root].y += 5.0;
    }
    raw.scale(0.01);
    let metres = PreparedClip::new("metres", raw.clone());
    assert!(
        (metres.units_to_cm - 100.0).abs() < 1e-9,
        "detected {} cm per unit",
        metres.units_to_cm
    );
    let out =
        gpu_style::transfer::to_content_clip(&metres, &metres.features, Reconstruction::Rotation);
    assert_eq!(out.skeleton.names, raw.skeleton.names);
    let (a, b) = (raw.poses(), out.poses());
    let worst = a
        .iter()
        .zip(&b)
        .flat_map(|(p, q)| p.positions.iter().zip(&q.positions).map(|(x, y)| (*x - *y).length()))
        .fold(0f64, f64::max);
    assert!(worst < 0.002, "round trip moved a joint by {worst} m");
    // and the Eq. 2 contacts of the round trip are the content's
    let back = gpu_style::transfer::to_content_clip(&c, &c.features, Reconstruction::Rotation);
    let mut cm = back.clone();
    cm.scale(c.units_to_cm);
    let own = foot_contacts(&c.clip.skeleton, &c.clip.poses());
    let round: Vec<[bool; 2]> = {
        for f in &mut cm.translations {
            f[root].y -= c.floor;
        }
        foot_contacts(&cm.skeleton, &cm.poses())
    };
    let agree = own.iter().zip(&round).filter(|(a, b)| a == b).count() as f64 / own.len() as f64;
    assert!(agree > 0.97, "contacts agree on {agree:.3} of frames");
    // a 120 fps file comes back at 120 fps with its own frame count, on its own motion
    let fast_raw = raw.resample(120.0);
    let fast = PreparedClip::new("120 fps", fast_raw.clone());
    let out = gpu_style::transfer::to_content_clip(&fast, &fast.features, Reconstruction::Rotation);
    assert_eq!((out.fps, out.frames()), (120.0, fast_raw.frames()));
    let (a, b) = (fast_raw.poses(), out.poses());
    let worst = a
        .iter()
        .zip(&b)
        .flat_map(|(p, q)| p.positions.iter().zip(&q.positions).map(|(x, y)| (*x - *y).length()))
        .fold(0f64, f64::max);
    assert!(worst < 0.01, "the 120 fps round trip moved a joint by {worst} m");
}

// ---- with the shipped synthetic-data generator: each factor follows its source ----

fn shipped() -> (TransferModels<gpu_style::backend::gpu::GpuBackend>, PreparedClip) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let content = PreparedClip::new(
        "neutral",
        Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap(),
    );
    let (m, _, _) = gpu_style::models::bundle::load(
        gpu(),
        &root.join("models/transfer_synth.safetensors"),
        &content.clip,
        None,
        None,
    )
    .unwrap();
    (m, content)
}

#[test]
fn a_generator_refuses_a_manifold_it_was_not_trained_through() {
    use gpu_style::models::bundle::{load, FrozenFingerprints};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("gpu-style-fingerprints-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let generator = dir.join("transfer.safetensors");
    std::fs::copy(root.join("models/transfer_synth.safetensors"), &generator).unwrap();
    let (manifold, contact) = (
        root.join("models/manifold_synth.safetensors"),
        root.join("models/contact_net_synth.safetensors"),
    );
    let content = PreparedClip::new(
        "neutral",
        Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap(),
    );
    let record = |f: &FrozenFingerprints| {
        gpu_style::nn::checkpoint::update_meta(&generator, |meta| {
            meta.config["frozen_fingerprints"] = serde_json::to_value(f).unwrap();
            Ok(())
        })
        .unwrap()
    };
    let (m, _, _) =
        load(gpu(), &generator, &content.clip, Some(&manifold), Some(&contact)).unwrap();
    let right = FrozenFingerprints::of(gpu(), &m).unwrap();
    assert_eq!(right.manifold.len(), 16);
    // the networks it records: loads
    record(&right);
    load(gpu(), &generator, &content.clip, Some(&manifold), Some(&contact))
        .expect("the recorded manifold and f_δ");
    // another manifold under the same path: refused, naming the file and what to do
    record(&FrozenFingerprints { manifold: "0123456789abcdef".into(), ..right.clone() });
    let e = load(gpu(), &generator, &content.clip, Some(&manifold), Some(&contact))
        .err()
        .expect("a different manifold")
        .to_string();
    assert!(
        e.contains("trained through a manifold with weights 0123456789abcdef")
            && e.contains("manifold_synth.safetensors")
            && e.contains("--resume"),
        "{e}"
    );
    record(&FrozenFingerprints { contact_net: "0123456789abcdef".into(), ..right });
    let e = load(gpu(), &generator, &content.clip, Some(&manifold), Some(&contact))
        .err()
        .expect("a different f_δ")
        .to_string();
    assert!(
        e.contains("through a contact function f_δ") && e.contains("contact_net_synth.safetensors"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn output_contact_timing_follows_the_contact_source() {
    use gpu_style::eval::contact_pr::contact_pr;
    use gpu_style::models::contact_net::predict;
    let (m, content) = shipped();
    let limp = synth_clip(SynthStyle::Limping, 90, 21);
    let src =
        Sources { content: &content, style: &content, contact: Some(&limp), trajectory: None };
    let out = stylise_features(gpu(), &m, &src, Weights::new(0.0, 1.0, 0.0)).unwrap();
    // the output's contact timing as the frozen f_δ reads it from the output hip signal, the
    // signal the generator controls (Eq. 3), against each clip's own f_δ contacts
    let fd = |hip: &[f32]| predict(gpu(), &m.contact_net, &m.contact_norm, hip, 0.0, 1.0).unwrap();
    let timing = fd(&out.hip);
    let n = timing.len();
    let looped: Vec<f32> = (0..n)
        .flat_map(|i| {
            limp.features.hip[(i % limp.features.frames) * 3..(i % limp.features.frames) * 3 + 3]
                .to_vec()
        })
        .collect();
    let vs_source = contact_pr(&timing, &fd(&looped)).f1();
    let vs_content = contact_pr(&timing, &fd(&content.features.hip)).f1();
    eprintln!("contact-timing F1: against the contact source {vs_source:.3}, against the content {vs_content:.3}");
    assert!(vs_source > vs_content, "the output's contact timing follows the content ({vs_content:.3}) more than the contact source ({vs_source:.3})");
}

#[test]
fn output_trajectory_follows_the_trajectory_source() {
    use gpu_style::eval::motion_metrics::trajectory_error;
    let (m, content) = shipped();
    let mut p = GaitParams::for_style(SynthStyle::Neutral);
    p.turn_rate = 20f64.to_radians();
    let c = synth::generate(SynthStyle::Neutral, p, 90, 22).unwrap();
    let turning = PreparedClip::new("turning", Clip::from_bvh(&c.bvh, None, "synth").unwrap());
    let src =
        Sources { content: &content, style: &content, contact: None, trajectory: Some(&turning) };
    let out = stylise_features(gpu(), &m, &src, Weights::new(0.0, 0.0, 1.0)).unwrap();
    let n = out.frames;
    let looped: Vec<f32> = (0..n)
        .flat_map(|i| {
            turning.features.hip
                [(i % turning.features.frames) * 3..(i % turning.features.frames) * 3 + 3]
                .to_vec()
        })
        .collect();
    let (xz_s, ang_s) = trajectory_error(&out.hip, &looped);
    let (xz_c, ang_c) = trajectory_error(&out.hip, &content.features.hip);
    eprintln!("trajectory error: against the source {xz_s:.1} cm {ang_s:.3} rad, against the content {xz_c:.1} cm {ang_c:.3} rad");
    assert!(ang_s < ang_c, "the output turns like the content ({ang_c:.3} rad) more than like the trajectory source ({ang_s:.3} rad)");
}

#[test]
fn foot_lock_pins_the_ankle_through_a_contact_phase() {
    use gpu_style::motion::clip::fk;
    use gpu_style::motion::foot_lock::lock_feet;
    use gpu_style::motion::skeleton::Role;
    let c = synth_clip(SynthStyle::Bouncy, 60, 3);
    let mut clip = c.clip.clone();
    let ankle = clip.skeleton.role(Role::LeftAnkle);
    let before: Vec<_> = (0..60)
        .map(|t| fk(&clip.skeleton, &clip.rotations[t], &clip.translations[t]).positions[ankle])
        .collect();
    // a made-up phase of 4 frames where the free left ankle swings, moving at least 5 cm
    let t0 = (0..50).find(|&t| (before[t + 3] - before[t]).length() > 5.0).expect("a swing phase");
    let phase = t0..t0 + 4;
    let contacts: Vec<[bool; 2]> = (0..60).map(|t| [phase.contains(&t), false]).collect();
    lock_feet(&mut clip, &contacts, None);
    let after: Vec<_> = (0..60)
        .map(|t| fk(&clip.skeleton, &clip.rotations[t], &clip.translations[t]).positions[ankle])
        .collect();
    let moved_after = phase.clone().map(|t| (after[t] - after[t0]).length()).fold(0f64, f64::max);
    assert!(moved_after < 0.5, "locked ankle drifted {moved_after} cm");
    let mid = t0 + 2;
    assert!(
        (after[t0] - before[mid]).length() < 1e-6,
        "the lock is where the free ankle is halfway through the phase"
    );
    // frames outside the phase and its blends are untouched; the right leg is never touched
    let right = clip.skeleton.role(Role::RightAnkle);
    for t in (0..t0.saturating_sub(3)).chain(t0 + 4 + 3..60) {
        assert!((after[t] - before[t]).length() < 1e-9, "frame {t} changed");
    }
    assert!((0..60).all(|t| clip.rotations[t][right] == c.clip.rotations[t][right]));
}

#[test]
fn driven_feet_stand_where_the_contents_stand_and_a_crouch_is_kept() {
    // A clip driven through its own labels, with its own poses as the stands, and a path source
    // whose hips are 5 cm lower: the body comes down to within the band above that height, and
    // each foot still stands, in the middle of each phase, where the clip's own foot stood.
    use gpu_style::motion::contact::{foot_contacts, phases};
    use gpu_style::motion::foot_lock::{
        drive_feet, mean_hips_height, StanceGeometry, Stands, HIPS_HEIGHT_BAND_CM,
    };
    use gpu_style::motion::skeleton::Role;
    let c = synth_clip(SynthStyle::Neutral, 120, 6);
    let poses = c.clip.poses();
    let s = &c.clip.skeleton;
    let mean_hips = |p: &[gpu_style::motion::clip::Pose]| mean_hips_height(s, p);
    let labels = foot_contacts(s, &poses);
    let geometry = StanceGeometry::of(s, &poses).expect("both feet stand");
    let target = mean_hips(&poses) - 5.0;
    let mut driven = c.clip.clone();
    drive_feet(&mut driven, &labels, &geometry, Stands::Of(&poses), Some(target));
    let after = driven.poses();
    let lowered = mean_hips(&after);
    assert!(
        (lowered - (target + HIPS_HEIGHT_BAND_CM)).abs() < 0.05,
        "mean hips {lowered:.2} cm, path source {target:.2} cm"
    );
    let mut checked = 0;
    for (k, ankle) in [(0, s.role(Role::LeftAnkle)), (1, s.role(Role::RightAnkle))] {
        for p in phases(&labels, k) {
            let mid = (p.start + p.end - 1) / 2;
            let gap = (after[mid].positions[ankle] - poses[mid].positions[ankle]).length();
            // the stand is the clip's own foot at that frame, relative to its hips, put under
            // a body that only moved down: the same place
            assert!(
                gap < 1.0,
                "foot {k}, phase {p:?}: the ankle stands {gap:.2} cm off the clip's"
            );
            checked += 1;
        }
    }
    assert!(checked >= 4, "{checked} phases checked");
    // a body that stands lower than its path source is not raised into the band
    let mut low = c.clip.clone();
    drive_feet(&mut low, &labels, &geometry, Stands::Of(&poses), Some(mean_hips(&poses) + 5.0));
    assert!((mean_hips(&low.poses()) - mean_hips(&poses)).abs() < 0.05);
}

/// The left foot's longest stance phase of a clip's labels (debounced at 3 frames), at least
/// 8 frames long.
fn longest_left_stance(c: &PreparedClip) -> std::ops::Range<usize> {
    use gpu_style::motion::contact::{debounce, foot_contacts, phases};
    let eq2 = debounce(&foot_contacts(&c.clip.skeleton, &c.clip.poses()), 3);
    let phase = phases(&eq2, 0).into_iter().max_by_key(|p| p.len()).expect("a left stance phase");
    assert!(phase.len() >= 8, "the longest stance lasts {} frames", phase.len());
    phase
}

#[test]
fn foot_lock_pins_the_toe_once_down_and_grounds_the_foot() {
    use gpu_style::motion::clip::fk;
    use gpu_style::motion::foot_lock::{lock_feet, resting_toe_height, TOE_DOWN_CM};
    use gpu_style::motion::skeleton::Role;
    let c = synth_clip(SynthStyle::Neutral, 90, 5);
    let s = c.clip.skeleton.clone();
    let (ankle, toe) = (s.role(Role::LeftAnkle), s.role(Role::LeftToe));
    // the left foot's longest stance phase, made to skate: the whole body drifts 0.5 cm a frame,
    let phase = longest_left_stance(&c);
    let mut skating = c.clip.clone();
    for (i, f) in (phase.start..90).enumerate() {
        skating.translations[f][s.root()].x += 0.5 * (i + 1) as f64;
    }
    // and the foot twists through the stance, so a pinned ankle alone leaves the toe sliding
    for (i, f) in phase.clone().enumerate() {
        skating.rotations[f][ankle] = (skating.rotations[f][ankle]
            * glam::DQuat::from_rotation_y(0.03 * i as f64))
        .normalize();
    }
    let contacts: Vec<[bool; 2]> = (0..90).map(|t| [phase.contains(&t), false]).collect();
    let at = |clip: &gpu_style::motion::clip::Clip, j: usize| -> Vec<_> {
        (0..90).map(|t| fk(&s, &clip.rotations[t], &clip.translations[t]).positions[j]).collect()
    };
    let toe_before = at(&skating, toe);
    let mut locked = skating.clone();
    lock_feet(&mut locked, &contacts, None);
    let (ankle_after, toe_after) = (at(&locked, ankle), at(&locked, toe));
    let end = phase.end - 1;
    for f in phase.clone() {
        assert!(
            (ankle_after[f] - ankle_after[phase.start]).length() < 0.05,
            "frame {f}: the ankle left its pin"
        );
    }
    // the toe is still from some frame on, which is in the phase's first half: a stance toe is
    // down early; before the lock it slid with the body
    let down = (phase.start..=end)
        .find(|&d| (d..=end).all(|f| (toe_after[f] - toe_after[d]).length() < 0.05))
        .unwrap();
    assert!(
        down <= phase.start + phase.len() / 2,
        "the toe is pinned only from frame {down} of {phase:?}"
    );
    assert!(
        (toe_before[end] - toe_before[down]).length() > 0.45 * (end - down) as f64,
        "the toe did not skate before locking"
    );
    // the toe's pin is at its lowest (the foot rolled onto it), within TOE_DOWN_CM
    let lowest = phase.clone().map(|f| toe_after[f].y).fold(f64::INFINITY, f64::min);
    assert!(toe_after[down].y <= lowest + TOE_DOWN_CM + 1e-6);
    // grounding: the same lock with the toe resting 2 cm higher than it came down
    let ground = toe_after[down].y + 2.0;
    let mut grounded = skating.clone();
    lock_feet(&mut grounded, &contacts, Some(ground));
    let toe_grounded = at(&grounded, toe);
    for f in down..=end {
        assert!(
            (toe_grounded[f].y - ground).abs() < 0.05,
            "frame {f}: the grounded toe is at {:.2} cm, not {ground:.2}",
            toe_grounded[f].y
        );
    }
    // the clip's own resting toe height is a planted toe's: on or just above the floor
    let rest = resting_toe_height(&s, &c.clip.poses()).expect("the synthetic walk plants its toes");
    assert!(
        (-1.0..gpu_style::motion::contact::EPS_H_CM).contains(&rest),
        "resting toe height {rest:.2} cm"
    );
}

#[test]
fn swing_clearance_lifts_a_toe_that_skims_the_floor_and_leaves_contacts_alone() {
    use gpu_style::motion::clip::fk;
    use gpu_style::motion::contact::{debounce, foot_contacts};
    use gpu_style::motion::foot_lock::{
        clear_swing, SWING_CLEARANCE_CM, SWING_FULL_SPEED_CM_PER_S, SWING_LIFT_RATE_CM_PER_S,
    };
    use gpu_style::motion::skeleton::Role;
    let c = synth_clip(SynthStyle::Neutral, 90, 5);
    let s = c.clip.skeleton.clone();
    let toe = s.role(Role::LeftToe);
    let at = |clip: &Clip| -> Vec<glam::DVec3> {
        (0..90).map(|t| fk(&s, &clip.rotations[t], &clip.translations[t]).positions[toe]).collect()
    };
    let before = at(&c.clip);
    // the left foot's own timeline; the right foot is held down throughout, so it is untouched
    let eq2 = debounce(&foot_contacts(&s, &c.clip.poses()), 3);
    let contacts: Vec<[bool; 2]> = eq2.iter().map(|c| [c[0], true]).collect();
    let speed = |f: usize| {
        let (a, b) = (f.saturating_sub(1), (f + 1).min(89));
        let d = before[b] - before[a];
        (d.x * d.x + d.z * d.z).sqrt() * c.clip.fps / (b - a) as f64
    };
    // a resting height above every fast swing frame's toe: the whole swing skims the floor
    let fast: Vec<usize> =
        (0..90).filter(|&f| !contacts[f][0] && speed(f) >= SWING_FULL_SPEED_CM_PER_S).collect();
    assert!(fast.len() >= 5, "only {} fast swing frames", fast.len());
    let rest = fast.iter().map(|&f| before[f].y).fold(f64::NEG_INFINITY, f64::max);
    let mut cleared = c.clip.clone();
    clear_swing(&mut cleared, &contacts, rest);
    let after = at(&cleared);
    let per_frame = SWING_LIFT_RATE_CM_PER_S / c.clip.fps;
    let mut checked = 0;
    for &f in &fast {
        let to_contact = (0..90).filter(|&g| contacts[g][0]).map(|g| g.abs_diff(f)).min().unwrap();
        let want = rest + SWING_CLEARANCE_CM;
        if (want - before[f].y) <= per_frame * to_contact as f64 {
            assert!(
                after[f].y >= want - 0.05,
                "frame {f}: the toe is at {:.2} cm, not cleared to {want:.2}",
                after[f].y
            );
            checked += 1;
        }
    }
    assert!(checked >= 3, "only {checked} fast frames far enough from a contact to check");
    for f in 0..90 {
        let lift = after[f].y - before[f].y;
        assert!(lift >= -1e-6, "frame {f}: the toe was lowered by {:.3} cm", -lift);
        if contacts[f][0] {
            assert!(cleared.rotations[f] == c.clip.rotations[f], "contact frame {f} changed");
        }
        if f > 0 {
            let step = (lift - (after[f - 1].y - before[f - 1].y)).abs();
            assert!(step <= per_frame + 1e-6, "frame {f}: the lift jumps {step:.2} cm");
        }
    }
    let right = s.role(Role::RightAnkle);
    assert!((0..90).all(|t| cleared.rotations[t][right] == c.clip.rotations[t][right]));
}

#[test]
fn foot_lock_lifts_the_heel_about_a_pinned_toe_for_push_off() {
    use gpu_style::motion::clip::fk;
    use gpu_style::motion::foot_lock::lock_feet;
    use gpu_style::motion::skeleton::Role;
    let c = synth_clip(SynthStyle::Neutral, 90, 5);
    let s = c.clip.skeleton.clone();
    let (ankle, toe) = (s.role(Role::LeftAnkle), s.role(Role::LeftToe));
    let phase = longest_left_stance(&c);
    // through the phase's second half the free foot pitches toe-down a little more each frame
    // (in all less than TOE_DOWN_CM at the toe, so the toe is down before the push-off)
    let mut pushing = c.clip.clone();
    let half = phase.start + phase.len() / 2;
    let side = {
        let p = c.clip.poses();
        let along = p[half].positions[toe] - p[half].positions[ankle];
        along.cross(glam::DVec3::Y).normalize()
    };
    for (i, f) in (half..phase.end).enumerate() {
        let parent = s.parents[ankle].unwrap();
        let global_parent = pushing.poses()[f].rotations[parent];
        // a turn about the foot's sideways axis, taken into the ankle's local frame
        let turn = glam::DQuat::from_axis_angle(side, -0.005 * (i + 1) as f64);
        let global = turn * global_parent * pushing.rotations[f][ankle];
        pushing.rotations[f][ankle] = (global_parent.inverse() * global).normalize();
    }
    let contacts: Vec<[bool; 2]> = (0..90).map(|t| [phase.contains(&t), false]).collect();
    let mut locked = pushing.clone();
    lock_feet(&mut locked, &contacts, None);
    let at = |clip: &Clip, j: usize, f: usize| {
        fk(&s, &clip.rotations[f], &clip.translations[f]).positions[j]
    };
    let last = phase.end - 1;
    let (toe_pin, ankle_pin) = (at(&locked, toe, last), at(&locked, ankle, half));
    // the toe holds its place; the ankle rises with the foot's pitch
    for f in half..phase.end {
        let d = at(&locked, toe, f) - toe_pin;
        // within the leg's reach the IK is exact; a stretched leg leaves a millimetre or two
        assert!(d.length() < 0.3, "frame {f}: the toe moved {:.2} cm off its pin", d.length());
        assert!(d.y > -0.05, "frame {f}: the toe went {:.2} cm into the floor", -d.y);
    }
    let rise = at(&locked, ankle, last).y - ankle_pin.y;
    assert!(rise > 0.1, "the heel rose only {rise:.2} cm for push-off");
}

#[test]
fn content_on_another_skeleton_is_retargeted_and_written_back_on_its_own() {
    // a CMU clip (31 joints, ASF units) through the shipped 19-joint synthetic generator, which
    // retargets it from its reference pose and the output back onto the CMU skeleton
    let cmu = std::path::Path::new("/usr/share/assimp/models/BVH/01_01.bvh");
    if !cmu.exists() {
        eprintln!(
            "NOTE: {} is missing (install assimp-testmodels); retargeted transfer did not run",
            cmu.display()
        );
        return;
    }
    let (m, style) = shipped();
    assert!(m.reference.is_some(), "the shipped generator has no reference pose");
    let raw = Clip::read(cmu, None).unwrap();
    let mut content = PreparedClip::new("cmu", raw.clone());
    // 8 s are plenty: 240 frames at the pipeline's 30 fps, 960 of the file's 120
    content.clip.rotations.truncate(240);
    content.clip.translations.truncate(240);
    let content = PreparedClip {
        features: gpu_style::motion::features::encode(&content.clip, &content.clip.poses()),
        file_frames: 960,
        ..content
    };
    let on_model = gpu_style::transfer::onto_model(&m, &content);
    assert_eq!(on_model.clip.skeleton.names, m.reference.as_ref().unwrap().skeleton.names);
    let src = Sources { content: &content, style: &style, contact: None, trajectory: None };
    let out = gpu_style::transfer::transfer(
        gpu(),
        &m,
        &src,
        Weights::new(1.0, 1.0, 1.0),
        gpu_style::motion::features::Reconstruction::Rotation,
        Some(gpu_style::transfer::LockSource::ContactNet),
    )
    .unwrap();
    assert_eq!(out.skeleton.names, raw.skeleton.names);
    assert_eq!(out.layout.len(), raw.layout.len());
    // at the file's own frame rate and length
    assert_eq!((out.fps, out.frames()), (raw.fps, 960));
    // in the file's own units: the skeleton's offsets are the file's
    for (a, b) in out.skeleton.offsets.iter().zip(&raw.skeleton.offsets) {
        assert!((*a - *b).length() < 1e-9, "offset {a} vs the file's {b}");
    }
    // starts where the content starts and keeps its feet on the content's floor
    let (p_in, p_out) = (raw.pose(0), out.pose(0));
    let hips = raw.skeleton.role(Role::Hips);
    let start_gap_cm =
        (p_in.positions[hips] - p_out.positions[hips]).length() * content.units_to_cm;
    assert!(start_gap_cm < 15.0, "the output starts {start_gap_cm:.1} cm from the content");
    // the floor as the pipeline estimates it (a low percentile of the lowest foot joint)
    let floor = |c: &Clip| c.floor_height(&c.poses()) * content.units_to_cm;
    let (floor_in, floor_out) = (floor(&raw), floor(&out));
    eprintln!("retargeted transfer: start {start_gap_cm:.1} cm off; floor {floor_out:.1} cm against the content's {floor_in:.1}");
    assert!(
        (floor_in - floor_out).abs() < 5.0,
        "the output's floor is at {floor_out:.1} cm, the content's at {floor_in:.1}"
    );
}

#[test]
fn decoded_lock_source_pins_what_the_feet_nearly_planted() {
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::foot_lock::lock_feet;
    use gpu_style::transfer::LockSource;
    let c = synth_clip(SynthStyle::Neutral, 90, 4);
    let eq2 = foot_contacts(&c.clip.skeleton, &c.clip.poses());
    let count = |x: &[[bool; 2]]| x.iter().map(|f| f[0] as usize + f[1] as usize).sum::<usize>();
    let near = LockSource::Decoded
        .contacts(&c.clip, &eq2, || panic!("the decoded source needs no f_δ"))
        .unwrap();
    // a looser speed than Eq. 2's: every (debounced) Eq. 2 contact and more
    let covered = eq2
        .iter()
        .zip(&near)
        .map(|(a, b)| (a[0] && b[0]) as usize + (a[1] && b[1]) as usize)
        .sum::<usize>();
    assert!(
        count(&eq2) > 0
            && covered as f64 >= 0.9 * count(&eq2) as f64
            && count(&near) >= count(&eq2),
        "Eq. 2 {} contacts, {covered} of them near-contacts, of {}",
        count(&eq2),
        count(&near)
    );
    // either: the union with f_δ's
    let none = vec![[false; 2]; 90];
    assert_eq!(LockSource::Either.contacts(&c.clip, &eq2, || Ok(none.clone())).unwrap(), near);
    assert_eq!(
        LockSource::ContactNet.contacts(&c.clip, &eq2, || Ok(vec![[true; 2]; 90])).unwrap(),
        vec![[true; 2]; 90]
    );
    // the contact source's: the content's labels, frame for frame
    assert_eq!(
        LockSource::ContactSource
            .contacts(&c.clip, &eq2, || panic!("the contact source needs no f_δ"))
            .unwrap(),
        eq2
    );
    // locking through them leaves Eq. 2 at least as many contacts as the near-contacts
    let mut locked = c.clip.clone();
    lock_feet(&mut locked, &near, None);
    let after = foot_contacts(&locked.skeleton, &locked.poses());
    assert!(
        count(&after) >= count(&eq2),
        "locked: {} Eq. 2 contacts, before {}",
        count(&after),
        count(&eq2)
    );
    assert!(LockSource::parse("hips")
        .unwrap_err()
        .to_string()
        .contains("contact-net, decoded or either"));
}

#[test]
fn eval_reference_row_is_the_manifolds_own_reconstruction_of_each_content() {
    use gpu_style::eval::contact_pr::{contact_pr, PrCounts};
    use gpu_style::eval::motion_metrics::{foot_skating, Skating};
    use gpu_style::eval::transfer_table::{evaluate, Factor, MANIFOLD_REFERENCE_ROW};
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::features::{decode, Reconstruction};
    let (m, content) = shipped();
    let clips = vec![
        content,
        synth_clip(SynthStyle::Limping, 90, 31),
        synth_clip(SynthStyle::Proud, 80, 32),
    ];
    let pairs = [(0, 1), (1, 2), (2, 0)];
    let no_contacts = |_: &[f32]| -> gpu_style::error::Result<Vec<[bool; 2]>> {
        unreachable!("the reference row neither locks nor reads f_δ")
    };
    let mut calls = 0;
    let table = evaluate(
        gpu(),
        &m,
        &[MANIFOLD_REFERENCE_ROW],
        &clips,
        &pairs,
        &no_contacts,
        None,
        None,
        LatentOptions::PAPER,
        &mut |done, total| {
            calls += 1;
            assert!(done <= total);
        },
    )
    .unwrap();
    assert_eq!(calls, pairs.len(), "progress is reported once a transfer");
    let row = &table.rows[0];
    assert_eq!((row.factor, row.transfers), (Factor::ManifoldReconstruction, 3));
    // the reconstruction keeps each content's own hip signal, so its path is the content's
    assert_eq!((row.trajectory_xz_cm, row.trajectory_angle_rad), (0.0, 0.0));
    // and its contacts and Fv are those of `reconstruct`'s output, against the content's own
    let (mut pr, mut fv) = (PrCounts::default(), Skating::default());
    for &(c, _) in &pairs {
        let f =
            gpu_style::reconstruct::reconstruct(gpu(), &m.manifold, &m.norms, &clips[c].features)
                .unwrap();
        let poses = decode(&f, &clips[c].clip, Reconstruction::Rotation).poses();
        fv.add(foot_skating(&clips[c].clip.skeleton, &poses));
        pr.add(contact_pr(
            &foot_contacts(&clips[c].clip.skeleton, &poses),
            &foot_contacts(&clips[c].clip.skeleton, &clips[c].clip.poses()),
        ));
    }
    assert_eq!(row.contacts, pr);
    assert!((row.fv - fv.fv()).abs() < 1e-9 && row.fv > 0.0, "Fv {} against {}", row.fv, fv.fv());
    assert!(
        pr.precision().is_finite() && pr != PrCounts::default(),
        "the contents have Eq. 2 contacts to measure against"
    );
}

#[test]
fn refinement_lowers_fv_and_keeps_the_body() {
    use gpu_style::eval::motion_metrics::foot_skating_parts;
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::features::Reconstruction;
    use gpu_style::transfer::{decode_cm, REFINE_HOLD, REFINE_STEPS};
    let (m, content) = shipped();
    let be = gpu();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let style = PreparedClip::new(
        "old",
        Clip::read(&root.join("assets/clips/synth_old.bvh"), None).unwrap(),
    );
    let src = Sources { content: &content, style: &style, contact: None, trajectory: None };
    let stances = foot_contacts(&content.clip.skeleton, &content.clip.poses());
    assert!(stances.iter().any(|c| c[0]) && stances.iter().any(|c| c[1]));
    // (slide through the content's stances, slide elsewhere, mean joint position), cm
    let run = |latent: LatentOptions| {
        let f = stylise_features(be, &m, &src, Weights { latent, ..Weights::new(1.0, 0.0, 0.0) })
            .unwrap();
        let out = decode_cm(&content, &f, Reconstruction::Rotation);
        let poses = out.poses();
        let [planted, swinging] = foot_skating_parts(&out.skeleton, &poses, &stances);
        (planted, swinging, poses)
    };
    let (paper_planted, paper_swinging, paper_poses) = run(LatentOptions::PAPER);
    let (planted, swinging, poses) = run(LatentOptions::DEFAULT);
    eprintln!("planted slide {paper_planted:.4} -> {planted:.4}, swinging {paper_swinging:.4} -> {swinging:.4}");
    // on this synthetic model's fast slides (3–4 cm a frame) ten steps at the default hold
    // take off less than on real motion (the next test); Fv still falls
    let (fv, paper_fv) = (planted + swinging, paper_planted + paper_swinging);
    assert!(
        fv < 0.97 * paper_fv,
        "refinement ({REFINE_STEPS} steps at hold {REFINE_HOLD}) left Fv at {fv:.3} against the paper output's {paper_fv:.3}"
    );
    // the hold keeps the rest of the body: the head moves little
    let head = m.skeleton.role(gpu_style::motion::skeleton::Role::Head);
    let moved = paper_poses
        .iter()
        .zip(&poses)
        .map(|(a, b)| (a.positions[head] - b.positions[head]).length())
        .sum::<f64>()
        / poses.len() as f64;
    eprintln!("head moved {moved:.3} cm");
    assert!(moved < 3.0, "refinement moved the head {moved:.2} cm on average");
    // a negative hold is refused, naming the flag
    let bad = LatentOptions { refine_hold: -1.0, ..LatentOptions::DEFAULT };
    let e = stylise_features(be, &m, &src, Weights { latent: bad, ..Weights::new(1.0, 0.0, 0.0) })
        .unwrap_err()
        .to_string();
    assert!(e.contains("--refine-hold -1"), "{e}");
    let bad = LatentOptions { refine_lift: f32::NAN, ..LatentOptions::DEFAULT };
    let e = stylise_features(be, &m, &src, Weights { latent: bad, ..Weights::new(1.0, 0.0, 0.0) })
        .unwrap_err()
        .to_string();
    assert!(e.contains("--refine-lift NaN"), "{e}");
}

/// The shipped Bandai models, and a held-out Bandai walk (feminine_009) with a held-out walk
/// of another style, both in the test split (FNV-1a of the file name % 10 == 0): no model saw
/// them. None, with a note naming `check`, where ../shared has no Bandai data.
fn held_out_bandai_walk_and(
    other: &str,
    check: &str,
) -> Option<(TransferModels<gpu_style::backend::gpu::GpuBackend>, PreparedClip, PreparedClip)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let Some(dir) = gpu_style::motion::dataset::shared_bandai(root).unwrap() else {
        eprintln!("NOTE: ../shared has no Bandai data; {check} did not run");
        return None;
    };
    let clip = |name: &str| {
        let path = dir.join(format!("dataset-2_{name}.bvh"));
        PreparedClip::new(name, Clip::read(&path, None).unwrap())
    };
    let (content, style) = (clip("walk_feminine_009"), clip(other));
    let (m, _, _) = gpu_style::models::bundle::load(
        gpu(),
        &root.join("models/transfer_bandai.safetensors"),
        &content.clip,
        None,
        None,
    )
    .unwrap();
    Some((m, content, style))
}

/// Refinement on real motion: a held-out Bandai walk in the style of a shuffling walk
/// (elderly), through the shipped Bandai models. The slide through the content's stances
/// falls against the paper's output; Fv's part in the air (feet skimming the floor between
/// stances) falls against refinement without the lift, and Fv with it.
#[test]
fn refinement_plants_the_feet_through_stances_and_lifts_them_between() {
    use gpu_style::eval::motion_metrics::foot_skating_parts;
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::features::Reconstruction;
    use gpu_style::transfer::decode_cm;
    let Some((m, content, style)) = held_out_bandai_walk_and("walk_elderly_005", "the lift check")
    else {
        return;
    };
    let src = Sources { content: &content, style: &style, contact: None, trajectory: None };
    let stances = foot_contacts(&content.clip.skeleton, &content.clip.poses());
    // Fv's parts (planted, in the air) by the content's stances
    let parts = |latent: LatentOptions| {
        let f =
            stylise_features(gpu(), &m, &src, Weights { latent, ..Weights::new(1.0, 0.0, 0.0) })
                .unwrap();
        let out = decode_cm(&content, &f, Reconstruction::Rotation);
        foot_skating_parts(&out.skeleton, &out.poses(), &stances)
    };
    let [paper_planted, _] = parts(LatentOptions::PAPER);
    let [unlifted_planted, unlifted] =
        parts(LatentOptions { refine_lift: 0.0, ..LatentOptions::DEFAULT });
    let [planted, lifted] = parts(LatentOptions::DEFAULT);
    let (unlifted_fv, fv) = (unlifted_planted + unlifted, planted + lifted);
    eprintln!("planted slide {paper_planted:.3} unrefined, {planted:.3} refined; Fv {unlifted_fv:.3} -> {fv:.3} with the lift, its part in the air {unlifted:.3} -> {lifted:.3}");
    assert!(
        planted < 0.85 * paper_planted,
        "refinement left the stances sliding {planted:.3} against the paper output's {paper_planted:.3}"
    );
    assert!(
        lifted < 0.8 * unlifted,
        "the lift left Fv's part in the air at {lifted:.3}, against {unlifted:.3} without it"
    );
    assert!(fv < unlifted_fv, "the lift raised Fv: {fv:.3} against {unlifted_fv:.3}");
}

/// A raw output as written, read back as any clip is (its own floor found from its feet): on a
/// held-out Bandai walk in a shuffling style, it stands on the content's floor, and its feet
/// skate at most 1.5× the content's (the transfer target). Refinement plants the feet of the
/// windows' blend, which is what is written: planting each window alone left this pair at 1.58×
/// (neighbouring windows put a standing foot apart, and the blend slides it across).
#[test]
fn a_raw_output_stands_on_the_contents_floor_and_skates_at_most_half_again_as_much() {
    use gpu_style::eval::motion_metrics::foot_skating;
    use gpu_style::motion::features::Reconstruction;
    use gpu_style::transfer::transfer;
    let Some((m, content, style)) =
        held_out_bandai_walk_and("walk_elderly_005", "the raw output check")
    else {
        return;
    };
    let src = Sources { content: &content, style: &style, contact: None, trajectory: None };
    // as `gpu-style transfer --no-foot-lock` runs by default
    let w = Weights {
        latent: LatentOptions::DEFAULT,
        path: gpu_style::transfer::PathSource::Source,
        ..Weights::new(1.0, 1.0, 1.0)
    };
    let raw = transfer(gpu(), &m, &src, w, Reconstruction::Rotation, None).unwrap();
    let written = PreparedClip::new("raw output", raw);
    let fv = |c: &PreparedClip| foot_skating(&c.clip.skeleton, &c.clip.poses()).fv();
    let (out, own) = (fv(&written), fv(&content));
    eprintln!(
        "floor {:.3} cm (content {:.3}); Fv {out:.3} against the content's {own:.3} ({:.2}×)",
        written.floor,
        content.floor,
        out / own
    );
    assert!(
        (written.floor - content.floor).abs() < 0.05,
        "the raw output's own floor is {:.3} cm, the content's {:.3}",
        written.floor,
        content.floor
    );
    assert!(out <= 1.5 * own, "raw Fv {out:.3} against the content's {own:.3}");
}

#[test]
fn projection_pulls_an_off_manifold_latent_back_to_what_the_encoder_reads() {
    use gpu_style::backend::{TensorMeta, TensorOps};
    use gpu_style::transfer::project_latent;
    let (m, content) = shipped();
    let be = gpu();
    let (t, f) = (m.manifold.config.frames, m.manifold.config.features);
    // the content's first window, normalised as the manifold's inputs are
    let mut motion = content.features.motion[..t * f].to_vec();
    motion.chunks_mut(f).for_each(|r| m.norms.0.normalise(r));
    let mut hip = content.features.hip[..t * 3].to_vec();
    hip.chunks_mut(3).for_each(|r| m.norms.1.normalise(r));
    let (motion, hip) =
        (be.from_slice(&motion, &[1, t, f]).unwrap(), be.from_slice(&hip, &[1, t, 3]).unwrap());
    let (mu, _, _) = m.manifold.encode(be, &motion).unwrap();
    // a latent off the encoder's readings: the content's, pushed far along a random direction
    let mu_v = be.to_vec(&mu).unwrap();
    let spread = (mu_v.iter().map(|x| x * x).sum::<f32>() / mu_v.len() as f32).sqrt();
    let noise = common::random(41, mu_v.len(), -2.0 * spread, 2.0 * spread);
    let z = be
        .from_slice(&mu_v.iter().zip(&noise).map(|(a, b)| a + b).collect::<Vec<f32>>(), mu.shape())
        .unwrap();
    // how far a latent is from the encoder's reading of what it decodes to
    let gap = |z: &gpu_style::backend::gpu::GpuTensor| {
        let (y, _) = m.manifold.decode(be, &hip, z).unwrap();
        let (back, _, _) = m.manifold.encode(be, &y).unwrap();
        let (a, b) = (be.to_vec(z).unwrap(), be.to_vec(&back).unwrap());
        a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
    };
    // share 0 is the plain decode, share 1 the decode of the encoder's reading
    let plain = be.to_vec(&m.manifold.decode(be, &hip, &z).unwrap().0).unwrap();
    assert_close(
        "projection 0 vs the plain decode",
        &be.to_vec(&project_latent(be, &m.manifold, &hip, &z, 0.0).unwrap()).unwrap(),
        &plain,
        0.0,
        0.0,
    );
    let (reading, _, _) =
        m.manifold.encode(be, &m.manifold.decode(be, &hip, &z).unwrap().0).unwrap();
    let full = be.to_vec(&project_latent(be, &m.manifold, &hip, &z, 1.0).unwrap()).unwrap();
    assert_close(
        "projection 1 vs decoding the encoder's reading",
        &full,
        &be.to_vec(&m.manifold.decode(be, &hip, &reading).unwrap().0).unwrap(),
        1e-5,
        1e-5,
    );
    let (before, after) = (gap(&z), gap(&reading));
    assert!(after < 0.5 * before, "re-encoding left the latent {after} from the encoder's reading of its decode (the pushed latent: {before})");
    // out of [0, 1] is refused, naming the flag
    let src = Sources { content: &content, style: &content, contact: None, trajectory: None };
    let e = stylise_features(
        be,
        &m,
        &src,
        Weights {
            latent: LatentOptions { projection: 1.5, ..LatentOptions::PAPER },
            ..Weights::new(1.0, 1.0, 1.0)
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--projection-weight 1.5 is outside [0, 1]"), "{e}");
}

#[test]
fn the_source_path_is_walked_exactly_and_the_generators_is_not() {
    use gpu_style::motion::features::{integrate_root, Reconstruction};
    use gpu_style::transfer::{transfer, PathSource};
    let be = gpu();
    let m = gpu_style::bench::transfer_models(be).unwrap();
    let content = synth_clip(SynthStyle::Neutral, 120, 1);
    // a turning trajectory clip, longer than the content, so frame f of the output walks its
    // frame f
    let trajectory = synth_clip(SynthStyle::Bouncy, 150, 4);
    let src = Sources {
        content: &content,
        style: &content,
        contact: None,
        trajectory: Some(&trajectory),
    };
    let path_of = |w: Weights| {
        let f = stylise_features(be, &m, &src, w).unwrap();
        integrate_root(&f.hip, f.frames, f.start).0
    };
    let (want, _) = integrate_root(
        &trajectory.features.hip,
        trajectory.features.frames,
        trajectory.features.start,
    );
    let error = |p: &[glam::DVec3]| {
        p.iter().zip(&want).map(|(a, b)| (*a - *b).length()).sum::<f64>() / p.len() as f64
    };
    let followed =
        error(&path_of(Weights { path: PathSource::Source, ..Weights::new(1.0, 1.0, 1.0) }));
    let generated = error(&path_of(Weights::new(1.0, 1.0, 1.0)));
    eprintln!("root path error against the trajectory clip: source {followed:.4} cm, generator {generated:.2} cm");
    assert!(followed < 0.01, "the source path is off by {followed} cm on average");
    assert!(generated > followed, "the (untrained) generator's path should drift");
    // and the written clip's hips walk it, on the content's skeleton
    let out = transfer(
        be,
        &m,
        &src,
        Weights { path: PathSource::Source, ..Weights::new(1.0, 1.0, 1.0) },
        Reconstruction::Rotation,
        None,
    )
    .unwrap();
    let mut cm = out.clone();
    cm.scale(content.units_to_cm);
    let hips = cm.skeleton.role(Role::Hips);
    let (traj_poses, out_poses) = (trajectory.clip.poses(), cm.poses());
    let xz = |v: glam::DVec3| glam::DVec2::new(v.x, v.z);
    let hips_error = out_poses
        .iter()
        .zip(&traj_poses)
        .map(|(a, b)| {
            (xz(a.positions[hips]) - xz(b.positions[trajectory.clip.skeleton.role(Role::Hips)]))
                .length()
        })
        .sum::<f64>()
        / out_poses.len() as f64;
    eprintln!("written hips against the trajectory clip's: {hips_error:.3} cm");
    // the hips sit over the root as the decoded motion puts them (this untrained model's
    // offsets reach about a centimetre)
    assert!(
        hips_error < 2.0,
        "the written hips are {hips_error} cm off the trajectory clip's on average"
    );
}

#[test]
fn a_still_root_above_the_hips_stays_still_and_the_hips_carry_the_motion() {
    use gpu_style::motion::features::Reconstruction;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let Some(data) = gpu_style::motion::dataset::shared_bandai(root).unwrap() else {
        eprintln!("NOTE: the shared Bandai data is missing; the root-convention check did not run");
        return;
    };
    // Bandai's joint_Root stays at the origin and Hips moves; the content's own features,
    // decoded and written back, must keep that and every joint where it was
    let raw = Clip::read(&data.join("dataset-2_walk_normal_001.bvh"), None).unwrap();
    let content = PreparedClip::new("walk", raw.clone());
    let out =
        gpu_style::transfer::to_content_clip(&content, &content.features, Reconstruction::Rotation);
    let (a, b) = (raw.poses(), out.poses());
    let top = raw.skeleton.root();
    let moved =
        b.iter().map(|p| (p.positions[top] - b[0].positions[top]).length()).fold(0f64, f64::max);
    assert!(moved < 1e-6, "the output's root moved {moved} cm");
    let worst = a
        .iter()
        .zip(&b)
        .flat_map(|(p, q)| p.positions.iter().zip(&q.positions).map(|(x, y)| (*x - *y).length()))
        .fold(0f64, f64::max);
    assert!(worst < 0.01, "a joint came back {worst} cm off");
}

#[test]
fn the_contact_clips_timeline_is_followed() {
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::features::{prepare, Reconstruction};
    use gpu_style::transfer::{time_warp, transfer, LockSource};
    let (m, content) = shipped();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let stance =
        |c: &[[bool; 2]]| [0, 1].map(|k| c.iter().filter(|x| x[k]).count() as f64 / c.len() as f64);
    let labels = |clip: &Clip| {
        let mut cm = clip.clone();
        cm.scale(content.units_to_cm);
        let (p, poses, ..) = prepare(cm);
        foot_contacts(&p.skeleton, &poses)
    };
    let own = stance(&foot_contacts(&content.clip.skeleton, &content.clip.poses()));
    let (mut off_locked, mut off_free, mut n) = (0.0, 0.0, 0);
    let mut changes = gpu_style::eval::contact_pr::PrCounts::default();
    for name in ["synth_old", "synth_bouncy", "synth_crouched", "synth_proud", "synth_limping"] {
        let c = PreparedClip::new(
            name,
            Clip::read(&root.join("assets/clips").join(format!("{name}.bvh")), None).unwrap(),
        );
        let src =
            Sources { content: &content, style: &content, contact: Some(&c), trajectory: None };
        let locked = labels(
            &transfer(
                gpu(),
                &m,
                &src,
                Weights::new(0.0, 1.0, 0.0),
                Reconstruction::Rotation,
                Some(LockSource::ContactNet),
            )
            .unwrap(),
        );
        // contact weight 0: the content's own timing, locked through f_δ
        let free = labels(
            &transfer(
                gpu(),
                &m,
                &src,
                Weights::new(0.0, 0.0, 0.0),
                Reconstruction::Rotation,
                Some(LockSource::ContactNet),
            )
            .unwrap(),
        );
        let timeline = time_warp(&foot_contacts(&c.clip.skeleton, &c.clip.poses()), locked.len());
        let want = stance(&timeline);
        changes.add(gpu_style::eval::contact_pr::contact_pr(&locked, &timeline));
        let (g, f) = (stance(&locked), stance(&free));
        eprintln!("{name}: stance per foot {g:.3?} at contact weight 1, {f:.3?} at weight 0 (the content's timing); the clip's {want:.3?}; the content's {own:.3?}");
        for k in 0..2 {
            off_locked += (g[k] - want[k]).abs();
            off_free += (f[k] - want[k]).abs();
            n += 1;
        }
    }
    let (off_locked, off_free) = (off_locked / n as f64, off_free / n as f64);
    let (p, r) = (changes.precision(), changes.recall());
    eprintln!("mean |stance − the contact clip's|: {off_locked:.3} following its timeline, {off_free:.3} at weight 0; contact changes P {p:.3} R {r:.3}");
    // the feet are driven by the timeline itself (`foot_lock::drive_feet`): the issue's
    // targets are a stance within 0.05 and changes matched with P/R ≥ 0.8
    assert!(
        off_locked <= 0.05,
        "the output's stance is {off_locked:.3} off the contact clips' on average"
    );
    assert!(p >= 0.8 && r >= 0.8, "contact changes matched the clips' with P {p:.3} R {r:.3}");
    assert!(
        off_locked < off_free,
        "following the contact clip's timeline should bring the stance nearer to it"
    );
}

/// Contact control on real motion: a held-out Bandai walk as its own style, with the timing of
/// a held-out walk in the active style. Each foot's stance is within the target's 0.05 of the
/// contact clip's (time-warped), and the state changes match it. A driven swing whose least
/// rise stopped at 3 cm under a slowly rising profile held the toe for a frame, and the labels
/// ran that foot's stances on past the timeline's (0.055).
#[test]
fn contact_control_follows_a_real_contact_clip_on_each_foot() {
    use gpu_style::eval::contact_pr::contact_pr;
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::features::{prepare, Reconstruction};
    use gpu_style::transfer::{time_warp, transfer, LockSource};
    let Some((m, content, contact)) =
        held_out_bandai_walk_and("walk_active_020", "the contact-control check")
    else {
        return;
    };
    let src =
        Sources { content: &content, style: &content, contact: Some(&contact), trajectory: None };
    // as `gpu-style transfer --contact` runs by default
    let w = Weights {
        latent: LatentOptions::DEFAULT,
        path: gpu_style::transfer::PathSource::Source,
        ..Weights::new(1.0, 1.0, 1.0)
    };
    let out =
        transfer(gpu(), &m, &src, w, Reconstruction::Rotation, Some(LockSource::ContactSource))
            .unwrap();
    let (prepared, poses, ..) = prepare(out);
    let labels = foot_contacts(&prepared.skeleton, &poses);
    let timeline =
        time_warp(&foot_contacts(&contact.clip.skeleton, &contact.clip.poses()), labels.len());
    let stance =
        |c: &[[bool; 2]], k: usize| c.iter().filter(|x| x[k]).count() as f64 / c.len() as f64;
    let pr = contact_pr(&labels, &timeline);
    for k in 0..2 {
        let (out, want) = (stance(&labels, k), stance(&timeline, k));
        eprintln!("foot {k}: stance {out:.3} against the contact clip's {want:.3}");
        assert!((out - want).abs() <= 0.05, "foot {k}: stance {out:.3} against {want:.3}");
    }
    let (p, r) = (pr.precision(), pr.recall());
    eprintln!("contact changes P {p:.3} R {r:.3}");
    assert!(p >= 0.8 && r >= 0.8, "contact changes matched with P {p:.3} R {r:.3}");
}

#[test]
fn contact_timelines_blend_through_the_gait_phase() {
    use gpu_style::motion::contact::stance_stats;
    use gpu_style::transfer::blend_timelines;
    // foot 0 steps every `period` frames, down for `down` of them; foot 1 half a cycle later
    let gait = |period: usize, down: usize, n: usize| -> Vec<[bool; 2]> {
        (0..n)
            .map(|t| {
                [(t + period - 3) % period < down, (t + period / 2 + period - 3) % period < down]
            })
            .collect()
    };
    let n = 240;
    let (a, b) = (gait(40, 24, n), gait(24, 10, n));
    assert_eq!(blend_timelines(&a, &b, 0.0), a, "weight 0 keeps the first timeline");
    assert_eq!(blend_timelines(&a, &b, 1.0), b, "weight 1 takes the second");
    let steps = |c: &[[bool; 2]]| stance_stats(c)[0].1;
    let share = |c: &[[bool; 2]]| c.iter().filter(|x| x[0]).count() as f64 / c.len() as f64;
    let half = blend_timelines(&a, &b, 0.5);
    let (sa, sb, sh) = (steps(&a), steps(&b), steps(&half));
    eprintln!(
        "steps {sa} / {sh} / {sb}; stance {:.3} / {:.3} / {:.3}",
        share(&a),
        share(&half),
        share(&b)
    );
    assert!(sa < sh && sh < sb, "halfway steps {sh} times, between {sa} and {sb}");
    let mid = 0.5 * (share(&a) + share(&b));
    assert!(
        (share(&half) - mid).abs() < 0.05,
        "halfway stance {:.3}, not near {mid:.3}",
        share(&half)
    );
}

#[test]
fn a_contact_clip_at_its_own_rate_keeps_its_cadence() {
    use gpu_style::motion::contact::{debounce, foot_contacts, MIN_PHASE_FRAMES};
    use gpu_style::transfer::{contact_timeline, ContactTiming};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |name: &str| {
        PreparedClip::new(
            name,
            Clip::read(&root.join("assets/clips").join(format!("{name}.bvh")), None).unwrap(),
        )
    };
    let (content, contact) = (read("synth_neutral"), read("synth_limping"));
    let theirs =
        debounce(&foot_contacts(&contact.clip.skeleton, &contact.clip.poses()), MIN_PHASE_FRAMES);
    // twice the clip's length: the clip's own timeline, then again from its start
    let frames = 2 * theirs.len();
    let labels = |c: &PreparedClip| foot_contacts(&c.clip.skeleton, &c.clip.poses());
    let (ours, theirs_raw) = (labels(&content), labels(&contact));
    let own = contact_timeline(&ours, &theirs_raw, frames, 1.0, ContactTiming::Own);
    assert_eq!(own.len(), frames);
    let inside = |t: usize| t > MIN_PHASE_FRAMES && t + MIN_PHASE_FRAMES < theirs.len();
    let differ = (0..theirs.len()).filter(|&t| inside(t) && own[t] != theirs[t]).count();
    assert_eq!(differ, 0, "at its own rate the timeline is the clip's, frame for frame");
    let warped = contact_timeline(&ours, &theirs_raw, frames, 1.0, ContactTiming::Warp);
    let onsets = |c: &[[bool; 2]]| (1..c.len()).filter(|&t| c[t][0] && !c[t - 1][0]).count();
    let (o, w) = (onsets(&own), onsets(&warped));
    assert!(o >= 2 * w - 1, "looped twice it steps {o} times, stretched {w}: the cadence is kept");
}

/// The shipped models and the synthetic neutral walk retargeted onto the CMU skeleton of
/// assimp-testmodels, at 120 fps in that file's units (with its frame count there); None, with
/// a note, where assimp-testmodels is not installed.
fn neutral_walk_on_the_cmu_rig(
) -> Option<(TransferModels<gpu_style::backend::gpu::GpuBackend>, PreparedClip, usize)> {
    let cmu = std::path::Path::new("/usr/share/assimp/models/BVH/01_01.bvh");
    if !cmu.exists() {
        eprintln!("NOTE: {} is missing (install assimp-testmodels); not run", cmu.display());
        return None;
    }
    let (m, neutral) = shipped();
    let onto = PreparedClip::new("cmu", Clip::read(cmu, None).unwrap());
    let mut on_cmu =
        gpu_style::motion::retarget::retarget(&neutral.clip, &onto.clip.single_frame(0).unwrap());
    on_cmu.to_file_units(onto.floor, onto.units_to_cm);
    let frames = neutral.file_frames * 4;
    let content = PreparedClip::new("neutral on cmu", on_cmu.resample_to_file(120.0, frames));
    Some((m, content, frames))
}

#[test]
fn contact_control_follows_the_timeline_on_a_content_of_another_rig() {
    // The synthetic neutral walk retargeted onto the CMU skeleton of assimp-testmodels at 120
    // fps, in that file's units, as content; the bouncy example's timing. The feet are driven
    // on the content's own rig, so the file written keeps the timeline's changes there.
    use gpu_style::eval::contact_pr::contact_pr;
    use gpu_style::motion::contact::{debounce, foot_contacts, MIN_PHASE_FRAMES};
    use gpu_style::motion::features::{prepare, Reconstruction};
    use gpu_style::transfer::{time_warp, transfer, LockSource};
    let Some((m, content, frames)) = neutral_walk_on_the_cmu_rig() else { return };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let timing = PreparedClip::new(
        "bouncy",
        Clip::read(&root.join("assets/clips/synth_bouncy.bvh"), None).unwrap(),
    );
    let src =
        Sources { content: &content, style: &content, contact: Some(&timing), trajectory: None };
    let out = transfer(
        gpu(),
        &m,
        &src,
        Weights::new(0.0, 1.0, 0.0),
        Reconstruction::Rotation,
        Some(LockSource::ContactNet),
    )
    .unwrap();
    assert_eq!(
        (out.fps, out.frames()),
        (120.0, frames),
        "written at the content's rate and length"
    );
    // the output's labels, read as any clip's are (cm, 30 fps, floor at 0)
    let mut cm = out.clone();
    cm.scale(content.units_to_cm);
    let (p, poses, ..) = prepare(cm);
    let got = foot_contacts(&p.skeleton, &poses);
    let want = time_warp(
        &debounce(&foot_contacts(&timing.clip.skeleton, &timing.clip.poses()), MIN_PHASE_FRAMES),
        got.len(),
    );
    let pr = contact_pr(&got, &want);
    let stance = |c: &[[bool; 2]]| {
        c.iter().map(|x| (x[0] as u8 + x[1] as u8) as f64).sum::<f64>() / (2 * c.len()) as f64
    };
    let (sg, sw) = (stance(&got), stance(&want));
    eprintln!(
        "on the CMU rig: stance {sg:.3} against the timeline's {sw:.3}; changes P {:.3} R {:.3}",
        pr.precision(),
        pr.recall()
    );
    assert!((sg - sw).abs() <= 0.05, "stance {sg:.3} against the timeline's {sw:.3}");
    assert!(
        pr.precision() >= 0.8 && pr.recall() >= 0.8,
        "changes P {:.3} R {:.3}",
        pr.precision(),
        pr.recall()
    );
}

#[test]
fn the_default_lock_stands_the_feet_through_the_contents_phases_on_another_rig() {
    // The synthetic neutral walk on the CMU skeleton at 120 fps, in that file's units, in the
    // old style, no contact clip: the default lock drives the feet through the content's own
    // contact labels (the contact source), on the content's rig, and the body stands over its
    // feet as the content's does.
    use gpu_style::eval::contact_pr::contact_pr;
    use gpu_style::eval::motion_metrics::foot_skating;
    use gpu_style::motion::contact::foot_contacts;
    use gpu_style::motion::features::{prepare, Reconstruction};
    use gpu_style::transfer::{transfer, LockSource};
    let Some((m, content, frames)) = neutral_walk_on_the_cmu_rig() else { return };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let style = PreparedClip::new(
        "old",
        Clip::read(&root.join("assets/clips/synth_old.bvh"), None).unwrap(),
    );
    let src = Sources { content: &content, style: &style, contact: None, trajectory: None };
    let out = transfer(
        gpu(),
        &m,
        &src,
        Weights::new(1.0, 1.0, 1.0),
        Reconstruction::Rotation,
        Some(LockSource::ContactSource),
    )
    .unwrap();
    assert_eq!((out.fps, out.frames()), (120.0, frames));
    // both read as any clip is (cm, 30 fps, floor at 0)
    let measure = |c: &Clip| {
        let poses = c.poses();
        let hips = c.skeleton.role(Role::Hips);
        let height = poses.iter().map(|q| q.positions[hips].y).sum::<f64>() / poses.len() as f64;
        (foot_contacts(&c.skeleton, &poses), foot_skating(&c.skeleton, &poses).fv(), height)
    };
    let mut cm = out.clone();
    cm.scale(content.units_to_cm);
    let (got, fv_out, hips_out) = measure(&prepare(cm).0);
    let (want, fv_in, hips_in) = measure(&content.clip);
    let pr = contact_pr(&got, &want);
    let stance = |c: &[[bool; 2]]| {
        c.iter().map(|x| (x[0] as u8 + x[1] as u8) as f64).sum::<f64>() / (2 * c.len()) as f64
    };
    let (sg, sw) = (stance(&got), stance(&want));
    eprintln!(
        "default lock on the CMU rig: stance {sg:.3} against the content's {sw:.3}; changes P \
         {:.3} R {:.3}; Fv {fv_out:.3} against {fv_in:.3}; hips {hips_out:.1} cm against \
         {hips_in:.1}",
        pr.precision(),
        pr.recall()
    );
    assert!((sg - sw).abs() <= 0.03, "stance {sg:.3} against the content's {sw:.3}");
    assert!(
        pr.precision() >= 0.9 && pr.recall() >= 0.9,
        "P {:.3} R {:.3}",
        pr.precision(),
        pr.recall()
    );
    assert!(fv_out <= fv_in, "Fv {fv_out:.3} against the content's {fv_in:.3}");
    assert!((hips_out - hips_in).abs() <= 3.0, "hips {hips_out:.1} cm against {hips_in:.1}");
}

#[test]
fn refinement_reads_the_feet_as_they_stand_on_the_contents_rig() {
    // The synthetic neutral walk carried onto CMU's rig, whose right leg is 2% longer, stands
    // its right foot lower there than on the model's skeleton, relative to the left. Refinement
    // reads each decoded foot joint's height as it will stand when written on that rig
    // (`WrittenRig::raised`): for the content's own features, the model skeleton's heights plus
    // those offsets are the content's own heights, frame by frame.
    use gpu_style::motion::contact::{foot_contacts, foot_joints};
    use gpu_style::transfer::{onto_model, WrittenRig};
    let Some((m, carried, _)) = neutral_walk_on_the_cmu_rig() else { return };
    let on_model = onto_model(&m, &carried);
    let raised = WrittenRig::new(&carried, &on_model.clip).raised(&on_model.features);
    let (own, model) = (carried.clip.poses(), on_model.clip.poses());
    let (own_feet, model_feet) =
        (foot_joints(&carried.clip.skeleton), foot_joints(&on_model.clip.skeleton));
    assert_eq!(raised.len(), own.len() * 4);
    let mut errors: Vec<f64> = (0..own.len())
        .flat_map(|t| (0..4).map(move |k| (t, k)))
        .map(|(t, k)| {
            let read = model[t].positions[model_feet[k]].y + raised[t * 4 + k] as f64;
            (read - own[t].positions[own_feet[k]].y).abs()
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    let (median, p95) = (errors[errors.len() / 2], errors[errors.len() * 95 / 100]);
    eprintln!(
        "heights read against the content's own: median {median:.3}, 95th percentile {p95:.3} cm"
    );
    assert!(median < 0.3 && p95 < 1.0, "median {median:.3}, 95th percentile {p95:.3} cm");
    // at stance the right foot stands lower against the left than on the model's skeleton
    let planted = foot_contacts(&carried.clip.skeleton, &own);
    let stance_median = |k: usize| {
        let mut v: Vec<f32> =
            (0..own.len()).filter(|&t| planted[t][k / 2]).map(|t| raised[t * 4 + k]).collect();
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let [l_ankle, l_toe, r_ankle, r_toe] = [0, 1, 2, 3].map(stance_median);
    eprintln!(
        "raised at stance: ankles {l_ankle:.2}, {r_ankle:.2}; toes {l_toe:.2}, {r_toe:.2} cm"
    );
    assert!(l_ankle - r_ankle > 1.0, "ankles raised {l_ankle:.2} (left), {r_ankle:.2} (right)");
    assert!(l_toe - r_toe > 1.0, "toes raised {l_toe:.2} (left), {r_toe:.2} (right)");
}

#[test]
fn a_raw_output_on_a_rig_with_unequal_legs_keeps_the_contents_feet_level() {
    // CMU's right leg is 2% longer than its left. The synthetic neutral walk carried onto that
    // rig stands 2 cm lower on its right foot; levelled (as a capture on that rig stands), it
    // is the content. Retargeting scales each ankle by its own leg's ratio, so the network,
    // which decodes level feet, would come back with one foot below the content's floor and
    // the other above it: the raw output's feet are set level as the content's are.
    use gpu_style::motion::features::{prepare, Reconstruction};
    use gpu_style::motion::foot_lock::{ankle_ground_levels, shift_feet_apart};
    use gpu_style::transfer::transfer;
    let Some((m, carried, _)) = neutral_walk_on_the_cmu_rig() else { return };
    let [l, r] = ankle_ground_levels(&carried.clip.skeleton, &carried.clip.poses());
    assert!((l - r).abs() > 1.0, "the carried walk's ankles stand {:.2} cm apart", l - r);
    let mut level = carried.clip.clone();
    shift_feet_apart(&mut level, -(l - r) / 2.0);
    let content = PreparedClip::new("level neutral on cmu", level);
    let [cl, cr] = ankle_ground_levels(&content.clip.skeleton, &content.clip.poses());
    assert!((cl - cr).abs() < 0.1, "levelled: {cl:.2} and {cr:.2} cm");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let style = PreparedClip::new(
        "old",
        Clip::read(&root.join("assets/clips/synth_old.bvh"), None).unwrap(),
    );
    let src = Sources { content: &content, style: &style, contact: None, trajectory: None };
    let out =
        transfer(gpu(), &m, &src, Weights::new(1.0, 1.0, 1.0), Reconstruction::Rotation, None)
            .unwrap();
    let (out, poses, ..) = prepare(out);
    let [ol, or] = ankle_ground_levels(&out.skeleton, &poses);
    eprintln!("raw output's ankles {ol:.2} and {or:.2} cm, the content's {cl:.2} and {cr:.2}");
    assert!(
        ((ol - or) - (cl - cr)).abs() <= 0.5,
        "the output's ankles stand {:.2} cm apart, the content's {:.2}",
        ol - or,
        cl - cr
    );
}
