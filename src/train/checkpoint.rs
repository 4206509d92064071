//! Checkpoints: one safetensors file with the weights (named as the layers name them), the AdamW
//! moments ("adamw.m.<param>", "adamw.v.<param>"), and JSON metadata: what model and config,
//! normalisation statistics, dataset and split, step, code revision and data credit. Written
//! atomically, so an interrupted write never replaces the last good checkpoint.
use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::backend::{Backend, TensorMeta};
use crate::error::{Error, Result};
use crate::motion::windows::NormStats;
use crate::nn::weights::{self, HostTensor};
use crate::nn::ParamSet;
use crate::optim::AdamW;

pub const CODE_REVISION: &str = env!("GPU_STYLE_GIT_REV");
const META_KEY: &str = "gpu_style";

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

pub fn save<B: Backend>(be: &B, model: &impl ParamSet<B>, opt: Option<&AdamW<B>>, meta: &CheckpointMeta, path: &Path) -> Result<()> {
    let mut extra = Vec::new();
    if let Some(opt) = opt {
        for (p, (m, v)) in model.params().iter().zip(opt.moments()) {
            extra.push(HostTensor { name: format!("adamw.m.{}", p.name), shape: m.shape().to_vec(), data: be.to_vec(m)? });
            extra.push(HostTensor { name: format!("adamw.v.{}", p.name), shape: v.shape().to_vec(), data: be.to_vec(v)? });
        }
    }
    let json = serde_json::to_string(meta).map_err(|e| Error::Invalid(e.to_string()))?;
    weights::save(be, model, &extra, HashMap::from([(META_KEY.to_string(), json)]), path)
}

/// Changes a checkpoint's metadata in place (atomically), keeping its tensors.
pub fn update_meta(path: &Path, change: impl FnOnce(&mut CheckpointMeta) -> Result<()>) -> Result<()> {
    let mut meta = read_meta(path)?;
    change(&mut meta)?;
    let json = serde_json::to_string(&meta).map_err(|e| Error::Invalid(e.to_string()))?;
    weights::rewrite_metadata(path, HashMap::from([(META_KEY.to_string(), json)]))
}

pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    let buf = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let (_, st) = safetensors::SafeTensors::read_metadata(&buf).map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    let json = st
        .metadata()
        .as_ref()
        .and_then(|m| m.get(META_KEY))
        .ok_or_else(|| Error::Invalid(format!("{}: not a gpu-style checkpoint (no '{META_KEY}' metadata)", path.display())))?;
    serde_json::from_str(json).map_err(|e| Error::Invalid(format!("{}: bad checkpoint metadata ({e})", path.display())))
}

/// Loads weights and, when `opt` is given, the AdamW moments and step.
pub fn load<B: Backend>(be: &B, model: &impl ParamSet<B>, opt: Option<&mut AdamW<B>>, path: &Path) -> Result<CheckpointMeta> {
    let meta = read_meta(path)?;
    weights::load(be, model, path)?;
    if let Some(opt) = opt {
        let buf = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let mut moments = Vec::new();
        for p in model.params() {
            let m = weights::read_tensor(&buf, &format!("adamw.m.{}", p.name), path)?;
            let v = weights::read_tensor(&buf, &format!("adamw.v.{}", p.name), path)?;
            moments.push((m.data, v.data));
        }
        opt.load_moments(be, &moments, meta.step)?;
    }
    Ok(meta)
}
