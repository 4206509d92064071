//! `--data` and its companions, shared by `train`, `eval` and `analyze`: where the clips come
//! from, how their names read, and which contact labels they get.
use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use gpu_style::eval::sets::{self, ContactSet, ManifoldSet, BANDAI_CREDIT};
use gpu_style::motion::clip::Clip;
use gpu_style::motion::dataset::{self, Layout, ProcessedClip};
use gpu_style::motion::features;
use gpu_style::motion::skeleton::read_mapping;

/// Where training (or evaluation) data comes from.
#[derive(Args, Clone)]
pub struct DataArgs {
    /// Folder of BVH clips; omitted: the built-in synthetic set.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// bandai, style100, cmu, or regex:<pattern with optional (?P<style>…) and (?P<content>…)>.
    #[arg(long, default_value = "bandai")]
    pub layout: String,
    /// Role mapping file for skeletons that detection cannot map.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Feature cache folder.
    #[arg(long, default_value = "target/feature-cache")]
    pub cache: PathBuf,
    /// Contact labels: physical (speed and height thresholds in cm/s and cm, docs/contacts.md)
    /// or literal (the paper's ε_v = 0.02 cm²/frame², for comparison).
    #[arg(long, default_value = "physical")]
    pub labels: String,
}

impl DataArgs {
    pub fn layout(&self) -> Result<Layout> {
        Ok(match self.layout.as_str() {
            "bandai" => Layout::BandaiNamco,
            "style100" => Layout::Style100,
            "cmu" => Layout::Cmu,
            r if r.starts_with("regex:") => Layout::Regex(r["regex:".len()..].to_string()),
            other => anyhow::bail!(
                "unknown --layout '{other}': use bandai, style100, cmu or regex:<pattern>"
            ),
        })
    }

    /// The processed clips, a template clip on their skeleton, a description and the credit;
    /// the built-in synthetic set without --data.
    pub fn load(&self, seed: u64) -> Result<(Vec<ProcessedClip>, Clip, String, String)> {
        let Some(dir) = &self.data else {
            let clips = sets::synthetic_clips(24, seed)?;
            return Ok((
                clips,
                gpu_style::motion::synth::template_clip()?,
                format!("synthetic (24 clips per style, seed {seed})"),
                sets::SYNTH_CREDIT.into(),
            ));
        };
        let mapping = self.map.as_deref().map(read_mapping).transpose()?;
        let (entries, unmatched) = dataset::list_clips_and_unmatched(dir, &self.layout()?)?;
        for p in &unmatched {
            eprintln!(
                "skipped {}: its name does not match the {} layout",
                p.display(),
                self.layout
            );
        }
        anyhow::ensure!(
            !entries.is_empty(),
            "{}: no BVH clips match the {} layout",
            dir.display(),
            self.layout
        );
        let bar = super::progress::Progress::new(entries.len() as u64, "clips read");
        let ds = dataset::load_reporting(
            &entries,
            mapping.as_ref(),
            Some(&self.cache),
            gpu_style::motion::contact::LabelRule::parse(&self.labels)?,
            &|| bar.inc(1),
        )?;
        bar.finish();
        for s in &ds.skipped {
            eprintln!("skipped: {s}");
        }
        anyhow::ensure!(!ds.clips.is_empty(), "{}: no clip could be read", dir.display());
        eprintln!(
            "{} clips ({} from the cache) in {:.1} s, {} skipped",
            ds.clips.len(),
            ds.cache_hits,
            ds.seconds,
            ds.skipped.len() + unmatched.len()
        );
        let first = entries
            .iter()
            .find(|e| ds.clips.iter().any(|c| c.name == e.name))
            .expect("a loaded clip has an entry");
        let template = features::prepare(Clip::read(&first.path, mapping.as_ref())?).0;
        let credit = if self.layout == "bandai" {
            BANDAI_CREDIT.to_string()
        } else {
            format!("Trained on clips from {}", dir.display())
        };
        Ok((ds.clips, template, format!("{} ({})", dir.display(), self.layout), credit))
    }

    /// The clips as a contact set, or the synthetic set.
    pub fn contact_set(&self, seed: u64) -> Result<ContactSet> {
        let (clips, _, source, credit) = self.load(seed)?;
        Ok(ContactSet::from_processed(&clips, source, credit))
    }

    pub fn manifold_set(&self, seed: u64) -> Result<ManifoldSet> {
        let (clips, template, source, credit) = self.load(seed)?;
        Ok(ManifoldSet::new(clips, template, source, credit)?)
    }
}
