//! The main job: stylise a content clip. Style, contact timing and trajectory may each come from
//! another clip, each with a weight that interpolates between that source and the content's own
//! (Table 5's style, contact and trajectory interpolation).
//!
//! Clips of any length are cut into windows of the generator's T frames at 30 fps every T/2
//! frames (a content shorter than T is looped to one window and cut back after), the last aligned to the clip's end (`windows::cover`); each
//! window is stylised, and overlapping windows are blended with triangular weights
//! (`windows::blend_windows`) before the features are turned back into joint rotations. The
//! style code is the average over the windows covering the style clip. Style, contact and
//! trajectory sources shorter than a window, down to one frame, are looped; contact and
//! trajectory sources are read frame by frame beside the content (looped when shorter). The
//! output is written on the content clip's own skeleton and channel layout, in its own units,
//! at its own frame rate and length.
//!
//! Content, style and contact clips on another skeleton than the model's are retargeted onto
//! it from the model's reference pose (`motion::retarget`: ankles onto the mapped source ankles by IK,
//! so planted feet stay planted); a retargeted content's output is retargeted back onto the content's skeleton,
//! with the content's own frames as the reference poses, before it is written.
use std::borrow::Cow;
use std::sync::Arc;

use crate::backend::{expect_shape, Backend, TensorMeta};
use crate::error::{Error, Result};
use crate::models::bundle::TransferModels;
use crate::models::foot_slip::{FootHeights, FootSlip};
use crate::models::generator::Blend;
use crate::motion::clip::Clip;
use crate::motion::contact::{
    debounce, foot_contacts, foot_contacts_by, foot_joints, ContactThresholds, MIN_PHASE_FRAMES,
};
use crate::motion::features::{self, Features, Reconstruction, FEATURES_PER_JOINT};
use crate::motion::foot_lock::{
    clear_swing, drive_feet, level_feet_like, lock_feet, mean_hips_height, raise_body,
    resting_toe_height, StanceGeometry, Stands,
};
use crate::motion::retarget::retarget;
use crate::motion::windows::{
    blend_totals, blend_weight, blend_windows, cover, looped_rows, NormStats,
};

/// A clip ready for the generator: at 30 fps in cm with the floor at 0, its features, and what
/// it takes to put a result back where the input was.
#[derive(Clone)]
pub struct PreparedClip {
    pub name: String,
    pub clip: Clip,
    pub features: Features,
    /// cm per unit of the original file
    pub units_to_cm: f64,
    /// the floor height removed, in cm
    pub floor: f64,
    /// the original file's frame rate and frame count (the pipeline runs at 30 fps)
    pub file_fps: f64,
    pub file_frames: usize,
}

impl PreparedClip {
    pub fn new(name: &str, raw: Clip) -> PreparedClip {
        let (file_fps, file_frames) = (raw.fps, raw.frames());
        let (clip, poses, units, floor) = features::prepare(raw);
        let features = features::encode(&clip, &poses);
        PreparedClip {
            name: name.to_string(),
            clip,
            features,
            units_to_cm: units.scale,
            floor,
            file_fps,
            file_frames,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    pub style: f32,
    pub contact: f32,
    pub trajectory: f32,
    /// What is done to the generator's latent before its final decode.
    pub latent: LatentOptions,
    /// Which hip signal the output is decoded along and walks.
    pub path: PathSource,
    /// How a contact clip's timeline is laid over the content's length.
    pub contact_timing: ContactTiming,
}

/// What inference does to the generator's latent z before the final decode, neither in the
/// paper (both off there).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatentOptions {
    /// The share of z replaced by the manifold encoder's reading (μ) of the motion z decodes
    /// to ([`project_latent`]). It trades style strength for feet that follow the hip.
    pub projection: f32,
    /// Steps of [`refine_latent`], which holds the decoded feet still through the contact
    /// source's stances.
    pub refine_steps: u32,
    /// How firmly refinement holds the rest of the decoded motion to the unrefined decode.
    pub refine_hold: f32,
    /// How hard refinement lifts a foot that skims the floor while the contact source has it
    /// in the air.
    pub refine_lift: f32,
}

impl LatentOptions {
    /// ", latent re-encoded ×0.5, refined 10 steps at hold 15, lift 2" (empty for the paper's).
    pub fn describe(&self) -> String {
        let mut out = String::new();
        if self.projection > 0.0 {
            out += &format!(", latent re-encoded ×{}", self.projection);
        }
        if self.refine_steps > 0 {
            out += &format!(
                ", latent refined {} steps at hold {}, lift {}",
                self.refine_steps, self.refine_hold, self.refine_lift
            );
        }
        out
    }

    /// The paper's: z as the generator makes it.
    pub const PAPER: LatentOptions = LatentOptions { refine_steps: 0, ..Self::DEFAULT };
    /// `gpu-style transfer`'s: refined by [`REFINE_STEPS`] at [`REFINE_HOLD`] and
    /// [`REFINE_LIFT`].
    pub const DEFAULT: LatentOptions = LatentOptions {
        projection: 0.0,
        refine_steps: REFINE_STEPS,
        refine_hold: REFINE_HOLD,
        refine_lift: REFINE_LIFT,
    };
}

/// How a contact clip's timeline is laid over the content's length (contact control).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContactTiming {
    /// Stretched or squeezed to the content's length: the clip's whole pattern of steps, at
    /// its cadence times the ratio of the lengths.
    Warp,
    /// At the clip's own frame rate, looped or cut to the content's length: its cadence.
    Own,
}

impl ContactTiming {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "warp" => Ok(ContactTiming::Warp),
            "own" => Ok(ContactTiming::Own),
            other => Err(Error::Invalid(format!("unknown contact timing '{other}': warp or own"))),
        }
    }
}

/// The hip signal (root velocity and turn rate) an output is decoded along.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathSource {
    /// The sources' own: the content's, blended towards the trajectory clip's by the trajectory
    /// weight. The output then walks the trajectory source's path exactly (to the integration's
    /// rounding), and the manifold's decoder, queried with that hip, moves the legs to it.
    Source,
    /// The paper's: the hip the generator's trajectory CNN makes of that blend, which may
    /// drift from it (Table 5's XZ and Angle columns measure by how much).
    Generator,
}

impl PathSource {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "source" => Ok(PathSource::Source),
            "generator" => Ok(PathSource::Generator),
            other => {
                Err(Error::Invalid(format!("unknown path source '{other}': source or generator")))
            }
        }
    }
}

impl Weights {
    /// Each factor at its source's weight, the generator's latent and path as they are (the
    /// paper's: [`LatentOptions::PAPER`]).
    pub const fn new(style: f32, contact: f32, trajectory: f32) -> Self {
        Weights {
            style,
            contact,
            trajectory,
            latent: LatentOptions::PAPER,
            path: PathSource::Generator,
            contact_timing: ContactTiming::Warp,
        }
    }

    pub fn check(&self) -> Result<()> {
        for (name, w) in [
            ("style", self.style),
            ("contact", self.contact),
            ("trajectory", self.trajectory),
            ("projection", self.latent.projection),
        ] {
            if !(0.0..=1.0).contains(&w) || !w.is_finite() {
                return Err(Error::Invalid(format!("--{name}-weight {w} is outside [0, 1]")));
            }
        }
        for (name, w) in [("hold", self.latent.refine_hold), ("lift", self.latent.refine_lift)] {
            if !(w >= 0.0 && w.is_finite()) {
                return Err(Error::Invalid(format!(
                    "--refine-{name} {w} must be a finite number of at least 0"
                )));
            }
        }
        Ok(())
    }
}

