//! A round trip onto the model's skeleton (Bandai's, from the shipped generator's reference pose)
//! and back, with no network in between, on every rig we can get: the synthetic one, CMU's
//! (`assimp-testmodels`), a Mixamo-style one (namespaced names, fingers, twist bones, a foot
//! pitched down at rest, metres) and Bandai's own. Mapped joints come back within 1 cm, foot
//! pitch within 2°, and unmapped joints keep their input rotations.
use std::path::Path;

use glam::{DQuat, DVec3};
use gpu_style::motion::bvh::Bvh;
use gpu_style::motion::clip::{Clip, Pose};
use gpu_style::motion::features::prepare;
use gpu_style::motion::retarget::{retarget, FootRest};
use gpu_style::motion::skeleton::{Role, Skeleton, ALL_ROLES};
use gpu_style::motion::synth::{self, GaitParams, SynthStyle};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The shipped Bandai generator's reference pose: the skeleton transfer retargets onto.
fn model_reference() -> Clip {
    let meta =
        gpu_style::nn::checkpoint::read_meta(&root().join("models/transfer_bandai.safetensors"))
            .unwrap();
    let tc: gpu_style::models::bundle::TransferConfig =
        serde_json::from_value(meta.config).unwrap();
    gpu_style::models::bundle::reference_pose(&tc, "reference")
        .unwrap()
        .expect("the shipped generator has a reference pose")
}

fn synthetic_walk() -> Clip {
    let style = SynthStyle::Proud;
    let c = synth::generate(style, GaitParams::for_style(style), 150, 4).unwrap();
    Clip::from_bvh(&c.bvh, None, "synth").unwrap()
}

/// BVH text of a skeleton given as (name, parent, offset), one frame at rest.
fn rest_bvh(joints: &[(&str, Option<usize>, [f64; 3])], unit: f64) -> String {
    fn write(
        out: &mut String,
        joints: &[(&str, Option<usize>, [f64; 3])],
        j: usize,
        depth: usize,
        unit: f64,
    ) {
        let pad = "  ".repeat(depth);
        let (name, parent, o) = joints[j];
        let kind = if parent.is_none() { "ROOT" } else { "JOINT" };
        let channels = if parent.is_none() {
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        } else {
            "CHANNELS 3 Zrotation Xrotation Yrotation"
        };
        out.push_str(&format!(
            "{pad}{kind} {name}\n{pad}{{\n{pad}  OFFSET {} {} {}\n{pad}  {channels}\n",
            o[0] * unit,
            o[1] * unit,
            o[2] * unit
        ));
        let children: Vec<usize> = (0..joints.len()).filter(|&c| joints[c].1 == Some(j)).collect();
        if children.is_empty() {
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 {} 0\n{pad}  }}\n",
                3.0 * unit
            ));
        }
        for c in children {
            write(out, joints, c, depth + 1, unit);
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut s = String::from("HIERARCHY\n");
    write(&mut s, joints, 0, 0, unit);
    let channels = 6 + 3 * (joints.len() - 1);
    let mut frame = vec!["0".to_string(); channels];
    frame[1] = format!("{}", joints[0].2[1] * unit);
    s.push_str(&format!("MOTION\nFrames: 1\nFrame Time: 0.0333333\n{}\n", frame.join(" ")));
    s
}

