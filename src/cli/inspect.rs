//! `gpu-style inspect FILE.bvh`: what the pipeline makes of a file.
use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::skeleton::{read_mapping, ALL_ROLES};
use gpu_style::motion::{contact, features};
use serde::Serialize;

#[derive(Args)]
pub struct InspectArgs {
    file: PathBuf,
    /// Role mapping file (JSON: {"role": "joint name"}) overriding detection.
    #[arg(long)]
    map: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct FootReport {
    stance_fraction: f64,
    steps: usize,
}

#[derive(Serialize)]
struct Report {
    file: String,
    frames: usize,
    fps: f64,
    frames_at_30fps: usize,
    joints: usize,
    roles: Vec<(String, String)>,
    unit: String,
    scale_to_cm: f64,
    floor_cm: f64,
    left_foot: FootReport,
    right_foot: FootReport,
}

pub fn run(args: InspectArgs) -> Result<()> {
    let mapping = args.map.as_deref().map(read_mapping).transpose()?;
    let clip = Clip::read(&args.file, mapping.as_ref())?;
    let (frames, fps) = (clip.frames(), clip.fps);
    let roles = ALL_ROLES
        .iter()
        .map(|r| (r.name(), clip.skeleton.names[clip.skeleton.role(*r)].clone()))
        .collect();
    let (clip, poses, units, floor) = features::prepare(clip);
    let c = contact::foot_contacts(&clip.skeleton, &poses);
    let [l, r] = contact::stance_stats(&c);
    let report = Report {
        file: args.file.display().to_string(),
        frames,
        fps,
        frames_at_30fps: clip.frames(),
        joints: clip.skeleton.len(),
        roles,
        unit: units.unit,
        scale_to_cm: units.scale,
        floor_cm: floor,
        left_foot: FootReport { stance_fraction: l.0, steps: l.1 },
        right_foot: FootReport { stance_fraction: r.0, steps: r.1 },
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("{}", report.file);
    println!(
        "  frames {} at {:.2} fps ({} at 30 fps), {} joints",
        report.frames, report.fps, report.frames_at_30fps, report.joints
    );
    println!(
        "  units: {} (×{:.4} to cm), floor at {:.2} cm",
        report.unit, report.scale_to_cm, report.floor_cm
    );
    println!("  roles:");
    for (role, joint) in &report.roles {
        println!("    {role:<15} {joint}");
    }
    for (name, f) in [("left", &report.left_foot), ("right", &report.right_foot)] {
        println!("  {name} foot: stance {:.2} of frames, {} steps (Eq. 2: ε_v 0.02 cm²/frame² at 30 fps, ε_H 10 cm)", f.stance_fraction, f.steps);
    }
    Ok(())
}

/// `gpu-style shared-data`: where the shared Bandai clips are, unpacked.
pub fn shared_data() -> Result<()> {
    match gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))? {
        Some(dir) => {
            println!("{}", dir.display());
            Ok(())
        }
        None => anyhow::bail!("no shared data: {} has no data/bandai-namco-2-locomotion.tar.xz (set GPU_STYLE_SHARED_DIR to the folder that has it)", gpu_style::motion::dataset::shared_dir(std::path::Path::new(".")).display()),
    }
}
