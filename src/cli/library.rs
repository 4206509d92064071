//! `gpu-style transfer` over a library (`gpu_style::batch`): the pairs of this shard, skipping
//! those already written, in groups whose windows share the generator's passes, each recorded
//! in the shard's manifest; and `gpu-style manifest merge`.
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

use anyhow::Result;
use clap::{Args, Subcommand};
use gpu_style::backend::Backend;
use gpu_style::batch::{self, ClipFigures, Manifest, ManifestLine, Pair, Shard};
use gpu_style::eval::output_report::{motion_stats, Measured};
use gpu_style::models::bundle::TransferModels;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::features::Reconstruction;
use gpu_style::transfer::{self, PreparedClip, Sources, Weights};

/// Pairs whose windows go through the generator together: enough to fill its passes
/// (`transfer::MAX_WINDOWS_PER_PASS`) with 10-second clips, few enough to hold in memory.
const PAIRS_PER_GROUP: usize = 8;

pub struct LibraryJob<'a> {
    pub contents: &'a [PathBuf],
    pub styles: &'a [PathBuf],
    pub recursive: bool,
    pub name: &'a str,
    pub shard: Option<&'a str>,
    pub overwrite: bool,
    pub manifest: Option<&'a Path>,
    pub map: Option<&'a Path>,
    pub model: Option<&'a Path>,
    pub manifold: Option<&'a Path>,
    pub contact: Option<&'a PreparedClip>,
    pub trajectory: Option<&'a PreparedClip>,
    pub weights: Weights,
    pub method: Reconstruction,
    pub lock: Option<transfer::LockSource>,
}

fn figures(clip: Clip) -> ClipFigures {
    let s = motion_stats(&Measured::of(clip));
    ClipFigures { stance: s.stance, fv_cm_per_frame: s.fv }
}

/// Loaded generators, by checkpoint and the skeleton they were loaded for.
struct Models<B: Backend> {
    loaded: HashMap<(PathBuf, Vec<String>), (TransferModels<B>, String)>,
}

impl<B: Backend> Models<B> {
    fn get(
        &mut self,
        be: &B,
        path: &Path,
        content: &PreparedClip,
        manifold: Option<&Path>,
    ) -> Result<&(TransferModels<B>, String)> {
        let key = (path.to_path_buf(), content.clip.skeleton.names.clone());
        if !self.loaded.contains_key(&key) {
            let (m, _, meta) =
                gpu_style::models::bundle::load(be, path, &content.clip, manifold, None)
                    .map_err(|e| anyhow::anyhow!("loading {}: {e}", path.display()))?;
            self.loaded.insert(key.clone(), (m, meta.data_credit));
        }
        Ok(&self.loaded[&key])
    }
}

/// A pair read and ready: its clips and the generator it goes through.
struct Ready {
    content: Rc<PreparedClip>,
    style: Rc<PreparedClip>,
    model: PathBuf,
}