/// A Mixamo-style rig: `mixamorig:` names, T-pose, a forearm twist bone, three-joint fingers, a
/// foot bone pitched 40° down at rest and an ankle 9 cm over the sole, written in metres.
fn mixamo_rest() -> Clip {
    let mut j: Vec<(&str, Option<usize>, [f64; 3])> = vec![
        ("mixamorig:Hips", None, [0.0, 98.0, 0.0]),
        ("mixamorig:Spine", Some(0), [0.0, 9.0, 0.5]),
        ("mixamorig:Spine1", Some(1), [0.0, 11.0, 0.0]),
        ("mixamorig:Spine2", Some(2), [0.0, 12.0, 0.0]),
        ("mixamorig:Neck", Some(3), [0.0, 16.0, -1.0]),
        ("mixamorig:Head", Some(4), [0.0, 9.0, 1.5]),
    ];
    for (side, x) in [("Left", 1.0), ("Right", -1.0)] {
        let n = |s: &str| -> &'static str {
            Box::leak(format!("mixamorig:{side}{s}").into_boxed_str())
        };
        let hips = 0;
        let up = j.len();
        j.push((n("UpLeg"), Some(hips), [9.0 * x, -6.0, 0.0]));
        j.push((n("Leg"), Some(up), [0.0, -42.0, 0.5]));
        j.push((n("Foot"), Some(up + 1), [0.0, -41.0, -2.0]));
        // the foot bone points forward and 40° down, so the toe base sits near the sole
        j.push((n("ToeBase"), Some(up + 2), [0.0, -8.0 * 0.8, 8.0 * 1.0]));
        let sh = j.len();
        j.push((n("Shoulder"), Some(3), [4.0 * x, 12.0, 0.0]));
        j.push((n("Arm"), Some(sh), [12.0 * x, 0.0, 0.0]));
        j.push((n("ForeArm"), Some(sh + 1), [27.0 * x, 0.0, 0.0]));
        j.push((n("ForeArmTwist"), Some(sh + 2), [12.0 * x, 0.0, 0.0]));
        j.push((n("Hand"), Some(sh + 3), [13.0 * x, 0.0, 0.0]));
        let hand = sh + 4;
        for finger in ["Index", "Middle", "Ring", "Thumb"] {
            let f1 = j.len();
            j.push((
                Box::leak(format!("mixamorig:{side}Hand{finger}1").into_boxed_str()),
                Some(hand),
                [9.0 * x, 0.0, if finger == "Thumb" { 3.0 } else { 0.0 }],
            ));
            j.push((
                Box::leak(format!("mixamorig:{side}Hand{finger}2").into_boxed_str()),
                Some(f1),
                [3.0 * x, 0.0, 0.0],
            ));
            j.push((
                Box::leak(format!("mixamorig:{side}Hand{finger}3").into_boxed_str()),
                Some(f1 + 1),
                [2.5 * x, 0.0, 0.0],
            ));
        }
    }
    let text = rest_bvh(&j, 0.01);
    Clip::from_bvh(&Bvh::parse("mixamo", &text).unwrap(), None, "mixamo").unwrap()
}

/// A clip on the Mixamo-style rig: the synthetic walk retargeted onto it, written in metres.
fn mixamo_walk() -> Clip {
    let (rest, ..) = prepare(mixamo_rest());
    let (walk, ..) = prepare(synthetic_walk());
    let mut out = retarget(&walk, &rest);
    // unmapped joints (twist, fingers) move on their own, so that keeping them is tested
    for (f, frame) in out.rotations.iter_mut().enumerate() {
        for (k, name) in rest.skeleton.names.iter().enumerate() {
            if name.contains("Hand") && name.ends_with(|c: char| c.is_ascii_digit())
                || name.contains("Twist")
            {
                frame[k] = DQuat::from_rotation_z(0.3 * (f as f64 * 0.1 + k as f64).sin());
            }
        }
    }
    out.scale(0.01);
    out
}

fn foot_pitch(s: &Skeleton, p: &Pose, ankle: Role, toe: Role) -> f64 {
    let d = p.positions[s.role(toe)] - p.positions[s.role(ankle)];
    d.y.atan2(DVec3::new(d.x, 0.0, d.z).length()).to_degrees()
}

struct RoundTrip {
    worst_cm: f64,
    /// frames where some mapped joint came back more than 1 cm off
    frames_over_1cm: usize,
    mean_cm: f64,
    worst_pitch_deg: f64,
    worst_unmapped_deg: f64,
}

/// The clip (prepared: cm, 30 fps, floor at 0) onto the model's skeleton and back, as
/// `transfer` does for content on another rig.
fn round_trip(clip: &Clip, model: &Clip) -> RoundTrip {
    let on_model = retarget(clip, model);
    let back = retarget(&on_model, clip);
    let s = &clip.skeleton;
    assert_eq!(back.skeleton.names, s.names);
    assert_eq!(back.frames(), clip.frames());
    let (a, b) = (clip.poses(), back.poses());
    let mapped: Vec<usize> = ALL_ROLES.iter().map(|&r| s.role(r)).collect();
    let (mut worst, mut sum, mut pitch, mut unmapped) = (0f64, 0f64, 0f64, 0f64);
    let mut frames_over = 0;
    for (f, (p, q)) in a.iter().zip(&b).enumerate() {
        let mut frame_worst: f64 = 0.0;
        for &j in &mapped {
            let d = (p.positions[j] - q.positions[j]).length();
            frame_worst = frame_worst.max(d);
            sum += d;
        }
        worst = worst.max(frame_worst);
        frames_over += (frame_worst > 1.0) as usize;
        for (ankle, toe) in [(Role::LeftAnkle, Role::LeftToe), (Role::RightAnkle, Role::RightToe)] {
            pitch = pitch.max((foot_pitch(s, p, ankle, toe) - foot_pitch(s, q, ankle, toe)).abs());
        }
        // clavicles are set by the retarget (the shoulder's place), not kept
        let clavicles = [Role::LeftShoulder, Role::RightShoulder].map(|r| s.parents[s.role(r)]);
        for j in (0..s.len()).filter(|j| {
            !mapped.contains(j) && !s.spine_chain().contains(j) && !clavicles.contains(&Some(*j))
        }) {
            unmapped =
                unmapped.max(clip.rotations[f][j].angle_between(back.rotations[f][j]).to_degrees());
        }
    }
    RoundTrip {
        worst_cm: worst,
        frames_over_1cm: frames_over,
        mean_cm: sum / (a.len() * mapped.len()) as f64,
        worst_pitch_deg: pitch,
        worst_unmapped_deg: unmapped,
    }
}

