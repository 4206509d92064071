//! `gpu-style analyze contact-clusters` (the supplement's §3.1 analysis) and
//! `gpu-style analyze contact-labels` (what a contact labelling gives on real clips).
use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use gpu_style::eval::clusters;

use super::data::DataArgs;

#[derive(Subcommand)]
pub enum Analysis {
    /// K-means on 20-frame hip-velocity pieces of walking clips; contact patterns per cluster.
    ContactClusters(ClusterArgs),
    /// Contact labels without a network, by content: stance fraction per foot, the share of
    /// phases of 1-2 frames, and the labels' P/R against the clip sampled half a frame later.
    ContactLabels(LabelArgs),
    /// A stylised output against its sources, from the BVH files alone: stance, steps per
    /// second, Fv, planted foot pitch and hips height of each, and how the output follows its
    /// trajectory source (frame by frame) and contact source (time-warped to its length).
    Output(OutputArgs),
}

#[derive(Args)]
pub struct OutputArgs {
    /// The output BVH (from `gpu-style transfer`).
    output: PathBuf,
    /// The content clip it was made from.
    #[arg(long)]
    content: PathBuf,
    /// The trajectory source (default: the content).
    #[arg(long)]
    trajectory: Option<PathBuf>,
    /// The contact source, when one was given.
    #[arg(long)]
    contact: Option<PathBuf>,
    /// The style source, for its stance and cadence.
    #[arg(long)]
    style: Option<PathBuf>,
    /// Role mapping file for skeletons that detection cannot map (all clips).
    #[arg(long)]
    map: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct LabelArgs {
    /// BVH files or folders (searched recursively); default: the shared Bandai data.
    clips: Vec<PathBuf>,
    /// Role mapping file for skeletons that detection cannot map.
    #[arg(long)]
    map: Option<PathBuf>,
    /// physical (the default labels) or literal (the paper's ε_v = 0.02 cm²/frame²).
    #[arg(long, default_value = "physical")]
    labels: String,
    /// Override the rule's speed threshold (cm/s).
    #[arg(long)]
    speed: Option<f64>,
    /// Override the rule's height threshold (cm).
    #[arg(long)]
    height: Option<f64>,
    /// Override the rule's shortest kept phase (frames; 1 keeps every phase).
    #[arg(long)]
    min_phase: Option<usize>,
    /// Also print a sweep over speed thresholds 10-60 cm/s and heights 4-10 cm.
    #[arg(long)]
    sweep: bool,
}

#[derive(Args)]
pub struct ClusterArgs {
    #[command(flatten)]
    data: DataArgs,
    #[arg(long, default_value_t = 6, value_parser = crate::cli::at_least_one)]
    k: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The picture (PNG).
    #[arg(short, long, default_value = "contact_clusters.png")]
    out: PathBuf,
    #[arg(long)]
    json: bool,
}

pub fn run(a: Analysis) -> Result<()> {
    match a {
        Analysis::ContactClusters(args) => clusters(args),
        Analysis::ContactLabels(args) => labels(args),
        Analysis::Output(args) => output(args),
    }
}

fn output(args: OutputArgs) -> Result<()> {
    use gpu_style::eval::output_report::{follow, motion_stats, Alignment, Measured};
    let mapping = args.map.as_deref().map(gpu_style::motion::skeleton::read_mapping).transpose()?;
    let read = |p: &std::path::Path| -> Result<Measured> {
        Ok(Measured::of(gpu_style::motion::clip::Clip::read(p, mapping.as_ref())?))
    };
    let out = read(&args.output)?;
    let content = read(&args.content)?;
    let trajectory = args.trajectory.as_deref().map(read).transpose()?;
    let contact = args.contact.as_deref().map(read).transpose()?;
    let style = args.style.as_deref().map(read).transpose()?;
    let mut clips = vec![("output", motion_stats(&out)), ("content", motion_stats(&content))];
    for (name, m) in [("trajectory", &trajectory), ("contact", &contact), ("style", &style)] {
        if let Some(m) = m {
            clips.push((name, motion_stats(m)));
        }
    }
    let path_source = trajectory.as_ref().unwrap_or(&content);
    let follows = [
        ("trajectory", Some(follow(&out, path_source, Alignment::FrameByFrame))),
        ("content", Some(follow(&out, &content, Alignment::FrameByFrame))),
        ("contact (time-warped)", contact.as_ref().map(|c| follow(&out, c, Alignment::TimeWarped))),
    ];
    if args.json {
        let stats: serde_json::Map<String, serde_json::Value> = clips
            .iter()
            .map(|(n, s)| (n.to_string(), serde_json::to_value(s).unwrap_or_default()))
            .collect();
        let fol: serde_json::Map<String, serde_json::Value> = follows
            .iter()
            .filter_map(|(n, f)| {
                f.as_ref().map(|f| (n.to_string(), serde_json::to_value(f).unwrap_or_default()))
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "clips": stats, "output_against": fol })
            )?
        );
        return Ok(());
    }
    let pitch = |p: Option<f64>| p.map_or("-".to_string(), |p| format!("{p:.1}°"));
    let cm = |p: Option<f64>| p.map_or("-".to_string(), |p| format!("{p:.1}"));
    println!("| clip | frames (30 fps) | stance L / R | steps/s | Fv cm/frame: planted + in the air | planted foot pitch L / R | planted toe height cm L / R | hips height cm |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, s) in &clips {
        println!(
            "| {name} | {} | {:.3} / {:.3} | {:.2} | {:.3}: {:.3} + {:.3} | {} / {} | {} / {} | {:.1} |",
            s.frames,
            s.stance[0],
            s.stance[1],
            s.steps_per_s,
            s.fv,
            s.fv_planted,
            s.fv_in_air,
            pitch(s.planted_foot_pitch_deg[0]),
            pitch(s.planted_foot_pitch_deg[1]),
            cm(s.planted_toe_height_cm[0]),
            cm(s.planted_toe_height_cm[1]),
            s.mean_hips_height_cm
        );
    }
    println!();
    println!("| output against | hips XZ error cm | facing error | hips height diff cm | stance diff L / R | contact changes P / R |");
    println!("|---|---|---|---|---|---|");
    for (name, f) in &follows {
        if let Some(f) = f {
            println!(
                "| {name} | {:.1} | {:.1}° | {:+.1} | {:+.3} / {:+.3} | {:.3} / {:.3} |",
                f.hips_xz_error_cm,
                f.facing_error_deg,
                f.hips_height_difference_cm,
                f.stance_difference[0],
                f.stance_difference[1],
                f.contact_changes.precision(),
                f.contact_changes.recall()
            );
        }
    }
    Ok(())
}

