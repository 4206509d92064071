//! Where the shipped models (`models/`) and example clips (`assets/`) are found.
//!
//! Their paths are written relative to the project root: in the CLI's defaults, and in a
//! generator's metadata (the manifold and f_δ it was trained through). Run from the root they
//! resolve as written. Run from anywhere else (another folder, or the binary copied or
//! installed), they are looked for, in order, under `$GPU_STYLE_HOME`, under the folders above
//! the executable (`target/release/gpu-style` is two below the root), and under the root the
//! binary was built from, so the main job and its defaults work wherever it is started.
use std::path::{Path, PathBuf};

/// The environment variable naming a folder that holds `models/` and `assets/`.
pub const HOME_VAR: &str = "GPU_STYLE_HOME";

/// The folders searched for a relative path that does not exist where the process runs.
pub fn search_roots() -> Vec<PathBuf> {
    let mut roots = Vec::new();
    if let Some(home) = std::env::var_os(HOME_VAR) {
        roots.push(PathBuf::from(home));
    }
    if let Some(exe_dir) =
        std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_path_buf))
    {
        roots.extend(exe_dir.ancestors().take(4).map(Path::to_path_buf));
    }
    roots.push(PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    roots
}

/// `path` itself when it exists, is absolute or names no shipped file; else the first of
/// [`search_roots`] that holds it. A path that exists nowhere comes back unchanged, so the
/// error that follows names it as it was given.
pub fn locate(path: impl AsRef<Path>) -> PathBuf {
    let path = path.as_ref();
    if path.exists() || path.is_absolute() {
        return path.to_path_buf();
    }
    search_roots()
        .into_iter()
        .map(|root| root.join(path))
        .find(|p| p.exists())
        .unwrap_or_else(|| path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_that_exists_nowhere_comes_back_as_given() {
        let rel = Path::new("models/no-such-model.safetensors");
        assert_eq!(locate(rel), rel);
        let abs = Path::new("/no/such/file.bvh");
        assert_eq!(locate(abs), abs);
    }
}
