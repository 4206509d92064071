//! `gpu-style retarget` (a clip onto another skeleton) and `gpu-style set-reference` (the pose a
//! generator retargets clips from other skeletons from).
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::features::prepare;
use gpu_style::motion::retarget::retarget_planted;
use gpu_style::motion::skeleton::read_mapping;
use gpu_style::train::checkpoint;
use gpu_style::train::transfer::{reference_pose_text, TransferConfig};

#[derive(Args)]
pub struct RetargetArgs {
    /// The clip whose motion is moved.
    input: PathBuf,
    /// A clip on the skeleton to move it onto; its frame --frame is the reference pose.
    #[arg(long)]
    onto: PathBuf,
    /// Which frame of --onto is the reference pose (its twist conventions are kept).
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Output BVH, on --onto's skeleton, channel layout and units, at the input's frame rate.
    #[arg(short, long, default_value = "retargeted.bvh")]
    out: PathBuf,
    /// Role mapping file for the input's skeleton, where detection cannot map it.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Role mapping file for --onto's skeleton.
    #[arg(long)]
    onto_map: Option<PathBuf>,
}

/// The clip as the pipeline reads it (cm, 30 fps, floor at 0), its units, floor, and the file's
/// frame rate and frame count.
fn read(path: &Path, map: Option<&Path>) -> Result<(Clip, f64, f64, (f64, usize))> {
    let mapping = map.map(read_mapping).transpose()?;
    let clip = Clip::read(path, mapping.as_ref())?;
    let file_rate = (clip.fps, clip.frames());
    let (clip, _, units, floor) = prepare(clip);
    Ok((clip, units.scale, floor, file_rate))
}

pub fn retarget(args: RetargetArgs) -> Result<()> {
    let (source, _, _, (source_fps, source_frames)) = read(&args.input, args.map.as_deref())?;
    let (onto, units_to_cm, floor, _) = read(&args.onto, args.onto_map.as_deref())?;
    let reference = onto.single_frame(args.frame).ok_or_else(|| anyhow::anyhow!("{}: --frame {}, but the clip has {} frames at 30 fps", args.onto.display(), args.frame, onto.frames()))?;
    let mut out = retarget_planted(&source, &reference);
    // back to --onto's floor and units, as it was read
    out.to_file_units(floor, units_to_cm);
    let out = out.resample_to_file(source_fps, source_frames);
    out.to_bvh().write(&args.out)?;
    println!("{}: {} frames of {} on the skeleton of {} ({} joints)", args.out.display(), out.frames(), args.input.display(), args.onto.display(), out.skeleton.len());
    Ok(())
}

#[derive(Args)]
pub struct SetReferenceArgs {
    /// A generator checkpoint from `gpu-style train transfer`.
    model: PathBuf,
    /// A clip on the model's skeleton; its frame --frame becomes the reference pose.
    clip: PathBuf,
    #[arg(long, default_value_t = 0)]
    frame: usize,
}

pub fn set_reference(args: SetReferenceArgs) -> Result<()> {
    let (clip, _, _, _) = read(&args.clip, None)?;
    checkpoint::update_meta(&args.model, |meta| {
        let mut tc: TransferConfig = serde_json::from_value(meta.config.clone()).map_err(|e| gpu_style::error::Error::Invalid(format!("{}: not a generator checkpoint ({e})", args.model.display())))?;
        if tc.joint_names != clip.skeleton.names {
            return Err(gpu_style::error::Error::Invalid(format!("{} is not on the model's skeleton ({} joints, the model {})", args.clip.display(), clip.skeleton.len(), tc.joint_names.len())));
        }
        tc.reference_pose = Some(reference_pose_text(&clip, args.frame)?);
        meta.config = serde_json::to_value(&tc).map_err(|e| gpu_style::error::Error::Invalid(e.to_string()))?;
        Ok(())
    })
    .with_context(|| format!("setting the reference pose of {}", args.model.display()))?;
    println!("{}: reference pose set from frame {} of {}", args.model.display(), args.frame, args.clip.display());
    Ok(())
}
