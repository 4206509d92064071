//! The motion pipeline on our synthetic clips, on real CMU clips (Debian's assimp-testmodels,
//! which scripts/install-deps.sh installs) and on the shared Bandai Namco data when `../shared`
//! has it, plus the malformed-file corpus in tests/data/bad.
use std::path::{Path, PathBuf};

use glam::{DQuat, DVec3, EulerRot};
use gpu_style::motion::bvh::Bvh;
use gpu_style::motion::clip::{Clip, Pose};
use gpu_style::motion::contact::{debounce, foot_contacts, phases, stance_stats, MIN_PHASE_FRAMES};
use gpu_style::motion::dataset::{self, split_of, Layout, Split};
use gpu_style::motion::features::{self, Reconstruction};
use gpu_style::motion::mirror::mirror;
use gpu_style::motion::skeleton::{Role, RoleMapping, Skeleton};
use gpu_style::motion::synth::{self, GaitParams, ALL_STYLES};
use gpu_style::motion::windows::{window_starts, NormStats};

const CMU_DIR: &str = "/usr/share/assimp/models/BVH";
/// Reconstruction bound stated in the README: every method within 1e-3 cm of the source's global
/// joint positions (measured: about 3e-5 cm on Bandai, 1e-5 cm on CMU).
const RECONSTRUCTION_BOUND_CM: f64 = 1e-3;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn cmu_clips() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = ["01_01.bvh", "01_03.bvh"]
        .iter()
        .map(|n| Path::new(CMU_DIR).join(n))
        .filter(|p| p.exists())
        .collect();
    v.sort();
    if v.is_empty() {
        eprintln!("NOTE: {CMU_DIR} is missing (install assimp-testmodels); CMU checks did not run");
    }
    v
}

fn bandai(n: usize, filter: &str) -> Vec<PathBuf> {
    match dataset::shared_bandai(repo()).unwrap() {
        Some(dir) => {
            let mut v: Vec<PathBuf> = dataset::list_clips(&dir, &Layout::BandaiNamco)
                .unwrap()
                .into_iter()
                .map(|e| e.path)
                .filter(|p| p.to_string_lossy().contains(filter))
                .collect();
            v.truncate(n);
            v
        }
        None => {
            eprintln!("NOTE: ../shared has no Bandai data; Bandai checks did not run");
            Vec::new()
        }
    }
}

fn synth_clip(style: synth::SynthStyle, frames: usize) -> Clip {
    let c = synth::generate(style, GaitParams::for_style(style), frames, 5).unwrap();
    Clip::from_bvh(&c.bvh, None, "synth").unwrap()
}

fn max_distance(a: &[Vec<DVec3>], b: &[Pose]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(&y.positions).map(|(p, q)| (*p - *q).length()))
        .fold(0.0, f64::max)
}

fn check_reconstructions(name: &str, clip: Clip) {
    let (clip, poses, _, _) = features::prepare(clip);
    let f = features::encode(&clip, &poses);
    assert_eq!(f.motion.len(), f.frames * 12 * clip.skeleton.len());
    for m in [Reconstruction::Rotation, Reconstruction::Position, Reconstruction::Velocity] {
        let err = max_distance(&features::positions(&features::decode(&f, &clip, m)), &poses);
        assert!(err < RECONSTRUCTION_BOUND_CM, "{name}: {m:?} reconstruction is {err:.2e} cm off");
    }
}

#[test]
fn malformed_files_give_clear_errors() {
    let dir = repo().join("tests/data/bad");
    let expect = [
        ("truncated.bvh", "truncated"),
        ("truncated_motion.bvh", "values"),
        ("wrong_channel_count.bvh", "4 channels"),
        ("nan_value.bvh", "finite"),
        ("inf_value.bvh", "finite"),
        ("frame_count_mismatch.bvh", "header says 3 frames"),
        ("absurd_frame_count.bvh", "absurd"),
        ("empty_hierarchy.bvh", "empty hierarchy"),
        ("non_utf8.bvh", "not UTF-8"),
        ("duplicate_joint_names.bvh", "duplicate joint name 'Hips'"),
        ("bad_number.bvh", "'1O' is not a number"),
        ("no_motion.bvh", "MOTION"),
    ];
    for (file, needle) in expect {
        let path = dir.join(file);
        let msg = Bvh::read(&path).expect_err(file).to_string();
        assert!(msg.contains(file), "{file}: error does not name the file: {msg}");
        assert!(msg.contains(needle), "{file}: expected '{needle}' in: {msg}");
        if file != "duplicate_joint_names.bvh" {
            assert!(msg.contains(&format!("{file}:")), "{file}: error has no line number: {msg}");
        }
    }
    let missing = Bvh::read(&dir.join("no_such_file.bvh")).unwrap_err().to_string();
    assert!(missing.contains("no_such_file.bvh"), "{missing}");
}

