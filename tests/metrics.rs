//! Fv and the trajectory errors on constructed cases with known answers.
use glam::{DQuat, DVec3};
use gpu_style::eval::motion_metrics::{foot_skating, trajectory_error};
use gpu_style::motion::clip::Pose;
use gpu_style::motion::synth::{self, GaitParams, SynthStyle};

fn poses_with_feet(skel: &gpu_style::motion::skeleton::Skeleton, frames: usize, height: f64, slide_per_frame: f64) -> Vec<Pose> {
    (0..frames)
        .map(|t| {
            let p = DVec3::new(slide_per_frame * t as f64, height, 0.0);
            Pose { positions: vec![p; skel.len()], rotations: vec![DQuat::IDENTITY; skel.len()] }
        })
        .collect()
}

#[test]
fn foot_skating_counts_sliding_feet_on_the_floor_only() {
    let c = synth::generate(SynthStyle::Neutral, GaitParams::for_style(SynthStyle::Neutral), 10, 1).unwrap();
    let clip = gpu_style::motion::clip::Clip::from_bvh(&c.bvh, None, "synth").unwrap();
    let s = &clip.skeleton;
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
