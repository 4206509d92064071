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

/// How tensors are stored on disk. Loading reads either, always into f32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StoredDtype {
    F32,
    /// IEEE half precision: half the bytes, about 3 significant digits; values must stay within
    /// ±65504.
    F16,
}

/// Writes host tensors with string metadata, as f32.
pub fn save_host<'a>(
    tensors: impl IntoIterator<Item = &'a HostTensor>,
    metadata: HashMap<String, String>,
    path: &Path,
) -> Result<()> {
    save_host_as(tensors, metadata, path, StoredDtype::F32)
}

/// Writes host tensors with string metadata in `dtype`; refuses an f16 file where a value does
/// not fit (it would be stored as infinity).
pub fn save_host_as<'a>(
    tensors: impl IntoIterator<Item = &'a HostTensor>,
    metadata: HashMap<String, String>,
    path: &Path,
    dtype: StoredDtype,
) -> Result<()> {
    let mut bytes: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::new();
    for t in tensors {
        let raw = match dtype {
            StoredDtype::F32 => bytemuck::cast_slice::<f32, u8>(&t.data).to_vec(),
            StoredDtype::F16 => {
                if let Some(i) =
                    t.data.iter().position(|x| x.is_finite() && x.abs() > half::f16::MAX.to_f32())
                {
                    return Err(Error::Invalid(format!(
                        "{}: tensor '{}' holds {} at index {i}, beyond f16's ±65504; keep this model in f32",
                        path.display(),
                        t.name,
                        t.data[i]
                    )));
                }
                t.data.iter().flat_map(|x| half::f16::from_f32(*x).to_le_bytes()).collect()
            }
        };
        bytes.push((t.name.clone(), raw, t.shape.clone()));
    }
    let st_dtype = match dtype {
        StoredDtype::F32 => Dtype::F32,
        StoredDtype::F16 => Dtype::F16,
    };
    let views = bytes
        .iter()
        .map(|(n, b, s)| TensorView::new(st_dtype, s.clone(), b).map(|v| (n.clone(), v)))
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

/// Every tensor of a safetensors file's bytes (read from `path`), f32, f16 or bf16, by name.
pub fn read_all(buf: &[u8], path: &Path) -> Result<Vec<HostTensor>> {
    let st = SafeTensors::deserialize(buf)
        .map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    let mut names: Vec<String> = st.names().into_iter().cloned().collect();
    names.sort();
    names.iter().map(|n| tensor_of(&st, n, path)).collect()
}

/// Reads one tensor by name from safetensors bytes (f32, f16 or bf16), as f32.
pub fn read_tensor(buf: &[u8], name: &str, path: &Path) -> Result<HostTensor> {
    let st = SafeTensors::deserialize(buf)
        .map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    tensor_of(&st, name, path)
}

/// One tensor by name from a parsed file, widened to f32.
fn tensor_of(st: &SafeTensors, name: &str, path: &Path) -> Result<HostTensor> {
    let v = st
        .tensor(name)
        .map_err(|_| Error::Invalid(format!("{}: no tensor named '{name}'", path.display())))?;
    let data: Vec<f32> = match v.dtype() {
        Dtype::F32 => {
            v.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
        }
        Dtype::F16 => v
            .data()
            .chunks_exact(2)
            .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
            .collect(),
        Dtype::BF16 => v
            .data()
            .chunks_exact(2)
            .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
            .collect(),
        other => {
            return Err(Error::Invalid(format!(
                "{}: tensor '{name}' is {other:?}; gpu-style reads F32, F16 and BF16",
                path.display()
            )))
        }
    };
    Ok(HostTensor { name: name.into(), shape: v.shape().to_vec(), data })
}

/// The string metadata of a safetensors file's bytes.
pub fn read_metadata(buf: &[u8], path: &Path) -> Result<HashMap<String, String>> {
    let (_, st) = SafeTensors::read_metadata(buf)
        .map_err(|e| Error::Invalid(format!("{}: not a safetensors file ({e})", path.display())))?;
    Ok(st.metadata().clone().unwrap_or_default())
}

/// A copy of a checkpoint for inference, its weights stored in `dtype`, without the optimiser
/// moments (`adamw.*`), which only a resumed training run reads. Returns the bytes written.
pub fn export(input: &Path, output: &Path, dtype: StoredDtype) -> Result<u64> {
    let buf = std::fs::read(input).map_err(|e| Error::io(input, e))?;
    let metadata = read_metadata(&buf, input)?;
    let tensors: Vec<HostTensor> =
        read_all(&buf, input)?.into_iter().filter(|t| !t.name.starts_with("adamw.")).collect();
    save_host_as(&tensors, metadata, output, dtype)?;
    std::fs::metadata(output).map(|m| m.len()).map_err(|e| Error::io(output, e))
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