/// The sources of one transfer; `None` takes the factor from the content.
pub struct Sources<'a> {
    pub content: &'a PreparedClip,
    pub style: &'a PreparedClip,
    pub contact: Option<&'a PreparedClip>,
    pub trajectory: Option<&'a PreparedClip>,
}

/// One clip's windows as the generator reads them (normalised), gathered before the forward
/// pass so that the windows of several clips can share one pass ([`transfer_many`]).
struct GeneratorInput {
    /// windows
    n: usize,
    starts: Vec<usize>,
    /// the content's frames, and the frames it was looped to (at least one window)
    frames: usize,
    looped_frames: usize,
    own_motion: Vec<f32>,
    own_hip: Vec<f32>,
    contact_motion: Vec<f32>,
    trajectory_hip: Vec<f32>,
    /// the style code, once per window
    style: Vec<f32>,
    /// whether the contact windows are the content's own (no contact clip)
    own_contact: bool,
    /// [2, looped frames]: 1 where the contact source's timeline has the foot down (for
    /// [`refine_latent`]; empty without refinement)
    planted: Vec<f32>,
    /// the content's own rig, where it is not the model's ([`WrittenRig`]; for
    /// [`refine_latent`]), shared with the [`OnModel`] it came from
    written: Option<Arc<WrittenRig>>,
    start: features::RootStart,
}

/// Checks the sources against the model and cuts them into the generator's windows.
fn generator_input<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    src: &Sources,
    written: Option<Arc<WrittenRig>>,
    w: Weights,
) -> Result<GeneratorInput> {
    w.check()?;
    let cfg = &m.generator.config;
    let (t, f) = (cfg.frames, cfg.features());
    for (role, c) in [
        ("content", Some(src.content)),
        ("style", Some(src.style)),
        ("contact", src.contact),
        ("trajectory", src.trajectory),
    ] {
        let Some(c) = c else { continue };
        if c.features.frames == 0 {
            return Err(Error::Invalid(format!("{role} clip {}: no frames", c.name)));
        }
        // the trajectory source only lends its hip signal, which any skeleton has
        if role != "trajectory" && c.features.joints * FEATURES_PER_JOINT != f {
            return Err(Error::Invalid(format!(
                "{role} clip {}: a {}-joint skeleton; the model was trained on {} joints and has no reference pose to retarget it from. Style, content and contact clips must be on the model's skeleton (trajectory clips may be on any), or the model needs a reference pose (`gpu-style set-reference`)",
                c.name,
                c.features.joints,
                f / FEATURES_PER_JOINT
            )));
        }
    }
    // a content shorter than the model's window is looped to one window, and cut back after
    let frames = src.content.features.frames;
    let content = looped_features(&src.content.features, frames.max(t));
    let starts = cover(content.frames, t);
    let n = starts.len();
    let (mnorm, hnorm) = (&m.norms.0, &m.norms.1);
    let hips = m.hips;
    // a window of a clip's motion (normalised, hips zeroed) or hip signal (normalised), read
    // beside the content's frames and looped when the source is shorter (style, contact and
    // trajectory clips of any length, down to one frame)
    let motion_window = |c: &Features, s: usize| -> Vec<f32> {
        let mut out = looped_rows(&c.motion, f, s, t);
        for row in out.chunks_mut(f) {
            mnorm.normalise(row);
            row[hips * FEATURES_PER_JOINT..(hips + 1) * FEATURES_PER_JOINT].fill(0.0);
        }
        out
    };
    let hip_window = |c: &Features, s: usize| -> Vec<f32> {
        let mut out = looped_rows(&c.hip, 3, s, t);
        for row in out.chunks_mut(3) {
            hnorm.normalise(row);
        }
        out
    };
    let (mut own_motion, mut own_hip, mut contact_motion, mut trajectory_hip) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for &s in &starts {
        own_motion.extend(motion_window(&content, s));
        own_hip.extend(hip_window(&content, s));
        contact_motion.extend(motion_window(src.contact.map_or(&content, |c| &c.features), s));
        trajectory_hip.extend(hip_window(src.trajectory.map_or(&content, |c| &c.features), s));
    }
    let planted = if w.latent.refine_steps > 0 {
        let timeline = contact_source_timeline(src, frames, w);
        (0..2)
            .flat_map(|foot| {
                let timeline = &timeline;
                (0..content.frames).map(move |f| if timeline[f % frames][foot] { 1.0 } else { 0.0 })
            })
            .collect()
    } else {
        Vec::new()
    };
    let style_code = clip_style_code(be, m, &src.style.features, &motion_window)?;
    let style = (0..n).flat_map(|_| style_code.iter().copied()).collect();
    // walking the sources' path, the output starts where that path does: the trajectory
    // clip's start, or the content's, blended by the trajectory weight
    let start = match (w.path, src.trajectory) {
        (PathSource::Source, Some(t)) => {
            let (a, b) = (src.content.features.start, t.features.start);
            let w = w.trajectory as f64;
            let turn = (b.yaw - a.yaw + std::f64::consts::PI)
                .rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            features::RootStart {
                position: std::array::from_fn(|i| {
                    a.position[i] + w * (b.position[i] - a.position[i])
                }),
                yaw: a.yaw + w * turn,
            }
        }
        _ => src.content.features.start,
    };
    Ok(GeneratorInput {
        n,
        starts,
        frames,
        looped_frames: content.frames,
        own_motion,
        own_hip,
        contact_motion,
        trajectory_hip,
        style,
        own_contact: src.contact.is_none(),
        planted,
        written,
        start,
    })
}

/// The contact source's timeline over the content's `frames` (30 fps): the content's own
/// contact labels, or with a contact clip at a contact weight above 0 contact control's
/// [`contact_timeline`] (what foot locking's default source puts the feet through).
fn contact_source_timeline(src: &Sources, frames: usize, w: Weights) -> Vec<[bool; 2]> {
    let labels = |c: &PreparedClip| foot_contacts(&c.clip.skeleton, &c.clip.poses());
    let content = labels(src.content);
    match src.contact.filter(|_| w.contact > 0.0) {
        Some(c) => contact_timeline(&content, &labels(c), frames, w.contact, w.contact_timing),
        None => content,
    }
}

/// Windows of one forward pass at most: bounds the pass's buffers on any device (the largest,
/// the attention scores, grow with windows × T²).
pub const MAX_WINDOWS_PER_PASS: usize = 64;

