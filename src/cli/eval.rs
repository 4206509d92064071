//! `gpu-style eval <model>`.
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use gpu_style::eval::contact_eval;
use gpu_style::eval::contact_pr::{smooth_predictor_ceiling, WITHOUT_SINGLE_FRAME_PHASES};
use gpu_style::motion::contact::debounce;

use super::data::DataArgs;

/// The shipped contact net, used when --model is not given.
pub const SHIPPED_CONTACT_NET: &str = "models/contact_net_bandai.safetensors";

#[derive(Subcommand)]
pub enum EvalModel {
    /// Contact Precision-Recall of f_δ (supplement §3.2, Table 1) on the test split.
    Contact(ContactEvalArgs),
    /// Reconstruction error (cm) and contact precision-recall of a manifold, per reconstruction.
    Manifold(ManifoldEvalArgs),
    /// Table 5's rows for our generator: style, contact and trajectory interpolation at 0.5
    /// and 1.0 on held-out clips (trajectory XZ/Angle, FMD, SA, contact P/R, Fv); with
    /// --compare, Tables 2 and 4: generators side by side on style transfer.
    Transfer(TransferEvalArgs),
}

#[derive(Args)]
pub struct TransferEvalArgs {
    #[command(flatten)]
    data: DataArgs,
    #[arg(long, default_value = "models/transfer_bandai.safetensors")]
    model: PathBuf,
    /// Transfers per row (each held-out clip is content once, with a source of another style,
    /// until this many); default: every held-out clip.
    #[arg(long, value_parser = crate::cli::at_least_one)]
    pairs: Option<usize>,
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Style classifier for FMD and SA (default: the shipped one, when present).
    #[arg(long)]
    classifier: Option<PathBuf>,
    /// Measure foot-locked outputs (as `gpu-style transfer` writes them by default); without
    /// it, the output before any lock (with the latent refined as `transfer` does, unless
    /// `--refine-steps 0`: then the network's own output as the paper measures it).
    #[arg(long)]
    foot_lock: bool,
    /// Which contact timeline --foot-lock puts the feet through (as `transfer --lock-source`):
    /// contact-source, contact-net, decoded or either.
    #[arg(long, default_value = "contact-source")]
    lock_source: String,
    /// The latent as `gpu-style transfer` treats it (the same options and defaults);
    /// `--refine-steps 0` measures the paper's output.
    #[command(flatten)]
    latent: super::transfer::LatentArgs,
    /// Measure on every clip of --data, not only the held-out split (for folders that are not
    /// the training data).
    #[arg(long)]
    all: bool,
    /// Tables 2 and 4: instead of Table 5's rows for --model, compare generators on style
    /// transfer at factor 1.0 (the same pairs for each), as LABEL=PATH, e.g.
    /// `--compare ours=models/transfer_bandai.safetensors --compare "constrain velocity=direct.safetensors"`.
    #[arg(long, value_name = "LABEL=PATH")]
    compare: Vec<String>,
    /// Which paper table to print beside a --compare: 2 or 4.
    #[arg(long, default_value_t = 2)]
    paper_table: u32,
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Args)]
pub struct ManifoldEvalArgs {
    #[command(flatten)]
    data: DataArgs,
    /// The manifold checkpoint. Without --data it is measured on the shared Bandai data (unpacked
    /// under target/ when ../shared has it), or on the synthetic set if it was trained on that.
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Args)]
pub struct ContactEvalArgs {
    /// Plain BVH files or folders (searched recursively) to evaluate on, every clip of them,
    /// instead of a dataset's test split.
    clips: Vec<PathBuf>,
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
    /// Threshold the net's output here instead of at the model's own decision threshold.
    #[arg(long)]
    threshold: Option<f32>,
    /// Choose the decision threshold on the training split (best F1) and write it into the
    /// model file, then evaluate with it; for models trained before training chose it.
    #[arg(long, conflicts_with = "threshold")]
    calibrate: bool,
    /// Also write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

pub fn run(target: &super::Target, model: EvalModel) -> Result<()> {
    match model {
        EvalModel::Manifold(mut args) => {
            args.model = gpu_style::shipped::locate(&args.model);
            let gpu = target.gpu_only("eval")?;
            let (net, norms, meta) = gpu_style::models::manifold::load(&gpu, &args.model)?;
            // without --data: the shared Bandai data for a model trained on data, the built-in
            // synthetic set for one trained on it
            let mut data = args.data.clone();
            if data.data.is_none() && !meta.dataset.starts_with("synthetic") {
                data.data = gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))?;
            }
            let set = data.manifold_set(1)?;
            let e = gpu_style::eval::manifold_eval::evaluate(&gpu, &net, &norms, &set)?;
            println!(
                "{} (trained on {}, step {}) on {} test windows of {}",
                args.model.display(),
                meta.dataset,
                meta.step,
                e.windows,
                set.source
            );
            println!();
            // Table 3's form: the paper's rows (contact P, R, then the columns its text gives
            // without headers) beside ours
            println!("| reconstruction | joint position error (cm) | contact precision | contact recall | Fv (cm/frame) | paper P | paper R |");
            println!("|---|---|---|---|---|---|---|");
            for (name, m, paper) in [
                ("rotation-based", e.rotation, (0.8117, 0.8917)),
                ("position-based", e.position, (0.8156, 0.8875)),
                ("velocity-based", e.velocity, (0.8782, 0.8712)),
            ] {
                println!(
                    "| {name} | {:.2} | {:.3} | {:.3} | {:.2} | {} | {} |",
                    m.position_error_cm,
                    m.contacts.precision(),
                    m.contacts.recall(),
                    m.skating.fv(),
                    paper.0,
                    paper.1
                );
            }
            println!();
            println!("Fv of the source windows themselves: {:.2} cm/frame", e.dataset_skating.fv());
            println!("Recall ceiling: the source windows' own contacts without their 1-frame phases reach recall {:.3} (precision 1)", e.contact_recall_ceiling);
            if let Some(path) = args.json {
                gpu_style::fsio::write_atomic(&path, serde_json::to_string_pretty(&e)?.as_bytes())?;
            }
            Ok(())
        }
        EvalModel::Transfer(args) => eval_transfer(target, args),
        EvalModel::Contact(mut args) => {
            args.model = gpu_style::shipped::locate(&args.model);
            let gpu = target.gpu_only("eval")?;
            let (mut net, norm, meta) = gpu_style::models::contact_net::load(&gpu, &args.model)?;
            let set = if args.clips.is_empty() {
                let mut data = args.data.clone();
                if data.data.is_none() {
                    data.data =
                        gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))?;
                }
                data.contact_set(1)?
            } else {
                args.all = true;
                let rule = gpu_style::motion::contact::LabelRule::parse(&args.data.labels)?;
                let mapping = args
                    .data
                    .map
                    .as_deref()
                    .map(gpu_style::motion::skeleton::read_mapping)
                    .transpose()?;
                let files = gpu_style::motion::dataset::bvh_paths(&args.clips)?;
                anyhow::ensure!(!files.is_empty(), "no .bvh files in {:?}", args.clips);
                let bar = super::progress::Progress::new(files.len() as u64, "clips read");
                let test =
                    contact_eval::clips_from_files(&files, mapping.as_ref(), rule, |skipped| {
                        if let Some(why) = skipped {
                            bar.say(why);
                        }
                        bar.inc(1);
                    })?;
                bar.finish();
                gpu_style::eval::sets::ContactSet::test_only(test, &args.clips)
            };
            if args.calibrate {
                anyhow::ensure!(
                    !set.train.is_empty(),
                    "{}: no training clips to calibrate on",
                    set.source
                );
                let (calibrated, counts) =
                    contact_eval::calibrate_into(&gpu, &net, &norm, &set.train, &args.model)?;
                let (at, min_phase) =
                    (calibrated.decision_threshold, calibrated.decision_min_phase_frames);
                println!(
                    "decision threshold {at} (was {}) and shortest kept phase {min_phase} frames (was {}), chosen on {} training clips: P {:.4} R {:.4}; written into {}",
                    net.config.decision_threshold,
                    net.config.decision_min_phase_frames,
                    set.train.len(),
                    counts.precision(),
                    counts.recall(),
                    args.model.display()
                );
                net.config = calibrated;
            }
            if let Some(at) = args.threshold {
                anyhow::ensure!(
                    at.is_finite() && at > 0.0 && at < 1.0,
                    "--threshold {at}: give a value between 0 and 1"
                );
                net.config.decision_threshold = at;
            }
            let clips: Vec<_> = if args.all {
                set.train.iter().chain(&set.test).cloned().collect()
            } else {
                set.test.clone()
            };
            let e = contact_eval::evaluate_debounced(
                &gpu,
                &net,
                &norm,
                &clips,
                args.seed,
                args.debounce,
            )?;
            let [p, r, sp, sr] = e.table_row();
            println!(
                "Contact Precision-Recall of {} (trained on {}, code {}, decision threshold {}) on {} {} clips of {}",
                args.model.display(),
                meta.dataset,
                meta.code_revision,
                net.config.decision_threshold,
                e.clips,
                if args.all { "" } else { "test" },
                set.source
            );
            if args.debounce > 1 {
                println!("(contact phases shorter than {} frames cleared from prediction and ground truth)", args.debounce);
            }
            println!();
            println!("| data | Precision | Recall | Scale Precision | Scale Recall |");
            println!("|---|---|---|---|---|");
            println!("| ours: {} | {p:.4} | {r:.4} | {sp:.4} | {sr:.4} |", set.source);
            println!("| paper: STYLE100 | 0.8229 | 0.8754 | 0.7676 | 0.8455 |");
            println!("| paper: CMU | 0.7182 | 0.7083 | 0.6188 | 0.7005 |");
            // how much of the ground truth's changes sit in flicker no smooth output can follow
            let truths: Vec<_> = clips
                .iter()
                .map(|c| {
                    if args.debounce > 1 {
                        debounce(&c.contacts, args.debounce)
                    } else {
                        c.contacts.clone()
                    }
                })
                .collect();
            let ceilings: Vec<(usize, f64)> = (WITHOUT_SINGLE_FRAME_PHASES..=3)
                .map(|k| (k, smooth_predictor_ceiling(&truths, k).recall()))
                .collect();
            println!();
            for (k, r) in &ceilings {
                println!("ceiling: the ground truth itself without its phases under {k} frames reaches recall {r:.4} (precision 1)");
            }
            let groups = contact_eval::groups(&clips);
            let bar = super::progress::Progress::new(groups.len() as u64, "groups evaluated");
            let breakdown =
                contact_eval::breakdown(&gpu, &net, &norm, groups, args.seed, || bar.inc(1))?;
            bar.finish();
            println!();
            println!("By content and rig (every change counted; then with phases under 3 frames cleared):");
            println!();
            println!("| group | clips | P | R | scale P | scale R | debounced P | debounced R |");
            println!("|---|---|---|---|---|---|---|---|");
            for g in &breakdown {
                println!(
                    "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                    g.group,
                    g.plain.clips,
                    g.plain.plain.precision(),
                    g.plain.plain.recall(),
                    g.plain.scaled.precision(),
                    g.plain.scaled.recall(),
                    g.debounced.plain.precision(),
                    g.debounced.plain.recall()
                );
            }
            if let Some(path) = args.json {
                let j = serde_json::json!({
                    "breakdown": breakdown,
                    "model": args.model.display().to_string(), "data": set.source, "test_clips": e.clips,
                    "decision_threshold": net.config.decision_threshold,
                    "debounce_frames": args.debounce, "precision": p, "recall": r, "scale_precision": sp, "scale_recall": sr, "counts": e,
                    "smooth_predictor_recall_ceiling": ceilings.iter().map(|(k, r)| (format!("phases_under_{k}_frames_removed"), *r)).collect::<std::collections::BTreeMap<_, _>>(),
                    "paper": {"STYLE100": [0.8229, 0.8754, 0.7676, 0.8455], "CMU": [0.7182, 0.7083, 0.6188, 0.7005]},
                });
                gpu_style::fsio::write_atomic(&path, serde_json::to_string_pretty(&j)?.as_bytes())?;
            }
            Ok(())
        }
    }
}

