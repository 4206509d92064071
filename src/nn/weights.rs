//! Weights in safetensors files, named as the layers name their params. Files are written
//! atomically (a temporary file, then a rename), so a crash never leaves half a file behind.
use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{SafeTensors, TensorView};
use safetensors::Dtype;

use super::{Param, ParamSet};
use crate::backend::{Backend, TensorMeta};
use crate::error::{Error, Result};

/// A host-side named tensor, for data saved next to the weights (inputs, statistics).
pub struct HostTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A fingerprint of a model's weights: FNV-1a over every param's name, shape and f32 bytes, as
/// 16 hex digits. A checkpoint that trained through frozen networks records theirs, so that
/// loading it through different ones (a retrained manifold under the same path) is caught.
pub fn fingerprint<B: Backend>(be: &B, model: &impl ParamSet<B>) -> Result<String> {
    let mut bytes = Vec::new();
    for p in model.params() {
        bytes.extend_from_slice(p.name.as_bytes());
        for &d in p.value.shape() {
            bytes.extend_from_slice(&(d as u64).to_le_bytes());
        }
        bytes.extend_from_slice(bytemuck::cast_slice(&be.to_vec(&p.value)?));
    }
    Ok(format!("{:016x}", crate::motion::dataset::fnv1a(&bytes)))
}

/// Writes every param of `model`, then `extra`, with string metadata.
pub fn save<B: Backend>(
    be: &B,
    model: &impl ParamSet<B>,
    extra: &[HostTensor],
    metadata: HashMap<String, String>,
    path: &Path,
) -> Result<()> {
    let mut host: Vec<HostTensor> = Vec::new();
    for p in model.params() {
        host.push(HostTensor {
            name: p.name.clone(),
            shape: p.value.shape().to_vec(),
            data: be.to_vec(&p.value)?,
        });
    }
    save_host(host.iter().chain(extra), metadata, path)
}

/// Writes host tensors with string metadata.
pub fn save_host<'a>(
    tensors: impl IntoIterator<Item = &'a HostTensor>,
    metadata: HashMap<String, String>,
    path: &Path,
) -> Result<()> {
    let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = tensors
        .into_iter()
        .map(|t| {
            (t.name.clone(), bytemuck::cast_slice::<f32, u8>(&t.data).to_vec(), t.shape.clone())
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(n, b, s)| TensorView::new(Dtype::F32, s.clone(), b).map(|v| (n.clone(), v)))
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| Error::Invalid(format!("building {}: {e}", path.display())))?;
    let buf = safetensors::serialize(views, &Some(metadata))
        .map_err(|e| Error::Invalid(format!("serialising {}: {e}", path.display())))?;
    write_atomic(path, &buf)
}

/// Replaces a file's metadata, keeping every tensor as it is.
pub fn rewrite_metadata(path: &Path, metadata: HashMap<String, String>) -> Result<()> {
    let buf = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let st = SafeTensors::deserialize(&buf)
        .map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    let out = safetensors::serialize(st.tensors(), &Some(metadata))
        .map_err(|e| Error::Invalid(format!("serialising {}: {e}", path.display())))?;
    write_atomic(path, &out)
}

use crate::fsio::write_atomic;

/// Every tensor of a safetensors file's bytes (read from `path`), which must all be f32, by name.
pub fn read_all(buf: &[u8], path: &Path) -> Result<Vec<HostTensor>> {
    let st = SafeTensors::deserialize(buf)
        .map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    let mut names: Vec<String> = st.names().into_iter().cloned().collect();
    names.sort();
    names.iter().map(|n| tensor_of(&st, n, path)).collect()
}

/// Reads one f32 tensor by name from safetensors bytes.
pub fn read_tensor(buf: &[u8], name: &str, path: &Path) -> Result<HostTensor> {
    let st = SafeTensors::deserialize(buf)
        .map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    tensor_of(&st, name, path)
}

/// One f32 tensor by name from a parsed file.
fn tensor_of(st: &SafeTensors, name: &str, path: &Path) -> Result<HostTensor> {
    let v = st
        .tensor(name)
        .map_err(|_| Error::Invalid(format!("{}: no tensor named '{name}'", path.display())))?;
    if v.dtype() != Dtype::F32 {
        return Err(Error::Invalid(format!(
            "{}: tensor '{name}' is {:?}, expected F32",
            path.display(),
            v.dtype()
        )));
    }
    let data =
        v.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Ok(HostTensor { name: name.into(), shape: v.shape().to_vec(), data })
}

/// Loads every param of `model` from `path`, checking names and shapes.
pub fn load<B: Backend>(be: &B, model: &impl ParamSet<B>, path: &Path) -> Result<()> {
    let buf = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    for p in model.params() {
        let t = read_tensor(&buf, &p.name, path)?;
        check_shape(p, &t, path)?;
        if let Some(i) = t.data.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite(format!(
                "{}: tensor '{}' holds {} at index {i}; the file is damaged or from a diverged run",
                path.display(),
                p.name,
                t.data[i]
            )));
        }
        be.write(&p.value, &t.data)?;
    }
    Ok(())
}

fn check_shape<B: Backend>(p: &Param<B>, t: &HostTensor, path: &Path) -> Result<()> {
    if t.shape != p.value.shape() {
        return Err(Error::Invalid(format!(
            "{}: '{}' has shape {:?}, the model expects {:?}",
            path.display(),
            p.name,
            t.shape,
            p.value.shape()
        )));
    }
    Ok(())
}