/// The generator over the windows of several clips, in passes of up to
/// [`MAX_WINDOWS_PER_PASS`] windows (a clip's windows stay in one pass): per clip, its
/// normalised (motion, hip) rows for each window. Windows do not interact in the generator, so a
/// clip's result does not depend on which clips share its pass.
fn generate<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    inputs: &[&GeneratorInput],
    w: Weights,
) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
    let (t, f) = (m.generator.config.frames, m.generator.config.features());
    let mut out = Vec::with_capacity(inputs.len());
    let mut first = 0;
    while first < inputs.len() {
        let mut last = first + 1;
        let mut n = inputs[first].n;
        while last < inputs.len() && n + inputs[last].n <= MAX_WINDOWS_PER_PASS {
            n += inputs[last].n;
            last += 1;
        }
        let pass = &inputs[first..last];
        let gather = |part: fn(&GeneratorInput) -> &Vec<f32>| -> Vec<f32> {
            pass.iter().flat_map(|i| part(i).iter().copied()).collect()
        };
        let own_motion = be.from_slice(&gather(|i| &i.own_motion), &[n, t, f])?;
        let own_hip = be.from_slice(&gather(|i| &i.own_hip), &[n, t, 3])?;
        let contact_t = be.from_slice(&gather(|i| &i.contact_motion), &[n, t, f])?;
        let traj_t = be.from_slice(&gather(|i| &i.trajectory_hip), &[n, t, 3])?;
        let code = gather(|i| &i.style);
        let style_t = be.from_slice(&code, &[n, code.len() / n])?;
        // with no contact clip, the contact "source" is the content itself, and any weight gives
        // the content's own code: weight 1 lets the generator read it once instead of twice
        let contact_weight = if pass.iter().all(|i| i.own_contact) { 1.0 } else { w.contact };
        let blend = Blend {
            style: (&style_t, w.style),
            contact: (&contact_t, contact_weight),
            trajectory: (&traj_t, w.trajectory),
        };
        let (generated, _) =
            m.generator.forward_blend(be, &own_motion, &own_motion, &own_hip, Some(&blend))?;
        let path = match w.path {
            // h = own + w·(trajectory − own), in the normalised space (an affine map of cm/frame)
            PathSource::Source => {
                be.add_scaled(&own_hip, &be.add_scaled(&traj_t, &own_hip, -1.0)?, w.trajectory)?
            }
            PathSource::Generator => generated.hip.clone(),
        };
        let motion = match &generated.motion {
            Some(direct) => direct.clone(),
            None => {
                let z = &generated.z;
                let mut z = reencoded_latent(be, &m.manifold, &path, z, w.latent.projection)?;
                if w.latent.refine_steps > 0 {
                    let clips: Vec<RefinedClip> = pass
                        .iter()
                        .map(|i| RefinedClip {
                            starts: &i.starts,
                            planted: &i.planted,
                            written: i.written.as_deref(),
                            start: i.start,
                        })
                        .collect();
                    z = refine_latent(be, m, &path, &z, &clips, &w.latent)?;
                }
                m.manifold.decode(be, &path, &z)?.0
            }
        };
        let (motion, hip) = (be.to_vec(&motion)?, be.to_vec(&path)?);
        let (mut motion_at, mut hip_at) = (0, 0);
        for i in pass {
            out.push((
                motion[motion_at..motion_at + i.n * t * f].to_vec(),
                hip[hip_at..hip_at + i.n * t * 3].to_vec(),
            ));
            motion_at += i.n * t * f;
            hip_at += i.n * t * 3;
        }
        first = last;
    }
    Ok(out)
}

/// One clip's generated windows, denormalised and blended back into its frames.
fn generated_features<B: Backend>(
    m: &TransferModels<B>,
    input: &GeneratorInput,
    (mut motion, mut hip): (Vec<f32>, Vec<f32>),
) -> Features {
    let (t, f) = (m.generator.config.frames, m.generator.config.features());
    for row in motion.chunks_mut(f) {
        m.norms.0.denormalise(row);
    }
    for row in hip.chunks_mut(3) {
        m.norms.1.denormalise(row);
    }
    let mut motion = blend_windows(&input.starts, input.looped_frames, t, f, &motion);
    let mut hip = blend_windows(&input.starts, input.looped_frames, t, 3, &hip);
    motion.truncate(input.frames * f);
    hip.truncate(input.frames * 3);
    Features {
        frames: input.frames,
        joints: f / FEATURES_PER_JOINT,
        motion,
        hip,
        start: input.start,
    }
}

/// The stylised content as features on the content's skeleton (cm, 30 fps).
pub fn stylise_features<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    src: &Sources,
    w: Weights,
) -> Result<Features> {
    stylise_on(be, m, src, None, w)
}

/// [`stylise_features`] of a content that will be written on `written`'s rig.
fn stylise_on<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    src: &Sources,
    written: Option<Arc<WrittenRig>>,
    w: Weights,
) -> Result<Features> {
    let input = generator_input(be, m, src, written, w)?;
    let generated = generate(be, m, &[&input], w)?.pop().expect("one result per input");
    Ok(generated_features(m, &input, generated))
}

/// `c` looped to `frames` frames (as it is when it already has that many or more).
fn looped_features(c: &Features, frames: usize) -> Features {
    if c.frames >= frames {
        return c.clone();
    }
    let width = c.motion.len() / c.frames;
    Features {
        frames,
        joints: c.joints,
        motion: looped_rows(&c.motion, width, 0, frames),
        hip: looped_rows(&c.hip, 3, 0, frames),
        start: c.start,
    }
}

/// The decoded motion (normalised) of (hip, z), with `share` of z replaced by the encoder's μ
/// of the motion z first decodes to: z' = z + share·(μ(D(h, z)) − z), then D(h, z').
///
/// Why: the generator's z for a style it did not see with this content lies off the set of
/// latents the encoder gives real clips, and there the decoder's legs do not follow the hip
/// (feet glide along with the body). The encoder maps any motion back into that set, so the
/// re-encoded latent decodes with feet that follow h, and the encoder reads the style back
/// only in part. Measured on the Bandai test split with the shipped generator (README):
/// share 0.5 lowered style 1.0's Fv from 1.05 to 0.89 cm a frame and its SA from 0.881 to
/// 0.844; share 1 gave the same Fv and SA 0.817.
pub fn project_latent<B: Backend>(
    be: &B,
    manifold: &crate::models::manifold::Manifold<B>,
    hip: &B::Tensor,
    z: &B::Tensor,
    share: f32,
) -> Result<B::Tensor> {
    Ok(manifold.decode(be, hip, &reencoded_latent(be, manifold, hip, z, share)?)?.0)
}

/// z' = z + share·(μ(D(h, z)) − z) of [`project_latent`]: z itself at share 0.
pub fn reencoded_latent<B: Backend>(
    be: &B,
    manifold: &crate::models::manifold::Manifold<B>,
    hip: &B::Tensor,
    z: &B::Tensor,
    share: f32,
) -> Result<B::Tensor> {
    if share == 0.0 {
        return Ok(z.clone());
    }
    let (y, _) = manifold.decode(be, hip, z)?;
    let (mu, _, _) = manifold.encode(be, &y)?;
    be.add_scaled(z, &be.add_scaled(&mu, z, -1.0)?, share)
}

/// One clip's windows in [`refine_latent`]'s batch, and what refinement reads over its frames.
pub struct RefinedClip<'a> {
    /// its windows' first frames; its windows follow those of the clips before it in the batch
    pub starts: &'a [usize],
    /// [2, frames] over the clip's frames (looped to at least one window): 1 where the contact
    /// source's timeline has the foot down
    pub planted: &'a [f32],
    /// the rig it will be written on, where that is not the model's
    pub written: Option<&'a WrittenRig>,
    /// where its root starts (the features' start)
    pub start: features::RootStart,
}