fn eval_transfer(target: &super::Target, mut args: TransferEvalArgs) -> Result<()> {
    use gpu_style::eval::transfer_eval::{self, HeldOut, Judges};
    use gpu_style::eval::transfer_table::{self, PAPER_DATASET_FV, PAPER_TABLE5};
    args.model = gpu_style::shipped::locate(&args.model);
    let gpu = target.gpu_only("eval")?;
    let mut data = args.data.clone();
    if data.data.is_none() {
        data.data = gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))?;
    }
    let dir = data
        .data
        .clone()
        .ok_or_else(|| anyhow::anyhow!("no --data given and no shared Bandai data found"))?;
    let mapping = data.map.as_deref().map(gpu_style::motion::skeleton::read_mapping).transpose()?;
    let started = std::time::Instant::now();
    let held = HeldOut::read(&dir, &data.layout()?, mapping.as_ref(), args.all)?;
    let first = &held.clips[0];
    // the generators to measure: --model for Table 5, or each --compare for Tables 2 and 4
    let compared: Vec<(String, PathBuf)> = args
        .compare
        .iter()
        .map(|c| {
            c.split_once('=')
                .map(|(l, p)| (l.to_string(), PathBuf::from(p)))
                .ok_or_else(|| anyhow::anyhow!("--compare '{c}': expected LABEL=PATH"))
        })
        .collect::<Result<_>>()?;
    anyhow::ensure!(
        compared.is_empty() || matches!(args.paper_table, 2 | 4),
        "--paper-table {}: 2 or 4",
        args.paper_table
    );
    // f_δ for Table 5's contact rule: the one the (first) generator was trained with
    let first_model = compared.first().map(|c| &c.1).unwrap_or(&args.model);
    let judges = Judges::load(&gpu, first_model, args.classifier.as_deref())?;
    let n = args.pairs.unwrap_or(held.clips.len()).min(held.clips.len());
    let pairs = held.pairs(n, args.seed);
    let lock = if args.foot_lock {
        Some(gpu_style::transfer::LockSource::parse(&args.lock_source)?)
    } else {
        None
    };
    let lock_label = match lock {
        Some(_) => format!("outputs foot-locked through {} contacts", args.lock_source),
        None => "outputs without foot locking".to_string(),
    };
    let latent = args.latent.options();
    let lock_label = format!("{lock_label}{}", latent.describe());
    let clips = &held.clips;
    if !compared.is_empty() {
        let mut measured = Vec::new();
        for (label, path) in &compared {
            let (m, _, meta) = gpu_style::models::bundle::load(&gpu, path, &first.clip, None, None)
                .with_context(|| format!("loading {}", path.display()))?;
            let bar = super::progress::Progress::new(pairs.len() as u64, "transfers");
            let table = judges.measure(
                &gpu,
                &m,
                &transfer_table::STYLE_TRANSFER_ROW,
                &held,
                &pairs,
                lock,
                latent,
                &mut |_, _| bar.inc(1),
            )?;
            bar.finish();
            measured.push((label.clone(), path.display().to_string(), meta.step, table));
        }
        println!("Style transfer at factor 1.0 on {} held-out clips of {}, {} transfers per model, {}, {:.0} s", clips.len(), dir.display(), n, lock_label, started.elapsed().as_secs_f64());
        println!();
        println!("| model | steps | XZ (cm) | Angle (rad) | FMD | SA | contact P | contact R | Fv (cm/frame) |");
        println!("|---|---|---|---|---|---|---|---|---|");
        for (label, _, step, t) in &measured {
            let r = &t.rows[0];
            println!(
                "| {label} | {step} | {:.2} | {:.3} | {} | {} | {:.3} | {:.3} | {:.2} |",
                r.trajectory_xz_cm,
                r.trajectory_angle_rad,
                r.fmd.map(|v| format!("{v:.1}")).unwrap_or("–".into()),
                r.style_accuracy.map(|v| format!("{v:.3}")).unwrap_or("–".into()),
                r.precision,
                r.recall,
                r.fv
            );
        }
        println!();
        if args.paper_table == 2 {
            println!("The paper's Table 2:\n\n| method | FMD | SA |\n|---|---|---|");
            for (name, [fmd, sa]) in transfer_table::PAPER_TABLE2 {
                println!("| {name} | {fmd} | {sa} |");
            }
        } else {
            println!("The paper's Table 4:\n\n| method | XZ | Angle | FMD | SA | contact P | contact R | Fv |\n|---|---|---|---|---|---|---|---|");
            for (name, v) in transfer_table::PAPER_TABLE4 {
                println!(
                    "| {name} | {} |",
                    v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" | ")
                );
            }
        }
        if let Some(path) = args.json {
            let rows: Vec<_> = measured.iter().map(|(label, path, step, t)| serde_json::json!({"label": label, "model": path, "step": step, "row": t.rows[0], "dataset_fv": t.dataset_fv})).collect();
            gpu_style::fsio::write_atomic(
                &path,
                serde_json::to_string_pretty(
                    &serde_json::json!({"paper_table": args.paper_table, "models": rows}),
                )?
                .as_bytes(),
            )?;
        }
        return Ok(());
    }
    let (models, _, meta) =
        gpu_style::models::bundle::load(&gpu, &args.model, &first.clip, None, None)?;
    // Table 5's rows, then the manifold's own reconstruction of the contents as a reference
    let rows: Vec<_> = transfer_table::TABLE5_ROWS
        .iter()
        .copied()
        .chain([transfer_table::MANIFOLD_REFERENCE_ROW])
        .collect();
    let bar = super::progress::Progress::new((rows.len() * pairs.len()) as u64, "transfers");
    let table =
        judges
            .measure(&gpu, &models, &rows, &held, &pairs, lock, latent, &mut |_, _| bar.inc(1))?;
    bar.finish();
    println!(
        "{} (step {}, trained on {}) on {} held-out clips of {}, {} transfers per row, {}, {:.0} s",
        args.model.display(),
        meta.step,
        meta.dataset,
        clips.len(),
        dir.display(),
        n,
        lock_label,
        started.elapsed().as_secs_f64()
    );
    println!();
    println!("| factor | weight | XZ (cm) | Angle (rad) | FMD | SA | contact P | contact R | R ceiling | Fv (cm/frame) | paper XZ | paper Angle | paper FMD | paper SA | paper P | paper R | paper Fv |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let show = |x: f64| if x.is_nan() { "–".to_string() } else { format!("{x}") };
    for r in &table.rows {
        let paper = PAPER_TABLE5
            .iter()
            .find(|(f, w, _)| *f == r.factor && *w == r.weight)
            .map(|p| p.2)
            .unwrap_or([f64::NAN; 7]);
        println!(
            "| {} | {} | {:.2} | {:.3} | {} | {} | {:.3} | {:.3} | {:.3} | {:.2} | {} |",
            match r.factor {
                transfer_table::Factor::ManifoldReconstruction =>
                    "manifold reconstruction (reference)".to_string(),
                f => format!("{f:?}"),
            },
            r.weight,
            r.trajectory_xz_cm,
            r.trajectory_angle_rad,
            r.fmd.map(|v| format!("{v:.1}")).unwrap_or("–".into()),
            r.style_accuracy.map(|v| format!("{v:.3}")).unwrap_or("–".into()),
            r.precision,
            r.recall,
            r.recall_ceiling,
            r.fv,
            paper.iter().map(|&x| show(x)).collect::<Vec<_>>().join(" | ")
        );
    }
    println!();
    println!("Fv of the held-out clips themselves: {:.2} cm/frame (the paper's dataset, STYLE100: {PAPER_DATASET_FV})", table.dataset_fv);
    println!("Manifold reconstruction: each content clip encoded and decoded by the frozen manifold with its own hip, against its own style and contacts: what the decoder the generator works through keeps at best.");
    println!("R ceiling: the recall of the row's ground truth itself without its 1-frame contact or gap phases (Eq. 2 flicker that a smooth output cannot place).");
    // which target styles SA misses at style weight 1, and what they are taken for
    if let Some(names) = judges.style_names() {
        let misses = transfer_eval::style_misses(&table, names);
        if !misses.is_empty() {
            println!("SA at style weight 1 by target style (correct / transfers; most frequent wrong call):");
        }
        for (name, right, total, wrong) in misses {
            let wrong = wrong.map(|(w, k)| format!("; {k} as {w}")).unwrap_or_default();
            println!("  {name}: {right} / {total}{wrong}");
        }
    }
    match &judges.classifier {
        Some(c) => println!("FMD and SA by {} (test window accuracy {}); contact P/R at contact weight 0.5 use f_δ on the output's hip (Table 5's rule).", c.path.display(), c.meta.metrics["test_window_accuracy"].as_f64().map_or("unknown".to_string(), |a| format!("{a:.3}"))),
        None => println!("No style classifier (--classifier): FMD and SA not measured. Contact P/R at contact weight 0.5 use f_δ on the output's hip (Table 5's rule)."),
    }
    if let Some(path) = args.json {
        gpu_style::fsio::write_atomic(&path, serde_json::to_string_pretty(&serde_json::json!({"model": args.model.display().to_string(), "step": meta.step, "table": table}))?.as_bytes())?;
    }
    Ok(())
}
