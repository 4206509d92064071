//! `gpu-style transfer`: the main job.
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::Backend;
use gpu_style::models::bundle::{self, TransferConfig};
use gpu_style::motion::clip::Clip;
use gpu_style::motion::features::Reconstruction;
use gpu_style::motion::skeleton::read_mapping;
use gpu_style::transfer::{self, PreparedClip, Sources, Weights};

/// The shipped generators; without --model the one trained on the content's skeleton is used.
pub const SHIPPED_MODELS: &[&str] =
    &["models/transfer_synth.safetensors", "models/transfer_bandai.safetensors"];
pub const EXAMPLE_CONTENT: &str = "assets/clips/synth_neutral.bvh";
pub const EXAMPLE_STYLE: &str = "assets/clips/synth_proud.bvh";

#[derive(Args)]
pub struct TransferArgs {
    /// The clip whose motion is stylised (default: the shipped neutral example). Repeat it, or
    /// give a folder, a glob pattern ('takes/**/*.bvh', quoted) or a list file (@clips.txt), to
    /// stylise a library: every content × style pair, each into the output folder as
    /// <content>__<style>.bvh (see --name, --shard, docs/batch.md).
    #[arg(long)]
    content: Vec<PathBuf>,
    /// The clip that gives the style (default: the shipped proud example); repeat it, or give a
    /// folder, pattern or list, for several styles.
    #[arg(long)]
    style: Vec<PathBuf>,
    /// Folders given as --content or --style include their sub-folders.
    #[arg(long)]
    recursive: bool,
    /// A library run's output names: {content} and {style} are each clip's path relative to the
    /// folder or pattern it came from, without .bvh.
    #[arg(long, default_value = gpu_style::batch::DEFAULT_NAME)]
    name: String,
    /// Only this share of the pairs, i/n counted from 0 (for instance a Slurm array task's
    /// $SLURM_ARRAY_TASK_ID/$N): a stable hash of the pair's names, so shards never overlap,
    /// together cover every pair, and adding clips moves no pair to another shard.
    #[arg(long)]
    shard: Option<String>,
    /// In a library run, redo pairs whose output exists (by default they are skipped: outputs
    /// are written atomically, so an output that exists is complete).
    #[arg(long)]
    overwrite: bool,
    /// A library run's manifest, one JSON line per pair, appended (default:
    /// OUT/manifest.jsonl, or OUT/manifest.shard-i-of-n.jsonl for a shard).
    #[arg(long)]
    manifest: Option<PathBuf>,
    /// The clip that gives the contact timing (default: the content).
    #[arg(long)]
    contact: Option<PathBuf>,
    /// The clip that gives the trajectory (default: the content); any skeleton.
    #[arg(long)]
    trajectory: Option<PathBuf>,
    /// 0 keeps the content's own style, 1 takes the style clip's.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    style_weight: f32,
    /// 0 keeps the content's own contact timing, 1 takes the contact clip's.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    contact_weight: f32,
    /// 0 keeps the content's own path, 1 takes the trajectory clip's.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    trajectory_weight: f32,
    #[command(flatten)]
    latent: LatentArgs,
    /// Which path the output walks: source (the content's, blended towards the trajectory
    /// clip's by --trajectory-weight, followed exactly; the default) or generator (the paper's:
    /// the trajectory CNN's reading of that blend, which may drift from it).
    #[arg(long, default_value = "source")]
    path: String,
    /// How the contact clip's timeline is laid over the content: warp (stretched or squeezed
    /// to the content's length, the default) or own (at the clip's own rate, looped: its
    /// cadence; pass the style clip as --contact with this to walk at the style's cadence).
    #[arg(long, default_value = "warp")]
    contact_timing: String,
    /// Output BVH, on the content clip's skeleton (default: transfer_out.bvh); in a library run,
    /// the folder the outputs go to (default: transfer_out; created if missing).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// A generator checkpoint from `gpu-style train transfer` (default: the shipped one that
    /// matches the content's skeleton).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Override the manifold checkpoint named in the generator's metadata.
    #[arg(long)]
    manifold: Option<PathBuf>,
    /// Role mapping file for skeletons that detection cannot map.
    #[arg(long)]
    map: Option<PathBuf>,
    /// How features become joint rotations: rotation, position or velocity.
    #[arg(long, default_value = "rotation")]
    reconstruction: String,
    /// Leave the feet as the network made them (no foot locking).
    #[arg(long)]
    no_foot_lock: bool,
    /// Which contact timeline foot locking puts the feet through: contact-source (the
    /// contact source's labels: the content's, or --contact's at its weight), contact-net
    /// (f_δ of the output hip), decoded (the decoded feet's own near-contacts) or either.
    #[arg(long, default_value = "contact-source")]
    lock_source: String,
}

