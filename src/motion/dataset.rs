//! Datasets: folders of BVH with labels from file names, a deterministic 9:1 train/test split by
//! clip, and an on-disk feature cache so that a second run does not re-parse the files.
use std::path::{Path, PathBuf};
use std::time::Instant;

use regex::Regex;
use serde::{Deserialize, Serialize};

use super::clip::Clip;
use super::contact::{foot_contacts_by, LabelRule};
use super::features::{self, Features, RootStart};
use super::skeleton::RoleMapping;
use crate::error::{Error, Result};

/// Bumped whenever the features change, so stale cache entries are never read.
pub const FEATURE_VERSION: u32 = 2;

#[derive(Clone, Debug, PartialEq)]
pub enum Layout {
    /// `dataset-2_{content}_{style}_{id}.bvh`
    BandaiNamco,
    /// `{Style}/{Style}_{Content}.bvh` at 60 fps, cut by `Frame_Cuts.csv` when present
    Style100,
    /// any `.bvh` below the folder, no style labels
    Cmu,
    /// a regex over the path relative to the folder, with optional named groups `style` and
    /// `content`
    Regex(String),
}

#[derive(Clone, Debug, PartialEq)]
pub struct ClipEntry {
    pub path: PathBuf,
    pub name: String,
    pub style: Option<String>,
    pub content: Option<String>,
    /// Frame range [start, stop) in the file's own frame rate, from 100STYLE's Frame_Cuts.csv.
    pub cut: Option<(usize, usize)>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Split {
    Train,
    Test,
}

/// FNV-1a, our own so that the split never changes with a dependency.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// The deterministic 9:1 split: a clip is in the test set when the hash of its file name is 0
/// mod 10. Mirrored copies follow their source clip.
pub fn split_of(name: &str) -> Split {
    if fnv1a(name.as_bytes()).is_multiple_of(10) {
        Split::Test
    } else {
        Split::Train
    }
}

fn bvh_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(|e| Error::io(&d, e))? {
            let p = e.map_err(|e| Error::io(&d, e))?.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("bvh")) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The BVH files named by `inputs`: files as given, folders searched recursively, in order.
pub fn bvh_paths(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            out.extend(bvh_files(p)?);
        } else if p.exists() {
            out.push(p.clone());
        } else {
            return Err(Error::Invalid(format!("{}: no such file or folder", p.display())));
        }
    }
    Ok(out)
}

/// Reads 100STYLE's Frame_Cuts.csv: style → content code → [start, stop).
fn frame_cuts(dir: &Path) -> Result<std::collections::HashMap<(String, String), (usize, usize)>> {
    let path = dir.join("Frame_Cuts.csv");
    let mut cuts = std::collections::HashMap::new();
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(cuts) };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    for (ln, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some(style) = cells.first() else { continue };
        for (k, h) in header.iter().enumerate() {
            if let Some(code) = h.strip_suffix("_START") {
                let stop_col = header.iter().position(|x| *x == format!("{code}_STOP"));
                let (Some(a), Some(b)) = (cells.get(k), stop_col.and_then(|c| cells.get(c))) else {
                    continue;
                };
                if a.eq_ignore_ascii_case("n/a") || a.is_empty() {
                    continue;
                }
                let parse = |s: &str| {
                    s.parse::<usize>().map_err(|_| {
                        Error::Invalid(format!(
                            "{}:{}: '{s}' is not a frame number",
                            path.display(),
                            ln + 2
                        ))
                    })
                };
                cuts.insert((style.to_string(), code.to_string()), (parse(a)?, parse(b)?));
            }
        }
    }
    Ok(cuts)
}

/// Lists a folder's clips with their labels.
pub fn list_clips(dir: &Path, layout: &Layout) -> Result<Vec<ClipEntry>> {
    Ok(list_clips_and_unmatched(dir, layout)?.0)
}

