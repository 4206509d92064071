//! `gpu-style retarget` (a clip onto another skeleton) and `gpu-style set-reference` (the pose a
//! generator retargets clips from other skeletons from).
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use gpu_style::models::bundle::{reference_pose_text, TransferConfig};
use gpu_style::motion::retarget;

use super::transfer::read;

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
    /// Write at this frame rate instead of the input's (the duration is kept).
    #[arg(long)]
    fps: Option<f64>,
}

pub fn retarget(args: RetargetArgs) -> Result<()> {
    let source = read(&args.input, args.map.as_deref())?;
    let onto = read(&args.onto, args.onto_map.as_deref())?;
    let reference = onto.clip.single_frame(args.frame).ok_or_else(|| {
        anyhow::anyhow!(
            "{}: --frame {}, but the clip has {} frames at 30 fps",
            args.onto.display(),
            args.frame,
            onto.clip.frames()
        )
    })?;
    let mut out = retarget::retarget(&source.clip, &reference);
    // back to --onto's floor and units, as it was read, at the input's frame rate and length
    out.to_file_units(onto.floor, onto.units_to_cm);
    let out = match args.fps {
        Some(fps) => {
            anyhow::ensure!(
                fps.is_finite() && (1.0..=1000.0).contains(&fps),
                "--fps {fps}: give a frame rate from 1 to 1000"
            );
            let frames = (source.file_frames as f64 * fps / source.file_fps).round() as usize;
            out.resample_to_file(fps, frames)
        }
        None => out.resample_to_file(source.file_fps, source.file_frames),
    };
    out.to_bvh().write(&args.out)?;
    println!(
        "{}: {} frames of {} on the skeleton of {} ({} joints)",
        args.out.display(),
        out.frames(),
        args.input.display(),
        args.onto.display(),
        out.skeleton.len()
    );
    Ok(())
}

#[derive(Args)]
pub struct SetReferenceArgs {
    /// A generator checkpoint from `gpu-style train transfer`.
    model: PathBuf,
    /// A clip on the model's skeleton; its frame --frame becomes the reference pose. Without
    /// it, --data gives the pose that `train transfer` picks: the training frame standing on
    /// both feet whose joint rotations lie nearest the set's mean.
    clip: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    frame: usize,
    #[command(flatten)]
    data: super::data::DataArgs,
}

pub fn set_reference(args: SetReferenceArgs) -> Result<()> {
    let (clip, frame, from) = match &args.clip {
        Some(path) => (
            read(path, None)?.clip,
            args.frame,
            format!("frame {} of {}", args.frame, path.display()),
        ),
        None => {
            anyhow::ensure!(
                args.data.data.is_some(),
                "give a clip on the model's skeleton, or --data: the training folder to pick a standing frame from"
            );
            let set = args.data.manifold_set(0)?;
            let source = set.source;
            let pose = gpu_style::motion::retarget::neutral_pose(&set.train, &set.template)
                .ok_or_else(|| anyhow::anyhow!("{source}: no training frames"))?;
            (pose, 0, format!("the most typical standing frame of {source}'s training split"))
        }
    };
    gpu_style::nn::checkpoint::update_meta(&args.model, |meta| {
        let mut tc: TransferConfig = serde_json::from_value(meta.config.clone()).map_err(|e| {
            gpu_style::error::Error::Invalid(format!(
                "{}: not a generator checkpoint ({e})",
                args.model.display()
            ))
        })?;
        if tc.joint_names != clip.skeleton.names {
            return Err(gpu_style::error::Error::Invalid(format!(
                "{from} is not on the model's skeleton ({} joints, the model {})",
                clip.skeleton.len(),
                tc.joint_names.len()
            )));
        }
        tc.reference_pose = Some(reference_pose_text(&clip, frame)?);
        meta.config = serde_json::to_value(&tc)
            .map_err(|e| gpu_style::error::Error::Invalid(e.to_string()))?;
        Ok(())
    })
    .with_context(|| format!("setting the reference pose of {}", args.model.display()))?;
    println!("{}: reference pose set from {from}", args.model.display());
    Ok(())
}