/// The decoded feet held still through the contact source's stances and kept off the floor
/// between them: `options.refine_steps` of Adam on the latent z (through the frozen decoder,
/// along `hip`) against the foot-planting term of each clip as it will be written
/// ([`clip_planting`]: its windows blended into its frames, each foot joint's mean slip over
/// the floor weighed by the larger of `planted` and Fv's height weight of the joint, its height
/// read as it will stand when written, on its own floor and on the content's own rig; the
/// weights held fixed, with the gradient through the height weight times
/// `options.refine_lift` where that weight is the larger, so a foot in the air that skims the
/// floor is lifted as well as slowed), plus `options.refine_hold` times the mean squared change
/// of the decoded motion from z's own decode (in the manifold's normalisation), so that only
/// what the feet need moves. `clips` lays out the batch's windows. Returns the refined z.
///
/// Why: the decoder's legs follow the hip only roughly for latents the generator makes, so a
/// planted foot creeps, and a swinging foot skims the floor (most of the slow styles' Fv).
/// Foot locking fixes the feet after the fact, by IK; this finds the nearest latent whose own
/// decode plants and lifts them, so the output stays a motion of the manifold. Measured on the
/// Bandai test split with the shipped generator (docs/results.md, "Latent refinement"): 10
/// steps at hold 15 and lift 2 lowered style 1.0's raw Fv from 0.72 to 0.42 cm a frame (the
/// held-out clips' own: 0.50) and raised contact P/R from 0.780 / 0.735 to 0.824 / 0.808, at
/// SA 0.890 → 0.872 and FMD 123 → 136; without the hold the style was lost (SA 0.60, FMD 257
/// on 30 pairs).
pub fn refine_latent<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    hip: &B::Tensor,
    z: &B::Tensor,
    clips: &[RefinedClip],
    options: &LatentOptions,
) -> Result<B::Tensor> {
    let (steps, hold, lift) = (options.refine_steps, options.refine_hold, options.refine_lift);
    let (n, t, f) = (hip.shape()[0], hip.shape()[1], m.generator.config.features());
    let windows: usize = clips.iter().map(|c| c.starts.len()).sum();
    expect_shape("latent refinement", "clips' windows", &[windows], &[n])?;
    for c in clips {
        let frames = c.planted.len() / 2;
        if c.planted.len() % 2 != 0 || c.starts.iter().any(|&s| s + t > frames) {
            return Err(Error::shape(
                "latent refinement",
                format!(
                    "{} planted values do not cover windows at {:?}",
                    c.planted.len(),
                    c.starts
                ),
            ));
        }
    }
    if t < 2 || clips.iter().all(|c| c.planted.iter().all(|&p| p == 0.0)) {
        return Ok(z.clone());
    }
    let feet = foot_joints(&m.skeleton);
    let slip = FootSlip::new(be, &m.skeleton, &m.norms.0, feet)?;
    let mut hip_cm = be.to_vec(hip)?;
    for row in hip_cm.chunks_mut(3) {
        m.norms.1.denormalise(row);
    }
    let shape = z.shape().to_vec();
    let mut latent = be.to_vec(z)?;
    let (mut mean, mut square) = (vec![0f32; latent.len()], vec![0f32; latent.len()]);
    // each clip's rows of the batch, path and blend weights: the same at every step
    let mut first = 0;
    let blends: Vec<ClipBlend> = clips
        .iter()
        .map(|c| {
            let rows = first * t..(first + c.starts.len()) * t;
            first += c.starts.len();
            let frames = c.planted.len() / 2;
            ClipBlend {
                // the windows read the same path where they overlap: the blend is that path
                hip: blend_windows(c.starts, frames, t, 3, &hip_cm[rows.start * 3..rows.end * 3]),
                totals: blend_totals(c.starts, frames, t),
                // the hold's gradient is a mean over the whole batch: each clip's term is
                // scaled by its share of the windows, so a clip's balance does not depend on
                // its pass-mates
                share: c.starts.len() as f32 / n as f32,
                rows,
            }
        })
        .collect();
    let mut unrefined: Option<B::Tensor> = None;
    for step in 1..=steps as i32 {
        let (y, cache) = m.manifold.decode(be, hip, &be.from_slice(&latent, &shape)?)?;
        let decoded = be.to_vec(&y)?;
        let mut d_decoded = vec![0f32; decoded.len()];
        for (c, b) in clips.iter().zip(&blends) {
            let rows = b.rows.start * f..b.rows.end * f;
            let (motion, d) = (&decoded[rows.clone()], &mut d_decoded[rows]);
            clip_planting(be, &slip, c, b, motion, &m.norms.0, (t, f), lift, d)?;
        }
        let mut dy = be.from_slice(&d_decoded, y.shape())?;
        match &unrefined {
            Some(y0) => dy = be.add(&dy, &be.mse_backward(&y, y0, hold)?)?,
            None => unrefined = Some(y),
        }
        let (_, dz) = m.manifold.decode_backward(be, &cache, &dy)?;
        let g = be.to_vec(&dz)?;
        if g.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite("latent refinement: a non-finite gradient".into()));
        }
        // Adam (β 0.9, 0.999) on the host: z is a few thousand numbers
        let (c1, c2) = (1.0 - 0.9f32.powi(step), 1.0 - 0.999f32.powi(step));
        for k in 0..latent.len() {
            mean[k] = 0.9 * mean[k] + 0.1 * g[k];
            square[k] = 0.999 * square[k] + 0.001 * g[k] * g[k];
            latent[k] -= REFINE_LEARNING_RATE * (mean[k] / c1) / ((square[k] / c2).sqrt() + 1e-8);
        }
    }
    be.from_slice(&latent, &shape)
}

/// One clip's place in [`refine_latent`]'s batch and what its blend needs at every step.
struct ClipBlend {
    /// its windows' rows of the batch (window-frames)
    rows: std::ops::Range<usize>,
    /// its path over its frames (cm/frame, rad/frame), blended as the motion is
    hip: Vec<f32>,
    /// each frame's total blend weight ([`blend_totals`])
    totals: Vec<f64>,
    /// its share of the batch's windows
    share: f32,
}

/// Adds to `d` [k, T, F] `blend.share` times the gradient against one clip's decoded windows
/// `motion` (normalised) of [`FootSlip::planting_by_contact`] on the clip as it will be
/// written: the windows blended into its frames ([`blend_windows`]), planted where
/// `clip.planted` says, heights read as the clip will stand when written: above its own floor,
/// and on another rig through [`WrittenRig::raised`].
/// The blend is linear, so each window gets the blend's gradient at each of its frames times
/// its share of that frame's blend weight.
///
/// Why the blend and not each window: neighbouring windows decode the same frames with feet
/// apart (a median 4.7 cm, 90th percentile 11 cm, on a held-out Bandai walk in the elderly
/// style), and the blend's weights move from one to the other through the overlap, so a foot
/// that stands still in each window slides in the output. Planting each window alone left that
/// slide; planting the blend removes it (that walk's raw Fv 0.34 → 0.28 cm a frame, against
/// the content's 0.21).
#[allow(clippy::too_many_arguments)]
fn clip_planting<B: Backend>(
    be: &B,
    slip: &FootSlip<B>,
    clip: &RefinedClip,
    blend: &ClipBlend,
    motion: &[f32],
    norm: &NormStats,
    (t, f): (usize, usize),
    lift: f32,
    d: &mut [f32],
) -> Result<()> {
    let frames = clip.planted.len() / 2;
    let blended = blend_windows(clip.starts, frames, t, f, motion);
    let raised = clip.written.map(|rig| {
        let mut motion = blended.clone();
        motion.chunks_mut(f).for_each(|row| norm.denormalise(row));
        let (joints, hip) = (f / FEATURES_PER_JOINT, blend.hip.clone());
        rig.raised(&Features { frames, joints, motion, hip, start: clip.start })
    });
    let heights = match &raised {
        Some(r) => FootHeights { raised: Some(r), own_floor: false },
        None => FootHeights { raised: None, own_floor: true },
    };
    let (_, g) = slip.planting_by_contact(
        be,
        &be.from_slice(&blended, &[1, frames, f])?,
        &blend.hip,
        clip.planted,
        heights,
        1.0,
        lift,
    )?;
    let g = be.to_vec(&g)?;
    for (i, &s) in clip.starts.iter().enumerate() {
        for k in 0..t {
            let share = blend.share * (blend_weight(k, t) / blend.totals[s + k]) as f32;
            let (to, from) = ((i * t + k) * f, (s + k) * f);
            for (o, g) in d[to..to + f].iter_mut().zip(&g[from..from + f]) {
                *o += share * g;
            }
        }
    }
    Ok(())
}