/// [`list_clips`], and the BVH files whose names the layout does not match (left out).
pub fn list_clips_and_unmatched(
    dir: &Path,
    layout: &Layout,
) -> Result<(Vec<ClipEntry>, Vec<PathBuf>)> {
    if !dir.is_dir() {
        return Err(Error::Invalid(format!("{}: not a folder of BVH files", dir.display())));
    }
    let files = bvh_files(dir)?;
    let name_of =
        |p: &Path| p.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let pattern = match layout {
        Layout::BandaiNamco => Some(Regex::new(r"^(?:.*/)?dataset-\d+_(?P<content>[A-Za-z-]+)_(?P<style>[A-Za-z-]+)_(?P<id>\d+)\.bvh$").unwrap()),
        Layout::Style100 => Some(Regex::new(r"^(?:.*/)?(?P<style>[A-Za-z0-9]+)_(?P<content>[A-Za-z0-9]+)\.bvh$").unwrap()),
        Layout::Cmu => None,
        Layout::Regex(r) => Some(Regex::new(r).map_err(|e| Error::Invalid(format!("bad --pattern regex: {e}")))?),
    };
    let cuts = if *layout == Layout::Style100 { frame_cuts(dir)? } else { Default::default() };
    let mut out = Vec::new();
    let mut unmatched = Vec::new();
    for path in files {
        let rel = path.strip_prefix(dir).unwrap_or(&path).to_string_lossy().replace('\\', "/");
        let (style, content) = match &pattern {
            None => (None, None),
            Some(re) => match re.captures(&rel) {
                Some(c) => (
                    c.name("style").map(|m| m.as_str().to_string()),
                    c.name("content").map(|m| m.as_str().to_string()),
                ),
                None => {
                    unmatched.push(path);
                    continue;
                }
            },
        };
        let cut = match (&style, &content) {
            (Some(s), Some(c)) => cuts.get(&(s.clone(), c.clone())).copied(),
            _ => None,
        };
        out.push(ClipEntry { name: name_of(&path), path, style, content, cut });
    }
    Ok((out, unmatched))
}

/// One clip through the pipeline: features, contacts and labels.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProcessedClip {
    pub name: String,
    pub style: Option<String>,
    pub content: Option<String>,
    pub split: Split,
    pub frames: usize,
    pub joints: usize,
    pub start: RootStart,
    pub unit: String,
    pub floor: f64,
    /// Leg length in cm ([`super::skeleton::Skeleton::leg_length`]).
    #[serde(default)]
    pub leg_cm: f64,
    #[serde(skip)]
    pub motion: Vec<f32>,
    #[serde(skip)]
    pub hip: Vec<f32>,
    /// frames × 2, 1.0 where the foot (left, right) is in contact
    #[serde(skip)]
    pub contacts: Vec<f32>,
}

impl ProcessedClip {
    pub fn features(&self) -> Features {
        Features {
            frames: self.frames,
            joints: self.joints,
            motion: self.motion.clone(),
            hip: self.hip.clone(),
            start: self.start,
        }
    }
}

pub fn process(
    entry: &ClipEntry,
    mapping: Option<&RoleMapping>,
    rule: LabelRule,
) -> Result<ProcessedClip> {
    let mut clip = Clip::read(&entry.path, mapping)?;
    if let Some((a, b)) = entry.cut {
        let b = b.min(clip.frames());
        if a >= b {
            return Err(Error::Invalid(format!(
                "{}: frame cut {a}..{b} is empty",
                entry.path.display()
            )));
        }
        clip.rotations = clip.rotations[a..b].to_vec();
        clip.translations = clip.translations[a..b].to_vec();
    }
    Ok(process_clip_with(clip, &entry.name, entry.style.clone(), entry.content.clone(), rule))
}

/// A clip already in memory through the same pipeline, with the default contact labels.
pub fn process_clip(
    clip: Clip,
    name: &str,
    style: Option<String>,
    content: Option<String>,
) -> ProcessedClip {
    process_clip_with(clip, name, style, content, LabelRule::default())
}