fn labels(args: LabelArgs) -> Result<()> {
    use gpu_style::eval::contact_labels::{ContentKind, LabelStats};
    use gpu_style::motion::contact::{ContactThresholds, LabelRule};
    let mut th = LabelRule::parse(&args.labels)?.thresholds();
    th.speed_cm_per_s = args.speed.unwrap_or(th.speed_cm_per_s);
    th.height_cm = args.height.unwrap_or(th.height_cm);
    th.min_phase_frames = args.min_phase.unwrap_or(th.min_phase_frames).max(1);
    let mut inputs = args.clips.clone();
    if inputs.is_empty() {
        inputs.push(
            gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))?
                .ok_or_else(|| anyhow::anyhow!("no clips given and no shared Bandai data found"))?,
        );
    }
    let mapping = args.map.as_deref().map(gpu_style::motion::skeleton::read_mapping).transpose()?;
    let files = gpu_style::motion::dataset::bvh_paths(&inputs)?;
    anyhow::ensure!(!files.is_empty(), "no .bvh files in {:?}", inputs);
    let mut clips = Vec::new();
    for f in &files {
        match gpu_style::motion::clip::Clip::read(f, mapping.as_ref()) {
            Ok(c) => clips.push((
                ContentKind::of_name(&f.display().to_string()),
                gpu_style::motion::features::prepare(c).0,
            )),
            Err(e) => eprintln!("skipped {}: {e}", f.display()),
        }
    }
    let table = |th: &ContactThresholds| {
        let mut by: std::collections::BTreeMap<ContentKind, LabelStats> = Default::default();
        for (kind, clip) in &clips {
            by.entry(*kind).or_default().add(&LabelStats::of_clip(clip, th));
        }
        by
    };
    println!(
        "{} clips; speed < {} cm/s, height < {} cm above {}, phases under {} frames removed",
        clips.len(),
        th.speed_cm_per_s,
        th.height_cm,
        if th.per_joint_ground { "each joint's ground level" } else { "the floor" },
        th.min_phase_frames
    );
    println!(
        "| content | clips | stance per foot | phases of 1-2 frames | half-frame shift P | R |"
    );
    println!("|---|---|---|---|---|---|");
    for (kind, s) in table(&th) {
        println!(
            "| {} | {} | {:.3} | {:.2}% | {:.3} | {:.3} |",
            kind.name(),
            s.clips,
            s.mean_stance(),
            100.0 * s.short_phase_share(),
            s.shift.precision(),
            s.shift.recall()
        );
    }
    if args.sweep {
        println!();
        println!("| speed cm/s | height cm | min phase | content | stance | short phases | shift P | R |");
        println!("|---|---|---|---|---|---|---|---|");
        for speed in [10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 60.0] {
            for height in [4.0, 6.0, 8.0, 10.0] {
                let t = ContactThresholds { speed_cm_per_s: speed, height_cm: height, ..th };
                for (kind, s) in table(&t) {
                    println!(
                        "| {speed} | {height} | {} | {} | {:.3} | {:.2}% | {:.3} | {:.3} |",
                        t.min_phase_frames,
                        kind.name(),
                        s.mean_stance(),
                        100.0 * s.short_phase_share(),
                        s.shift.precision(),
                        s.shift.recall()
                    );
                }
            }
        }
    }
    Ok(())
}

