//! `gpu-style eval <model>`.
use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
use gpu_style::train::contact;

use super::train::DataArgs;

/// The shipped contact net, used when --model is not given.
pub const SHIPPED_CONTACT_NET: &str = "models/contact_net_bandai.safetensors";

#[derive(Subcommand)]
pub enum EvalModel {
    /// Contact Precision-Recall of f_δ (supplement §3.2, Table 1) on the test split.
    Contact(ContactEvalArgs),
    /// Reconstruction error (cm) and contact precision-recall of a manifold, per reconstruction.
    Manifold(ManifoldEvalArgs),
}

#[derive(Args)]
pub struct ManifoldEvalArgs {
    #[command(flatten)]
    data: DataArgs,
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Args)]
pub struct ContactEvalArgs {
    #[command(flatten)]
    data: DataArgs,
    #[arg(long, default_value = SHIPPED_CONTACT_NET)]
    model: PathBuf,
    /// Seed of the scale test's factors.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Clear contact phases shorter than this many frames from prediction and ground truth
    /// before matching (0: the paper's definition, every change counts).
    #[arg(long, default_value_t = 0)]
    debounce: usize,
    /// Evaluate on every clip, not only the test split (for folders that are not a dataset).
    #[arg(long)]
    all: bool,
    /// Also write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

pub fn run(device: Option<String>, model: EvalModel) -> Result<()> {
    match model {
        EvalModel::Manifold(args) => {
            let gpu = GpuBackend::new(&GpuOptions { device, ..Default::default() })?;
            let (net, norms, meta) = gpu_style::train::manifold::load_model(&gpu, &args.model)?;
            let set = args.data.manifold_set(1)?;
            let e = gpu_style::train::manifold::evaluate(&gpu, &net, &norms, &set)?;
            println!("{} (trained on {}, step {}) on {} test windows of {}", args.model.display(), meta.dataset, meta.step, e.windows, set.source);
            println!();
            println!("| reconstruction | joint position error (cm) | contact precision | contact recall |");
            println!("|---|---|---|---|");
            for (name, m) in [("rotation-based", e.rotation), ("position-based", e.position), ("velocity-based", e.velocity)] {
                println!("| {name} | {:.2} | {:.3} | {:.3} |", m.position_error_cm, m.contacts.precision(), m.contacts.recall());
            }
            if let Some(path) = args.json {
                std::fs::write(&path, serde_json::to_string_pretty(&e)?)?;
            }
            Ok(())
        }
        EvalModel::Contact(args) => {
            let gpu = GpuBackend::new(&GpuOptions { device, ..Default::default() })?;
            let (net, norm, meta) = contact::load_model(&gpu, &args.model)?;
            let mut data = args.data.clone();
            if data.data.is_none() {
                data.data = gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))?;
            }
            let set = data.contact_set(1)?;
            let clips: Vec<_> = if args.all { set.train.iter().chain(&set.test).cloned().collect() } else { set.test.clone() };
            let e = contact::evaluate_debounced(&gpu, &net, &norm, &clips, args.seed, args.debounce)?;
            let [p, r, sp, sr] = e.table_row();
            println!("Contact Precision-Recall of {} (trained on {}, code {}) on {} {} clips of {}", args.model.display(), meta.dataset, meta.code_revision, e.clips, if args.all { "" } else { "test" }, set.source);
            if args.debounce > 1 {
                println!("(contact phases shorter than {} frames cleared from prediction and ground truth)", args.debounce);
            }
            println!();
            println!("| data | Precision | Recall | Scale Precision | Scale Recall |");
            println!("|---|---|---|---|---|");
            println!("| ours: {} | {p:.4} | {r:.4} | {sp:.4} | {sr:.4} |", set.source);
            println!("| paper: STYLE100 | 0.8229 | 0.8754 | 0.7676 | 0.8455 |");
            println!("| paper: CMU | 0.7182 | 0.7083 | 0.6188 | 0.7005 |");
            if let Some(path) = args.json {
                let j = serde_json::json!({
                    "model": args.model.display().to_string(), "data": set.source, "test_clips": e.clips,
                    "debounce_frames": args.debounce, "precision": p, "recall": r, "scale_precision": sp, "scale_recall": sr, "counts": e,
                    "paper": {"STYLE100": [0.8229, 0.8754, 0.7676, 0.8455], "CMU": [0.7182, 0.7083, 0.6188, 0.7005]},
                });
                std::fs::write(&path, serde_json::to_string_pretty(&j)?)?;
            }
            Ok(())
        }
    }
}