/// [`process_clip`] with contact labels by `rule`.
pub fn process_clip_with(
    clip: Clip,
    name: &str,
    style: Option<String>,
    content: Option<String>,
    rule: LabelRule,
) -> ProcessedClip {
    let entry =
        ClipEntry { path: PathBuf::new(), name: name.to_string(), style, content, cut: None };
    let (clip, poses, units, floor) = features::prepare(clip);
    let f = features::encode(&clip, &poses);
    let contacts = foot_contacts_by(&clip.skeleton, &poses, &rule.thresholds())
        .iter()
        .flat_map(|c| [c[0] as u8 as f32, c[1] as u8 as f32])
        .collect();
    ProcessedClip {
        name: entry.name.clone(),
        style: entry.style.clone(),
        content: entry.content.clone(),
        split: split_of(&entry.name),
        frames: f.frames,
        joints: f.joints,
        start: f.start,
        unit: units.unit,
        floor,
        leg_cm: clip.skeleton.leg_length(),
        motion: f.motion,
        hip: f.hip,
        contacts,
    }
}

fn cache_key(entry: &ClipEntry, mapping: Option<&RoleMapping>, rule: LabelRule) -> Option<String> {
    let meta = std::fs::metadata(&entry.path).ok()?;
    let mtime = meta.modified().ok()?.duration_since(std::time::UNIX_EPOCH).ok()?.as_nanos();
    let path = std::fs::canonicalize(&entry.path).ok()?;
    let map = mapping
        .map(|m| {
            format!("{:?}", {
                let mut v: Vec<_> = m.iter().collect();
                v.sort();
                v
            })
        })
        .unwrap_or_default();
    let key = format!(
        "{}|{}|{mtime}|{FEATURE_VERSION}|{:?}|{map}|{rule:?}",
        path.display(),
        meta.len(),
        entry.cut
    );
    Some(format!("{:016x}", fnv1a(key.as_bytes())))
}

const CACHE_MAGIC: &[u8; 4] = b"GSF1";

fn write_cache(path: &Path, c: &ProcessedClip) -> Result<()> {
    let header = serde_json::to_vec(c).map_err(|e| Error::Invalid(e.to_string()))?;
    let mut buf = Vec::with_capacity(
        16 + header.len() + 4 * (c.motion.len() + c.hip.len() + c.contacts.len()),
    );
    buf.extend_from_slice(CACHE_MAGIC);
    buf.extend_from_slice(&(header.len() as u64).to_le_bytes());
    buf.extend_from_slice(&header);
    for part in [&c.motion, &c.hip, &c.contacts] {
        buf.extend_from_slice(bytemuck::cast_slice(part));
    }
    crate::fsio::write_atomic(path, &buf)
}

fn read_cache(path: &Path) -> Option<ProcessedClip> {
    let buf = std::fs::read(path).ok()?;
    if buf.len() < 12 || &buf[..4] != CACHE_MAGIC {
        return None;
    }
    let hlen = u64::from_le_bytes(buf[4..12].try_into().ok()?) as usize;
    let mut c: ProcessedClip = serde_json::from_slice(buf.get(12..12 + hlen)?).ok()?;
    let floats: &[u8] = buf.get(12 + hlen..)?;
    let (nm, nh, nc) = (
        c.frames * c.joints * features::FEATURES_PER_JOINT,
        c.frames * features::HIP_DIM,
        c.frames * 2,
    );
    if floats.len() != 4 * (nm + nh + nc) {
        return None;
    }
    let all: Vec<f32> =
        floats.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    c.motion = all[..nm].to_vec();
    c.hip = all[nm..nm + nh].to_vec();
    c.contacts = all[nm + nh..].to_vec();
    Some(c)
}

