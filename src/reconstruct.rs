//! `gpu-style reconstruct`: a clip through the manifold (encode each window to μ, decode it
//! with the window's own hip signal), so a person can see what the manifold keeps. Windows
//! cover the clip as in the transfer (`windows::cover`) and are blended the same way; a clip
//! shorter than one window is looped to fill it.
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::models::manifold::Manifold;
use crate::motion::features::{Features, FEATURES_PER_JOINT};
use crate::motion::windows::{blend_windows, cover, looped_rows, NormStats};

/// The clip's features after encoding and decoding; `norms` are the manifold's (motion, hip).
pub fn reconstruct<B: Backend>(
    be: &B,
    model: &Manifold<B>,
    norms: &(NormStats, NormStats),
    clip: &Features,
) -> Result<Features> {
    let (t, f) = (model.config.frames, model.config.features);
    if clip.joints * FEATURES_PER_JOINT != f {
        return Err(Error::Invalid(format!(
            "the clip has {} joints, the manifold was trained on {}",
            clip.joints,
            f / FEATURES_PER_JOINT
        )));
    }
    if clip.frames == 0 {
        return Err(Error::Invalid("the clip has no frames".into()));
    }
    // a clip shorter than the manifold's window is looped to fill one, as transfer loops its
    // content, and the reconstruction cut back to the clip's length
    let frames = clip.frames.max(t);
    let (clip_motion, clip_hip) =
        (looped_rows(&clip.motion, f, 0, frames), looped_rows(&clip.hip, 3, 0, frames));
    let starts = cover(frames, t);
    let (mut motion, mut hip) = (Vec::new(), Vec::new());
    for &s in &starts {
        for fr in s..s + t {
            let mut m = clip_motion[fr * f..(fr + 1) * f].to_vec();
            norms.0.normalise(&mut m);
            motion.extend(m);
            let mut h = clip_hip[fr * 3..fr * 3 + 3].to_vec();
            norms.1.normalise(&mut h);
            hip.extend(h);
        }
    }
    let n = starts.len();
    let (mu, _, _) = model.encode(be, &be.from_slice(&motion, &[n, t, f])?)?;
    let (y, _) = model.decode(be, &be.from_slice(&hip, &[n, t, 3])?, &mu)?;
    let mut out = be.to_vec(&y)?;
    for row in out.chunks_mut(f) {
        norms.0.denormalise(row);
    }
    let mut motion = blend_windows(&starts, frames, t, f, &out);
    motion.truncate(clip.frames * f);
    Ok(Features { motion, ..clip.clone() })
}