pub fn run<B: Backend>(be: &B, job: &LibraryJob, out_dir: &Path) -> Result<()> {
    let started = Instant::now();
    let shard = job.shard.map(Shard::parse).transpose()?.unwrap_or(Shard::ALL);
    let contents = if job.contents.is_empty() {
        vec![batch::Input {
            path: gpu_style::shipped::locate(super::transfer::EXAMPLE_CONTENT),
            key: "synth_neutral".into(),
        }]
    } else {
        batch::expand_all(job.contents, job.recursive, "content")?
    };
    let styles = if job.styles.is_empty() {
        vec![batch::Input {
            path: gpu_style::shipped::locate(super::transfer::EXAMPLE_STYLE),
            key: "synth_proud".into(),
        }]
    } else {
        batch::expand_all(job.styles, job.recursive, "style")?
    };
    let pairs = batch::pairs(&contents, &styles, job.name, out_dir, shard)?;
    std::fs::create_dir_all(out_dir)
        .map_err(|e| anyhow::anyhow!("creating the output folder {}: {e}", out_dir.display()))?;
    let stale = batch::remove_stale_temporaries(out_dir);
    if stale > 0 {
        eprintln!(
            "removed {stale} temporary files left by an interrupted run in {}",
            out_dir.display()
        );
    }
    let manifest_path = job
        .manifest
        .map(Path::to_path_buf)
        .unwrap_or_else(|| batch::default_manifest(out_dir, shard));
    let recorded: std::collections::HashSet<String> = batch::read_manifest(&manifest_path)?
        .into_iter()
        .filter(ManifestLine::ok)
        .map(|l| l.output)
        .collect();
    let mut manifest = Manifest::open(&manifest_path)?;
    let line = |p: &Pair| ManifestLine {
        content: p.content.path.display().to_string(),
        style: p.style.path.display().to_string(),
        output: p.output.display().to_string(),
        status: "ok".into(),
        error: None,
        frames: None,
        seconds: None,
        output_figures: None,
        content_figures: None,
        shard: shard.to_string(),
        elapsed_s: 0.0,
    };
    // pairs already written: skipped, or, where a killed run wrote the output but not its line,
    // measured from the files and recorded
    let (mut skipped, mut recovered) = (0usize, 0usize);
    let mut todo = Vec::new();
    for p in &pairs {
        if job.overwrite || !p.output.is_file() {
            todo.push(p);
        } else if recorded.contains(&p.output.display().to_string()) {
            skipped += 1;
        } else {
            let at = Instant::now();
            let mut l = line(p);
            match (Clip::read(&p.output, None), Clip::read(&p.content.path, None)) {
                (Ok(out), Ok(content)) => {
                    l.frames = Some(out.frames());
                    l.seconds = Some(out.frames() as f64 / out.fps);
                    l.output_figures = Some(figures(out));
                    l.content_figures = Some(figures(content));
                }
                (Err(e), _) | (_, Err(e)) => {
                    l.status = "failed".into();
                    l.error = Some(format!("{e}"));
                }
            }
            l.elapsed_s = at.elapsed().as_secs_f64();
            manifest.append(&l)?;
            recovered += 1;
        }
    }
    println!(
        "shard {shard}: {} of {} pairs ({} contents × {} styles); {} to transfer, {skipped} already done{}; manifest {}",
        pairs.len(),
        contents.len() * styles.len(),
        contents.len(),
        styles.len(),
        todo.len(),
        if recovered > 0 { format!(", {recovered} written before but not recorded (recorded now)") } else { String::new() },
        manifest_path.display()
    );
    let mut models = Models { loaded: HashMap::new() };
    let mut style_cache: HashMap<String, Rc<PreparedClip>> = HashMap::new();
    let mut content_figures: HashMap<String, ClipFigures> = HashMap::new();
    let mut failed: Vec<String> = Vec::new();
    let mut credit = String::new();
    let progress = super::progress::Progress::new(todo.len() as u64, "pairs");
    for group in todo.chunks(PAIRS_PER_GROUP) {
        let at = Instant::now();
        // read the group's clips (each content once)
        let mut contents_read: HashMap<String, Rc<PreparedClip>> = HashMap::new();
        let ready: Vec<Result<Ready>> = group
            .iter()
            .map(|p| {
                let content = match contents_read.get(&p.content.key) {
                    Some(c) => c.clone(),
                    None => {
                        let c = Rc::new(super::transfer::read(&p.content.path, job.map)?);
                        contents_read.insert(p.content.key.clone(), c.clone());
                        c
                    }
                };
                let style = match style_cache.get(&p.style.key) {
                    Some(s) => s.clone(),
                    None => {
                        let s = Rc::new(super::transfer::read(&p.style.path, job.map)?);
                        style_cache.insert(p.style.key.clone(), s.clone());
                        s
                    }
                };
                gpu_style::fsio::check_not_input(&p.output, &[&p.content.path, &p.style.path])?;
                let model = super::transfer::choose_model(job.model, &content, &style)?;
                Ok(Ready { content, style, model })
            })
            .collect();
        // one transfer_many per generator in the group
        let mut results: Vec<Option<Result<Clip>>> = group.iter().map(|_| None).collect();
        let mut by_model: Vec<(PathBuf, Vec<usize>)> = Vec::new();
        for (i, r) in ready.iter().enumerate() {
            if let Ok(r) = r {
                match by_model.iter_mut().find(|(m, idx)| {
                    *m == r.model
                        && ready[idx[0]].as_ref().is_ok_and(|x| {
                            x.content.clip.skeleton.names == r.content.clip.skeleton.names
                        })
                }) {
                    Some((_, idx)) => idx.push(i),
                    None => by_model.push((r.model.clone(), vec![i])),
                }
            }
        }
        for (model, idx) in &by_model {
            let first = ready[idx[0]].as_ref().expect("grouped pairs are ready");
            match models.get(be, model, &first.content, job.manifold) {
                Ok((m, c)) => {
                    credit = c.clone();
                    let sets: Vec<Sources> = idx
                        .iter()
                        .map(|&i| {
                            let r = ready[i].as_ref().expect("grouped pairs are ready");
                            Sources {
                                content: &r.content,
                                style: &r.style,
                                contact: job.contact,
                                trajectory: job.trajectory,
                            }
                        })
                        .collect();
                    for (&i, clip) in idx.iter().zip(transfer::transfer_many(
                        be,
                        m,
                        &sets,
                        job.weights,
                        job.method,
                        job.lock,
                    )) {
                        results[i] = Some(clip.map_err(anyhow::Error::from));
                    }
                }
                Err(e) => {
                    for &i in idx {
                        results[i] = Some(Err(anyhow::anyhow!("{e:#}")));
                    }
                }
            }
        }
        let share = at.elapsed().as_secs_f64() / group.len() as f64;
        for ((p, r), result) in group.iter().zip(&ready).zip(results) {
            let at = Instant::now();
            let mut l = line(p);
            let outcome = match (r, result) {
                (Err(e), _) => Err(anyhow::anyhow!("{e:#}")),
                (Ok(_), Some(clip)) => clip.and_then(|clip| {
                    if let Some(dir) = p.output.parent() {
                        std::fs::create_dir_all(dir)
                            .map_err(|e| anyhow::anyhow!("creating {}: {e}", dir.display()))?;
                    }
                    clip.to_bvh().write(&p.output)?;
                    Ok(clip)
                }),
                (Ok(_), None) => Err(anyhow::anyhow!("not transferred")),
            };
            match outcome {
                Ok(clip) => {
                    l.frames = Some(clip.frames());
                    l.seconds = Some(clip.frames() as f64 / clip.fps);
                    l.output_figures = Some(figures(clip));
                    let content = r.as_ref().expect("a written pair was read");
                    l.content_figures = Some(
                        content_figures
                            .entry(p.content.key.clone())
                            .or_insert_with(|| figures(content.content.clip.clone()))
                            .clone(),
                    );
                }
                Err(e) => {
                    l.status = "failed".into();
                    l.error = Some(format!("{e:#}"));
                    progress.say(format!(
                        "error: {} in the style of {}: {e:#}",
                        p.content.path.display(),
                        p.style.path.display()
                    ));
                    failed.push(format!("{} × {}", p.content.key, p.style.key));
                }
            }
            l.elapsed_s = share + at.elapsed().as_secs_f64();
            manifest.append(&l)?;
            progress.inc(1);
        }
    }
    progress.finish();
    let done = todo.len() - failed.len();
    println!(
        "shard {shard}: {done} transferred, {skipped} skipped (already done), {} failed, in {:.1} s ({:.2} pairs/s) into {}; manifest {}",
        failed.len(),
        started.elapsed().as_secs_f64(),
        done as f64 / started.elapsed().as_secs_f64().max(1e-9),
        out_dir.display(),
        manifest_path.display()
    );
    if !credit.is_empty() {
        println!("model data credit: {credit}");
    }
    if !failed.is_empty() {
        anyhow::bail!(
            "{} of {} pairs failed (each error is above and in {}): {}",
            failed.len(),
            todo.len(),
            manifest_path.display(),
            failed.join(", ")
        );
    }
    Ok(())
}

