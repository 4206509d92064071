//! Contact labels in physical units and f_δ's invariance: known stances come out as they are,
//! and the same motion in other units and frame rates gives the same labels and contacts;
//! `gpu-style contacts` matches its golden file and names the file it cannot read.
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::gpu;
use gpu_style::eval::contact_pr::contact_pr;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::contact::{foot_contacts, foot_contacts_by, ContactThresholds, LabelRule};
use gpu_style::motion::features;
use gpu_style::motion::synth::{self, GaitParams, ALL_STYLES};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn stance(c: &[[bool; 2]], k: usize) -> f64 {
    c.iter().filter(|x| x[k]).count() as f64 / c.len() as f64
}

#[test]
fn synthetic_gaits_of_known_stance_get_that_stance() {
    for style in ALL_STYLES {
        let g = synth::generate(style, GaitParams::for_style(style), 300, 5).unwrap();
        let (clip, poses, _, _) = features::prepare(Clip::from_bvh(&g.bvh, None, "synth").unwrap());
        let labels = foot_contacts(&clip.skeleton, &poses);
        for k in 0..2 {
            let (want, got) = (stance(&g.contacts, k), stance(&labels, k));
            assert!(
                (want - got).abs() <= 0.05,
                "{} foot {k}: exact stance {want:.3}, labels {got:.3}",
                style.name()
            );
        }
        let pr = contact_pr(&labels, &g.contacts);
        assert!(
            pr.precision() >= 0.9 && pr.recall() >= 0.9,
            "{}: landings and lift-offs within a frame of the exact ones: P {:.3} R {:.3}",
            style.name(),
            pr.precision(),
            pr.recall()
        );
    }
}

#[test]
fn the_literal_reading_is_the_papers_threshold() {
    let th = LabelRule::Literal.thresholds();
    assert!(
        ((th.speed_cm_per_s / 30.0).powi(2) - 0.02).abs() < 1e-12,
        "ε_v = 0.02 cm² per frame² at 30 fps"
    );
    assert_eq!(th.min_phase_frames, 1);
    assert_eq!(LabelRule::default().thresholds(), ContactThresholds::PHYSICAL);
}

/// A synthetic walk as a file of another unit and frame rate would hold it.
fn variant(base: &Clip, units_to_cm: f64, fps: f64) -> Clip {
    let mut c = base.resample(fps);
    c.scale(1.0 / units_to_cm);
    c.units_to_cm = 1.0;
    c
}

#[test]
fn other_units_and_frame_rates_give_the_same_labels_and_contacts() {
    let g = synth::generate(
        synth::SynthStyle::Neutral,
        GaitParams::for_style(synth::SynthStyle::Neutral),
        240,
        9,
    )
    .unwrap();
    let base = Clip::from_bvh(&g.bvh, None, "synth").unwrap();
    let model = repo().join("models/contact_net_bandai.safetensors");
    let (net, norm, _) = gpu_style::models::contact_net::load(gpu(), &model).unwrap();
    let read = |c: &Clip| {
        let (clip, poses, _, _) = features::prepare(c.clone());
        let f = features::encode(&clip, &poses);
        let labels = foot_contacts(&clip.skeleton, &poses);
        let predicted = gpu_style::models::contact_net::predict(
            gpu(),
            &net,
            &norm,
            &f.hip,
            clip.skeleton.leg_length(),
            1.0,
        )
        .unwrap();
        (labels, predicted)
    };
    let (labels, predicted) = read(&base);
    for (unit, k) in [("m", 100.0), ("inch", 2.54), ("cm", 1.0)] {
        for fps in [30.0, 60.0, 120.0] {
            let (l, p) = read(&variant(&base, k, fps));
            let n = l.len().min(labels.len());
            assert!(
                labels.len().abs_diff(l.len()) <= 1,
                "{unit} at {fps} fps: {} frames at 30 fps against {}",
                l.len(),
                labels.len()
            );
            // one frame of tolerance at 30 fps: every change matched
            let pr = contact_pr(&l[..n], &labels[..n]);
            assert!(
                pr.precision() == 1.0 && pr.recall() == 1.0,
                "{unit} at {fps} fps: labels P {:.3} R {:.3}",
                pr.precision(),
                pr.recall()
            );
            let pr = contact_pr(&p[..n], &predicted[..n]);
            assert!(
                pr.precision() >= 0.95 && pr.recall() >= 0.95,
                "{unit} at {fps} fps: f_δ's contacts P {:.3} R {:.3} against the cm, 30 fps file's",
                pr.precision(),
                pr.recall()
            );
        }
    }
}

