//! Checkpoints as training writes them: the weights and metadata of `nn::checkpoint`, plus the
//! AdamW moments ("adamw.m.<param>", "adamw.v.<param>") so that a run resumes where it stopped.
//! Written atomically, so an interrupted write never replaces the last good checkpoint.
use std::collections::HashMap;
use std::path::Path;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::nn::checkpoint::{meta_of, CheckpointMeta, META_KEY};
use crate::nn::weights::{self, HostTensor};
use crate::nn::ParamSet;
use crate::optim::AdamW;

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
        for (p, (m, v)) in model.params().iter().zip(opt.moments_host(be)?) {
            extra.push(HostTensor {
                name: format!("adamw.m.{}", p.name),
                shape: p.shape().to_vec(),
                data: m,
            });
            extra.push(HostTensor {
                name: format!("adamw.v.{}", p.name),
                shape: p.shape().to_vec(),
                data: v,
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

/// Loads weights and, when `opt` is given, the AdamW moments and step.
pub fn load<B: Backend>(
    be: &B,
    model: &impl ParamSet<B>,
    opt: Option<&mut AdamW<B>>,
    path: &Path,
) -> Result<CheckpointMeta> {
    let meta = crate::nn::checkpoint::load_weights(be, model, path)?;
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
