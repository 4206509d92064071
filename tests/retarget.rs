//! Retargeting through the role map (`motion::retarget`): bone directions follow the source,
//! the legs' tops and the ankles follow it through the body map (scaled by the legs' ratio, the
//! ankles' ground level onto the target's), and foot contacts survive. Round trips on every rig
//! are in `tests/retarget_rigs.rs`.
use std::path::Path;

use glam::DVec3;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::contact::foot_contacts;
use gpu_style::motion::features::prepare;
use gpu_style::motion::retarget::{retarget, BodyMap};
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
    let map = BodyMap::between(
        &source.skeleton,
        &source.poses(),
        &reference.skeleton,
        &reference.poses(),
    );
    let (ps, pt) = (source.poses(), out.poses());
    // the foot bone is pitched from one rig's flat foot to the other's, so it is not compared
    let bones = [
        (Role::Hips, Role::Neck),
        (Role::LeftShoulder, Role::LeftElbow),
        (Role::RightElbow, Role::RightWrist),
        (Role::Neck, Role::Head),
    ];
    let mut worst: f64 = 0.0;
    let mut worst_cm: f64 = 0.0;
    for (s, t) in ps.iter().zip(&pt) {
        for (a, b) in bones {
            let ds = s.positions[source.skeleton.role(b)] - s.positions[source.skeleton.role(a)];
            let dt = t.positions[out.skeleton.role(b)] - t.positions[out.skeleton.role(a)];
            worst = worst.max(angle(ds, dt));
        }
        // the midpoint of the hip joints lands on the source's, mapped
        let top = |p: &gpu_style::motion::clip::Pose,
                   sk: &gpu_style::motion::skeleton::Skeleton| {
            0.5 * (p.positions[sk.role(Role::LeftHip)] + p.positions[sk.role(Role::RightHip)])
        };
        worst_cm =
            worst_cm.max((map.position(top(s, &source.skeleton)) - top(t, &out.skeleton)).length());
        // each ankle lies from its leg's top as the source's, scaled by that leg's ratio
        for (hip, ankle) in [(Role::LeftHip, Role::LeftAnkle), (Role::RightHip, Role::RightAnkle)] {
            let (ss, ts) = (&source.skeleton, &out.skeleton);
            let ratio = ts.path_length(ts.role(hip), ts.role(ankle))
                / ss.path_length(ss.role(hip), ss.role(ankle));
            let wanted = t.positions[ts.role(hip)]
                + (s.positions[ss.role(ankle)] - s.positions[ss.role(hip)]) * ratio;
            worst_cm = worst_cm.max((wanted - t.positions[ts.role(ankle)]).length());
        }
    }
    eprintln!("worst mapped-position difference: {worst_cm:.4} cm");
    assert!(
        worst_cm < 1e-3,
        "an ankle or the hips' midpoint is {worst_cm} cm off the mapped source's"
    );
    // the feet stand as the reference's do (its one frame: both feet down)
    let (floor, own) = (out.floor_height(&pt), reference.floor_height(&reference.poses()));
    assert!(
        (floor - own).abs() < 1.0,
        "the retargeted clip's floor is at {floor} cm, the reference's at {own} cm"
    );
    eprintln!("worst bone-direction difference: {worst:.4}°");
    assert!(worst < 0.01, "a bone is {worst}° off the source's");
}

/// CMU's right leg is 2% longer than its left, and captures on that rig keep the pelvis level
/// over it: 01_01's standing first frame puts the right ankle 1.7 cm below the left. A walk on
/// a skeleton with equal legs, carried there, stands its feet the same way (each leg scaled by
/// its own ratio), so outputs written on the rig stand as its captures do. Levelling the ankles
/// instead was tried and broke the round trip (docs/results.md).
#[test]
fn a_walk_carried_onto_unequal_legs_stands_its_feet_as_the_rigs_captures_do() {
    let Some(reference) = cmu_reference() else { return };
    let ankles = [Role::LeftAnkle, Role::RightAnkle].map(|r| reference.skeleton.role(r));
    let standing = reference.poses();
    let capture_gap = standing[0].positions[ankles[0]].y - standing[0].positions[ankles[1]].y;
    let carried = retarget(&synthetic_walk(), &reference);
    let poses = carried.poses();
    let lowest = |j: usize| poses.iter().map(|p| p.positions[j].y).fold(f64::INFINITY, f64::min);
    let carried_gap = lowest(ankles[0]) - lowest(ankles[1]);
    eprintln!(
        "left ankle above the right: the capture's standing frame {capture_gap:.2} cm, the carried walk's lowest {carried_gap:.2} cm"
    );
    assert!(capture_gap > 1.0, "01_01's first frame stands its ankles {capture_gap:.2} cm apart");
    assert!(
        (carried_gap - capture_gap).abs() < 0.6,
        "the carried walk's lowest ankles are {carried_gap:.2} cm apart, the capture's {capture_gap:.2}"
    );
}

#[test]
fn retargeting_keeps_the_foot_contacts() {
    let Some(reference) = cmu_reference() else { return };
    let source = synthetic_walk();
    let on_cmu = retarget(&source, &reference);
    let cs = foot_contacts(&source.skeleton, &source.poses());
    let agreement = |c: &Clip| {
        let ct = foot_contacts(&c.skeleton, &c.poses());
        cs.iter()
            .zip(&ct)
            .map(|(a, b)| (a[0] == b[0]) as usize + (a[1] == b[1]) as usize)
            .sum::<usize>() as f64
            / (2 * cs.len()) as f64
    };
    let agree = agreement(&on_cmu);
    eprintln!("Eq. 2 contacts agree on {:.1}% of foot-frames", 100.0 * agree);
    assert!(agree > 0.9, "contacts agree on only {agree}");
}
