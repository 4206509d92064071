//! Previews: a golden frame of a shipped clip (within a tolerance; bless with GOLDEN_BLESS=1), and
//! every joint inside its panel for clips at any scale.
use gpu_style::motion::clip::Clip;
use gpu_style::motion::features;
use gpu_style::render::preview::{joint_pixels, render_frame, PreviewClip, PANEL};

fn shipped(name: &str) -> Clip {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips").join(name);
    Clip::read(&p, None).unwrap()
}

/// `img` against `golden/<name>` (written there with GOLDEN_BLESS=1), within a tolerance: a
/// pixel counts as differing past 24 levels in a channel, and 0.2% of them may (text edges from
/// another rasteriser build).
fn check_golden_image(img: &image::RgbImage, name: &str) {
    let golden = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("golden").join(name);
    if std::env::var_os("GOLDEN_BLESS").is_some() {
        img.save(&golden).unwrap();
    }
    let want = image::open(&golden)
        .unwrap_or_else(|e| panic!("{}: {e}; bless it with GOLDEN_BLESS=1", golden.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), want.dimensions());
    let differing = img
        .pixels()
        .zip(want.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0).any(|(x, y)| x.abs_diff(y) > 24))
        .count();
    assert!(
        differing * 500 <= (img.width() * img.height()) as usize,
        "{differing} pixels differ from {}",
        golden.display()
    );
}

#[test]
fn golden_preview_frame_of_a_shipped_clip() {
    let clip = PreviewClip::new("neutral", features::prepare(shipped("synth_neutral.bvh")).0);
    let img = render_frame(&[clip], 20);
    check_golden_image(&img, "preview_synth_neutral_frame20.png");
    // and it is a drawing, not a blank panel
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(inked > 500, "only {inked} pixels drawn");
}

#[test]
fn every_joint_is_inside_the_panel_at_any_scale() {
    for scale in [0.001, 0.01, 1.0, 2.54, 100.0] {
        // unprepared on purpose: the framing must not depend on units
        let mut clip = shipped("synth_proud.bvh");
        clip.scale(scale);
        let c = PreviewClip::new("scaled", clip);
        for f in [0, c.poses.len() / 2, c.poses.len() - 1] {
            for (x, y) in joint_pixels(&c, f) {
                assert!(
                    (0.0..PANEL as f64).contains(&x) && (0.0..PANEL as f64).contains(&y),
                    "scale {scale} frame {f}: joint at ({x:.1}, {y:.1})"
                );
            }
        }
    }
}

#[test]
fn loss_plot_draws_each_series_names_it_and_skips_bad_values() {
    use gpu_style::render::losses::{log_beside, render, svg, LossLog, COLOURS};
    let mut log = LossLog::new(&["reconstruction", "KL"]);
    for i in 0..50u64 {
        log.push(i * 10, vec![1.0 / (1.0 + i as f32), if i == 20 { f32::NAN } else { 0.01 }]);
    }
    let img = render("Losses", &log);
    for (k, c) in COLOURS.iter().take(2).enumerate() {
        let n = img.pixels().filter(|p| *p == c).count();
        assert!(n > 100, "series {k} has {n} pixels");
    }
    let text = svg("Losses", &log);
    for label in
        ["Losses", "reconstruction", "KL", "training step", "1e-2", "1e0", "loss (log scale)"]
    {
        assert!(text.contains(label), "the SVG lacks {label:?}");
    }
    // the CSV round-trips, the missing value included, and a resumed run keeps the earlier rows
    let back = LossLog::parse(&log.to_csv()).unwrap();
    assert_eq!(back.names, log.names);
    assert_eq!(back.rows.len(), 50);
    assert!(back.rows[20].1[1].is_nan() && back.rows[21].1[1] == 0.01);
    let dir = std::env::temp_dir().join(format!("gpu_style_losses_{}", std::process::id()));
    let csv = dir.join("m.losses.csv");
    log.save(&csv, "Losses").unwrap();
    assert!(csv.with_extension("png").exists() && csv.with_extension("svg").exists());
    let resumed = LossLog::resume(&csv, &["reconstruction", "KL"], 200);
    assert_eq!(resumed.rows.len(), 20);
    assert!(LossLog::resume(&csv, &["other"], 200).rows.is_empty());
    std::fs::remove_dir_all(&dir).ok();
    assert!(LossLog::parse("step\n1\n").is_err() && LossLog::parse("step,a\nx,1\n").is_err());
    assert_eq!(
        log_beside(std::path::Path::new("out/transfer.safetensors")),
        std::path::Path::new("out/transfer.losses.csv")
    );
}

