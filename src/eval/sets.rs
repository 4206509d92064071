//! The labelled sets that training and evaluation both read: train and test clips by the 9:1
//! split of `motion::dataset`, with the data's description and its credit. `ContactSet` holds
//! the hip signal and contacts that f_δ learns from; `ManifoldSet` the motion features of one
//! skeleton that the manifold learns from. Without data, both come from the built-in synthetic
//! set ([`synthetic_clips`]).
use crate::error::{Error, Result};
use crate::eval::contact_pr::ContactClip;
use crate::models::ContactNetConfig;
use crate::motion::clip::Clip;
use crate::motion::dataset::{self, ProcessedClip, Split};
use crate::motion::features::FEATURES_PER_JOINT;
use crate::motion::synth::{self, GaitParams, ALL_STYLES};
use crate::motion::windows::{window_starts, NormStats};
use crate::rng::Rng;

pub struct ContactSet {
    pub source: String,
    pub credit: String,
    pub train: Vec<ContactClip>,
    pub test: Vec<ContactClip>,
}

pub const BANDAI_CREDIT: &str = "Trained on the Bandai Namco Research Motion Dataset 2 (https://github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset), licensed CC BY-NC 4.0: non-commercial use only, with attribution.";
pub const SYNTH_CREDIT: &str =
    "Trained on gpu-style's own synthetic locomotion (gpu-style synth); no third-party data.";

impl ContactSet {
    pub fn from_processed(clips: &[ProcessedClip], source: String, credit: String) -> Self {
        let pick = |s: Split| {
            clips.iter().filter(|c| c.split == s).map(ContactClip::from_processed).collect()
        };
        ContactSet { source, credit, train: pick(Split::Train), test: pick(Split::Test) }
    }

    /// A set of test clips only (plain files, no dataset layout), described by where they
    /// came from.
    pub fn test_only(test: Vec<ContactClip>, from: &[std::path::PathBuf]) -> Self {
        let listed = from.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
        ContactSet {
            source: format!("{} clips from {listed}", test.len()),
            credit: String::new(),
            train: Vec::new(),
            test,
        }
    }

    /// The built-in set: `per_style` clips of each synthetic style (see [`synthetic_clips`]).
    pub fn synthetic(per_style: usize, seed: u64) -> Result<Self> {
        let clips = synthetic_clips(per_style, seed)?;
        Ok(Self::from_processed(
            &clips,
            format!("synthetic ({per_style} clips per style, seed {seed})"),
            SYNTH_CREDIT.into(),
        ))
    }

    /// Per-channel statistics of the net's input on the training clips, with their mirrored
    /// copies and, where training uses them, the reversed ones (a backward walk's facing
    /// channel is −1, far outside the forward clips' spread).
    pub fn input_norm(&self, config: &ContactNetConfig, reversed: &[ContactClip]) -> NormStats {
        let (c, signs) = (config.in_channels, config.input.mirror_signs());
        let mut rows: Vec<Vec<f32>> = Vec::new();
        for clip in self.train.iter().chain(reversed) {
            for r in config.input_rows(&clip.hip, clip.leg_cm, 1.0).chunks(c) {
                rows.push(r.iter().zip(signs).map(|(x, s)| x * s).collect());
                rows.push(r.to_vec());
            }
        }
        NormStats::compute(rows.iter().map(|r| r.as_slice()), c, 1)
    }
}