pub struct Dataset {
    pub clips: Vec<ProcessedClip>,
    /// Files that could not be read, with the reason; they are left out.
    pub skipped: Vec<String>,
    pub cache_hits: usize,
    pub seconds: f64,
}

/// Loads every clip (two threads), through the cache in `cache_dir` when given.
pub fn load(
    entries: &[ClipEntry],
    mapping: Option<&RoleMapping>,
    cache_dir: Option<&Path>,
    rule: LabelRule,
) -> Result<Dataset> {
    load_reporting(entries, mapping, cache_dir, rule, &|| {})
}

/// [`load`], calling `clip_done` after each clip (from the loading threads), for progress.
pub fn load_reporting(
    entries: &[ClipEntry],
    mapping: Option<&RoleMapping>,
    cache_dir: Option<&Path>,
    rule: LabelRule,
    clip_done: &(dyn Fn() + Sync),
) -> Result<Dataset> {
    let start = Instant::now();
    if let Some(d) = cache_dir {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(1, 8);
    let chunk = entries.len().div_ceil(threads).max(1);
    let results: Vec<(Result<ProcessedClip>, bool)> = std::thread::scope(|scope| {
        let handles: Vec<_> = entries
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || {
                    part.iter()
                        .map(|e| {
                            let cached = cache_dir
                                .zip(cache_key(e, mapping, rule))
                                .map(|(d, k)| d.join(format!("{k}.gsf")));
                            if let Some(c) = cached.as_deref().and_then(read_cache) {
                                clip_done();
                                return (Ok(c), true);
                            }
                            let r = process(e, mapping, rule);
                            if let (Ok(c), Some(p)) = (&r, &cached) {
                                let _ = write_cache(p, c);
                            }
                            clip_done();
                            (r, false)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap_or_default()).collect()
    });
    let mut ds = Dataset { clips: Vec::new(), skipped: Vec::new(), cache_hits: 0, seconds: 0.0 };
    for (r, hit) in results {
        match r {
            Ok(c) => ds.clips.push(c),
            Err(e) => ds.skipped.push(e.to_string()),
        }
        ds.cache_hits += hit as usize;
    }
    ds.seconds = start.elapsed().as_secs_f64();
    Ok(ds)
}

/// Where the shared data lives: `$GPU_STYLE_SHARED_DIR`, else `shared/` beside the repository.
pub fn shared_dir(repo_root: &Path) -> PathBuf {
    std::env::var_os("GPU_STYLE_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root.join("../shared"))
}

/// The shared Bandai Namco data, unpacked once into `target/data` of the repository at
/// `repo_root`. None when the shared folder ([`shared_dir`]) does not have it.
pub fn shared_bandai(repo_root: &Path) -> Result<Option<PathBuf>> {
    // Tests in one process run on several threads and may all ask at once: serialise them, so
    // one unpacks and the others find the result. Separate processes use separate temporary
    // folders and the atomic rename below, so the first finished unpack wins.
    static UNPACK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = UNPACK.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let dir = repo_root.join("target/data/bandai-namco-2-locomotion/data");
    if dir.is_dir() {
        return Ok(Some(dir));
    }
    let archive = shared_dir(repo_root).join("data/bandai-namco-2-locomotion.tar.xz");
    if !archive.is_file() {
        return Ok(None);
    }
    let out = repo_root.join("target/data");
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    // unpack into a temporary folder, then rename, so an interrupted unpack is never used
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let tmp = out.join(format!("unpack-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let status = std::process::Command::new("tar")
        .arg("-xJf")
        .arg(&archive)
        .arg("-C")
        .arg(&tmp)
        .status()
        .map_err(|e| Error::io(&archive, e))?;
    if !status.success() {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(Error::Invalid(format!("{}: tar -xJf failed ({status})", archive.display())));
    }
    let _ = std::fs::rename(
        tmp.join("bandai-namco-2-locomotion"),
        out.join("bandai-namco-2-locomotion"),
    );
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(dir.is_dir().then_some(dir))
}