fn check(name: &str, raw: Clip) {
    check_through(name, raw, &model_reference());
}

/// The round trip through `model` (a reference pose on the skeleton in between).
fn check_through(name: &str, raw: Clip, model: &Clip) {
    let (clip, ..) = prepare(raw);
    let (rm, rc) = (
        FootRest::of(&model.skeleton, &model.poses()),
        FootRest::of(&clip.skeleton, &clip.poses()),
    );
    eprintln!("{name}: model rig {rm:?}, this rig {rc:?}");
    let r = round_trip(&clip, model);
    eprintln!(
        "{name}: worst joint {:.3} cm, mean {:.3} cm, foot pitch {:.3}°, unmapped rotations {:.3}°",
        r.worst_cm, r.mean_cm, r.worst_pitch_deg, r.worst_unmapped_deg
    );
    assert!(
        r.worst_cm <= 1.0,
        "{name}: a mapped joint came back {:.2} cm off ({} of {} frames over 1 cm)",
        r.worst_cm,
        r.frames_over_1cm,
        clip.frames()
    );
    assert!(r.worst_pitch_deg <= 2.0, "{name}: foot pitch came back {:.2}° off", r.worst_pitch_deg);
    assert!(
        r.worst_unmapped_deg <= 0.01,
        "{name}: an unmapped joint's rotation changed by {:.3}°",
        r.worst_unmapped_deg
    );
}

#[test]
fn round_trip_on_the_synthetic_rig() {
    check("synthetic", synthetic_walk());
}

#[test]
fn round_trip_on_the_mixamo_style_rig() {
    check("mixamo-style", mixamo_walk());
}

#[test]
fn round_trip_on_the_cmu_rig() {
    for name in ["01_01.bvh", "01_03.bvh", "Boxing_Toes.bvh"] {
        let path = Path::new("/usr/share/assimp/models/BVH").join(name);
        if !path.exists() {
            eprintln!(
                "NOTE: {} is missing (install assimp-testmodels); the CMU round trip did not run",
                path.display()
            );
            return;
        }
        check(name, Clip::read(&path, None).unwrap());
    }
}

/// Bandai's rig is the model's, so transfer does not retarget it: its round trip goes through
/// the CMU skeleton instead, on a walk and a run of the shared data.
#[test]
fn round_trip_on_the_bandai_rig() {
    let cmu = Path::new("/usr/share/assimp/models/BVH/01_01.bvh");
    let Some(data) = gpu_style::motion::dataset::shared_bandai(root()).unwrap() else {
        eprintln!("NOTE: the shared Bandai data is missing; its round trip did not run");
        return;
    };
    if !cmu.exists() {
        eprintln!(
            "NOTE: {} is missing (install assimp-testmodels); the Bandai round trip did not run",
            cmu.display()
        );
        return;
    }
    let (cmu, ..) = prepare(Clip::read(cmu, None).unwrap());
    let reference = cmu.single_frame(100).unwrap();
    for name in ["dataset-2_walk_normal_001.bvh", "dataset-2_run_active_001.bvh"] {
        check_through(name, Clip::read(&data.join(name), None).unwrap(), &reference);
    }
}

