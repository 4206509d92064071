//! Stylising a motion library: every content × style pair, a stable share of the pairs per
//! shard, outputs skipped where they already exist, and one JSON line per pair in the shard's
//! manifest. The scheduling itself is left to the tools built for it (a Slurm array, Ray, GNU
//! parallel): each of their tasks runs `gpu-style transfer --shard i/n` (docs/batch.md).
//!
//! - **Inputs**: each content or style argument is a clip, a folder (its .bvh files, recursively
//!   on request), a glob pattern (`takes/**/*.bvh`), or a list file (`@clips.txt`: one path a
//!   line, relative to the list's folder; `#` starts a comment).
//! - **Names**: each output is named by a template over the pair's keys, `{content}__{style}`
//!   by default, where a key is the clip's path relative to the folder or pattern it came from,
//!   without `.bvh` (so outputs mirror the library's sub-folders).
//! - **Shards**: pair (c, s) belongs to shard `fnv1a64("c\ts") mod n`. The shards of one job
//!   are disjoint and together cover every pair, and adding clips to a library never moves an
//!   existing pair to another shard.
//! - **Resuming**: outputs are written atomically (a temporary file, then a rename), so an
//!   output that exists is complete; such pairs are skipped unless the caller overwrites.
//! - **The manifest** is appended one whole line at a time, so a killed run leaves at most a
//!   torn last line, which readers skip.
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The output name template used when none is given.
pub const DEFAULT_NAME: &str = "{content}__{style}";

/// One clip of a batch: its file and its key (the path relative to where it was found, without
/// the extension, with `/` between folders).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Input {
    pub path: PathBuf,
    pub key: String,
}

fn is_bvh(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh"))
}

fn key_of(relative: &Path) -> String {
    let no_ext = relative.with_extension("");
    no_ext
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

fn folder_clips(dir: &Path, recursive: bool, out: &mut Vec<PathBuf>) -> Result<()> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        if path.is_dir() {
            if recursive {
                folder_clips(&path, recursive, out)?;
            }
        } else if is_bvh(&path) {
            out.push(path);
        }
    }
    Ok(())
}