/// Adam's step on z in [`refine_latent`], against latents of a unit-order spread. The steps
/// stop before the hold's balance: on 30 held-out pairs at hold 5 (without the lift), 5, 10 and 20 steps gave Fv
/// 0.84, 0.81 and 0.88 (unrefined 1.31), SA 0.867, 0.867 and 0.900 (docs/results.md).
const REFINE_LEARNING_RATE: f32 = 0.1;

/// `transfer`'s default refinement: [`refine_latent`]'s steps, hold and lift. Chosen on 30
/// held-out pairs, then the whole Bandai test split and the README's 15 pairs
/// (docs/results.md): at lift 1 to 2 and hold 10 to 15, SA stayed at 0.881 and FMD within 3
/// of planting alone at hold 5, and Fv fell from 0.60 to 0.42–0.47; of those, lift 2 at hold
/// 15 left the lowest raw Fv on the 15 pairs. Lift 1.5 at hold 10, and lift 0.3 at hold 5,
/// cost SA (0.853, 0.844).
pub const REFINE_STEPS: u32 = 10;
pub const REFINE_HOLD: f32 = 15.0;
pub const REFINE_LIFT: f32 = 2.0;

/// The style clip's code: the style encoder's time-averaged code of every window covering the
/// clip, averaged, so the whole clip sets the style rather than one window of it (the encoder
/// saw single windows in training, and any one window's code is a noisy reading of the clip's
/// style). `window(clip, start)` is a normalised, hips-zeroed window, looped where the clip is
/// shorter: a style clip shorter than one window is read as that one looped window.
fn clip_style_code<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    style: &Features,
    window: &dyn Fn(&Features, usize) -> Vec<f32>,
) -> Result<Vec<f32>> {
    let (t, f) = (m.generator.config.frames, m.generator.config.features());
    let starts = cover(style.frames.max(t), t);
    let mut sum = vec![0f32; m.generator.config.code_width()];
    // a bounded number of windows at a time, so a long style clip stays inside the device's
    // buffer limits
    for chunk in starts.chunks(STYLE_WINDOWS_PER_PASS) {
        let windows: Vec<f32> = chunk.iter().flat_map(|&s| window(style, s)).collect();
        let (code, _) =
            m.generator.style_code(be, &be.from_slice(&windows, &[chunk.len(), t, f])?)?;
        for row in be.to_vec(&code)?.chunks(sum.len()) {
            sum.iter_mut().zip(row).for_each(|(a, b)| *a += b);
        }
    }
    Ok(sum.into_iter().map(|x| x / starts.len() as f32).collect())
}

/// Style windows encoded in one pass by [`clip_style_code`].
const STYLE_WINDOWS_PER_PASS: usize = 64;

/// Features back to a clip on the content's skeleton, in the content file's units, floor and
/// channel layout (at 30 fps), without foot locking.
pub fn to_content_clip(content: &PreparedClip, f: &Features, method: Reconstruction) -> Clip {
    back_onto_content(content, decode_cm(content, f, method))
}

/// A clip in cm at 30 fps with the floor at 0 put back at the content file's floor, units,
/// frame rate and frame count, so that it lines up with the content on a timeline.
fn in_content_units(content: &PreparedClip, mut clip: Clip) -> Clip {
    clip.to_file_units(content.floor, content.units_to_cm);
    clip.resample_to_file(content.file_fps, content.file_frames)
}

/// The clip on the model's skeleton: itself when it is on it (or when the model has no
/// reference pose to retarget from, which `stylise_features` then reports), else retargeted.
pub fn onto_model<'a, B: Backend>(
    m: &TransferModels<B>,
    clip: &'a PreparedClip,
) -> Cow<'a, PreparedClip> {
    match &m.reference {
        Some(reference) if reference.skeleton.names != clip.clip.skeleton.names => {
            Cow::Owned(PreparedClip::new(
                &format!("{} (retargeted)", clip.name),
                retarget(&clip.clip, reference),
            ))
        }
        _ => Cow::Borrowed(clip),
    }
}

/// Features back to joint rotations on the content's skeleton as the pipeline measures them:
/// cm, 30 fps, floor at 0.
pub fn decode_cm(content: &PreparedClip, f: &Features, method: Reconstruction) -> Clip {
    features::decode(f, &content.clip, method)
}

/// Contact control, for any contact weight above 0: the feet are driven
/// ([`drive_feet`]) through [`blend_timelines`] of the content's contact labels and the contact
/// clip's (each `motion::contact::foot_contacts`, phases under [`MIN_PHASE_FRAMES`] already
/// cleared; the clip's time-warped to the output's length, or at its own rate:
/// [`ContactTiming`]), at the weight. The generator's contact code
/// alone does not carry a contact clip's timing over (an output stance of 0.43 against the
/// clips' 0.52 on held-out Bandai walks, and its contact changes matched with P/R 0.08 / 0.12).
/// At weight 0 the feet are locked through the lock source's contacts, as without a contact
/// clip.
pub fn contact_timeline(
    content: &[[bool; 2]],
    contact: &[[bool; 2]],
    frames: usize,
    weight: f32,
    timing: ContactTiming,
) -> Vec<[bool; 2]> {
    let theirs = match timing {
        ContactTiming::Warp => time_warp(contact, frames),
        ContactTiming::Own if !contact.is_empty() => {
            let looped: Vec<[bool; 2]> = (0..frames).map(|t| contact[t % contact.len()]).collect();
            debounce(&looped, MIN_PHASE_FRAMES)
        }
        ContactTiming::Own => vec![[false; 2]; frames],
    };
    blend_timelines(&time_warp(content, frames), &theirs, weight as f64)
}

/// Two contact timelines of one length blended at `w` (0: `a`, 1: `b`), per foot, through the
/// gait phase: each timeline's phase counts its foot's touchdowns (1 a cycle, linear between
/// them, the mean cycle beyond the first and last), and within a cycle the foot is down for
/// its cycle's share of stance. The blend's phase and stance share are the weighted means of
/// the two, so a weight halfway between a 4-step and a 6-step timeline steps 5 times, with a
/// stance share halfway between. A foot with fewer than two touchdowns in either timeline has
/// no phase to blend: it takes the nearer timeline's. Phases shorter than
/// [`MIN_PHASE_FRAMES`] are cleared.
pub fn blend_timelines(a: &[[bool; 2]], b: &[[bool; 2]], w: f64) -> Vec<[bool; 2]> {
    let n = a.len().min(b.len());
    let w = w.clamp(0.0, 1.0);
    let mut out = vec![[false; 2]; n];
    for k in 0..2 {
        let (pa, pb) = (GaitPhase::of(&a[..n], k), GaitPhase::of(&b[..n], k));
        for t in 0..n {
            out[t][k] = match (&pa, &pb) {
                (Some(pa), Some(pb)) if w > 0.0 && w < 1.0 => {
                    let (fa, da) = pa.at(t as f64);
                    let (fb, db) = pb.at(t as f64);
                    let phase = (1.0 - w) * fa + w * fb;
                    phase - phase.floor() < (1.0 - w) * da + w * db
                }
                _ => {
                    if w < 0.5 {
                        a[t][k]
                    } else {
                        b[t][k]
                    }
                }
            };
        }
    }
    debounce(&out, MIN_PHASE_FRAMES)
}

