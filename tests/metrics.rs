//! Fv and the trajectory errors on constructed cases with known answers.
use glam::{DQuat, DVec3};
use gpu_style::eval::motion_metrics::{foot_skating, foot_skating_parts, trajectory_error};
use gpu_style::motion::clip::Pose;
use gpu_style::motion::synth::{self, GaitParams, SynthStyle};

fn poses_with_feet(
    skel: &gpu_style::motion::skeleton::Skeleton,
    frames: usize,
    height: f64,
    slide_per_frame: f64,
) -> Vec<Pose> {
    (0..frames)
        .map(|t| {
            let p = DVec3::new(slide_per_frame * t as f64, height, 0.0);
            Pose { positions: vec![p; skel.len()], rotations: vec![DQuat::IDENTITY; skel.len()] }
        })
        .collect()
}

/// The synthetic walk's skeleton, whose foot joints the constructed poses move.
fn synthetic_skeleton() -> gpu_style::motion::skeleton::Skeleton {
    let c = synth::generate(SynthStyle::Neutral, GaitParams::for_style(SynthStyle::Neutral), 10, 1)
        .unwrap();
    gpu_style::motion::clip::Clip::from_bvh(&c.bvh, None, "synth").unwrap().skeleton
}

#[test]
fn foot_skating_counts_sliding_feet_on_the_floor_only() {
    let skeleton = synthetic_skeleton();
    let s = &skeleton;
    // every foot joint slides 1 cm per frame on the floor: weight 1, Fv = 1
    let on_floor = foot_skating(s, &poses_with_feet(s, 11, 0.0, 1.0));
    assert_eq!(on_floor.counted, 10 * 4);
    assert!((on_floor.fv() - 1.0).abs() < 1e-12, "{}", on_floor.fv());
    // at 1.25 cm (half of H) the weight is 2 − √2
    let half = foot_skating(s, &poses_with_feet(s, 11, 1.25, 1.0));
    assert!((half.fv() - (2.0 - 2f64.sqrt())).abs() < 1e-12, "{}", half.fv());
    // above H nothing counts; standing still scores 0
    assert_eq!(foot_skating(s, &poses_with_feet(s, 11, 3.0, 1.0)).counted, 0);
    assert_eq!(foot_skating(s, &poses_with_feet(s, 11, 0.0, 0.0)).fv(), 0.0);
}

#[test]
fn fv_splits_into_planted_and_in_the_air_parts_that_add_up() {
    let skeleton = synthetic_skeleton();
    let s = &skeleton;
    // every foot joint slides 1 cm a frame on the floor; the left foot is planted for the
    // first 4 of the 10 counted frames, the right one throughout
    let poses = poses_with_feet(s, 11, 0.0, 1.0);
    let contacts: Vec<[bool; 2]> = (0..11).map(|t| [t < 4, true]).collect();
    let [planted, in_air] = foot_skating_parts(s, &poses, &contacts);
    let fv = foot_skating(s, &poses).fv();
    assert!((planted + in_air - fv).abs() < 1e-12, "{planted} + {in_air} against Fv {fv}");
    // 40 terms of 1 cm: 2 · 4 (left, planted) + 2 · 10 (right) planted, 2 · 6 in the air
    assert!((planted - 28.0 / 40.0).abs() < 1e-12, "planted part {planted}");
    assert!((in_air - 12.0 / 40.0).abs() < 1e-12, "in-the-air part {in_air}");
    // feet above Fv's band count in neither part
    let high = poses_with_feet(s, 11, 3.0, 1.0);
    assert_eq!(foot_skating_parts(s, &high, &contacts), [0.0, 0.0]);
}

