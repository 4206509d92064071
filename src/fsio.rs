//! The one way gpu-style writes an output file: a temporary file beside the target, flushed to
//! disk, then renamed over it. A crash, a full disk or a kill leaves either the old file or the
//! new one, never half of one, and never a stray temporary file.
//!
//! The temporary name is unique per process and call (`.<name>.<pid>.<n>.tmp`), so two
//! processes writing one path never share it: the last rename wins, whole. A target that is a
//! symlink, a device node or a folder is refused rather than replaced by a regular file.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

static NEXT: AtomicU64 = AtomicU64::new(0);

/// Refuses targets that a plain write would silently turn into something else.
pub fn check_target(path: &Path) -> Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        let kind = meta.file_type();
        if kind.is_symlink() {
            return Err(Error::Invalid(format!(
                "{}: is a symbolic link; give the real file's path, or remove the link first",
                path.display()
            )));
        }
        if kind.is_dir() {
            return Err(Error::Invalid(format!(
                "{}: is a folder, not a file name",
                path.display()
            )));
        }
        if !kind.is_file() {
            return Err(Error::Invalid(format!(
                "{}: is not a regular file (a device, socket or pipe); refusing to replace it",
                path.display()
            )));
        }
    }
    Ok(())
}

/// Refuses an output path that names one of the inputs (the same file, by any path).
pub fn check_not_input(out: &Path, inputs: &[&Path]) -> Result<()> {
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    let Some(o) = canon(out) else { return Ok(()) };
    for i in inputs {
        if canon(i).as_deref() == Some(o.as_path()) {
            return Err(Error::Invalid(format!(
                "{}: the output would overwrite the input {}; choose another output name",
                out.display(),
                i.display()
            )));
        }
    }
    Ok(())
}

fn temporary_beside(path: &Path) -> PathBuf {
    let name =
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

/// Writes `bytes` to `path` atomically (see the module's docs), creating its folder.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    check_target(path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = temporary_beside(path);
    let written = (|| {
        let mut f = std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Encodes `img` as a PNG and writes it atomically.
pub fn write_png(img: &image::RgbImage, path: &Path) -> Result<()> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png)
        .map_err(|e| Error::Invalid(format!("{}: encoding the PNG ({e})", path.display())))?;
    write_atomic(path, buf.get_ref())
}