/// One foot's gait phase through a contact timeline: its touchdowns, and each cycle's share of
/// stance (from a touchdown to the lift-off before the next).
struct GaitPhase {
    touchdowns: Vec<f64>,
    stance_share: Vec<f64>,
    /// the mean cycle and stance share, for the frames before the first touchdown and after
    /// the last
    period: f64,
    mean_share: f64,
}

impl GaitPhase {
    fn of(c: &[[bool; 2]], k: usize) -> Option<GaitPhase> {
        let touchdowns: Vec<usize> = (1..c.len()).filter(|&t| c[t][k] && !c[t - 1][k]).collect();
        if touchdowns.len() < 2 {
            return None;
        }
        let stance_share: Vec<f64> = touchdowns
            .windows(2)
            .map(|w| {
                let down = (w[0]..w[1]).take_while(|&t| c[t][k]).count();
                down as f64 / (w[1] - w[0]) as f64
            })
            .collect();
        let last = touchdowns.len() - 1;
        Some(GaitPhase {
            period: (touchdowns[last] - touchdowns[0]) as f64 / last as f64,
            mean_share: stance_share.iter().sum::<f64>() / stance_share.len() as f64,
            touchdowns: touchdowns.iter().map(|&t| t as f64).collect(),
            stance_share,
        })
    }

    /// (phase, the stance share of its cycle) at frame `t`.
    fn at(&self, t: f64) -> (f64, f64) {
        let (td, share) = (&self.touchdowns, &self.stance_share);
        let (last, period, mean_share) = (td.len() - 1, self.period, self.mean_share);
        if t < td[0] {
            return ((t - td[0]) / period, mean_share);
        }
        if t >= td[last] {
            return (last as f64 + (t - td[last]) / period, mean_share);
        }
        let i = td.windows(2).position(|w| t < w[1]).unwrap_or(last - 1);
        (i as f64 + (t - td[i]) / (td[i + 1] - td[i]), share[i])
    }
}

/// `c` stretched or squeezed to `frames` frames (nearest frame).
pub fn time_warp(c: &[[bool; 2]], frames: usize) -> Vec<[bool; 2]> {
    if c.is_empty() {
        return vec![[false; 2]; frames];
    }
    (0..frames)
        .map(|f| {
            if frames < 2 {
                c[0]
            } else {
                c[((f as f64 * (c.len() - 1) as f64 / (frames - 1) as f64).round() as usize)
                    .min(c.len() - 1)]
            }
        })
        .collect()
}

/// Which contact timeline foot locking puts each foot through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LockSource {
    /// The contact source's own contact labels: the content's, or with a contact clip and a
    /// contact weight above 0 its timeline blended with the content's ([`contact_timeline`]).
    /// The timing Eq. 3 trains the output towards, read from the clip that sets it instead of
    /// from the output (the default).
    ContactSource,
    /// The contacts the frozen f_δ reads from the output's hip signal: the timing Eq. 3 trains.
    ContactNet,
    /// The decoded feet's own near-contacts: the contact labels with a looser speed,
    /// [`LOCK_SPEED_CM_PER_S`], which lets a foot that the decoder nearly planted be pinned.
    Decoded,
    /// Either of the two.
    Either,
}

/// The speed under which [`LockSource::Decoded`] counts a decoded foot as planted: 45 cm/s,
/// half again the contact labels' 30 cm/s.
pub const LOCK_SPEED_CM_PER_S: f64 = 1.5 * ContactThresholds::PHYSICAL.speed_cm_per_s;

impl LockSource {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "contact-source" => Ok(LockSource::ContactSource),
            "contact-net" => Ok(LockSource::ContactNet),
            "decoded" => Ok(LockSource::Decoded),
            "either" => Ok(LockSource::Either),
            other => Err(Error::Invalid(format!(
                "unknown foot-lock source '{other}': contact-source, contact-net, decoded or either"
            ))),
        }
    }

    /// The contacts to lock `decoded` (cm, floor at 0) through, phases under 3 frames cleared;
    /// `content`: the content's contact labels; `of_hip` gives f_δ's contacts of the output hip
    /// signal when this source needs them.
    pub fn contacts(
        self,
        decoded: &Clip,
        content: &[[bool; 2]],
        of_hip: impl FnOnce() -> Result<Vec<[bool; 2]>>,
    ) -> Result<Vec<[bool; 2]>> {
        let near = || {
            foot_contacts_by(
                &decoded.skeleton,
                &decoded.poses(),
                &ContactThresholds {
                    speed_cm_per_s: LOCK_SPEED_CM_PER_S,
                    ..ContactThresholds::PHYSICAL
                },
            )
        };
        let contacts = match self {
            LockSource::ContactSource => time_warp(content, decoded.frames()),
            LockSource::ContactNet => of_hip()?,
            LockSource::Decoded => near(),
            LockSource::Either => {
                of_hip()?.iter().zip(near()).map(|(a, b)| [a[0] || b[0], a[1] || b[1]]).collect()
            }
        };
        Ok(debounce(&contacts, 3))
    }

    /// The timeline the feet of `decoded` (cm, floor at 0) are put through: with a contact
    /// clip's labels (`contact`) at a contact weight above 0, contact control's
    /// [`contact_timeline`]; otherwise [`Self::contacts`].
    pub fn timeline(
        self,
        decoded: &Clip,
        content: &[[bool; 2]],
        contact: Option<&[[bool; 2]]>,
        w: Weights,
        of_hip: impl FnOnce() -> Result<Vec<[bool; 2]>>,
    ) -> Result<LockTimeline> {
        Ok(match contact.filter(|_| w.contact > 0.0) {
            Some(c) => LockTimeline {
                contacts: contact_timeline(
                    content,
                    c,
                    decoded.frames(),
                    w.contact,
                    w.contact_timing,
                ),
                is_contents: false,
            },
            None => LockTimeline {
                contacts: self.contacts(decoded, content, of_hip)?,
                is_contents: self == LockSource::ContactSource,
            },
        })
    }
}

/// The contact timeline foot locking puts the feet through ([`LockSource::timeline`]).
pub struct LockTimeline {
    pub contacts: Vec<[bool; 2]>,
    /// the content's own labels, phase for phase: each phase stands the foot where the
    /// content's stands ([`Stands::Of`]), not at the content's mean stance
    pub is_contents: bool,
}

/// Foot locking's last step, on the content's own skeleton (so that the feet the user gets
/// change contact where the timeline does, not where a retargeting moves them): each foot
/// stands through `timeline`'s phases and swings between them by the content's own stance and
/// swing (`geometry`, [`drive_feet`]), the body's mean hips height kept near
/// `hips_height_cm` ([`path_hips_height`]): where the timeline is the content's own, each phase
/// stands where the content's foot stands in it relative to the body (`content_poses`, frame
/// for frame: a wide stance stays wide, a boxer's shuffle stays where it was); otherwise at the
/// content's mean mid-stance place. A content with a foot never down has no stance to copy;
/// its feet are pinned where decoded ([`lock_feet`]), the swings first cleared at the
/// content's `toe_rest` ([`clear_swing`]).
///
/// Why driven, not pinned where the decoded feet are: a pin holds a foot where the network put
/// it, so a phase that falls where the decoded foot still moves drags it, and a decoded foot
/// that barely touches down is pinned in the air. Pinned through f_δ of the output hip, 15
/// held-out pairs' worst Fv was 1.53× the content's (Bandai) and 1.33× (CMU rig), and the
/// feet stood for 0.42 and 0.37 of the frames against the content's 0.48 and 0.47. Driven at
/// the content's mean stance: median 0.32× and 0.22× (worst 0.72× and 0.36×); at each phase's
/// own: 0.32× and 0.17× (worst 0.59× and 0.25×), with stance the content's.
pub fn put_feet(
    clip: &mut Clip,
    content_poses: &[crate::motion::clip::Pose],
    timeline: &LockTimeline,
    geometry: Option<&StanceGeometry>,
    toe_rest: Option<f64>,
    hips_height_cm: Option<f64>,
) {
    let contacts = &timeline.contacts;
    match geometry {
        Some(g) if timeline.is_contents => {
            drive_feet(clip, contacts, g, Stands::Of(content_poses), hips_height_cm)
        }
        Some(g) => drive_feet(clip, contacts, g, Stands::Mean, hips_height_cm),
        None => {
            if let Some(rest) = toe_rest {
                clear_swing(clip, contacts, rest);
            }
            lock_feet(clip, contacts, None);
        }
    }
}

