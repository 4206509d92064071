//! Forward kinematics of the motion features (`wgsl/kinematics.wgsl`): GPU against the CPU
//! reference, the CPU backward against central finite differences, and the FK of a real clip's
//! features against the positions the same features store.
use crate::common::*;
use gpu_style::backend::prelude::*;
use gpu_style::motion::features::{self, FEATURES_PER_JOINT};
use gpu_style::motion::windows::NormStats;
use gpu_style::nn::kinematics::ForwardKinematics;

/// A random rig: joint 0 (and joint 1 where there are ≥ 3 joints) in the root chain, the rest
/// hanging off earlier joints, offsets of a few cm.
fn rig(seed: u64, joints: usize) -> Vec<f32> {
    let r = random(seed, joints * 4, 0.0, 1.0);
    (0..joints)
        .flat_map(|j| {
            let parent = if j == 0 || (j == 1 && joints >= 3) {
                -1.0
            } else {
                ((r[4 * j] * j as f32) as usize).min(j - 1) as f32
            };
            [
                parent,
                r[4 * j + 1] * 10.0 - 5.0,
                r[4 * j + 2] * 10.0 - 5.0,
                r[4 * j + 3] * 10.0 - 5.0,
            ]
        })
        .collect()
}

fn denorm(seed: u64, joints: usize) -> Vec<f32> {
    let f = 12 * joints;
    let mut d = random(seed, f, 0.5, 1.5);
    d.extend(random(seed + 1, f, -0.3, 0.3));
    d
}

fn case<B: Backend>(be: &B, frames: usize, joints: usize) -> Vec<Vec<f32>> {
    let f = 12 * joints;
    let x = be.from_slice(&random(3, frames * f, -1.0, 1.0), &[frames, f]).unwrap();
    let rg = be.from_slice(&rig(4, joints), &[joints, 4]).unwrap();
    let dn = be.from_slice(&denorm(5, joints), &[2, f]).unwrap();
    let (p, g) = be.fk_positions(&x, &rg, &dn).unwrap();
    let dp =
        be.from_slice(&random(6, frames * joints * 3, -1.0, 1.0), &[frames, joints, 3]).unwrap();
    let dx = be.fk_positions_backward(&x, &rg, &dn, &g, &dp).unwrap();
    [p, g, dx].iter().map(|t| be.to_vec(t).unwrap()).collect()
}

#[test]
fn fk_gpu_matches_cpu() {
    for (frames, joints) in [(1, 1), (7, 2), (65, 22), (3, 31)] {
        let (g, c) = (case(gpu(), frames, joints), case(&cpu(), frames, joints));
        for (i, name) in ["positions", "global rotations", "dx"].iter().enumerate() {
            assert_close(&format!("fk {frames}x{joints} {name}"), &g[i], &c[i], 1e-3, 1e-3);
        }
    }
}

#[test]
fn fk_backward_matches_finite_differences() {
    let be = cpu();
    let (frames, joints) = (2, 5);
    let f = 12 * joints;
    let x0 = random(10, frames * f, -1.0, 1.0);
    let rg = be.from_slice(&rig(11, joints), &[joints, 4]).unwrap();
    let dn = be.from_slice(&denorm(12, joints), &[2, f]).unwrap();
    let r = random(13, frames * joints * 3, -1.0, 1.0);
    let fk = |x: &[f32]| {
        be.to_vec(&be.fk_positions(&be.from_slice(x, &[frames, f]).unwrap(), &rg, &dn).unwrap().0)
            .unwrap()
    };
    let (_, g) = be.fk_positions(&be.from_slice(&x0, &[frames, f]).unwrap(), &rg, &dn).unwrap();
    let dx = be
        .fk_positions_backward(
            &be.from_slice(&x0, &[frames, f]).unwrap(),
            &rg,
            &dn,
            &g,
            &be.from_slice(&r, &[frames, joints, 3]).unwrap(),
        )
        .unwrap();
    fd_check("fk_positions", 1e-2, &x0, &r, fk, &be.to_vec(&dx).unwrap());
}

#[test]
fn fk_of_a_clip_reproduces_its_stored_positions() {
    // features of a synthetic walk, normalised by their own statistics: FK from the stored
    // rotations and the skeleton's offsets must land on the stored root-frame positions
    let clip = gpu_style::motion::synth::template_clip().unwrap();
    let poses = clip.poses();
    let feats = features::encode(&clip, &poses);
    let joints = feats.joints;
    let f = joints * FEATURES_PER_JOINT;
    let norm = NormStats::compute(feats.motion.chunks(f), f, 3);
    let mut x = feats.motion.clone();
    for row in x.chunks_mut(f) {
        norm.normalise(row);
    }
    {
        let be = gpu();
        let fk = ForwardKinematics::new(be, &clip.skeleton, Some(&norm)).unwrap();
        let (p, _) = fk.forward(be, &be.from_slice(&x, &[feats.frames, f]).unwrap()).unwrap();
        let p = be.to_vec(&p).unwrap();
        let stored: Vec<f32> = feats
            .motion
            .chunks(f)
            .flat_map(|row| (0..joints).flat_map(move |j| row[12 * j..12 * j + 3].to_vec()))
            .collect();
        assert_close("fk of the clip against its stored positions (cm)", &p, &stored, 0.0, 2e-3);
    }
    // a skeleton whose joints are not parents-first is refused by name
    let mut bad = clip.skeleton.clone();
    bad.parents[1] = Some(joints - 1);
    let err = ForwardKinematics::new(&cpu(), &bad, None).err().expect("refused").to_string();
    assert!(err.contains("before its parent"), "{err}");
}
