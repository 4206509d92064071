//! Retargeting through the role map (`motion::retarget`): bone directions follow the source,
//! the hips follow it scaled by the legs' ratio (the floor levelled), foot contacts survive, and a round trip onto a
//! CMU skeleton and back lands near where it started.
use std::path::Path;

use glam::DVec3;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::contact::foot_contacts;
use gpu_style::motion::features::prepare;
use gpu_style::motion::retarget::{leg_length, retarget, retarget_planted};
use gpu_style::motion::skeleton::Role;
use gpu_style::motion::synth::{self, GaitParams, SynthStyle};

const CMU_CLIP: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

fn synthetic_walk() -> Clip {
    let style = SynthStyle::Proud;
    let c = synth::generate(style, GaitParams::for_style(style), 150, 4).unwrap();
    prepare(Clip::from_bvh(&c.bvh, None, "synth").unwrap()).0
}

/// A CMU skeleton with one frame of its own as the reference pose, or None without the clips.
fn cmu_reference() -> Option<Clip> {
    if !Path::new(CMU_CLIP).exists() {
        eprintln!("NOTE: {CMU_CLIP} is missing (install assimp-testmodels); retargeting onto CMU did not run");
        return None;
    }
    let mut c = prepare(Clip::read(Path::new(CMU_CLIP), None).unwrap()).0;
    c.rotations.truncate(1);
    c.translations.truncate(1);
    Some(c)
}

fn angle(a: DVec3, b: DVec3) -> f64 {
    a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn retargeted_bones_point_along_the_source() {
    let Some(reference) = cmu_reference() else { return };
    let source = synthetic_walk();
    let out = retarget(&source, &reference);
    assert_eq!(out.frames(), source.frames());
    assert_eq!(out.skeleton.names, reference.skeleton.names);
    let scale = leg_length(&reference.skeleton) / leg_length(&source.skeleton);
    let (ps, pt) = (source.poses(), out.poses());
    let bones = [
        (Role::Hips, Role::Neck),
        (Role::LeftHip, Role::LeftKnee),
        (Role::LeftKnee, Role::LeftAnkle),
        (Role::RightAnkle, Role::RightToe),
        (Role::LeftShoulder, Role::LeftElbow),
        (Role::RightElbow, Role::RightWrist),
        (Role::Neck, Role::Head),
    ];
    let mut worst: f64 = 0.0;
    for (s, t) in ps.iter().zip(&pt) {
        for (a, b) in bones {
            let ds = s.positions[source.skeleton.role(b)] - s.positions[source.skeleton.role(a)];
            let dt = t.positions[out.skeleton.role(b)] - t.positions[out.skeleton.role(a)];
            worst = worst.max(angle(ds, dt));
        }
        // the hips follow the source's, scaled, up to one vertical shift for the whole clip
        // (the levelling of the floor)
        let gap = t.positions[out.skeleton.role(Role::Hips)] - s.positions[source.skeleton.role(Role::Hips)] * scale;
        let first = pt[0].positions[out.skeleton.role(Role::Hips)] - ps[0].positions[source.skeleton.role(Role::Hips)] * scale;
        assert!((gap - first).length() < 1e-6 && gap.x.abs() < 1e-6 && gap.z.abs() < 1e-6, "hips off the scaled source's by {gap}, the first frame by {first}");
    }
    let floor = out.floor_height(&pt);
    assert!(floor.abs() < 1e-6, "the retargeted clip's floor is at {floor} cm");
    eprintln!("worst bone-direction difference: {worst:.4}°");
    assert!(worst < 0.01, "a bone is {worst}° off the source's");
}

#[test]
fn retargeting_keeps_the_foot_contacts_and_round_trips() {
    let Some(reference) = cmu_reference() else { return };
    let source = synthetic_walk();
    let free = retarget(&source, &reference);
    let on_cmu = retarget_planted(&source, &reference);
    let cs = foot_contacts(&source.skeleton, &source.poses());
    let agreement = |c: &Clip| {
        let ct = foot_contacts(&c.skeleton, &c.poses());
        cs.iter().zip(&ct).map(|(a, b)| (a[0] == b[0]) as usize + (a[1] == b[1]) as usize).sum::<usize>() as f64 / (2 * cs.len()) as f64
    };
    eprintln!("Eq. 2 contacts agree on {:.1}% of foot-frames without planting", 100.0 * agreement(&free));
    let agree = agreement(&on_cmu);
    eprintln!("Eq. 2 contacts agree on {:.1}% of foot-frames", 100.0 * agree);
    assert!(agree > 0.9, "contacts agree on only {agree}");

    // back onto the synthetic skeleton, with the source itself as the reference pose
    let back = retarget(&on_cmu, &source);
    let (p0, p1) = (source.poses(), back.poses());
    let mean = p0.iter().zip(&p1).flat_map(|(a, b)| a.positions.iter().zip(&b.positions).map(|(x, y)| (*x - *y).length())).sum::<f64>() / (p0.len() * source.skeleton.len()) as f64;
    eprintln!("round trip synthetic → CMU → synthetic: mean joint distance {mean:.3} cm");
    assert!(mean < 2.0, "the round trip moved joints by {mean} cm on average");
}