/// `per_style` clips of each synthetic style with varied speed, cadence and turning, 300 frames
/// each, through the same pipeline as real data: the built-in training set of every model.
pub fn synthetic_clips(per_style: usize, seed: u64) -> Result<Vec<ProcessedClip>> {
    let mut rng = Rng::new(seed);
    let mut clips = Vec::new();
    for style in ALL_STYLES {
        for k in 0..per_style {
            let mut p = GaitParams::for_style(style);
            p.speed *= rng.range(0.7, 1.3) as f64;
            p.cadence *= rng.range(0.85, 1.15) as f64;
            p.turn_rate = (rng.range(-25.0, 25.0) as f64).to_radians();
            let c = synth::generate(style, p, 300, rng.next_u64())?;
            let clip = Clip::from_bvh(&c.bvh, None, "synth")?;
            let name = format!("synth_{}_{k:03}.bvh", style.name());
            clips.push(dataset::process_clip(clip, &name, Some(style.name()), Some("walk".into())));
        }
    }
    Ok(clips)
}

pub struct ManifoldSet {
    pub source: String,
    pub credit: String,
    pub joints: usize,
    pub train: Vec<ProcessedClip>,
    pub test: Vec<ProcessedClip>,
    /// A clip on the set's skeleton (cm, 30 fps), for turning features back into rotations.
    pub template: Clip,
}

/// The clips split into train and test, all on a skeleton of `joints` joints, or the error
/// naming the first that is not (`what` needs one skeleton: "a manifold", "the generator").
pub fn split_on_one_skeleton(
    clips: Vec<ProcessedClip>,
    joints: usize,
    what: &str,
) -> Result<(Vec<ProcessedClip>, Vec<ProcessedClip>)> {
    if let Some(c) = clips.iter().find(|c| c.joints != joints) {
        return Err(Error::Invalid(format!(
            "clip {} has {} joints, the set's skeleton {joints}: {what} needs one skeleton",
            c.name, c.joints
        )));
    }
    Ok(clips.into_iter().partition(|c| c.split == Split::Train))
}

impl ManifoldSet {
    /// All clips must share one skeleton (the manifold's width is 12·J).
    pub fn new(
        clips: Vec<ProcessedClip>,
        template: Clip,
        source: String,
        credit: String,
    ) -> Result<Self> {
        let joints = template.skeleton.len();
        let (train, test) = split_on_one_skeleton(clips, joints, "a manifold")?;
        Ok(ManifoldSet { source, credit, joints, train, test, template })
    }

    /// A manifold of `features` per frame fits this set's skeleton (12 per joint), or the error
    /// naming both joint counts; `what`: "trained" or "evaluated", for the message.
    pub fn check_width(&self, features: usize, what: &str) -> Result<()> {
        let f = self.joints * FEATURES_PER_JOINT;
        if features == f {
            return Ok(());
        }
        Err(Error::Invalid(format!(
            "the manifold reads {features} features ({} joints) and {} has {} joints ({f} features): a manifold is {what} on clips of one skeleton, its own",
            features / FEATURES_PER_JOINT,
            self.source,
            self.joints
        )))
    }

    pub fn norms(&self) -> (NormStats, NormStats) {
        let f = self.joints * FEATURES_PER_JOINT;
        let motion = NormStats::compute(self.train.iter().flat_map(|c| c.motion.chunks(f)), f, 3);
        let hip = NormStats::compute(self.train.iter().flat_map(|c| c.hip.chunks(3)), 3, 1);
        (motion, hip)
    }
}

/// Windows [N, T, F] and [N, T, 3], normalised.
pub fn manifold_windows(
    clips: &[ProcessedClip],
    f: usize,
    t: usize,
    stride: usize,
    norms: &(NormStats, NormStats),
) -> (usize, Vec<f32>, Vec<f32>) {
    let (mut n, mut motion, mut hip) = (0, Vec::new(), Vec::new());
    for c in clips {
        for s in window_starts(c.frames, t, stride) {
            for fr in s..s + t {
                let mut m = c.motion[fr * f..(fr + 1) * f].to_vec();
                norms.0.normalise(&mut m);
                motion.extend(m);
                let mut h = c.hip[fr * 3..fr * 3 + 3].to_vec();
                norms.1.normalise(&mut h);
                hip.extend(h);
            }
            n += 1;
        }
    }
    (n, motion, hip)
}