/// A clip as the pipeline reads it (cm, 30 fps, floor at 0), with its file's units, floor and rate.
/// What inference does to the generator's latent before the final decode
/// (`transfer::LatentOptions`); `transfer` and `eval transfer` take the same options with the
/// same defaults, so that eval measures what transfer writes.
#[derive(clap::Args, Clone, Debug)]
pub(crate) struct LatentArgs {
    /// Not in the paper: the share of the generator's latent replaced by the manifold
    /// encoder's reading of the motion it decodes to. Higher keeps the feet with the hip (less
    /// gliding) and weakens the style; 0 (the default) leaves the latent as it is.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    projection_weight: f32,
    /// Not in the paper: steps of latent refinement, which hold the decoded feet still through
    /// the contact source's stances by moving the latent (through the frozen decoder) to the
    /// nearest one whose decode plants them. 0 gives the paper's output.
    #[arg(long, default_value_t = transfer::REFINE_STEPS, allow_negative_numbers = true)]
    refine_steps: u32,
    /// How firmly refinement holds the rest of the motion to the unrefined decode (the mean
    /// squared change of the decoded features, against the feet's slip in cm a frame). Lower
    /// plants the feet better and keeps less of the style.
    #[arg(long, default_value_t = transfer::REFINE_HOLD, allow_negative_numbers = true)]
    refine_hold: f32,
    /// How hard refinement lifts a foot that skims the floor while the contact source has it in
    /// the air (the gradient through Fv's height weight, against its slip). 0 only holds the
    /// feet still; higher lifts the swing and changes more of a shuffling style.
    #[arg(long, default_value_t = transfer::REFINE_LIFT, allow_negative_numbers = true)]
    refine_lift: f32,
}

impl LatentArgs {
    pub(crate) fn options(&self) -> transfer::LatentOptions {
        transfer::LatentOptions {
            projection: self.projection_weight,
            refine_steps: self.refine_steps,
            refine_hold: self.refine_hold,
            refine_lift: self.refine_lift,
        }
    }
}

pub(crate) fn read(path: &Path, map: Option<&Path>) -> Result<PreparedClip> {
    let mapping = map.map(read_mapping).transpose()?;
    let clip = Clip::read(path, mapping.as_ref())?;
    Ok(PreparedClip::new(&path.display().to_string(), clip))
}