#[test]
fn trajectory_error_of_known_paths() {
    // 2 cm/frame forward against 1 cm/frame: after frame t the gap is t cm; mean over 11 frames 5
    let a: Vec<f32> = (0..11).flat_map(|_| [0.0, 2.0, 0.0]).collect();
    let b: Vec<f32> = (0..11).flat_map(|_| [0.0, 1.0, 0.0]).collect();
    let (xz, angle) = trajectory_error(&a, &b);
    assert!((xz - 5.0).abs() < 1e-9 && angle == 0.0, "{xz} {angle}");
    assert_eq!(trajectory_error(&a, &a), (0.0, 0.0));
    // turning at 0.1 rad/frame against straight: mean |yaw gap| = 0.1 · mean(0..10) = 0.5
    let turn: Vec<f32> = (0..11).flat_map(|_| [0.0, 1.0, 0.1]).collect();
    let (_, angle) = trajectory_error(&turn, &b);
    assert!((angle - 0.5).abs() < 1e-6, "{angle}");
}

use gpu_style::eval::fmd::{fmd, frechet, style_accuracy, style_confusion, Gaussian};

#[test]
fn frechet_distance_of_known_gaussians() {
    // diagonal covariances: d² = |μ₁ − μ₂|² + Σ (σ₁ − σ₂)²
    let a = Gaussian { mean: vec![0.0, 1.0], cov: vec![4.0, 0.0, 0.0, 1.0], dim: 2 };
    let b = Gaussian { mean: vec![3.0, 1.0], cov: vec![1.0, 0.0, 0.0, 9.0], dim: 2 };
    let want = 9.0 + (2.0f64 - 1.0).powi(2) + (1.0f64 - 3.0).powi(2);
    assert!((frechet(&a, &b) - want).abs() < 1e-9, "{} vs {want}", frechet(&a, &b));
    // a rotated (non-diagonal) pair: the distance is rotation invariant
    let (c, s) = (0.6f64, 0.8f64);
    let rot = |d: [f64; 2]| {
        vec![
            c * c * d[0] + s * s * d[1],
            c * s * (d[0] - d[1]),
            c * s * (d[0] - d[1]),
            s * s * d[0] + c * c * d[1],
        ]
    };
    let ar = Gaussian { mean: vec![0.0, 0.0], cov: rot([4.0, 1.0]), dim: 2 };
    let br = Gaussian { mean: vec![0.0, 0.0], cov: rot([1.0, 9.0]), dim: 2 };
    assert!((frechet(&ar, &br) - (1.0 + 4.0)).abs() < 1e-9, "{}", frechet(&ar, &br));
}

#[test]
fn fmd_of_a_set_against_itself_is_zero_even_when_singular() {
    // rows on a line: a rank-1 covariance in 3 dimensions
    let rows: Vec<Vec<f64>> = (0..50)
        .map(|i| {
            let t = i as f64 / 7.0;
            vec![t, 2.0 * t, -t]
        })
        .collect();
    let g = Gaussian::fit(&rows);
    assert!(frechet(&g, &g).abs() < 1e-9, "{}", frechet(&g, &g));
    assert!(fmd(std::slice::from_ref(&rows), std::slice::from_ref(&rows)).abs() < 1e-9);
}

#[test]
fn style_accuracy_counts_agreements() {
    assert_eq!(style_accuracy(&[(0, 0), (1, 2), (2, 2), (3, 1)]), 0.5);
}

#[test]
fn style_confusion_counts_by_target_then_prediction() {
    // (predicted, target): target 2 is hit once and taken for 1 once; target 1 for 3 once
    let c = style_confusion(&[(0, 0), (1, 2), (2, 2), (3, 1)], 4);
    assert_eq!(c, vec![vec![1, 0, 0, 0], vec![0, 0, 0, 1], vec![0, 1, 1, 0], vec![0, 0, 0, 0]]);
    // the diagonal over the total is SA
    let hits: usize = (0..4).map(|i| c[i][i]).sum();
    assert_eq!(hits as f64 / 4.0, style_accuracy(&[(0, 0), (1, 2), (2, 2), (3, 1)]));
}
