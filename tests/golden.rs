//! End-to-end outputs compared with files in golden/. A golden file is only written by the
//! explicit bless command `GOLDEN_BLESS=1 cargo test --release --test golden`; otherwise the test
//! compares within the tolerance the file states.
mod common;
use common::{assert_close, cpu, gpu};
use gpu_style::backend::Backend;
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::motion::synth::gait_batch;
use gpu_style::rng::Rng;

#[derive(serde::Serialize, serde::Deserialize)]
struct Golden {
    description: String,
    /// |value − golden| must be ≤ atol + rtol·|golden|.
    rtol: f32,
    atol: f32,
    shape: Vec<usize>,
    values: Vec<f32>,
}

fn path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("golden").join(name)
}

fn check_or_bless(
    name: &str,
    description: &str,
    shape: &[usize],
    values: &[f32],
    others: &[(&str, Vec<f32>)],
) {
    check_or_bless_within(name, description, shape, values, others, (1e-4, 1e-5))
}

/// As `check_or_bless`, blessing with the given (rtol, atol): deep nets on features in cm need
/// more room than a small conv net.
fn check_or_bless_within(
    name: &str,
    description: &str,
    shape: &[usize],
    values: &[f32],
    others: &[(&str, Vec<f32>)],
    tol: (f32, f32),
) {
    let p = path(name);
    if std::env::var_os("GOLDEN_BLESS").is_some() {
        let g = Golden {
            description: description.into(),
            rtol: tol.0,
            atol: tol.1,
            shape: shape.to_vec(),
            values: values.to_vec(),
        };
        std::fs::write(&p, serde_json::to_string_pretty(&g).unwrap()).unwrap();
        eprintln!("blessed {}", p.display());
    }
    let text = std::fs::read_to_string(&p)
        .unwrap_or_else(|e| panic!("{}: {e}; bless it with GOLDEN_BLESS=1", p.display()));
    let g: Golden = serde_json::from_str(&text).unwrap();
    assert_eq!(g.shape, shape, "{name}: shape");
    assert_close(&format!("{name} (GPU)"), values, &g.values, g.rtol, g.atol);
    for (who, v) in others {
        assert_close(&format!("{name} ({who})"), v, &g.values, g.rtol, g.atol);
    }
}

fn contact_net_output<B: Backend>(be: &B) -> (Vec<usize>, Vec<f32>) {
    let net = ContactNet::new(be, ContactNetConfig::tiny(), 7).unwrap();
    let batch = gait_batch(&mut Rng::new(11), 2, 33);
    let hip = be.from_slice(&batch.hip, &[2, 3, 33]).unwrap();
    let (y, _) = net.forward(be, &hip).unwrap();
    (vec![2, 2, 33], be.to_vec(&y).unwrap())
}

#[test]
fn contact_net_tiny_forward_matches_golden() {
    let (shape, g) = contact_net_output(gpu());
    let (_, c) = contact_net_output(&cpu());
    check_or_bless(
        "contact_net_tiny_forward.json",
        "ContactNetConfig::tiny() initialised with seed 7, forward on gait_batch(Rng::new(11), 2 windows, 33 frames); output contacts [2, 2, 33]",
        &shape,
        &g,
        &[("CPU reference", c)],
    );
}

#[test]
fn shipped_contact_net_on_a_shipped_clip_matches_golden() {
    use gpu_style::motion::clip::Clip;
    use gpu_style::motion::dataset::process_clip;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let model = root.join("models/contact_net_bandai_paper.safetensors");
    let clip = Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap();
    let processed = process_clip(clip, "synth_neutral.bvh", None, None);
    let (net, norm, _) = gpu_style::models::contact_net::load(gpu(), &model).unwrap();
    let g = gpu_style::models::contact_net::probabilities(
        gpu(),
        &net,
        &norm,
        &processed.hip,
        processed.leg_cm,
        1.0,
    )
    .unwrap();
    let (net_c, _, _) = gpu_style::models::contact_net::load(&cpu(), &model).unwrap();
    let c = gpu_style::models::contact_net::probabilities(
        &cpu(),
        &net_c,
        &norm,
        &processed.hip,
        processed.leg_cm,
        1.0,
    )
    .unwrap();
    check_or_bless(
        "contact_net_bandai_on_synth_neutral.json",
        "models/contact_net_bandai_paper.safetensors on assets/clips/synth_neutral.bvh: contact probabilities [2, frames], left foot then right",
        &[2, processed.frames],
        &g,
        &[("CPU reference", c)],
    );
}