/// The generator checkpoint to use: the given one; else the shipped one whose skeleton is the
/// content's, or the style clip's; else the shipped model trained on real motion capture
/// (Bandai), which retargets the clips from its reference pose.
pub(crate) fn choose_model(
    given: Option<&Path>,
    content: &PreparedClip,
    style: &PreparedClip,
) -> Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_path_buf());
    }
    let shipped: Vec<(PathBuf, TransferConfig)> = SHIPPED_MODELS
        .iter()
        .map(gpu_style::shipped::locate)
        .filter_map(|m| {
            let tc = serde_json::from_value::<TransferConfig>(
                gpu_style::nn::checkpoint::read_meta(&m).ok()?.config,
            )
            .ok()?;
            Some((m, tc))
        })
        .collect();
    for clip in [content, style] {
        if let Some((m, _)) =
            shipped.iter().find(|(_, tc)| tc.joint_names == clip.clip.skeleton.names)
        {
            return Ok(m.clone());
        }
    }
    if let Some((m, _)) = shipped.iter().rev().find(|(_, tc)| tc.reference_pose.is_some()) {
        eprintln!("no shipped generator is on the skeleton of {}: using {}, retargeting through the role map", content.name, m.display());
        return Ok(m.clone());
    }
    if shipped.is_empty() {
        anyhow::bail!(
            "none of the shipped generators ({}) was found here or under {} (set {} to the folder that holds models/), and --model was not given",
            SHIPPED_MODELS.join(", "),
            gpu_style::shipped::search_roots().iter().map(|r| r.display().to_string()).collect::<Vec<_>>().join(", "),
            gpu_style::shipped::HOME_VAR
        );
    }
    anyhow::bail!(
        "no shipped generator was trained on the skeleton of {} ({} joints; found {}). Train one with `gpu-style train transfer --data <folder of clips on this skeleton>` and pass --model",
        content.name,
        content.clip.skeleton.len(),
        shipped.iter().map(|(m, tc)| format!("{} ({} joints)", m.display(), tc.joint_names.len())).collect::<Vec<_>>().join(", ")
    )
}

/// What every clip of one `transfer` call shares: the sources other than the content and the
/// style, the weights and the output's reconstruction.
struct Job<'a> {
    args: &'a TransferArgs,
    contact: Option<PreparedClip>,
    trajectory: Option<PreparedClip>,
    weights: Weights,
    method: Reconstruction,
    lock: Option<transfer::LockSource>,
}

/// Whether the arguments ask for a library run (several clips, a folder, a pattern or a list,
/// or a shard or manifest) rather than one clip into one file.
fn is_library_run(args: &TransferArgs) -> bool {
    let many = |v: &[PathBuf]| {
        v.len() > 1
            || v.iter().any(|p| {
                p.is_dir()
                    || p.to_string_lossy().starts_with('@')
                    || (!p.exists() && p.to_string_lossy().contains(['*', '?', '[']))
            })
    };
    many(&args.content) || many(&args.style) || args.shard.is_some() || args.manifest.is_some()
}

fn go<B: Backend>(be: &B, args: &TransferArgs) -> Result<()> {
    let weights = Weights {
        style: args.style_weight,
        contact: args.contact_weight,
        trajectory: args.trajectory_weight,
        latent: args.latent.options(),
        path: transfer::PathSource::parse(&args.path)?,
        contact_timing: transfer::ContactTiming::parse(&args.contact_timing)?,
    };
    weights.check()?;
    let library = is_library_run(args);
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(if library { "transfer_out" } else { "transfer_out.bvh" })
    });
    if library {
        check_library_output(args, &out)?;
    } else {
        gpu_style::motion::bvh::check_output_folder(&out)?;
        gpu_style::fsio::check_target(&out)?;
        let inputs: Vec<&Path> = args
            .content
            .iter()
            .chain(&args.style)
            .chain(&args.contact)
            .chain(&args.trajectory)
            .map(PathBuf::as_path)
            .collect();
        gpu_style::fsio::check_not_input(&out, &inputs)?;
    }
    let method = parse_reconstruction(&args.reconstruction)?;
    let lock = if args.no_foot_lock {
        None
    } else {
        Some(transfer::LockSource::parse(&args.lock_source)?)
    };
    let map = args.map.as_deref();
    let contact = args.contact.as_deref().map(|p| read(p, map)).transpose()?;
    let trajectory = args.trajectory.as_deref().map(|p| read(p, map)).transpose()?;
    let job = Job { args, contact, trajectory, weights, method, lock };
    if library {
        return super::library::run(be, &job_view(&job), &out);
    }
    let content = read(
        &args
            .content
            .first()
            .cloned()
            .unwrap_or_else(|| gpu_style::shipped::locate(EXAMPLE_CONTENT)),
        map,
    )?;
    let style = read(
        &args.style.first().cloned().unwrap_or_else(|| gpu_style::shipped::locate(EXAMPLE_STYLE)),
        map,
    )?;
    let credit = transfer_one(be, &job, &content, &style, &out)?;
    if !credit.is_empty() {
        println!("model data credit: {credit}");
    }
    Ok(())
}