#[test]
fn a_bigger_body_walking_alike_reads_alike() {
    // the same walk on a skeleton 1.3 times the size, moving 1.3 times as far: leg lengths per
    // second make it the same input
    let g = synth::generate(
        synth::SynthStyle::Old,
        GaitParams::for_style(synth::SynthStyle::Old),
        240,
        4,
    )
    .unwrap();
    let base = Clip::from_bvh(&g.bvh, None, "synth").unwrap();
    let mut big = base.clone();
    big.scale(1.3);
    big.units_to_cm = 1.0;
    let model = repo().join("models/contact_net_bandai.safetensors");
    let (net, norm, _) = gpu_style::models::contact_net::load(gpu(), &model).unwrap();
    let read = |c: &Clip| {
        let (clip, poses, _, _) = features::prepare(c.clone());
        let f = features::encode(&clip, &poses);
        gpu_style::models::contact_net::probabilities(
            gpu(),
            &net,
            &norm,
            &f.hip,
            clip.skeleton.leg_length(),
            1.0,
        )
        .unwrap()
    };
    let (a, b) = (read(&base), read(&big));
    let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    assert!(worst < 1e-3, "f_δ's probabilities differ by {worst} between the body sizes");
    // the labels too: thresholds are in cm, and a 1.3× body moves its planted feet no faster
    let th = ContactThresholds::PHYSICAL;
    let labels = |c: &Clip| {
        let (clip, poses, _, _) = features::prepare(c.clone());
        foot_contacts_by(&clip.skeleton, &poses, &th)
    };
    let pr = contact_pr(&labels(&big), &labels(&base));
    assert!(
        pr.precision() >= 0.95 && pr.recall() >= 0.95,
        "labels P {:.3} R {:.3}",
        pr.precision(),
        pr.recall()
    );
}

fn gpu_style_bin(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gpu-style"))
        .current_dir(repo())
        .args(args)
        .output()
        .expect("the gpu-style binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("gpu-style-contacts-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn contacts_json_matches_the_golden_file() {
    let dir = scratch("golden");
    let out = dir.join("c.json");
    let o = gpu_style_bin(&[
        "contacts",
        "assets/clips/synth_neutral.bvh",
        "--json",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let golden_path = repo().join("golden/contacts_synth_neutral.json");
    if std::env::var_os("GPU_STYLE_BLESS").is_some() {
        std::fs::write(&golden_path, serde_json::to_string_pretty(&got["clips"]).unwrap()).unwrap();
    }
    let want: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&golden_path).unwrap()).unwrap();
    let (g, w) = (&got["clips"][0], &want[0]);
    assert_eq!(g["frames"], w["frames"]);
    assert_eq!(g["fps"], w["fps"]);
    for foot in ["left", "right"] {
        assert_eq!(g[foot]["label"], w[foot]["label"], "{foot} labels");
        let (gp, wp) = (
            g[foot]["probability"].as_array().unwrap(),
            w[foot]["probability"].as_array().unwrap(),
        );
        assert_eq!(
            gp.len(),
            g["frames"].as_u64().unwrap() as usize,
            "one value per frame of the file"
        );
        for (i, (a, b)) in gp.iter().zip(wp).enumerate() {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert!(
                (a - b).abs() < 2e-3,
                "{foot} frame {i}: probability {a} against the golden {b}"
            );
        }
        // decisions may only differ where the probability sits at the threshold
        let at = got["decision_threshold"].as_f64().unwrap();
        for (i, (a, b)) in g[foot]["contact"]
            .as_array()
            .unwrap()
            .iter()
            .zip(w[foot]["contact"].as_array().unwrap())
            .enumerate()
        {
            if a != b {
                assert!(
                    (gp[i].as_f64().unwrap() - at).abs() < 2e-3,
                    "{foot} frame {i}: decision differs away from the threshold"
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn contacts_names_the_file_it_cannot_read() {
    let dir = scratch("bad");
    let text = std::fs::read_to_string(repo().join("assets/clips/synth_neutral.bvh")).unwrap();
    // one frame only
    let motion = text.find("MOTION").unwrap();
    let header = &text[..motion];
    let first_frame = text[motion..].lines().nth(3).unwrap();
    let one = dir.join("one_frame.bvh");
    std::fs::write(
        &one,
        format!("{header}MOTION\nFrames: 1\nFrame Time: 0.0333333\n{first_frame}\n"),
    )
    .unwrap();
    // a NaN in the motion
    let nan = dir.join("nan.bvh");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let row = lines.iter().position(|l| l.starts_with("Frame Time")).unwrap() + 5;
    let mut cells: Vec<String> = lines[row].split_whitespace().map(String::from).collect();
    cells[4] = "nan".into();
    lines[row] = cells.join(" ");
    std::fs::write(&nan, lines.join("\n")).unwrap();
    // no feet: every joint renamed
    let nofeet = dir.join("no_feet.bvh");
    let mut renamed = String::new();
    let mut k = 0;
    for l in text.lines() {
        let t = l.trim_start();
        if t.starts_with("JOINT ") || t.starts_with("ROOT ") {
            let kw = t.split_whitespace().next().unwrap();
            renamed.push_str(&format!("{}{kw} bone{k}\n", &l[..l.len() - t.len()]));
            k += 1;
        } else {
            renamed.push_str(l);
            renamed.push('\n');
        }
    }
    std::fs::write(&nofeet, renamed).unwrap();
    for (file, says) in [(&one, "frame"), (&nan, "finite"), (&nofeet, "")] {
        let o = gpu_style_bin(&["contacts", file.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{}: exit 0", file.display());
        assert!(!err.contains("panicked"), "{}: {err}", file.display());
        assert!(
            err.contains(file.file_name().unwrap().to_str().unwrap()),
            "{}: the error names the file: {err}",
            file.display()
        );
        assert!(err.contains(says), "{}: {err}", file.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