/// Whether an argument is a glob pattern rather than a path.
fn is_pattern(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// The clips one argument names (see the module's docs), sorted by key.
pub fn expand(arg: &Path, recursive: bool) -> Result<Vec<Input>> {
    let text = arg.to_string_lossy();
    let mut found: Vec<Input> = if let Some(list) = text.strip_prefix('@') {
        let list = Path::new(list);
        let body = std::fs::read_to_string(list).map_err(|e| Error::io(list, e))?;
        let base = list.parent().unwrap_or(Path::new(""));
        body.lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .map(|l| {
                let p = base.join(l);
                Input { key: key_of(Path::new(l)), path: p }
            })
            .collect()
    } else if arg.is_dir() {
        let mut files = Vec::new();
        folder_clips(arg, recursive, &mut files)?;
        files
            .into_iter()
            .map(|p| Input { key: key_of(p.strip_prefix(arg).unwrap_or(&p)), path: p })
            .collect()
    } else if is_pattern(&text) && !arg.exists() {
        // keys relative to the pattern's folder part: the components before the first wildcard
        let base: PathBuf = arg
            .components()
            .take_while(|c| !is_pattern(&c.as_os_str().to_string_lossy()))
            .collect();
        let paths = glob::glob(&text)
            .map_err(|e| Error::Invalid(format!("{text}: not a glob pattern ({e})")))?;
        let mut out = Vec::new();
        for p in paths {
            let p = p.map_err(|e| Error::Invalid(format!("{text}: {e}")))?;
            if p.is_file() && is_bvh(&p) {
                out.push(Input { key: key_of(p.strip_prefix(&base).unwrap_or(&p)), path: p });
            }
        }
        out
    } else {
        let stem = arg
            .file_name()
            .map(Path::new)
            .ok_or_else(|| Error::Invalid(format!("{}: not a clip", arg.display())))?;
        vec![Input { path: arg.to_path_buf(), key: key_of(stem) }]
    };
    found.sort_by(|a, b| a.key.cmp(&b.key));
    Ok(found)
}

/// Every clip the arguments name, in order; fails where an argument names none, or two clips
/// have one key (their outputs would collide).
pub fn expand_all(args: &[PathBuf], recursive: bool, what: &str) -> Result<Vec<Input>> {
    let mut all = Vec::new();
    for a in args {
        let found = expand(a, recursive)?;
        if found.is_empty() {
            let hint = if a.is_dir() && !recursive {
                " (add --recursive for its sub-folders)"
            } else {
                ""
            };
            return Err(Error::Invalid(format!("--{what} {}: no .bvh clips{hint}", a.display())));
        }
        all.extend(found);
    }
    let mut keys: Vec<&str> = all.iter().map(|i| i.key.as_str()).collect();
    keys.sort_unstable();
    if let Some(w) = keys.windows(2).find(|w| w[0] == w[1]) {
        return Err(Error::Invalid(format!("two {what} clips have the name {:?}: their outputs would collide (give them different names, or put them in different folders under one folder argument)", w[0])));
    }
    Ok(all)
}

/// `i/n`: shard i of n, counted from 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    pub fn parse(s: &str) -> Result<Shard> {
        let bad =
            || Error::Invalid(format!("--shard {s:?}: give i/n with 0 ≤ i < n, for instance 0/4"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<u64>().map_err(|_| bad())?,
            n.trim().parse::<u64>().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether the pair of these keys is this shard's.
    pub fn takes(&self, content_key: &str, style_key: &str) -> bool {
        fnv1a64(format!("{content_key}\t{style_key}").as_bytes()) % self.count == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// FNV-1a, 64 bits: stable across runs, machines and versions (unlike std's hasher).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// One content × style pair and where its output goes.
#[derive(Clone, Debug)]
pub struct Pair {
    pub content: Input,
    pub style: Input,
    pub output: PathBuf,
}

/// The output file name of a pair: the template with `{content}` and `{style}` replaced by the
/// keys, and `.bvh` added.
pub fn output_name(template: &str, content_key: &str, style_key: &str) -> Result<String> {
    if !template.contains("{content}") {
        return Err(Error::Invalid(format!("--name {template:?}: the template needs {{content}}, or every clip's output would have one name")));
    }
    let name = template.replace("{content}", content_key).replace("{style}", style_key);
    Ok(format!("{name}.bvh"))
}

/// Every content × style pair of this shard, with its output under `out_dir`; fails where two
/// pairs would write one file (a template without `{style}` and several styles).
pub fn pairs(
    contents: &[Input],
    styles: &[Input],
    template: &str,
    out_dir: &Path,
    shard: Shard,
) -> Result<Vec<Pair>> {
    let mut out = Vec::new();
    let mut names = std::collections::HashSet::new();
    for c in contents {
        for s in styles {
            let name = output_name(template, &c.key, &s.key)?;
            if !names.insert(name.clone()) {
                return Err(Error::Invalid(format!("two pairs would both write {name}: with several styles the --name template needs {{style}}")));
            }
            if shard.takes(&c.key, &s.key) {
                out.push(Pair {
                    content: c.clone(),
                    style: s.clone(),
                    output: out_dir.join(&name),
                });
            }
        }
    }
    Ok(out)
}

/// Stance (share of frames in contact, per foot) and Fv (cm a frame at 30 fps) of a clip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClipFigures {
    pub stance: [f64; 2],
    pub fv_cm_per_frame: f64,
}

/// One line of a shard's manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestLine {
    pub content: String,
    pub style: String,
    pub output: String,
    /// "ok" or "failed"
    pub status: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// the output's frames and length in seconds, on its own frame rate
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_figures: Option<ClipFigures>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub content_figures: Option<ClipFigures>,
    /// the shard that wrote the line, i/n
    pub shard: String,
    /// seconds this pair took, reading and writing included
    #[serde(default)]
    pub elapsed_s: f64,
}

impl ManifestLine {
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }
}

/// The lines of a manifest; a missing file has none, and a line that does not parse (the torn
/// last line of a killed run) is skipped.
pub fn read_manifest(path: &Path) -> Result<Vec<ManifestLine>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// A manifest open for appending, one whole line per write, flushed to disk each time.
pub struct Manifest {
    path: PathBuf,
    file: std::fs::File,
}

impl Manifest {
    pub fn open(path: &Path) -> Result<Manifest> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        // a torn last line (a killed run) is ended, so that the next line stands on its own
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        if len > 0 {
            let text = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            if text.last() != Some(&b'\n') {
                file.write_all(b"\n").map_err(|e| Error::io(path, e))?;
            }
        }
        Ok(Manifest { path: path.to_path_buf(), file })
    }

    pub fn append(&mut self, line: &ManifestLine) -> Result<()> {
        let mut text = serde_json::to_string(line).map_err(|e| Error::Invalid(e.to_string()))?;
        text.push('\n');
        self.file
            .write_all(text.as_bytes())
            .and_then(|_| self.file.sync_data())
            .map_err(|e| Error::io(&self.path, e))
    }
}