/// What a library run needs from the job.
fn job_view<'a>(job: &'a Job<'a>) -> super::library::LibraryJob<'a> {
    let a = job.args;
    super::library::LibraryJob {
        contents: &a.content,
        styles: &a.style,
        recursive: a.recursive,
        name: &a.name,
        shard: a.shard.as_deref(),
        overwrite: a.overwrite,
        manifest: a.manifest.as_deref(),
        map: a.map.as_deref(),
        model: a.model.as_deref(),
        manifold: a.manifold.as_deref(),
        contact: job.contact.as_ref(),
        trajectory: job.trajectory.as_ref(),
        weights: job.weights,
        method: job.method,
        lock: job.lock,
    }
}

/// A library run writes into a folder: not a .bvh file name, not an existing file, and not a
/// content folder itself when the names would be the inputs' own.
fn check_library_output(args: &TransferArgs, out: &Path) -> Result<()> {
    if out.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) {
        anyhow::bail!("several clips are transferred, so -o names the folder the outputs go to, not a file ({})", out.display());
    }
    if out.is_file() {
        anyhow::bail!("-o {}: a file, not a folder for the outputs", out.display());
    }
    let same = |a: &Path, b: &Path| {
        a.canonicalize().ok().zip(b.canonicalize().ok()).is_some_and(|(a, b)| a == b)
    };
    if let Some(dir) = args.content.iter().find(|c| c.is_dir() && same(c, out)) {
        if args.name == "{content}" {
            anyhow::bail!("-o {} is the content folder {}: with --name {{content}} the outputs would replace the inputs", out.display(), dir.display());
        }
    }
    Ok(())
}

/// One content clip through the job into `out`; returns the model's data credit.
fn transfer_one<B: Backend>(
    be: &B,
    job: &Job,
    content: &PreparedClip,
    style: &PreparedClip,
    out: &Path,
) -> Result<String> {
    let (args, weights) = (job.args, job.weights);
    let model = choose_model(args.model.as_deref(), content, style)?;
    let started = std::time::Instant::now();
    let (models, _, meta) = bundle::load(be, &model, &content.clip, args.manifold.as_deref(), None)
        .with_context(|| format!("loading {}", model.display()))?;
    let src = Sources {
        content,
        style,
        contact: job.contact.as_ref(),
        trajectory: job.trajectory.as_ref(),
    };
    let clip = transfer::transfer(be, &models, &src, weights, job.method, job.lock)?;
    clip.to_bvh().write(out)?;
    println!(
        "{}: {} frames, style of {} ×{}, contact timing of {} ×{}, trajectory of {} ×{}{}; model {} (step {}); {:.2} s on {}",
        out.display(),
        clip.frames(),
        style.name,
        weights.style,
        job.contact.as_ref().unwrap_or(content).name,
        weights.contact,
        job.trajectory.as_ref().unwrap_or(content).name,
        weights.trajectory,
        weights.latent.describe(),
        model.display(),
        meta.step,
        started.elapsed().as_secs_f64(),
        be.device_name()
    );
    Ok(meta.data_credit)
}

pub fn run(target: &super::Target, args: TransferArgs) -> Result<()> {
    if target.cpu() {
        go(&CpuBackend::new(), &args)
    } else {
        go(&target.gpu()?, &args)
    }
}