/// Knees and elbows are hinges on the model's rig (Bandai's knees bend about one axis to within
/// 0.2° over the whole data set), and a retargeted clip keeps them so: each one's rotation
/// differs from the reference's only by a turn about the reference's hinge, the normal of its
/// two bones, however the source rig twists (a knee aimed by shortest arcs left that axis by
/// 3–5°, and the manifold decoded such clips with gliding feet).
#[test]
fn retargeted_knees_and_elbows_bend_about_the_reference_hinge() {
    let model = model_reference();
    let s = &model.skeleton;
    let mut clips = vec![("synthetic", synthetic_walk()), ("mixamo-style", mixamo_walk())];
    for name in ["01_01.bvh", "Boxing_Toes.bvh"] {
        let path = Path::new("/usr/share/assimp/models/BVH").join(name);
        if path.exists() {
            clips.push((name, Clip::read(&path, None).unwrap()));
        } else {
            eprintln!("NOTE: {} is missing (install assimp-testmodels)", path.display());
        }
    }
    let hinges = [
        (Role::LeftKnee, Role::LeftAnkle),
        (Role::RightKnee, Role::RightAnkle),
        (Role::LeftElbow, Role::LeftWrist),
        (Role::RightElbow, Role::RightWrist),
    ];
    for (name, raw) in clips {
        let (clip, ..) = prepare(raw);
        let out = retarget(&clip, &model);
        for (joint, child) in hinges {
            let (j, c) = (s.role(joint), s.role(child));
            assert_eq!(
                s.parents[c],
                Some(j),
                "the model rig's {joint:?} is its {child:?}'s parent"
            );
            // the hinge in the joint's parent frame: the normal of its bone and the next one
            let (bone, next) =
                (model.translations[0][j], model.rotations[0][j] * model.translations[0][c]);
            let axis = bone.cross(next);
            assert!(
                axis.length() > 0.05 * bone.length() * next.length(),
                "the reference pose's {joint:?} is too straight to show its hinge"
            );
            let axis = axis.normalize();
            let off_hinge = (0..out.frames())
                .map(|f| {
                    let (turn_axis, angle) =
                        (out.rotations[f][j] * model.rotations[0][j].inverse()).to_axis_angle();
                    let v = turn_axis * angle;
                    (v - axis * v.dot(axis)).length().to_degrees()
                })
                .fold(0.0, f64::max);
            eprintln!("{name}: {joint:?} off its hinge by at most {off_hinge:.4}°");
            assert!(
                off_hinge < 0.1,
                "{name}: the retargeted {joint:?} left its hinge by {off_hinge:.2}°"
            );
        }
    }
}

/// The reference pose a generator is trained with (`neutral_pose`): a frame that stands on
/// both feet with the body at the data's usual height, on the synthetic set and, where it is
/// shared, on Bandai's (whose first training frame, a run's lean, stood 14 cm low).
#[test]
fn the_neutral_reference_pose_stands_on_both_feet_at_the_data_height() {
    use gpu_style::motion::foot_lock::mean_hips_height;
    use gpu_style::motion::retarget::neutral_pose;
    let mut sets = vec![(
        "synthetic".to_string(),
        gpu_style::eval::sets::synthetic_clips(4, 1).unwrap(),
        gpu_style::motion::synth::template_clip().unwrap(),
    )];
    if let Some(data) = gpu_style::motion::dataset::shared_bandai(root()).unwrap() {
        let names = [
            "dataset-2_walk_normal_002.bvh",
            "dataset-2_walk_elderly_002.bvh",
            "dataset-2_run_active_001.bvh",
        ];
        let entries: Vec<_> = gpu_style::motion::dataset::list_clips_and_unmatched(
            &data,
            &gpu_style::motion::dataset::Layout::BandaiNamco,
        )
        .unwrap()
        .0
        .into_iter()
        .filter(|e| names.iter().any(|n| e.path.ends_with(n)))
        .collect();
        let ds = gpu_style::motion::dataset::load_reporting(
            &entries,
            None,
            None,
            gpu_style::motion::contact::LabelRule::parse("physical").unwrap(),
            &|| {},
        )
        .unwrap();
        let template = prepare(Clip::read(&entries[0].path, None).unwrap()).0;
        sets.push(("bandai".into(), ds.clips, template));
    } else {
        eprintln!("NOTE: the shared Bandai data is missing; only the synthetic set was checked");
    }
    for (name, clips, template) in sets {
        let pose = neutral_pose(&clips, &template).expect("the set has frames");
        assert_eq!(pose.frames(), 1);
        let p = pose.poses();
        let s = &pose.skeleton;
        let ankles = [Role::LeftAnkle, Role::RightAnkle].map(|r| p[0].positions[s.role(r)].y);
        let hips = mean_hips_height(s, &p);
        let mut heights: Vec<f64> = clips
            .iter()
            .map(|c| {
                let clip = gpu_style::motion::features::decode(
                    &c.features(),
                    &template,
                    gpu_style::motion::features::Reconstruction::Rotation,
                );
                mean_hips_height(s, &clip.poses())
            })
            .collect();
        heights.sort_by(f64::total_cmp);
        let median = heights[heights.len() / 2];
        eprintln!("{name}: ankles at {ankles:?} cm, hips {hips:.1} cm (clips' median {median:.1})");
        assert!(
            (ankles[0] - ankles[1]).abs() < 2.0,
            "{name}: one foot is off the floor: {ankles:?}"
        );
        assert!(
            (hips - median).abs() < 0.05 * median,
            "{name}: hips at {hips:.1} cm, the clips' median {median:.1}"
        );
    }
}