/// The manifest's default place: `<out>/manifest.jsonl`, or `<out>/manifest.shard-i-of-n.jsonl`
/// for one shard of several (so that shards running side by side never share a file).
pub fn default_manifest(out_dir: &Path, shard: Shard) -> PathBuf {
    if shard.count == 1 {
        out_dir.join("manifest.jsonl")
    } else {
        out_dir.join(format!("manifest.shard-{}-of-{}.jsonl", shard.index, shard.count))
    }
}

/// The manifests of a job's shards joined: one line per output, the last one written for it
/// (a rerun's line supersedes an earlier failure), in output order.
pub fn merge(manifests: &[PathBuf]) -> Result<Vec<ManifestLine>> {
    let mut by_output: std::collections::BTreeMap<String, ManifestLine> = Default::default();
    for m in manifests {
        if !m.is_file() {
            return Err(Error::Invalid(format!("{}: no such manifest", m.display())));
        }
        for line in read_manifest(m)? {
            by_output.insert(line.output.clone(), line);
        }
    }
    Ok(by_output.into_values().collect())
}

/// Where the process id in a temporary file's name (`.NAME.PID.N.tmp`, `fsio`) cannot be read
/// or checked, how old the file must be to count as left over: a BVH write takes milliseconds.
const STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(120);

/// Whether the temporary file `name` belongs to no running process, so that removing it
/// cannot break a write in progress (shards side by side share one output folder).
fn is_left_over(name: &str, age: Option<std::time::Duration>) -> bool {
    let pid = name
        .strip_suffix(".tmp")
        .and_then(|s| s.rsplit('.').nth(1))
        .and_then(|p| p.parse::<i32>().ok());
    #[cfg(unix)]
    if let Some(pid) = pid.filter(|p| *p > 0) {
        if pid as u32 == std::process::id() {
            return false;
        }
        // signal 0 checks that the process exists without touching it
        let alive = unsafe { libc::kill(pid, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
        return !alive;
    }
    let _ = pid;
    age.is_some_and(|a| a > STALE_AFTER)
}

/// Leftover temporary files of atomic writes under `dir` (from a run that was killed while
/// writing a BVH), removed; returns how many.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            removed += remove_stale_temporaries(&p);
        } else if name.starts_with('.')
            && name.ends_with(".tmp")
            && name.contains(".bvh.")
            && is_left_over(
                &name,
                e.metadata().ok().and_then(|m| m.modified().ok()).and_then(|t| t.elapsed().ok()),
            )
            && std::fs::remove_file(&p).is_ok()
        {
            removed += 1;
        }
    }
    removed
}