#[derive(Subcommand)]
pub enum ManifestCommand {
    /// Join the manifests of a job's shards into one: a line per output, the last one written
    /// for it; prints how many pairs are done and failed.
    Merge(MergeArgs),
}

#[derive(Args)]
pub struct MergeArgs {
    #[arg(required = true)]
    manifests: Vec<PathBuf>,
    #[arg(short, long)]
    out: PathBuf,
}

pub fn manifest(cmd: ManifestCommand) -> Result<()> {
    match cmd {
        ManifestCommand::Merge(args) => {
            let lines = batch::merge(&args.manifests)?;
            let mut text = String::new();
            for l in &lines {
                text.push_str(&serde_json::to_string(l)?);
                text.push('\n');
            }
            gpu_style::fsio::write_atomic(&args.out, text.as_bytes())?;
            let failed: Vec<&ManifestLine> = lines.iter().filter(|l| !l.ok()).collect();
            println!(
                "{}: {} pairs from {} manifests, {} ok, {} failed",
                args.out.display(),
                lines.len(),
                args.manifests.len(),
                lines.len() - failed.len(),
                failed.len()
            );
            for l in &failed {
                println!(
                    "failed: {} × {}: {}",
                    l.content,
                    l.style,
                    l.error.as_deref().unwrap_or("")
                );
            }
            Ok(())
        }
    }
}