/// The mean hips height (cm above the floor) the output keeps on the content's rig: the
/// content's (`content_hips`, its [`mean_hips_height`]), moved at the trajectory weight
/// towards the trajectory clip's (with its mean hips height), scaled to the content's legs ("a
/// crouch stays a crouch", with the path).
pub fn path_hips_height(
    content: &PreparedClip,
    content_hips: f64,
    trajectory: Option<(&PreparedClip, f64)>,
    w: Weights,
) -> f64 {
    match trajectory {
        Some((t, hips)) if w.trajectory > 0.0 => {
            let scale = content.clip.skeleton.leg_length() / t.clip.skeleton.leg_length().max(1e-9);
            content_hips + (hips * scale - content_hips) * w.trajectory as f64
        }
        _ => content_hips,
    }
}

/// The output's contact timing as the frozen f_δ reads it from the output hip signal (the
/// signal Eq. 3 trains).
pub fn output_contacts<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    f: &Features,
) -> Result<Vec<[bool; 2]>> {
    // the generator's f_δ reads h in cm per frame (`TransferModels::assemble` checks), so it
    // needs no body measure: 0 stands for none. An output shorter than f_δ's widest kernel is
    // read looped, and cut back.
    let need = m.contact_net.config.min_clip_frames() + 1;
    let hip = if f.frames < need { looped_rows(&f.hip, 3, 0, need) } else { f.hip.clone() };
    let mut contacts =
        crate::models::contact_net::predict(be, &m.contact_net, &m.contact_norm, &hip, 0.0, 1.0)?;
    contacts.truncate(f.frames);
    Ok(contacts)
}

/// The rig a retargeted content's output is written on, for reading the decoded feet as they
/// will stand there ([`WrittenRig::raised`]).
pub struct WrittenRig {
    /// the content on its own rig (cm, 30 fps, floor at 0)
    own: PreparedClip,
    own_poses: Vec<crate::motion::clip::Pose>,
    /// the content retargeted onto the model's skeleton: the decoder's template
    on_model: Clip,
}

impl WrittenRig {
    pub fn new(own: &PreparedClip, on_model: &Clip) -> WrittenRig {
        WrittenRig { own_poses: own.clip.poses(), own: own.clone(), on_model: on_model.clone() }
    }

    /// [frames, 4]: how much higher each foot joint (left ankle, left toe, right ankle, right
    /// toe) of `f` (features on the model's skeleton, cm) stands above the floor of the raw
    /// output as written on the content's rig ([`raw_on_content_rig`]) than above y = 0 on the
    /// model's skeleton.
    ///
    /// Why frame by frame: retargeting moves each foot joint by an amount that changes with the
    /// foot's pitch. A Bandai walk carried onto CMU's rig (the right leg 2% longer) stands its
    /// right toe level with the model skeleton's at stance, but in the swing, with the toe
    /// pitched down, that toe passes lower there: the carried walk's own Fv is almost all that
    /// toe's on CMU's rig (0.33 cm a frame) and little of it on the model's skeleton (0.04).
    /// One offset per joint, read at stance, lifted each swing where the model's skeleton has
    /// it, not where the output's will be (6 CMU-rig pairs, raw Fv / content: median 1.40×,
    /// worst 1.76×; read frame by frame, 1.26× and 1.72×).
    pub fn raised(&self, f: &Features) -> Vec<f32> {
        let decoded = features::decode(f, &self.on_model, Reconstruction::Rotation);
        let model_poses = decoded.poses();
        let written = raw_on_content_rig(&self.own, &self.own_poses, decoded);
        let poses = written.poses();
        let (own_feet, model_feet) =
            (foot_joints(&written.skeleton), foot_joints(&self.on_model.skeleton));
        (0..f.frames)
            .flat_map(|t| {
                let (a, b) = (&poses[t], &model_poses[t]);
                (0..4).map(move |k| {
                    (a.positions[own_feet[k]].y - b.positions[model_feet[k]].y) as f32
                })
            })
            .collect()
    }
}

/// The sources of one transfer on the model's skeleton: retargeted from its reference pose
/// where they are on another, and the trajectory scaled to match.
struct OnModel<'a> {
    content: Cow<'a, PreparedClip>,
    style: Cow<'a, PreparedClip>,
    contact: Option<Cow<'a, PreparedClip>>,
    trajectory: Option<Cow<'a, PreparedClip>>,
    /// the content's own rig, where it is retargeted to the model's (shared, not copied, by
    /// the generator inputs made from these sources)
    written: Option<Arc<WrittenRig>>,
}

impl<'a> OnModel<'a> {
    fn new<B: Backend>(m: &TransferModels<B>, src: &Sources<'a>) -> OnModel<'a> {
        let (content, style) = (onto_model(m, src.content), onto_model(m, src.style));
        let contact = src.contact.map(|c| onto_model(m, c));
        // a trajectory source lends its path in cm; a retargeted content's output is scaled back
        // by the legs' ratio on its way home, so the path is scaled into the model's body first,
        // and the output walks the source's path in cm
        let trajectory = match (&content, src.trajectory, &m.reference) {
            (Cow::Owned(_), Some(t), Some(reference)) => {
                let scale = (reference.skeleton.leg_length()
                    / src.content.clip.skeleton.leg_length().max(1e-9))
                    as f32;
                let mut scaled = t.clone();
                for row in scaled.features.hip.chunks_mut(3) {
                    row[0] *= scale;
                    row[1] *= scale;
                }
                scaled.features.start.position[0] *= scale as f64;
                scaled.features.start.position[2] *= scale as f64;
                Some(Cow::Owned(scaled))
            }
            (_, t, _) => t.map(Cow::Borrowed),
        };
        let written = match &content {
            Cow::Owned(on_model) => Some(Arc::new(WrittenRig::new(src.content, &on_model.clip))),
            Cow::Borrowed(_) => None,
        };
        OnModel { content, style, contact, trajectory, written }
    }

    fn sources(&self) -> Sources<'_> {
        Sources {
            content: &self.content,
            style: &self.style,
            contact: self.contact.as_deref(),
            trajectory: self.trajectory.as_deref(),
        }
    }
}

