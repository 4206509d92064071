//! `gpu-style preview`, `gpu-style view` and `gpu-style plot` (contacts, trajectory, training).
use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use gpu_style::motion::clip::Clip;
use gpu_style::motion::features;
use gpu_style::motion::skeleton::read_mapping;
use gpu_style::render::{paths as preview_paths, preview, timeline};

#[derive(Args)]
pub struct PreviewArgs {
    /// Clips to draw side by side, left to right (for instance content, style, output).
    #[arg(required = true)]
    clips: Vec<PathBuf>,
    #[arg(short, long, default_value = "preview.gif")]
    out: PathBuf,
    /// A PNG contact sheet instead of an animated GIF.
    #[arg(long)]
    png: bool,
    /// An H.264 MP4 at 30 fps instead (needs ffmpeg on the PATH).
    #[arg(long, conflicts_with = "png")]
    mp4: bool,
    /// Rows (frames) of the contact sheet.
    #[arg(long, default_value_t = 6, value_parser = crate::cli::at_least_one)]
    rows: usize,
    /// Draw every this many frames of 30 fps in the GIF.
    #[arg(long, default_value_t = 2, value_parser = crate::cli::at_least_one)]
    stride: usize,
    /// What each clip is, left to right, for the panel titles (for instance
    /// content,style,output); the titles are the file names without it.
    #[arg(long, value_delimiter = ',')]
    roles: Vec<String>,
    #[arg(long)]
    map: Option<PathBuf>,
}

#[derive(Subcommand)]
pub enum PlotKind {
    /// Per-foot contact timelines (the contact labels) of several clips, one above another, with
    /// a time axis and a legend, as PNG (-o) and SVG beside it.
    Contacts(ContactsArgs),
    /// The hips' path on the floor, seen from above, of several clips (for instance content,
    /// trajectory clip and output), as PNG (-o) and SVG beside it.
    Trajectory(ContactsArgs),
    /// The loss curves of a training run, from the log that training writes beside its
    /// checkpoint (`<name>.losses.csv`), as PNG (-o) and SVG beside it.
    Training(TrainingArgs),
}

#[derive(Args)]
pub struct TrainingArgs {
    /// The run's loss log, `<checkpoint name>.losses.csv`.
    log: PathBuf,
    #[arg(short, long, default_value = "training.png")]
    out: PathBuf,
    /// The plot's title; the log's file name without it.
    #[arg(long)]
    title: Option<String>,
}

#[derive(Args)]
pub struct ContactsArgs {
    #[arg(required = true)]
    clips: Vec<PathBuf>,
    #[arg(short, long, default_value = "contacts.png")]
    out: PathBuf,
    #[arg(long)]
    map: Option<PathBuf>,
}

fn load(
    paths: &[PathBuf],
    roles: &[String],
    map: Option<&std::path::Path>,
) -> Result<Vec<preview::PreviewClip>> {
    anyhow::ensure!(
        roles.is_empty() || roles.len() == paths.len(),
        "--roles names {} clips, {} are given",
        roles.len(),
        paths.len()
    );
    let mapping = map.map(read_mapping).transpose()?;
    paths
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let clip = Clip::read(p, mapping.as_ref())?;
            let file = p
                .file_name()
                .map_or_else(|| p.display().to_string(), |f| f.to_string_lossy().into_owned());
            let title = match roles.get(i) {
                Some(role) => format!("{role}: {file}"),
                None => file,
            };
            Ok(preview::PreviewClip::new(&title, features::prepare(clip).0))
        })
        .collect()
}

pub fn run(args: PreviewArgs) -> Result<()> {
    let clips = load(&args.clips, &args.roles, args.map.as_deref())?;
    if args.png {
        preview::write_sheet(&clips, &args.out, args.rows)?;
    } else if args.mp4 {
        preview::write_mp4(&clips, &args.out)?;
    } else {
        preview::write_gif(&clips, &args.out, args.stride)?;
    }
    let names: Vec<&str> = clips.iter().map(|c| c.title.as_str()).collect();
    println!(
        "{}: panels left to right: {} (red: left side and left-foot contacts, blue: right)",
        args.out.display(),
        names.join(", ")
    );
    Ok(())
}

pub fn plot(kind: PlotKind) -> Result<()> {
    match kind {
        PlotKind::Contacts(args) => {
            let clips = load(&args.clips, &[], args.map.as_deref())?;
            let timelines: Vec<timeline::Timeline> = clips
                .iter()
                .map(|c| timeline::Timeline { name: c.title.clone(), contacts: c.contacts.clone() })
                .collect();
            let title = "Foot contacts by the contact labels (30 cm/s, 6 cm above each foot's ground level)";
            let svg = args.out.with_extension("svg");
            timeline::write_png(title, &timelines, &args.out)?;
            timeline::write_svg(title, &timelines, &svg)?;
            let names: Vec<&str> = clips.iter().map(|c| c.title.as_str()).collect();
            println!(
                "{} and {}: top to bottom: {}",
                args.out.display(),
                svg.display(),
                names.join(", ")
            );
            Ok(())
        }
        PlotKind::Trajectory(args) => {
            use gpu_style::motion::skeleton::Role;
            let clips = load(&args.clips, &[], args.map.as_deref())?;
            let paths: Vec<preview_paths::FloorPath> = clips
                .iter()
                .map(|c| {
                    let hips = c.clip.skeleton.role(Role::Hips);
                    preview_paths::FloorPath {
                        name: c.title.clone(),
                        points: c
                            .poses
                            .iter()
                            .map(|p| p.positions[hips] * glam::DVec3::new(1.0, 0.0, 1.0))
                            .collect(),
                    }
                })
                .collect();
            let svg = preview_paths::write(
                "Hips path on the floor, from above (dot: start)",
                &paths,
                &args.out,
            )?;
            println!("{} and {}", args.out.display(), svg.display());
            Ok(())
        }
        PlotKind::Training(args) => {
            use gpu_style::render::losses;
            let log = losses::LossLog::read(&args.log)?;
            let title =
                args.title.unwrap_or_else(|| format!("Training losses: {}", args.log.display()));
            let svg = losses::write(&title, &log, &args.out)?;
            let last = log.rows.last().map_or(0, |r| r.0);
            println!(
                "{} and {}: {} ({} logged steps, up to step {last})",
                args.out.display(),
                svg.display(),
                log.names.join(", "),
                log.rows.len()
            );
            Ok(())
        }
    }
}

#[derive(Args)]
pub struct ViewArgs {
    /// Clips to show side by side, left to right (for instance content, style, output).
    #[arg(required = true)]
    clips: Vec<PathBuf>,
    #[arg(short, long, default_value = "view.html")]
    out: PathBuf,
    /// What each clip is, left to right, for the titles (for instance content,style,output).
    #[arg(long, value_delimiter = ',')]
    roles: Vec<String>,
    #[arg(long)]
    map: Option<PathBuf>,
}

/// `gpu-style view`: one self-contained HTML page (`render::viewer`).
pub fn view(args: ViewArgs) -> Result<()> {
    let clips = load(&args.clips, &args.roles, args.map.as_deref())?;
    let shown: Vec<gpu_style::render::viewer::ViewerClip> = clips
        .iter()
        .map(|c| gpu_style::render::viewer::ViewerClip::new(&c.title, &c.clip))
        .collect();
    gpu_style::fsio::write_atomic(&args.out, gpu_style::render::viewer::page(&shown).as_bytes())?;
    println!(
        "{}: open it in a browser (no network needed); drag a player to turn the camera",
        args.out.display()
    );
    Ok(())
}