#[test]
fn whole_frames_beyond_the_header_count_are_read_and_a_partial_one_is_refused() {
    // CMU's Boxing_Toes.bvh (Debian's assimp-testmodels) says 3069 frames and holds 3070
    let text =
        std::fs::read_to_string(repo().join("tests/data/bad/frame_count_mismatch.bvh")).unwrap();
    let one_short = text.replace("Frames: 3", "Frames: 1");
    let bvh = Bvh::parse("one_short.bvh", &one_short).expect("an undercounting header is read");
    assert_eq!(bvh.values.len(), 2, "both whole frames are read");
    assert_eq!(bvh.values[1][1], 91.0);
    let partial = one_short.trim_end().to_string() + " 0 0 0\n";
    let msg = Bvh::parse("partial.bvh", &partial).expect_err("a partial frame is read").to_string();
    assert!(msg.contains("partial.bvh") && msg.contains("header says 1 frames"), "{msg}");
}

#[test]
fn euler_channels_compose_in_order_and_round_trip() {
    let mut bvh = Bvh::parse("t", synth::SKELETON_BVH).unwrap();
    let n: usize = bvh.joints.iter().map(|j| j.channels.len()).sum();
    let row: Vec<f64> = (0..n).map(|i| (i as f64 * 7.3) % 80.0 - 40.0).collect();
    bvh.values = vec![row.clone()];
    let (rots, _) = bvh.decode_frame(0);
    // joint 1 has channels Z X Y: R = Rz·Rx·Ry, which is glam's intrinsic ZXY
    let (z, x, y) = (row[6].to_radians(), row[7].to_radians(), row[8].to_radians());
    let expected =
        DQuat::from_rotation_z(z) * DQuat::from_rotation_x(x) * DQuat::from_rotation_y(y);
    assert!(rots[1].dot(expected).abs() > 1.0 - 1e-12);
    assert!(DQuat::from_euler(EulerRot::ZXY, z, x, y).dot(expected).abs() > 1.0 - 1e-12);
    let trans: Vec<DVec3> = vec![DVec3::new(row[0], row[1], row[2]); bvh.joints.len()];
    let encoded = Bvh::encode_frame(&bvh.joints, &rots, &trans);
    bvh.values = vec![encoded];
    let (again, _) = bvh.decode_frame(0);
    for (a, b) in rots.iter().zip(&again) {
        assert!(a.dot(*b).abs() > 1.0 - 1e-12);
    }
}

#[test]
fn writer_round_trips_exactly() {
    let c = synth::generate(
        synth::SynthStyle::Bouncy,
        GaitParams::for_style(synth::SynthStyle::Bouncy),
        40,
        2,
    )
    .unwrap();
    let text = c.bvh.to_text();
    let back = Bvh::parse("t", &text).unwrap();
    assert_eq!(back, c.bvh, "values survive a write and a read bit for bit");
    assert_eq!(back.to_text(), text);
    // a real clip through Clip and back, in its own channel layout
    for path in cmu_clips() {
        let bvh = Bvh::read(&path).unwrap();
        let clip = Clip::from_bvh(&bvh, None, "cmu").unwrap();
        let out = Bvh::parse("t", &clip.to_bvh().to_text()).unwrap();
        let again = Clip::from_bvh(&out, None, "cmu").unwrap();
        let err = max_distance(&features::positions(&again), &clip.poses());
        assert!(err < 1e-6, "{}: write/read moves joints by {err:e}", path.display());
    }
}