/// The stylised features turned into the output clip: decoded, its feet locked, and put back
/// onto the content's skeleton and units.
fn finish_clip<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    src: &Sources,
    on: &OnModel,
    f: Features,
    w: Weights,
    method: Reconstruction,
    foot_lock: Option<LockSource>,
) -> Result<Clip> {
    if f.motion.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite("the generator produced non-finite motion features".into()));
    }
    let out = decode_cm(&on.content, &f, method);
    let Some(source) = foot_lock else {
        let raw = raw_on_content_rig(src.content, &src.content.clip.poses(), out);
        return Ok(in_content_units(src.content, raw));
    };
    let (skeleton, poses) = (&src.content.clip.skeleton, src.content.clip.poses());
    let contact = src
        .contact
        .filter(|_| w.contact > 0.0)
        .map(|c| foot_contacts(&c.clip.skeleton, &c.clip.poses()));
    let trajectory = src.trajectory.filter(|_| w.trajectory > 0.0).map(|t| {
        let hips = mean_hips_height(&t.clip.skeleton, &t.clip.poses());
        (t, hips)
    });
    let hips_height =
        path_hips_height(src.content, mean_hips_height(skeleton, &poses), trajectory, w);
    let timeline =
        source.timeline(&out, &foot_contacts(skeleton, &poses), contact.as_deref(), w, || {
            output_contacts(be, m, &f)
        })?;
    let mut on_content = onto_content_rig(src.content, out);
    let geometry = StanceGeometry::of(skeleton, &poses);
    put_feet(
        &mut on_content,
        &poses,
        &timeline,
        geometry.as_ref(),
        resting_toe_height(skeleton, &poses),
        Some(hips_height),
    );
    Ok(in_content_units(src.content, on_content))
}

/// A raw output decoded on the model's skeleton (cm, 30 fps, floor at 0) as `transfer` writes
/// it on the content's rig: retargeted there, its feet set level as the content's stand
/// (`content_poses`, [`level_feet_like`]) and put on the content's floor ([`onto_own_floor`]).
fn raw_on_content_rig(
    content: &PreparedClip,
    content_poses: &[crate::motion::clip::Pose],
    decoded: Clip,
) -> Clip {
    let mut raw = onto_content_rig(content, decoded);
    level_feet_like(&mut raw, content_poses);
    onto_own_floor(&mut raw);
    raw
}

/// A raw output (cm, the content's floor at 0) moved up or down as a whole so that its own
/// floor, found as any clip's is ([`Clip::floor_height`]), lies on the content's.
///
/// Why: without foot locking nothing else puts the decoded body on the floor, and the
/// decoder's floor is not the content's: refined raw outputs stood 0.4–0.6 cm above it
/// (held-out Bandai walks), a floor offset the content does not have, and one that any measure
/// which finds the floor from the clip takes away before it counts the skating feet.
pub fn onto_own_floor(clip: &mut Clip) {
    let mut poses = clip.poses();
    let floor = clip.floor_height(&poses);
    if floor.is_finite() && floor != 0.0 {
        raise_body(clip, &mut poses, -floor);
    }
}

/// Stylise and return the clip (see the module's docs); `foot_lock` pins the feet during the
/// contacts of that source.
pub fn transfer<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    src: &Sources,
    w: Weights,
    method: Reconstruction,
    foot_lock: Option<LockSource>,
) -> Result<Clip> {
    let on = OnModel::new(m, src);
    let f = stylise_on(be, m, &on.sources(), on.written.clone(), w)?;
    finish_clip(be, m, src, &on, f, w, method, foot_lock)
}

/// [`transfer`] of several source sets through one model, their windows sharing the
/// generator's passes (a library's clips go through in far fewer, larger passes). Each result
/// is the one `transfer` gives for that set alone; a set that fails fails alone.
pub fn transfer_many<B: Backend>(
    be: &B,
    m: &TransferModels<B>,
    sets: &[Sources],
    w: Weights,
    method: Reconstruction,
    foot_lock: Option<LockSource>,
) -> Vec<Result<Clip>> {
    let on: Vec<OnModel> = sets.iter().map(|s| OnModel::new(m, s)).collect();
    let inputs: Vec<Result<GeneratorInput>> =
        on.iter().map(|o| generator_input(be, m, &o.sources(), o.written.clone(), w)).collect();
    let ready: Vec<&GeneratorInput> = inputs.iter().filter_map(|i| i.as_ref().ok()).collect();
    let mut generated = match generate(be, m, &ready, w) {
        Ok(g) => g.into_iter().map(Ok).collect::<Vec<_>>(),
        // a pass that failed as a whole (a device error): each set alone, so that the error
        // lands on the set that causes it
        Err(_) => ready
            .iter()
            .map(|i| generate(be, m, &[*i], w).map(|mut g| g.pop().expect("one result per input")))
            .collect(),
    }
    .into_iter();
    sets.iter()
        .zip(&on)
        .zip(inputs)
        .map(|((src, on), input)| {
            let input = input?;
            let g = generated.next().expect("one result per ready input")?;
            finish_clip(be, m, src, on, generated_features(m, &input, g), w, method, foot_lock)
        })
        .collect()
}

/// A decoded clip (cm, 30 fps, floor at 0) written as the content file was: retargeted back
/// onto the content's skeleton when it is on another (the content's own frames as the
/// reference poses), then in the content file's floor, units, frame rate and frame count.
pub fn back_onto_content(content: &PreparedClip, decoded: Clip) -> Clip {
    in_content_units(content, onto_content_rig(content, decoded))
}

/// The first half of [`back_onto_content`]: the decoded clip on the content's skeleton, still
/// in cm at 30 fps with the floor at 0.
fn onto_content_rig(content: &PreparedClip, decoded: Clip) -> Clip {
    if decoded.skeleton.names == content.clip.skeleton.names {
        keep_root_convention(decoded, &content.clip)
    } else {
        retarget(&decoded, &content.clip)
    }
}

/// A joint above the hips moving less than this over a whole clip (cm) holds still there.
pub const STILL_ROOT_CM: f64 = 1.0;

/// The content's convention for the joints above the hips, on a clip decoded onto its
/// skeleton. Where the content holds such a joint still (Bandai's `joint_Root` stays at the
/// origin while `Hips` carries the motion, as game engines' root-motion setups expect), the
/// output holds it at the content's first-frame pose too, and the hips take the whole motion
/// through their own channels; a content whose root moves is left as decoded. Only done when
/// the content's hips have position channels to carry it.
fn keep_root_convention(mut out: Clip, content: &Clip) -> Clip {
    use crate::motion::bvh::Channel;
    let s = &content.skeleton;
    let hips = s.role(crate::motion::skeleton::Role::Hips);
    if !content.layout.get(hips).is_some_and(|j| j.channels.contains(&Channel::Xposition))
        || content.frames() == 0
    {
        return out;
    }
    let above = s.above_hips();
    let poses = content.poses();
    let still = |j: usize| {
        poses.iter().all(|p| {
            (p.positions[j] - poses[0].positions[j]).length() < STILL_ROOT_CM
                && p.rotations[j].angle_between(poses[0].rotations[j]) < 1e-3
        })
    };
    let held: Vec<usize> = above.into_iter().filter(|&j| still(j)).collect();
    if held.is_empty() {
        return out;
    }
    let decoded = out.poses();
    for (f, pose) in decoded.iter().enumerate() {
        for &j in &held {
            out.rotations[f][j] = content.rotations[0][j];
            out.translations[f][j] = content.translations[0][j];
        }
        // the hips where they were decoded, under the held joints
        let parent = s.parents[hips].expect("a joint above the hips");
        let held_pose = crate::motion::clip::fk(s, &out.rotations[f], &out.translations[f]);
        let (pr, pp) = (held_pose.rotations[parent], held_pose.positions[parent]);
        out.rotations[f][hips] = (pr.inverse() * pose.rotations[hips]).normalize();
        out.translations[f][hips] = pr.inverse() * (pose.positions[hips] - pp);
    }
    out
}
