//! The shipped networks as inference holds them: a style-transfer generator with the frozen
//! manifold and contact function f_δ it runs through, their normalisation and the reference pose
//! that clips on other skeletons are retargeted from. `transfer`, `reconstruct` and `eval`
//! load models here; training (`train::transfer`) builds on it and never the reverse.
use std::path::{Path, PathBuf};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::models::generator::{Generator, GeneratorConfig};
use crate::models::manifold::Manifold;
use crate::models::ContactNet;
use crate::motion::clip::Clip;
use crate::motion::skeleton::Role;
use crate::motion::windows::NormStats;
use crate::nn::checkpoint::CheckpointMeta;
use crate::nn::weights;
use crate::nn::ParamSet;

/// A trained generator with the frozen networks it runs through: what `transfer` and `eval`
/// load, and what training wraps (`train::transfer::TrainingModels`).
pub struct TransferModels<B: Backend> {
    pub generator: Generator<B>,
    pub manifold: Manifold<B>,
    pub contact_net: ContactNet<B>,
    /// (motion, hip) normalisation of the manifold, which the generator's inputs and outputs use
    pub norms: (NormStats, NormStats),
    /// f_δ's input normalisation
    pub contact_norm: NormStats,
    /// index of the hips joint, whose features are zeroed in the encoders' inputs
    pub hips: usize,
    /// the skeleton the networks were trained on
    pub skeleton: crate::motion::skeleton::Skeleton,
    /// a pose on the model's skeleton (cm, floor at 0) that clips on other skeletons are
    /// retargeted from; None for checkpoints without one
    pub reference: Option<Clip>,
}

impl<B: Backend> TransferModels<B> {
    /// The networks, with the hips joint of their skeleton. `norms`: the manifold's (motion,
    /// hip) and f_δ's input normalisation.
    pub fn assemble(
        skeleton: &crate::motion::skeleton::Skeleton,
        generator: Generator<B>,
        manifold: Manifold<B>,
        contact_net: ContactNet<B>,
        norms: ((NormStats, NormStats), NormStats),
        reference: Option<Clip>,
    ) -> Result<Self> {
        let (norms, contact_norm) = norms;
        if !contact_net.config.reads_raw_hip() {
            return Err(Error::Invalid(format!(
                "the generator feeds f_δ the hip signal on the device, in cm per frame; this contact net reads {:?} in {:?} (train one for the generator with --input hip --hip-units cm)",
                contact_net.config.input, contact_net.config.hip_units
            )));
        }
        // only ever read here: inference and the generator's training backpropagate through
        // them for the input gradients alone
        manifold.freeze(true);
        contact_net.freeze(true);
        Ok(TransferModels {
            generator,
            manifold,
            contact_net,
            norms,
            contact_norm,
            hips: skeleton.role(Role::Hips),
            skeleton: skeleton.clone(),
            reference,
        })
    }

    /// The frozen networks loaded from their checkpoints, and a new generator of `config` on
    /// `template`'s skeleton (initialised from `seed`), checked to fit each other.
    pub fn build(
        be: &B,
        template: &Clip,
        config: &GeneratorConfig,
        manifold_path: &Path,
        contact_path: &Path,
        seed: u64,
    ) -> Result<Self> {
        let (manifold, norms, _) = crate::models::manifold::load(be, manifold_path)?;
        let (contact_net, contact_norm, _) = crate::models::contact_net::load(be, contact_path)?;
        let mc = &manifold.config;
        let [zt, zd] = mc.latent_shape();
        let generator_z = if config.frame_level {
            [config.frames, config.latent_dim]
        } else {
            [config.latent_tokens, config.latent_dim]
        };
        if mc.features != config.features()
            || mc.frames != config.frames
            || [zt, zd] != generator_z
            || mc.frame_level != config.frame_level
        {
            return Err(Error::Invalid(format!(
                "{}: the manifold ({} features, {} frames, z {zt}×{zd}) does not fit the generator ({} features, {} frames, z {}×{})",
                manifold_path.display(),
                mc.features,
                mc.frames,
                config.features(),
                config.frames,
                generator_z[0],
                generator_z[1]
            )));
        }
        let generator = Generator::new(be, &template.skeleton, config.clone(), seed)?;
        TransferModels::assemble(
            &template.skeleton,
            generator,
            manifold,
            contact_net,
            (norms, contact_norm),
            template.single_frame(0),
        )
    }
}

/// What the generator's checkpoint records beside its config, so that inference can refuse
/// weights meant for another skeleton or feature layout.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TransferConfig {
    pub generator: GeneratorConfig,
    /// the joint names of the skeleton the generator was trained on, in order
    pub joint_names: Vec<String>,
    /// the manifold checkpoint it decodes through
    pub manifold: String,
    /// the f_δ checkpoint of its contact loss
    pub contact_net: String,
    /// One frame on the model's skeleton (cm, floor at 0) as BVH text: the reference pose that
    /// clips on other skeletons are retargeted from (`motion::retarget`). Checkpoints from
    /// before retargeting have none; `gpu-style set-reference` adds one.
    #[serde(default)]
    pub reference_pose: Option<String>,
    /// [`weights::fingerprint`]s of the manifold and f_δ it was trained through, written at
    /// every save; checkpoints from before them have none and are not checked.
    #[serde(default)]
    pub frozen_fingerprints: Option<FrozenFingerprints>,
    /// What else the training run recorded (its loss weights, `train::transfer::LossWeights`),
    /// kept as written, so that a changed config is written back whole.
    #[serde(flatten)]
    pub training: serde_json::Map<String, serde_json::Value>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrozenFingerprints {
    pub manifold: String,
    pub contact_net: String,
}