fn skeleton_from(names: &[&str], mapping: Option<&RoleMapping>) -> gpu_style::Result<Skeleton> {
    let n = names.len();
    Skeleton::new(
        names.iter().map(|s| s.to_string()).collect(),
        (0..n).map(|i| if i == 0 { None } else { Some(0) }).collect(),
        vec![DVec3::X; n],
        vec![None; n],
        mapping,
        "test",
    )
}

#[test]
fn roles_are_detected_for_common_conventions() {
    let mixamo = [
        "mixamorig:Hips",
        "mixamorig:Spine",
        "mixamorig:Neck",
        "mixamorig:Head",
        "mixamorig:LeftUpLeg",
        "mixamorig:LeftLeg",
        "mixamorig:LeftFoot",
        "mixamorig:LeftToeBase",
        "mixamorig:RightUpLeg",
        "mixamorig:RightLeg",
        "mixamorig:RightFoot",
        "mixamorig:RightToeBase",
        "mixamorig:LeftShoulder",
        "mixamorig:LeftArm",
        "mixamorig:LeftForeArm",
        "mixamorig:LeftHand",
        "mixamorig:RightShoulder",
        "mixamorig:RightArm",
        "mixamorig:RightForeArm",
        "mixamorig:RightHand",
    ];
    let s = skeleton_from(&mixamo, None).unwrap();
    assert_eq!(
        s.names[s.role(Role::LeftShoulder)],
        "mixamorig:LeftArm",
        "Mixamo's LeftShoulder is the clavicle"
    );
    assert_eq!(s.names[s.role(Role::RightToe)], "mixamorig:RightToeBase");
    let style100 = [
        "Hips",
        "Chest",
        "Neck",
        "Head",
        "LeftHip",
        "LeftKnee",
        "LeftAnkle",
        "LeftToe",
        "RightHip",
        "RightKnee",
        "RightAnkle",
        "RightToe",
        "LeftCollar",
        "LeftShoulder",
        "LeftElbow",
        "LeftWrist",
        "RightCollar",
        "RightShoulder",
        "RightElbow",
        "RightWrist",
    ];
    let s = skeleton_from(&style100, None).unwrap();
    assert_eq!(s.names[s.role(Role::LeftShoulder)], "LeftShoulder");
    assert_eq!(s.names[s.role(Role::LeftHip)], "LeftHip");
    assert_eq!(s.names[s.role(Role::RightAnkle)], "RightAnkle");
    let bandai = [
        "Hips",
        "Spine",
        "Chest",
        "Neck",
        "Head",
        "Shoulder_L",
        "UpperArm_L",
        "LowerArm_L",
        "Hand_L",
        "Shoulder_R",
        "UpperArm_R",
        "LowerArm_R",
        "Hand_R",
        "UpperLeg_L",
        "LowerLeg_L",
        "Foot_L",
        "Toes_L",
        "UpperLeg_R",
        "LowerLeg_R",
        "Foot_R",
        "Toes_R",
    ];
    let s = skeleton_from(&bandai, None).unwrap();
    assert_eq!(s.names[s.role(Role::LeftShoulder)], "UpperArm_L");
    assert_eq!(s.names[s.role(Role::RightKnee)], "LowerLeg_R");
    for path in cmu_clips() {
        let clip = Clip::read(&path, None).unwrap();
        let s = &clip.skeleton;
        assert_eq!(s.names[s.role(Role::LeftShoulder)], "LeftArm");
        assert_eq!(s.names[s.role(Role::LeftToe)], "LeftToeBase");
        let spine: Vec<&str> = s.spine_chain().iter().map(|&j| s.names[j].as_str()).collect();
        assert_eq!(spine, ["Hips", "LowerBack", "Spine", "Spine1", "Neck"]);
    }
}