#[test]
fn golden_contact_plot_of_the_shipped_clips() {
    use gpu_style::render::timeline::{render, svg, Timeline};
    let timelines: Vec<Timeline> = ["synth_neutral.bvh", "synth_limping.bvh"]
        .iter()
        .map(|n| Timeline {
            name: n.to_string(),
            contacts: PreviewClip::new(n, features::prepare(shipped(n)).0).contacts,
        })
        .collect();
    let img = render("Foot contacts", &timelines);
    check_golden_image(&img, "plot_contacts_synth.png");
    // the SVG carries the same marks: a title, a labelled row per clip and foot, the axis
    let text = svg("Foot contacts", &timelines);
    assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"));
    for label in [
        "Foot contacts",
        "synth_neutral.bvh · left",
        "synth_limping.bvh · right",
        "1 s",
        "left foot in contact",
    ] {
        assert!(text.contains(label), "the SVG lacks {label:?}");
    }
}

#[test]
fn trajectory_plot_draws_every_path_with_axes() {
    use gpu_style::render::paths::{render, svg, FloorPath};
    let paths: Vec<FloorPath> = ["synth_neutral.bvh", "synth_bouncy.bvh"]
        .iter()
        .map(|n| {
            let c = PreviewClip::new(n, features::prepare(shipped(n)).0);
            let hips = c.clip.skeleton.role(gpu_style::motion::skeleton::Role::Hips);
            FloorPath {
                name: n.to_string(),
                points: c
                    .poses
                    .iter()
                    .map(|p| p.positions[hips] * glam::DVec3::new(1.0, 0.0, 1.0))
                    .collect(),
            }
        })
        .collect();
    let img = render("paths", &paths);
    // both path colours are on the picture
    for colour in [[40u8, 40, 48], [40, 150, 90]] {
        assert!(img.pixels().any(|p| p.0 == colour), "no pixel of colour {colour:?}");
    }
    let text = svg("paths", &paths);
    for label in ["paths", "synth_neutral.bvh", "synth_bouncy.bvh", "x (cm)", "z (cm)", "<circle"] {
        assert!(text.contains(label), "the SVG lacks {label:?}");
    }
}

#[test]
fn mp4_previews_go_through_ffmpeg_and_leave_no_partial_file() {
    let dir = std::env::temp_dir().join(format!("gpu-style-mp4-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("p.mp4");
    let clip = PreviewClip::new("neutral", features::prepare(shipped("synth_neutral.bvh")).0);
    let have_ffmpeg = std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    match gpu_style::render::preview::write_mp4(&[clip], &out) {
        Ok(()) => {
            assert!(have_ffmpeg);
            let bytes = std::fs::read(&out).unwrap();
            assert!(
                bytes.len() > 1000 && &bytes[4..8] == b"ftyp",
                "not an MP4 ({} bytes)",
                bytes.len()
            );
        }
        Err(e) => {
            assert!(!have_ffmpeg, "ffmpeg is here but the MP4 failed: {e}");
            assert!(e.to_string().contains("needs ffmpeg"), "{e}");
            eprintln!(
                "NOTE: ffmpeg is not installed; the MP4 preview was checked for its error only"
            );
        }
    }
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("partial"))
        .collect();
    assert!(left.is_empty(), "a partial file was left behind");
    let _ = std::fs::remove_dir_all(&dir);
}
