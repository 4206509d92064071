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

pub fn save<B: Backend>(
    be: &B,
    model: &impl ParamSet<B>,
    opt: Option<&AdamW<B>>,
    meta: &CheckpointMeta,
    path: &Path,
) -> Result<()> {
    // a model with a non-finite weight is never written: the file at `path` (the last good
    // checkpoint, when there is one) stays as it was
    for p in model.params() {
        let w = be.to_vec(&p.value)?;
        if let Some(i) = w.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite(format!(
                "not saving {}: weight {}[{i}] is {} (training diverged; lower --lr)",
                path.display(),
                p.name,
                w[i]
            )));
        }
    }
    let mut extra = Vec::new();
    if let Some(opt) = opt {
        for (p, (m, v)) in model.params().iter().zip(opt.moments()) {
            extra.push(HostTensor {
                name: format!("adamw.m.{}", p.name),
                shape: m.shape().to_vec(),
                data: be.to_vec(m)?,
            });
            extra.push(HostTensor {
                name: format!("adamw.v.{}", p.name),
                shape: v.shape().to_vec(),
                data: be.to_vec(v)?,
            });
        }
    }
    for t in &extra {
        if let Some(i) = t.data.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite(format!(
                "not saving {}: AdamW moment {}[{i}] is {} (training diverged; lower --lr)",
                path.display(),
                t.name,
                t.data[i]
            )));
        }
    }
    let json = serde_json::to_string(meta).map_err(|e| Error::Invalid(e.to_string()))?;
    weights::save(be, model, &extra, HashMap::from([(META_KEY.to_string(), json)]), path)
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
fn meta_of(buf: &[u8], path: &Path) -> Result<CheckpointMeta> {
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

/// Loads weights and, when `opt` is given, the AdamW moments and step.
pub fn load<B: Backend>(
    be: &B,
    model: &impl ParamSet<B>,
    opt: Option<&mut AdamW<B>>,
    path: &Path,
) -> Result<CheckpointMeta> {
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

/// Averages checkpoints of one model, weight by weight (and AdamW moment by moment, so the
/// average can be resumed): Polyak averaging over checkpoints of one run, or a "soup" of
/// fine-tunes from one base, which is steadier than any one of them. The checkpoints must
/// hold the same tensors and the same config apart from the loss weights (for a generator the
/// config includes the frozen networks' fingerprints). The output keeps the metadata of the latest (highest step), with
/// the inputs named in its metrics.
pub fn average(paths: &[std::path::PathBuf], out: &Path) -> Result<CheckpointMeta> {
    let first = paths.first().ok_or_else(|| Error::Invalid("no checkpoints to average".into()))?;
    // each file read once: its metadata and its tensors come from the same bytes
    let files = paths
        .iter()
        .map(|p| std::fs::read(p).map_err(|e| Error::io(p, e)))
        .collect::<Result<Vec<_>>>()?;
    let metas =
        paths.iter().zip(&files).map(|(p, buf)| meta_of(buf, p)).collect::<Result<Vec<_>>>()?;
    // what the model is, not how it was trained: loss weights may differ between fine-tunes
    let model_config = |m: &CheckpointMeta| {
        let mut c = m.config.clone();
        if let Some(o) = c.as_object_mut() {
            o.remove("weights");
        }
        c
    };
    let mut sum = weights::read_all(&files[0], first)?;
    for ((p, meta), buf) in paths.iter().zip(&metas).zip(&files).skip(1) {
        if model_config(meta) != model_config(&metas[0]) {
            return Err(Error::Invalid(format!("{} and {}: different model configs (or frozen networks); only checkpoints of one model average", first.display(), p.display())));
        }
        let tensors = weights::read_all(buf, p)?;
        let names = |ts: &[HostTensor]| {
            ts.iter().map(|t| (t.name.clone(), t.shape.clone())).collect::<Vec<_>>()
        };
        if names(&tensors) != names(&sum) {
            return Err(Error::Invalid(format!(
                "{} and {}: different tensors (names or shapes)",
                first.display(),
                p.display()
            )));
        }
        for (a, b) in sum.iter_mut().zip(&tensors) {
            a.data.iter_mut().zip(&b.data).for_each(|(x, y)| *x += y);
        }
    }
    let k = paths.len() as f32;
    for t in &mut sum {
        t.data.iter_mut().for_each(|x| *x /= k);
    }
    let latest = metas.iter().enumerate().max_by_key(|(_, m)| m.step).map(|(i, _)| i).unwrap_or(0);
    let mut meta = metas[latest].clone();
    meta.metrics = serde_json::json!({ "averaged_from": paths.iter().zip(&metas).map(|(p, m)| serde_json::json!({"path": p.display().to_string(), "step": m.step})).collect::<Vec<_>>() });
    let json = serde_json::to_string(&meta).map_err(|e| Error::Invalid(e.to_string()))?;
    weights::save_host(&sum, HashMap::from([(META_KEY.to_string(), json)]), out)?;
    Ok(meta)
}
