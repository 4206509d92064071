//! `gpu-style contacts CLIP...`: per foot and frame, f_δ's contact probability and decision and
//! the Eq. 2 label, on each clip's own frame rate; a summary, or JSON with --json.
use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::contact::LabelRule;

#[derive(Args)]
pub struct ContactsArgs {
    /// BVH files or folders (searched recursively).
    #[arg(required = true)]
    clips: Vec<PathBuf>,
    /// The contact net.
    #[arg(long, default_value = super::eval::SHIPPED_CONTACT_NET)]
    model: PathBuf,
    /// Role mapping file for skeletons that detection cannot map.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Eq. 2's reading for the labels: physical or literal.
    #[arg(long, default_value = "physical")]
    labels: String,
    /// Write every clip's timelines here as JSON (layout in the README).
    #[arg(long)]
    json: Option<PathBuf>,
}

pub fn run(target: &super::Target, args: ContactsArgs) -> Result<()> {
    let rule = LabelRule::parse(&args.labels)?;
    let model = gpu_style::shipped::locate(&args.model);
    let files = gpu_style::motion::dataset::bvh_paths(&args.clips)?;
    anyhow::ensure!(!files.is_empty(), "no .bvh files in {:?}", args.clips);
    if let Some(out) = &args.json {
        let inputs: Vec<&std::path::Path> = files.iter().map(PathBuf::as_path).collect();
        gpu_style::fsio::check_not_input(out, &inputs)?;
        gpu_style::fsio::check_target(out)?;
    }
    let mapping = args.map.as_deref().map(gpu_style::motion::skeleton::read_mapping).transpose()?;
    let gpu = target.gpu_only("contacts")?;
    let (net, norm, meta) = gpu_style::models::contact_net::load(&gpu, &model)?;
    let mut out = Vec::new();
    let mut failed = Vec::new();
    for f in &files {
        let name = f.display().to_string();
        let result = Clip::read(f, mapping.as_ref()).and_then(|c| {
            gpu_style::contacts::clip_contacts(&gpu, &net, &norm, &rule.thresholds(), &name, c)
        });
        match result {
            Ok(c) => {
                let stance =
                    |v: &[u8]| v.iter().filter(|&&x| x == 1).count() as f64 / v.len().max(1) as f64;
                println!(
                    "{name}: {} frames at {:.1} fps ({}); stance left {:.2} (f_δ {:.2}), right {:.2} (f_δ {:.2}); f_δ against the labels P {:.3} R {:.3}",
                    c.frames, c.fps, c.unit, stance(&c.left.label), stance(&c.left.contact), stance(&c.right.label), stance(&c.right.contact), c.agreement.precision(), c.agreement.recall()
                );
                out.push(c);
            }
            Err(e) => {
                eprintln!("gpu-style: {e}");
                failed.push(name);
            }
        }
    }
    if let Some(path) = &args.json {
        let th = rule.thresholds();
        let j = serde_json::json!({
            "model": model.display().to_string(),
            "model_dataset": meta.dataset,
            // f32 → f64 without the binary tail (0.45, not 0.44999998807907104)
            "decision_threshold": (net.config.decision_threshold as f64 * 1e6).round() / 1e6,
            "decision_min_phase_frames": net.config.decision_min_phase_frames,
            "labels": {"rule": args.labels, "speed_cm_per_s": th.speed_cm_per_s, "height_cm": th.height_cm, "per_joint_ground": th.per_joint_ground, "min_phase_frames": th.min_phase_frames},
            "clips": out,
        });
        gpu_style::fsio::write_atomic(path, serde_json::to_string_pretty(&j)?.as_bytes())?;
        println!("wrote {}", path.display());
    }
    anyhow::ensure!(
        failed.is_empty(),
        "{} of {} clips failed: {}",
        failed.len(),
        files.len(),
        failed.join(", ")
    );
    Ok(())
}