#[derive(Args)]
pub struct ReconstructArgs {
    /// The clip to encode and decode.
    input: PathBuf,
    /// Output BVH, on the input's skeleton.
    output: PathBuf,
    /// A manifold checkpoint from `gpu-style train manifold`.
    #[arg(long, default_value = "models/manifold_bandai.safetensors")]
    model: PathBuf,
    #[arg(long)]
    map: Option<PathBuf>,
    /// How features become joint rotations: rotation, position or velocity.
    #[arg(long, default_value = "rotation")]
    reconstruction: String,
    /// For an input on another skeleton than the manifold's: a clip on the manifold's skeleton
    /// whose first frame is the pose to retarget from (default: the reference pose of the
    /// shipped Bandai generator, for a manifold on its skeleton). The output is retargeted
    /// back onto the input's skeleton.
    #[arg(long)]
    reference: Option<PathBuf>,
}

/// The pose a clip on another skeleton is retargeted onto a manifold's from: frame 0 of
/// `given`, else the shipped Bandai generator's reference pose; it must have `joints` joints.
fn manifold_reference(
    given: Option<&std::path::Path>,
    joints: usize,
) -> Result<gpu_style::motion::clip::Clip> {
    let reference = match given {
        Some(p) => read(p, None)?
            .clip
            .single_frame(0)
            .ok_or_else(|| anyhow::anyhow!("{}: no frames", p.display()))?,
        None => {
            let path = gpu_style::shipped::locate(std::path::Path::new(
                "models/transfer_bandai.safetensors",
            ));
            let meta = gpu_style::nn::checkpoint::read_meta(&path)?;
            let tc: gpu_style::models::bundle::TransferConfig = serde_json::from_value(meta.config)
                .with_context(|| format!("{}: bad config", path.display()))?;
            gpu_style::models::bundle::reference_pose(&tc, &path.display().to_string())?
                .ok_or_else(|| anyhow::anyhow!("{} has no reference pose", path.display()))?
        }
    };
    anyhow::ensure!(
        reference.skeleton.len() == joints,
        "the reference pose has {} joints and the manifold {}: give --reference, a clip on the manifold's skeleton",
        reference.skeleton.len(),
        joints
    );
    Ok(reference)
}

pub fn reconstruct(target: &super::Target, args: ReconstructArgs) -> Result<()> {
    let be = target.gpu_only("reconstruct")?;
    let method = parse_reconstruction(&args.reconstruction)?;
    gpu_style::fsio::check_target(&args.output)?;
    gpu_style::fsio::check_not_input(&args.output, &[&args.input])?;
    let clip = read(&args.input, args.map.as_deref())?;
    let model_path = gpu_style::shipped::locate(&args.model);
    let (model, norms, meta) = gpu_style::models::manifold::load(&be, &model_path)
        .with_context(|| format!("loading {}", model_path.display()))?;
    // a clip on another skeleton goes through the manifold on its own, and comes back
    let joints = model.config.features / gpu_style::motion::features::FEATURES_PER_JOINT;
    let on_model = if clip.features.joints == joints {
        None
    } else {
        let reference = manifold_reference(args.reference.as_deref(), joints)?;
        Some(transfer::PreparedClip::new(
            &format!("{} (retargeted)", clip.name),
            gpu_style::motion::retarget::retarget(&clip.clip, &reference),
        ))
    };
    let through = on_model.as_ref().unwrap_or(&clip);
    let f = gpu_style::reconstruct::reconstruct(&be, &model, &norms, &through.features)
        .with_context(|| format!("reconstructing {}", clip.name))?;
    let out = transfer::back_onto_content(&clip, transfer::decode_cm(through, &f, method));
    out.to_bvh().write(&args.output)?;
    println!(
        "{}: {} frames through {} (step {}), {:?}-based reconstruction",
        args.output.display(),
        out.frames(),
        model_path.display(),
        meta.step,
        method
    );
    Ok(())
}

fn parse_reconstruction(s: &str) -> Result<Reconstruction> {
    Ok(match s {
        "rotation" => Reconstruction::Rotation,
        "position" => Reconstruction::Position,
        "velocity" => Reconstruction::Velocity,
        other => {
            anyhow::bail!("unknown --reconstruction '{other}': rotation, position or velocity")
        }
    })
}