#[test]
fn unmappable_skeleton_lists_missing_roles_and_a_mapping_fixes_it() {
    let names = [
        "pelvis_bone",
        "Neck",
        "Head",
        "LeftUpLeg",
        "LeftLeg",
        "LeftFoot",
        "LeftToeBase",
        "RightUpLeg",
        "RightLeg",
        "RightFoot",
        "RightToeBase",
        "LeftArm",
        "LeftForeArm",
        "LeftHand",
        "RightArm",
        "RightForeArm",
        "paw_r",
    ];
    let msg = skeleton_from(&names, None).unwrap_err().to_string();
    assert!(
        msg.contains("hips") && msg.contains("right_wrist") && !msg.contains("left_wrist"),
        "{msg}"
    );
    assert!(msg.contains("pelvis_bone"), "lists the joints: {msg}");
    let mapping: RoleMapping =
        serde_json::from_str(r#"{"hips": "pelvis_bone", "right_wrist": "paw_r"}"#).unwrap();
    let s = skeleton_from(&names, Some(&mapping)).unwrap();
    assert_eq!(s.names[s.role(Role::Hips)], "pelvis_bone");
    let bad: RoleMapping = serde_json::from_str(r#"{"hips": "nope"}"#).unwrap();
    assert!(skeleton_from(&names, Some(&bad)).unwrap_err().to_string().contains("'nope'"));
}

#[test]
fn reconstructions_reproduce_positions() {
    for style in ALL_STYLES {
        check_reconstructions(&style.name(), synth_clip(style, 90));
    }
    for path in cmu_clips() {
        check_reconstructions(&path.display().to_string(), Clip::read(&path, None).unwrap());
    }
    for path in bandai(12, "") {
        check_reconstructions(&path.display().to_string(), Clip::read(&path, None).unwrap());
    }
}

#[test]
fn units_floor_and_resampling() {
    let clip = synth_clip(synth::SynthStyle::Neutral, 60);
    let mut metres = clip.clone();
    metres.scale(0.01);
    let r = metres.convert_to_cm();
    assert_eq!(r.unit, "m");
    assert!((r.scale - 100.0).abs() < 1e-12);
    let (_, poses, units, floor) = features::prepare(clip);
    assert_eq!(units.unit, "cm");
    assert!(floor.abs() < 0.5, "the synthetic feet stand on y = 0: floor {floor}");
    let lowest =
        poses.iter().flat_map(|p| p.positions.iter().map(|x| x.y)).fold(f64::INFINITY, f64::min);
    assert!(lowest > -1.0, "nothing goes far below the floor: {lowest}");
    for path in cmu_clips() {
        let clip = Clip::read(&path, None).unwrap();
        let (frames, fps) = (clip.frames(), clip.fps);
        let (c30, _, units, _) = features::prepare(clip);
        assert!(units.unit.starts_with("CMU"), "{}", units.unit);
        assert_eq!(c30.frames(), ((frames - 1) as f64 / fps * 30.0).floor() as usize + 1);
    }
}

#[test]
fn synthetic_styles_have_exact_contacts_and_differ() {
    let mut speeds = Vec::new();
    for style in ALL_STYLES {
        let c = synth::generate(style, GaitParams::for_style(style), 300, 3).unwrap();
        let clip = Clip::from_bvh(&c.bvh, None, "synth").unwrap();
        let (clip, poses, _, _) = features::prepare(clip);
        let detected = foot_contacts(&clip.skeleton, &poses);
        let agree = detected
            .iter()
            .zip(&c.contacts)
            .map(|(a, b)| (a[0] == b[0]) as usize + (a[1] == b[1]) as usize)
            .sum::<usize>() as f64
            / (2 * detected.len()) as f64;
        assert!(
            agree > 0.95,
            "{}: Eq. 2 agrees with the exact contacts on {agree:.3} of frames",
            style.name()
        );
        for (k, (frac, steps)) in stance_stats(&c.contacts).iter().enumerate() {
            assert!((0.4..=0.75).contains(frac), "{} foot {k}: stance {frac}", style.name());
            assert!(*steps >= 3, "{} foot {k}: {steps} steps in 10 s", style.name());
        }
        let f = features::encode(&clip, &poses);
        speeds.push((
            style.name(),
            (0..f.frames).map(|t| f.hip[t * 3 + 1] as f64).sum::<f64>() / f.frames as f64 * 30.0,
        ));
    }
    let (min, max) =
        speeds.iter().fold((f64::INFINITY, 0.0f64), |(a, b), s| (a.min(s.1), b.max(s.1)));
    assert!(max > 2.0 * min, "styles walk at clearly different speeds: {speeds:?}");
}

fn onsets(contacts: &[[bool; 2]], k: usize) -> Vec<usize> {
    contacts
        .windows(2)
        .enumerate()
        .filter(|(_, w)| !w[0][k] && w[1][k])
        .map(|(i, _)| i + 1)
        .collect()
}

/// Fraction of consecutive left onsets with a right onset between them.
fn alternation(contacts: &[[bool; 2]]) -> f64 {
    let (l, r) = (onsets(contacts, 0), onsets(contacts, 1));
    let pairs: Vec<bool> = l.windows(2).map(|w| r.iter().any(|&x| x > w[0] && x < w[1])).collect();
    pairs.iter().filter(|&&x| x).count() as f64 / pairs.len().max(1) as f64
}

#[test]
fn real_walks_have_alternating_contacts() {
    // the physical labels (30 cm/s, 6 cm above each joint's ground) give walks the stance of
    // textbook gait: about half of each foot's frames (docs/contacts.md); the paper's literal
    // ε_v = 0.02 cm²/frame² gave these walks 0.14-0.43
    let walks = bandai(20, "_walk_");
    let mut alternations = Vec::new();
    let mut stances = Vec::new();
    for path in &walks {
        let clip = Clip::read(path, None).unwrap();
        let (clip, poses, _, _) = features::prepare(clip);
        let c = foot_contacts(&clip.skeleton, &poses);
        for (k, (frac, steps)) in stance_stats(&c).iter().enumerate() {
            assert!((0.3..=0.75).contains(frac), "{} foot {k}: stance {frac}", path.display());
            assert!(*steps >= 2, "{} foot {k}: {steps} steps", path.display());
            stances.push(*frac);
        }
        let alt = alternation(&debounce(&c, MIN_PHASE_FRAMES));
        assert!(alt >= 0.5, "{}: the feet alternate in only {alt:.2} of steps", path.display());
        alternations.push(alt);
    }
    if !alternations.is_empty() {
        alternations.sort_by(f64::total_cmp);
        let median = alternations[alternations.len() / 2];
        eprintln!(
            "alternation over {} Bandai walks: min {:.2}, median {median:.2}",
            alternations.len(),
            alternations[0]
        );
        assert!(median >= 0.9, "median alternation {median:.2}");
        let mean = stances.iter().sum::<f64>() / stances.len() as f64;
        assert!((0.45..=0.70).contains(&mean), "mean walking stance per foot {mean:.3}");
    }
}

#[test]
fn mirroring_twice_is_identity_and_swaps_contacts() {
    let mut clips: Vec<(String, Clip)> =
        vec![("synth limping".into(), synth_clip(synth::SynthStyle::Limping, 120))];
    for p in cmu_clips().into_iter().take(1).chain(bandai(2, "")) {
        clips.push((p.display().to_string(), Clip::read(&p, None).unwrap()));
    }
    for (name, clip) in clips {
        let m = mirror(&clip).unwrap();
        let mm = mirror(&m).unwrap();
        let (p0, p1, p2) = (clip.poses(), m.poses(), mm.poses());
        let partners = clip.skeleton.mirror_partners();
        for t in 0..clip.frames() {
            for j in 0..clip.skeleton.len() {
                assert!(
                    (p2[t].positions[j] - p0[t].positions[j]).length() < 1e-6,
                    "{name}: mirror twice moves joint {j}"
                );
                let reflected = p0[t].positions[j] * DVec3::new(-1.0, 1.0, 1.0);
                assert!(
                    (p1[t].positions[partners[j]] - reflected).length() < 1e-6,
                    "{name}: mirrored joint {j} is not the reflection"
                );
            }
        }
        let (c, _, _, _) = features::prepare(clip);
        let (cm, _, _, _) = features::prepare(m);
        let a = foot_contacts(&c.skeleton, &c.poses());
        let b = foot_contacts(&cm.skeleton, &cm.poses());
        let same = a.iter().zip(&b).filter(|(x, y)| x[0] == y[1] && x[1] == y[0]).count();
        assert!(
            same as f64 >= 0.995 * a.len() as f64,
            "{name}: mirrored contacts are not swapped ({same}/{})",
            a.len()
        );
    }
}

#[test]
fn windows_statistics_and_split() {
    assert_eq!(window_starts(100, 60, 20), vec![0, 20, 40]);
    assert_eq!(window_starts(59, 60, 20), Vec::<usize>::new());
    assert_eq!(window_starts(60, 60, 1), vec![0]);
    let rows: Vec<Vec<f32>> =
        (0..50).map(|i| (0..6).map(|k| (i * (k + 1)) as f32 * 0.1).collect()).collect();
    let s = NormStats::compute(rows.iter().map(|r| r.as_slice()), 6, 3);
    let per_dim = NormStats::compute(rows.iter().map(|r| r.as_slice()), 6, 1);
    assert!(per_dim.std[0] < per_dim.std[2]);
    assert_eq!(s.std[0], s.std[1]);
    assert_eq!(s.std[1], s.std[2]);
    assert_eq!(s.std[3], s.std[5]);
    assert!(s.std[3] > s.std[0]);
    let mut r = rows[7].clone();
    s.normalise(&mut r);
    s.denormalise(&mut r);
    for (a, b) in r.iter().zip(&rows[7]) {
        assert!((a - b).abs() < 1e-5);
    }
    let names: Vec<String> = (0..2000).map(|i| format!("clip_{i}.bvh")).collect();
    let test = names.iter().filter(|n| split_of(n) == Split::Test).count();
    assert!((150..=250).contains(&test), "about a tenth in test: {test}");
    assert_eq!(
        split_of("dataset-2_walk_normal_001.bvh"),
        split_of("dataset-2_walk_normal_001.bvh")
    );
}

#[test]
fn dataset_loads_through_the_cache() {
    let Some(dir) = dataset::shared_bandai(repo()).unwrap() else {
        eprintln!("NOTE: ../shared has no Bandai data; dataset check did not run");
        return;
    };
    let mut entries = dataset::list_clips(&dir, &Layout::BandaiNamco).unwrap();
    assert_eq!(entries.len(), 962);
    assert!(entries.iter().all(|e| e.style.is_some() && e.content.is_some()));
    entries.truncate(24);
    let cache = std::env::temp_dir().join(format!("gpu-style-cache-test-{}", std::process::id()));
    let first = dataset::load(&entries, None, Some(&cache), Default::default()).unwrap();
    let second = dataset::load(&entries, None, Some(&cache), Default::default()).unwrap();
    assert_eq!(first.cache_hits, 0);
    assert_eq!(second.cache_hits, 24);
    for (a, b) in first.clips.iter().zip(&second.clips) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.motion, b.motion);
        assert_eq!(a.hip, b.hip);
        assert_eq!(a.contacts, b.contacts);
        assert_eq!(a.style, b.style);
    }
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn style100_and_regex_layouts_label_clips() {
    // a 100STYLE-shaped folder made of our synthetic clips: {Style}/{Style}_{Content}.bvh plus
    // Frame_Cuts.csv, whose cuts are honoured
    let root = std::env::temp_dir().join(format!("gpu-style-100style-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    for (style, synth_style) in
        [("Proud", synth::SynthStyle::Proud), ("Old", synth::SynthStyle::Old)]
    {
        std::fs::create_dir_all(root.join(style)).unwrap();
        for content in ["FW", "BR"] {
            let c =
                synth::generate(synth_style, GaitParams::for_style(synth_style), 120, 1).unwrap();
            c.bvh.write(&root.join(style).join(format!("{style}_{content}.bvh"))).unwrap();
        }
    }
    std::fs::write(
        root.join("Frame_Cuts.csv"),
        "STYLE_NAME,BR_START,BR_STOP,FW_START,FW_STOP\nProud,10,70,N/A,N/A\nOld,0,120,20,100\n",
    )
    .unwrap();
    let entries = dataset::list_clips(&root, &Layout::Style100).unwrap();
    assert_eq!(entries.len(), 4);
    let proud_br = entries.iter().find(|e| e.name == "Proud_BR.bvh").unwrap();
    assert_eq!(
        (proud_br.style.as_deref(), proud_br.content.as_deref(), proud_br.cut),
        (Some("Proud"), Some("BR"), Some((10, 70)))
    );
    assert_eq!(entries.iter().find(|e| e.name == "Proud_FW.bvh").unwrap().cut, None);
    let processed = dataset::process(proud_br, None, Default::default()).unwrap();
    assert_eq!(processed.frames, 60, "the cut keeps frames 10..70 (30 fps source)");
    let re = Layout::Regex(r"^(?P<style>[A-Za-z]+)/[A-Za-z]+_(?P<content>FW)\.bvh$".into());
    let fw = dataset::list_clips(&root, &re).unwrap();
    assert_eq!(fw.len(), 2);
    assert!(fw.iter().all(|e| e.content.as_deref() == Some("FW") && e.style.is_some()));
    assert!(dataset::list_clips(&root, &Layout::Regex("(".into()))
        .unwrap_err()
        .to_string()
        .contains("regex"));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn contact_phases_are_the_runs_of_each_foot() {
    let c: Vec<[bool; 2]> = [(1, 0), (1, 0), (0, 0), (0, 1), (1, 1), (1, 1)]
        .iter()
        .map(|&(l, r)| [l == 1, r == 1])
        .collect();
    assert_eq!(phases(&c, 0), vec![0..2, 4..6]);
    assert_eq!(phases(&c, 1), vec![3..6]);
    assert!(phases(&[], 0).is_empty());
}

#[test]
fn feet_shift_apart_by_a_constant_height_and_level_like_another_clip() {
    use gpu_style::motion::foot_lock::{ankle_ground_levels, level_feet_like, shift_feet_apart};
    // the right shin 2% longer, as CMU's right leg is (levelling is only done for unequal legs)
    let mut raw = synth_clip(synth::SynthStyle::Neutral, 90);
    let ankle = raw.skeleton.role(Role::RightAnkle);
    raw.skeleton.offsets[ankle] *= 1.04;
    let (clip, poses, ..) = features::prepare(raw);
    let s = clip.skeleton.clone();
    let before = ankle_ground_levels(&s, &poses);
    let mut shifted = clip.clone();
    shift_feet_apart(&mut shifted, 0.8);
    let moved = shifted.poses();
    // every frame: the left foot 0.8 cm up, the right 0.8 cm down, the foot's pitch and the
    // body above the legs unchanged
    let (hips, head) = (s.role(Role::Hips), s.role(Role::Head));
    for (a, b) in poses.iter().zip(&moved) {
        for (ankle, toe, dy) in
            [(Role::LeftAnkle, Role::LeftToe, 0.8), (Role::RightAnkle, Role::RightToe, -0.8)]
        {
            let (ja, jt) = (s.role(ankle), s.role(toe));
            let d = b.positions[ja] - a.positions[ja];
            assert!((d - DVec3::Y * dy).length() < 1e-6, "{ankle:?} moved {d:?}");
            let (fa, fb) = (a.positions[jt] - a.positions[ja], b.positions[jt] - b.positions[ja]);
            assert!(fa.angle_between(fb) < 1e-6, "{toe:?} turned");
        }
        assert!((a.positions[hips] - b.positions[hips]).length() < 1e-9);
        assert!((a.positions[head] - b.positions[head]).length() < 1e-9);
    }
    let after = ankle_ground_levels(&s, &moved);
    assert!(((after[0] - after[1]) - (before[0] - before[1]) - 1.6).abs() < 1e-6);
    // levelled like the original: shifted back by the same amount, to the original's levels
    let shift = level_feet_like(&mut shifted, &poses);
    assert!((shift + 0.8).abs() < 1e-6, "shift {shift}");
    let back = ankle_ground_levels(&s, &shifted.poses());
    assert!((back[0] - before[0]).abs() < 1e-6 && (back[1] - before[1]).abs() < 1e-6);
    // within the tolerance nothing moves, nor on equal legs
    let mut near = clip.clone();
    shift_feet_apart(&mut near, 0.2);
    assert_eq!(level_feet_like(&mut near, &poses), 0.0);
    let (equal, equal_poses, ..) = features::prepare(synth_clip(synth::SynthStyle::Neutral, 90));
    let mut apart = equal.clone();
    shift_feet_apart(&mut apart, 0.8);
    assert_eq!(level_feet_like(&mut apart, &equal_poses), 0.0);
}