fn decode_shipped_clip<B: Backend>(be: &B) -> (Vec<usize>, Vec<f32>) {
    use gpu_style::motion::clip::Clip;
    use gpu_style::transfer::PreparedClip;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let (model, norms, _) =
        gpu_style::models::manifold::load(be, &root.join("models/manifold_synth.safetensors"))
            .unwrap();
    let clip = PreparedClip::new(
        "synth_neutral",
        Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap(),
    );
    let f = gpu_style::reconstruct::reconstruct(be, &model, &norms, &clip.features).unwrap();
    (vec![f.frames, f.joints * 12], f.motion)
}

#[test]
fn shipped_manifold_decode_of_a_shipped_clip_matches_golden() {
    let (shape, g) = decode_shipped_clip(gpu());
    let (_, c) = decode_shipped_clip(&cpu());
    check_or_bless_within(
        "manifold_synth_reconstruct_synth_neutral.json",
        "models/manifold_synth.safetensors: gpu-style reconstruct of assets/clips/synth_neutral.bvh (encode μ, decode, windows blended); motion features [frames, 12·J] (cm, cm/frame, 6D)",
        &shape,
        &g,
        &[("CPU reference", c)],
        (1e-3, 1e-3),
    );
}

fn transfer_shipped_clips<B: Backend>(be: &B) -> (Vec<usize>, Vec<f32>) {
    use gpu_style::motion::clip::Clip;
    use gpu_style::transfer::{stylise_features, PreparedClip, Sources, Weights};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |n: &str| {
        PreparedClip::new(n, Clip::read(&root.join("assets/clips").join(n), None).unwrap())
    };
    let (content, style) = (read("synth_neutral.bvh"), read("synth_proud.bvh"));
    let (models, _, _) = gpu_style::models::bundle::load(
        be,
        &root.join("models/transfer_synth.safetensors"),
        &content.clip,
        None,
        None,
    )
    .unwrap();
    let f = stylise_features(
        be,
        &models,
        &Sources { content: &content, style: &style, contact: None, trajectory: None },
        Weights::new(1.0, 1.0, 1.0),
    )
    .unwrap();
    let mut v = f.motion;
    v.extend(f.hip);
    (vec![v.len()], v)
}

#[test]
fn shipped_transfer_of_the_example_clips_matches_golden() {
    let (shape, g) = transfer_shipped_clips(gpu());
    let (_, c) = transfer_shipped_clips(&cpu());
    check_or_bless_within(
        "transfer_synth_neutral_in_proud_style.json",
        "models/transfer_synth.safetensors: assets/clips/synth_neutral.bvh in the style of synth_proud.bvh, all weights 1; motion features [frames, 12·J] then the hip signal [frames, 3], flattened",
        &shape,
        &g,
        &[("CPU reference", c)],
        (1e-3, 1e-3),
    );
}

