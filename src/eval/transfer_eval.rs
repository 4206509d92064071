//! `eval transfer`'s setup around [`transfer_table::evaluate`]: the held-out clips of a data
//! folder, the (content, style source) pairs, and the judges every row is measured by: the
//! generator's own f_δ (Table 5's contact rule) and the style classifier behind FMD and SA.
//! The CLI only parses the options and prints what these return.
use std::path::{Path, PathBuf};

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::eval::transfer_table::{self, Table};
use crate::models::bundle::{TransferConfig, TransferModels};
use crate::models::classifier::StyleClassifier;
use crate::models::contact_net::{self, ContactNet};
use crate::motion::clip::Clip;
use crate::motion::dataset::{self, Layout, Split};
use crate::motion::skeleton::RoleMapping;
use crate::motion::windows::NormStats;
use crate::nn::checkpoint::{self, CheckpointMeta};
use crate::rng::Rng;
use crate::transfer::{LatentOptions, LockSource, PreparedClip};

/// The shipped style classifier, used when no other is given and it is present.
pub const SHIPPED_CLASSIFIER: &str = "models/classifier_bandai.safetensors";

/// The clips a table is measured on, with each clip's style name (from the dataset layout).
pub struct HeldOut {
    pub clips: Vec<PreparedClip>,
    pub styles: Vec<Option<String>>,
}

impl HeldOut {
    /// The test split of `dir` (every clip with `all`), without clips shorter than one
    /// generator window (64 frames at 30 fps): each content is measured whole.
    pub fn read(
        dir: &Path,
        layout: &Layout,
        mapping: Option<&RoleMapping>,
        all: bool,
    ) -> Result<HeldOut> {
        let entries: Vec<_> = dataset::list_clips(dir, layout)?
            .into_iter()
            .filter(|e| all || dataset::split_of(&e.name) == Split::Test)
            .collect();
        if entries.is_empty() {
            return Err(Error::Invalid(format!("{}: no held-out clips", dir.display())));
        }
        let mut held = HeldOut { clips: Vec::new(), styles: Vec::new() };
        for e in &entries {
            let p = PreparedClip::new(&e.name, Clip::read(&e.path, mapping)?);
            if p.features.frames >= 64 {
                held.clips.push(p);
                held.styles.push(e.style.clone());
            }
        }
        if held.clips.is_empty() {
            return Err(Error::Invalid(format!(
                "{}: no held-out clip is 64 frames (at 30 fps) or longer",
                dir.display()
            )));
        }
        Ok(held)
    }

    /// `n` pairs (at most one per clip): clip c is the content once, with a style source drawn
    /// at random among the clips of another style (64 tries, then whichever was drawn).
    pub fn pairs(&self, n: usize, seed: u64) -> Vec<(usize, usize)> {
        let mut rng = Rng::new(seed);
        let count = self.clips.len();
        (0..n.min(count))
            .map(|c| {
                let mut s = rng.below(count);
                for _ in 0..64 {
                    if self.styles[s] != self.styles[c] {
                        break;
                    }
                    s = rng.below(count);
                }
                (c, s)
            })
            .collect()
    }
}

/// What every row is measured by: f_δ, as the generator was trained with it, and the style
/// classifier (FMD and SA), when there is one.
pub struct Judges<B: Backend> {
    contact_net: ContactNet<B>,
    contact_norm: NormStats,
    pub classifier: Option<Classifier<B>>,
}

pub struct Classifier<B: Backend> {
    pub path: PathBuf,
    pub net: StyleClassifier<B>,
    pub norm: NormStats,
    pub meta: CheckpointMeta,
}

impl<B: Backend> Judges<B> {
    /// f_δ named in `generator`'s metadata, and the classifier at `classifier` (or the shipped
    /// one where it is present).
    pub fn load(be: &B, generator: &Path, classifier: Option<&Path>) -> Result<Self> {
        let meta = checkpoint::read_meta(generator)?;
        let config: TransferConfig = serde_json::from_value(meta.config).map_err(|e| {
            Error::Invalid(format!("{}: bad generator config ({e})", generator.display()))
        })?;
        let (contact_net, contact_norm, _) =
            contact_net::load(be, &crate::shipped::locate(config.contact_net))?;
        let classifier_path = match classifier {
            Some(p) => Some(p.to_path_buf()),
            None => Some(crate::shipped::locate(SHIPPED_CLASSIFIER)).filter(|p| p.exists()),
        };
        let classifier = classifier_path
            .map(|path| {
                let (net, norm, meta) = crate::models::classifier::load(be, &path)?;
                Ok::<_, Error>(Classifier { path, net, norm, meta })
            })
            .transpose()?;
        Ok(Judges { contact_net, contact_norm, classifier })
    }

    /// The style names the classifier knows, in its output order.
    pub fn style_names(&self) -> Option<&[String]> {
        self.classifier.as_ref().map(|c| c.net.config.styles.as_slice())
    }

    /// `rows` of the table for generator `models` over `pairs` of `held`.
    #[allow(clippy::too_many_arguments)]
    pub fn measure(
        &self,
        be: &B,
        models: &TransferModels<B>,
        rows: &[(transfer_table::Factor, f32)],
        held: &HeldOut,
        pairs: &[(usize, usize)],
        foot_lock: Option<LockSource>,
        latent: LatentOptions,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<Table> {
        // the generator's own f_δ reads h in cm per frame: no body measure needed
        let f_delta = |hip: &[f32]| {
            contact_net::predict(be, &self.contact_net, &self.contact_norm, hip, 0.0, 1.0)
        };
        let probe_fn = |m: &[f32], frames: usize| match &self.classifier {
            Some(c) => crate::models::classifier::probe(be, &c.net, &c.norm, m, frames),
            None => Err(Error::Invalid("no style classifier".into())),
        };
        let clip_styles: Vec<Option<usize>> = match self.style_names() {
            Some(names) => held
                .styles
                .iter()
                .map(|s| s.as_ref().and_then(|s| names.iter().position(|x| x == s)))
                .collect(),
            None => Vec::new(),
        };
        let probe = self.style_names().map(|names| {
            (&probe_fn as transfer_table::StyleProbe, clip_styles.as_slice(), names.len())
        });
        transfer_table::evaluate(
            be,
            models,
            rows,
            &held.clips,
            pairs,
            &f_delta,
            probe,
            foot_lock,
            latent,
            progress,
        )
    }
}

/// For each target style that SA judged at least once, at style weight 1: the style, how many
/// transfers it got right of how many, and the most frequent wrong call with its count.
pub fn style_misses<'a>(
    table: &Table,
    names: &'a [String],
) -> Vec<(&'a str, usize, usize, Option<(&'a str, usize)>)> {
    let Some(confusion) = table
        .rows
        .iter()
        .find(|r| r.factor == transfer_table::Factor::Style && r.weight == 1.0)
        .and_then(|r| r.style_confusion.as_ref())
    else {
        return Vec::new();
    };
    names
        .iter()
        .zip(confusion)
        .enumerate()
        .filter_map(|(i, (name, counts))| {
            let total = counts.iter().sum::<usize>();
            if total == 0 {
                return None;
            }
            let wrong = (0..counts.len())
                .filter(|&p| p != i && counts[p] > 0)
                .max_by_key(|&p| counts[p])
                .map(|p| (names[p].as_str(), counts[p]));
            Some((name.as_str(), counts[i], total, wrong))
        })
        .collect()
}