fn clusters(args: ClusterArgs) -> Result<()> {
    let mut data = args.data.clone();
    if data.data.is_none() {
        data.data = gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))?;
    }
    let set = data.contact_set(args.seed)?;
    // walking clips only (Bandai: walk, walk-turn-left, walk-turn-right; synthetic: all)
    let walks: Vec<_> = set
        .train
        .iter()
        .chain(&set.test)
        .filter(|c| c.name.contains("walk") || c.name.starts_with("synth_"))
        .cloned()
        .collect();
    anyhow::ensure!(!walks.is_empty(), "no walking clips in {}", set.source);
    let pieces = clusters::pieces(&walks);
    anyhow::ensure!(pieces.len() >= args.k, "only {} pieces of 20 frames", pieces.len());
    let points: Vec<&[f32]> = pieces.iter().map(|p| p.hip.as_slice()).collect();
    let assign = clusters::kmeans(&points, args.k, args.seed, 100);
    let score = clusters::score(&pieces, &assign, args.k, args.seed);
    clusters::render(&pieces, &assign, args.k, 6, &args.out)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&score)?);
    } else {
        println!(
            "{} pieces of 20 frames from {} walking clips of {}; cluster sizes {:?}",
            score.pieces,
            walks.len(),
            set.source,
            score.cluster_sizes
        );
        println!(
            "contact patterns differ by {:.2} of 40 cells within a cluster and {:.2} across clusters: ratio {:.2} (random clusters of the same sizes: {:.2})",
            score.mean_hamming_within, score.mean_hamming_across, score.ratio, score.random_ratio
        );
        println!("wrote {}", args.out.display());
    }
    Ok(())
}