impl FrozenFingerprints {
    pub fn of<B: Backend>(be: &B, models: &TransferModels<B>) -> Result<Self> {
        Ok(FrozenFingerprints {
            manifold: weights::fingerprint(be, &models.manifold)?,
            contact_net: weights::fingerprint(be, &models.contact_net)?,
        })
    }
}

/// Frame `frame` of a clip as one-frame BVH text, for [`TransferConfig::reference_pose`].
pub fn reference_pose_text(clip: &Clip, frame: usize) -> Result<String> {
    let one = clip.single_frame(frame).ok_or_else(|| {
        Error::Invalid(format!("frame {frame} of a {}-frame clip", clip.frames()))
    })?;
    Ok(one.to_bvh().to_text())
}

/// The reference pose of a config, parsed.
pub fn reference_pose(tc: &TransferConfig, source: &str) -> Result<Option<Clip>> {
    let Some(text) = &tc.reference_pose else { return Ok(None) };
    let bvh = crate::motion::bvh::Bvh::parse(source, text)?;
    let clip = Clip::from_bvh(&bvh, None, source)?;
    if clip.skeleton.names != tc.joint_names {
        return Err(Error::Invalid(format!(
            "{source}: the reference pose is on another skeleton than the model's"
        )));
    }
    Ok(Some(clip))
}

/// Loads a trained generator with its frozen networks (paths from its metadata, unless given).
/// `clip` is a clip to be stylised: on the model's skeleton, or on any skeleton when the
/// checkpoint has a reference pose to retarget it from (the caller retargets: `transfer`).
/// A generator checkpoint with the frozen networks it names (or `manifold` and `contact_net`
/// where given), for clips on `clip`'s skeleton: the model's own, or another that the
/// checkpoint's reference pose retargets from. The frozen networks must be those the generator
/// was trained through, where the checkpoint recorded their fingerprints.
pub fn load<B: Backend>(
    be: &B,
    path: &Path,
    clip: &Clip,
    manifold: Option<&Path>,
    contact_net: Option<&Path>,
) -> Result<(TransferModels<B>, TransferConfig, CheckpointMeta)> {
    let meta = crate::nn::checkpoint::read_meta(path)?;
    if meta.model != "transfer" {
        return Err(Error::Invalid(format!(
            "{}: a {} checkpoint, not a style-transfer generator",
            path.display(),
            meta.model
        )));
    }
    let tc: TransferConfig = serde_json::from_value(meta.config.clone())
        .map_err(|e| Error::Invalid(format!("{}: bad config ({e})", path.display())))?;
    let reference = reference_pose(&tc, &format!("{} (reference pose)", path.display()))?;
    let template = if tc.joint_names == clip.skeleton.names {
        clip
    } else if let Some(r) = &reference {
        r
    } else {
        return Err(Error::Invalid(format!(
            "{}: trained for a {}-joint skeleton ({}…), the clip's skeleton has {} joints ({}…): weights for another skeleton, and the checkpoint has no reference pose to retarget from (add one with `gpu-style set-reference`)",
            path.display(),
            tc.joint_names.len(),
            tc.joint_names.iter().take(3).cloned().collect::<Vec<_>>().join(", "),
            clip.skeleton.len(),
            clip.skeleton.names.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
        )));
    };
    // the frozen networks as recorded, or, when moved, beside the generator under the same name,
    // or under the project root (run from another folder)
    let resolve = |recorded: &str| {
        let p = PathBuf::from(recorded);
        match (p.exists(), p.file_name(), path.parent()) {
            (false, Some(name), Some(dir)) if dir.join(name).exists() => dir.join(name),
            _ => crate::shipped::locate(&p),
        }
    };
    let manifold = manifold.map(Path::to_path_buf).unwrap_or_else(|| resolve(&tc.manifold));
    let contact = contact_net.map(Path::to_path_buf).unwrap_or_else(|| resolve(&tc.contact_net));
    let mut models = TransferModels::build(be, template, &tc.generator, &manifold, &contact, 0)?;
    if let Some(recorded) = &tc.frozen_fingerprints {
        let now = FrozenFingerprints::of(be, &models)?;
        for (what, file, was, is) in [
            ("manifold", &manifold, &recorded.manifold, &now.manifold),
            ("contact function f_δ", &contact, &recorded.contact_net, &now.contact_net),
        ] {
            if was != is {
                return Err(Error::Invalid(format!(
                    "{}: the generator was trained through a {what} with weights {was}, but {} holds other weights ({is}): it was retrained or replaced since. Pass the {what} the generator was trained through, or fine-tune the generator through this one (`gpu-style train transfer --resume`)",
                    path.display(),
                    file.display()
                )));
            }
        }
    }
    models.reference = reference;
    crate::nn::checkpoint::load_weights(be, &models.generator, path)?;
    Ok((models, tc, meta))
}