/// The whole transfer of a CMU-rig clip (Debian's assimp-testmodels, 120 fps, 31 joints)
/// through the Bandai generator: retargeted in, stylised along its own path, retargeted back
/// onto its own skeleton and written at 120 fps. Hips, ankles and toes, cm; None without the
/// clip.
fn transfer_cmu_clip<B: Backend>(be: &B) -> Option<(Vec<usize>, Vec<f32>)> {
    use gpu_style::motion::clip::Clip;
    use gpu_style::motion::features::Reconstruction;
    use gpu_style::motion::skeleton::Role;
    use gpu_style::transfer::{transfer, PathSource, PreparedClip, Sources, Weights};
    let cmu = std::path::Path::new("/usr/share/assimp/models/BVH/01_01.bvh");
    if !cmu.exists() {
        eprintln!(
            "NOTE: {} is missing (install assimp-testmodels); the CMU-rig golden did not run",
            cmu.display()
        );
        return None;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut raw = Clip::read(cmu, None).unwrap();
    // 3 s from the middle of the clip
    raw.rotations = raw.rotations[240..600].to_vec();
    raw.translations = raw.translations[240..600].to_vec();
    let content = PreparedClip::new("01_01", raw);
    let style = PreparedClip::new(
        "proud",
        Clip::read(&root.join("assets/clips/synth_proud.bvh"), None).unwrap(),
    );
    let (models, _, _) = gpu_style::models::bundle::load(
        be,
        &root.join("models/transfer_bandai.safetensors"),
        &content.clip,
        None,
        None,
    )
    .unwrap();
    let w = Weights { path: PathSource::Source, ..Weights::new(1.0, 1.0, 1.0) };
    let out = transfer(
        be,
        &models,
        &Sources { content: &content, style: &style, contact: None, trajectory: None },
        w,
        Reconstruction::Rotation,
        None,
    )
    .unwrap();
    assert_eq!(
        (out.frames(), out.skeleton.names.clone()),
        (360, content.clip.skeleton.names.clone()),
        "the output is on the content's rig, rate and length"
    );
    let mut cm = out;
    cm.scale(content.units_to_cm);
    let joints = [Role::Hips, Role::LeftAnkle, Role::LeftToe, Role::RightAnkle, Role::RightToe]
        .map(|r| cm.skeleton.role(r));
    let v: Vec<f32> = cm
        .poses()
        .iter()
        .flat_map(|p| {
            joints
                .iter()
                .flat_map(|&j| p.positions[j].to_array().map(|x| x as f32))
                .collect::<Vec<_>>()
        })
        .collect();
    Some((vec![360, 5, 3], v))
}

#[test]
fn transfer_of_a_cmu_rig_clip_matches_golden() {
    let Some((shape, g)) = transfer_cmu_clip(gpu()) else { return };
    let (_, c) = transfer_cmu_clip(&cpu()).unwrap();
    check_or_bless_within(
        "transfer_bandai_cmu_01_01_in_proud_style.json",
        "models/transfer_bandai.safetensors: frames 240-599 of assimp-testmodels' CMU 01_01.bvh (120 fps, 31 joints) in the style of assets/clips/synth_proud.bvh, all weights 1, --path source, no foot lock; written clip's hips, left ankle, left toe, right ankle, right toe positions [frames, 5, xyz], cm",
        &shape,
        &g,
        &[("CPU reference", c)],
        (1e-3, 2e-2),
    );
}

/// `transfer_many` gives each clip what `transfer` gives it alone: windows of several clips (of
/// different lengths, a looped short one among them) share the generator's passes without
/// touching each other.
#[test]
fn transfer_of_several_clips_in_one_pass_matches_each_alone() {
    use gpu_style::motion::clip::Clip;
    use gpu_style::motion::features::Reconstruction;
    use gpu_style::transfer::{transfer, transfer_many, PreparedClip, Sources, Weights};
    let be = gpu();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |n: &str| {
        PreparedClip::new(n, Clip::read(&root.join("assets/clips").join(n), None).unwrap())
    };
    let mut short = Clip::read(&root.join("assets/clips/synth_old.bvh"), None).unwrap();
    short.rotations.truncate(20);
    short.translations.truncate(20);
    let clips =
        [read("synth_neutral.bvh"), read("synth_bouncy.bvh"), PreparedClip::new("short", short)];
    let styles = [read("synth_proud.bvh"), read("synth_limping.bvh"), read("synth_crouched.bvh")];
    let (models, _, _) = gpu_style::models::bundle::load(
        be,
        &root.join("models/transfer_synth.safetensors"),
        &clips[0].clip,
        None,
        None,
    )
    .unwrap();
    let w = Weights::new(1.0, 1.0, 1.0);
    let sets: Vec<Sources> = clips
        .iter()
        .zip(&styles)
        .map(|(c, s)| Sources { content: c, style: s, contact: None, trajectory: None })
        .collect();
    let together = transfer_many(be, &models, &sets, w, Reconstruction::Rotation, None);
    for (set, many) in sets.iter().zip(together) {
        let alone = transfer(be, &models, set, w, Reconstruction::Rotation, None).unwrap();
        let many = many.unwrap();
        assert_eq!(many.frames(), alone.frames(), "{}", set.content.name);
        let flat = |c: &Clip| {
            c.poses()
                .iter()
                .flat_map(|p| p.positions.iter().flat_map(|v| [v.x as f32, v.y as f32, v.z as f32]))
                .collect::<Vec<f32>>()
        };
        assert_close(
            &format!("{} in one pass with others", set.content.name),
            &flat(&many),
            &flat(&alone),
            1e-4,
            1e-3,
        );
    }
}

/// Every shipped model exported to f16 (`gpu-style export`), against itself in f32 on the
/// shipped example walk: f_δ's contact probabilities, the manifold's reconstruction of the
/// walk's features (normalised units), and the generator's whole transfer (joint positions, cm,
/// frozen networks in f32). The figures are printed for the model cards; each must stay inside
/// the bound it states, which is what shipping an f16 copy would promise.
#[test]
fn f16_exports_of_the_shipped_models_stay_close_to_f32() {
    use gpu_style::motion::clip::Clip;
    use gpu_style::motion::dataset::process_clip;
    use gpu_style::motion::features::Reconstruction;
    use gpu_style::nn::weights::{export, StoredDtype};
    use gpu_style::transfer::{transfer, PreparedClip, Sources, Weights};
    let be = gpu();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("gpu-style-f16-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let half = |name: &str| {
        let out = dir.join(name);
        export(&root.join("models").join(name), &out, StoredDtype::F16).unwrap();
        out
    };
    let max_diff =
        |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    let walk = || Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap();
    let style = PreparedClip::new(
        "proud",
        Clip::read(&root.join("assets/clips/synth_proud.bvh"), None).unwrap(),
    );
    let mut report = Vec::new();
    for name in [
        "contact_net_synth.safetensors",
        "contact_net_bandai.safetensors",
        "contact_net_bandai_paper.safetensors",
    ] {
        let processed = process_clip(walk(), "synth_neutral.bvh", None, None);
        let probabilities = |path: &std::path::Path| {
            let (net, norm, _) = gpu_style::models::contact_net::load(be, path).unwrap();
            gpu_style::models::contact_net::probabilities(
                be,
                &net,
                &norm,
                &processed.hip,
                processed.leg_cm,
                1.0,
            )
            .unwrap()
        };
        let d =
            max_diff(&probabilities(&root.join("models").join(name)), &probabilities(&half(name)));
        report.push(format!("{name}: contact probability {d:.2e}"));
        assert!(d < 1e-3, "{name}: f16 moves a contact probability by {d}");
    }
    let bandai_reference = {
        let meta =
            gpu_style::nn::checkpoint::read_meta(&root.join("models/transfer_bandai.safetensors"))
                .unwrap();
        let tc: gpu_style::models::bundle::TransferConfig =
            serde_json::from_value(meta.config).unwrap();
        gpu_style::models::bundle::reference_pose(&tc, "transfer_bandai").unwrap().unwrap()
    };
    for (name, bandai) in [
        ("manifold_synth.safetensors", false),
        ("manifold_bandai.safetensors", true),
        ("manifold_bandai_frame.safetensors", true),
    ] {
        let clip = if bandai {
            gpu_style::motion::retarget::retarget(
                &PreparedClip::new("walk", walk()).clip,
                &bandai_reference,
            )
        } else {
            walk()
        };
        let clip = PreparedClip::new("walk", clip);
        let decode = |path: &std::path::Path| {
            let (model, norms, _) = gpu_style::models::manifold::load(be, path).unwrap();
            gpu_style::reconstruct::reconstruct(be, &model, &norms, &clip.features).unwrap().motion
        };
        let (full, halved) = (decode(&root.join("models").join(name)), decode(&half(name)));
        let d = max_diff(&full, &halved);
        let scale = full.iter().fold(0f32, |m, x| m.max(x.abs()));
        report.push(format!("{name}: reconstructed feature {d:.2e} (largest feature {scale:.1})"));
        assert!(d < 1e-3 * scale, "{name}: f16 moves a reconstructed feature by {d} of {scale}");
    }
    for (name, manifold, contact) in [
        (
            "transfer_synth.safetensors",
            "manifold_synth.safetensors",
            "contact_net_synth.safetensors",
        ),
        (
            "transfer_bandai.safetensors",
            "manifold_bandai.safetensors",
            "contact_net_bandai_paper.safetensors",
        ),
    ] {
        let content = PreparedClip::new("walk", walk());
        let run = |path: &std::path::Path| {
            let (models, _, _) = gpu_style::models::bundle::load(
                be,
                path,
                &content.clip,
                Some(&root.join("models").join(manifold)),
                Some(&root.join("models").join(contact)),
            )
            .unwrap();
            let out = transfer(
                be,
                &models,
                &Sources { content: &content, style: &style, contact: None, trajectory: None },
                Weights::new(1.0, 1.0, 1.0),
                Reconstruction::Rotation,
                None,
            )
            .unwrap();
            out.poses()
                .iter()
                .flat_map(|p| p.positions.iter().flat_map(|v| [v.x as f32, v.y as f32, v.z as f32]))
                .collect::<Vec<f32>>()
        };
        let d = max_diff(&run(&root.join("models").join(name)), &run(&half(name)));
        report.push(format!("{name}: joint position {d:.3} cm"));
        assert!(d < 0.5, "{name}: f16 moves a joint by {d} cm");
    }
    eprintln!(
        "f16 against f32, largest difference on synth_neutral.bvh:\n  {}",
        report.join("\n  ")
    );
    std::fs::remove_dir_all(&dir).ok();
}
