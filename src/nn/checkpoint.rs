//! Checkpoint files as inference reads them: one safetensors file with the weights (named as
//! the layers name them) and JSON metadata: what model and config, normalisation statistics,
//! dataset and split, step, code revision and data credit. Training writes them
//! (`train::checkpoint`, which adds the AdamW moments); everything that runs a model reads them
//! here.
use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::motion::windows::NormStats;
use crate::nn::weights;
use crate::nn::ParamSet;

pub const CODE_REVISION: &str = env!("GPU_STYLE_GIT_REV");
/// The safetensors metadata key that holds a checkpoint's JSON metadata.
pub(crate) const META_KEY: &str = "gpu_style";

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// e.g. "contact_net"
    pub model: String,
    pub config: serde_json::Value,
    /// Normalisation of the model's input.
    pub input_norm: NormStats,
    /// Normalisation of the model's output, where it differs (the manifold's motion features).
    #[serde(default)]
    pub output_norm: Option<NormStats>,
    pub step: u64,
    pub epoch: usize,
    pub dataset: String,
    pub split: String,
    pub code_revision: String,
    /// Credit and licence of the training data.
    pub data_credit: String,
    /// The last evaluation, if any.
    pub metrics: serde_json::Value,
}

/// Changes a checkpoint's metadata in place (atomically), keeping its tensors.
pub fn update_meta(
    path: &Path,
    change: impl FnOnce(&mut CheckpointMeta) -> Result<()>,
) -> Result<()> {
    let mut meta = read_meta(path)?;
    change(&mut meta)?;
    let json = serde_json::to_string(&meta).map_err(|e| Error::Invalid(e.to_string()))?;
    weights::rewrite_metadata(path, HashMap::from([(META_KEY.to_string(), json)]))
}

pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    meta_of(&std::fs::read(path).map_err(|e| Error::io(path, e))?, path)
}

/// The metadata of a checkpoint's bytes, read from `path`.
pub(crate) fn meta_of(buf: &[u8], path: &Path) -> Result<CheckpointMeta> {
    let (_, st) = safetensors::SafeTensors::read_metadata(buf)
        .map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    let json = st.metadata().as_ref().and_then(|m| m.get(META_KEY)).ok_or_else(|| {
        Error::Invalid(format!(
            "{}: not a gpu-style checkpoint (no '{META_KEY}' metadata)",
            path.display()
        ))
    })?;
    serde_json::from_str(json)
        .map_err(|e| Error::Invalid(format!("{}: bad checkpoint metadata ({e})", path.display())))
}

/// Loads a checkpoint's weights into `model` and returns its metadata.
pub fn load_weights<B: Backend>(
    be: &B,
    model: &impl ParamSet<B>,
    path: &Path,
) -> Result<CheckpointMeta> {
    let meta = read_meta(path)?;
    weights::load(be, model, path)?;
    Ok(meta)
}
